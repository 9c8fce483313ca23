//! `e^x` without libm: `x = (32 n + j) ln 2 / 32 + r` with `0 <= j < 32` and
//! `|r| <= ln 2 / 64`, `e^x = 2^n 2^(j/32) e^r`, with `2^(j/32)` from a table of 32
//! correctly rounded values, `e^r` by its Taylor polynomial of degree 6 (truncation below
//! 4e-18 relative) and `2^n` built from the exponent bits. Every step is an add, a
//! multiply, a compare-and-select, a table load or an integer add/shift on the bit
//! pattern, so a loop over lanes vectorises (the table loads as one load per lane).

// The constants are written with the digits fdlibm publishes them with (more than f64
// holds), so that they can be checked against the source.
#![allow(clippy::excessive_precision)]

/// `32 / ln 2`.
const INV_LN2_32: f64 = 32.0 * std::f64::consts::LOG2_E;
/// `ln 2 / 32` split Cody-Waite style: fdlibm's `ln2_hi` and `ln2_lo` over 32 (exact).
/// `LN2_32_HI` has 32 significant bits, so `k LN2_32_HI` is exact for `|k| < 2^21`;
/// `LN2_32_HI + LN2_32_LO = ln 2 / 32` to about 1e-28.
const LN2_32_HI: f64 = 6.931_471_803_691_238_164_90e-1 / 32.0;
const LN2_32_LO: f64 = 1.908_214_929_270_587_700_02e-10 / 32.0;
/// `1.5 * 2^52`: adding it rounds a value of magnitude below `2^51` to the nearest
/// integer (ties to even) and leaves that integer in the low bits of the pattern.
const SHIFTER: f64 = 6_755_399_441_055_744.0;
/// Arguments are clamped to `[MIN_ARG, MAX_ARG]` so that `n` stays a normal exponent
/// (`-1022 <= n <= 1023`): below, `e^x < 1e-304` (treated as that, not 0); above,
/// `e^x` would overflow (returned as `e^709.4`, about 1.4e308, instead of infinity).
const MIN_ARG: f64 = -700.0;
const MAX_ARG: f64 = 709.4;

/// `2^(j/32)` for `j = 0..32`, rounded to nearest (computed with 200-bit arithmetic).
const TWO_POW_J_32: [f64; 32] = [
    f64::from_bits(0x3ff0000000000000),
    f64::from_bits(0x3ff059b0d3158574),
    f64::from_bits(0x3ff0b5586cf9890f),
    f64::from_bits(0x3ff11301d0125b51),
    f64::from_bits(0x3ff172b83c7d517b),
    f64::from_bits(0x3ff1d4873168b9aa),
    f64::from_bits(0x3ff2387a6e756238),
    f64::from_bits(0x3ff29e9df51fdee1),
    f64::from_bits(0x3ff306fe0a31b715),
    f64::from_bits(0x3ff371a7373aa9cb),
    f64::from_bits(0x3ff3dea64c123422),
    f64::from_bits(0x3ff44e086061892d),
    f64::from_bits(0x3ff4bfdad5362a27),
    f64::from_bits(0x3ff5342b569d4f82),
    f64::from_bits(0x3ff5ab07dd485429),
    f64::from_bits(0x3ff6247eb03a5585),
    f64::from_bits(0x3ff6a09e667f3bcd),
    f64::from_bits(0x3ff71f75e8ec5f74),
    f64::from_bits(0x3ff7a11473eb0187),
    f64::from_bits(0x3ff82589994cce13),
    f64::from_bits(0x3ff8ace5422aa0db),
    f64::from_bits(0x3ff93737b0cdc5e5),
    f64::from_bits(0x3ff9c49182a3f090),
    f64::from_bits(0x3ffa5503b23e255d),
    f64::from_bits(0x3ffae89f995ad3ad),
    f64::from_bits(0x3ffb7f76f2fb5e47),
    f64::from_bits(0x3ffc199bdd85529c),
    f64::from_bits(0x3ffcb720dcef9069),
    f64::from_bits(0x3ffd5818dcfba487),
    f64::from_bits(0x3ffdfc97337b9b5f),
    f64::from_bits(0x3ffea4afa2a490da),
    f64::from_bits(0x3fff50765b6e4540),
];

/// `e^r - 1 - r` over `r^2` for `|r| <= ln 2 / 64`: `1/2 + r/6 + r^2/24 + r^3/120 +
/// r^4/720`, by pairs (Estrin) so that the chain is short.
#[inline(always)]
fn tail(r: f64) -> f64 {
    let r2 = r * r;
    let p01 = 0.5 + r * (1.0 / 6.0);
    let p23 = 1.0 / 24.0 + r * (1.0 / 120.0);
    (p01 + r2 * p23) + (r2 * r2) * (1.0 / 720.0)
}

/// `e^x` for `-700 <= x <= 709.4` to about one ulp (clamped outside, see [`MIN_ARG`]);
/// NaN for NaN. Inline so that a loop over lanes calling it vectorises.
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    // Clamp written so that NaN passes through (a NaN compares false both times).
    let x = if x > MAX_ARG { MAX_ARG } else { x };
    let x = if x < MIN_ARG { MIN_ARG } else { x };
    let shifted = x * INV_LN2_32 + SHIFTER;
    let k = shifted - SHIFTER;
    let r = (x - k * LN2_32_HI) - k * LN2_32_LO;
    // The low bits of `shifted` hold k = 32 n + j (two's complement under 2^51): j is the
    // low 5 bits, n the rest; (n + 1023) << 52 is 2^n.
    let bits = shifted.to_bits();
    let two_n = f64::from_bits((bits >> 5).wrapping_add(1023) << 52);
    let scale = TWO_POW_J_32[(bits & 31) as usize] * two_n;
    // 2^(n + j/32) (1 + r + r^2 tail): the small part rounded on its own.
    scale + scale * (r + (r * r) * tail(r))
}

/// [`exp`] of every lane, written as one loop the compiler evaluates in SIMD registers.
#[inline(always)]
pub fn exp_lanes<const L: usize>(x: [f64; L]) -> [f64; L] {
    super::map_lanes(x, exp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(got: f64, want: f64) -> f64 {
        (got - want).abs() / (want.abs() * f64::EPSILON)
    }

    #[test]
    fn agrees_with_libm_to_about_one_ulp() {
        let mut worst = 0.0f64;
        for i in -700_000..709_400 {
            let x = i as f64 * 1e-3 + 3.7e-7;
            worst = worst.max(ulps(exp(x), x.exp()));
        }
        for i in -100_000..=100_000 {
            let x = i as f64 * 1.3e-5;
            worst = worst.max(ulps(exp(x), x.exp()));
        }
        assert!(worst < 1.5, "max error {worst} ulp");
        eprintln!("exp: max error {worst} ulp");
    }

    #[test]
    fn special_values() {
        assert_eq!(exp(0.0), 1.0);
        assert!((exp(1.0) - std::f64::consts::E).abs() <= f64::EPSILON * 3.0);
        assert!(exp(f64::NAN).is_nan());
        assert!(exp(1e6).is_finite() && exp(1e6) > 1e308);
        assert!(exp(-1e6) >= 0.0 && exp(-1e6) < 1e-300);
        assert!(exp(f64::INFINITY) > 1e308 && exp(f64::NEG_INFINITY) < 1e-300);
        let lanes = exp_lanes([-1.0, 0.0, 0.5, 2.0]);
        assert_eq!(lanes, [exp(-1.0), 1.0, exp(0.5), exp(2.0)]);
    }
}
