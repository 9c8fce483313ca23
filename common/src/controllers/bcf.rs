//! Chapter 3: distributed neuro-adaptive tracking for unknown Brunovsky agents, with the
//! indicator and smooth switching between the NN control and a robustifying term.

use super::Neighbourhood;
use crate::nn::flnn::{Flnn, FlnnConfig};
use crate::nn::tuning::{bcf_f_rate, bcf_g_rate, BcfTuning};
use nalgebra::{DVector, DVectorView, SVector};
use serde::{Deserialize, Serialize};

/// Design constants of the chapter-3 controller (defaults are example 3.4.1's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcfGains {
    /// Sliding-surface coefficients `lambda_1 .. lambda_{M-1}` of Eq. (3.8); extra entries
    /// beyond M-1 are ignored (example 3.4.2 uses only `lambda_1`).
    pub lambda: Vec<f64>,
    /// Sliding gain `c` of Eq. (3.22) (1/s).
    pub c: f64,
    /// Switching rate `gamma` of Eq. (3.27) (per unit of control).
    pub gamma: f64,
    /// Lower bound `g_lower` for the estimated input gain, Eq. (3.26) (compared with
    /// `g_hat` itself, not its magnitude: see `control`).
    pub g_lower: f64,
    /// Control bound `s` of the indicator, Eq. (3.26). **[choice]**: the thesis does not
    /// give it; about 400 keeps |u| near Fig. 3.7's (THEORY.md 2).
    pub s: f64,
    /// Robustifying gain `mu` of Eq. (3.25).
    pub mu: f64,
    /// Leakage `kappa` of Eqs. (3.31-3.32) (`-kappa F W`, without the `|r|` factor of
    /// chapter 4's e-modification: a sigma-modification).
    pub kappa: f64,
    /// `F = f_gain I`, Eq. (3.31).
    pub f_gain: f64,
    /// `G = g_gain I`, Eq. (3.32).
    pub g_gain: f64,
}

/// The adaptive state of one node: two FLNNs and their output weights.
#[derive(Clone, Debug)]
pub struct BcfAdaptive {
    /// The hidden layers of `f^` and `g^` (both read the own state), stacked
    /// ([`Flnn::stacked`]): `f^`'s neurons first, then `g^`'s, as many each.
    pub net: Flnn,
    /// Output weights `W_f`.
    pub w_f: DVector<f64>,
    /// Output weights `W_g`.
    pub w_g: DVector<f64>,
    rate: DVector<f64>,
}

impl BcfAdaptive {
    /// The nets of `f^` and `g^` for `inputs` states, drawn as `f` and `g` say (of the same
    /// size, or it panics) and stacked, with initial weights `W_f(0) = w_f0 1`,
    /// `W_g(0) = w_g0 1` (example 3.4.1: 0 and 1).
    pub fn new(
        inputs: usize,
        (f, g): (&FlnnConfig, &FlnnConfig),
        (w_f0, w_g0): (f64, f64),
    ) -> Self {
        assert_eq!(f.neurons, g.neurons, "f^ and g^ nets of different sizes");
        let n = f.neurons;
        BcfAdaptive {
            w_f: DVector::from_element(n, w_f0),
            w_g: DVector::from_element(n, w_g0),
            rate: DVector::zeros(n),
            net: Flnn::stacked(inputs, &[*f, *g]),
        }
    }
}

/// What one step computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BcfOutput {
    /// Applied control `u_i`, Eq. (3.27).
    pub u: f64,
    /// Nominal NN control `u_ci`, Eq. (3.21).
    pub u_c: f64,
    /// Robustifying control `u_ri`, Eq. (3.25).
    pub u_r: f64,
    /// Sliding error `r_i`, Eq. (3.8).
    pub r: f64,
    /// `e_{i,1}`, Eq. (3.5).
    pub e1: f64,
    /// Indicator `I_i`, Eq. (3.26).
    pub indicator: f64,
    /// `f^_i`.
    pub f_hat: f64,
    /// `g^_i`.
    pub g_hat: f64,
}

