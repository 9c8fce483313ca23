//! Chapters 4-5: L2 neuro-adaptive tracking of a standard mechanical PCH system through
//! the generalised canonical transformation, with the information-preserving (IP) filter;
//! and, without the NN, the nominal PCH tracking law. Chapter 5 applies the same law per
//! node with the NLSR (5.8) as the desired trajectory.
//!
//! Error coordinates (4.49-4.63): `q~ = q - q_d`, `p~ = p - M(q) q_d'`,
//! `H~ = p~^T M^-1 p~ / 2 + V~(q~)`, `y~ = M^-1 p~ = q' - q_d'`. The control
//! `u = M q_d'' + C(q, q_d') q_d' + D q_d' + dV/dq - dV~/dq~ + u~` (with a state-dependent
//! dissipation, such as the AUV's drag, `R(q, q_d') q_d'` for `D q_d'`) turns the plant into the
//! error PCH system (4.59) `p~' = -dH~/dq~ + (J2 - D) y~ + u~`, `J2 = N^T - N`,
//! `N = d(M(q) q_d')/dq`, with (4.11, 4.25, 4.26)
//! `u~ = -C y~ + theta`, `theta = -K dH~/dx~ - g^+ Z g F^`, `K dH~/dx~ = (1/2)(1/gamma^2 + h^T h) y~`;
//! the nominal law (5.18-5.19) is `u~ = -C y~` (no L2 term, no NN).
//! For `Z = [[0, z I], [z I, I]]`: `g^+ Z g = I` and the IP-filtered error is
//! `r = g^T Z dH~/dx~ = y~ + z dH~/dq~`; `Z = I` ("without IP") gives `r = y~`.
//! Along solutions with exact parameters and no disturbance
//! `H~' = -y~^T (D + C + K + M_dot(q, q_d')/2) y~` (THEORY.md 3: `H~` depends on time
//! through `M(q)`, and the last term is `-y~^T C(q, q_d') y~`), non-increasing whenever the
//! damping terms dominate `-M_dot(q, q_d')/2` (they do in every shipped scenario).

use crate::models::Mechanical;
use crate::nn::flnn::{Flnn, FlnnConfig};
use crate::nn::tuning::ip_rate;
use crate::sample::MAX_DIM;
use nalgebra::{DVector, DVectorView, SVector};
use serde::{Deserialize, Serialize};

/// The L2 penalty weight `h` of the performance output `z = h y~`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum L2Penalty {
    /// `h^T h = |q~|^2`, as in example 4.6.1 (`h = q - q_d`). **[choice]** For several
    /// joints the thesis (4.24, 5.40) calls `h` a weighting matrix and sets `h = q - q_d`;
    /// read as one row `q~^T`, `h^T h` would be the outer product `q~ q~^T`. The scalar
    /// `|q~|^2` times the identity is used: the same for one joint, and for the two-link
    /// arm within about 1 % of the L2 damping `K = (I / gamma^2 + h^T h) / 2`, where
    /// `1 / gamma^2 = 100` dominates.
    PositionError,
    /// A constant weight `h^T h = w^2`.
    Constant(f64),
}

/// Design constants of the PCH tracking law, declared once for scenarios.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PchGains {
    /// Shaped-potential stiffness `Kp` per joint (diagonal): generalised force per unit
    /// of its coordinate (N m/rad for a revolute joint, N/m for a position).
    pub kp: Vec<f64>,
    /// Damping injection `C` per joint (diagonal): generalised force per unit of its
    /// velocity (N m s/rad for a revolute joint, N s/m for a position).
    pub c: Vec<f64>,
    /// L2 attenuation level `gamma` of (4.26).
    pub gamma_l2: f64,
    /// L2 penalty weight `h`.
    pub l2_penalty: L2Penalty,
    /// Use the information-preserving filter `Z = [[0, zI], [zI, I]]` (true) or `Z = I`.
    pub ip_filter: bool,
    /// Off-diagonal block `z` of the IP filter `Z` (4.6.1: 0.5; 4.6.2 and 5.6: 0.25).
    pub z: f64,
}

