//! A 6-DOF autonomous underwater vehicle (thesis 4.7) as a standard mechanical PCH system
//! in earth-fixed coordinates.
//!
//! Fossen's model (*Handbook of Marine Craft Hydrodynamics and Motion Control*, 2011,
//! ch. 7): position and Euler angles `eta = (x, y, z, phi, theta, psi)` in the NED frame
//! (m, rad; z down), body velocities `nu = (u, v, w, p, q, r)` (m/s, rad/s),
//! `eta' = J(eta) nu` with `J = diag(R(Theta), T(Theta))` (zyx convention), and
//! `M nu' + C(nu) nu + D(nu) nu + g(eta) = tau` with `M = M_RB + M_A` constant, symmetric
//! and positive definite (rigid body plus added mass). The Hamiltonian is
//! `H = nu^T M nu / 2 + V(eta)` (the thesis writes `nu^T M nu / 2`; `V` holds the
//! restoring forces `g(eta)` of weight and buoyancy).
//!
//! Written with `q = eta`, the kinetic energy is `q'^T M_eta(q) q' / 2` with
//! `M_eta = J^-T M J^-1`, and Lagrange's equations in `q` are the body-frame equations
//! above with the generalised force `tau_eta = J^-T tau` (Fossen 2011, 7.5; Sagatun and
//! Fossen 1991): the vehicle is then a [`Mechanical`] system (4.49) like the arms, its
//! Coriolis and centripetal terms, added-mass ones included, the Christoffel terms of
//! `M_eta(q)`. The dissipation is the quadratic drag, `R(q, q') q' = J^-T D(nu) nu`,
//! `D(nu) = diag(d_u |u|, d_v |v|, d_w |w|, d_p |p|, d_q |q|, d_r |r|)`, so that
//! `H' = q'^T tau_eta - nu^T D(nu) nu <= q'^T tau_eta`. The input is `tau_eta` (the body
//! force and moment the thrusters and fins make is `J^T tau_eta`): the thesis's fully
//! actuated `G = I`. Euler angles are singular at `theta = +-90 deg`; a survey vehicle
//! stays far from it.
//!
//! The coefficients are those of REMUS 100 (Prestero 2001, see [`AuvParams::remus100`]);
//! the origin of the body frame is the centre of buoyancy.

use super::{Inertia, Mechanical};
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// An AUV's mass, inertia, hydrostatics, added mass and drag. Every entry is a magnitude
/// (>= 0); where SNAME's hydrodynamic derivative is negative the field is its negation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuvParams {
    /// Mass `m`, kg.
    pub mass: f64,
    /// Weight `W = m g`, N.
    pub weight: f64,
    /// Buoyancy `B`, N.
    pub buoyancy: f64,
    /// Roll inertia `I_xx` about the origin, kg m^2.
    pub ixx: f64,
    /// Pitch inertia `I_yy`, kg m^2.
    pub iyy: f64,
    /// Yaw inertia `I_zz`, kg m^2.
    pub izz: f64,
    /// Centre of gravity below the centre of buoyancy (body z, down), m.
    pub zg: f64,
    /// Surge added mass `-X_u'`, kg.
    pub added_u: f64,
    /// Sway added mass `-Y_v'`, kg.
    pub added_v: f64,
    /// Heave added mass `-Z_w'`, kg.
    pub added_w: f64,
    /// Roll added inertia `-K_p'`, kg m^2.
    pub added_p: f64,
    /// Pitch added inertia `-M_q'`, kg m^2.
    pub added_q: f64,
    /// Yaw added inertia `-N_r'`, kg m^2.
    pub added_r: f64,
    /// Sway-yaw added mass `Y_r' = N_v'`, kg m (enters `M_A` as `-Y_r'`).
    pub added_vr: f64,
    /// Heave-pitch added mass `-Z_q' = -M_w'`, kg m (the heave-pitch entry of `M_A`).
    pub added_wq: f64,
    /// Surge drag `-X_u|u|`, kg/m.
    pub drag_u: f64,
    /// Sway cross-flow drag `-Y_v|v|`, kg/m.
    pub drag_v: f64,
    /// Heave cross-flow drag `-Z_w|w|`, kg/m.
    pub drag_w: f64,
    /// Roll drag `-K_p|p|`, kg m^2/rad^2.
    pub drag_p: f64,
    /// Pitch cross-flow drag `-M_q|q|`, kg m^2/rad^2.
    pub drag_q: f64,
    /// Yaw cross-flow drag `-N_r|r|`, kg m^2/rad^2.
    pub drag_r: f64,
}

