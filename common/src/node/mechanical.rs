//! A mechanical PCH follower (chapters 4-5) under the PCH tracking law, with the NLSR of
//! its neighbourhood (5.8) as desired trajectory.

use super::{Node, RxContext};
use crate::controllers::pch_tracking::{self, PchAdaptive, PchLaw, PchOutput, Reference};
use crate::controllers::Neighbourhood;
use crate::disturbance::Disturbance;
use crate::integration::integrate;
use crate::models::{MechState, Mechanical};
use crate::sample::{Sample, MAX_DIM};
use crate::telemetry::StepTelemetry;
use nalgebra::SVector;

/// A follower whose plant is the `N`-DOF mechanical model `P`.
pub struct MechNode<P: Mechanical<N>, const N: usize> {
    id: u32,
    plant: P,
    nominal: P,
    law: PchLaw<N>,
    nn: Option<PchAdaptive>,
    x: MechState<N>,
    acc: SVector<f64, N>,
    t: f64,
    seq: u64,
    substeps: u32,
    disturbance: Disturbance,
    /// The last desired position the NLSR (5.8) gave (the initial position before any),
    /// held while the node has no live link.
    held_q_d: SVector<f64, N>,
}

impl<P: Mechanical<N>, const N: usize> MechNode<P, N> {
    /// A node with true plant `plant`, controller model `nominal`, law and optional NN,
    /// starting at `x0`.
    pub fn new(
        id: u32,
        (plant, nominal): (P, P),
        law: PchLaw<N>,
        nn: Option<PchAdaptive>,
        x0: MechState<N>,
        substeps: u32,
        disturbance: Disturbance,
    ) -> Self {
        let acc = plant.acceleration(&x0.q, &x0.v, &SVector::zeros());
        MechNode {
            id,
            plant,
            nominal,
            law,
            nn,
            x: x0,
            acc,
            t: 0.0,
            seq: 0,
            substeps,
            disturbance,
            held_q_d: x0.q,
        }
    }

    /// The NLSR (5.8) and its derivatives. With no live link (THEORY.md 5: every link
    /// timed out or down) the node holds the last desired position it had, with zero
    /// desired velocity and acceleration (`q_d = q_d(t_lost)`, `q_d' = q_d'' = 0`): the
    /// law (4.25-4.26, 5.31-5.42) then regulates to a fixed point, damping and gravity
    /// compensation acting, instead of tracking its own drifting state.
    fn reference(&self, nbh: &Neighbourhood) -> Reference<N> {
        let mut r = Reference {
            q: self.held_q_d,
            v: SVector::zeros(),
            a: SVector::zeros(),
        };
        if let Some(x_d) = nbh.nlsr_stack(3, N) {
            r.q = SVector::from_column_slice(&x_d[0][..N]);
            r.v = SVector::from_column_slice(&x_d[1][..N]);
            r.a = SVector::from_column_slice(&x_d[2][..N]);
        }
        r
    }

    /// The law's output on `nbh` and `rx` with its reference, the NN tuned over
    /// `tune_dt` (s) when given ([`pch_tracking::evaluate`]): what a step applies, and,
    /// without tuning, what the simultaneous NLSR iterates.
    fn control(
        &mut self,
        nbh: &Neighbourhood,
        rx: &RxContext,
        tune_dt: Option<f64>,
    ) -> (Reference<N>, PchOutput<N>) {
        let reference = self.reference(nbh);
        let (q, v) = self.read_state(rx);
        let out = pch_tracking::evaluate(
            &self.law,
            &self.nominal,
            (&q, &v),
            &reference,
            self.nn.as_mut(),
            tune_dt,
        );
        (reference, out)
    }

    /// The state the law reads: `rx.own` (processing delay, THEORY.md 6: `q_i(t - tau)`,
    /// `q_i'(t - tau)`) in place of the current one when given.
    fn read_state(&self, rx: &RxContext) -> (SVector<f64, N>, SVector<f64, N>) {
        match rx.own {
            Some(own) => (
                SVector::from_fn(|c, _| own.get(0, c)),
                SVector::from_fn(|c, _| own.get(1, c)),
            ),
            None => (self.x.q, self.x.v),
        }
    }
}

impl<P: Mechanical<N>, const N: usize> Node for MechNode<P, N> {
    fn id(&self) -> u32 {
        self.id
    }

    fn sample(&self) -> Sample {
        let mut s = Sample::zeros(self.id, N, 3);
        s.t = self.t;
        s.seq = self.seq;
        s.x[0][..N].copy_from_slice(self.x.q.as_slice());
        s.x[1][..N].copy_from_slice(self.x.v.as_slice());
        s.x[2][..N].copy_from_slice(self.acc.as_slice());
        s
    }

    fn step(&mut self, t: f64, dt: f64, nbh: &Neighbourhood) -> StepTelemetry {
        self.step_rx(t, dt, nbh, &RxContext::default())
    }

    /// The law reads `rx.own` (processing delay, THEORY.md 6: `q_i(t - tau)`,
    /// `q_i'(t - tau)`) in place of the current state in (5.3); the plant integrates from
    /// the true state.
    fn step_rx(&mut self, t: f64, dt: f64, nbh: &Neighbourhood, rx: &RxContext) -> StepTelemetry {
        let (reference, out) = self.control(nbh, rx, Some(dt));
        self.held_q_d = reference.q;
        let mut tel = StepTelemetry::new(self.id, N, 2 * N);
        tel.t = t;
        let d_plus_b = nbh.total_weight();
        for c in 0..N {
            tel.u[c] = out.u[c];
            // Eq. (5.9): e_i of (5.3) is (d_i + b_i) (x_i - x_di).
            tel.e[c] = d_plus_b * out.q_err[c];
            tel.r[c] = out.r[c];
            tel.state[c] = self.x.q[c];
            tel.state[N + c] = self.x.v[c];
        }
        tel.nn_norms[0] = self.nn.as_ref().map_or(0.0, PchAdaptive::weight_norm);

        let xi: [f64; N] = self.disturbance.draws();
        let tau = out.u + SVector::from(xi);
        let plant = &self.plant;
        self.x = integrate(t, &self.x, dt, self.substeps, |_, s: &MechState<N>| {
            MechState {
                q: s.v,
                v: plant.acceleration(&s.q, &s.v, &tau),
            }
        });
        self.acc = plant.acceleration(&self.x.q, &self.x.v, &tau);
        self.t = t + dt;
        self.seq += 1;
        tel
    }

    fn acceleration_under(
        &mut self,
        nbh: &Neighbourhood,
        rx: &RxContext,
    ) -> Option<[f64; MAX_DIM]> {
        let (_, out) = self.control(nbh, rx, None);
        let xi: [f64; N] = self.disturbance.peek();
        let tau = out.u + SVector::from(xi);
        let a = self.plant.acceleration(&self.x.q, &self.x.v, &tau);
        let mut acc = [0.0; MAX_DIM];
        acc[..N].copy_from_slice(a.as_slice());
        Some(acc)
    }
}