/// Gains of the nominal distributed PCH controller (5.18-5.19): potential shaping and
/// output feedback `u~ = -C y~` only, no L2 term and no NN.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NominalPchGains {
    /// Shaped-potential stiffness `Kp` per joint (diagonal): generalised force per unit
    /// of its coordinate (N m/rad for a revolute joint, N/m for a position).
    pub kp: Vec<f64>,
    /// Output feedback `C` per joint (diagonal): generalised force per unit of its
    /// velocity (N m s/rad for a revolute joint, N s/m for a position).
    pub c: Vec<f64>,
}

/// The gains resolved to fixed size for an `N`-DOF system.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PchLaw<const N: usize> {
    /// `Kp` diagonal.
    pub kp: SVector<f64, N>,
    /// `C` diagonal.
    pub c: SVector<f64, N>,
    /// L2 design (4.26): attenuation `gamma` and penalty `h`; `None` for the nominal law.
    pub l2: Option<(f64, L2Penalty)>,
    /// Effective `z`: the gains' `z` with the IP filter, 0 without (and for the nominal law).
    pub z_eff: f64,
}

fn per_joint<const N: usize>(name: &str, v: &[f64]) -> Result<SVector<f64, N>, String> {
    match v.len() {
        1 => Ok(SVector::from_element(v[0])),
        n if n == N => Ok(SVector::from_column_slice(v)),
        n => Err(format!("{name} has {n} entries; give 1 or {N}")),
    }
}

impl<const N: usize> PchLaw<N> {
    /// The L2 neuro-adaptive law; a single `kp`/`c` value is used for every joint.
    pub fn new(g: &PchGains) -> Result<Self, String> {
        Ok(PchLaw {
            kp: per_joint("kp", &g.kp)?,
            c: per_joint("c", &g.c)?,
            l2: Some((g.gamma_l2, g.l2_penalty)),
            z_eff: if g.ip_filter { g.z } else { 0.0 },
        })
    }

    /// The nominal law (5.18-5.19).
    pub fn nominal(g: &NominalPchGains) -> Result<Self, String> {
        Ok(PchLaw {
            kp: per_joint("kp", &g.kp)?,
            c: per_joint("c", &g.c)?,
            l2: None,
            z_eff: 0.0,
        })
    }
}

/// Desired trajectory at one instant: `q_d`, `q_d'`, `q_d''`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<const N: usize> {
    /// `q_d`.
    pub q: SVector<f64, N>,
    /// `q_d'`.
    pub v: SVector<f64, N>,
    /// `q_d''`.
    pub a: SVector<f64, N>,
}

/// NN part of the law: one FLNN per input channel and its tuning constants.
#[derive(Clone, Debug)]
pub struct PchAdaptive {
    /// The hidden layers of every input channel's net, stacked ([`Flnn::stacked`]):
    /// channel `k`'s features are neurons `k n .. (k + 1) n` of one evaluation, `n` the
    /// neurons per net.
    pub net: Flnn,
    /// Output weights per channel (`n` each).
    pub w: Vec<DVector<f64>>,
    /// `Gamma = gamma_gain I` of (4.17).
    pub gamma_gain: f64,
    /// e-modification `kappa` of (4.17).
    pub kappa: f64,
    /// Feed `q_d''` into the NN input `x_N` (thesis) or not (see THEORY.md 4: in the
    /// sampled distributed loop it makes the closed loop ill-posed).
    pub include_reference_acceleration: bool,
    rate: DVector<f64>,
}

impl PchAdaptive {
    /// NN of one net per input channel, drawn as `nets` say (all of the same size, or it
    /// panics) and stacked, reading `x_N` with or without `q_d''` (`include_acc`), with
    /// zero initial weights (`W(0) = 0` in every example).
    pub fn new(nets: &[FlnnConfig], gamma_gain: f64, kappa: f64, include_acc: bool) -> Self {
        let neurons = nets.first().map_or(0, |c| c.neurons);
        assert!(
            nets.iter().all(|c| c.neurons == neurons),
            "channel nets of different sizes"
        );
        PchAdaptive {
            w: vec![DVector::zeros(neurons); nets.len()],
            net: Flnn::stacked(Self::input_len(nets.len(), include_acc), nets),
            gamma_gain,
            kappa,
            include_reference_acceleration: include_acc,
            rate: DVector::zeros(neurons),
        }
    }

