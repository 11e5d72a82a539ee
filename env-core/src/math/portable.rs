//! Portable elementary functions: the only way env-core computes a transcendental function.
//!
//! Model: the same inputs give the same bits on every machine. IEEE-754 makes +, −, ×, ÷ and √
//! correctly rounded (so identical everywhere), but not sin, exp, ln, pow...: the platform's libm
//! (glibc, with different routines chosen per CPU — FMA/AVX2 or generic —, musl, macOS, the MSVC
//! runtime) may differ in the last bit. So std's `sin`, `cos`, `tan`, `atan2`, `asin`, `acos`,
//! `exp`, `exp_m1`, `ln`, `log10`, `powf`, `powi`, `hypot`, `cbrt`, `sin_cos`, `mul_add`, ... are
//! banned in env-core (`env-core/clippy.toml`, `disallowed-methods`) and everything goes through
//! this module (`docs/architecture.md`, "Determinism domain").
//!
//! The hot-loop kernels are our own, generic over one `f64` or two SIMD lanes (`Lane`). They use
//! only the basic IEEE operations and exact bit manipulation, and are accurate to a few ulp on the
//! ranges used (each function's test checks it against `std` over its range):
//!
//! * [`sin_cos`]: fdlibm's minimax kernels after reduction by multiples of π/2 (Cody–Waite,
//!   three parts), |error| < 4e-16 for |x| < 1e5 (the `libm` crate beyond);
//! * [`atan2`]: reduction to |t| ≤ tan(π/12) and a degree-17 odd polynomial, |error| < 5e-16;
//! * [`ln`]: exponent split and an atanh series in s = (m − 1)/(m + 1), relative error < 3e-16;
//! * [`exp`]: reduction by multiples of ln 2 and a degree-11 polynomial, relative error < 4e-16.
//!
//! Everything else (and the kernels' rare out-of-range inputs) comes from the [`libm`] crate,
//! the Rust port of musl's libm (errors < 1 ulp): pure Rust, basic IEEE operations only, the same
//! code on every target (its only target-specific parts — sqrt, rint, fma — are correctly
//! rounded instructions, so give the same bits). Our kernels stay in the hot loop because they
//! are cheaper and vectorise over two lanes (instruction counts in the architecture notes).
//!
//! Fused multiply-add: none. Rust never contracts `a * b + c` into an FMA (whatever `-C
//! target-cpu`), and `mul_add` is banned: it is exact wherever it exists, but without hardware FMA
//! it is a software call ~20× slower, so the kernels are written with separate × and +.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, LN_2, PI};

// π/2 split in three parts of ≤ 33 significant bits (Cody–Waite): k·PI_2_A and k·PI_2_B are
// exact for |k| < 2^20.
const PI_2_A: f64 = 1.570_796_326_734_125_6;
const PI_2_B: f64 = 6.077_100_506_303_966e-11;
const PI_2_C: f64 = 2.022_266_248_795_950_6e-21;

/// Round to nearest (ties away from zero not guaranteed) for |x| < 2^51 without a libm call:
/// adding and subtracting 1.5·2^52 rounds to an integer in the FPU's round-to-nearest mode.
#[inline(always)]
fn round<T: Lane>(x: T) -> T {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    (x + T::splat(MAGIC)) - T::splat(MAGIC)
}

