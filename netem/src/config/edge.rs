//! [`EdgeConfig`]: the impairments of one directed edge. The default is a perfect link.

use serde::{Deserialize, Serialize};

use super::{check_non_negative, check_positive, check_probability, ConfigError};

/// Normal jitter is truncated to `±NORMAL_JITTER_SIGMAS · jitter_ms` so the delay is bounded
/// (like the finite tables of Linux netem); 4σ keeps 99.994 % of the untruncated mass.
pub const NORMAL_JITTER_SIGMAS: f64 = 4.0;

/// Impairments of one directed edge (source node -> destination node).
///
/// Units: milliseconds for `delay_ms`/`jitter_ms`, seconds of the caller's monotonic clock for
/// outages, messages or bytes per second for rates. Every field defaults to the perfect link:
/// no delay, no jitter, no loss, FIFO, no duplicates, unlimited rate, always up.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeConfig {
    /// Constant one-way delay added to every message, ms (>= 0).
    pub delay_ms: f64,
    /// Jitter scale, ms (>= 0): half-width for `uniform`, standard deviation for `normal`.
    /// The jittered delay is truncated so it is never negative.
    pub jitter_ms: f64,
    /// Distribution of the jitter offset around `delay_ms`.
    pub jitter: JitterDist,
    /// Dependence of successive jitter draws, `ρ` in [0, 1] (tc's delay `CORRELATION`, as a
    /// fraction instead of a percentage). 0: independent draws. What `ρ` means depends on
    /// `delay_correlation_model`. Has no effect without jitter.
    pub delay_correlation: f64,
    /// How `delay_correlation` couples successive draws: `"copula"` (default) keeps the
    /// jitter distribution exactly, `"netem"` reproduces the kernel's approximation (which
    /// shrinks the spread).
    pub delay_correlation_model: DelayCorrelation,
    /// Loss model applied to every message that finds the link up.
    pub loss: LossConfig,
    /// `false`: release order is kept FIFO even with jitter (release time =
    /// max(own, previous release), as Linux netem does with a rate). `true`: each message is
    /// released at its own time, so a later message may overtake an earlier one.
    /// A rate limit serializes messages, so with a rate the order is FIFO either way.
    pub reorder: bool,
    /// Probability in [0, 1] that a message that survived loss is sent twice; the copy takes
    /// its own delay draw and is counted in `LinkStats::duplicated`.
    pub duplicate: f64,
    /// Probability in [0, 1] that a message (each copy drawn separately) is delivered with one
    /// bit of its payload flipped (tc's `corrupt`). netem cannot see the bytes of a generic
    /// payload, so the verdict ([`crate::Verdict::Corrupted`]) and the delivery
    /// ([`crate::Delivered::corrupt`]) name the bit, drawn uniformly among the `8·size_bytes`
    /// bits of the offered size; the caller flips it ([`crate::BitFlip::apply`]). A message
    /// offered with `size_bytes == 0` is never corrupted.
    pub corrupt: f64,
    /// Message rate limit, msgs/s (> 0): each message occupies the link `1/rate` seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_msgs_per_s: Option<f64>,
    /// Byte rate limit, bytes/s (> 0): a message of `b` bytes occupies the link `b/rate` s.
    /// With both rates set, a message occupies the link for the longer of the two times.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_bytes_per_s: Option<f64>,
    /// Most messages a new one may find ahead of it in the rate stage: offered before it
    /// and not yet released (being serialized, waiting, or still delayed on the way: the
    /// stage serializes in offer order, crate docs stage 7); beyond it the new one is
    /// dropped with reason `RateLimit`. Needs a rate.
    /// `None`: the stage is bounded only by the link's queue capacity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub queue_limit: Option<usize>,
    /// Windows during which the link is down: everything offered is dropped (`Outage`).
    pub outages: Vec<OutageWindow>,
    /// Periodic on/off pattern; during the off part everything offered is dropped (`Outage`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intermittent: Option<Intermittent>,
}