impl AuvParams {
    /// REMUS 100, from T. Prestero, *Verification of a six-degree of freedom simulation
    /// model for the REMUS autonomous underwater vehicle*, MSc thesis, MIT/WHOI, 2001:
    /// - mass 30.51 kg, W = 299 N, B = 306 N, `I_xx = 0.177`, `I_yy = I_zz = 3.45` kg m^2,
    ///   `z_g = 1.96 cm` below the centre of buoyancy (Table 4.1, 4.2);
    /// - added mass `X_u' = -0.93` kg, `Y_v' = Z_w' = -35.5` kg, `K_p' = -0.0704`,
    ///   `M_q' = N_r' = -4.88` kg m^2, `Y_r' = N_v' = 1.93`, `Z_q' = M_w' = -1.93` kg m
    ///   (Table 4.4 and appendix B);
    /// - drag `X_u|u| = -1.62` kg/m (Table 4.3), cross-flow `Z_w|w| = -131` kg/m,
    ///   `M_q|q| = -188`, `N_r|r| = -94` kg m^2/rad^2, roll `K_p|p| = -1.30e-3`
    ///   kg m^2/rad^2 (Table 4.5). `Y_v|v|` is taken equal to `Z_w|w|` (-131 kg/m): the
    ///   hull is axisymmetric and the cross-flow integral gives one value for both planes
    ///   (the appendix's table prints -1.31e3 for `Y_v|v|`, ten times its `Z_w|w|`).
    ///
    /// Left out: the drag couplings (`M_w|w|`, `N_v|v|`, `Y_r|r|`, `Z_q|q|`) and the body
    /// and fin lift terms (`Y_uv`, `Z_uq`, ...), which are not dissipative, and the fins
    /// and propeller themselves: the input is the generalised force.
    pub fn remus100() -> AuvParams {
        AuvParams {
            mass: 30.51,
            weight: 299.0,
            buoyancy: 306.0,
            ixx: 0.177,
            iyy: 3.45,
            izz: 3.45,
            zg: 0.0196,
            added_u: 0.93,
            added_v: 35.5,
            added_w: 35.5,
            added_p: 0.0704,
            added_q: 4.88,
            added_r: 4.88,
            added_vr: 1.93,
            added_wq: 1.93,
            drag_u: 1.62,
            drag_v: 131.0,
            drag_w: 131.0,
            drag_p: 1.30e-3,
            drag_q: 188.0,
            drag_r: 94.0,
        }
    }

    /// The same vehicle with its added mass and drag removed: the rigid body and its
    /// hydrostatics only, what a controller knows without hydrodynamic identification
    /// (the nominal model of section 4.7's NN-based canonical transformation).
    pub fn rigid_body(&self) -> AuvParams {
        AuvParams {
            mass: self.mass,
            weight: self.weight,
            buoyancy: self.buoyancy,
            ixx: self.ixx,
            iyy: self.iyy,
            izz: self.izz,
            zg: self.zg,
            ..AuvParams::default()
        }
    }

    /// `M = M_RB + M_A` in the body frame (origin at the centre of buoyancy, CG at
    /// `(0, 0, z_g)`): `M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]]`.
    pub fn mass_matrix(&self) -> Matrix6<f64> {
        let (m, zg) = (self.mass, self.zg);
        let mut a = Matrix6::zeros();
        a[(0, 0)] = m + self.added_u;
        a[(1, 1)] = m + self.added_v;
        a[(2, 2)] = m + self.added_w;
        a[(3, 3)] = self.ixx + self.added_p;
        a[(4, 4)] = self.iyy + self.added_q;
        a[(5, 5)] = self.izz + self.added_r;
        // -m S(r_g) with r_g = (0, 0, z_g): surge-pitch and sway-roll couplings.
        a[(0, 4)] = m * zg;
        a[(4, 0)] = m * zg;
        a[(1, 3)] = -m * zg;
        a[(3, 1)] = -m * zg;
        // M_A = -[hydrodynamic derivatives]: Y_r' = N_v' > 0, Z_q' = M_w' < 0.
        a[(1, 5)] = -self.added_vr;
        a[(5, 1)] = -self.added_vr;
        a[(2, 4)] = self.added_wq;
        a[(4, 2)] = self.added_wq;
        a
    }
}

