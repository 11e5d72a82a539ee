//! Random-number helpers shared by the wind model and the environment: standard normals by
//! Box–Muller from any `RngCore`, consuming a fixed number of `next_u64` words per draw so that
//! every consumer's stream position is independent of the values drawn (the determinism
//! contract of `docs/architecture.md`). Uses `sqrt` and the portable `ln` and `sin_cos`
//! ([`super::portable`]), so the draws are the same bits on every machine.

use rand::RngCore;

/// Uniform on the open interval (0, 1) from the top 53 bits of one `next_u64`.
fn open_uniform<R: RngCore + ?Sized>(rng: &mut R) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / 9_007_199_254_740_992.0)
}

/// Two independent standard normals by the Box–Muller transform; consumes exactly two
/// `next_u64` words (`r = sqrt(−2 ln u1)`, `(r cos 2πu2, r sin 2πu2)`).
pub fn standard_normal_pair<R: RngCore + ?Sized>(rng: &mut R) -> (f64, f64) {
    let u1 = open_uniform(rng);
    let u2 = open_uniform(rng);
    let r = (-2.0 * super::portable::ln(u1)).sqrt();
    let (s, c) = super::portable::sin_cos(2.0 * std::f64::consts::PI * u2);
    (r * c, r * s)
}