/// Shape of the random jitter added to `delay_ms`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JitterDist {
    /// Offset uniform in `[-jitter_ms, +jitter_ms]`, truncated at `-delay_ms`.
    #[default]
    Uniform,
    /// Offset normal with σ = `jitter_ms`, truncated to `±NORMAL_JITTER_SIGMAS·σ` and at
    /// `-delay_ms` (by redrawing, so the shape inside the bounds is kept).
    Normal,
    /// tc's `pareto` table: offset `jitter_ms · 4/3 · (X - 3/2)` with `X` Pareto of shape 3
    /// and scale 1, capped at [`crate::dist::PARETO_CAP`]` · jitter_ms` like tc's 16-bit table;
    /// in `[-2/3, 4.0] · jitter_ms`, mean `-0.0329 · jitter_ms`, standard deviation
    /// `0.8209 · jitter_ms` (the cap holds 1.1 % of the draws). Truncated at `-delay_ms`.
    Pareto,
    /// tc's `paretonormal` table: offset `jitter_ms · (0.25 · Z + 0.75 · P)` where `Z` is the
    /// normal quantile (clamped to ±4) and `P` the `pareto` quantile *at the same
    /// probability* (tc sums the two tables entry by entry). Truncated at `-delay_ms`.
    #[serde(rename = "paretonormal", alias = "pareto_normal")]
    ParetoNormal,
}

/// How successive jitter draws are correlated when `delay_correlation > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DelayCorrelation {
    /// Gaussian AR(1) copula: `z_k = ρ z_{k-1} + √(1-ρ²) e_k`, offset = quantile(Φ(z_k)).
    /// The marginal is exactly the configured jitter distribution; `z` has lag-1
    /// correlation `ρ`, the offsets' ranks `(6/π)·asin(ρ/2)`.
    #[default]
    Copula,
    /// Linux netem's approximation (kernel `get_crandom`): `u_k = (1-ρ) v_k + ρ u_{k-1}`,
    /// offset = quantile(u_k). Lag-1 correlation of `u` is `ρ`, but the marginal is
    /// distorted: the variance of `u` shrinks by `(1-ρ)/(1+ρ)`, so the jitter's spread does
    /// too. For comparison with tc-netem only.
    Netem,
}

/// How successive loss decisions of `bernoulli` loss are correlated when `correlation > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossCorrelation {
    /// Two-state Markov chain that keeps the loss rate `p`:
    /// `P(lost | previous lost) = p + ρ(1-p)`, `P(lost | previous kept) = p(1-ρ)`.
    /// Lag-1 correlation of the loss indicators is exactly `ρ`; mean loss burst
    /// `1/((1-p)(1-ρ))` messages, mean gap `1/(p(1-ρ))`.
    #[default]
    Markov,
    /// Linux netem's `loss random P CORR`: lost iff `u_k <= p` with the kernel's correlated
    /// uniform `u_k = (1-ρ) v_k + ρ u_{k-1}`. Distorted: `u_k` crowds around 1/2, so for
    /// `p < 1/2` the long-run loss rate is *below* `p` (p = 0.1 loses 1.75 % at ρ = 0.25
    /// and 0.11 % at ρ = 0.5; p = 0.3 at ρ = 0.5 loses 12.9 %; see
    /// [`LossConfig::mean_loss`]), and the loss indicators' correlation is not `ρ`.
    /// For comparison with tc-netem only.
    Netem,
}