/// The vehicle with given parameters, `M` assembled once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Auv {
    params: AuvParams,
    mass: Matrix6<f64>,
}

/// `R(Theta)` (body to NED, zyx), `T(Theta)^-1` (Euler rates to body rates), and their
/// partial derivatives by `phi`, `theta`, `psi`.
struct Rotation {
    r: Matrix3<f64>,
    t_inv: Matrix3<f64>,
    dr: [Matrix3<f64>; 3],
    dt_inv: [Matrix3<f64>; 3],
}

impl Rotation {
    fn new(phi: f64, theta: f64, psi: f64) -> Rotation {
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = psi.sin_cos();
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cf, -sf, 0.0, sf, cf);
        let ry = Matrix3::new(ct, 0.0, st, 0.0, 1.0, 0.0, -st, 0.0, ct);
        let rz = Matrix3::new(cp, -sp, 0.0, sp, cp, 0.0, 0.0, 0.0, 1.0);
        let drx = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sf, -cf, 0.0, cf, -sf);
        let dry = Matrix3::new(-st, 0.0, ct, 0.0, 0.0, 0.0, -ct, 0.0, -st);
        let drz = Matrix3::new(-sp, -cp, 0.0, cp, -sp, 0.0, 0.0, 0.0, 0.0);
        Rotation {
            r: rz * ry * rx,
            t_inv: Matrix3::new(1.0, 0.0, -st, 0.0, cf, ct * sf, 0.0, -sf, ct * cf),
            dr: [rz * ry * drx, rz * dry * rx, drz * ry * rx],
            dt_inv: [
                Matrix3::new(0.0, 0.0, 0.0, 0.0, -sf, ct * cf, 0.0, -cf, -ct * sf),
                Matrix3::new(0.0, 0.0, -ct, 0.0, 0.0, -st * sf, 0.0, 0.0, -st * cf),
                Matrix3::zeros(),
            ],
        }
    }

    /// `J^-1 = diag(R^T, T^-1)`.
    fn j_inv(&self) -> Matrix6<f64> {
        block_diag(&self.r.transpose(), &self.t_inv)
    }

    /// `d(J^-1)/d Theta_k`.
    fn dj_inv(&self, k: usize) -> Matrix6<f64> {
        block_diag(&self.dr[k].transpose(), &self.dt_inv[k])
    }
}

/// `J(eta)^-1` at `q = eta` (its attitude part `q[3..6]`).
fn j_inv(q: &Vector6<f64>) -> Matrix6<f64> {
    Rotation::new(q[3], q[4], q[5]).j_inv()
}

fn block_diag(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(b);
    m
}

/// The NED z component of a body vector is `k(Theta) . r`, `k = R^T e_3`, and its
/// partial derivatives by `phi`, `theta` (it does not depend on `psi`).
fn down(phi: f64, theta: f64) -> [Vector3<f64>; 3] {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    [
        Vector3::new(-st, ct * sf, ct * cf),
        Vector3::new(0.0, ct * cf, -ct * sf),
        Vector3::new(-ct, -st * sf, -st * cf),
    ]
}

impl Auv {
    /// The vehicle `params`.
    pub fn new(params: AuvParams) -> Auv {
        Auv {
            params,
            mass: params.mass_matrix(),
        }
    }

    /// Its parameters.
    pub fn params(&self) -> &AuvParams {
        &self.params
    }

    /// Body velocities `nu = J^-1(eta) eta'`.
    pub fn body_velocity(&self, q: &Vector6<f64>, v: &Vector6<f64>) -> Vector6<f64> {
        j_inv(q) * v
    }

    /// `R(Theta)` (body to NED) at attitude `(phi, theta, psi)` (rad).
    pub fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
        Rotation::new(phi, theta, psi).r
    }

    /// `T(Theta)^-1` (Euler-angle rates to body rates) at `(phi, theta)` (rad).
    pub fn rates_to_body(phi: f64, theta: f64) -> Matrix3<f64> {
        Rotation::new(phi, theta, 0.0).t_inv
    }

    /// Body-frame drag `D(nu) nu`, N and N m.
    pub fn drag(&self, nu: &Vector6<f64>) -> Vector6<f64> {
        let p = &self.params;
        let d = [p.drag_u, p.drag_v, p.drag_w, p.drag_p, p.drag_q, p.drag_r];
        Vector6::from_fn(|i, _| d[i] * nu[i].abs() * nu[i])
    }

    /// `W r_g - B r_b` (N m) with the origin at the centre of buoyancy: `(0, 0, W z_g)`.
    fn moment_arm(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, self.params.weight * self.params.zg)
    }
}

