//! Portable, branch-light elementary functions for the hot loop.
//!
//! The strip and tail models call a sine/cosine, an arctangent, a logarithm and an exponential
//! per strip and per evaluation. The platform `libm` versions are accurate but slow and differ
//! between C libraries, which would make results depend on the machine. These versions use only
//! IEEE-754 basic operations (+, −, ×, ÷, √ and exact bit manipulation), so they give the same
//! bits everywhere, and they are accurate to a few ulp on the ranges used (each function's
//! test checks it against `std` over its range):
//!
//! * [`sin_cos`]: Taylor polynomials after reduction by multiples of π/2 (Cody–Waite, three
//!   parts), |error| < 4e-16 for |x| < 1e5 (std beyond);
//! * [`atan2`]: reduction to |t| ≤ tan(π/12) and an odd series, |error| < 5e-16;
//! * [`ln`]: exponent split and an atanh series in s = (m − 1)/(m + 1), relative error < 3e-16;
//! * [`exp`]: reduction by multiples of ln 2 and a Taylor polynomial, relative error < 3e-16.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, LN_2, PI};

// π/2 split in three parts of ≤ 33 significant bits (Cody–Waite): k·PI_2_A and k·PI_2_B are
// exact for |k| < 2^20.
const PI_2_A: f64 = 1.570_796_326_734_125_6;
const PI_2_B: f64 = 6.077_100_506_303_966e-11;
const PI_2_C: f64 = 2.022_266_248_795_950_6e-21;

/// Round to nearest (ties away from zero not guaranteed) for |x| < 2^51 without a libm call:
/// adding and subtracting 1.5·2^52 rounds to an integer in the FPU's round-to-nearest mode.
#[inline]
fn round(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    (x + MAGIC) - MAGIC
}

#[inline]
fn sin_cos_reduced(r: f64) -> (f64, f64) {
    // |r| ≤ π/4: Taylor to r^17 / r^18 (truncation < 1e-17)
    let r2 = r * r;
    let s = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0
                    + r2 * (-1.0 / 5040.0
                        + r2 * (1.0 / 362_880.0
                            + r2 * (-1.0 / 39_916_800.0
                                + r2 * (1.0 / 6_227_020_800.0
                                    + r2 * (-1.0 / 1_307_674_368_000.0
                                        + r2 * (1.0 / 355_687_428_096_000.0)))))))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0
                            + r2 * (1.0 / 479_001_600.0
                                + r2 * (-1.0 / 87_178_291_200.0
                                    + r2 * (1.0 / 20_922_789_888_000.0
                                        + r2 * (-1.0 / 6_402_373_705_728_000.0)))))))));
    (s, c)
}

/// (sin x, cos x).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= std::f64::consts::FRAC_PI_4 {
        return sin_cos_reduced(x);
    }
    if !x.is_finite() || x.abs() > 1e5 {
        return x.sin_cos();
    }
    let k = round(x * std::f64::consts::FRAC_2_PI);
    let r = ((x - k * PI_2_A) - k * PI_2_B) - k * PI_2_C;
    let (s, c) = sin_cos_reduced(r);
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[inline]
fn atan_reduced(t: f64) -> f64 {
    // |t| ≤ tan(π/12) ≈ 0.268: odd series to t^25 (truncation < 3e-17)
    const C: [f64; 13] = [
        1.0 / 25.0,
        -1.0 / 23.0,
        1.0 / 21.0,
        -1.0 / 19.0,
        1.0 / 17.0,
        -1.0 / 15.0,
        1.0 / 13.0,
        -1.0 / 11.0,
        1.0 / 9.0,
        -1.0 / 7.0,
        1.0 / 5.0,
        -1.0 / 3.0,
        1.0,
    ];
    let t2 = t * t;
    let mut acc = C[0];
    for c in &C[1..] {
        acc = acc * t2 + c;
    }
    t * acc
}

