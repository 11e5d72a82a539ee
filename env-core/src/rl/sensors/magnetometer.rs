//! Three-axis magnetometer: the Earth's field in the body frame, a hard-iron bias and white
//! noise, so that the heading is observable.
//!
//! Model: `m_b = Rᵀ·B_w + b_hi + σ·n` [gauss], `B_w = B·(cos I, 0, −sin I)` in the world frame
//! (x = magnetic north at declination 0, z up; inclination I > 0 points the field down, as in
//! the northern hemisphere). The hard-iron bias `b_hi ~ N(0, σ_hi²)` per axis is drawn at reset
//! (the residual of the on-ground calibration; the motor magnet and battery current make it).
//! Sampled at the control rate (HMC5883L-class parts output ≤ 75 Hz).
//!
//! Defaults: B = 0.5 G, I = 60° (mid-latitude Europe, NOAA WMM order of magnitude), σ = 3 mG
//! (HMC5883L: 2 mG resolution at ±1.3 G [L], datasheet value not re-read), σ_hi = 20 mG
//! (an assumption: 8 % of the horizontal field, ≤ 4.6° of heading error). The soft-iron
//! distortion and the field of the motor current are not modelled.

use nalgebra::{UnitQuaternion, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Magnetometer parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagnetometerParams {
    /// Field strength B [gauss].
    pub field_gauss: f64,
    /// Inclination I [deg] (> 0: field points down).
    pub inclination_deg: f64,
    /// White noise σ per sample and axis [gauss].
    pub noise_gauss: f64,
    /// Hard-iron bias σ per axis [gauss], drawn at reset.
    pub hard_iron_sigma_gauss: f64,
}

impl Default for MagnetometerParams {
    fn default() -> Self {
        Self {
            field_gauss: 0.5,
            inclination_deg: 60.0,
            noise_gauss: 0.003,
            hard_iron_sigma_gauss: 0.02,
        }
    }
}

impl MagnetometerParams {
    /// Check the values.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("onboard.magnetometer.field_gauss", self.field_gauss, 0.1, 1.0)?;
        check("onboard.magnetometer.inclination_deg", self.inclination_deg, -80.0, 80.0)?;
        check("onboard.magnetometer.noise_gauss", self.noise_gauss, 0.0, 0.1)?;
        check("onboard.magnetometer.hard_iron_sigma_gauss", self.hard_iron_sigma_gauss, 0.0, 0.1)?;
        Ok(())
    }
    /// The field in the world frame [gauss].
    pub fn field_w(&self) -> Vector3<f64> {
        let (s, c) = crate::math::portable::sin_cos(self.inclination_deg.to_radians());
        Vector3::new(self.field_gauss * c, 0.0, -self.field_gauss * s)
    }
}

/// Magnetometer state (its hard-iron bias).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Magnetometer {
    /// Hard-iron bias, body frame [gauss].
    pub bias: [f64; 3],
}

impl Magnetometer {
    /// Draw the hard-iron bias (2 normal pairs).
    pub fn reset<R: RngCore + ?Sized>(&mut self, p: &MagnetometerParams, rng: &mut R) {
        let (a, b) = standard_normal_pair(rng);
        let (c, _) = standard_normal_pair(rng);
        let s = p.hard_iron_sigma_gauss;
        self.bias = [a * s, b * s, c * s];
    }

    /// One sample at attitude `att` (body → world) (2 normal pairs).
    pub fn sample<R: RngCore + ?Sized>(
        &self,
        p: &MagnetometerParams,
        att: &UnitQuaternion<f64>,
        rng: &mut R,
    ) -> Vector3<f64> {
        let m = att.inverse_transform_vector(&p.field_w());
        let (n0, n1) = standard_normal_pair(rng);
        let (n2, _) = standard_normal_pair(rng);
        let s = p.noise_gauss;
        Vector3::new(
            m.x + self.bias[0] + s * n0,
            m.y + self.bias[1] + s * n1,
            m.z + self.bias[2] + s * n2,
        )
    }
}