/// Loss model, written in TOML as e.g. `loss = { model = "bernoulli", p = 0.01 }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum LossConfig {
    /// No loss.
    #[default]
    None,
    /// Each message is lost with probability `p` (tc's `loss random P [CORR]`);
    /// independently when `correlation` is 0 (the default), else coupled to the previous
    /// message as `correlation_model` says.
    Bernoulli {
        /// Loss probability in [0, 1].
        p: f64,
        /// Dependence on the previous message, `ρ` in [0, 1] (tc's `CORR`, as a fraction).
        #[serde(default)]
        correlation: f64,
        /// `"markov"` (default: keeps the rate `p`) or `"netem"` (the kernel's distorted form).
        #[serde(default)]
        correlation_model: LossCorrelation,
    },
    /// Two-state Markov chain (Good/Bad), starting in Good. For each message that reaches the
    /// loss stage: it is lost with the current state's loss probability, then the state moves.
    GilbertElliott {
        /// Probability in [0, 1] of moving Good -> Bad after a message.
        p_good_to_bad: f64,
        /// Probability in [0, 1] of moving Bad -> Good after a message.
        p_bad_to_good: f64,
        /// Loss probability in [0, 1] while Good.
        loss_good: f64,
        /// Loss probability in [0, 1] while Bad.
        loss_bad: f64,
    },
    /// tc's 4-state Markov model (`loss state p13 [p31 [p32 [p23 [p14]]]]`, Salsano et al.,
    /// "GI" model; kernel `loss_4state`). States: 1 received in a gap, 2 received in a burst,
    /// 3 lost in a burst, 4 isolated loss in a gap; the chain starts in 1, moves once per
    /// message reaching the loss stage, and the message is lost iff the new state is 3 or 4.
    /// Transitions: 1->3 `p13`, 1->4 `p14`, 1->1 the rest; 2->3 `p23`, 2->2 the rest;
    /// 3->1 `p31`, 3->2 `p32`, 3->3 the rest; 4->1 always. Omitted parameters take tc's
    /// defaults: `p31 = 1 - p13`, `p32 = 0`, `p23 = 1`, `p14 = 0` (with all defaults the
    /// model is Bernoulli loss with rate `p13`). Probabilities are fractions, not percent.
    FourState {
        /// Probability in [0, 1] of 1 -> 3 (a burst starts).
        p13: f64,
        /// Probability in [0, 1] of 3 -> 1 (the burst ends); default `1 - p13`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p31: Option<f64>,
        /// Probability in [0, 1] of 3 -> 2 (a received message inside the burst); default 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p32: Option<f64>,
        /// Probability in [0, 1] of 2 -> 3 (loss again inside the burst); default 1.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p23: Option<f64>,
        /// Probability in [0, 1] of 1 -> 4 (an isolated loss); default 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p14: Option<f64>,
    },
}

/// The five transition probabilities of [`LossConfig::FourState`] with tc's defaults
/// filled in (see there for the states).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourStateParams {
    /// 1 -> 3.
    pub p13: f64,
    /// 3 -> 1.
    pub p31: f64,
    /// 3 -> 2.
    pub p32: f64,
    /// 2 -> 3.
    pub p23: f64,
    /// 1 -> 4.
    pub p14: f64,
}

impl FourStateParams {
    /// Long-run probability of each state `[π1, π2, π3, π4]` for the chain started in
    /// state 1. For an irreducible chain the balance equations give
    /// `π ∝ (1, p13·p32/(p31·p23), p13/p31, p14)`; chains that leave state 1 for good
    /// (`p31 = 0`) or get stuck in state 2 (`p23 = 0`) are handled by their limits.
    pub fn stationary(&self) -> [f64; 4] {
        let FourStateParams {
            p13,
            p31,
            p32,
            p23,
            p14,
        } = *self;
        let normalise = |w: [f64; 4]| {
            let sum: f64 = w.iter().sum();
            w.map(|x| x / sum)
        };
        if p13 == 0.0 {
            // 2 and 3 are never reached: 1 <-> 4 only.
            return normalise([1.0, 0.0, 0.0, p14]);
        }
        let reach_2 = p32 > 0.0;
        if reach_2 && p23 == 0.0 {
            // 2 is absorbing and reached with probability 1.
            return [0.0, 1.0, 0.0, 0.0];
        }
        if p31 == 0.0 {
            // Once in 3, the chain stays in {2, 3}.
            return if reach_2 {
                normalise([0.0, p32, p23, 0.0])
            } else {
                [0.0, 0.0, 1.0, 0.0]
            };
        }
        let pi2 = if reach_2 {
            p13 * p32 / (p31 * p23)
        } else {
            0.0
        };
        normalise([1.0, pi2, p13 / p31, p14])
    }
}

