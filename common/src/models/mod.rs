//! Plant models. True ("plant") and nominal ("controller") parameters are separate
//! values of the same parameter struct, so model uncertainty (Tables 4.1, 4.2, 5.1) is a
//! scenario setting.
//!
//! Two families, one trait each:
//! - [`Brunovsky`]: unknown higher-order systems in Brunovsky canonical form (chapter 3),
//!   `x_m' = x_{m+1}`, `x_M' = f(x, t) + g(x, t) u`; integrators are the case `f = 0, g = 1`.
//! - [`Mechanical`]: fully actuated standard mechanical PCH systems (4.49),
//!   `H = p^T M^-1(q) p / 2 + V(q)`, integrated in Euler-Lagrange form
//!   `M q'' + C(q, q') q' + D q' + dV/dq = G (u + xi)` with `p = M q'`.
//!
//! [`linear_pch`] holds generic linear PCH systems `x' = (J - R) Q x + g u` (thesis 2.3);
//! [`dc_motor`] writes the DC motor's PCH model in the Brunovsky form of its speed.

pub mod auv;
pub mod bcf_ex1;
pub mod cart_pole;
pub mod dc_motor;
pub mod integrator;
pub mod linear_pch;
pub mod mass_spring_damper;
pub mod pendulum;
pub mod two_link;

use nalgebra::{SMatrix, SVector};

/// Gravitational acceleration used by the thesis examples, m/s^2.
pub const GRAVITY: f64 = 9.8;

/// A single-input system in Brunovsky canonical form of order `M` (thesis 3.2).
pub trait Brunovsky<const M: usize>: Send + Sync {
    /// Drift `f(x, t)` of the last state equation.
    fn f(&self, x: &SVector<f64, M>, t: f64) -> f64;
    /// Input gain `g(x, t) > 0` of the last state equation.
    fn g(&self, x: &SVector<f64, M>, t: f64) -> f64;

    /// `x'` under input `u` and disturbance `xi`, which enters the last state equation
    /// directly, not through `g` (thesis 3.1): `x_M' = f(x, t) + g(x, t) u + xi`.
    #[inline]
    fn derivative_with_disturbance(
        &self,
        x: &SVector<f64, M>,
        t: f64,
        u: f64,
        xi: f64,
    ) -> SVector<f64, M> {
        let mut dx = SVector::<f64, M>::zeros();
        for m in 0..M - 1 {
            dx[m] = x[m + 1];
        }
        dx[M - 1] = self.f(x, t) + self.g(x, t) * u + xi;
        dx
    }
}

/// A fully actuated standard mechanical system with `N` degrees of freedom (4.49).
pub trait Mechanical<const N: usize>: Send + Sync {
    /// Inertia matrix `M(q)` (kg m^2 or kg).
    fn mass(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// `dM/dq_k` (per rad or per m).
    fn mass_partial(&self, q: &SVector<f64, N>, k: usize) -> SMatrix<f64, N, N>;
    /// Potential energy `V(q)`, J.
    fn potential(&self, q: &SVector<f64, N>) -> f64;
    /// `dV/dq`, N m or N.
    fn potential_gradient(&self, q: &SVector<f64, N>) -> SVector<f64, N>;
    /// Dissipation `D` of `R = diag(0, D)` (N m s/rad or N s/m): the linear part of
    /// [`Mechanical::dissipation`].
    fn damping(&self) -> SMatrix<f64, N, N>;

    /// The dissipative generalised force at `(q, q')`, `R(q, q') q'` with `q'^T R q' >= 0`
    /// (N or N m): `D q'` for the linear dissipation of most examples; the AUV's
    /// quadratic drag `J^-T D(nu) nu` depends on the state.
    #[inline]
    fn dissipation(&self, _q: &SVector<f64, N>, v: &SVector<f64, N>) -> SVector<f64, N> {
        self.damping() * v
    }
    /// Extra term of the error potential `V~(q~)` beyond `q~^T Kp q~ / 2`, and its
    /// gradient: zero except where the thesis shapes it (the pendulum's (4.66)).
    fn shaped_potential(&self, _q_err: &SVector<f64, N>) -> (f64, SVector<f64, N>) {
        (0.0, SVector::zeros())
    }

    /// `M(q)` together with every `dM/dq_k`, the configuration-dependent part of the
    /// Euler-Lagrange terms, evaluated once so that `M_dot`, `C(q, a) b` and `q''` at the
    /// same `q` share it. Override where the entries share costly factors (the two-link
    /// arm's `cos q2`, `sin q2`).
    #[inline]
    fn inertia(&self, q: &SVector<f64, N>) -> Inertia<N> {
        Inertia {
            mass: self.mass(q),
            partials: std::array::from_fn(|k| self.mass_partial(q, k)),
        }
    }

    /// `M_dot(v) = sum_k v_k dM/dq_k`.
    fn mass_derivative(&self, q: &SVector<f64, N>, v: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.inertia(q).mass_derivative(v)
    }

    /// `C(q, a) b` with the Christoffel-symbol Coriolis matrix, see [`Inertia::coriolis`].
    fn coriolis(
        &self,
        q: &SVector<f64, N>,
        a: &SVector<f64, N>,
        b: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.inertia(q).coriolis(a, b)
    }

    /// `q''` under generalised force `tau` (input plus disturbance, `G = I`), from (4.49)
    /// in Euler-Lagrange form: `M q'' = tau - C(q, q') q' - R(q, q') q' - dV/dq`; NaN when
    /// `M(q)` is singular.
    #[inline]
    fn acceleration(
        &self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let inertia = self.inertia(q);
        let rhs =
            tau - inertia.coriolis(v, v) - self.dissipation(q, v) - self.potential_gradient(q);
        inertia
            .solve(&rhs)
            .unwrap_or_else(|| SVector::from_element(f64::NAN))
    }

    /// Hamiltonian `H = q'^T M q' / 2 + V(q)` (J), written with the velocity.
    fn energy(&self, q: &SVector<f64, N>, v: &SVector<f64, N>) -> f64 {
        0.5 * (v.transpose() * self.mass(q) * v)[0] + self.potential(q)
    }
}

/// `M(q)` and its partial derivatives `dM/dq_k` at one configuration `q`, from which the
/// velocity-dependent terms of (4.49) follow without evaluating the model again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia<const N: usize> {
    /// Inertia matrix `M(q)` (kg m^2 or kg).
    pub mass: SMatrix<f64, N, N>,
    /// `partials[k] = dM/dq_k` (per rad or per m).
    pub partials: [SMatrix<f64, N, N>; N],
}