/// The sign function of (3.25): -1, 0 or 1 (`f64::signum` gives 1 at +0, which would
/// apply a robustifying push on the sliding surface itself).
fn sgn(r: f64) -> f64 {
    if r == 0.0 {
        0.0
    } else {
        r.signum()
    }
}

/// Eq. (3.27): smooth switching between `u_c` and `u_r`; continuous at `|u_c| = s`, where
/// both branches give `(u_c + u_r) / 2`.
pub fn switched_control(u_c: f64, u_r: f64, indicator: f64, s: f64, gamma: f64) -> f64 {
    if indicator > 0.5 {
        u_c + 0.5 * (u_r - u_c) * (gamma * (u_c.abs() - s)).exp()
    } else {
        u_r - 0.5 * (u_r - u_c) * (-gamma * (u_c.abs() - s)).exp()
    }
}

/// Eqs. (3.24-3.27) from the estimates `f_hat`, `g_hat`, the auxiliary `nu` and the
/// sliding error `r`: `(u, u_c, u_r, I)`. The certainty-equivalence control `u_c` divides
/// by `g_hat`, which the tuning may bring to 0 or so near it that `u_c` overflows
/// (`g_hat = W_g^T phi_g` turns negative through negative weights): then `u_c` is not finite, `I = 0` (no tuning of `W_g`,
/// [`bcf_g_rate`]) and `u` is the limit of (3.27) as `|u_c|` grows, `u_r` written without
/// the division (`|g_hat| |u_c| = |nu - f_hat|`), instead of NaN. A NaN `g_hat` (NaN
/// weights) stays NaN, and the node's divergence is reported.
///
/// **[choice]** The indicator (3.26) is 1 when `g_hat >= g_lower` (and `|u_c| <= s`),
/// where the thesis writes `|g_hat| >= g_lower`: with `g_hat <= -g_lower` the thesis's
/// reading would apply `u_c` with the input's sign reversed (the true `g_i` is positive);
/// here the robust term `u_r` takes over and `W_g` is not tuned until `g_hat` is back
/// above `g_lower`. The two readings agree whenever `g_hat > -g_lower`, in every run of
/// the thesis's examples.
fn control(gains: &BcfGains, f_hat: f64, g_hat: f64, nu: f64, r: f64) -> (f64, f64, f64, f64) {
    let u_c = (-f_hat + nu) / g_hat;
    let indicator = if g_hat >= gains.g_lower && u_c.abs() <= gains.s {
        1.0
    } else {
        0.0
    };
    if g_hat == 0.0 || u_c.is_infinite() {
        let u_r = gains.mu * ((-f_hat + nu).abs() / gains.g_lower) * sgn(r);
        return (u_r, u_c, u_r, indicator);
    }
    let u_r = gains.mu * (g_hat.abs() / gains.g_lower) * u_c.abs() * sgn(r);
    let u = switched_control(u_c, u_r, indicator, gains.s, gains.gamma);
    (u, u_c, u_r, indicator)
}

