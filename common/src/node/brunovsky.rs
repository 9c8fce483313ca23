//! A Brunovsky follower (chapter 3) under the neuro-adaptive BCF law, or an integrator
//! chain under pinned consensus.

use super::{Node, RxContext};
use crate::controllers::bcf::{self, BcfAdaptive, BcfGains};
use crate::controllers::consensus::{self, ConsensusGains};
use crate::controllers::Neighbourhood;
use crate::disturbance::Disturbance;
use crate::integration::integrate;
use crate::models::Brunovsky;
use crate::nn::tuning::BcfTuning;
use crate::sample::Sample;
use crate::telemetry::StepTelemetry;
use nalgebra::SVector;

/// The law a Brunovsky node runs.
pub enum BrunovskyLaw {
    /// Chapter 3 neuro-adaptive law; `tuning.d_plus_b` is replaced by the live value.
    NeuroAdaptive {
        /// Design constants.
        gains: BcfGains,
        /// `p_i` and gains of the tuning laws.
        tuning: BcfTuning,
        /// NNs and weights.
        adaptive: Box<BcfAdaptive>,
    },
    /// Pinned consensus.
    Consensus(ConsensusGains),
}

/// A follower of order `M`.
pub struct BrunovskyNode<const M: usize> {
    id: u32,
    plant: Box<dyn Brunovsky<M>>,
    law: BrunovskyLaw,
    x: SVector<f64, M>,
    u: f64,
    xi: f64,
    t: f64,
    seq: u64,
    substeps: u32,
    disturbance: Disturbance,
}

impl<const M: usize> BrunovskyNode<M> {
    /// A node with plant `plant` starting at `x0`.
    pub fn new(
        id: u32,
        plant: Box<dyn Brunovsky<M>>,
        law: BrunovskyLaw,
        x0: SVector<f64, M>,
        substeps: u32,
        disturbance: Disturbance,
    ) -> Self {
        BrunovskyNode {
            id,
            plant,
            law,
            x: x0,
            u: 0.0,
            xi: 0.0,
            t: 0.0,
            seq: 0,
            substeps,
            disturbance,
        }
    }
}

impl<const M: usize> Node for BrunovskyNode<M> {
    fn id(&self) -> u32 {
        self.id
    }

    fn sample(&self) -> Sample {
        let mut s = Sample::zeros(self.id, 1, M + 1);
        s.t = self.t;
        s.seq = self.seq;
        for m in 0..M {
            s.x[m][0] = self.x[m];
        }
        s.x[M][0] = self
            .plant
            .derivative_with_disturbance(&self.x, self.t, self.u, self.xi)[M - 1];
        s
    }

    fn step(&mut self, t: f64, dt: f64, nbh: &Neighbourhood) -> StepTelemetry {
        self.step_rx(t, dt, nbh, &RxContext::default())
    }

    /// The law reads `rx.own` (processing delay, THEORY.md 6) in place of the current
    /// state in (3.5), and `rx.p_i` (Lemma 3.1 on the live links) in place of the static
    /// `p_i` in the tuning laws (3.31-3.32). The plant integrates from the true state.
    fn step_rx(&mut self, t: f64, dt: f64, nbh: &Neighbourhood, rx: &RxContext) -> StepTelemetry {
        let mut tel = StepTelemetry::new(self.id, 1, M);
        tel.t = t;
        for m in 0..M {
            tel.state[m] = self.x[m];
        }
        let x_read = match rx.own {
            Some(own) => SVector::<f64, M>::from_fn(|m, _| own.get(m, 0)),
            None => self.x,
        };
        let u = match &mut self.law {
            BrunovskyLaw::NeuroAdaptive {
                gains,
                tuning,
                adaptive,
            } => {
                let live_tuning;
                let tuning: &BcfTuning = match rx.p_i {
                    Some(p_i) => {
                        live_tuning = BcfTuning { p_i, ..*tuning };
                        &live_tuning
                    }
                    None => tuning,
                };
                let out = bcf::step(gains, tuning, &x_read, nbh, adaptive, dt);
                tel.e[0] = out.e1;
                tel.r[0] = out.r;
                tel.indicator = out.indicator;
                tel.nn_norms = [adaptive.w_f.norm(), adaptive.w_g.norm()];
                out.u
            }
            BrunovskyLaw::Consensus(gains) => {
                let (u, e1) = consensus::step(gains, &x_read, nbh);
                tel.e[0] = e1;
                tel.r[0] = e1;
                u
            }
        };
        tel.u[0] = u;
        self.u = u;
        self.xi = self.disturbance.draw();
        let (plant, xi) = (&self.plant, self.xi);
        self.x = integrate(t, &self.x, dt, self.substeps, |tt, s| {
            plant.derivative_with_disturbance(s, tt, u, xi)
        });
        self.t = t + dt;
        self.seq += 1;
        tel
    }
}
