//! Two-link horizontal planar arm (thesis 4.6.2, 5.6): no gravity, `G = I2`,
//! `D = diag(d1, d2)`.

use super::{solve_mass, Inertia, Mechanical};
use crate::math::sin_cos;
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// Parameters of the two-link arm (Table 4.2 / 5.1 nominal values: 1 kg, 1 m, 1 N s/m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoLinkParams {
    /// Link masses, kg.
    pub m1: f64,
    /// Link 2 mass, kg.
    pub m2: f64,
    /// Link lengths, m.
    pub a1: f64,
    /// Link 2 length, m.
    pub a2: f64,
    /// Joint viscous damping, N m s/rad.
    pub d1: f64,
    /// Joint 2 viscous damping, N m s/rad.
    pub d2: f64,
}

/// The arm with given parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoLink(pub TwoLinkParams);

impl TwoLink {
    /// The entries of `M(q)` and `dM/dq_2` from `cos q2` and `sin q2`:
    /// `M = [[m11, m12], [m12, m2 a2^2]]` with `m11 = (m1 + m2) a1^2 + m2 a2^2 + 2 m2 a1 a2 c2`,
    /// `m12 = m2 a2^2 + m2 a1 a2 c2`; `dM/dq_1 = 0`, `dM/dq_2 = s [[2, 1], [1, 0]]` with
    /// `s = -m2 a1 a2 sin q2`.
    #[inline]
    fn mass_and_partial(&self, (sin_q2, cos_q2): (f64, f64)) -> (Matrix2<f64>, Matrix2<f64>) {
        let TwoLinkParams { m1, m2, a1, a2, .. } = self.0;
        let m11 = (m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2.0 * m2 * a1 * a2 * cos_q2;
        let m12 = m2 * a2 * a2 + m2 * a1 * a2 * cos_q2;
        let s = -m2 * a1 * a2 * sin_q2;
        (
            Matrix2::new(m11, m12, m12, m2 * a2 * a2),
            Matrix2::new(2.0 * s, s, s, 0.0),
        )
    }
}

impl Mechanical<2> for TwoLink {
    fn mass(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        self.mass_and_partial(sin_cos(q[1])).0
    }

    fn mass_partial(&self, q: &Vector2<f64>, k: usize) -> Matrix2<f64> {
        if k == 0 {
            return Matrix2::zeros();
        }
        self.mass_and_partial(sin_cos(q[1])).1
    }

    /// One [`sin_cos`] of `q2` for `M` and both partials.
    #[inline]
    fn inertia(&self, q: &Vector2<f64>) -> Inertia<2> {
        let (mass, partial) = self.mass_and_partial(sin_cos(q[1]));
        Inertia {
            mass,
            partials: [Matrix2::zeros(), partial],
        }
    }

    /// The generic `M^-1 (tau - C(q, q') q' - D q')` in closed form: with
    /// `h = m2 a1 a2 sin q2` the Christoffel-symbol force is
    /// `C(q, q') q' = (-h (2 q1' q2' + q2'^2), h q1'^2)` (no gravity on the horizontal arm).
    #[inline]
    fn acceleration(&self, q: &Vector2<f64>, v: &Vector2<f64>, tau: &Vector2<f64>) -> Vector2<f64> {
        let (sin_q2, cos_q2) = sin_cos(q[1]);
        let (mass, _) = self.mass_and_partial((sin_q2, cos_q2));
        let TwoLinkParams {
            m2, a1, a2, d1, d2, ..
        } = self.0;
        let h = m2 * a1 * a2 * sin_q2;
        let rhs = Vector2::new(
            tau[0] + h * (2.0 * v[0] * v[1] + v[1] * v[1]) - d1 * v[0],
            tau[1] - h * v[0] * v[0] - d2 * v[1],
        );
        solve_mass(&mass, &rhs).unwrap_or_else(|| Vector2::from_element(f64::NAN))
    }

    fn potential(&self, _q: &Vector2<f64>) -> f64 {
        0.0
    }

    fn potential_gradient(&self, _q: &Vector2<f64>) -> Vector2<f64> {
        Vector2::zeros()
    }

    fn damping(&self) -> Matrix2<f64> {
        Matrix2::new(self.0.d1, 0.0, 0.0, self.0.d2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{checks, MechState};

    fn arm(d: f64) -> TwoLink {
        TwoLink(TwoLinkParams {
            m1: 2.0,
            m2: 2.0,
            a1: 1.1,
            a2: 0.9,
            d1: d,
            d2: d,
        })
    }

    #[test]
    fn derivatives_match_finite_differences() {
        checks::mass_partials_match_differences(&arm(1.0), Vector2::new(0.3, -1.1));
        checks::potential_gradient_matches_differences(&arm(1.0), Vector2::new(0.3, -1.1));
    }

    #[test]
    fn energy_balance() {
        let x0 = MechState {
            q: Vector2::new(1.0, 0.5),
            v: Vector2::new(0.3, -2.0),
        };
        checks::energy_is_conserved_without_input(&arm(0.0), x0);
        checks::energy_is_conserved_without_input(&arm(2.5), x0);
    }

    /// The overridden `inertia` and `acceleration` agree with the trait's generic forms
    /// built from `mass` and `mass_partial` alone.
    #[test]
    fn closed_forms_match_the_generic_christoffel_forms() {
        struct Generic(TwoLink);
        impl Mechanical<2> for Generic {
            fn mass(&self, q: &Vector2<f64>) -> Matrix2<f64> {
                self.0.mass(q)
            }
            fn mass_partial(&self, q: &Vector2<f64>, k: usize) -> Matrix2<f64> {
                self.0.mass_partial(q, k)
            }
            fn potential(&self, q: &Vector2<f64>) -> f64 {
                self.0.potential(q)
            }
            fn potential_gradient(&self, q: &Vector2<f64>) -> Vector2<f64> {
                self.0.potential_gradient(q)
            }
            fn damping(&self) -> Matrix2<f64> {
                self.0.damping()
            }
        }
        let a = arm(1.7);
        let g = Generic(a);
        for i in 0..50 {
            let x = i as f64 * 0.37;
            let q = Vector2::new(x.sin() * 3.0, (1.3 * x).cos() * 3.0);
            let v = Vector2::new((0.7 * x).cos() * 4.0, (2.1 * x).sin() * 4.0);
            let tau = Vector2::new(x - 5.0, 2.0 - x * x / 10.0);
            assert_eq!(a.inertia(&q), g.inertia(&q));
            let (fast, generic) = (a.acceleration(&q, &v, &tau), g.acceleration(&q, &v, &tau));
            assert!(
                (fast - generic).norm() <= 1e-12 * (1.0 + generic.norm()),
                "{fast} vs {generic}"
            );
        }
    }

    #[test]
    fn coriolis_makes_m_dot_minus_2c_skew() {
        let a = arm(1.0);
        let q = Vector2::new(0.2, 0.7);
        let v = Vector2::new(-0.4, 1.3);
        // x^T (M_dot - 2 C(q, v)) x = 0 for every x.
        for x in [Vector2::new(1.0, 0.0), Vector2::new(0.3, -2.0)] {
            let s = (x.transpose() * a.mass_derivative(&q, &v) * x)[0]
                - 2.0 * x.dot(&a.coriolis(&q, &v, &x));
            assert!(s.abs() < 1e-12, "{s}");
        }
    }
}