impl LossConfig {
    /// Independent loss with probability `p` (no correlation), as `{ model = "bernoulli", p }`.
    pub const fn bernoulli(p: f64) -> Self {
        LossConfig::Bernoulli {
            p,
            correlation: 0.0,
            correlation_model: LossCorrelation::Markov,
        }
    }

    /// The 4-state model's parameters with tc's defaults filled in; `None` for other models.
    pub fn four_state(&self) -> Option<FourStateParams> {
        match *self {
            LossConfig::FourState {
                p13,
                p31,
                p32,
                p23,
                p14,
            } => Some(FourStateParams {
                p13,
                p31: p31.unwrap_or(1.0 - p13),
                p32: p32.unwrap_or(0.0),
                p23: p23.unwrap_or(1.0),
                p14: p14.unwrap_or(0.0),
            }),
            _ => None,
        }
    }

    /// Long-run fraction of messages lost, in [0, 1]. For Gilbert-Elliott this is the
    /// stationary mean `π_G·loss_good + π_B·loss_bad` with `π_B = p_gb / (p_gb + p_bg)`;
    /// a chain that never leaves Good (`p_gb = 0`) loses `loss_good`. For the 4-state model
    /// it is `π3 + π4` ([`FourStateParams::stationary`]). Correlated Bernoulli keeps `p`
    /// with the `markov` form; with the `netem` form it is `P(u <= p)` under the stationary
    /// law of the kernel's correlated uniform, computed numerically (below `p` for `p < 1/2`).
    pub fn mean_loss(&self) -> f64 {
        match *self {
            LossConfig::None => 0.0,
            LossConfig::Bernoulli {
                p,
                correlation,
                correlation_model,
            } => match correlation_model {
                LossCorrelation::Markov => p,
                LossCorrelation::Netem if correlation == 0.0 => p,
                LossCorrelation::Netem => netem_correlated_loss_rate(p, correlation),
            },
            LossConfig::FourState { .. } => {
                let pi = self.four_state().expect("a four-state model").stationary();
                pi[2] + pi[3]
            }
            LossConfig::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                if p_good_to_bad == 0.0 {
                    return loss_good;
                }
                let pi_bad = p_good_to_bad / (p_good_to_bad + p_bad_to_good);
                (1.0 - pi_bad) * loss_good + pi_bad * loss_bad
            }
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        match *self {
            LossConfig::None => Ok(()),
            LossConfig::Bernoulli { p, correlation, .. } => {
                check_probability("loss.p", p)?;
                check_probability("loss.correlation", correlation)
            }
            LossConfig::FourState {
                p13,
                p31,
                p32,
                p23,
                p14,
            } => {
                check_probability("loss.p13", p13)?;
                for (field, v) in [
                    ("loss.p31", p31),
                    ("loss.p32", p32),
                    ("loss.p23", p23),
                    ("loss.p14", p14),
                ] {
                    if let Some(v) = v {
                        check_probability(field, v)?;
                    }
                }
                let q = self.four_state().expect("a four-state model");
                if q.p13 + q.p14 > 1.0 {
                    return Err(ConfigError::new(
                        "loss.p14",
                        format!(
                            "must be <= 1 - p13 = {} (state 1's probabilities add up to at most 1)",
                            1.0 - q.p13
                        ),
                        q.p14,
                    ));
                }
                if q.p31 + q.p32 > 1.0 {
                    return Err(ConfigError::new(
                        "loss.p32",
                        format!(
                            "must be <= 1 - p31 = {} (state 3's probabilities add up to at most 1)",
                            1.0 - q.p31
                        ),
                        q.p32,
                    ));
                }
                Ok(())
            }
            LossConfig::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                check_probability("loss.p_good_to_bad", p_good_to_bad)?;
                check_probability("loss.p_bad_to_good", p_bad_to_good)?;
                check_probability("loss.loss_good", loss_good)?;
                check_probability("loss.loss_bad", loss_bad)
            }
        }
    }
}