impl<const N: usize> Inertia<N> {
    /// `M_dot(v) = sum_k v_k dM/dq_k`.
    #[inline]
    pub fn mass_derivative(&self, v: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut md = SMatrix::<f64, N, N>::zeros();
        for (p, vk) in self.partials.iter().zip(v.iter()) {
            md += p * *vk;
        }
        md
    }

    /// `(b^T (dM/dq_k) a)_k`; with `a = b = y` the gradient in `q` of `y^T M(q) y` at
    /// fixed `y`.
    #[inline]
    pub fn quadratic_partials(&self, a: &SVector<f64, N>, b: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from_fn(|k, _| (b.transpose() * self.partials[k] * a)[0])
    }

    /// `C(q, a) b` with the Christoffel-symbol Coriolis matrix,
    /// `(C(q,a) b)_i = (M_dot(a) b + M_dot(b) a)_i / 2 - b^T (dM/dq_i) a / 2`;
    /// `C(q, v) v` is the Coriolis/centrifugal force and `M' - 2C` is skew.
    #[inline]
    pub fn coriolis(&self, a: &SVector<f64, N>, b: &SVector<f64, N>) -> SVector<f64, N> {
        (self.mass_derivative(a) * b + self.mass_derivative(b) * a) * 0.5
            - self.quadratic_partials(a, b) * 0.5
    }

    /// `M(q)^-1 rhs`: closed forms for one and two degrees of freedom (every mechanical
    /// example of the thesis), Gaussian elimination with partial pivoting otherwise.
    /// `None` when `M(q)` is singular to working precision: `M = 0` for one DOF,
    /// `|det M| <= 1e-14 (|m00 m11| + |m01 m10|)` for two, a pivot below `1e-14 max|M_ij|`
    /// beyond ([`crate::linalg::solve`]).
    #[inline]
    pub fn solve(&self, rhs: &SVector<f64, N>) -> Option<SVector<f64, N>> {
        solve_mass(&self.mass, rhs)
    }
}

/// `m^-1 rhs` for an inertia matrix `m`, see [`Inertia::solve`].
#[inline]
pub(crate) fn solve_mass<const N: usize>(
    m: &SMatrix<f64, N, N>,
    rhs: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    match N {
        1 => (m[0] != 0.0).then(|| rhs / m[0]),
        2 => {
            // Cramer's rule; singular when the determinant cancels to working precision.
            let (a, b, c, d) = (m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
            let det = a * d - b * c;
            if det.abs() <= 1e-14 * ((a * d).abs() + (b * c).abs()) {
                return None;
            }
            let mut x = SVector::<f64, N>::zeros();
            x[0] = (d * rhs[0] - b * rhs[1]) / det;
            x[1] = (a * rhs[1] - c * rhs[0]) / det;
            Some(x)
        }
        _ => crate::linalg::solve(m, rhs),
    }
}

/// Position and velocity of a mechanical system, the state RK4 integrates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MechState<const N: usize> {
    /// Generalised positions `q` (rad or m).
    pub q: SVector<f64, N>,
    /// Generalised velocities `q'` (rad/s or m/s).
    pub v: SVector<f64, N>,
}

