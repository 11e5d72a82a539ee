//! Atmospheric disturbances: mean wind (with an optional shear profile), Dryden turbulence as a
//! frozen field, and discrete gusts.
//!
//! Model: the air velocity (velocity *of the air*, m/s, world frame: x forward/north-ish,
//! y left, z up; docs/model.md) near the vehicle is `mean(h) + turbulence + Σ gusts`, plus the
//! rotary turbulence `ω_g × r` at a point r from the CG ([`AirSample`]).
//!
//! * **Mean wind**: `steady_w`, its horizontal part scaled with height by [`Shear`] (uniform,
//!   MIL-F-8785C's logarithmic profile, or a power law).
//! * **Turbulence** is the Dryden low-altitude model of MIL-F-8785C §3.7.2 / MIL-HDBK-1797
//!   App. A (h < 1000 ft): `L_w = h`, `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`,
//!   `σ_w = 0.1 W20`, `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4` (h in ft, clamped to
//!   10…1000 ft as the standard's low-altitude model does; lengths converted to m). It is a
//!   **field frozen in the air mass** (Taylor's hypothesis, as the standard assumes), carried
//!   by the mean wind, with **world-aligned axes**: u along the horizontal mean wind (world x in
//!   calm air), v horizontal to its left, w up (the standard's low-altitude axes are aligned
//!   with the mean wind, not the body). **Sampling**: the vehicle reads the field along its
//!   path through the air mass, so the shaping filters are driven by the distance flown
//!   relative to the mean wind, `Δs = |v − mean| dt` per physics step (the speed floored at
//!   [`DRYDEN_MIN_AIRSPEED_M_S`]), not by time: the spatial spectra are the standard's with
//!   Ω = ω/V. Turning the vehicle moves nothing in the field (a heading change at frozen
//!   time leaves the world-frame turbulence unchanged); a vehicle drifting with the wind reads
//!   the field slowly. `u` is first-order Gauss–Markov (autocorrelation `exp(−Δs/L)`), `v`
//!   and `w` the Dryden transverse form `σ sqrt(L/(πV)) (1 + √3 L s/V) / (1 + L s/V)²`
//!   (autocorrelation `(1 − Δs/(2L)) exp(−Δs/L)`). Each is discretised EXACTLY: a
//!   unit-variance state-space process advanced by its exact transition matrix Φ over Δs and
//!   the exact discrete noise covariance `Q = I − Φ Φᵀ`, scaled by the current σ at the
//!   output, so the stationary variance is σ² for any step.
//! * **Rotary turbulence** (MIL-F-8785C §3.7.2.2, the forms of MIL-HDBK-1797 and MATLAB's
//!   Dryden block): `H_p(s) = σ_w √(0.8/V) (π/(4b))^{1/6} / (L_w^{1/3} (1 + 4b s/(πV)))`,
//!   `H_q(s) = (s/V) / (1 + 4b s/(πV)) H_w(s)`, `H_r(s) = (s/V) / (1 + 3b s/(πV)) H_v(s)`
//!   (b the span). In distance, `s/V = d/ds`: p_g is a first-order Gauss–Markov process of
//!   length 4b/π and variance `σ_p² = 0.1 π² σ_w² (π/(4b))^{1/3} / (b L_w^{2/3})`; q_g and r_g
//!   are the along-track gradients of the vertical and lateral gust, low-passed over 4b/π
//!   and 3b/π (exact first-order filters for the gust held over Δs). They are the rates of the
//!   air in the track axes (x along the horizontal track through the air, y left, z up):
//!   `p_g = ∂w/∂y`, `q_g = −∂w/∂x`, `r_g = ∂v/∂x`, so that the air at r moves as
//!   `ω_g × r` (the sign choice among the specifications' ± that makes this true in FLU). The
//!   vehicle applies them where they act: every wing strip and tail surface sees the body
//!   rate relative to the air, `ω − ω_g` (see `vehicle.rs`). The q_g and r_g filters start
//!   settled on the first step's gust.
//! * **Discrete gusts** ([`Gust`]) are functions of the time since their start (the vehicle
//!   flies into them at V, so the standard's gust length is d_m = V d); the tail surfaces,
//!   [`Airframe::tail_arm_m`] behind the wings, meet them `tail_arm / V` later (transport
//!   delay along the body, V the speed through the air).
//!
//! The named levels light / moderate / severe use W20 = 1.5 / 3 / 6 m/s, scaled for this
//! vehicle (see [`Turbulence`]); the standard's own W20 = 15 / 30 / 45 kt (its light /
//! moderate / severe) is `Turbulence::MilSpec`. Randomness: standard normals by Box–Muller from
//! a caller-supplied `RngCore`; with turbulence on, [`Wind::reset`] and every [`Wind::step`]
//! consume exactly [`U64_PER_DRAW`] `next_u64` words (6 normals: u, v, v, w, w, p) whatever the
//! level, dt or inputs; with turbulence `Off` nothing is drawn. Sources: MIL-F-8785C §3.7
//! (Dryden forms, low-altitude scales, wind shear, discrete gust), MIL-HDBK-1797 App. A,
//! MATLAB Aerospace Blockset "Dryden Wind Turbulence Model (Continuous)" (the rotary forms and
//! their sign variants); `docs/model.md` §8.

use nalgebra::Vector3;
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::math::rng::standard_normal_pair;

/// Lowest altitude used by the Dryden low-altitude model (10 ft), m.
pub const DRYDEN_MIN_ALTITUDE_M: f64 = 10.0 * FT;
/// Highest altitude of the low-altitude model (1000 ft), m; higher inputs are clamped.
pub const DRYDEN_MAX_ALTITUDE_M: f64 = 1000.0 * FT;
/// Speed floor through the air mass for the frozen-field sampling and the gust's tail delay,
/// m/s (hover stays well-defined).
pub const DRYDEN_MIN_AIRSPEED_M_S: f64 = 0.5;
/// `next_u64` words consumed by [`Wind::reset`] and by each [`Wind::step`] when turbulence is on.
pub const U64_PER_DRAW: usize = 6;

const FT: f64 = 0.3048;
const KNOT: f64 = 1852.0 / 3600.0;
const SQRT3: f64 = 1.732_050_807_568_877_2;

/// Error from [`WindConfig::validate`], naming the field and its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindConfigError {
    /// A field is NaN, infinite or outside its range.
    #[error("wind.{field} = {value} is out of range; valid: {valid}")]
    OutOfRange {
        /// Path of the field, e.g. `gusts[1].duration_s`.
        field: String,
        /// The offending value.
        value: f64,
        /// The valid range in words.
        valid: &'static str,
    },
}

/// Turbulence intensity.
///
/// The named levels are **scaled for a 5 m/s micro air vehicle**: they keep the MIL-F-8785C
/// low-altitude Dryden shape (length scales and the σ_u/σ_w ratio at the flight altitude) but
/// set the reference wind W20 to 1.5 / 3 / 6 m/s, i.e. σ_w = 0.15 / 0.3 / 0.6 m/s (at 10 m
/// altitude σ_u ≈ 0.28 / 0.57 / 1.1 m/s, 6 / 11 / 23 % of the cruise speed). The standard's own
/// "light" (W20 = 15 kt) gives σ_u ≈ 1.45 m/s at 10 m, 29 % of this vehicle's airspeed, and is
/// available as [`Turbulence::MilSpec`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Turbulence {
    /// No turbulence; no random numbers are drawn.
    #[default]
    Off,
    /// MAV-scale light: Dryden low-altitude shape, W20 = 1.5 m/s (2.9 kt, 0.19 × the
    /// standard's light W20 = 15 kt).
    Light,
    /// MAV-scale moderate: W20 = 3 m/s (5.8 kt, 0.19 × the standard's moderate 30 kt).
    Moderate,
    /// MAV-scale severe: W20 = 6 m/s (11.7 kt, 0.26 × the standard's severe 45 kt and still
    /// below its light, 15 kt).
    Severe,
    /// MIL-F-8785C low-altitude Dryden with reference wind W20 [knots] (15 / 30 / 45 for the
    /// standard's light / moderate / severe).
    MilSpec {
        /// Wind speed at 20 ft, knots (≥ 0).
        w20_knots: f64,
    },
    /// Fixed intensities (m/s, ≥ 0) and length scales (m, > 0), independent of altitude.
    Custom {
        /// Longitudinal σ, m/s.
        sigma_u: f64,
        /// Lateral σ, m/s.
        sigma_v: f64,
        /// Vertical σ, m/s.
        sigma_w: f64,
        /// Longitudinal length scale, m.
        length_u: f64,
        /// Lateral length scale, m.
        length_v: f64,
        /// Vertical length scale, m.
        length_w: f64,
    },
}

