//! The jitter distributions as quantile functions (inverse CDFs), in units of `jitter_ms`,
//! and the standard normal CDF and quantile they need.
//!
//! Every distribution is defined by its quantile `Q(p)`, `p` in `[0, 1]`, so one uniform
//! (independent, or correlated: see `delay_correlation` in the crate doc) gives one offset,
//! and the Gaussian copula keeps the marginal exactly. The definitions follow the tables
//! that iproute2 generates for tc-netem (`netem/normal.c`, `pareto.c`, `paretonormal.c`),
//! taken as the continuous functions those tables sample (see the crate doc, "Differences
//! from tc-netem").

use crate::config::{JitterDist, NORMAL_JITTER_SIGMAS};

/// Shape of tc's Pareto table: `X = U^(-1/a)` is Pareto with shape `a = 3` and scale 1
/// (mean `a/(a-1) = 3/2`, variance `a/((a-1)^2 (a-2)) = 3/4`).
pub const PARETO_SHAPE: f64 = 3.0;

/// tc's table stores `(X - 3/2) · 4/3` in units of `jitter_ms` (scale `NETEM_DIST_SCALE` =
/// 8192 per unit), so the untruncated offset has mean 0 and standard deviation `2/√3`.
pub const PARETO_FACTOR: f64 = 4.0 / 3.0;

/// tc's tables are signed 16-bit at 8192 per unit, so a Pareto offset is capped at
/// `32767/8192 ≈ 4.0` (in units of `jitter_ms`); about 1.1 % of draws sit at the cap.
pub const PARETO_CAP: f64 = 32767.0 / 8192.0;

/// Weight of the normal part of tc's `paretonormal` (the Pareto part weighs `1 - 0.25`).
pub const PARETONORMAL_NORMAL_WEIGHT: f64 = 0.25;

