//! Optional realism: sensor noise and bias, observation and actuator delay, domain
//! randomisation. All off by default; all drawn from the episode's single seeded stream in a
//! fixed order (randomisation and biases at reset, noise once per control step).
//!
//! * Sensor noise: each observation entry gets `bias + σ·n` with `n ~ N(0, 1)`, where σ is
//!   `noise_scale ×` the entry's nominal sensor standard deviation (listed with the observation
//!   layout of each task, e.g. 0.1 m for altitude, 1°/s for body rates) and the bias is drawn
//!   once per episode as `bias_scale ×` that σ times a standard normal.
//! * Delays are whole control steps (20 ms at the default 50 Hz).
//! * Domain randomisation draws relative factors uniformly in ±range at each reset. The v1
//!   ranges ([`Randomization::v1`]) add the wing section (α0, C_mac, stall limits), the twist
//!   β0, the tail incidence, the battery state of charge and resistance, the servo zero
//!   offset and the left/right wing asymmetry (area, root angle). The trim is **not** recomputed per episode: the vehicle is rebuilt from the drawn
//!   parameters (cost: one `Vehicle::new` per reset, no trim solve) and starts from the
//!   nominal trimmed orbit, so a drawn vehicle starts slightly off its own trim — the policy
//!   must find it, as on a real airframe. The sensor biases are drawn at every reset by the
//!   sensor model itself ([`crate::rl::sensors`]).
//! * Gearbox servo imperfections ([`ServoConfig`]): zero offset, deadband and backlash.

use serde::{Deserialize, Serialize};

use crate::error::{check, check_count, ConfigError};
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
    // v1 ranges (0 in v0: no extra draws unless one of them is non-zero)
    /// Zero-lift angle α0, absolute [deg].
    pub alpha0_deg: f64,
    /// Section moment coefficient C_mac, absolute.
    pub c_mac: f64,
    /// Wing stall limits (both shifted together), absolute [deg].
    pub stall_deg: f64,
    /// Twist coefficient β0, relative.
    pub twist: f64,
    /// Horizontal-tail incidence about its trimmed value, absolute [deg].
    pub tail_incidence_deg: f64,
    /// Battery state of charge at reset, absolute (clamped to [0.05, 1]).
    pub battery_soc: f64,
    /// Battery internal resistance, relative.
    pub battery_resistance: f64,
    /// Gearbox servo zero offset added to `servo.bias_mm`, absolute [mm].
    pub servo_bias_mm: f64,
    /// Left/right wing lifting-area difference `asymmetry.area`, absolute (e.g. 0.03 = ±3 %).
    pub wing_area_asymmetry: f64,
    /// Left/right wing root-angle difference `asymmetry.root_angle`, absolute [deg].
    pub wing_root_angle_deg: f64,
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
            alpha0_deg: 0.0,
            c_mac: 0.0,
            stall_deg: 0.0,
            twist: 0.0,
            tail_incidence_deg: 0.0,
            battery_soc: 0.0,
            battery_resistance: 0.0,
            servo_bias_mm: 0.0,
            wing_area_asymmetry: 0.0,
            wing_root_angle_deg: 0.0,
        }
    }
}

/// Number of uniform draws [`Randomization::apply_v1`] consumes when any v1 range is non-zero.
pub const V1_RANDOMIZATION_DRAWS: usize = 10;

/// Gearbox servo imperfections, applied to the offset command at the control rate.
///
/// `c_cmd' = play_w(c_cmd + bias)`: a zero offset `bias`, then a play (hysteresis) operator of
/// width `w = backlash + deadband`: the output holds until the input leaves the band
/// `[out − w/2, out + w/2]`, then follows it at the band's edge. A command reversal therefore
/// moves nothing until it exceeds `w` — the dead zone in c of a gear train with backlash and a
/// servo amplifier with a deadband. The servo's lag and rate limit act after it (for a real
/// gear-train backlash they act before it: the same static dead zone, slightly different at
/// fast reversals). v1 defaults: backlash 0.3 mm, deadband 0.2 mm (micro linear servos: ~0.5
/// mm of axial play in a 1.5 g servo (a user review of the cptoys listing), ~30 µs ≈ 0.3 mm
/// of deadband in a 3.7 g one (forum.pololu.com t/7523)), bias 0 (randomised by
/// `randomization.servo_bias_mm`: 0.1 mm of c error ≈ 2 °/s of heading drift, issue 17).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ServoConfig {
    /// Zero offset of the gearbox servo [mm] (> 0 toward the right wing).
    pub bias_mm: f64,
    /// Deadband [mm].
    pub deadband_mm: f64,
    /// Backlash [mm].
    pub backlash_mm: f64,
}