/// Dryden intensities and length scales in the `(u, v, w)` turbulence axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenParams {
    /// Standard deviations `[σ_u, σ_v, σ_w]`, m/s.
    pub sigma: [f64; 3],
    /// Length scales `[L_u, L_v, L_w]`, m.
    pub length: [f64; 3],
}

impl Turbulence {
    /// `Custom` from `[σ_u, σ_v, σ_w]` (m/s) and `[L_u, L_v, L_w]` (m).
    pub fn custom(sigma: [f64; 3], length: [f64; 3]) -> Self {
        let ([sigma_u, sigma_v, sigma_w], [length_u, length_v, length_w]) = (sigma, length);
        Turbulence::Custom { sigma_u, sigma_v, sigma_w, length_u, length_v, length_w }
    }

    /// Dryden parameters at `altitude_m` (m above ground; clamped to
    /// [`DRYDEN_MIN_ALTITUDE_M`]…[`DRYDEN_MAX_ALTITUDE_M`], NaN counts as the minimum).
    /// `None` when turbulence is off.
    pub fn params(&self, altitude_m: f64) -> Option<DrydenParams> {
        let w20_kt = match *self {
            Turbulence::Off => return None,
            Turbulence::Light => 1.5 / KNOT,
            Turbulence::Moderate => 3.0 / KNOT,
            Turbulence::Severe => 6.0 / KNOT,
            Turbulence::MilSpec { w20_knots } => w20_knots,
            Turbulence::Custom { sigma_u, sigma_v, sigma_w, length_u, length_v, length_w } => {
                let (sigma, length) = ([sigma_u, sigma_v, sigma_w], [length_u, length_v, length_w]);
                return Some(DrydenParams { sigma, length });
            }
        };
        let (lo, hi) = (DRYDEN_MIN_ALTITUDE_M / FT, DRYDEN_MAX_ALTITUDE_M / FT);
        let h_ft = if altitude_m.is_nan() { lo } else { (altitude_m / FT).clamp(lo, hi) };
        let d = 0.177 + 0.000823 * h_ft;
        let sigma_w = 0.1 * w20_kt * KNOT;
        let sigma_uv = sigma_w / crate::math::portable::powf(d, 0.4);
        let l_uv = h_ft / crate::math::portable::powf(d, 1.2) * FT;
        Some(DrydenParams { sigma: [sigma_uv, sigma_uv, sigma_w], length: [l_uv, l_uv, h_ft * FT] })
    }
}

/// Time profile of a discrete gust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GustShape {
    /// MIL-F-8785C §3.7.3 discrete gust: `A/2 (1 − cos(π s/d))` rising over `0 ≤ s ≤ d`
    /// (s = t − t0), then held at A. Default.
    #[default]
    MilRamp,
    /// The v0 full 1 − cosine: `A/2 (1 − cos(2π s/d))` over `0 ≤ s ≤ d`, back to 0 after it.
    FullCosine,
}

/// Discrete gust in the world frame, a function of time since its start (the vehicle flies
/// into it at its airspeed V, so the standard's gust length is d_m = V·d).
/// [`GustShape::MilRamp`]: `v = A/2 (1 − cos(π s/d))` for `0 ≤ s ≤ d`, `A` after it, 0
/// before; [`GustShape::FullCosine`]: `v = A/2 (1 − cos(2π s/d))` for `0 ≤ s ≤ d`, else 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gust {
    /// Start time t0, s (finite, ≥ 0).
    pub start_s: f64,
    /// Duration d, s (finite, > 0): the rise time of the MIL ramp, the whole full cosine.
    pub duration_s: f64,
    /// Gust amplitude A in the world frame, m/s (the held value of the MIL ramp, the peak of
    /// the full cosine at t0 + d/2).
    pub amplitude_w: [f64; 3],
    /// Time profile. `mil_ramp`.
    pub shape: GustShape,
}

impl Default for Gust {
    /// A 1 s MIL ramp starting at t = 0 with zero amplitude (a harmless placeholder).
    fn default() -> Self {
        Self { start_s: 0.0, duration_s: 1.0, amplitude_w: [0.0; 3], shape: GustShape::MilRamp }
    }
}

impl Gust {
    /// Air velocity of this gust at time `t` (s), world frame, m/s.
    pub fn velocity_w(&self, t: f64) -> Vector3<f64> {
        let s = t - self.start_s;
        if s.is_nan() || s < 0.0 {
            return Vector3::zeros();
        }
        let f = match self.shape {
            GustShape::MilRamp if s >= self.duration_s => 1.0,
            GustShape::MilRamp => {
                0.5 * (1.0 - crate::math::portable::cos(std::f64::consts::PI * s / self.duration_s))
            }
            GustShape::FullCosine if s > self.duration_s => 0.0,
            GustShape::FullCosine => {
                0.5 * (1.0
                    - crate::math::portable::cos(2.0 * std::f64::consts::PI * s / self.duration_s))
            }
        };
        Vector3::from(self.amplitude_w) * f
    }
}

/// Height profile of the mean wind (applied to the horizontal part of `steady_w`, which is its
/// value at the reference height; the vertical part is uniform).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shear {
    /// The same mean wind at every height. Default.
    #[default]
    Uniform,
    /// Logarithmic profile, MIL-F-8785C §3.7.2.3 (wind shear):
    /// `u(h) = u_ref ln(h/z0) / ln(h_ref/z0)` for `h > z0`, 0 at and below `z0`. The standard
    /// takes `h_ref` = 20 ft ([`MIL_REFERENCE_HEIGHT_M`]) and `z0` = 0.15 ft for its terminal
    /// (category C) phases, 2 ft for the others ([`MIL_ROUGHNESS_C_M`], [`MIL_ROUGHNESS_M`]).
    Log {
        /// Surface roughness length z0, m (> 0).
        roughness_m: f64,
        /// Height at which `steady_w` holds, m (> z0).
        reference_height_m: f64,
    },
    /// Power law `u(h) = u_ref (h/h_ref)^α` for `h > 0`, 0 below (α ≈ 1/7 over open
    /// terrain; Hellmann's form, e.g. IEC 61400-1 uses α = 0.2).
    Power {
        /// Exponent α (0…1).
        exponent: f64,
        /// Height at which `steady_w` holds, m (> 0).
        reference_height_m: f64,
    },
}

/// MIL-F-8785C's reference height of the wind speed W20 (20 ft), m.
pub const MIL_REFERENCE_HEIGHT_M: f64 = 20.0 * FT;
/// MIL-F-8785C's roughness length for category C (terminal) flight phases (0.15 ft), m.
pub const MIL_ROUGHNESS_C_M: f64 = 0.15 * FT;
/// MIL-F-8785C's roughness length for the other flight phases (2 ft), m.
pub const MIL_ROUGHNESS_M: f64 = 2.0 * FT;

