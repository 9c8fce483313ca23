//! Loss stage: decides, per message that finds the link up, whether it is lost.

pub(crate) mod bernoulli;
pub(crate) mod correlated;
pub(crate) mod four_state;
pub(crate) mod gilbert_elliott;

use rand_chacha::ChaCha8Rng;

use crate::config::LossConfig;
use bernoulli::Bernoulli;
use correlated::CorrelatedBernoulli;
use four_state::FourState;
use gilbert_elliott::GilbertElliott;

/// The configured loss model with its state.
pub(crate) enum LossModel {
    None,
    Bernoulli(Bernoulli),
    Correlated(CorrelatedBernoulli),
    GilbertElliott(GilbertElliott),
    FourState(FourState),
}

impl LossModel {
    /// Builds the model from a validated config; a model with a random start state draws it
    /// from `rng` (the loss stream), so the draws stay a function of the seed.
    pub(crate) fn new(cfg: &LossConfig, rng: &mut ChaCha8Rng) -> Self {
        match *cfg {
            LossConfig::None => LossModel::None,
            LossConfig::Bernoulli {
                p,
                correlation,
                correlation_model,
            } => {
                if correlation == 0.0 {
                    // Exactly the independent draws of before.
                    LossModel::Bernoulli(Bernoulli::new(p))
                } else {
                    LossModel::Correlated(CorrelatedBernoulli::new(
                        p,
                        correlation,
                        correlation_model,
                        rng,
                    ))
                }
            }
            LossConfig::FourState { .. } => {
                LossModel::FourState(FourState::new(cfg.four_state().expect("four-state")))
            }
            LossConfig::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => LossModel::GilbertElliott(GilbertElliott::new(
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            )),
        }
    }

    /// Whether the next message is lost, drawing from `rng` (the loss stage's own stream).
    pub(crate) fn lose(&mut self, rng: &mut ChaCha8Rng) -> bool {
        match self {
            LossModel::None => false,
            LossModel::Bernoulli(b) => b.draw(rng),
            LossModel::Correlated(c) => c.lose(rng),
            LossModel::GilbertElliott(ge) => ge.lose(rng),
            LossModel::FourState(f) => f.lose(rng),
        }
    }
}