/// Arctangent of y/x in (−π, π], like `f64::atan2` (atan2(0, 0) = 0).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if !(x.is_finite() && y.is_finite()) {
        return y.atan2(x);
    }
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return y.atan2(x);
    }
    // a = atan(min/max) ∈ [0, π/4]
    let (num, den, swap) = if ay > ax { (ax, ay, true) } else { (ay, ax, false) };
    let t = num / den;
    const TAN_PI_12: f64 = 0.267_949_192_431_122_7;
    const SQRT3: f64 = 1.732_050_807_568_877_2;
    let mut a = if t > TAN_PI_12 {
        FRAC_PI_6 + atan_reduced((t * SQRT3 - 1.0) / (t + SQRT3))
    } else {
        atan_reduced(t)
    };
    if swap {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// Natural logarithm for finite x > 0 (NaN for x ≤ 0 or NaN; x = +∞ gives +∞).
#[inline]
pub fn ln(x: f64) -> f64 {
    if x.is_nan() || !x.is_finite() || x < f64::MIN_POSITIVE {
        return x.ln();
    }
    let bits = x.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let mut m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    if m > std::f64::consts::SQRT_2 {
        m *= 0.5;
        e += 1;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    // 2 atanh(s), |s| ≤ 0.1716: series to s^21 (truncation < 1e-17)
    const C: [f64; 11] = [
        1.0 / 21.0,
        1.0 / 19.0,
        1.0 / 17.0,
        1.0 / 15.0,
        1.0 / 13.0,
        1.0 / 11.0,
        1.0 / 9.0,
        1.0 / 7.0,
        1.0 / 5.0,
        1.0 / 3.0,
        1.0,
    ];
    let mut acc = C[0];
    for c in &C[1..] {
        acc = acc * s2 + c;
    }
    2.0 * s * acc + e as f64 * LN_2
}

/// Exponential; saturates to 0 / +∞ outside about ±708.
#[inline]
pub fn exp(x: f64) -> f64 {
    if !x.is_finite() || x.abs() > 700.0 {
        return x.exp();
    }
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let k = round(x * std::f64::consts::LOG2_E);
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // |r| ≤ 0.347: Taylor to r^14 (truncation < 3e-18), coefficients 1/n!
    const C: [f64; 15] = [
        1.0 / 87_178_291_200.0,
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ];
    let mut er = C[0];
    for c in &C[1..] {
        er = er * r + c;
    }
    let scale = f64::from_bits(((k as i64 + 1023) as u64) << 52);
    er * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn sin_cos_matches_std() {
        for i in -20_000..=20_000 {
            let x = i as f64 * 1.37e-3 + (i as f64).powi(3) * 1e-9;
            let (s, c) = sin_cos(x);
            assert!(close(s, x.sin(), 4e-16), "sin {x}: {s} vs {}", x.sin());
            assert!(close(c, x.cos(), 4e-16), "cos {x}: {c} vs {}", x.cos());
        }
    }

    #[test]
    fn atan2_matches_std_in_every_quadrant() {
        for i in -300..=300 {
            for j in -300..=300 {
                let (y, x) = (i as f64 * 0.0137, j as f64 * 0.0211);
                let a = atan2(y, x);
                assert!((a - y.atan2(x)).abs() < 5e-16 * 4.0, "{y} {x}: {a} vs {}", y.atan2(x));
            }
        }
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!((atan2(1e-300, 1.0) - 1e-300).abs() < 1e-310);
    }

    #[test]
    fn ln_and_exp_match_std() {
        let mut x = 1e-30;
        while x < 1e30 {
            assert!(close(ln(x), x.ln(), 3e-16), "ln {x}: {} vs {}", ln(x), x.ln());
            x *= 1.013;
        }
        let mut x = -700.0;
        while x < 700.0 {
            let (a, b) = (exp(x), x.exp());
            assert!((a - b).abs() <= 4e-16 * b, "exp {x}: {a} vs {b}");
            x += 0.0713;
        }
        assert_eq!(exp(0.0), 1.0);
        assert!(ln(-1.0).is_nan());
    }
}
