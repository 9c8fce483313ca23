//! Delay stage: constant delay plus truncated jitter, so the delay is never negative;
//! successive jitter draws independent or correlated (see [`crate::correlation`]).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{DelayCorrelation, EdgeConfig, JitterDist, NORMAL_JITTER_SIGMAS};
use crate::correlation::{GaussianAr1, NetemUniform};

/// Redraws of a truncated normal before falling back to clamping. Every draw lands inside
/// the bounds with probability >= 1/2, so the fallback is practically never taken.
const NORMAL_MAX_DRAWS: u32 = 64;

/// Where the uniform behind each jitter draw comes from.
enum Source {
    /// Independent draws. Uniform and normal jitter keep their original direct samplers
    /// (so configs without the new options give the same draws as before); pareto and
    /// paretonormal map one uniform through their quantile.
    Independent,
    /// Gaussian AR(1) copula: the marginal is kept.
    Copula(GaussianAr1),
    /// The kernel's correlated uniform: the marginal is distorted.
    Netem(NetemUniform),
}

/// Draws the one-way delay of each message, in seconds.
pub(crate) struct DelaySampler {
    base_s: f64,
    jitter_s: f64,
    dist: JitterDist,
    /// Offsets below `-base_s` are cut off by conditioning: the uniform `u` is mapped to
    /// `p = p_lo + u·(1 - p_lo)` before the quantile, `p_lo = F(-base_s/jitter_s)`.
    p_lo: f64,
    source: Source,
    rng: ChaCha8Rng,
}

impl DelaySampler {
    /// `rng` is this stage's own stream, so enabling jitter changes no other stage's draws.
    /// A correlated source draws its start state from it here.
    pub(crate) fn new(cfg: &EdgeConfig, mut rng: ChaCha8Rng) -> Self {
        let base_s = cfg.delay_ms / 1000.0;
        let jitter_s = cfg.jitter_ms / 1000.0;
        let p_lo = if jitter_s > 0.0 {
            cfg.jitter.cdf(-base_s / jitter_s)
        } else {
            0.0
        };
        let rho = cfg.delay_correlation;
        let source = if jitter_s == 0.0 || rho == 0.0 {
            Source::Independent
        } else {
            match cfg.delay_correlation_model {
                DelayCorrelation::Copula => Source::Copula(GaussianAr1::new(rho, &mut rng)),
                DelayCorrelation::Netem => Source::Netem(NetemUniform::new(rho, &mut rng)),
            }
        };
        Self {
            base_s,
            jitter_s,
            dist: cfg.jitter,
            p_lo,
            source,
            rng,
        }
    }

    /// Delay of the next message, s. Exactly `delay_ms/1000` without jitter; otherwise
    /// `delay + offset` with offset = `jitter · Q(p)` (the distribution's quantile, see
    /// [`JitterDist::quantile`]) restricted to offsets `>= -delay`.
    pub(crate) fn sample(&mut self) -> f64 {
        if self.jitter_s == 0.0 {
            return self.base_s;
        }
        let u = match &mut self.source {
            Source::Independent => match self.dist {
                JitterDist::Uniform => return self.independent_uniform(),
                JitterDist::Normal => return self.independent_normal(),
                JitterDist::Pareto | JitterDist::ParetoNormal => self.rng.random::<f64>(),
            },
            Source::Copula(c) => c.next_uniform(&mut self.rng),
            Source::Netem(n) => n.next_uniform(&mut self.rng),
        };
        let p = self.p_lo + u * (1.0 - self.p_lo);
        let offset = self.jitter_s * self.dist.quantile(p);
        (self.base_s + offset.max(-self.base_s)).max(0.0)
    }

    /// Offset uniform in `[max(-delay, -jitter), jitter]`.
    fn independent_uniform(&mut self) -> f64 {
        let lo = (-self.base_s).max(-self.jitter_s);
        let u: f64 = self.rng.random();
        let offset = lo + (self.jitter_s - lo) * u;
        (self.base_s + offset).max(0.0)
    }

    /// Normal offset redrawn until it lies in `[max(-delay, -4σ), 4σ]`.
    fn independent_normal(&mut self) -> f64 {
        let bound = NORMAL_JITTER_SIGMAS * self.jitter_s;
        let lo = (-self.base_s).max(-bound);
        let mut x = 0.0;
        for _ in 0..NORMAL_MAX_DRAWS {
            let z: f64 = self.rng.sample(StandardNormal);
            x = z * self.jitter_s;
            if (lo..=bound).contains(&x) {
                break;
            }
        }
        (self.base_s + x.clamp(lo, bound)).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn sampler(delay_ms: f64, jitter_ms: f64, jitter: JitterDist) -> DelaySampler {
        let cfg = EdgeConfig {
            delay_ms,
            jitter_ms,
            jitter,
            ..EdgeConfig::default()
        };
        DelaySampler::new(&cfg, ChaCha8Rng::seed_from_u64(7))
    }

    #[test]
    fn constant_delay_is_exact() {
        let mut s = sampler(25.0, 0.0, JitterDist::Normal);
        for _ in 0..100 {
            assert_eq!(s.sample(), 25.0 / 1000.0);
        }
    }

    #[test]
    fn uniform_jitter_stays_in_bounds_and_spreads() {
        let mut s = sampler(10.0, 4.0, JitterDist::Uniform);
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..20_000 {
            let d = s.sample();
            min = min.min(d);
            max = max.max(d);
        }
        assert!(min >= 0.006 && max <= 0.014, "min {min} max {max}");
        // The draws cover the interval, not just a point.
        assert!(min < 0.0062 && max > 0.0138, "min {min} max {max}");
    }

    #[test]
    fn jitter_larger_than_delay_never_goes_negative() {
        for dist in [JitterDist::Uniform, JitterDist::Normal] {
            let mut s = sampler(1.0, 20.0, dist);
            let mut zeros_or_near = 0;
            for _ in 0..20_000 {
                let d = s.sample();
                assert!(d >= 0.0, "{dist:?}: negative delay {d}");
                if d < 0.0005 {
                    zeros_or_near += 1;
                }
            }
            // Truncation keeps draws near the lower bound (not only a clamp at 0).
            assert!(zeros_or_near > 0, "{dist:?}");
        }
    }

    #[test]
    fn normal_jitter_is_truncated_at_four_sigma_with_the_right_spread() {
        let mut s = sampler(100.0, 5.0, JitterDist::Normal);
        let n = 50_000;
        let mut sum_sq = 0.0;
        for _ in 0..n {
            let d = s.sample();
            assert!(
                (0.080..=0.120).contains(&d),
                "delay {d} outside 100 ms ± 4σ"
            );
            sum_sq += (d - 0.1).powi(2);
        }
        let sigma = (sum_sq / n as f64).sqrt();
        assert!((sigma - 0.005).abs() < 0.0002, "sigma {sigma}");
    }
}
