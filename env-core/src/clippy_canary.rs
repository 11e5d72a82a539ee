//! A planted call of every method `env-core/clippy.toml` bans (the platform libm's
//! transcendental functions, `powi`, `mul_add`, num-complex's libm-backed methods), compiled only
//! under `--cfg aifm_clippy_canary`: `make lint` checks that clippy rejects each of them
//! (`docs/architecture.md`, "Determinism domain"). Not part of the library.
#![allow(clippy::unnecessary_cast, clippy::cast_lossless)]

use nalgebra::Complex;

/// Sum of every banned call (never called; only linted).
pub fn planted(x: f64, y: f32, z: Complex<f64>) -> f64 {
    [
        x.sin() as f64,
        x.cos() as f64,
        x.tan() as f64,
        x.sin_cos().0 as f64,
        x.asin() as f64,
        x.acos() as f64,
        x.atan() as f64,
        x.atan2(x) as f64,
        x.exp() as f64,
        x.exp_m1() as f64,
        x.exp2() as f64,
        x.ln() as f64,
        x.ln_1p() as f64,
        x.log(x) as f64,
        x.log2() as f64,
        x.log10() as f64,
        x.powf(x) as f64,
        x.powi(3) as f64,
        x.hypot(x) as f64,
        x.cbrt() as f64,
        x.sinh() as f64,
        x.cosh() as f64,
        x.tanh() as f64,
        x.asinh() as f64,
        x.acosh() as f64,
        x.atanh() as f64,
        x.mul_add(x, x) as f64,
        y.sin() as f64,
        y.cos() as f64,
        y.tan() as f64,
        y.sin_cos().0 as f64,
        y.asin() as f64,
        y.acos() as f64,
        y.atan() as f64,
        y.atan2(y) as f64,
        y.exp() as f64,
        y.exp_m1() as f64,
        y.ln() as f64,
        y.log10() as f64,
        y.powf(y) as f64,
        y.powi(3) as f64,
        y.hypot(y) as f64,
        y.cbrt() as f64,
        y.mul_add(y, y) as f64,
        z.norm(),
        z.arg(),
        z.ln().re,
        z.exp().re,
        z.sqrt().re,
        z.powf(x).re,
        z.to_polar().0,
        Complex::from_polar(x, x).re,
    ]
    .iter()
    .sum()
}