/// One control step of node i of order `M`, then one explicit-Euler step of the tuning
/// laws (3.31-3.32) over `dt` (s). `tuning` carries `p_i` and `d_i + b_i` of the graph.
pub fn step<const M: usize>(
    gains: &BcfGains,
    tuning: &BcfTuning,
    x: &SVector<f64, M>,
    nbh: &Neighbourhood,
    ad: &mut BcfAdaptive,
    dt: f64,
) -> BcfOutput {
    // Eq. (3.5) for every order, (3.8) sliding error, (3.22) auxiliary nu.
    let mut e = [0.0; M];
    for (m, em) in e.iter_mut().enumerate() {
        *em = nbh.local_error(m, 0, x[m]);
    }
    let mut r = e[M - 1];
    let mut lambda_e_next = 0.0;
    for m in 0..M - 1 {
        let lambda = gains.lambda.get(m).copied().unwrap_or(0.0);
        r += lambda * e[m];
        lambda_e_next += lambda * e[m + 1];
    }
    let d_plus_b = nbh.total_weight();
    let nu = gains.c * r
        + if d_plus_b > 0.0 {
            lambda_e_next / d_plus_b
        } else {
            0.0
        };

    // Both nets in one pass: phi_f, then phi_g.
    let n = ad.w_f.len();
    let (phi_f, phi_g) = ad.net.features(x.as_slice()).as_slice().split_at(n);
    let (phi_f, phi_g) = (
        DVectorView::from_slice(phi_f, n),
        DVectorView::from_slice(phi_g, n),
    );
    let f_hat = ad.w_f.dot(&phi_f);
    let g_hat = ad.w_g.dot(&phi_g);
    let (u, u_c, u_r, indicator) = control(gains, f_hat, g_hat, nu, r);

    let tuning = BcfTuning {
        d_plus_b,
        ..*tuning
    };
    bcf_f_rate(&tuning, &ad.w_f, &phi_f, r, &mut ad.rate);
    ad.w_f.axpy(dt, &ad.rate, 1.0);
    bcf_g_rate(&tuning, &ad.w_g, &phi_g, (u_c, r, indicator), &mut ad.rate);
    ad.w_g.axpy(dt, &ad.rate, 1.0);

    BcfOutput {
        u,
        u_c,
        u_r,
        r,
        e1: e[0],
        indicator,
        f_hat,
        g_hat,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switching_is_continuous_at_the_bound() {
        let (s, gamma) = (400.0, 0.05);
        for u_r in [-30.0, 0.0, 55.0] {
            let below = switched_control(s - 1e-9, u_r, 1.0, s, gamma);
            let above = switched_control(s + 1e-9, u_r, 0.0, s, gamma);
            assert!((below - above).abs() < 1e-6, "{below} vs {above}");
            assert!((below - 0.5 * (s + u_r)).abs() < 1e-6);
        }
        assert_eq!(sgn(0.0), 0.0);
        assert_eq!((sgn(-2.0), sgn(3.0)), (-1.0, 1.0));
        // Far inside the region the NN control dominates.
        let u = switched_control(10.0, 100.0, 1.0, s, gamma);
        assert!((u - 10.0).abs() < 0.5 * 90.0 * (-19.0f64).exp() + 1e-12);
    }

    /// An estimate `g^` of exactly 0 gives the robust control, finite, and near 0 the same
    /// to rounding.
    #[test]
    fn a_zero_input_gain_estimate_gives_the_robust_control() {
        let gains = BcfGains {
            lambda: vec![1.0],
            c: 1.0,
            gamma: 0.05,
            g_lower: 0.5,
            s: 400.0,
            mu: 2.0,
            kappa: 0.0,
            f_gain: 1.0,
            g_gain: 1.0,
        };
        let (f_hat, nu, r) = (1.0, 4.0, -0.5);
        let (u, u_c, u_r, indicator) = control(&gains, f_hat, 0.0, nu, r);
        assert!(u_c.is_infinite() && indicator == 0.0);
        assert_eq!((u, u_r), (-12.0, -12.0), "mu |nu - f^| / g_lower sgn(r)");
        let (near, ..) = control(&gains, f_hat, 1e-12, nu, r);
        assert!((near - u).abs() < 1e-9, "{near}");
        // So near 0 that u_c overflows: the same limit.
        assert_eq!(control(&gains, f_hat, 1e-310, nu, r).0, u);
        assert_eq!(
            control(&gains, nu, 0.0, nu, r).0,
            0.0,
            "0 / 0: no robust push"
        );
        assert!(
            control(&gains, f_hat, f64::NAN, nu, r).0.is_nan(),
            "NaN shows"
        );
    }
}