/// A window `[start_s, end_s)` of the caller's clock, in seconds, during which the link is down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageWindow {
    /// First instant of the outage, s (finite, >= 0).
    pub start_s: f64,
    /// First instant after the outage, s (> `start_s`; may be `inf` for "never comes back").
    pub end_s: f64,
}

impl OutageWindow {
    /// Whether `t_s` (seconds) lies in `[start_s, end_s)`.
    pub fn contains(&self, t_s: f64) -> bool {
        self.start_s <= t_s && t_s < self.end_s
    }
}

/// Periodic on/off link: up during `[phase_s + k·period_s, phase_s + k·period_s + up_s)` for
/// every integer `k`, down for the rest of each period. All in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intermittent {
    /// Length of one on/off cycle, s (finite, > 0).
    pub period_s: f64,
    /// Up part of each cycle, s (in `[0, period_s]`; `period_s` means always up).
    pub up_s: f64,
    /// Instant at which an up part starts, s (finite; any sign).
    #[serde(default)]
    pub phase_s: f64,
}

/// How close to a boundary of an intermittent link's cycle (as a fraction of the cycle) a
/// time counts as on it: the times of a control grid (`k * dt`, each a few ulps off) then
/// fall in the same part of every cycle, instead of on either side of an edge by rounding.
const CYCLE_EDGE_SLACK: f64 = 1e-9;

impl Intermittent {
    /// Whether the link is in the up part of its cycle at `t_s` (seconds): the cycle's
    /// `[0, up_s)` after each `phase_s + n period_s`, edges to within
    /// [`CYCLE_EDGE_SLACK`] of a cycle; always with `up_s = period_s`, never with 0.
    pub fn is_up(&self, t_s: f64) -> bool {
        if self.up_s >= self.period_s {
            return true;
        }
        let cycles = (t_s - self.phase_s) / self.period_s;
        // In [-slack, 1 - slack): a time a rounding short of a cycle's start is at it.
        let into = cycles - (cycles + CYCLE_EDGE_SLACK).floor();
        into < self.up_s / self.period_s - CYCLE_EDGE_SLACK
    }
}

impl EdgeConfig {
    /// Checks every field; the error names the field (relative to this edge) and the value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_non_negative("delay_ms", self.delay_ms)?;
        check_non_negative("jitter_ms", self.jitter_ms)?;
        check_probability("delay_correlation", self.delay_correlation)?;
        self.loss.validate()?;
        check_probability("duplicate", self.duplicate)?;
        check_probability("corrupt", self.corrupt)?;
        if let Some(r) = self.rate_msgs_per_s {
            check_positive("rate_msgs_per_s", r)?;
        }
        if let Some(r) = self.rate_bytes_per_s {
            check_positive("rate_bytes_per_s", r)?;
        }
        if let Some(limit) = self.queue_limit {
            if limit == 0 {
                return Err(ConfigError::new("queue_limit", "must be >= 1", limit));
            }
            if self.rate_msgs_per_s.is_none() && self.rate_bytes_per_s.is_none() {
                return Err(ConfigError::new(
                    "queue_limit",
                    "needs rate_msgs_per_s or rate_bytes_per_s (it bounds the rate stage)",
                    limit,
                ));
            }
        }
        for (i, w) in self.outages.iter().enumerate() {
            check_non_negative(&format!("outages[{i}].start_s"), w.start_s)?;
            let ends_after_start = w.end_s > w.start_s; // NaN fails
            if !ends_after_start {
                return Err(ConfigError::new(
                    format!("outages[{i}].end_s"),
                    format!("must be > start_s = {}", w.start_s),
                    w.end_s,
                ));
            }
        }
        if let Some(im) = &self.intermittent {
            check_positive("intermittent.period_s", im.period_s)?;
            if !(0.0..=im.period_s).contains(&im.up_s) {
                return Err(ConfigError::new(
                    "intermittent.up_s",
                    format!("must be in [0, period_s = {}]", im.period_s),
                    im.up_s,
                ));
            }
            if !im.phase_s.is_finite() {
                return Err(ConfigError::new(
                    "intermittent.phase_s",
                    "must be finite",
                    im.phase_s,
                ));
            }
        }
        Ok(())
    }
}

