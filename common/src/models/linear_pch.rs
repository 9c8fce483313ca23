//! Generic linear PCH systems (thesis 2.3): `x' = (J - R) Q x + g u`, `H = x^T Q x / 2`,
//! `y = g^T Q x`, with `J = -J^T`, `R = R^T >= 0`, `Q > 0`. The passivity inequality
//! `H' = -x^T Q R Q x + y^T u <= y^T u` holds by construction.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// A two-state linear PCH system with a scalar input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearPch2 {
    /// Interconnection, skew-symmetric.
    pub j: Matrix2<f64>,
    /// Dissipation, symmetric positive semidefinite.
    pub r: Matrix2<f64>,
    /// Energy weight, `H = x^T Q x / 2`.
    pub q: Matrix2<f64>,
    /// Input vector.
    pub g: Vector2<f64>,
}

/// Permanent-magnet DC motor parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcMotorParams {
    /// Armature inductance, H.
    pub inductance: f64,
    /// Armature resistance, Ohm.
    pub resistance: f64,
    /// Rotor inertia, kg m^2.
    pub inertia: f64,
    /// Viscous friction, N m s/rad.
    pub friction: f64,
    /// Torque / back-EMF constant, N m/A = V s/rad.
    pub torque_constant: f64,
}

impl LinearPch2 {
    /// DC motor with state `x = (flux linkage L i [Wb], angular momentum J w [N m s])` and
    /// input the armature voltage (V): `J = [[0, -K], [K, 0]]`, `R = diag(Ra, b)`,
    /// `Q = diag(1/L, 1/J)`, `g = (1, 0)`.
    pub fn dc_motor(p: &DcMotorParams) -> Self {
        LinearPch2 {
            j: Matrix2::new(0.0, -p.torque_constant, p.torque_constant, 0.0),
            r: Matrix2::new(p.resistance, 0.0, 0.0, p.friction),
            q: Matrix2::new(1.0 / p.inductance, 0.0, 0.0, 1.0 / p.inertia),
            g: Vector2::new(1.0, 0.0),
        }
    }

    /// Mass-spring-damper with state `(q [m], p [kg m/s])`, input a force (N).
    pub fn mass_spring_damper(mass: f64, stiffness: f64, damping: f64) -> Self {
        LinearPch2 {
            j: Matrix2::new(0.0, 1.0, -1.0, 0.0),
            r: Matrix2::new(0.0, 0.0, 0.0, damping),
            q: Matrix2::new(stiffness, 0.0, 0.0, 1.0 / mass),
            g: Vector2::new(0.0, 1.0),
        }
    }

    /// `x'` under input `u`.
    pub fn derivative(&self, x: &Vector2<f64>, u: f64) -> Vector2<f64> {
        (self.j - self.r) * self.q * x + self.g * u
    }

    /// Stored energy `H(x)`, J.
    pub fn energy(&self, x: &Vector2<f64>) -> f64 {
        0.5 * x.dot(&(self.q * x))
    }

    /// Passive output `y = g^T dH/dx` (A for the motor, m/s for the mass).
    pub fn output(&self, x: &Vector2<f64>) -> f64 {
        self.g.dot(&(self.q * x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_balance_is_the_passivity_identity() {
        let motor = LinearPch2::dc_motor(&DcMotorParams {
            inductance: 0.5,
            resistance: 1.0,
            inertia: 0.01,
            friction: 0.1,
            torque_constant: 0.01,
        });
        for sys in [motor, LinearPch2::mass_spring_damper(2.0, 3.0, 0.4)] {
            let x = Vector2::new(0.3, -0.8);
            let u = 1.7;
            let dh = sys.q * x;
            let h_dot = dh.dot(&sys.derivative(&x, u));
            let want = -dh.dot(&(sys.r * dh)) + sys.output(&x) * u;
            assert!((h_dot - want).abs() < 1e-12);
            assert!(h_dot <= sys.output(&x) * u + 1e-12);
        }
    }

    #[test]
    fn motor_steady_speed_matches_the_circuit() {
        // Steady state: i = V Ra^-1 ... solve (J - R) Q x = -g u -> compare with
        // w = K V / (Ra b + K^2).
        let p = DcMotorParams {
            inductance: 0.5,
            resistance: 1.0,
            inertia: 0.01,
            friction: 0.1,
            torque_constant: 0.05,
        };
        let m = LinearPch2::dc_motor(&p);
        let x = ((m.j - m.r) * m.q).try_inverse().unwrap() * (-m.g * 12.0);
        let w = x[1] / p.inertia;
        let want =
            p.torque_constant * 12.0 / (p.resistance * p.friction + p.torque_constant.powi(2));
        assert!((w - want).abs() < 1e-9);
    }
}
