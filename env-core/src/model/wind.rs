//! Atmospheric disturbances: steady wind, Dryden turbulence and discrete 1-cosine gusts.
//!
//! Model: the air velocity (velocity *of the air*, m/s, world frame: x forward/north-ish,
//! y left, z up; docs/model.md) is `steady_w + turbulence + Σ gusts`. Turbulence is the
//! Dryden low-altitude model of MIL-F-8785C / MIL-HDBK-1797 (h < 1000 ft): `L_w = h`,
//! `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`, `σ_w = 0.1 W20`,
//! `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4` (h in ft, clamped to 10…1000 ft as the
//! standard's low-altitude model does; lengths are converted to m). The named levels light /
//! moderate / severe use W20 = 1.5 / 3 / 6 m/s, scaled for this vehicle (see [`Turbulence`]);
//! the standard's own W20 = 15 / 30 / 45 kt is `Turbulence::MilSpec`. The spatial
//! (frozen-field) spectra become time processes with the time constant `L / V`, V the
//! airspeed in m/s (clamped below at [`DRYDEN_MIN_AIRSPEED_M_S`]). `u` is first-order Gauss–Markov (autocorrelation
//! `exp(−Vτ/L)`); `v` and `w` follow the Dryden transverse form
//! `σ sqrt(L/(πV)) (1 + √3 L s/V) / (1 + L s/V)²` (autocorrelation
//! `(1 − Vτ/(2L)) exp(−Vτ/L)`). All three are discretised EXACTLY (no Euler step): each is a
//! unit-variance state-space process advanced by its exact transition matrix Φ and the exact
//! discrete noise covariance `Q = I − Φ Φᵀ` (exact because the stationary covariance is I), and
//! scaled by the current σ at the output, so the stationary variance is σ² for any dt.
//! Turbulence axes: `u` along the body's horizontal heading ψ, `v` horizontal to the left of it,
//! `w` along world +z (up). At 10 m the named levels give σ_u ≈ 0.28 / 0.57 / 1.1 m/s (6 / 11 /
//! 23 % of the cruise speed); the standard's light level alone would give ≈ 1.45 m/s, 29 % of
//! this vehicle's airspeed. Randomness: standard normals by Box–Muller from a
//! caller-supplied `RngCore`; with turbulence on, [`Wind::reset`] and every [`Wind::step`]
//! consume exactly [`U64_PER_DRAW`] `next_u64` words (5 normals used, 1 discarded) whatever the
//! level, dt or inputs; with turbulence `Off` nothing is drawn. Source: MIL-F-8785C §3.7,
//! MIL-HDBK-1797 App. A (Dryden forms), 1-cosine discrete gust shape (same documents).

use nalgebra::Vector3;
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::math::rng::standard_normal_pair;

/// Lowest altitude used by the Dryden low-altitude model (10 ft), m.
pub const DRYDEN_MIN_ALTITUDE_M: f64 = 10.0 * FT;
/// Highest altitude of the low-altitude model (1000 ft), m; higher inputs are clamped.
pub const DRYDEN_MAX_ALTITUDE_M: f64 = 1000.0 * FT;
/// Airspeed floor for the frozen-field time constant `L / V`, m/s (hover stays well-defined).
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
    /// MAV-scale light: Dryden low-altitude shape, W20 = 1.5 m/s.
    Light,
    /// MAV-scale moderate: W20 = 3 m/s.
    Moderate,
    /// MAV-scale severe: W20 = 6 m/s.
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

/// Wind configuration. All disturbances are optional; the default is calm air.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindConfig {
    /// Steady air velocity in the world frame, m/s.
    pub steady_w: [f64; 3],
    /// Turbulence level.
    pub turbulence: Turbulence,
    /// Discrete gusts; overlapping gusts add.
    pub gusts: Vec<Gust>,
}