/// (sin r, cos r) for |r| ≤ π/4.
///
/// Minimax polynomials of degree 13 (sine) and 14 (cosine) with the coefficients of fdlibm's
/// `__kernel_sin` / `__kernel_cos` (|truncation| < 2^-58), evaluated in a split (Estrin-like)
/// order so the dependency chain is short; the cosine forms 1 − r²/2 with its rounding error
/// carried (as FreeBSD's `k_cos.c`), so both stay within about one ulp.
#[inline(always)]
fn sin_cos_reduced<T: Lane>(r: T) -> (T, T) {
    const S1: f64 = -1.666_666_666_666_663_243_48e-1;
    const S2: f64 = 8.333_333_333_322_489_461_24e-3;
    const S3: f64 = -1.984_126_982_985_794_931_34e-4;
    const S4: f64 = 2.755_731_370_707_006_767_89e-6;
    const S5: f64 = -2.505_076_025_340_686_341_95e-8;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    const C1: f64 = 4.166_666_666_666_660_190_37e-2;
    const C2: f64 = -1.388_888_888_887_410_957_49e-3;
    const C3: f64 = 2.480_158_728_947_672_941_78e-5;
    const C4: f64 = -2.755_731_435_139_066_330_35e-7;
    const C5: f64 = 2.087_572_321_298_174_827_90e-9;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;
    let k = T::splat;
    let z = r * r;
    let w = z * z;
    let sr = k(S2) + z * (k(S3) + z * k(S4)) + z * w * (k(S5) + z * k(S6));
    let s = r + (z * r) * (k(S1) + z * sr);
    let cr = z * (k(C1) + z * (k(C2) + z * k(C3))) + w * w * (k(C4) + z * (k(C5) + z * k(C6)));
    let hz = k(0.5) * z;
    let one_minus = k(1.0) - hz;
    let c = one_minus + (((k(1.0) - one_minus) - hz) + z * cr);
    (s, c)
}

/// (sin x, cos x).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= std::f64::consts::FRAC_PI_4 {
        return sin_cos_reduced(x);
    }
    sin_cos_far(x)
}

