//! Optional realism: sensor noise and bias, observation and actuator delay, domain
//! randomisation. All off by default; all drawn from the episode's single seeded stream in a
//! fixed order (randomisation and biases at reset, noise once per control step).
//!
//! * Sensor noise: each observation entry gets `bias + σ·n` with `n ~ N(0, 1)`, where σ is
//!   `noise_scale ×` the entry's nominal sensor standard deviation (listed with the observation
//!   layout of each task, e.g. 0.1 m for altitude, 1°/s for body rates) and the bias is drawn
//!   once per episode as `bias_scale ×` that σ times a standard normal.
//! * Delays are whole control steps (20 ms at the default 50 Hz).
//! * Domain randomisation draws relative factors uniformly in ±range at each reset.

use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::model::params::Params;

/// Sensor model applied to observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Multiplier of each entry's nominal noise σ (0 = noise-free). Default 0.
    pub noise_scale: f64,
    /// Multiplier of each entry's nominal σ for a per-episode constant bias. Default 0.
    pub bias_scale: f64,
    /// Observation delay in control steps. Default 0.
    pub delay_steps: usize,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self { noise_scale: 0.0, bias_scale: 0.0, delay_steps: 0 }
    }
}

/// Domain randomisation: relative half-ranges of uniform factors (0 = off), drawn at reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Master switch. Default false.
    pub enabled: bool,
    /// Total mass, relative (e.g. 0.05 = ±5 %).
    pub mass: f64,
    /// Principal inertias, relative (one factor per axis).
    pub inertia: f64,
    /// Centre-of-gravity offset along x and z [m] (moves the hinge, tail and drag point).
    pub cg_offset: f64,
    /// Motor speed constant and resistance, relative (independent factors).
    pub motor: f64,
    /// Air density (scales every aerodynamic force), relative.
    pub air_density: f64,
    /// Gearbox actuator time constant, relative.
    pub actuator_lag: f64,
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            enabled: false,
            mass: 0.05,
            inertia: 0.10,
            cg_offset: 0.002,
            motor: 0.05,
            air_density: 0.05,
            actuator_lag: 0.2,
        }
    }
}

/// Number of uniform draws [`Randomization::apply`] consumes when enabled.
pub const RANDOMIZATION_DRAWS: usize = 10;

impl Randomization {
    /// Check the ranges; they must keep the vehicle physical (mass and inertia factors > 0.5).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("randomization.mass", self.mass, 0.0, 0.3)?;
        check("randomization.inertia", self.inertia, 0.0, 0.3)?;
        check("randomization.cg_offset", self.cg_offset, 0.0, 0.01)?;
        check("randomization.motor", self.motor, 0.0, 0.3)?;
        check("randomization.air_density", self.air_density, 0.0, 0.3)?;
        check("randomization.actuator_lag", self.actuator_lag, 0.0, 0.9)?;
        Ok(())
    }

    /// Apply factors from `u` (uniform draws in [−1, 1], [`RANDOMIZATION_DRAWS`] of them) to a
    /// copy of the nominal parameters.
    pub fn apply(&self, nominal: &Params, u: &[f64; RANDOMIZATION_DRAWS]) -> Params {
        let mut p = nominal.clone();
        p.mass *= 1.0 + self.mass * u[0];
        for i in 0..3 {
            p.body.inertia[i] *= 1.0 + self.inertia * u[1 + i];
        }
        // independent factors can break the triangle inequality of principal moments (the
        // nominal 3.5, 3.5, 6.5e-5 does at ≈ ±7 %): a moment beyond the sum of the other two
        // is clamped to that sum (a flat plate), without another draw. At most one can exceed.
        let [ixx, iyy, izz] = p.body.inertia;
        p.body.inertia = [ixx.min(iyy + izz), iyy.min(ixx + izz), izz.min(ixx + iyy)];
        // moving the CG by (dx, dz) moves every airframe point by (−dx, −dz) relative to it
        let (dx, dz) = (self.cg_offset * u[4], self.cg_offset * u[5]);
        p.body.hinge_x -= dx;
        p.body.hinge_z -= dz;
        p.body.drag_point[0] -= dx;
        p.body.drag_point[2] -= dz;
        for s in [&mut p.tail.horizontal, &mut p.tail.vertical] {
            s.position[0] -= dx;
            s.position[2] -= dz;
        }
        p.motor.kv_rpm_per_v *= 1.0 + self.motor * u[6];
        p.motor.resistance *= 1.0 + self.motor * u[7];
        p.aero.rho *= 1.0 + self.air_density * u[8];
        p.actuator.time_constant *= 1.0 + self.actuator_lag * u[9];
        p
    }
}

impl SensorConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("sensors.noise_scale", self.noise_scale, 0.0, 100.0)?;
        check("sensors.bias_scale", self.bias_scale, 0.0, 100.0)?;
        if self.delay_steps > 50 {
            return Err(ConfigError::OutOfRange {
                field: "sensors.delay_steps".into(),
                value: self.delay_steps as f64,
                lo: 0.0,
                hi: 50.0,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawn_inertias_stay_physical_at_the_range_limits() {
        let nominal = Params::free_flight();
        let r = Randomization { enabled: true, inertia: 0.3, ..Randomization::default() };
        // the worst corner: roll and pitch moments low, yaw moment high
        let mut u = [0.0; RANDOMIZATION_DRAWS];
        (u[1], u[2], u[3]) = (-1.0, -1.0, 1.0);
        let p = r.apply(&nominal, &u);
        p.validate().expect("randomised parameters must validate");
        let [ixx, iyy, izz] = p.body.inertia;
        assert_eq!(izz, ixx + iyy);
        // inside the triangle nothing is clamped
        (u[1], u[2], u[3]) = (0.0, 0.0, 0.05);
        let q = r.apply(&nominal, &u);
        assert_eq!(q.body.inertia[2], nominal.body.inertia[2] * (1.0 + 0.3 * 0.05));
    }
}
