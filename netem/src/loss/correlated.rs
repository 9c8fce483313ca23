//! Correlated Bernoulli loss (`loss random P CORR`): each message lost with probability `p`,
//! coupled to the previous decision either by a two-state Markov chain that keeps the rate
//! `p` or by the kernel's correlated uniform (which does not).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::LossCorrelation;
use crate::correlation::NetemUniform;

/// State of a correlated Bernoulli loss stage.
pub(crate) enum CorrelatedBernoulli {
    /// `P(lost | prev lost) = p + ρ(1-p)`, `P(lost | prev kept) = p(1-ρ)`; the first message
    /// (no previous one) is lost with probability `p`, so the chain is stationary from the
    /// start. One uniform draw per message.
    Markov {
        after_loss: f64,
        after_keep: f64,
        p: f64,
        prev: Option<bool>,
    },
    /// Lost iff the kernel's correlated uniform is `<= p` (tc: `loss >= get_crandom()`).
    Netem { p: f64, u: NetemUniform },
}

impl CorrelatedBernoulli {
    /// `p`, `rho` validated probabilities; the netem form draws its start state from `rng`.
    pub(crate) fn new(p: f64, rho: f64, model: LossCorrelation, rng: &mut ChaCha8Rng) -> Self {
        match model {
            LossCorrelation::Markov => CorrelatedBernoulli::Markov {
                after_loss: p + rho * (1.0 - p),
                after_keep: p * (1.0 - rho),
                p,
                prev: None,
            },
            LossCorrelation::Netem => CorrelatedBernoulli::Netem {
                p,
                u: NetemUniform::new(rho, rng),
            },
        }
    }

    /// Whether this message is lost.
    pub(crate) fn lose(&mut self, rng: &mut ChaCha8Rng) -> bool {
        match self {
            CorrelatedBernoulli::Markov {
                after_loss,
                after_keep,
                p,
                prev,
            } => {
                let q = match *prev {
                    None => *p,
                    Some(true) => *after_loss,
                    Some(false) => *after_keep,
                };
                let lost = rng.random::<f64>() < q;
                *prev = Some(lost);
                lost
            }
            CorrelatedBernoulli::Netem { p, u } => *p > 0.0 && u.next_uniform(rng) <= *p,
        }
    }
}