impl Shear {
    /// Ratio of the horizontal mean wind at height `h` (m above ground) to its reference
    /// value (a non-finite height counts as the reference height).
    pub fn factor(&self, h: f64) -> f64 {
        match *self {
            Shear::Uniform => 1.0,
            _ if !h.is_finite() => 1.0,
            Shear::Log { roughness_m: z0, reference_height_m: h_ref } => {
                if h <= z0 {
                    0.0
                } else {
                    let ln = crate::math::portable::ln;
                    ln(h / z0) / ln(h_ref / z0)
                }
            }
            Shear::Power { exponent, reference_height_m: h_ref } => {
                if h <= 0.0 {
                    0.0
                } else {
                    crate::math::portable::powf(h / h_ref, exponent)
                }
            }
        }
    }
}

/// Wind configuration. All disturbances are optional; the default is calm air.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindConfig {
    /// Mean air velocity in the world frame, m/s (at the shear's reference height).
    pub steady_w: [f64; 3],
    /// Height profile of the mean wind. `uniform`.
    pub shear: Shear,
    /// Turbulence level.
    pub turbulence: Turbulence,
    /// Discrete gusts; overlapping gusts add.
    pub gusts: Vec<Gust>,
}

impl Default for WindConfig {
    /// Calm: no steady wind, turbulence off, no gusts.
    fn default() -> Self {
        Self {
            steady_w: [0.0; 3],
            shear: Shear::Uniform,
            turbulence: Turbulence::Off,
            gusts: Vec::new(),
        }
    }
}

fn check(ok: bool, field: String, value: f64, valid: &'static str) -> Result<(), WindConfigError> {
    if ok {
        Ok(())
    } else {
        Err(WindConfigError::OutOfRange { field, value, valid })
    }
}

impl WindConfig {
    /// Checks every field; the error names the first offending field and its valid range.
    pub fn validate(&self) -> Result<(), WindConfigError> {
        for (i, &v) in self.steady_w.iter().enumerate() {
            check(v.is_finite(), format!("steady_w[{i}]"), v, "finite m/s")?;
        }
        match self.shear {
            Shear::Uniform => {}
            Shear::Log { roughness_m: z0, reference_height_m: h } => {
                let f = "shear.log.roughness_m".to_string();
                check(z0.is_finite() && z0 > 0.0, f, z0, "finite, > 0 m")?;
                let f = "shear.log.reference_height_m".to_string();
                check(h.is_finite() && h > z0, f, h, "finite, > roughness_m")?;
            }
            Shear::Power { exponent: a, reference_height_m: h } => {
                let f = "shear.power.exponent".to_string();
                check((0.0..=1.0).contains(&a), f, a, "0 to 1")?;
                let f = "shear.power.reference_height_m".to_string();
                check(h.is_finite() && h > 0.0, f, h, "finite, > 0 m")?;
            }
        }
        if let Turbulence::MilSpec { w20_knots } = self.turbulence {
            if !(w20_knots.is_finite() && w20_knots >= 0.0) {
                return Err(WindConfigError::OutOfRange {
                    field: "turbulence.mil_spec.w20_knots".into(),
                    value: w20_knots,
                    valid: "finite and >= 0",
                });
            }
        }
        if let Turbulence::Custom { sigma_u, sigma_v, sigma_w, length_u, length_v, length_w } =
            self.turbulence
        {
            for (name, v) in [("sigma_u", sigma_u), ("sigma_v", sigma_v), ("sigma_w", sigma_w)] {
                let field = format!("turbulence.custom.{name}");
                check(v.is_finite() && v >= 0.0, field, v, "finite, >= 0 m/s")?;
            }
            for (name, v) in
                [("length_u", length_u), ("length_v", length_v), ("length_w", length_w)]
            {
                let field = format!("turbulence.custom.{name}");
                check(v.is_finite() && v > 0.0, field, v, "finite, > 0 m")?;
            }
        }
        for (i, g) in self.gusts.iter().enumerate() {
            let s = g.start_s;
            check(s.is_finite() && s >= 0.0, format!("gusts[{i}].start_s"), s, "finite, >= 0 s")?;
            let d = g.duration_s;
            check(d.is_finite() && d > 0.0, format!("gusts[{i}].duration_s"), d, "finite, > 0 s")?;
            for (j, &a) in g.amplitude_w.iter().enumerate() {
                check(a.is_finite(), format!("gusts[{i}].amplitude_w[{j}]"), a, "finite m/s")?;
            }
        }
        Ok(())
    }

    /// Mean air velocity (world frame, m/s) at height `h` (m above ground).
    pub fn mean_wind_w(&self, h: f64) -> Vector3<f64> {
        let k = self.shear.factor(h);
        let [x, y, z] = self.steady_w;
        Vector3::new(k * x, k * y, z)
    }
}

/// Six standard normals from three Box–Muller pairs ([`U64_PER_DRAW`] words).
fn draw_normals<R: RngCore + ?Sized>(rng: &mut R) -> [f64; 6] {
    let ((n0, n1), (n2, n3), (n4, n5)) =
        (standard_normal_pair(rng), standard_normal_pair(rng), standard_normal_pair(rng));
    [n0, n1, n2, n3, n4, n5]
}

/// Exact one-step coefficients of the unit-variance Dryden transverse process over the
/// non-dimensional step `b = Δs / L`. State `z` (stationary covariance I), output
/// `(z1 + √3 z2)/2`; returns `(Φ, [l11, l21, l22])` with `L Lᵀ = I − Φ Φᵀ` (Cholesky).
fn transverse_coeffs(b: f64) -> ([[f64; 2]; 2], [f64; 3]) {
    let e = crate::math::portable::exp(-b);
    let phi = [[e * (1.0 + b), e * b], [-e * b, e * (1.0 - b)]];
    let x = 2.0 * b;
    let e2 = crate::math::portable::exp(-x);
    // q11 = 1 − e^{−x}(1 + x + x²/2) = e^{−x} Σ_{k≥3} x^k/k!  (series avoids cancellation)
    let q11 = if x < 1.0 {
        let (mut term, mut sum) = (x * x * x / 6.0, 0.0);
        for k in 4..28 {
            sum += term;
            term *= x / k as f64;
        }
        e2 * sum
    } else {
        1.0 - e2 * (1.0 + x + 0.5 * x * x)
    };
    let q12 = 0.5 * x * x * e2;
    let q22 = -crate::math::portable::exp_m1(-x) + e2 * (x - 0.5 * x * x);
    let l11 = q11.max(0.0).sqrt();
    let l21 = if l11 > 0.0 { q12 / l11 } else { 0.0 };
    let l22 = (q22 - l21 * l21).max(0.0).sqrt();
    (phi, [l11, l21, l22])
}

/// `(e^{−b}, √(1 − e^{−2b}))`: exact step of a unit-variance first-order Gauss–Markov process
/// over the non-dimensional step `b = Δs / L`.
fn markov_coeffs(b: f64) -> (f64, f64) {
    (crate::math::portable::exp(-b), (-crate::math::portable::exp_m1(-2.0 * b)).sqrt())
}

/// The airframe sizes the wind needs: the span b of the rotary-turbulence filters
/// (MIL-F-8785C) and the tail arm over which a gust front travels from the wings to the tail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Airframe {
    /// Wing span b, m (> 0).
    pub span_m: f64,
    /// Distance from the wing hinge line back to the tail surfaces, m (≥ 0).
    pub tail_arm_m: f64,
}

/// The air around the vehicle for one physics step (world frame).
///
/// The air near the vehicle moves as `wings_w + rotation_w × r` (r from the CG); the tail
/// surfaces see `tail_w` in place of `wings_w` (the discrete gusts reach them `tail_arm / V`
/// later) plus the same rotation. The aerodynamic loads so depend on the body's rate relative
/// to the air, `ω − ω_g`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AirSample {
    /// Air velocity at the wings and the CG, m/s.
    pub wings_w: Vector3<f64>,
    /// Air velocity at the tail surfaces, m/s.
    pub tail_w: Vector3<f64>,
    /// Rotary turbulence ω_g = (p_g, q_g, r_g) in world axes, rad/s.
    pub rotation_w: Vector3<f64>,
}

impl AirSample {
    /// The same air velocity everywhere, not rotating.
    pub fn uniform(v: Vector3<f64>) -> Self {
        Self { wings_w: v, tail_w: v, rotation_w: Vector3::zeros() }
    }
}

