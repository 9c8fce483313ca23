//! Regression bounds near the figures that README.md publishes ("Scenarios"), used by the
//! thesis tests next to their thesis-level bounds.
//!
//! The thesis bounds say that a result reproduces the thesis; these say that it has not
//! got worse than what the README tells a user they will see. The rule everywhere:
//!
//! - an error or a control peak may grow to at most [`WORSE`] times its published value;
//!   a published range over agents is bound agent by agent, each at [`WORSE`] times its
//!   value inside the range (the reference tables next to the tests, measured with
//!   `coop sim` when the bounds were written; debug and release builds agree bit for bit);
//! - a "without IP is much worse" figure bounds the ratio no-IP / IP from below at
//!   [`RATIO_FLOOR`] times the published ratio.
//!
//! A change that moves a result past a bound either is a regression or makes a README
//! figure wrong: fix the change, or re-measure and update the README and the reference.

/// How much worse than published a result may get.
pub const WORSE: f64 = 2.0;

/// How much of a published "without IP is much worse" ratio must remain.
pub const RATIO_FLOOR: f64 = 0.5;

/// `value <= WORSE * published`, naming the figure it guards (`figure`, for example
/// "README: ch5 tail RMS with IP 0.033-0.057 rad, arm 3").
#[track_caller]
pub fn at_most_worse(value: f64, published: f64, figure: &str) {
    let bound = WORSE * published;
    assert!(
        value <= bound,
        "{figure}: {value:.4e} is above the regression bound {bound:.4e} \
         ({WORSE} x the published {published:.4e})"
    );
}

/// `value >= published / WORSE`, for figures bound on both sides (a peak control that
/// drops far below its published value changes the figure as much as one that grows).
#[track_caller]
pub fn at_least_fraction(value: f64, published: f64, figure: &str) {
    let bound = published / WORSE;
    assert!(
        value >= bound,
        "{figure}: {value:.4e} is below the regression bound {bound:.4e} \
         (the published {published:.4e} / {WORSE})"
    );
}

/// Within [`WORSE`] of `published` either way, for a figure that moves the README's text
/// whichever way it goes (a divergence time, an iteration count, a difference between two
/// runs).
#[track_caller]
pub fn near(value: f64, published: f64, figure: &str) {
    at_most_worse(value, published, figure);
    at_least_fraction(value, published, figure);
}

/// A run the README says diverges at `at_s` (its figure `figure`): it stops diverged,
/// within [`WORSE`] of that time either way. Gives the divergence (node, time).
#[track_caller]
pub fn diverges_near<T: std::fmt::Debug>(
    result: Result<T, common::sim::SimError>,
    at_s: f64,
    figure: &str,
) -> common::node::follower::Diverged {
    match result {
        Err(common::sim::SimError::Diverged(d)) => {
            near(d.t, at_s, figure);
            d
        }
        other => panic!("{figure}: the run should diverge, got {other:?}"),
    }
}

/// `without / with >= RATIO_FLOOR * published_ratio`, naming the figure it guards.
#[track_caller]
fn ratio_at_least(without: f64, with: f64, published_ratio: f64, figure: &str) {
    let ratio = without / with;
    let bound = RATIO_FLOOR * published_ratio;
    assert!(
        ratio >= bound,
        "{figure}: without / with IP = {without:.4e} / {with:.4e} = {ratio:.1}, below the \
         regression bound {bound:.1} ({RATIO_FLOOR} x the published ratio {published_ratio:.1})"
    );
}

/// A result published with and without a feature (the IP filter, the NN): `with` may grow
/// to at most [`WORSE`] times its published value, and the advantage `without / with` must
/// keep [`RATIO_FLOOR`] of the published one (`published = (with, without)`).
#[track_caller]
pub fn with_and_without(with: f64, without: f64, published: (f64, f64), figure: &str) {
    at_most_worse(with, published.0, figure);
    ratio_at_least(without, with, published.1 / published.0, figure);
}
