//! Elementary functions for the hot loops, written branch-free in plain `f64` arithmetic
//! so that the compiler can evaluate several arguments at once in SIMD registers (on the
//! generic x86-64 target: SSE2, two lanes) instead of calling libm once per argument.
//!
//! Each agrees with libm to about one unit in the last place over the range it is used
//! on (the tests measure it), which is the rounding level at which the FLNN features and
//! the arm's trigonometry enter the control law. Results are bit-identical run to run
//! and machine to machine (no FMA contraction, no dependence on the CPU or on the libm
//! version), except where `sin_cos` hands arguments beyond 1.6e6 rad to libm.

pub mod exp;
pub mod sincos;

pub use exp::{exp, exp_lanes};
pub use sincos::sin_cos;

/// `f` of every lane, as one plain loop over a fixed-size array: with `f` inlined and
/// branch-free, the compiler evaluates the lanes in SIMD registers.
#[inline(always)]
pub fn map_lanes<const L: usize>(x: [f64; L], f: impl Fn(f64) -> f64) -> [f64; L] {
    let mut out = [0.0; L];
    for (o, xi) in out.iter_mut().zip(x) {
        *o = f(xi);
    }
    out
}
