//! Barometric altimeter: altitude with a first-order lag, a slow drift and white noise.
//!
//! Model (sampled at the control rate T): `h_f ← h_f + (1 − e^{−T/τ})(h − h_f)` (the sensor's
//! IIR filter and conversion time), `d ← d + σ_d·√T·n'` (weather and temperature drift, a
//! random walk from 0 at reset: the altimeter is zeroed at launch), `y = h_f + d + σ·n` [m].
//!
//! Defaults: σ = 0.10 m (≈ 1.2 Pa: MS5611-01BA03 at OSR 4096, 0.012 mbar, datasheet; the
//! BMP390's ±3 Pa relative accuracy is 0.25 m), τ = 0.05 s (an IIR coefficient of 3 at 50 Hz,
//! assumption), σ_d = 0.02 m/√s (assumption: ≈ 0.5 m over 10 min).

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Barometer parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaroParams {
    /// White noise σ per sample [m].
    pub noise_m: f64,
    /// Lag time constant τ [s].
    pub lag_s: f64,
    /// Drift random walk σ_d [m/√s].
    pub drift_m_per_sqrt_s: f64,
}

impl Default for BaroParams {
    fn default() -> Self {
        Self { noise_m: 0.10, lag_s: 0.05, drift_m_per_sqrt_s: 0.02 }
    }
}

impl BaroParams {
    /// Check the values.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("onboard.baro.noise_m", self.noise_m, 0.0, 10.0)?;
        check("onboard.baro.lag_s", self.lag_s, 0.0, 5.0)?;
        check("onboard.baro.drift_m_per_sqrt_s", self.drift_m_per_sqrt_s, 0.0, 1.0)?;
        Ok(())
    }
}

/// Barometer state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Baro {
    filtered: f64,
    drift: f64,
}

impl Baro {
    /// Start at altitude `h` with no drift.
    pub fn reset(&mut self, h: f64) {
        *self = Self { filtered: h, drift: 0.0 };
    }

    /// One sample of the true altitude `h` after interval `dt` (1 normal pair).
    pub fn sample<R: RngCore + ?Sized>(
        &mut self,
        p: &BaroParams,
        h: f64,
        dt: f64,
        rng: &mut R,
    ) -> f64 {
        let (n, nd) = standard_normal_pair(rng);
        let f = if p.lag_s > 0.0 { -crate::math::portable::exp_m1(-dt / p.lag_s) } else { 1.0 };
        self.filtered += f * (h - self.filtered);
        self.drift += p.drift_m_per_sqrt_s * dt.sqrt() * nd;
        self.filtered + self.drift + p.noise_m * n
    }
}
