//! The leader (node 0): the reference trajectory every follower tracks.

use crate::integration::integrate;
use crate::math;
use crate::models::bcf_ex1::Ex1Leader;
use crate::models::Brunovsky;
use crate::sample::{Sample, MAX_ORDER};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One component `offset + rate t + amplitude sin(omega t + phase)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sinusoid {
    /// Amplitude (position units).
    #[serde(default)]
    pub amplitude: f64,
    /// Angular frequency, rad/s.
    #[serde(default)]
    pub omega: f64,
    /// Phase, rad (pi/2 turns sin into cos).
    #[serde(default)]
    pub phase: f64,
    /// Constant offset (position units).
    #[serde(default)]
    pub offset: f64,
    /// Constant rate (position units per s): a ramp, such as the heading of a vehicle
    /// going round a circle.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rate: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Sinusoid {
    /// k-th time derivative at `t`: `A omega^k sin(omega t + phase + k pi/2)`, plus the
    /// offset and the ramp for `k = 0` and the rate for `k = 1`.
    pub fn derivative(&self, k: usize, t: f64) -> f64 {
        let mut out = [0.0; MAX_ORDER + 1];
        self.derivatives(t, &mut out[..=k]);
        out[k]
    }

    /// Derivatives `0..out.len()` at `t` from one `sin_cos` of `omega t + phase`: the
    /// k-th is `A omega^k` times `sin`, `cos`, `-sin`, `-cos` for `k mod 4 = 0, 1, 2, 3`.
    pub fn derivatives(&self, t: f64, out: &mut [f64]) {
        let (sin, cos) = math::sin_cos(self.omega * t + self.phase);
        let mut scale = self.amplitude;
        for (k, d) in out.iter_mut().enumerate() {
            *d = scale * quarter_turns(sin, cos, k);
            scale *= self.omega;
        }
        if let Some(d0) = out.first_mut() {
            *d0 += self.offset;
        }
        if self.rate != 0.0 {
            out[0] += self.rate * t;
            if let Some(d1) = out.get_mut(1) {
                *d1 += self.rate;
            }
        }
    }
}

/// `sin(theta + k pi/2)` from `sin theta`, `cos theta`.
fn quarter_turns(sin: f64, cos: f64, k: usize) -> f64 {
    match k % 4 {
        0 => sin,
        1 => cos,
        2 => -sin,
        _ => -cos,
    }
}

/// How the leader moves.
#[derive(Clone, Debug, PartialEq)]
pub enum LeaderMotion {
    /// Analytic sinusoids per component (chapters 4-5, example 3.4.2, constant leaders).
    Sinusoids(Vec<Sinusoid>),
    /// The autonomous leader of example 3.4.1, integrated by RK4.
    Ex1 {
        /// Current state `x_0`.
        x: Vector3<f64>,
    },
}

/// The leader node and the shape of the samples it publishes.
#[derive(Clone, Debug)]
pub struct Leader {
    motion: LeaderMotion,
    dim: usize,
    orders: usize,
    substeps: u32,
    t: f64,
    seq: u64,
    /// Control periods advanced so far: the state is at the end of period `period - 1`.
    period: u64,
}

impl Leader {
    /// A leader publishing `orders` derivative orders of `dim` components (matching the
    /// followers' samples), integrating with `substeps` RK4 steps per period if needed.
    pub fn new(motion: LeaderMotion, dim: usize, orders: usize, substeps: u32) -> Self {
        debug_assert!(orders <= MAX_ORDER);
        Leader {
            motion,
            dim,
            orders,
            substeps,
            t: 0.0,
            seq: 0,
            period: 0,
        }
    }

    /// The leader's state at the time reached so far.
    pub fn sample(&self) -> Sample {
        let mut s = Sample::zeros(0, self.dim, self.orders);
        s.t = self.t;
        s.seq = self.seq;
        match &self.motion {
            LeaderMotion::Sinusoids(c) => {
                for (j, comp) in c.iter().enumerate().take(self.dim) {
                    let mut d = [0.0; MAX_ORDER];
                    comp.derivatives(self.t, &mut d[..self.orders]);
                    for (row, dk) in s.x.iter_mut().zip(d).take(self.orders) {
                        row[j] = dk;
                    }
                }
            }
            LeaderMotion::Ex1 { x } => {
                for k in 0..3.min(self.orders) {
                    s.x[k][0] = x[k];
                }
                if self.orders > 3 {
                    s.x[3][0] = Ex1Leader.f(x, self.t);
                }
            }
        }
        s
    }

    /// Advances the leader by `periods` control periods of `dt` seconds, one at a time
    /// (the integrated motions keep their step): a process that joins a run under way
    /// brings its reference to the period it enters at.
    pub fn advance_periods(&mut self, periods: u64, dt: f64) {
        for _ in 0..periods {
            self.advance(dt);
        }
    }

    /// Advances the leader by one control period of `dt` seconds: its next sample.
    pub fn advance(&mut self, dt: f64) {
        self.step_period(dt);
        self.seq += 1;
    }

    /// The control periods the reference has been stepped over (its time is `period dt`).
    pub fn period(&self) -> u64 {
        self.period
    }

    /// The next sample at the end of control period `k - 1` (time `k dt` as `k` periods of
    /// `dt` sum to it), reached one period at a time from where the leader is: a loop that
    /// skipped ticks publishes, bit for bit, the reference the simulator has at that
    /// period (one step over the skipped periods would integrate the example-3.4.1 leader
    /// with a longer step and sum its time otherwise), under one more sequence number. A
    /// leader already there or past it only numbers the sample anew: a join period taken
    /// from a wall clock that was then stepped back can be ahead of the ticker's index.
    pub fn catch_up(&mut self, k: u64, dt: f64) {
        while self.period < k {
            self.step_period(dt);
        }
        self.seq += 1;
    }

    /// One control period of `dt` seconds: the integrated motion stepped over it, the
    /// time and the period count advanced.
    fn step_period(&mut self, dt: f64) {
        if let LeaderMotion::Ex1 { x } = &mut self.motion {
            *x = integrate(self.t, x, dt, self.substeps, |t, s| {
                Ex1Leader.derivative_with_disturbance(s, t, 0.0, 0.0)
            });
        }
        self.t += dt;
        self.period += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinusoid_derivatives_are_analytic() {
        let c = Sinusoid {
            amplitude: 2.0,
            omega: 3.0,
            phase: 0.1,
            offset: 0.5,
            rate: 0.0,
        };
        let t = 0.7;
        let h = 1e-5;
        let fd = (c.derivative(0, t + h) - c.derivative(0, t - h)) / (2.0 * h);
        assert!((fd - c.derivative(1, t)).abs() < 1e-6);
        assert!((c.derivative(2, t) + 9.0 * (c.derivative(0, t) - 0.5)).abs() < 1e-12);
        // A ramp adds `rate t` to the position and `rate` to the velocity only.
        let ramp = Sinusoid { rate: 0.25, ..c };
        assert_eq!(ramp.derivative(0, t), c.derivative(0, t) + 0.25 * t);
        assert_eq!(ramp.derivative(1, t), c.derivative(1, t) + 0.25);
        assert_eq!(ramp.derivative(2, t), c.derivative(2, t));
    }

    #[test]
    fn ex1_leader_stays_bounded() {
        let mut l = Leader::new(
            LeaderMotion::Ex1 {
                x: Vector3::zeros(),
            },
            1,
            4,
            1,
        );
        for _ in 0..20_000 {
            l.advance(1e-3);
        }
        assert!(l.sample().is_finite());
        assert!(l.sample().x[0][0].abs() < 10.0, "{:?}", l.sample());
    }

    /// Catching up over skipped periods gives the state of stepping every period, bit for
    /// bit, under one sequence number; catching up to a period already passed changes
    /// nothing but the number.
    #[test]
    fn catching_up_steps_every_period_and_never_back() {
        let motions = [
            LeaderMotion::Ex1 {
                x: Vector3::new(0.5, -0.2, 0.1),
            },
            LeaderMotion::Sinusoids(vec![Sinusoid {
                amplitude: 1.0,
                omega: 1.0,
                phase: 0.3,
                offset: 0.0,
                rate: 0.1,
            }]),
        ];
        let dt = 1e-3;
        for motion in motions {
            let mut every = Leader::new(motion.clone(), 1, 3, 1);
            let mut skipping = Leader::new(motion, 1, 3, 1);
            for k in 1..=700 {
                every.advance(dt);
                // Skips of up to 6 periods, then a tick after each.
                if k % 7 == 0 {
                    skipping.catch_up(k, dt);
                }
            }
            let (a, b) = (every.sample(), skipping.sample());
            assert_eq!((a.t.to_bits(), a.seq), (b.t.to_bits(), 700));
            assert_eq!(b.seq, 100);
            assert_eq!(format!("{:?}", a.x), format!("{:?}", b.x));
            skipping.catch_up(650, dt);
            let c = skipping.sample();
            assert_eq!((c.t.to_bits(), c.seq), (b.t.to_bits(), 101));
            assert_eq!(format!("{:?}", c.x), format!("{:?}", b.x));
        }
    }
}
