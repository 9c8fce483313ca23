//! Weight-update laws as pure functions: each returns `W^'` (per second) from the current
//! weights and signals; the caller integrates it (explicit Euler over one control period).

use nalgebra::{DVector, DVectorView};

/// The constants of the chapter-3 tuning laws for one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BcfTuning {
    /// `p_i` of the graph Lyapunov vector (Lemma 3.1).
    pub p_i: f64,
    /// `d_i + b_i`.
    pub d_plus_b: f64,
    /// `F = f_gain I`.
    pub f_gain: f64,
    /// `G = g_gain I`.
    pub g_gain: f64,
    /// Leakage `kappa` of (3.31-3.32) (a sigma-modification: no `|r|` factor).
    pub kappa: f64,
}

/// Eq. (3.31): `W_f' = -F phi_f r p_i (d_i + b_i) - kappa F W_f` with `F = f_gain I`.
pub fn bcf_f_rate(
    c: &BcfTuning,
    w: &DVector<f64>,
    phi: &DVectorView<f64>,
    r: f64,
    out: &mut DVector<f64>,
) {
    let a = -c.f_gain * r * c.p_i * c.d_plus_b;
    for k in 0..w.len() {
        out[k] = a * phi[k] - c.kappa * c.f_gain * w[k];
    }
}

/// Eq. (3.32): `W_g' = -I_i [G phi_g u_c r p_i (d_i + b_i) + kappa G W_g]` with `G = g_gain I`.
/// `indicator` is `I_i` (1 or 0): tuning stops while the robustifying term is in charge,
/// whatever `u_c` is then (infinite when `g^ = 0`: the rate is 0, not `0 x inf`).
pub fn bcf_g_rate(
    c: &BcfTuning,
    w: &DVector<f64>,
    phi: &DVectorView<f64>,
    (u_c, r, indicator): (f64, f64, f64),
    out: &mut DVector<f64>,
) {
    if indicator == 0.0 {
        out.fill(0.0);
        return;
    }
    let a = c.g_gain * u_c * r * c.p_i * c.d_plus_b;
    for k in 0..w.len() {
        out[k] = -(a * phi[k] + c.kappa * c.g_gain * w[k]);
    }
}

/// Eq. (4.17): IP-filtered e-modification law for one input channel,
/// `W^' = Gamma phi r_k - kappa Gamma |r| W^` with `Gamma = gamma_gain I`, where `r_k` is this
/// channel's component of `r = g^T Z dH~/dx~` and `|r|` the Euclidean norm of all of `r`.
pub fn ip_rate(
    w: &DVector<f64>,
    phi: &DVectorView<f64>,
    r_k: f64,
    r_norm: f64,
    gamma_gain: f64,
    kappa: f64,
    out: &mut DVector<f64>,
) {
    for k in 0..w.len() {
        out[k] = gamma_gain * (phi[k] * r_k - kappa * r_norm * w[k]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ip_rate_moves_the_output_towards_r() {
        // F^ = W^T phi grows along r: dF^/dt = phi^T W^' = Gamma |phi|^2 r_k at W = 0.
        let w = DVector::zeros(3);
        let phi = DVector::from_vec(vec![0.5, -0.2, 0.1]);
        let mut out = DVector::zeros(3);
        ip_rate(&w, &phi.as_view(), 2.0, 2.0, 10.0, 0.001, &mut out);
        assert!((phi.dot(&out) - 10.0 * phi.norm_squared() * 2.0).abs() < 1e-12);
    }

    #[test]
    fn e_modification_leaks_towards_zero() {
        let w = DVector::from_element(2, 1.0);
        let phi = DVector::zeros(2);
        let mut out = DVector::zeros(2);
        ip_rate(&w, &phi.as_view(), 0.0, 3.0, 10.0, 0.1, &mut out);
        assert!(out.iter().all(|v| (*v + 3.0).abs() < 1e-12));
        let c = BcfTuning {
            p_i: 1.0,
            d_plus_b: 1.0,
            f_gain: 2.0,
            g_gain: 1.0,
            kappa: 0.5,
        };
        bcf_f_rate(&c, &w, &phi.as_view(), 1.0, &mut out);
        assert!(out.iter().all(|v| (*v + 1.0).abs() < 1e-12));
    }

    #[test]
    fn g_tuning_stops_when_the_indicator_is_off() {
        let w = DVector::from_element(2, 1.0);
        let phi = DVector::from_element(2, 0.5);
        let mut out = DVector::from_element(2, 9.0);
        let c = BcfTuning {
            p_i: 1.0,
            d_plus_b: 2.0,
            f_gain: 1.0,
            g_gain: 1.0,
            kappa: 0.001,
        };
        bcf_g_rate(&c, &w, &phi.as_view(), (3.0, 1.0, 0.0), &mut out);
        assert!(out.iter().all(|v| *v == 0.0));
        bcf_g_rate(&c, &w, &phi.as_view(), (f64::INFINITY, 1.0, 0.0), &mut out);
        assert!(out.iter().all(|v| *v == 0.0), "{out}");
        bcf_g_rate(&c, &w, &phi.as_view(), (3.0, 1.0, 1.0), &mut out);
        assert!(out.iter().all(|v| (*v + (3.0 + 0.001)).abs() < 1e-12));
    }
}