/// Standard normal CDF `Φ(x) = erfc(-x/√2) / 2`, accurate to a few ulps (libm's erfc).
pub(crate) fn phi(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Standard normal quantile `Φ⁻¹(p)`: Acklam's rational approximation (relative error
/// < 1.2e-9) refined by one Halley step on [`phi`], so it is accurate to about 1e-15.
/// `p <= 0` gives -inf, `p >= 1` gives +inf.
pub(crate) fn phi_inv(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        (((((C[0] * r + C[1]) * r + C[2]) * r + C[3]) * r + C[4]) * r + C[5])
            / ((((D[0] * r + D[1]) * r + D[2]) * r + D[3]) * r + 1.0)
    };
    let x = if p < P_LOW {
        tail(p)
    } else if p > 1.0 - P_LOW {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    // Halley step: e = Φ(x) - p, u = e / φ(x).
    let e = phi(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// tc's Pareto offset at cumulative probability `p`, units of `jitter_ms`:
/// `min(4/3 · ((1-p)^(-1/3) - 3/2), PARETO_CAP)`, in `[-2/3, PARETO_CAP]`.
fn pareto_quantile(p: f64) -> f64 {
    let x = (1.0 - p).powf(-1.0 / PARETO_SHAPE);
    (PARETO_FACTOR * (x - 1.5)).min(PARETO_CAP)
}

impl JitterDist {
    /// Smallest and largest offset this distribution can give, units of `jitter_ms`
    /// (before the truncation at `-delay_ms`).
    pub fn bounds(self) -> (f64, f64) {
        match self {
            JitterDist::Uniform => (-1.0, 1.0),
            JitterDist::Normal => (-NORMAL_JITTER_SIGMAS, NORMAL_JITTER_SIGMAS),
            JitterDist::Pareto => (pareto_quantile(0.0), PARETO_CAP),
            JitterDist::ParetoNormal => (self.quantile(0.0), self.quantile(1.0)),
        }
    }

    /// Offset at cumulative probability `p` in `[0, 1]`, units of `jitter_ms` (before the
    /// truncation at `-delay_ms`):
    /// - uniform: `2p - 1`;
    /// - normal: `Φ⁻¹(p)` of the normal truncated to `±NORMAL_JITTER_SIGMAS`
    ///   (conditioned, so the shape inside the bounds is kept);
    /// - pareto: tc's `4/3 · ((1-p)^(-1/3) - 3/2)`, capped at [`PARETO_CAP`];
    /// - paretonormal: tc's `0.25 · clamp(Φ⁻¹(p), ±4) + 0.75 · pareto(p)`: the sum of the two
    ///   quantiles at the *same* `p` (a comonotone sum, not a mixture of the two laws).
    pub fn quantile(self, p: f64) -> f64 {
        let p = p.clamp(0.0, 1.0);
        match self {
            JitterDist::Uniform => 2.0 * p - 1.0,
            JitterDist::Normal => {
                let lo = phi(-NORMAL_JITTER_SIGMAS);
                let hi = phi(NORMAL_JITTER_SIGMAS);
                phi_inv(lo + p * (hi - lo)).clamp(-NORMAL_JITTER_SIGMAS, NORMAL_JITTER_SIGMAS)
            }
            JitterDist::Pareto => pareto_quantile(p),
            JitterDist::ParetoNormal => {
                let z = phi_inv(p).clamp(-NORMAL_JITTER_SIGMAS, NORMAL_JITTER_SIGMAS);
                PARETONORMAL_NORMAL_WEIGHT * z
                    + (1.0 - PARETONORMAL_NORMAL_WEIGHT) * pareto_quantile(p)
            }
        }
    }

    /// Cumulative probability of an offset `<= y` (units of `jitter_ms`), the inverse of
    /// [`JitterDist::quantile`]: closed form for uniform, normal and pareto, bisection on the
    /// quantile for paretonormal. Used once per link, to truncate at `-delay_ms`.
    pub fn cdf(self, y: f64) -> f64 {
        let (lo, hi) = self.bounds();
        if y < lo {
            return 0.0;
        }
        if y >= hi {
            return 1.0;
        }
        match self {
            JitterDist::Uniform => 0.5 * (y + 1.0),
            JitterDist::Normal => {
                let a = phi(-NORMAL_JITTER_SIGMAS);
                ((phi(y) - a) / (phi(NORMAL_JITTER_SIGMAS) - a)).clamp(0.0, 1.0)
            }
            JitterDist::Pareto => 1.0 - (1.5 + y / PARETO_FACTOR).powf(-PARETO_SHAPE),
            JitterDist::ParetoNormal => {
                let (mut a, mut b) = (0.0f64, 1.0f64);
                for _ in 0..64 {
                    let m = 0.5 * (a + b);
                    if self.quantile(m) <= y {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                0.5 * (a + b)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_matches_known_values() {
        for (p, x) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.841_344_746_068_542_9, 1.0),
            (0.99, 2.326_347_874_040_841),
            (0.001, -3.090_232_306_167_813_5),
            (1e-10, -6.361_340_902_404_056),
        ] {
            let got = phi_inv(p);
            assert!((got - x).abs() < 1e-12, "Φ⁻¹({p}) = {got}, want {x}");
        }
        assert!((phi(1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
    }

    #[test]
    fn cdf_inverts_quantile() {
        for dist in [
            JitterDist::Uniform,
            JitterDist::Normal,
            JitterDist::Pareto,
            JitterDist::ParetoNormal,
        ] {
            for k in 1..100 {
                let p = f64::from(k) / 100.0;
                let y = dist.quantile(p);
                if y < dist.bounds().1 {
                    let back = dist.cdf(y);
                    assert!((back - p).abs() < 1e-9, "{dist:?}: F(Q({p})) = {back}");
                }
            }
        }
    }

    #[test]
    fn pareto_matches_tcs_table_generator() {
        // iproute2 netem/pareto.c: entry for u = i/65536 is rint((u^(-1/3) - 1.5)·4/3·8192),
        // capped at 32767; p = 1 - u.
        for i in [65536.0f64, 40000.0, 8192.0, 1000.0, 16.0] {
            let u: f64 = i / 65536.0;
            let table = ((u.powf(-1.0 / 3.0) - 1.5) * (4.0 / 3.0) * 8192.0)
                .min(32767.0)
                .round();
            let ours = JitterDist::Pareto.quantile(1.0 - u) * 8192.0;
            assert!((ours - table).abs() <= 0.5, "u {u}: {ours} vs {table}");
        }
    }
}