/// Long-run loss rate of netem's correlated `loss random p ρ`: `P(u <= p)` where `u` has the
/// stationary law of `u = (1-ρ) v + ρ u'` (`v` uniform, `u'` an independent copy of `u`).
///
/// Its CDF is the fixed point of `F(x) = ∫₀¹ F((x - (1-ρ)v)/ρ) dv
/// = ρ/(1-ρ) · [G(x/ρ) - G((x-1+ρ)/ρ)]` with `G(y) = ∫₀^y F`, iterated on a grid of 4096
/// cells (piecewise-linear `F`, exact prefix integrals), starting from the uniform CDF; each
/// pass shrinks the error by `ρ`, and passes run until `ρⁿ < 1e-9`. For `ρ > 0.999` the sum
/// has over a thousand comparable terms and the normal law with the same mean 1/2 and
/// variance `(1-ρ)/(12(1+ρ))` is used instead. Accurate to about 1e-6. For reports, never
/// on the hot path (it allocates its grid).
pub(crate) fn netem_correlated_loss_rate(p: f64, rho: f64) -> f64 {
    if rho == 0.0 {
        return p;
    }
    if rho >= 1.0 {
        // u never moves from its uniform start.
        return p;
    }
    if rho > 0.999 {
        let sd = ((1.0 - rho) / (12.0 * (1.0 + rho))).sqrt();
        return crate::dist::phi((p - 0.5) / sd);
    }
    const N: usize = 4096;
    let h = 1.0 / N as f64;
    // F at the nodes x_i = i·h, and G (its integral) at the same nodes.
    let mut f: Vec<f64> = (0..=N).map(|i| i as f64 * h).collect();
    let mut g = vec![0.0; N + 1];
    let integral = |g: &[f64], f: &[f64], y: f64| -> f64 {
        if y <= 0.0 {
            return 0.0;
        }
        if y >= 1.0 {
            return g[N] + (y - 1.0);
        }
        let t = y / h;
        let i = (t as usize).min(N - 1);
        let w = t - i as f64;
        // Exact integral of the linear piece from x_i to y.
        let fi = f[i];
        let fy = fi + (f[i + 1] - fi) * w;
        g[i] + 0.5 * (fi + fy) * w * h
    };
    let passes = ((1e-9f64).ln() / rho.ln()).ceil() as usize;
    let scale = rho / (1.0 - rho);
    for _ in 0..passes {
        for i in 1..=N {
            g[i] = g[i - 1] + 0.5 * (f[i - 1] + f[i]) * h;
        }
        let next: Vec<f64> = (0..=N)
            .map(|i| {
                let x = i as f64 * h;
                let hi = integral(&g, &f, x / rho);
                let lo = integral(&g, &f, (x - 1.0 + rho) / rho);
                (scale * (hi - lo)).clamp(0.0, 1.0)
            })
            .collect();
        f = next;
    }
    let t = (p / h).min(N as f64);
    let i = (t as usize).min(N - 1);
    let w = t - i as f64;
    f[i] + (f[i + 1] - f[i]) * w
}