impl Default for WindConfig {
    /// Calm: no steady wind, turbulence off, no gusts.
    fn default() -> Self {
        Self { steady_w: [0.0; 3], turbulence: Turbulence::Off, gusts: Vec::new() }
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
}

/// Five standard normals from three Box–Muller pairs ([`U64_PER_DRAW`] words; one discarded).
fn draw_normals<R: RngCore + ?Sized>(rng: &mut R) -> [f64; 5] {
    let ((n0, n1), (n2, n3), (n4, _)) =
        (standard_normal_pair(rng), standard_normal_pair(rng), standard_normal_pair(rng));
    [n0, n1, n2, n3, n4]
}

/// Exact one-step coefficients of the unit-variance Dryden transverse process over the
/// non-dimensional step `b = V dt / L`. State `z` (stationary covariance I), output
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

/// Wind state: the configuration plus the normalised turbulence states.
#[derive(Debug, Clone)]
pub struct Wind {
    config: WindConfig,
    /// Longitudinal unit-variance Gauss–Markov state.
    x_u: f64,
    /// Lateral transverse-process state (stationary covariance I).
    z_v: [f64; 2],
    /// Vertical transverse-process state (stationary covariance I).
    z_w: [f64; 2],
    /// The step coefficients of the last [`Wind::step`] (not part of the state).
    memo: Option<StepMemo>,
}

/// Equal configuration and turbulence state (the memo of step coefficients is ignored).
impl PartialEq for Wind {
    fn eq(&self, o: &Self) -> bool {
        (&self.config, self.x_u, self.z_v, self.z_w) == (&o.config, o.x_u, o.z_v, o.z_w)
    }
}

/// What [`Wind::step`] derives from its arguments alone, for the last (altitude, V dt,
/// heading): a control step's physics steps share the caller's airspeed, heading and altitude,
/// so only the first of them computes these (the same values, bit for bit).
#[derive(Debug, Clone, Copy)]
struct StepMemo {
    /// Bits of the altitude [m], V dt [m] and heading [rad] the values were computed for.
    key: [u64; 3],
    params: DrydenParams,
    /// Longitudinal process: (e^{−b}, √(1 − e^{−2b})).
    u: (f64, f64),
    /// Transverse processes: (Φ, L) of [`transverse_coeffs`] for v and w.
    v: ([[f64; 2]; 2], [f64; 3]),
    w: ([[f64; 2]; 2], [f64; 3]),
    /// (sin ψ, cos ψ) of the heading used for the axes.
    heading: (f64, f64),
}

impl Wind {
    /// Validates `config` and builds the wind with zero turbulence state (call
    /// [`Wind::reset`] before use to draw the stationary initial state).
    pub fn new(config: WindConfig) -> Result<Self, WindConfigError> {
        config.validate()?;
        Ok(Self { config, x_u: 0.0, z_v: [0.0; 2], z_w: [0.0; 2], memo: None })
    }

    /// The validated configuration.
    pub fn config(&self) -> &WindConfig {
        &self.config
    }

    /// Draws the turbulence state from its stationary distribution ([`U64_PER_DRAW`] words);
    /// with turbulence off it zeroes the state and draws nothing.
    pub fn reset<R: RngCore + ?Sized>(&mut self, rng: &mut R) {
        if self.config.turbulence == Turbulence::Off {
            (self.x_u, self.z_v, self.z_w) = (0.0, [0.0; 2], [0.0; 2]);
            return;
        }
        let [n0, n1, n2, n3, n4] = draw_normals(rng);
        (self.x_u, self.z_v, self.z_w) = (n0, [n1, n2], [n3, n4]);
    }

    /// Advances the turbulence by `dt` (s) and returns the air velocity in the world frame
    /// (m/s) at time `t` (s, the time of the returned sample, i.e. the end of the interval).
    ///
    /// `airspeed` (m/s) sets the frozen-field time constants `L / V` (pass the speed relative to
    /// the mean air; clamped below at [`DRYDEN_MIN_AIRSPEED_M_S`], non-finite → the floor);
    /// `heading` (rad, > 0 nose left) orients the `u`/`v` axes (non-finite → 0); `altitude` (m)
    /// sets σ and L (see [`Turbulence::params`]). Negative or non-finite `dt` counts as 0.
    /// Exactly [`U64_PER_DRAW`] words are drawn when turbulence is on, none when it is off.
    pub fn step<R: RngCore + ?Sized>(
        &mut self,
        t: f64,
        dt: f64,
        airspeed: f64,
        heading: f64,
        altitude: f64,
        rng: &mut R,
    ) -> Vector3<f64> {
        if self.config.turbulence == Turbulence::Off {
            return self.air_velocity_w(t, heading, altitude);
        }
        let [n0, n1, n2, n3, n4] = draw_normals(rng);
        // NaN airspeed → floor, NaN or negative dt → 0, infinite products → no advance.
        let vdt = airspeed.max(DRYDEN_MIN_AIRSPEED_M_S) * dt.max(0.0);
        let vdt = if vdt.is_finite() { vdt } else { 0.0 };
        let key = [altitude.to_bits(), vdt.to_bits(), heading.to_bits()];
        let m = match self.memo {
            Some(m) if m.key == key => m,
            _ => {
                let p = self.config.turbulence.params(altitude).expect("turbulence is on");
                let b_u = vdt / p.length[0];
                let psi = if heading.is_finite() { heading } else { 0.0 };
                let m = StepMemo {
                    key,
                    params: p,
                    u: (
                        crate::math::portable::exp(-b_u),
                        (-crate::math::portable::exp_m1(-2.0 * b_u)).sqrt(),
                    ),
                    v: transverse_coeffs(vdt / p.length[1]),
                    w: transverse_coeffs(vdt / p.length[2]),
                    heading: crate::math::portable::sin_cos(psi),
                };
                self.memo = Some(m);
                m
            }
        };
        self.x_u = m.u.0 * self.x_u + m.u.1 * n0;
        advance_transverse(&mut self.z_v, m.v, n1, n2);
        advance_transverse(&mut self.z_w, m.w, n3, n4);
        self.air_velocity_from(t, Some(&m.params), m.heading)
    }

