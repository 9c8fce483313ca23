//! The disturbance `xi_i` that enters each plant through its input channels, drawn once
//! per control period and held over it, from a stream seeded by the scenario.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Disturbance model, per input channel (units of the control input).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// No disturbance.
    #[default]
    None,
    /// Zero-mean Gaussian with standard deviation `std` (chapters 4-5: "unit-variance
    /// noise", std = 1).
    Gaussian {
        /// Standard deviation.
        std: f64,
    },
    /// Uniform in `(-amplitude, amplitude)` (chapter 3: `|xi_i| < 1`).
    Uniform {
        /// Bound.
        amplitude: f64,
    },
}

/// A seeded disturbance process.
#[derive(Clone, Debug)]
pub struct Disturbance {
    spec: DisturbanceSpec,
    rng: ChaCha8Rng,
}

impl Disturbance {
    /// A process with its own stream.
    pub fn new(spec: DisturbanceSpec, seed: u64) -> Self {
        Disturbance {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The next `N` held values, one per channel in order (a step's draw for `N` inputs).
    pub fn draws<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| self.draw())
    }

    /// What [`Disturbance::draws`] will give next, without drawing it.
    pub fn peek<const N: usize>(&self) -> [f64; N] {
        self.clone().draws()
    }

    /// The next held value for one channel.
    pub fn draw(&mut self) -> f64 {
        match self.spec {
            DisturbanceSpec::None => 0.0,
            DisturbanceSpec::Gaussian { std } => std * self.rng.sample::<f64, _>(StandardNormal),
            DisturbanceSpec::Uniform { amplitude } => amplitude * self.rng.random_range(-1.0..1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_and_bounds() {
        let mut g = Disturbance::new(DisturbanceSpec::Gaussian { std: 2.0 }, 5);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| g.draw()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.05 && (var - 4.0).abs() < 0.1, "{mean} {var}");
        let mut u = Disturbance::new(DisturbanceSpec::Uniform { amplitude: 1.0 }, 5);
        assert!((0..10_000).all(|_| u.draw().abs() < 1.0));
        assert_eq!(Disturbance::new(DisturbanceSpec::None, 1).draw(), 0.0);
    }
}