impl Mechanical<6> for Auv {
    fn mass(&self, q: &Vector6<f64>) -> Matrix6<f64> {
        let j_inv = j_inv(q);
        j_inv.transpose() * self.mass * j_inv
    }

    fn mass_partial(&self, q: &Vector6<f64>, k: usize) -> Matrix6<f64> {
        self.inertia(q).partials[k]
    }

    /// `V = -(W - B) z - (W r_g - B r_b) . k(Theta)`, J: weight pulls down (+z in NED),
    /// buoyancy up, and the centre of gravity below the centre of buoyancy rights the
    /// vehicle.
    fn potential(&self, q: &Vector6<f64>) -> f64 {
        let p = &self.params;
        -(p.weight - p.buoyancy) * q[2] - self.moment_arm().dot(&down(q[3], q[4])[0])
    }

    fn potential_gradient(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let p = &self.params;
        let k = down(q[3], q[4]);
        let a = self.moment_arm();
        Vector6::new(
            0.0,
            0.0,
            -(p.weight - p.buoyancy),
            -a.dot(&k[1]),
            -a.dot(&k[2]),
            0.0,
        )
    }

    /// The linear part of the dissipation: none (the drag is quadratic).
    fn damping(&self) -> Matrix6<f64> {
        Matrix6::zeros()
    }

    /// `J^-T D(nu) nu` with `nu = J^-1 q'`.
    fn dissipation(&self, q: &Vector6<f64>, v: &Vector6<f64>) -> Vector6<f64> {
        let j_inv = j_inv(q);
        j_inv.transpose() * self.drag(&(j_inv * v))
    }

