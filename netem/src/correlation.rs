//! Correlated uniforms for the delay (and netem-style loss) stages: two ways to make
//! successive draws depend on each other.
//!
//! - [`GaussianAr1`] (the default for delay, `"copula"`): `z_k = ρ z_{k-1} + √(1-ρ²) e_k`
//!   with `e_k` standard normal and `z_0` standard normal, so every `z_k` is exactly N(0, 1)
//!   and `u_k = Φ(z_k)` is exactly uniform: mapping `u_k` through a quantile keeps the
//!   marginal law, whatever `ρ`. Lag-1 correlation of `z` is `ρ`; of `u` (and of any
//!   marginal's ranks) it is Spearman's `ρ_S = (6/π) · asin(ρ/2)` (e.g. 0.4826 at ρ = 0.5).
//! - [`NetemUniform`] (`"netem"`): the Linux kernel's `get_crandom`,
//!   `u_k = (1-ρ) v_k + ρ u_{k-1}` with `v_k` uniform and `u_0` uniform. Its lag-1
//!   correlation is `ρ`, but `u_k` is no longer uniform: its mean stays 1/2 and its
//!   variance shrinks to `(1-ρ)/(1+ρ) · 1/12`, so draws crowd around the median, the
//!   jitter's spread shrinks, and a threshold such as `u < p` fires less often than `p`
//!   (for `p < 1/2`). Kept for comparison with tc-netem, labelled as the approximation.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::dist::phi;

/// Gaussian AR(1) copula: a uniform per call whose lag-1 dependence is set by `rho` and whose
/// marginal is exactly uniform. One normal draw at construction (`z_0`), then one per call.
pub(crate) struct GaussianAr1 {
    rho: f64,
    /// `√(1-ρ²)`, the innovation's weight.
    innovation: f64,
    z: f64,
}

impl GaussianAr1 {
    /// `rho` in `[0, 1]` (validated). Draws the stationary start `z_0 ~ N(0, 1)` from `rng`.
    pub(crate) fn new(rho: f64, rng: &mut ChaCha8Rng) -> Self {
        Self {
            rho,
            innovation: (1.0 - rho * rho).max(0.0).sqrt(),
            z: rng.sample(StandardNormal),
        }
    }

    /// Next `u_k = Φ(z_k)` in `[0, 1]`; one normal draw.
    pub(crate) fn next_uniform(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        let e: f64 = rng.sample(StandardNormal);
        self.z = self.rho * self.z + self.innovation * e;
        phi(self.z)
    }
}

/// The kernel's correlated uniform (`get_crandom` in `sch_netem.c`), in floating point:
/// `u_k = (1-ρ) v_k + ρ u_{k-1}`. See the module doc for its distortion.
pub(crate) struct NetemUniform {
    rho: f64,
    last: f64,
}

impl NetemUniform {
    /// `rho` in `[0, 1]` (validated). Like the kernel's `init_crandom`, the state starts at a
    /// uniform draw from `rng`.
    pub(crate) fn new(rho: f64, rng: &mut ChaCha8Rng) -> Self {
        Self {
            rho,
            last: rng.random(),
        }
    }

    /// Next correlated value in `[0, 1)`; one uniform draw.
    pub(crate) fn next_uniform(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        let v: f64 = rng.random();
        self.last = (1.0 - self.rho) * v + self.rho * self.last;
        self.last
    }
}