impl<const N: usize> crate::integration::OdeState for MechState<N> {
    #[inline]
    fn add_scaled(&self, k: &Self, h: f64) -> Self {
        MechState {
            q: self.q + k.q * h,
            v: self.v + k.v * h,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix1, Matrix2, Matrix3, Vector1, Vector2, Vector3};

    fn inertia<const N: usize>(mass: SMatrix<f64, N, N>) -> Inertia<N> {
        Inertia {
            mass,
            partials: [SMatrix::zeros(); N],
        }
    }

    /// The closed forms agree with Gaussian elimination and detect singular matrices.
    #[test]
    fn closed_form_solves_match_elimination() {
        let m2 = Matrix2::new(4.0, 1.5, 1.5, 1.0);
        let b2 = Vector2::new(0.3, -2.0);
        let x2 = inertia(m2).solve(&b2).unwrap();
        assert!((x2 - crate::linalg::solve(&m2, &b2).unwrap()).norm() < 1e-15);
        assert!((m2 * x2 - b2).norm() < 1e-14);
        assert!(inertia(Matrix2::new(1.0, 2.0, 2.0, 4.0))
            .solve(&b2)
            .is_none());
        assert!(inertia(Matrix2::zeros()).solve(&b2).is_none());
        let x1 = inertia(Matrix1::new(2.0))
            .solve(&Vector1::new(3.0))
            .unwrap();
        assert_eq!(x1[0], 1.5);
        assert!(inertia(Matrix1::new(0.0))
            .solve(&Vector1::new(3.0))
            .is_none());
        let m3 = Matrix3::new(2.0, 0.5, 0.0, 0.5, 3.0, 0.2, 0.0, 0.2, 1.0);
        let b3 = Vector3::new(1.0, 2.0, 3.0);
        assert!((m3 * inertia(m3).solve(&b3).unwrap() - b3).norm() < 1e-14);
    }
}

#[cfg(test)]
pub(crate) mod checks {
    //! Shared numerical checks of model derivatives.
    use super::*;

    /// Central difference of `f` along `q_k`, step 1e-6.
    fn central<const N: usize, T>(
        q: SVector<f64, N>,
        k: usize,
        f: impl Fn(&SVector<f64, N>) -> T,
    ) -> T
    where
        T: std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>,
    {
        let h = 1e-6;
        let (mut qp, mut qm) = (q, q);
        qp[k] += h;
        qm[k] -= h;
        (f(&qp) - f(&qm)) / (2.0 * h)
    }

    /// Compares each `dM/dq_k` with central differences of `M`.
    pub fn mass_partials_match_differences<const N: usize>(
        m: &dyn Mechanical<N>,
        q: SVector<f64, N>,
    ) {
        for k in 0..N {
            let err = (central(q, k, |x| m.mass(x)) - m.mass_partial(&q, k)).norm();
            assert!(err < 1e-6, "dM/dq_{k} off by {err}");
        }
    }

    /// Compares `dV/dq` with central differences of `V`.
    pub fn potential_gradient_matches_differences<const N: usize>(
        m: &dyn Mechanical<N>,
        q: SVector<f64, N>,
    ) {
        for k in 0..N {
            let fd = central(q, k, |x| m.potential(x));
            assert!((fd - m.potential_gradient(&q)[k]).abs() < 1e-6);
        }
    }

    /// Unforced, undamped motion conserves energy; with damping it decreases.
    pub fn energy_is_conserved_without_input<const N: usize>(
        m: &dyn Mechanical<N>,
        x0: MechState<N>,
    ) {
        let e0 = m.energy(&x0.q, &x0.v);
        let mut x = x0;
        let zero = SVector::<f64, N>::zeros();
        for _ in 0..2000 {
            x = crate::integration::rk4_step(0.0, &x, 1e-3, |_, s: &MechState<N>| MechState {
                q: s.v,
                v: m.acceleration(&s.q, &s.v, &zero),
            });
        }
        let e1 = m.energy(&x.q, &x.v);
        if m.damping().norm() == 0.0 {
            assert!((e1 - e0).abs() < 1e-6 * (1.0 + e0.abs()), "{e0} -> {e1}");
        } else {
            assert!(e1 <= e0 + 1e-9, "damped energy grew {e0} -> {e1}");
        }
    }
}