/// Wind state: the configuration plus the normalised turbulence states.
#[derive(Debug, Clone)]
pub struct Wind {
    config: WindConfig,
    airframe: Airframe,
    /// (sin, cos) of the direction of the turbulence's u axis: the horizontal mean wind's
    /// direction (world x in calm air).
    axes: (f64, f64),
    /// Longitudinal unit-variance Gauss–Markov state.
    x_u: f64,
    /// Lateral transverse-process state (stationary covariance I).
    z_v: [f64; 2],
    /// Vertical transverse-process state (stationary covariance I).
    z_w: [f64; 2],
    /// Rotary p_g: unit-variance Gauss–Markov state.
    x_p: f64,
    /// Low-passed vertical gust (length 4b/π) of the q_g filter, m/s.
    y_q: f64,
    /// Low-passed lateral gust (length 3b/π) of the r_g filter, m/s.
    y_r: f64,
    /// (sin χ, cos χ) of the horizontal track through the air mass (the rotary axes).
    track: (f64, f64),
    /// Whether `y_q`, `y_r` and `track` have been set by a step since the reset.
    primed: bool,
    /// The step coefficients of the last [`Wind::step`] (not part of the state).
    memo: Option<StepMemo>,
}

/// Equal configuration, airframe and turbulence state (the memo of step coefficients is
/// ignored).
impl PartialEq for Wind {
    fn eq(&self, o: &Self) -> bool {
        let a = (self.x_u, self.z_v, self.z_w, self.x_p, self.y_q, self.y_r, self.track);
        let b = (o.x_u, o.z_v, o.z_w, o.x_p, o.y_q, o.y_r, o.track);
        (&self.config, self.airframe, a, self.primed) == (&o.config, o.airframe, b, o.primed)
    }
}

/// What [`Wind::step`] derives from the altitude and the distance flown alone: a control
/// step's physics steps share the caller's position and velocity, so only the first of them
/// computes these (the same values, bit for bit).
#[derive(Debug, Clone, Copy)]
struct StepMemo {
    /// Bits of the altitude [m] and the distance Δs [m] the values were computed for.
    key: [u64; 2],
    params: DrydenParams,
    rotary: Rotary,
    /// Longitudinal process: [`markov_coeffs`].
    u: (f64, f64),
    /// Transverse processes: (Φ, L) of [`transverse_coeffs`] for v and w.
    v: ([[f64; 2]; 2], [f64; 3]),
    w: ([[f64; 2]; 2], [f64; 3]),
    /// p_g process: [`markov_coeffs`].
    p: (f64, f64),
    /// Decay e^{−Δs/l} of the q_g and r_g low-pass filters.
    decay_qr: (f64, f64),
}

/// MIL-F-8785C rotary-turbulence constants at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rotary {
    /// σ_p, rad/s.
    sigma_p: f64,
    /// Filter lengths of p_g and q_g (4b/π) and of r_g (3b/π), m.
    l_pq: f64,
    l_r: f64,
}

impl Rotary {
    /// From the span b and the vertical length scale and intensity: p_g's spatial spectrum
    /// `Φ_p(Ω) = (σ_w²/L_w) 0.8 (π L_w/(4b))^{1/3} / (1 + (4bΩ/π)²)` integrates to
    /// `σ_p² = 0.1 π² σ_w² (π/(4b))^{1/3} / (b L_w^{2/3})`.
    fn new(span: f64, p: &DrydenParams) -> Self {
        let pi = std::f64::consts::PI;
        let (sw, lw) = (p.sigma[2], p.length[2]);
        let cbrt = crate::math::portable::cbrt;
        let var = 0.1 * pi * pi * sw * sw * cbrt(pi / (4.0 * span)) / (span * cbrt(lw * lw));
        Rotary { sigma_p: var.sqrt(), l_pq: 4.0 * span / pi, l_r: 3.0 * span / pi }
    }
}

impl Wind {
    /// Validates `config` and builds the wind for an airframe with zero turbulence state
    /// (call [`Wind::reset`] before use to draw the stationary initial state).
    pub fn new(config: WindConfig, airframe: Airframe) -> Result<Self, WindConfigError> {
        config.validate()?;
        let (x, y) = (config.steady_w[0], config.steady_w[1]);
        let h = crate::math::portable::hypot(x, y);
        let axes = if h > 0.0 { (y / h, x / h) } else { (0.0, 1.0) };
        Ok(Self {
            config,
            airframe,
            axes,
            x_u: 0.0,
            z_v: [0.0; 2],
            z_w: [0.0; 2],
            x_p: 0.0,
            y_q: 0.0,
            y_r: 0.0,
            track: (0.0, 1.0),
            primed: false,
            memo: None,
        })
    }

    /// The validated configuration.
    pub fn config(&self) -> &WindConfig {
        &self.config
    }

    /// The airframe sizes in use.
    pub fn airframe(&self) -> Airframe {
        self.airframe
    }

    /// Sets the airframe sizes (e.g. after domain randomisation changed the vehicle).
    pub fn set_airframe(&mut self, airframe: Airframe) {
        self.airframe = airframe;
        self.memo = None;
    }

    /// Draws the turbulence state from its stationary distribution ([`U64_PER_DRAW`] words);
    /// with turbulence off it zeroes the state and draws nothing. The q_g and r_g filters
    /// start settled on the first step's gust (q_g = r_g = 0 then).
    pub fn reset<R: RngCore + ?Sized>(&mut self, rng: &mut R) {
        (self.y_q, self.y_r, self.track, self.primed) = (0.0, 0.0, (0.0, 1.0), false);
        if self.config.turbulence == Turbulence::Off {
            (self.x_u, self.z_v, self.z_w, self.x_p) = (0.0, [0.0; 2], [0.0; 2], 0.0);
            return;
        }
        let [n0, n1, n2, n3, n4, n5] = draw_normals(rng);
        (self.x_u, self.z_v, self.z_w, self.x_p) = (n0, [n1, n2], [n3, n4], n5);
    }

    /// Speed through the air mass `|v − mean wind|` (floored at [`DRYDEN_MIN_AIRSPEED_M_S`],
    /// non-finite → the floor) and the horizontal track through it, or `None` when the
    /// horizontal part is below 0.1 m/s.
    fn through_air(&self, pos_w: &Vector3<f64>, vel_w: &Vector3<f64>) -> (f64, Option<(f64, f64)>) {
        let rel = vel_w - self.config.mean_wind_w(pos_w.z);
        let v = rel.norm();
        let v =
            if v.is_finite() { v.max(DRYDEN_MIN_AIRSPEED_M_S) } else { DRYDEN_MIN_AIRSPEED_M_S };
        let h = crate::math::portable::hypot(rel.x, rel.y);
        let track = if h.is_finite() && h > 0.1 { Some((rel.y / h, rel.x / h)) } else { None };
        (v, track)
    }