/// [`sin_cos`] for |x| > π/4.
#[inline]
fn sin_cos_far(x: f64) -> (f64, f64) {
    if !x.is_finite() || x.abs() > 1e5 {
        return libm::sincos(x);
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

/// atan(t) for |t| ≤ tan(π/12) ≈ 0.268: t (1 + z q(z)), z = t², with a degree-7 polynomial q
/// from Chebyshev interpolation (|truncation| < 1e-17), evaluated in Estrin order.
#[inline(always)]
fn atan_reduced<T: Lane>(t: T) -> T {
    const A1: f64 = -0.333_333_333_333_298_8;
    const A2: f64 = 0.199_999_999_987_140_44;
    const A3: f64 = -0.142_857_141_011_126_37;
    const A4: f64 = 0.111_110_978_044_861_84;
    const A5: f64 = -0.090_903_683_657_601_28;
    const A6: f64 = 0.076_793_230_488_841_93;
    const A7: f64 = -0.064_828_027_107_193_4;
    const A8: f64 = 0.044_375_920_079_045_915;
    let k = T::splat;
    let z = t * t;
    let z2 = z * z;
    let z4 = z2 * z2;
    let q = (k(A1) + k(A2) * z)
        + z2 * (k(A3) + k(A4) * z)
        + z4 * ((k(A5) + k(A6) * z) + z2 * (k(A7) + k(A8) * z));
    t + (t * z) * q
}

/// Arctangent of y/x in (−π, π], like `f64::atan2` (atan2(0, 0) = 0).
///
/// Reduction: a = atan(min/max) ∈ [0, π/4]; above tan(π/12) it uses
/// atan(t) = π/6 + atan((√3 t − 1)/(t + √3)), formed from the two magnitudes with one division.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    // y = ±0 (exact ±0 or ±π, the sign of π from the sign of y) and non-finite: libm
    if !(x.is_finite() && y.is_finite()) || y == 0.0 {
        return libm::atan2(y, x);
    }
    atan2_kernel(y, x)
}

/// [`atan2`] for finite (y, x), y ≠ 0, in lane arithmetic (branches as selects).
#[inline(always)]
fn atan2_kernel<T: Lane>(y: T, x: T) -> T {
    const TINY: f64 = 5.421_010_862_427_522e-20; // 2^-64, exact
    const TAN_PI_12: f64 = 0.267_949_192_431_122_7;
    const SQRT3: f64 = 1.732_050_807_568_877_2;
    let k = T::splat;
    let (ax, ay) = (x.abs(), y.abs());
    // a = atan(num/den) ∈ [0, π/4]
    let swap = ay.gt(ax);
    let (num, den) = (T::select(swap, ax, ay), T::select(swap, ay, ax));
    // keep √3·num + den finite (the ratio is unchanged up to underflow of num)
    let big = den.gt(k(1e300));
    let (num, den) = (T::select(big, num * k(TINY), num), T::select(big, den * k(TINY), den));
    // above tan(π/12): atan(t) = π/6 + atan((√3 t − 1)/(t + √3)), one division either way
    let far = num.gt(k(TAN_PI_12) * den);
    let t = T::select(far, num * k(SQRT3) - den, num) / T::select(far, num + den * k(SQRT3), den);
    let p = atan_reduced(t);
    let a = T::select(far, k(FRAC_PI_6) + p, p);
    let a = T::select(swap, k(FRAC_PI_2) - a, a);
    let a = T::select(k(0.0).gt(x), k(PI) - a, a);
    T::select(k(0.0).gt(y), -a, a)
}

/// Natural logarithm for finite x > 0 (NaN for x ≤ 0 or NaN; x = +∞ gives +∞).
#[inline]
pub fn ln(x: f64) -> f64 {
    if x.is_nan() || !x.is_finite() || x < f64::MIN_POSITIVE {
        return libm::log(x);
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
        return libm::exp(x);
    }
    exp_kernel(x)
}

/// [`exp`] for finite |x| ≤ 700, in lane arithmetic.
#[inline(always)]
fn exp_kernel<T: Lane>(x: T) -> T {
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let c = T::splat;
    let k = round(x * c(std::f64::consts::LOG2_E));
    let r = (x - k * c(LN2_HI)) - k * c(LN2_LO);
    // |r| ≤ 0.347: e^r = 1 + r P(r), P of degree 10 from Chebyshev interpolation of the
    // degree-11 polynomial (|truncation| < 2e-17), evaluated in Estrin order
    const D: [f64; 11] = [
        1.0,
        0.500_000_000_000_001_9,
        0.166_666_666_666_666_8,
        0.041_666_666_666_487_95,
        0.008_333_333_333_319_589,
        0.001_388_888_895_235_286_3,
        0.000_198_412_698_900_764_03,
        2.480_148_544_156_131_3e-5,
        2.755_724_088_722_987e-6,
        2.763_265_472_252_779e-7,
        2.511_004_920_481_865_8e-8,
    ];
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p = (c(D[0]) + c(D[1]) * r)
        + r2 * (c(D[2]) + c(D[3]) * r)
        + r4 * ((c(D[4]) + c(D[5]) * r) + r2 * (c(D[6]) + c(D[7]) * r))
        + r8 * ((c(D[8]) + c(D[9]) * r) + r2 * c(D[10]));
    let er = c(1.0) + r * p;
    let scale = k.map(|k| f64::from_bits(((k as i64 + 1023) as u64) << 52));
    er * scale
}

/// Sine ([`sin_cos`]'s first half).
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// Cosine ([`sin_cos`]'s second half).
#[inline]
pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

/// Arctangent in [−π/2, π/2] ([`atan2`]`(x, 1)`).
#[inline]
pub fn atan(x: f64) -> f64 {
    atan2(x, 1.0)
}

/// Tangent (`libm::tan`, musl).
#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

/// Arcsine in [−π/2, π/2], NaN outside [−1, 1] (`libm::asin`, musl).
#[inline]
pub fn asin(x: f64) -> f64 {
    libm::asin(x)
}

/// Arccosine in [0, π], NaN outside [−1, 1] (`libm::acos`, musl).
#[inline]
pub fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// eˣ − 1, accurate near 0 (`libm::expm1`, musl).
#[inline]
pub fn exp_m1(x: f64) -> f64 {
    libm::expm1(x)
}

/// Base-10 logarithm (`libm::log10`, musl).
#[inline]
pub fn log10(x: f64) -> f64 {
    libm::log10(x)
}

/// xʸ (`libm::pow`, musl; IEEE special cases as `f64::powf`).
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// √(x² + y²) without undue overflow or underflow (`libm::hypot`, musl).
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// Cube root, correctly rounded (`libm::cbrt`, CORE-MATH).
#[inline]
pub fn cbrt(x: f64) -> f64 {
    libm::cbrt(x)
}

/// Hyperbolic tangent (`libm::tanh`, musl).
#[inline]
pub fn tanh(x: f64) -> f64 {
    libm::tanh(x)
}

/// The arithmetic of the hot loops, generic over one `f64` or two `f64` lanes ([`F2`]: the right
/// and left halves of the mechanism, or the two wings, computed together with packed SIMD
/// operations). Every lane operation is the IEEE operation of `f64` on that lane, and the
/// branches of the scalar code become per-lane selects, so each lane gives the same bits as the
/// scalar code.
pub(crate) trait Lane:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// Per-lane booleans.
    type Mask: Copy;
    /// Number of lanes.
    const N: usize;
    /// All lanes `x`.
    fn splat(x: f64) -> Self;
    /// Lane `i`.
    fn get(self, i: usize) -> f64;
    /// Lane-wise `f`.
    fn map(self, f: impl Fn(f64) -> f64) -> Self;
    /// Lane `i` set to `f(i)`.
    fn map_index(self, f: impl Fn(usize) -> f64) -> Self;
    /// Lane-wise square root.
    fn sqrt(self) -> Self;
    /// Lane-wise `f64::max(self, 0)`.
    fn max0(self) -> Self;
    /// Lane-wise |x|.
    fn abs(self) -> Self;
    /// Lane-wise `f64::clamp(self, 0, 1)`.
    fn clamp01(self) -> Self;
    /// Lane-wise ≥.
    fn ge(self, o: Self) -> Self::Mask;
    /// Lane-wise >.
    fn gt(self, o: Self) -> Self::Mask;
    /// Lane-wise ≤.
    fn le(self, o: Self) -> Self::Mask;
    /// Lane-wise `if m { a } else { b }`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// Every lane true.
    fn all(m: Self::Mask) -> bool;
    /// Some lane true.
    fn any(m: Self::Mask) -> bool;
    /// Lane-wise [`sin_cos`].
    fn sin_cos(self) -> (Self, Self);
    /// Lane-wise [`atan2`]`(self, x)`.
    fn atan2(self, x: Self) -> Self;
    /// Lane-wise [`exp`].
    fn exp(self) -> Self;
}

