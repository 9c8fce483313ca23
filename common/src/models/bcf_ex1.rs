//! Thesis example 3.4.1: five third-order Brunovsky followers with different unknown
//! nonlinearities, and the leader they track. Trigonometry by [`sin_cos`] (branch-free,
//! one call for both), the hot spot of the chapter-3 simulation after the FLNN.

use super::Brunovsky;
use crate::math::sin_cos;
use nalgebra::Vector3;

/// One of the five followers of example 3.4.1, `variant` 1..=5 (`f_i`, `g_i` as listed in
/// THEORY.md 2, Example 1; the disturbance is added by the caller).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ex1Follower {
    /// Which follower, 1..=5.
    pub variant: u8,
}

impl Brunovsky<3> for Ex1Follower {
    fn f(&self, x: &Vector3<f64>, t: f64) -> f64 {
        let (x1, x2, x3) = (x[0], x[1], x[2]);
        match self.variant {
            1 => x2 * sin_cos(x1).0 + sin_cos(x3).1.powi(2),
            2 => -x1 * x2 + 0.01 * x1 - 0.01 * x1 * x1,
            3 => x2 + sin_cos(x3).0,
            4 => {
                let (sin_2t, cos_2t) = sin_cos(2.0 * t);
                -3.0 * (x1 + x2 - 1.0).powi(2) * (x1 + x2 + x3 - 1.0) - x2 - x3
                    + 0.5 * sin_2t
                    + cos_2t
            }
            _ => sin_cos(x1).1 - x2,
        }
    }

    fn g(&self, x: &Vector3<f64>, _t: f64) -> f64 {
        let (x1, x2) = (x[0], x[1]);
        match self.variant {
            1 => 0.1 + x2 * x2,
            2 => 1.0 + sin_cos(x1).0.powi(2),
            3 => 1.0 + sin_cos(x2).1.powi(2),
            4 => 1.0 + 0.5 * x2 * x2,
            _ => 1.0 + x1 * x1,
        }
    }
}

/// The leader of example 3.4.1, an autonomous third-order system:
/// `x_{0,3}' = -x_{0,2} - 2 x_{0,3} + 1 + 3 sin 2t + 6 cos 2t
///             - (1/3)(x_{0,1} + x_{0,2} - 1)^2 (x_{0,1} + 4 x_{0,2} + 3 x_{0,3} - 1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ex1Leader;

impl Brunovsky<3> for Ex1Leader {
    fn f(&self, x: &Vector3<f64>, t: f64) -> f64 {
        let (x1, x2, x3) = (x[0], x[1], x[2]);
        let (sin_2t, cos_2t) = sin_cos(2.0 * t);
        -x2 - 2.0 * x3 + 1.0 + 3.0 * sin_2t + 6.0 * cos_2t
            - (x1 + x2 - 1.0).powi(2) * (x1 + 4.0 * x2 + 3.0 * x3 - 1.0) / 3.0
    }

    fn g(&self, _x: &Vector3<f64>, _t: f64) -> f64 {
        0.0
    }
}

/// Validates a follower number.
pub fn follower(variant: u8) -> Result<Ex1Follower, String> {
    if (1..=5).contains(&variant) {
        Ok(Ex1Follower { variant })
    } else {
        Err(format!("example 3.4.1 has followers 1..=5 (got {variant})"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_gains_are_positive() {
        for v in 1..=5 {
            let f = follower(v).unwrap();
            for x in [Vector3::new(0.0, 0.0, 0.0), Vector3::new(2.0, -3.0, 1.0)] {
                assert!(f.g(&x, 0.3) > 0.0);
            }
        }
        assert!(follower(6).is_err());
    }

    #[test]
    fn follower_4_matches_its_formula_at_a_point() {
        let x = Vector3::new(0.5, 1.0, -0.5);
        let t = 0.25;
        let want = -3.0 * 0.25 * 0.0 - 1.0 + 0.5 + 0.5 * (0.5f64).sin() + (0.5f64).cos();
        assert!((follower(4).unwrap().f(&x, t) - want).abs() < 1e-12);
    }
}