    /// Advances the turbulence over the physics step `dt` (s) and returns the air at time `t`
    /// (s, the end of the interval) for a vehicle at `pos_w` (m) moving at `vel_w` (m/s, both
    /// world frame; pass the values held over the control step).
    ///
    /// The turbulence is a field frozen in the air mass: its filters advance by the distance
    /// `Δs = |v − mean wind| dt` flown through the air (the speed floored at
    /// [`DRYDEN_MIN_AIRSPEED_M_S`]); σ and L follow the altitude (see [`Turbulence::params`]).
    /// Negative or non-finite `dt` counts as 0. Exactly [`U64_PER_DRAW`] words are drawn when
    /// turbulence is on, none when it is off.
    pub fn step<R: RngCore + ?Sized>(
        &mut self,
        t: f64,
        dt: f64,
        pos_w: &Vector3<f64>,
        vel_w: &Vector3<f64>,
        rng: &mut R,
    ) -> AirSample {
        if self.config.turbulence == Turbulence::Off {
            return self.sample(t, pos_w, vel_w);
        }
        let [n0, n1, n2, n3, n4, n5] = draw_normals(rng);
        let (speed, track) = self.through_air(pos_w, vel_w);
        if let Some(tr) = track {
            self.track = tr;
        }
        // NaN or negative dt → 0, infinite products → no advance.
        let ds = speed * dt.max(0.0);
        let ds = if ds.is_finite() { ds } else { 0.0 };
        let altitude = pos_w.z;
        let key = [altitude.to_bits(), ds.to_bits()];
        let m = match self.memo {
            Some(m) if m.key == key => m,
            _ => {
                let p = self.config.turbulence.params(altitude).expect("turbulence is on");
                let r = Rotary::new(self.airframe.span_m, &p);
                let e = crate::math::portable::exp;
                let m = StepMemo {
                    key,
                    params: p,
                    rotary: r,
                    u: markov_coeffs(ds / p.length[0]),
                    v: transverse_coeffs(ds / p.length[1]),
                    w: transverse_coeffs(ds / p.length[2]),
                    p: markov_coeffs(ds / r.l_pq),
                    decay_qr: (e(-ds / r.l_pq), e(-ds / r.l_r)),
                };
                self.memo = Some(m);
                m
            }
        };
        self.x_u = m.u.0 * self.x_u + m.u.1 * n0;
        advance_transverse(&mut self.z_v, m.v, n1, n2);
        advance_transverse(&mut self.z_w, m.w, n3, n4);
        self.x_p = m.p.0 * self.x_p + m.p.1 * n5;
        // q_g, r_g filters: exact for the gust held at its new value over Δs
        let turb = self.turbulence_from(&m.params);
        let (w_up, v_lat) = self.track_components(&turb);
        if self.primed {
            self.y_q = w_up + (self.y_q - w_up) * m.decay_qr.0;
            self.y_r = v_lat + (self.y_r - v_lat) * m.decay_qr.1;
        } else {
            (self.y_q, self.y_r, self.primed) = (w_up, v_lat, true);
        }
        self.compose(t, speed, altitude, turb, Some(&m.rotary))
    }

    /// The air at time `t` for a vehicle at `pos_w` moving at `vel_w` for the current
    /// turbulence state, without advancing it or drawing random numbers.
    pub fn sample(&self, t: f64, pos_w: &Vector3<f64>, vel_w: &Vector3<f64>) -> AirSample {
        let (speed, _) = self.through_air(pos_w, vel_w);
        match self.config.turbulence.params(pos_w.z) {
            None => self.compose(t, speed, pos_w.z, Vector3::zeros(), None),
            Some(p) => {
                let r = Rotary::new(self.airframe.span_m, &p);
                self.compose(t, speed, pos_w.z, self.turbulence_from(&p), Some(&r))
            }
        }
    }

    /// Linear turbulence in the world frame (m/s) for the current state at `altitude` (m).
    pub fn turbulence_w(&self, altitude: f64) -> Vector3<f64> {
        match self.config.turbulence.params(altitude) {
            None => Vector3::zeros(),
            Some(p) => self.turbulence_from(&p),
        }
    }

    /// The linear turbulence for the Dryden parameters given: (u, v, w) along the mean wind,
    /// to its left and up, rotated into world axes.
    fn turbulence_from(&self, p: &DrydenParams) -> Vector3<f64> {
        let u = p.sigma[0] * self.x_u;
        let v = p.sigma[1] * 0.5 * (self.z_v[0] + SQRT3 * self.z_v[1]);
        let w = p.sigma[2] * 0.5 * (self.z_w[0] + SQRT3 * self.z_w[1]);
        let (s, c) = self.axes;
        Vector3::new(c * u - s * v, s * u + c * v, w)
    }

    /// (vertical, lateral-left-of-track) components of a world-frame gust.
    fn track_components(&self, turb: &Vector3<f64>) -> (f64, f64) {
        let (s, c) = self.track;
        (turb.z, -s * turb.x + c * turb.y)
    }

    /// Mean wind + turbulence + gusts (delayed at the tail) + rotary turbulence.
    fn compose(
        &self,
        t: f64,
        speed: f64,
        altitude: f64,
        turb: Vector3<f64>,
        rotary: Option<&Rotary>,
    ) -> AirSample {
        let base = self.config.mean_wind_w(altitude) + turb;
        let (mut wings, mut tail) = (base, base);
        let t_tail = t - self.airframe.tail_arm_m / speed;
        for g in &self.config.gusts {
            wings += g.velocity_w(t);
            tail += g.velocity_w(t_tail);
        }
        let rotation_w = match rotary {
            Some(r) if self.primed => {
                let (w_up, v_lat) = self.track_components(&turb);
                // FLU track axes: p_g = ∂w/∂y, q_g = −∂w/∂x, r_g = ∂v/∂x along the track
                let (p, q, r) =
                    (r.sigma_p * self.x_p, -(w_up - self.y_q) / r.l_pq, (v_lat - self.y_r) / r.l_r);
                let (s, c) = self.track;
                Vector3::new(c * p - s * q, s * p + c * q, r)
            }
            Some(r) => {
                let (s, c) = self.track;
                let p = r.sigma_p * self.x_p;
                Vector3::new(c * p, s * p, 0.0)
            }
            None => Vector3::zeros(),
        };
        AirSample { wings_w: wings, tail_w: tail, rotation_w }
    }
}

