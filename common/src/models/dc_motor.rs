//! A permanent-magnet DC motor as a speed-controlled Brunovsky system of order 2
//! (chapter 3), from its linear PCH model ([`LinearPch2::dc_motor`], thesis 2.3):
//! armature `L i' = V - R i - K w`, rotor `J w' = K i - b w`. With the speed and its
//! derivative as state, `x = (w, w')` (rad/s, rad/s^2), eliminating the current
//! `i = (J w' + b w) / K` gives the Brunovsky form of the speed:
//!
//! `w'' = f(x) + g u`, `f = -(R/L + b/J) w' - (R b + K^2) / (J L) w`, `g = K / (J L)`,
//!
//! with `u` the armature voltage (V). The chapter-3 controller does not know these
//! parameters: its NNs learn `f` and `g`. An input disturbance `xi` enters as `w'' += xi`
//! (rad/s^3), a load-torque rate `-xi J` seen through the rotor.
//!
//! [`LinearPch2::dc_motor`]: super::linear_pch::LinearPch2::dc_motor

use super::linear_pch::DcMotorParams;
use super::Brunovsky;
use nalgebra::Vector2;

/// The motor with given parameters, in speed coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcMotor(pub DcMotorParams);

impl DcMotor {
    /// Armature current (A) at speed-coordinate state `x = (w, w')`.
    pub fn current(&self, x: &Vector2<f64>) -> f64 {
        let p = &self.0;
        (p.inertia * x[1] + p.friction * x[0]) / p.torque_constant
    }

    /// Steady speed (rad/s) under a constant voltage `v` (V): `K v / (R b + K^2)`.
    pub fn steady_speed(&self, v: f64) -> f64 {
        let p = &self.0;
        p.torque_constant * v / (p.resistance * p.friction + p.torque_constant.powi(2))
    }
}

impl Brunovsky<2> for DcMotor {
    fn f(&self, x: &Vector2<f64>, _t: f64) -> f64 {
        let p = &self.0;
        let (jl, k) = (p.inertia * p.inductance, p.torque_constant);
        -(p.resistance / p.inductance + p.friction / p.inertia) * x[1]
            - (p.resistance * p.friction + k * k) / jl * x[0]
    }

    fn g(&self, _x: &Vector2<f64>, _t: f64) -> f64 {
        self.0.torque_constant / (self.0.inertia * self.0.inductance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::linear_pch::LinearPch2;

    /// University of Michigan "Control Tutorials for MATLAB and Simulink", DC Motor Speed:
    /// System Modeling (the parameters of `scenarios/dc_motors.toml`).
    const CTMS: DcMotorParams = DcMotorParams {
        inductance: 0.5,
        resistance: 1.0,
        inertia: 0.01,
        friction: 0.1,
        torque_constant: 0.01,
    };

    /// The Brunovsky form and the PCH model are the same system: on random states and
    /// voltages, `w''` from (f, g) equals the second derivative of the speed the PCH model
    /// gives (`w = p / J`, differentiated along `x' = (J - R) Q x + g u` at constant u).
    #[test]
    fn brunovsky_form_matches_the_pch_model() {
        let bcf = DcMotor(CTMS);
        let pch = LinearPch2::dc_motor(&CTMS);
        let a = (pch.j - pch.r) * pch.q;
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for _ in 0..100 {
            let (flux, momentum, v) = (next(), next() * 0.1, next() * 20.0);
            let x = nalgebra::Vector2::new(flux, momentum);
            let dx = pch.derivative(&x, v);
            // Along the flow at constant v: x'' = A x'.
            let ddx = a * dx;
            let (w, w_dot, w_ddot) = (
                x[1] / CTMS.inertia,
                dx[1] / CTMS.inertia,
                ddx[1] / CTMS.inertia,
            );
            let s = Vector2::new(w, w_dot);
            let got = bcf.f(&s, 0.0) + bcf.g(&s, 0.0) * v;
            assert!(
                (got - w_ddot).abs() <= 1e-9 * (1.0 + w_ddot.abs()),
                "{got} vs {w_ddot}"
            );
            let i = x[0] / CTMS.inductance;
            assert!((bcf.current(&s) - i).abs() <= 1e-12 * (1.0 + i.abs()));
        }
    }

    /// Under a constant voltage the speed settles at `K V / (R b + K^2)` (0.0999 rad/s
    /// per volt for the tutorial's motor, as the tutorial's step response shows).
    #[test]
    fn constant_voltage_gives_the_steady_speed() {
        let m = DcMotor(CTMS);
        let mut x = Vector2::new(0.0, 0.0);
        for _ in 0..200_000 {
            x = crate::integration::rk4_step(0.0, &x, 1e-4, |_, s: &Vector2<f64>| {
                m.derivative_with_disturbance(s, 0.0, 12.0, 0.0)
            });
        }
        assert!((m.steady_speed(1.0) - 0.0999).abs() < 1e-4);
        assert!((x[0] - m.steady_speed(12.0)).abs() < 1e-6, "{x}");
        assert!(x[1].abs() < 1e-6);
    }
}
