//! `(sin x, cos x)` without libm for the arguments of the hot loops (joint angles and
//! phases of a few radians): `x = k pi/2 + r` with `|r| <= pi/4` (Cody-Waite reduction,
//! `pi/2` in two parts), the fdlibm kernels `__kernel_sin` / `__kernel_cos` (minimax
//! polynomials of degree 13 and 14 on `[-pi/4, pi/4]`) for `sin r`, `cos r`, and the
//! quadrant `k mod 4` applied by swapping and sign flips. Beyond `|x| = 2^20 pi/2`, or for
//! non-finite `x`, it falls back to libm.

// The constants are written with the digits fdlibm publishes them with (more than f64
// holds), so that they can be checked against the source.
#![allow(clippy::excessive_precision)]

/// `2 / pi`.
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
/// `pi/2 = PIO2_HI + PIO2_LO`: `PIO2_HI` holds the first 33 bits, so `k PIO2_HI` is exact
/// for `|k| < 2^20`; `PIO2_LO` the next 53 (fdlibm's `pio2_1`, `pio2_1t`).
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;
/// Below this `|x|` the quadrant is 0 for certain (`x 2/pi` rounds to 0; `pi/4` would
/// be borderline), so `r = x`.
const NO_REDUCTION: f64 = 0.785;
/// Largest `|x|` reduced here: `|k| < 2^20`.
const MAX_REDUCED: f64 = 1_647_099.0;
/// `1.5 * 2^52`, see [`super::exp`]: adding it rounds to the nearest integer.
const SHIFTER: f64 = 6_755_399_441_055_744.0;

/// fdlibm `__kernel_sin`: `sin r = r + r^3 (S1 + z S2 + ... + z^5 S6)`, `z = r^2`.
const S: [f64; 6] = [
    -1.666_666_666_666_663_243_48e-1,
    8.333_333_333_322_489_461_24e-3,
    -1.984_126_982_985_794_931_34e-4,
    2.755_731_370_707_006_767_89e-6,
    -2.505_076_025_340_686_341_95e-8,
    1.589_690_995_211_550_102_21e-10,
];
/// fdlibm `__kernel_cos`: `cos r = 1 - z/2 + z^2 (C1 + z C2 + ... + z^5 C6)`.
const C: [f64; 6] = [
    4.166_666_666_666_660_190_37e-2,
    -1.388_888_888_887_410_957_49e-3,
    2.480_158_728_947_672_941_78e-5,
    -2.755_731_435_139_066_330_35e-7,
    2.087_572_321_298_174_827_90e-9,
    -1.135_964_755_778_819_482_65e-11,
];

/// `(sin r, cos r)` for `|r| <= pi/4`, the polynomials in `z = r^2` evaluated by pairs
/// (Estrin) so that the dependency chain is short.
#[inline(always)]
fn kernel(r: f64) -> (f64, f64) {
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    // S1 + z S2 + ... + z^5 S6.
    let sp = (S[0] + z * S[1]) + z2 * (S[2] + z * S[3]) + z4 * (S[4] + z * S[5]);
    let sin = r + (r * z) * sp;
    // z (C1 + z C2 + ... + z^5 C6).
    let cp = z * ((C[0] + z * C[1]) + z2 * (C[2] + z * C[3]) + z4 * (C[4] + z * C[5]));
    // 1 - z/2 rounded, plus what that rounding lost (fdlibm's compensated form).
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos = w + (((1.0 - w) - hz) + z * cp);
    (sin, cos)
}

/// `(sin x, cos x)` to about one ulp. Inlined into its callers (the arm's dynamics in
/// each RK4 stage), so that the out-of-order core can start the polynomials as soon as
/// the angle is known.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < NO_REDUCTION {
        // k = 0: the reduction below would return x itself, after a dozen cycles of
        // dependent arithmetic (the arm's angle is usually here).
        return kernel(x);
    }
    if x.is_nan() || x.abs() > MAX_REDUCED {
        return x.sin_cos();
    }
    let shifted = x * TWO_OVER_PI + SHIFTER;
    let k = shifted - SHIFTER;
    let r = (x - k * PIO2_HI) - k * PIO2_LO;
    let (s, c) = kernel(r);
    // Quadrant q = k mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s).
    let q = shifted.to_bits();
    let (s, c) = if q & 1 == 0 { (s, c) } else { (c, s) };
    let sin_sign = (q & 2) << 62;
    let cos_sign = (q.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(s.to_bits() ^ sin_sign),
        f64::from_bits(c.to_bits() ^ cos_sign),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Error in units of the larger of `|want|`'s ulp and the ulp of 2^-30 (near a zero
    /// of sin or cos the absolute error is what matters, as for libm).
    fn ulps(got: f64, want: f64) -> f64 {
        (got - want).abs() / (want.abs().max(1e-9) * f64::EPSILON)
    }

    #[test]
    fn agrees_with_libm_to_about_one_ulp() {
        let mut worst = (0.0f64, 0.0f64);
        for i in -2_000_000..=2_000_000 {
            let x = i as f64 * 1e-5 + 1.1e-9;
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            worst.0 = worst.0.max(ulps(s, ws));
            worst.1 = worst.1.max(ulps(c, wc));
        }
        for i in 0..10_000 {
            let x = 1e3 + i as f64 * 137.1;
            let (s, c) = sin_cos(x);
            worst.0 = worst.0.max(ulps(s, x.sin()));
            worst.1 = worst.1.max(ulps(c, x.cos()));
        }
        assert!(worst.0 < 1.5 && worst.1 < 1.5, "max error {worst:?} ulp");
        eprintln!("sin_cos: max error {worst:?} ulp");
    }

    /// The short path below `NO_REDUCTION` gives what the reduction would.
    #[test]
    fn small_arguments_skip_the_reduction_exactly() {
        for i in 0..=100_000 {
            let x = NO_REDUCTION * i as f64 / 100_000.0;
            let k = (x * TWO_OVER_PI + SHIFTER) - SHIFTER;
            assert_eq!(k, 0.0, "{x}");
            assert_eq!((x - k * PIO2_HI) - k * PIO2_LO, x);
        }
    }

    #[test]
    fn special_values_and_symmetry() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        for x in [0.3, 1.0, 2.5, 4.0, 100.0] {
            let (s, c) = sin_cos(x);
            assert_eq!(sin_cos(-x), (-s, c));
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        assert!(sin_cos(f64::INFINITY).0.is_nan());
        assert_eq!(sin_cos(1e10), 1e10f64.sin_cos());
    }
}