    /// Inputs of each net for `N` joints: `x_N = [q~, y~, q_d, q_d' (, q_d'')]`.
    /// **[choice]** The thesis's `[x~, x~', x_d, x_d', x_d'']` (4.15, 5.35) read with `x`
    /// the configuration, each an `N`-vector; `x = (q, p)` would double every part.
    pub fn input_len(n: usize, include_acc: bool) -> usize {
        n * if include_acc { 5 } else { 4 }
    }

    /// Frobenius norm of all output weights.
    pub fn weight_norm(&self) -> f64 {
        self.w.iter().map(|w| w.norm_squared()).sum::<f64>().sqrt()
    }
}

/// What one step computed (all in the error coordinates above).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PchOutput<const N: usize> {
    /// Applied generalised force `u`.
    pub u: SVector<f64, N>,
    /// `u~`, the input of the error system.
    pub u_err: SVector<f64, N>,
    /// `q~`.
    pub q_err: SVector<f64, N>,
    /// `y~ = q' - q_d'`.
    pub y_err: SVector<f64, N>,
    /// IP-filtered error `r` of (4.17).
    pub r: SVector<f64, N>,
    /// `dH~/dq~`.
    pub dh_dq: SVector<f64, N>,
    /// `H~`.
    pub h_err: f64,
    /// NN output `F^` (0 without NN).
    pub f_hat: SVector<f64, N>,
}

/// One step of the law for the nominal model `model` at state `(q, v)` and reference
/// `reference`; with `adaptive` the NN is evaluated and tuned by (4.17) over `dt` (s).
pub fn step<const N: usize, P: Mechanical<N>>(
    law: &PchLaw<N>,
    model: &P,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    reference: &Reference<N>,
    adaptive: Option<&mut PchAdaptive>,
    dt: f64,
) -> PchOutput<N> {
    evaluate(law, model, (q, v), reference, adaptive, Some(dt))
}