impl Lane for f64 {
    type Mask = bool;
    const N: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn get(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        f(self)
    }
    #[inline(always)]
    fn map_index(self, f: impl Fn(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max0(self) -> Self {
        self.max(0.0)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn clamp01(self) -> Self {
        self.clamp(0.0, 1.0)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn all(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        sin_cos(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        atan2(self, x)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        exp(self)
    }
}

/// Two `f64` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct F2(pub [f64; 2]);

/// On x86-64 the lane arithmetic is SSE2's packed instructions, written out (SSE2 is part of the
/// x86-64 baseline: no target flag). Each is the IEEE operation of `f64` on both lanes, so the
/// bits of the scalar code; written as two scalar operations the optimiser vectorised only some
/// chains and split the rest into scalar operations, shuffles and spills (heading-v0 control
/// step: 104,244 → 95,266 callgrind instructions).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod sse2 {
    use super::F2;
    use std::arch::x86_64::{__m128d, _mm_cvtsd_f64, _mm_set_pd, _mm_unpackhi_pd};

    // SAFETY (every `unsafe` block here): these intrinsics need only SSE2, which every x86-64
    // CPU has (the target's baseline features include it); they take and return values, no
    // pointers.

    #[inline(always)]
    pub(super) fn pack(a: F2) -> __m128d {
        unsafe { _mm_set_pd(a.0[1], a.0[0]) }
    }

    #[inline(always)]
    pub(super) fn unpack(v: __m128d) -> F2 {
        unsafe { F2([_mm_cvtsd_f64(v), _mm_cvtsd_f64(_mm_unpackhi_pd(v, v))]) }
    }

    macro_rules! op {
        ($($mm:ident),*) => {$(
            #[inline(always)]
            pub(super) fn $mm(a: __m128d, b: __m128d) -> __m128d {
                unsafe { std::arch::x86_64::$mm(a, b) }
            }
        )*};
    }
    op!(_mm_add_pd, _mm_sub_pd, _mm_mul_pd, _mm_div_pd);
    op!(_mm_cmpge_pd, _mm_cmpgt_pd, _mm_cmple_pd, _mm_cmplt_pd, _mm_cmpneq_pd);
    op!(_mm_xor_pd, _mm_andnot_pd);

    /// −a: the sign bits flipped (what `-x` is on `f64`).
    #[inline(always)]
    pub(super) fn neg(a: __m128d) -> __m128d {
        _mm_xor_pd(a, unsafe { std::arch::x86_64::_mm_set1_pd(-0.0) })
    }

    /// |a|: the sign bits cleared (what `f64::abs` is).
    #[inline(always)]
    pub(super) fn abs(a: __m128d) -> __m128d {
        _mm_andnot_pd(unsafe { std::arch::x86_64::_mm_set1_pd(-0.0) }, a)
    }

    #[inline(always)]
    pub(super) fn sqrt(a: __m128d) -> __m128d {
        unsafe { std::arch::x86_64::_mm_sqrt_pd(a) }
    }

    /// Lane-wise `if m { a } else { b }` for a comparison's all-ones / all-zeros lanes `m`.
    #[inline(always)]
    pub(super) fn select(m: __m128d, a: __m128d, b: __m128d) -> __m128d {
        use std::arch::x86_64::{_mm_and_pd, _mm_or_pd};
        unsafe { _mm_or_pd(_mm_and_pd(m, a), _mm_andnot_pd(m, b)) }
    }

    /// The lanes' sign bits (bit 0 lane 0): all-ones lanes of a comparison give 1.
    #[inline(always)]
    pub(super) fn movemask(m: __m128d) -> i32 {
        unsafe { std::arch::x86_64::_mm_movemask_pd(m) }
    }
}

/// A per-lane comparison result of [`F2`]: on x86-64 the packed compare's all-ones (true) or
/// all-zeros (false) lanes.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct M2(std::arch::x86_64::__m128d);

/// A per-lane comparison result of [`F2`].
#[cfg(not(target_arch = "x86_64"))]
pub(crate) type M2 = [bool; 2];

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt, $mm:ident) => {
        impl std::ops::$tr for F2 {
            type Output = F2;
            #[cfg(target_arch = "x86_64")]
            #[inline(always)]
            fn $f(self, o: F2) -> F2 {
                sse2::unpack(sse2::$mm(sse2::pack(self), sse2::pack(o)))
            }
            #[cfg(not(target_arch = "x86_64"))]
            #[inline(always)]
            fn $f(self, o: F2) -> F2 {
                F2([self.0[0] $op o.0[0], self.0[1] $op o.0[1]])
            }
        }
    };
}
lane_op!(Add, add, +, _mm_add_pd);
lane_op!(Sub, sub, -, _mm_sub_pd);
lane_op!(Mul, mul, *, _mm_mul_pd);
lane_op!(Div, div, /, _mm_div_pd);

impl std::ops::Neg for F2 {
    type Output = F2;
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn neg(self) -> F2 {
        sse2::unpack(sse2::neg(sse2::pack(self)))
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn neg(self) -> F2 {
        F2([-self.0[0], -self.0[1]])
    }
}

impl F2 {
    /// Lane-wise <.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn lt(self, o: Self) -> M2 {
        M2(sse2::_mm_cmplt_pd(sse2::pack(self), sse2::pack(o)))
    }
    /// Lane-wise ≠ 0 (true for NaN, as `!=`).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn ne0(self) -> M2 {
        M2(sse2::_mm_cmpneq_pd(sse2::pack(self), sse2::pack(F2::splat(0.0))))
    }
    /// Lane-wise <.
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn lt(self, o: Self) -> M2 {
        [self.0[0] < o.0[0], self.0[1] < o.0[1]]
    }
    /// Lane-wise ≠ 0 (true for NaN, as `!=`).
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn ne0(self) -> M2 {
        [self.0[0] != 0.0, self.0[1] != 0.0]
    }
}

impl Lane for F2 {
    type Mask = M2;
    const N: usize = 2;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F2([x, x])
    }
    #[inline(always)]
    fn get(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        F2([f(self.0[0]), f(self.0[1])])
    }
    #[inline(always)]
    fn map_index(self, f: impl Fn(usize) -> f64) -> Self {
        F2([f(0), f(1)])
    }
    #[inline(always)]
    fn max0(self) -> Self {
        F2([self.0[0].max(0.0), self.0[1].max(0.0)])
    }
    #[inline(always)]
    fn clamp01(self) -> Self {
        F2([self.0[0].clamp(0.0, 1.0), self.0[1].clamp(0.0, 1.0)])
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn sqrt(self) -> Self {
        sse2::unpack(sse2::sqrt(sse2::pack(self)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn abs(self) -> Self {
        sse2::unpack(sse2::abs(sse2::pack(self)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn ge(self, o: Self) -> M2 {
        M2(sse2::_mm_cmpge_pd(sse2::pack(self), sse2::pack(o)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn gt(self, o: Self) -> M2 {
        M2(sse2::_mm_cmpgt_pd(sse2::pack(self), sse2::pack(o)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn le(self, o: Self) -> M2 {
        M2(sse2::_mm_cmple_pd(sse2::pack(self), sse2::pack(o)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn select(m: M2, a: Self, b: Self) -> Self {
        sse2::unpack(sse2::select(m.0, sse2::pack(a), sse2::pack(b)))
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn all(m: M2) -> bool {
        sse2::movemask(m.0) == 3
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn any(m: M2) -> bool {
        sse2::movemask(m.0) != 0
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn sqrt(self) -> Self {
        F2([self.0[0].sqrt(), self.0[1].sqrt()])
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn abs(self) -> Self {
        F2([self.0[0].abs(), self.0[1].abs()])
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn ge(self, o: Self) -> M2 {
        [self.0[0] >= o.0[0], self.0[1] >= o.0[1]]
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn gt(self, o: Self) -> M2 {
        [self.0[0] > o.0[0], self.0[1] > o.0[1]]
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn le(self, o: Self) -> M2 {
        [self.0[0] <= o.0[0], self.0[1] <= o.0[1]]
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn select(m: M2, a: Self, b: Self) -> Self {
        F2([if m[0] { a.0[0] } else { b.0[0] }, if m[1] { a.0[1] } else { b.0[1] }])
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn all(m: M2) -> bool {
        m[0] & m[1]
    }
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn any(m: M2) -> bool {
        m[0] | m[1]
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let q = std::f64::consts::FRAC_PI_4;
        if Self::all(self.abs().le(F2::splat(q))) {
            sin_cos_reduced(self)
        } else {
            let (a, b) = (sin_cos(self.0[0]), sin_cos(self.0[1]));
            (F2([a.0, b.0]), F2([a.1, b.1]))
        }
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // per lane: x and y finite (|·| < ∞ is false for NaN) and y ≠ 0
        let inf = F2::splat(f64::INFINITY);
        if Self::all(x.abs().lt(inf)) && Self::all(self.abs().lt(inf)) && Self::all(self.ne0()) {
            atan2_kernel(self, x)
        } else {
            F2([atan2(self.0[0], x.0[0]), atan2(self.0[1], x.0[1])])
        }
    }
    #[inline(always)]
    fn exp(self) -> Self {
        // per lane: finite and |x| ≤ 700, i.e. |x| ≤ 700 (false for NaN and ±∞)
        if Self::all(self.abs().le(F2::splat(700.0))) {
            exp_kernel(self)
        } else {
            F2([exp(self.0[0]), exp(self.0[1])])
        }
    }
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // the reference values come from std (the platform libm)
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

    /// |a − b| in units in the last place of b.
    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        let ulp = f64::from_bits(b.abs().to_bits() + 1) - b.abs();
        (a - b).abs() / ulp
    }

    /// Geometric grid of `n` points over ±[lo, hi] and 0.
    fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
        let r = (hi / lo).powf(1.0 / n as f64);
        (0..n)
            .flat_map(move |i| {
                let x = lo * r.powi(i as i32);
                [x, -x]
            })
            .chain([0.0])
    }

    #[test]
    fn libm_backed_functions_are_within_one_ulp_of_std() {
        let check = |name: &str,
                     f: fn(f64) -> f64,
                     g: fn(f64) -> f64,
                     xs: &mut dyn Iterator<Item = f64>| {
            for x in xs {
                let (a, b) = (f(x), g(x));
                assert!(
                    a.is_nan() && b.is_nan() || ulps(a, b) <= 1.0,
                    "{name}({x:e}): {a:e} vs {b:e}"
                );
            }
        };
        check("tan", tan, f64::tan, &mut grid(1e-300, 1e4, 4000));
        check("asin", asin, f64::asin, &mut grid(1e-300, 1.0, 4000));
        check("acos", acos, f64::acos, &mut grid(1e-300, 1.0, 4000));
        check("exp_m1", exp_m1, f64::exp_m1, &mut grid(1e-300, 700.0, 4000));
        check("log10", log10, f64::log10, &mut grid(1e-300, 1e300, 4000));
        check("cbrt", cbrt, f64::cbrt, &mut grid(1e-300, 1e300, 4000));
        check("tanh", tanh, f64::tanh, &mut grid(1e-300, 30.0, 4000));
        check("atan", atan, f64::atan, &mut grid(1e-300, 1e300, 4000));
        check("sin", sin, f64::sin, &mut grid(1e-300, 1e4, 4000));
        check("cos", cos, f64::cos, &mut grid(1e-300, 1e4, 4000));
        for x in grid(1e-3, 1e3, 300) {
            for y in grid(1e-3, 30.0, 60) {
                let (a, b) = (powf(x.abs(), y), x.abs().powf(y));
                assert!(ulps(a, b) <= 1.0, "powf({x:e}, {y:e}): {a:e} vs {b:e}");
                let (a, b) = (hypot(x, y), x.hypot(y));
                assert!(ulps(a, b) <= 1.0, "hypot({x:e}, {y:e}): {a:e} vs {b:e}");
            }
        }
        assert!(asin(1.5).is_nan() && log10(-1.0).is_nan() && powf(-2.0, 0.5).is_nan());
        assert_eq!((powf(0.0, 0.0), hypot(f64::INFINITY, f64::NAN)), (1.0, f64::INFINITY));
    }

    #[test]
    fn kernels_fall_back_to_libm_outside_their_range() {
        for x in [1e5 + 0.5, -3e7, 1e300, f64::INFINITY, f64::NAN] {
            let (s, c) = sin_cos(x);
            let (ls, lc) = libm::sincos(x);
            assert_eq!((s.to_bits(), c.to_bits()), (ls.to_bits(), lc.to_bits()), "sin_cos({x})");
            assert!(ulps(s, x.sin()) <= 1.0 || s.is_nan(), "sin({x})");
        }
        for x in [-745.0, -701.0, 701.0, 709.7, f64::NEG_INFINITY, f64::INFINITY] {
            assert_eq!(exp(x).to_bits(), libm::exp(x).to_bits(), "exp({x})");
            assert!(ulps(exp(x), x.exp()) <= 1.0, "exp({x})");
        }
        for x in [5e-324, 1e-310, 0.0, f64::INFINITY] {
            assert_eq!(ln(x).to_bits(), libm::log(x).to_bits(), "ln({x})");
            assert!(ulps(ln(x), x.ln()) <= 1.0, "ln({x})");
        }
        for (y, x) in
            [(0.0, -0.0), (-0.0, -1.0), (f64::INFINITY, f64::NEG_INFINITY), (1.0, f64::NAN)]
        {
            assert_eq!(atan2(y, x).to_bits(), libm::atan2(y, x).to_bits(), "atan2({y}, {x})");
            let b = y.atan2(x);
            assert!(atan2(y, x).to_bits() == b.to_bits() || b.is_nan(), "atan2({y}, {x})");
        }
    }
}