    /// `M_eta = J^-T M J^-1` and, for the angles, `dM_eta/dTheta_k =
    /// dJ^-T M J^-1 + J^-T M dJ^-1` (zero for the positions), from one evaluation of the
    /// trigonometric functions.
    fn inertia(&self, q: &Vector6<f64>) -> Inertia<6> {
        let rot = Rotation::new(q[3], q[4], q[5]);
        let j_inv = rot.j_inv();
        let mj = self.mass * j_inv;
        let mut partials = [SMatrix::<f64, 6, 6>::zeros(); 6];
        for (k, p) in partials.iter_mut().skip(3).enumerate() {
            let d = rot.dj_inv(k);
            let half = d.transpose() * mj;
            *p = half + half.transpose();
        }
        Inertia {
            mass: j_inv.transpose() * mj,
            partials,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::checks;
    use rand::{Rng, SeedableRng};

    fn random_state(rng: &mut impl Rng) -> (Vector6<f64>, Vector6<f64>) {
        let q = Vector6::from_fn(|i, _| {
            if i < 3 {
                rng.random_range(-50.0..50.0)
            } else {
                rng.random_range(-1.2..1.2)
            }
        });
        let v = Vector6::from_fn(|_, _| rng.random_range(-1.5..1.5));
        (q, v)
    }

    #[test]
    fn rotations_are_orthonormal_and_the_rate_map_inverts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100 {
            let (f, t, p) = (
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.4..1.4),
                rng.random_range(-3.0..3.0),
            );
            let r = Auv::rotation(f, t, p);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
            assert!((r.determinant() - 1.0).abs() < 1e-14);
            // T(Theta) of Fossen (2.29), inverted.
            let (sf, cf, tt, ct) = (f.sin(), f.cos(), t.tan(), t.cos());
            let tm = Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct);
            assert!((tm * Auv::rates_to_body(f, t) - Matrix3::identity()).norm() < 1e-12);
        }
    }

    #[test]
    fn inertia_partials_and_restoring_forces_match_differences() {
        let auv = Auv::new(AuvParams::remus100());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..20 {
            let (q, _) = random_state(&mut rng);
            checks::mass_partials_match_differences(&auv, q);
            checks::potential_gradient_matches_differences(&auv, q);
        }
        // The restoring force in the body frame is Fossen's g(eta) (4.6), for W != B and
        // z_g: with tau_eta = J^-T tau, g_body = J^T dV/deta.
        let p = AuvParams::remus100();
        let (q, _) = random_state(&mut rng);
        let (f, t) = (q[3], q[4]);
        let (wb, zw) = (p.weight - p.buoyancy, p.zg * p.weight);
        let fossen = Vector6::new(
            wb * t.sin(),
            -wb * t.cos() * f.sin(),
            -wb * t.cos() * f.cos(),
            zw * t.cos() * f.sin(),
            zw * t.sin(),
            0.0,
        );
        let j_inv = j_inv(&q);
        let g_body = crate::linalg::solve(&j_inv.transpose(), &auv.potential_gradient(&q)).unwrap();
        assert!((g_body - fossen).norm() < 1e-9, "{g_body} vs {fossen}");
    }

    /// `dH/dt = q'^T tau - nu^T D(nu) nu` on random states and inputs, `H` the kinetic
    /// energy `nu^T M nu / 2` plus `V`, with `q''` from the model: the PCH energy balance.
    #[test]
    fn energy_balance_is_input_power_minus_drag() {
        let auv = Auv::new(AuvParams::remus100());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..50 {
            let (q, v) = random_state(&mut rng);
            let tau = Vector6::from_fn(|_, _| rng.random_range(-50.0..50.0));
            let a = auv.acceleration(&q, &v, &tau);
            let inertia = auv.inertia(&q);
            // dH/dt = (dV/dq + (v^T dM/dq_k v) / 2) . v + v^T M a.
            let dh = (auv.potential_gradient(&q) + inertia.quadratic_partials(&v, &v) * 0.5)
                .dot(&v)
                + v.dot(&(inertia.mass * a));
            let nu = auv.body_velocity(&q, &v);
            let want = v.dot(&tau) - nu.dot(&auv.drag(&nu));
            assert!(
                (dh - want).abs() < 1e-8 * (1.0 + want.abs()),
                "{dh} vs {want}"
            );
            // And H itself is nu^T M nu / 2 + V.
            let h = auv.energy(&q, &v);
            let body = 0.5 * nu.dot(&(auv.params().mass_matrix() * nu)) + auv.potential(&q);
            assert!((h - body).abs() < 1e-9 * (1.0 + h.abs()));
        }
    }

    /// A constant surge force `X` along the body axis, level and heading north: the
    /// vehicle settles at `u = sqrt(X / d_u)`, the drag balance. With the centre of
    /// gravity on the axis and `W = B`, so that nothing but the surge force acts; with
    /// REMUS's `z_g` the run does not stay level: accelerating pitches the bare hull
    /// (the `m z_g` coupling of `M_RB`) and the Munk moment `(Z_w' - X_u') u w` of the
    /// added mass then turns it over, which the fins (not modelled) prevent on the real
    /// vehicle and the fully actuated controller prevents here.
    #[test]
    fn surge_force_gives_the_drag_balance_speed() {
        let run = |p: AuvParams| {
            let auv = Auv::new(p);
            let tau = Vector6::new(9.0, 0.0, p.buoyancy - p.weight, 0.0, 0.0, 0.0);
            let mut s = crate::models::MechState {
                q: Vector6::new(0.0, 0.0, 5.0, 0.0, 0.0, 0.0),
                v: Vector6::zeros(),
            };
            let mut worst_pitch = 0.0f64;
            for _ in 0..20_000 {
                s = crate::integration::rk4_step(
                    0.0,
                    &s,
                    0.01,
                    |_, s: &crate::models::MechState<6>| crate::models::MechState {
                        q: s.v,
                        v: auv.acceleration(&s.q, &s.v, &tau),
                    },
                );
                worst_pitch = worst_pitch.max(s.q[4].abs());
            }
            (s, worst_pitch)
        };
        let p = AuvParams {
            zg: 0.0,
            buoyancy: AuvParams::remus100().weight,
            ..AuvParams::remus100()
        };
        let (s, pitch) = run(p);
        let want = (9.0 / p.drag_u).sqrt();
        assert!((s.v[0] - want).abs() < 1e-6, "{} vs {want}", s.v[0]);
        assert!(s.v.rows(1, 5).norm() < 1e-12 && pitch == 0.0, "{}", s.v);
        // 2.36 m/s for 9 N, about REMUS's top speed.
        assert!((want - 2.357).abs() < 1e-3);
        let (_, pitch) = run(AuvParams::remus100());
        assert!(pitch > 0.5, "the bare hull held its pitch ({pitch} rad)");
    }
}