    /// Turbulence in the `(u, v, w)` axes (m/s) for the current state at `altitude` (m).
    pub fn turbulence_uvw(&self, altitude: f64) -> Vector3<f64> {
        self.turbulence_uvw_with(self.config.turbulence.params(altitude).as_ref())
    }

    /// [`Self::turbulence_uvw`] with the Dryden parameters of the altitude given.
    fn turbulence_uvw_with(&self, params: Option<&DrydenParams>) -> Vector3<f64> {
        match params {
            None => Vector3::zeros(),
            Some(p) => Vector3::new(
                p.sigma[0] * self.x_u,
                p.sigma[1] * 0.5 * (self.z_v[0] + SQRT3 * self.z_v[1]),
                p.sigma[2] * 0.5 * (self.z_w[0] + SQRT3 * self.z_w[1]),
            ),
        }
    }

    /// Air velocity in the world frame (m/s) at time `t` for the current turbulence state,
    /// without advancing it or drawing random numbers (e.g. for RK stages within a step).
    pub fn air_velocity_w(&self, t: f64, heading: f64, altitude: f64) -> Vector3<f64> {
        if self.config.turbulence == Turbulence::Off {
            return self.air_velocity_from(t, None, (0.0, 1.0));
        }
        let psi = if heading.is_finite() { heading } else { 0.0 };
        let trig = crate::math::portable::sin_cos(psi);
        self.air_velocity_from(t, self.config.turbulence.params(altitude).as_ref(), trig)
    }

    /// [`Self::air_velocity_w`] with the altitude's Dryden parameters (`None`: turbulence off)
    /// and (sin ψ, cos ψ) of the heading given.
    fn air_velocity_from(
        &self,
        t: f64,
        params: Option<&DrydenParams>,
        (s, c): (f64, f64),
    ) -> Vector3<f64> {
        let mut out = Vector3::from(self.config.steady_w);
        if self.config.turbulence != Turbulence::Off {
            let uvw = self.turbulence_uvw_with(params);
            out += Vector3::new(c * uvw.x - s * uvw.y, s * uvw.x + c * uvw.y, uvw.z);
        }
        for g in &self.config.gusts {
            out += g.velocity_w(t);
        }
        out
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
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn custom() -> Turbulence {
        Turbulence::custom([1.0, 2.0, 0.5], [5.0, 4.0, 3.0])
    }

    fn wind(turbulence: Turbulence) -> Wind {
        Wind::new(WindConfig { turbulence, ..WindConfig::default() }).unwrap()
    }

    /// `n` samples of (u, v, w) at heading 0 (so world x, y, z = u, v, w), V = 5 m/s.
    fn samples(turb: Turbulence, n: usize, dt: f64, alt: f64, seed: u64) -> Vec<[f64; 3]> {
        let (mut w, mut rng) = (wind(turb), ChaCha8Rng::seed_from_u64(seed));
        w.reset(&mut rng);
        (0..n).map(|i| w.step(i as f64 * dt, dt, 5.0, 0.0, alt, &mut rng).into()).collect()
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
        let w = Wind::new(cfg).unwrap();
        // t = 1.25: first gust at its peak, second 0.05 s (a tenth of its duration) in.
        let f = 0.5 * (1.0 - crate::math::portable::cos(2.0 * std::f64::consts::PI * 0.1));
        let v = w.air_velocity_w(1.25, 0.0, 2.0);
        assert!((v - Vector3::new(3.0, -1.0 - f, 2.0 + 2.0 * f)).norm() < 1e-12);
        assert_eq!(w.air_velocity_w(2.0, 0.0, 2.0), Vector3::new(3.0, 0.0, 0.0));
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
        let mut w = Wind::new(cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        w.reset(&mut rng);
        for i in 0..100 {
            let v = w.step(i as f64 * 1e-3, 1e-3, 5.0, 0.3, 2.0, &mut rng);
            assert_eq!(v, Vector3::new(1.5, -2.0, 0.25));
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
                let out = w.step(0.0, dt, v, f64::NAN, h, &mut rng);
                assert!(out.iter().all(|x| x.is_finite()));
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
    fn turbulence_axes_follow_heading() {
        let (mut a, mut b) = (wind(custom()), wind(custom()));
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
        a.reset(&mut ra);
        b.reset(&mut rb);
        for _ in 0..10 {
            let va = a.step(0.0, 0.01, 5.0, 0.0, 2.0, &mut ra);
            let vb = b.step(0.0, 0.01, 5.0, std::f64::consts::FRAC_PI_2, 2.0, &mut rb);
            // heading +90 deg (nose toward world +y): u → +y, v (left) → −x
            assert!((vb.x + va.y).abs() < 1e-12 && (vb.y - va.x).abs() < 1e-12);
            assert_eq!(vb.z, va.z);
        }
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
        let err = Wind::new(nan_steady).unwrap_err().to_string();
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