impl ServoConfig {
    /// The v1 defaults.
    pub fn v1() -> Self {
        Self { bias_mm: 0.0, deadband_mm: 0.2, backlash_mm: 0.3 }
    }
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("servo.bias_mm", self.bias_mm, -2.0, 2.0)?;
        check("servo.deadband_mm", self.deadband_mm, 0.0, 2.0)?;
        check("servo.backlash_mm", self.backlash_mm, 0.0, 2.0)?;
        Ok(())
    }
    /// Total play width [m].
    pub fn width(&self) -> f64 {
        (self.deadband_mm + self.backlash_mm) * 1e-3
    }
    /// One update of the play operator: the new output [m] for input `cmd` [m] (zero offset
    /// `bias` [m] included by the caller) from the previous output `out`.
    #[inline]
    pub fn play(&self, out: f64, cmd: f64) -> f64 {
        let h = 0.5 * self.width();
        out.clamp(cmd - h, cmd + h)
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
        check("randomization.alpha0_deg", self.alpha0_deg, 0.0, 3.0)?;
        check("randomization.c_mac", self.c_mac, 0.0, 0.05)?;
        check("randomization.stall_deg", self.stall_deg, 0.0, 5.0)?;
        check("randomization.twist", self.twist, 0.0, 0.5)?;
        check("randomization.tail_incidence_deg", self.tail_incidence_deg, 0.0, 3.0)?;
        check("randomization.battery_soc", self.battery_soc, 0.0, 0.5)?;
        check("randomization.battery_resistance", self.battery_resistance, 0.0, 0.5)?;
        check("randomization.servo_bias_mm", self.servo_bias_mm, 0.0, 1.0)?;
        check("randomization.wing_area_asymmetry", self.wing_area_asymmetry, 0.0, 0.2)?;
        check("randomization.wing_root_angle_deg", self.wing_root_angle_deg, 0.0, 5.0)?;
        Ok(())
    }

    /// The v1 ranges: the v0 ones plus α0 ±0.5°, C_mac ±0.01, stall ±1°, β0 ±20 %, tail
    /// incidence ±0.3°, state of charge ±0.3 (0.2–0.8 about the nominal 0.5), battery
    /// resistance ±30 % (the 80–400 mΩ spread of small pouch cells), servo zero offset ±0.1 mm,
    /// left/right wing area ±3 % and root angle ±1° (docs/model.md §4.7: the seed bench's yaw
    /// moment at c = 0). Assumptions of the size of manufacturing spread, not measurements;
    /// `enabled` stays off.
    pub fn v1() -> Self {
        Self {
            alpha0_deg: 0.5,
            c_mac: 0.01,
            stall_deg: 1.0,
            twist: 0.2,
            tail_incidence_deg: 0.3,
            battery_soc: 0.3,
            battery_resistance: 0.3,
            servo_bias_mm: 0.1,
            wing_area_asymmetry: 0.03,
            wing_root_angle_deg: 1.0,
            ..Self::default()
        }
    }

    /// Whether any v1 range is non-zero (then [`V1_RANDOMIZATION_DRAWS`] more draws are made).
    pub fn has_v1_ranges(&self) -> bool {
        [
            self.alpha0_deg,
            self.c_mac,
            self.stall_deg,
            self.twist,
            self.tail_incidence_deg,
            self.battery_soc,
            self.battery_resistance,
            self.servo_bias_mm,
            self.wing_area_asymmetry,
            self.wing_root_angle_deg,
        ]
        .iter()
        .any(|r| *r > 0.0)
    }

    /// Apply the v1 ranges with the draws `u` (in [−1, 1]) to `p`; returns the servo zero
    /// offset to add [mm].
    pub fn apply_v1(&self, p: &mut Params, u: &[f64; V1_RANDOMIZATION_DRAWS]) -> f64 {
        p.wing.alpha0 += self.alpha0_deg.to_radians() * u[0];
        p.wing.c_mac += self.c_mac * u[1];
        let ds = self.stall_deg.to_radians() * u[2];
        p.aero.stall_max += ds;
        p.aero.stall_min += ds;
        p.wing.beta0 *= 1.0 + self.twist * u[3];
        p.tail.horizontal.incidence += self.tail_incidence_deg.to_radians() * u[4];
        p.motor.battery_soc0 = (p.motor.battery_soc0 + self.battery_soc * u[5]).clamp(0.05, 1.0);
        p.motor.battery_resistance *= 1.0 + self.battery_resistance * u[6];
        p.asymmetry.area += self.wing_area_asymmetry * u[8];
        p.asymmetry.root_angle += self.wing_root_angle_deg.to_radians() * u[9];
        self.servo_bias_mm * u[7]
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
        check_count("sensors.delay_steps", self.delay_steps, 0, 50)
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