/// `z ← Φ z + L n` for the unit-variance transverse process, with the coefficients (Φ, L) of
/// [`transverse_coeffs`].
fn advance_transverse(
    z: &mut [f64; 2],
    (phi, [l11, l21, l22]): ([[f64; 2]; 2], [f64; 3]),
    n1: f64,
    n2: f64,
) {
    let z0 = phi[0][0] * z[0] + phi[0][1] * z[1] + l11 * n1;
    let z1 = phi[1][0] * z[0] + phi[1][1] * z[1] + l21 * n1 + l22 * n2;
    *z = [z0, z1];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::portable::{cbrt, exp, ln, powf};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn custom() -> Turbulence {
        Turbulence::custom([1.0, 2.0, 0.5], [5.0, 4.0, 3.0])
    }

    /// The free-flight vehicle's span and tail arm (0.5 m, 0.192 m).
    const AIRFRAME: Airframe = Airframe { span_m: 0.5, tail_arm_m: 0.192 };

    fn wind(turbulence: Turbulence) -> Wind {
        Wind::new(WindConfig { turbulence, ..WindConfig::default() }, AIRFRAME).unwrap()
    }

    /// At `alt` m moving along world +x at 5 m/s.
    fn at(alt: f64) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(0.0, 0.0, alt), Vector3::new(5.0, 0.0, 0.0))
    }

    /// `n` samples of the world-frame turbulence (= u, v, w in calm air), V = 5 m/s.
    fn samples(turb: Turbulence, n: usize, dt: f64, alt: f64, seed: u64) -> Vec<[f64; 3]> {
        let (mut w, mut rng) = (wind(turb), ChaCha8Rng::seed_from_u64(seed));
        w.reset(&mut rng);
        let (p, v) = at(alt);
        (0..n).map(|i| w.step(i as f64 * dt, dt, &p, &v, &mut rng).wings_w.into()).collect()
    }

    /// Sample autocovariance of component `c` at lag `k` (known zero mean).
    fn acov(x: &[[f64; 3]], c: usize, k: usize) -> f64 {
        let n = x.len() - k;
        (0..n).map(|i| x[i][c] * x[i + k][c]).sum::<f64>() / n as f64
    }

    #[test]
    fn variance_autocorrelation_and_length_scale_match_dryden() {
        // V dt / L = 0.1, 0.125, 0.1667: correlation times of 10, 8, 6 samples.
        let (dt, n) = (0.1, 400_000);
        let x = samples(custom(), n, dt, 2.0, 7);
        let sig = [1.0, 2.0, 0.5];
        let len = [5.0, 4.0, 3.0];
        for c in 0..3 {
            let var = acov(&x, c, 0);
            assert!((var / (sig[c] * sig[c]) - 1.0).abs() < 0.05, "comp {c}: var {var}");
            let t_c = len[c] / 5.0; // L / V, s
            for frac in [0.5, 1.0, 2.0] {
                let k = (frac * t_c / dt).round() as usize;
                let s = k as f64 * dt * 5.0 / len[c]; // V tau / L
                let expect = if c == 0 {
                    crate::math::portable::exp(-s)
                } else {
                    (1.0 - 0.5 * s) * crate::math::portable::exp(-s)
                };
                let rho = acov(&x, c, k) / var;
                assert!((rho - expect).abs() < 0.025, "comp {c} lag {k}: {rho} vs {expect}");
            }
        }
        // Integral length scale of u: trapezoidal ∫ρ up to 5 L/V (50 lags), times V.
        let var = acov(&x, 0, 0);
        let l_est = 5.0 * dt * (0.5 + (1..=50).map(|k| acov(&x, 0, k) / var).sum::<f64>());
        assert!((l_est / 5.0 - 1.0).abs() < 0.10, "L_u estimate {l_est} m vs 5 m");
    }

    #[test]
    fn moderate_vertical_variance_at_realistic_step() {
        // Moderate, 2 m altitude (clamped to 10 ft), V = 5 m/s, dt = 2 ms: V dt / L_w = 3.3e-3.
        let x = samples(Turbulence::MilSpec { w20_knots: 30.0 }, 400_000, 2e-3, 2.0, 3);
        let sw = 0.1 * 30.0 * KNOT;
        assert!((acov(&x, 2, 0) / (sw * sw) - 1.0).abs() < 0.10);
        assert!(x.iter().all(|s| s.iter().all(|v| v.is_finite())));
    }

    #[test]
    fn transverse_discretisation_is_exact_for_tiny_and_huge_steps() {
        for b in [0.0, 1e-9, 1e-6, 1e-3, 0.1, 0.5, 0.99, 1.01, 3.0, 50.0, 1e4] {
            let (p, [l11, l21, l22]) = transverse_coeffs(b);
            // Φ Φᵀ + L Lᵀ must be I (stationary covariance preserved).
            let a11 = p[0][0] * p[0][0] + p[0][1] * p[0][1] + l11 * l11;
            let a12 = p[0][0] * p[1][0] + p[0][1] * p[1][1] + l11 * l21;
            let a22 = p[1][0] * p[1][0] + p[1][1] * p[1][1] + l21 * l21 + l22 * l22;
            assert!((a11 - 1.0).abs() < 1e-14 && a12.abs() < 1e-14, "b {b}");
            assert!((a22 - 1.0).abs() < 1e-14, "b {b}");
            if b > 0.0 && b < 1e-2 {
                // q11 ~ 4 b³ / 3 (integrated white noise), resolved without cancellation
                assert!((l11 * l11 / (4.0 * b * b * b / 3.0) - 1.0).abs() < 2.0 * b, "b {b}");
            }
        }
    }

    #[test]
    fn dryden_parameters_follow_mil_f_8785c() {
        let p = Turbulence::MilSpec { w20_knots: 15.0 }.params(10.0 * FT).unwrap();
        assert!((p.length[2] - 3.048).abs() < 1e-12);
        assert!((p.length[0] - 23.054_800_611_6).abs() < 1e-9 && p.length[1] == p.length[0]);
        assert!((p.sigma[2] - 0.771_666_666_667).abs() < 1e-9);
        assert!((p.sigma[0] - 1.514_764_819_123).abs() < 1e-9 && p.sigma[1] == p.sigma[0]);
        let p = Turbulence::MilSpec { w20_knots: 45.0 }.params(50.0 * FT).unwrap();
        assert!((p.length[0] - 94.728_073_748_1).abs() < 1e-9);
        assert!((p.sigma[0] - 4.256_463_449_426).abs() < 1e-9);
        // the MAV-scale named levels: σ_w = 0.15 / 0.3 / 0.6 m/s, same shape
        for (t, sw) in
            [(Turbulence::Light, 0.15), (Turbulence::Moderate, 0.3), (Turbulence::Severe, 0.6)]
        {
            let p = t.params(10.0).unwrap();
            assert!((p.sigma[2] - sw).abs() < 1e-12, "{t:?}");
            let q = Turbulence::MilSpec { w20_knots: 15.0 }.params(10.0).unwrap();
            assert!((p.sigma[0] / p.sigma[2] - q.sigma[0] / q.sigma[2]).abs() < 1e-12);
            assert_eq!(p.length, q.length);
        }
        // At 1000 ft the model is isotropic.
        let p = Turbulence::Moderate.params(1000.0 * FT).unwrap();
        assert!((p.sigma[0] - p.sigma[2]).abs() < 1e-12);
        assert!((p.length[0] - 304.8).abs() < 1e-9 && (p.length[2] - 304.8).abs() < 1e-9);
        // Clamping below 10 ft and above 1000 ft, NaN counts as the minimum.
        let low = Turbulence::Moderate.params(DRYDEN_MIN_ALTITUDE_M);
        for h in [0.0, -5.0, 1.0, f64::NAN, f64::NEG_INFINITY] {
            assert_eq!(Turbulence::Moderate.params(h), low);
        }
        let high = Turbulence::Moderate.params(DRYDEN_MAX_ALTITUDE_M);
        assert_eq!(Turbulence::Moderate.params(1e5), high);
        assert_eq!(Turbulence::Moderate.params(f64::INFINITY), high);
        assert_eq!(Turbulence::Off.params(10.0), None);
    }

    #[test]
    fn full_cosine_gust_shape_is_exact() {
        let g = Gust {
            start_s: 1.0,
            duration_s: 0.5,
            amplitude_w: [0.0, -1.0, 2.0],
            shape: GustShape::FullCosine,
        };
        assert_eq!(g.velocity_w(1.0), Vector3::zeros());
        assert!((g.velocity_w(1.25) - Vector3::new(0.0, -1.0, 2.0)).norm() < 1e-15);
        assert!(g.velocity_w(1.5).norm() < 1e-15);
        assert!((g.velocity_w(1.125).z - 1.0).abs() < 1e-15); // quarter point: A/2
        for t in [0.0, 0.999_999, 1.500_001, 10.0, f64::NAN] {
            assert_eq!(g.velocity_w(t), Vector3::zeros());
        }
        let cfg = WindConfig {
            steady_w: [3.0, 0.0, 0.0],
            gusts: vec![g.clone(), Gust { start_s: 1.2, ..g }],
            ..WindConfig::default()
        };
        let w = Wind::new(cfg, AIRFRAME).unwrap();
        // t = 1.25: first gust at its peak, second 0.05 s (a tenth of its duration) in.
        let f = 0.5 * (1.0 - crate::math::portable::cos(2.0 * std::f64::consts::PI * 0.1));
        let (p, v) = at(2.0);
        let a = w.sample(1.25, &p, &v).wings_w;
        assert!((a - Vector3::new(3.0, -1.0 - f, 2.0 + 2.0 * f)).norm() < 1e-12);
        assert_eq!(w.sample(2.0, &p, &v).wings_w, Vector3::new(3.0, 0.0, 0.0));
    }

    #[test]
    fn mil_discrete_gust_rises_as_half_a_cosine_over_its_length_then_holds() {
        // MIL-F-8785C §3.7.3: v = (v_m/2)(1 − cos(π x/d_m)) for 0 ≤ x ≤ d_m, v_m beyond
        let g =
            Gust { start_s: 1.0, duration_s: 0.4, amplitude_w: [0.0, 0.0, 2.0], ..Gust::default() };
        assert_eq!(g.shape, GustShape::MilRamp, "the default shape");
        assert_eq!(g.velocity_w(0.999), Vector3::zeros());
        assert_eq!(g.velocity_w(1.0).z, 0.0);
        for k in 0..=40 {
            let s = k as f64 * 0.01;
            let want = 1.0 - crate::math::portable::cos(std::f64::consts::PI * s / 0.4);
            assert!((g.velocity_w(1.0 + s).z - want).abs() < 1e-15, "s = {s}");
        }
        assert!((g.velocity_w(1.2).z - 1.0).abs() < 1e-15, "half the length: v_m/2");
        // held at v_m after the ramp, for the rest of the episode
        for t in [1.4, 1.41, 5.0, 1e4] {
            assert_eq!(g.velocity_w(t), Vector3::new(0.0, 0.0, 2.0));
        }
        assert_eq!(g.velocity_w(f64::NAN), Vector3::zeros());
        // the v0 shape returns to zero
        let v0 = Gust { shape: GustShape::FullCosine, ..g.clone() };
        assert_eq!(v0.velocity_w(1.5), Vector3::zeros());
        let parsed: Gust = serde_json::from_str(r#"{"duration_s": 0.4, "shape": "full_cosine"}"#)
            .expect("the shape is a config value");
        assert_eq!(parsed.shape, GustShape::FullCosine);
    }

    #[test]
    fn off_is_exactly_steady_and_draws_nothing() {
        let cfg = WindConfig { steady_w: [1.5, -2.0, 0.25], ..WindConfig::default() };
        let mut w = Wind::new(cfg, AIRFRAME).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        w.reset(&mut rng);
        let (p, vel) = at(2.0);
        for i in 0..100 {
            let a = w.step(i as f64 * 1e-3, 1e-3, &p, &vel, &mut rng);
            assert_eq!(a, AirSample::uniform(Vector3::new(1.5, -2.0, 0.25)));
        }
        assert_eq!(rng.next_u64(), ChaCha8Rng::seed_from_u64(5).next_u64());
    }

    #[test]
    fn draw_count_is_fixed_whatever_the_level_and_inputs() {
        for turb in [Turbulence::Light, Turbulence::Severe, custom()] {
            let (mut w, mut rng) = (wind(turb), ChaCha8Rng::seed_from_u64(9));
            w.reset(&mut rng);
            let inputs = [(1e-3, 5.0, 2.0), (0.0, 0.0, -1.0), (f64::NAN, f64::NAN, f64::NAN)];
            for &(dt, v, h) in &inputs {
                let (p, vel) = (Vector3::new(0.0, 0.0, h), Vector3::new(v, f64::NAN, 0.0));
                let out = w.step(0.0, dt, &p, &vel, &mut rng);
                let all = [out.wings_w, out.tail_w, out.rotation_w];
                assert!(all.iter().all(|x| x.iter().all(|c| c.is_finite())), "{out:?}");
            }
            let mut reference = ChaCha8Rng::seed_from_u64(9);
            for _ in 0..U64_PER_DRAW * (1 + inputs.len()) {
                reference.next_u64();
            }
            assert_eq!(rng.next_u64(), reference.next_u64());
        }
    }

    #[test]
    fn same_seed_is_bit_identical_and_different_seed_differs() {
        let bits = |seed| -> Vec<u64> {
            samples(Turbulence::Severe, 2_000, 1e-3, 3.0, seed)
                .iter()
                .flat_map(|s| s.map(f64::to_bits))
                .collect()
        };
        assert_eq!(bits(42), bits(42));
        let (a, b) = (bits(42), bits(43));
        assert!(a.iter().zip(&b).all(|(x, y)| x != y));
    }

    #[test]
    fn heading_change_at_frozen_time_leaves_world_turbulence_unchanged() {
        // The same field read by a vehicle flying along world x and one flying along world y
        // (heading 0 and 90°) at the same speed: the linear turbulence in world axes is the same
        // bits, at every step and in a frozen-time sample with the other heading. (The v0 model
        // turned its u/v axes with the heading: the second wind read the field rotated by 90°.)
        let (mut a, mut b) = (wind(custom()), wind(custom()));
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
        a.reset(&mut ra);
        b.reset(&mut rb);
        let p = Vector3::new(0.0, 0.0, 2.0);
        let (vx, vy) = (Vector3::new(5.0, 0.0, 0.0), Vector3::new(0.0, 5.0, 0.0));
        for k in 0..10 {
            let t = 0.01 * (k + 1) as f64;
            let sa = a.step(t, 0.01, &p, &vx, &mut ra);
            let sb = b.step(t, 0.01, &p, &vy, &mut rb);
            assert_eq!(sa.wings_w, sb.wings_w, "step {k}");
            assert_ne!(sa.wings_w, Vector3::zeros());
            // frozen time: the same wind sampled with the nose turned through 90°
            assert_eq!(a.sample(t, &p, &vy).wings_w, sa.wings_w, "step {k}");
            assert_eq!(a.turbulence_w(2.0), sa.wings_w);
        }
    }

    #[test]
    fn the_field_is_carried_by_the_mean_wind() {
        // Flying at 8 m/s over the ground with a 3 m/s tailwind is 5 m/s through the
        // air: the same distance through the frozen field per step as 5 m/s in calm air, so the
        // same turbulence (added to the mean wind), bit for bit.
        let calm = wind(custom());
        let windy =
            WindConfig { steady_w: [3.0, 0.0, 0.0], turbulence: custom(), ..WindConfig::default() };
        let windy = Wind::new(windy, AIRFRAME).unwrap();
        let (mut a, mut b) = (calm, windy);
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(4), ChaCha8Rng::seed_from_u64(4));
        a.reset(&mut ra);
        b.reset(&mut rb);
        let p = Vector3::new(0.0, 0.0, 2.0);
        for k in 0..50 {
            let sa = a.step(0.0, 0.02, &p, &Vector3::new(5.0, 0.0, 0.0), &mut ra);
            let sb = b.step(0.0, 0.02, &p, &Vector3::new(8.0, 0.0, 0.0), &mut rb);
            let d = sb.wings_w - Vector3::new(3.0, 0.0, 0.0) - sa.wings_w;
            assert!(d.norm() < 1e-14, "step {k}: {d}");
            assert_eq!(sb.rotation_w, sa.rotation_w, "step {k}");
        }
    }

    #[test]
    fn rotary_turbulence_follows_mil_f_8785c() {
        // p_g: stationary σ_p² = 0.1 π² σ_w² (π/4b)^{1/3} / (b L_w^{2/3}), correlation length 4b/π
        let (mut w, mut rng) = (wind(custom()), ChaCha8Rng::seed_from_u64(11));
        w.reset(&mut rng);
        let (p, v) = at(2.0);
        let dt = 0.02; // Δs = 0.1 m, 4b/π = 0.64 m
        let s: Vec<AirSample> = (0..200_000).map(|_| w.step(0.0, dt, &p, &v, &mut rng)).collect();
        let pi = std::f64::consts::PI;
        let b = AIRFRAME.span_m;
        let sp2 = 0.1 * pi * pi * 0.25 * cbrt(pi / (4.0 * b)) / (b * cbrt(9.0));
        let var_p = s.iter().map(|a| a.rotation_w.x * a.rotation_w.x).sum::<f64>() / s.len() as f64;
        assert!((var_p / sp2 - 1.0).abs() < 0.05, "σ_p² {var_p} vs {sp2}");
        let k = 6; // lag 0.6 m
        let rho = s.windows(k + 1).map(|a| a[0].rotation_w.x * a[k].rotation_w.x).sum::<f64>()
            / (s.len() - k) as f64
            / var_p;
        assert!((rho - exp(-0.6 / (4.0 * b / pi))).abs() < 0.03, "ρ_p {rho}");
        // q_g = −d/ds of the vertical gust low-passed over 4b/π: the air ahead of the CG rises
        // when q_g < 0; r_g = d/ds of the lateral gust low-passed over 3b/π (track along +x)
        let (mut yq, mut yr) = (s[0].wings_w.z, s[0].wings_w.y);
        let (eq, er) = (exp(-0.1 / (4.0 * b / pi)), exp(-0.1 / (3.0 * b / pi)));
        for a in &s[1..2000] {
            yq = a.wings_w.z + (yq - a.wings_w.z) * eq;
            yr = a.wings_w.y + (yr - a.wings_w.y) * er;
            let q = -(a.wings_w.z - yq) / (4.0 * b / pi);
            let r = (a.wings_w.y - yr) / (3.0 * b / pi);
            assert!((a.rotation_w.y - q).abs() < 1e-12 && (a.rotation_w.z - r).abs() < 1e-12);
        }
        // q_g is minus the (filtered) gradient of the updraft along the track: it is negative
        // where the vertical gust has just risen
        let c: f64 =
            s.windows(2).map(|a| a[1].rotation_w.y * (a[1].wings_w.z - a[0].wings_w.z)).sum();
        assert!(c < 0.0);
    }

    #[test]
    fn discrete_gust_reaches_the_tail_after_the_wings() {
        // transport delay along the body: the tail, 0.192 m behind the hinge line, meets the gust
        // front 0.192 / V s after the wings (V the speed through the air, here 4 m/s with a 1 m/s
        // headwind and 3 m/s over the ground)
        let g =
            Gust { start_s: 1.0, duration_s: 0.1, amplitude_w: [0.0, 0.0, 2.0], ..Gust::default() };
        let cfg = WindConfig {
            steady_w: [-1.0, 0.0, 0.0],
            gusts: vec![g.clone()],
            ..WindConfig::default()
        };
        let w = Wind::new(cfg, AIRFRAME).unwrap();
        let (p, v) = (Vector3::new(0.0, 0.0, 2.0), Vector3::new(3.0, 0.0, 0.0));
        let delay = 0.192 / 4.0;
        for k in 0..200 {
            let t = 0.99 + k as f64 * 1e-3;
            let a = w.sample(t, &p, &v);
            assert_eq!(a.wings_w.z, g.velocity_w(t).z, "t {t}");
            assert_eq!(a.tail_w.z, g.velocity_w(t - delay).z, "t {t}");
            assert_eq!((a.wings_w.x, a.tail_w.x), (-1.0, -1.0));
        }
        // the wings see half the gust at t0 + d/2, the tail 48 ms later
        let half = w.sample(1.05, &p, &v);
        assert!((half.wings_w.z - 1.0).abs() < 1e-12 && half.tail_w.z < 0.01, "{half:?}");
        let tail_half = w.sample(1.05 + delay, &p, &v);
        assert!((tail_half.tail_w.z - 1.0).abs() < 1e-12);
        // hovering in still air: the floor speed bounds the delay
        let hover = w.sample(1.2, &p, &Vector3::new(-1.0, 0.0, 0.0));
        assert_eq!(hover.tail_w.z, g.velocity_w(1.2 - 0.192 / DRYDEN_MIN_AIRSPEED_M_S).z);
    }

    #[test]
    fn shear_profiles_scale_the_horizontal_mean_wind() {
        let log =
            Shear::Log { roughness_m: MIL_ROUGHNESS_M, reference_height_m: MIL_REFERENCE_HEIGHT_M };
        assert!((log.factor(MIL_REFERENCE_HEIGHT_M) - 1.0).abs() < 1e-15);
        assert_eq!(log.factor(MIL_ROUGHNESS_M), 0.0);
        assert_eq!(log.factor(-1.0), 0.0);
        // MIL-F-8785C: u(h) = W20 ln(h/z0)/ln(20/z0), z0 = 2 ft: at 10 m (32.8 ft) 1.215 W20
        let want = ln(10.0 / MIL_ROUGHNESS_M) / ln(10.0);
        assert!((log.factor(10.0) - want).abs() < 1e-12, "{}", log.factor(10.0));
        let pow = Shear::Power { exponent: 1.0 / 7.0, reference_height_m: 10.0 };
        assert!((pow.factor(20.0) - powf(2.0, 1.0 / 7.0)).abs() < 1e-15);
        assert_eq!(pow.factor(0.0), 0.0);
        let cfg = WindConfig { steady_w: [2.0, -1.0, 0.3], shear: pow, ..WindConfig::default() };
        let w = Wind::new(cfg.clone(), AIRFRAME).unwrap();
        let k = powf(0.5, 1.0 / 7.0);
        let a = w.sample(0.0, &Vector3::new(0.0, 0.0, 5.0), &Vector3::new(5.0, 0.0, 0.0));
        assert!((a.wings_w - Vector3::new(2.0 * k, -k, 0.3)).norm() < 1e-15);
        assert_eq!(Shear::Uniform.factor(123.0), 1.0);
        let bad =
            WindConfig { shear: Shear::Log { roughness_m: 1.0, reference_height_m: 0.5 }, ..cfg };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("shear.log.reference_height_m"), "{err}");
        let parsed: WindConfig = serde_json::from_str(
            r#"{"shear": {"power": {"exponent": 0.2, "reference_height_m": 10}}}"#,
        )
        .unwrap();
        assert_eq!(parsed.shear, Shear::Power { exponent: 0.2, reference_height_m: 10.0 });
    }

    #[test]
    fn validate_names_the_field() {
        let field_of = |cfg: WindConfig| match cfg.validate() {
            Err(WindConfigError::OutOfRange { field, .. }) => field,
            Ok(()) => String::new(),
        };
        let with = |c: [f64; 6]| WindConfig {
            turbulence: Turbulence::custom([c[0], c[1], c[2]], [c[3], c[4], c[5]]),
            ..WindConfig::default()
        };
        for (c, field) in [
            ([1.0, -0.1, 1.0, 1.0, 1.0, 1.0], "sigma_v"),
            ([f64::NAN, 1.0, 1.0, 1.0, 1.0, 1.0], "sigma_u"),
            ([1.0, 1.0, 1.0, 1.0, 1.0, -1.0], "length_w"),
            ([1.0, 1.0, 1.0, 1.0, 0.0, 1.0], "length_v"),
            ([1.0, 1.0, 1.0, f64::INFINITY, 1.0, 1.0], "length_u"),
        ] {
            assert_eq!(field_of(with(c)), format!("turbulence.custom.{field}"));
        }
        assert_eq!(field_of(with([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])), "");
        let gust = |d: f64| WindConfig {
            gusts: vec![Gust::default(), Gust { duration_s: d, ..Gust::default() }],
            ..WindConfig::default()
        };
        for d in [0.0, -2.0, f64::NAN] {
            assert_eq!(field_of(gust(d)), "gusts[1].duration_s");
        }
        assert_eq!(field_of(gust(1.0)), "");
        let nan_steady = WindConfig { steady_w: [0.0, f64::NAN, 0.0], ..WindConfig::default() };
        assert_eq!(field_of(nan_steady.clone()), "steady_w[1]");
        let err = Wind::new(nan_steady, AIRFRAME).unwrap_err().to_string();
        assert!(err.contains("steady_w[1]") && err.contains("finite"), "{err}");
        let msg = gust(0.0).validate().unwrap_err().to_string();
        assert!(msg.contains("gusts[1].duration_s") && msg.contains("> 0 s"), "{msg}");
    }

    #[test]
    fn serde_defaults_and_unknown_fields() {
        let parse = |s: &str| serde_json::from_str::<WindConfig>(s);
        assert_eq!(parse("{}").unwrap(), WindConfig::default());
        let cfg = parse(r#"{"turbulence":"moderate","gusts":[{"duration_s":0.5}]}"#).unwrap();
        assert_eq!(cfg.turbulence, Turbulence::Moderate);
        assert_eq!(cfg.gusts[0], Gust { duration_s: 0.5, ..Gust::default() });
        let cfg = WindConfig { turbulence: custom(), ..cfg };
        assert_eq!(parse(&serde_json::to_string(&cfg).unwrap()).unwrap(), cfg);
        assert!(serde_json::from_str::<WindConfig>(r#"{"steady":[1,0,0]}"#).is_err());
        assert!(serde_json::from_str::<Gust>(r#"{"start":1}"#).is_err());
    }
}