/// The law's output at `(q, v)` for `reference`, the NN evaluated with its present
/// weights and, with `tune_dt = Some(dt)`, tuned by (4.17) over `dt` (s) afterwards; with
/// `None` the weights stay as they are (a trial, as the simultaneous NLSR solution
/// iterates it, [`crate::node::Node::acceleration_under`]).
pub fn evaluate<const N: usize, P: Mechanical<N>>(
    law: &PchLaw<N>,
    model: &P,
    (q, v): (&SVector<f64, N>, &SVector<f64, N>),
    reference: &Reference<N>,
    adaptive: Option<&mut PchAdaptive>,
    tune_dt: Option<f64>,
) -> PchOutput<N> {
    let q_err = q - reference.q;
    let y_err = v - reference.v;
    let inertia = model.inertia(q);
    let mass = inertia.mass;
    // dH~/dq~ = dV~/dq~ + d/dq (p~^T M^-1 p~ / 2) = Kp q~ + shaped - (y~^T dM/dq_k y~) / 2.
    let (shaped, shaped_grad) = model.shaped_potential(&q_err);
    let grad_v_err = law.kp.component_mul(&q_err) + shaped_grad;
    let dh_dq = grad_v_err - inertia.quadratic_partials(&y_err, &y_err) * 0.5;
    let h_err = 0.5 * (y_err.transpose() * mass * y_err)[0]
        + 0.5 * q_err.dot(&law.kp.component_mul(&q_err))
        + shaped;
    let k_l2 = match law.l2 {
        None => 0.0,
        Some((gamma, penalty)) => {
            let hth = match penalty {
                L2Penalty::PositionError => q_err.norm_squared(),
                L2Penalty::Constant(w) => w * w,
            };
            0.5 * (1.0 / (gamma * gamma) + hth)
        }
    };
    let r = y_err + dh_dq * law.z_eff;

    let mut f_hat = SVector::<f64, N>::zeros();
    if let Some(ad) = adaptive {
        let mut input = [0.0; 5 * MAX_DIM];
        let groups = [&q_err, &y_err, &reference.q, &reference.v, &reference.a];
        let used = if ad.include_reference_acceleration {
            5
        } else {
            4
        };
        for (g, vec) in groups.iter().take(used).enumerate() {
            input[g * N..(g + 1) * N].copy_from_slice(vec.as_slice());
        }
        let x_n = &input[..used * N];
        let r_norm = r.norm();
        // Every channel's net in one pass, then each channel's slice of the features.
        let features = ad.net.features(x_n).as_slice();
        let n = ad.rate.len();
        for (k, (w, phi)) in ad.w.iter_mut().zip(features.chunks_exact(n)).enumerate() {
            let phi = DVectorView::from_slice(phi, n);
            f_hat[k] = w.dot(&phi);
            if let Some(dt) = tune_dt {
                ip_rate(w, &phi, r[k], r_norm, ad.gamma_gain, ad.kappa, &mut ad.rate);
                w.axpy(dt, &ad.rate, 1.0);
            }
        }
    }

    let u_err = -law.c.component_mul(&y_err) - y_err * k_l2 - f_hat;
    let u = mass * reference.a
        + inertia.coriolis(&reference.v, &reference.v)
        + model.dissipation(q, &reference.v)
        + model.potential_gradient(q)
        - grad_v_err
        + u_err;
    PchOutput {
        u,
        u_err,
        q_err,
        y_err,
        r,
        dh_dq,
        h_err,
        f_hat,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::rk4_step;
    use crate::models::two_link::{TwoLink, TwoLinkParams};
    use crate::models::MechState;
    use nalgebra::{Matrix2, Vector2};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn arm() -> TwoLink {
        TwoLink(TwoLinkParams {
            m1: 1.0,
            m2: 1.0,
            a1: 1.0,
            a2: 1.0,
            d1: 1.0,
            d2: 1.0,
        })
    }

    fn law(ip: bool) -> PchLaw<2> {
        PchLaw::new(&PchGains {
            kp: vec![20.0],
            c: vec![20.0],
            gamma_l2: 0.1,
            l2_penalty: L2Penalty::PositionError,
            ip_filter: ip,
            z: 0.25,
        })
        .unwrap()
    }

    fn v2(rng: &mut ChaCha8Rng, s: f64) -> Vector2<f64> {
        Vector2::new(rng.random_range(-s..s), rng.random_range(-s..s))
    }

    /// The plant under the law has exactly the `p~'` that the error system (4.59)
    /// prescribes, on random states and references.
    #[test]
    fn law_realises_the_error_pch_system_4_59() {
        let m = arm();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let (q, v) = (v2(&mut rng, 3.0), v2(&mut rng, 3.0));
            let reference = Reference {
                q: v2(&mut rng, 3.0),
                v: v2(&mut rng, 3.0),
                a: v2(&mut rng, 3.0),
            };
            let out = step(&law(true), &m, &q, &v, &reference, None, 1e-3);
            // Plant side: p~ = M(q)(q' - q_d'), p~' = M_dot(q') y~ + M (q'' - q_d'').
            let acc = m.acceleration(&q, &v, &out.u);
            let p_err_dot =
                m.mass_derivative(&q, &v) * out.y_err + m.mass(&q) * (acc - reference.a);
            // Error-system side (4.59): -dH~/dq~ + (J2 - D) y~ + u~, J2 = N^T - N.
            let mut n_mat = Matrix2::zeros();
            for k in 0..2 {
                n_mat.set_column(k, &(m.mass_partial(&q, k) * reference.v));
            }
            let j2 = n_mat.transpose() - n_mat;
            let want = -out.dh_dq + (j2 - m.damping()) * out.y_err + out.u_err;
            let err = (p_err_dot - want).norm();
            assert!(err < 1e-9 * (1.0 + want.norm()), "mismatch {err}");
        }
    }

    /// With exact parameters and no disturbance, `H~` never increases along a closed-loop
    /// solution, its dissipation matrix `D + C + K + M_dot(q, q_d')/2` staying positive.
    #[test]
    fn closed_loop_error_energy_is_non_increasing() {
        let m = arm();
        let law = law(true);
        let reference = |t: f64| Reference {
            q: Vector2::new(t.sin(), t.cos()),
            v: Vector2::new(t.cos(), -t.sin()),
            a: Vector2::new(-t.sin(), -t.cos()),
        };
        let mut x = MechState {
            q: Vector2::new(1.0, 0.0),
            v: Vector2::new(0.0, 0.0),
        };
        let dt = 1e-3;
        let mut h_prev = f64::INFINITY;
        let mut h0 = None;
        for k in 0..10_000 {
            let t = k as f64 * dt;
            let out = step(&law, &m, &x.q, &x.v, &reference(t), None, dt);
            assert!(
                out.h_err <= h_prev + 1e-9,
                "H~ rose at t = {t}: {h_prev} -> {}",
                out.h_err
            );
            let k_l2 = 0.5 * (1.0 / 0.01 + out.q_err.norm_squared());
            let m_dot_d = m.mass_derivative(&x.q, &reference(t).v);
            let dissipation = m.damping()
                + Matrix2::from_diagonal(&law.c)
                + Matrix2::identity() * k_l2
                + m_dot_d * 0.5;
            assert!(dissipation.symmetric_eigenvalues().min() > 0.0);
            h_prev = out.h_err;
            h0.get_or_insert(out.h_err);
            // Exact law, control held over the step.
            x = rk4_step(t, &x, dt, |tt, s: &MechState<2>| {
                let o = step(&law, &m, &s.q, &s.v, &reference(tt), None, dt);
                MechState {
                    q: s.v,
                    v: m.acceleration(&s.q, &s.v, &o.u),
                }
            });
        }
        // Overdamped: (D + C + K) / Kp ~ 3.5 s, so 10 s removes well over 90 % of H~(0).
        let h0 = h0.unwrap();
        assert!(h_prev < 0.1 * h0, "H~ only fell from {h0} to {h_prev}");
    }

    /// The rate of `H~` along the closed loop (exact parameters, no disturbance) is
    /// `-y~^T (D + C + K + M_dot(q, q_d')/2) y~` (THEORY.md 3), on random states: `H~`
    /// differenced along the vector field `(q', q'', 1)` at `(q, q', t)` matches it, and
    /// not the rate with the other sign of the `M_dot` term.
    #[test]
    fn error_energy_rate_has_the_mass_derivative_term_of_theory_3() {
        let m = arm();
        let law = law(true);
        let reference = |t: f64| Reference {
            q: Vector2::new(t.sin(), (2.0 * t).cos()),
            v: Vector2::new(t.cos(), -2.0 * (2.0 * t).sin()),
            a: Vector2::new(-t.sin(), -4.0 * (2.0 * t).cos()),
        };
        let energy = |q: &Vector2<f64>, v: &Vector2<f64>, t: f64| {
            step(&law, &m, q, v, &reference(t), None, 1e-3).h_err
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut err, mut err_flipped) = (0.0f64, 0.0f64);
        for _ in 0..200 {
            let (q, v, t) = (
                v2(&mut rng, 3.0),
                v2(&mut rng, 3.0),
                rng.random_range(0.0..6.0),
            );
            let out = step(&law, &m, &q, &v, &reference(t), None, 1e-3);
            let a = m.acceleration(&q, &v, &out.u);
            let h = 1e-6;
            let along = (energy(&(q + v * h), &(v + a * h), t + h)
                - energy(&(q - v * h), &(v - a * h), t - h))
                / (2.0 * h);
            let k_l2 = 0.5 * (1.0 / 0.01 + out.q_err.norm_squared());
            let damping = m.damping() + Matrix2::from_diagonal(&law.c) + Matrix2::identity() * k_l2;
            let m_dot = m.mass_derivative(&q, &reference(t).v) * 0.5;
            let y = out.y_err;
            let rate = |d: Matrix2<f64>| -(y.transpose() * d * y)[0];
            let scale = 1.0 + along.abs();
            err = err.max((along - rate(damping + m_dot)).abs() / scale);
            err_flipped = err_flipped.max((along - rate(damping - m_dot)).abs() / scale);
        }
        assert!(err < 1e-6, "relative error {err}");
        assert!(
            err_flipped > 1e-3,
            "the other sign fits too ({err_flipped})"
        );
    }

    #[test]
    fn without_ip_r_is_the_velocity_error() {
        let m = arm();
        let reference = Reference {
            q: Vector2::new(0.5, 0.1),
            v: Vector2::zeros(),
            a: Vector2::zeros(),
        };
        let (q, v) = (Vector2::new(0.0, 0.0), Vector2::new(0.2, -0.3));
        let no_ip = step(&law(false), &m, &q, &v, &reference, None, 1e-3);
        assert_eq!(no_ip.r, no_ip.y_err);
        let ip = step(&law(true), &m, &q, &v, &reference, None, 1e-3);
        assert!((ip.r - (ip.y_err + ip.dh_dq * 0.25)).norm() < 1e-15);
    }
}
