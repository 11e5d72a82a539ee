//! Pitot-static airspeed: a differential-pressure sensor on the body x axis.
//!
//! Model: `q = ½ρ·u|u| + b + σ·n` [Pa] with u the body-x air velocity, the zero offset
//! `b ~ N(0, σ_b²)` drawn at reset; airspeed `V = √(2·max(q, 0)/ρ)` [m/s] (a scalar: a pitot
//! does not give the flow direction). Sampled at the control rate.
//!
//! Defaults: σ = 0.2 Pa, σ_b = 0.1 Pa (Sensirion SDP3x class: "no zero-point drift", 60
//! counts/Pa [L]; at 5 m/s, q ≈ 15 Pa and 0.2 Pa ≈ 0.03 m/s). The MS4525DO's ≈ 1 Pa/count
//! (≈ 0.17 m/s at 5 m/s, paparazzi `airspeed_ms45xx_i2c.xml`) is the coarse alternative.

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Pitot parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PitotParams {
    /// White noise σ of the differential pressure [Pa].
    pub noise_pa: f64,
    /// Zero-offset σ [Pa], drawn at reset.
    pub offset_sigma_pa: f64,
}

impl Default for PitotParams {
    fn default() -> Self {
        Self { noise_pa: 0.2, offset_sigma_pa: 0.1 }
    }
}

impl PitotParams {
    /// Check the values.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("onboard.pitot.noise_pa", self.noise_pa, 0.0, 10.0)?;
        check("onboard.pitot.offset_sigma_pa", self.offset_sigma_pa, 0.0, 10.0)?;
        Ok(())
    }
}

/// Pitot state (its zero offset).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pitot {
    /// Zero offset [Pa].
    pub offset: f64,
}

impl Pitot {
    /// Draw the zero offset (1 normal pair).
    pub fn reset<R: RngCore + ?Sized>(&mut self, p: &PitotParams, rng: &mut R) {
        self.offset = p.offset_sigma_pa * standard_normal_pair(rng).0;
    }

    /// Airspeed [m/s] from the body-x air velocity `u` [m/s] at density `rho` (1 normal pair).
    pub fn sample<R: RngCore + ?Sized>(
        &self,
        p: &PitotParams,
        u: f64,
        rho: f64,
        rng: &mut R,
    ) -> f64 {
        let q = 0.5 * rho * u * u.abs() + self.offset + p.noise_pa * standard_normal_pair(rng).0;
        (2.0 * q.max(0.0) / rho).sqrt()
    }
}
