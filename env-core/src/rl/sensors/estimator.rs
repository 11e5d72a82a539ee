//! The onboard estimator: a Mahony attitude and heading filter on the gyro, accelerometer and
//! magnetometer, and a second-order complementary filter of altitude and climb rate on the
//! barometer and the vertical specific force. Runs at the IMU rate (every physics step).
//!
//! Attitude (Mahony, Hamel & Pflimlin 2008; as in Crazyflie `sensfusion6.c`): with q̂ the
//! body → world estimate, ω̃ the gyro sample, f̃ the accelerometer sample, m̃ the latest
//! magnetometer sample and V the latest pitot airspeed,
//! * up direction measured: `g·û ≈ f̃`, or with `centripetal_compensation` `f̃ − ω̃ × (V, 0, 0)`
//!   (from the airspeed, as PX4's `ATT_ACC_COMP` does with GNSS velocity), used only while its
//!   norm is within 0.5–1.5 g. The compensation is **off** by default: it assumes a turn
//!   without sideslip, and this vehicle's yaw-driven turns skid (measured with the PID on a
//!   90° turn: compensated, the roll error reaches −13° at K_a = 0.8, uncompensated +13°;
//!   at K_a = 0.2 uncompensated ≤ 5° roll, ≤ 3° pitch, ≤ 3° heading, compensated −4° roll
//!   and a −5° pitch error that the bias integral keeps after the turn);
//! * `e_a = û × v̂` with v̂ = q̂⁻¹·ẑ the estimated up direction; `e_m = q̂⁻¹·(0, 0, −ψ_m)`
//!   with ψ_m = atan2(h_y, h_x) the azimuth of the field `h = q̂·m̃` in the estimated world
//!   frame (north = world x): the magnetometer corrects the heading only (as PX4's
//!   `attitude_estimator_q` does), so a hard-iron bias cannot tilt the estimate;
//! * `b ← clamp(b + K_i·(e_a + e_m)·Δt, ±b_max)`, `ω = ω̃ + K_a·e_a + K_m·e_m + b`,
//!   `q̂ ← normalise(q̂ ⊗ (1, ω·Δt/2))`.
//!
//! Defaults: K_a = K_m = 0.2 rad/s (ArduPilot's fixed-wing DCM `AHRS_RP_P`, `AHRS_YAW_P`:
//! Crazyflie's quadrotor K_a = 0.8 lets the turn's lateral acceleration tilt the estimate
//! 4× faster), K_i = 0.002 rad/s² (Crazyflie `TWO_KI_DEF 2·0.001`), b_max = 0.05 rad/s (PX4
//! `ATT_BIAS_MAX`). The crossover (≈ 0.03 Hz) is far below the 4–5 Hz wing beat, so the
//! flap shake on the accelerometer is filtered out.
//!
//! Vertical: `e = h̃ − ĥ`, `ĥ ← ĥ + (v̂ + 2ζω₀·e)Δt`, `v̂ ← v̂ + (a_z + ω₀²·e)Δt` with
//! `a_z = (q̂·f̃)_z − g`; ω₀ = 1 rad/s, ζ = 1 (the barometer sets the altitude below ω₀, the
//! accelerometer the climb rate above it; ArduPilot's baro/IMU complementary filter).
//!
//! The estimate starts at reset from the true attitude and altitude and zero climb rate: the
//! vehicle is launched with a converged filter. Converged includes the gyro-bias estimate:
//! before launch the vehicle sits still for `gyro_calibration_s` = T_cal (default 2 s, a
//! parameter), and the autopilot averages the gyro (the boot-time gyro calibration that
//! ArduPilot and PX4 both run before arming), so the estimate starts at the turn-on bias to
//! within the white noise averaged over T_cal: `b̂(0) = −b(0) + (N/√T_cal)·n` per axis (N: the
//! gyro's noise density, n standard normal; the random walk over T_cal, σ_w·√T_cal ≈ 5e-5
//! rad/s, is of the same order and left out). T_cal = 0 launches with a zero estimate (an
//! uncalibrated gyro: with the 0.5 °/s turn-on bias the PID's Heading-v1 success on 40
//! held-out seeds is 80 %, with the turn-on bias set to zero (what the calibration matches to
//! 6e-5 rad/s) 92.5 %, on the true state 100 %). The
//! errors then come from the sensors alone.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};

/// Estimator gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// Accelerometer (tilt) gain K_a [rad/s].
    pub kp_accel: f64,
    /// Magnetometer (heading) gain K_m [rad/s].
    pub kp_mag: f64,
    /// Gyro-bias integral gain K_i [rad/s²].
    pub ki: f64,
    /// Bound of the gyro-bias estimate b_max [rad/s].
    pub bias_max: f64,
    /// Use the pitot airspeed to remove the centripetal acceleration.
    pub centripetal_compensation: bool,
    /// Natural frequency ω₀ of the altitude / climb-rate filter [rad/s].
    pub vertical_omega: f64,
    /// Pre-flight gyro calibration time T_cal [s] (the vehicle still): the gyro-bias estimate
    /// starts at the turn-on bias to within N/√T_cal per axis; 0 starts it at zero.
    pub gyro_calibration_s: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            kp_accel: 0.2,
            kp_mag: 0.2,
            ki: 0.002,
            bias_max: 0.05,
            centripetal_compensation: false,
            vertical_omega: 1.0,
            gyro_calibration_s: 2.0,
        }
    }
}

impl EstimatorParams {
    /// Check the values.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("onboard.estimator.kp_accel", self.kp_accel, 0.0, 20.0)?;
        check("onboard.estimator.kp_mag", self.kp_mag, 0.0, 20.0)?;
        check("onboard.estimator.ki", self.ki, 0.0, 1.0)?;
        check("onboard.estimator.bias_max", self.bias_max, 0.0, 1.0)?;
        check("onboard.estimator.vertical_omega", self.vertical_omega, 0.01, 10.0)?;
        check("onboard.estimator.gyro_calibration_s", self.gyro_calibration_s, 0.0, 600.0)?;
        Ok(())
    }
}

/// Estimator state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    /// Attitude estimate, body → world.
    pub att: UnitQuaternion<f64>,
    /// Gyro-bias estimate (subtracted: added to the rate as the integral term) [rad/s].
    pub bias: Vector3<f64>,
    /// Altitude estimate [m].
    pub altitude: f64,
    /// Climb-rate estimate [m/s].
    pub climb_rate: f64,
}

impl Default for Estimator {
    fn default() -> Self {
        Self {
            att: UnitQuaternion::identity(),
            bias: Vector3::zeros(),
            altitude: 0.0,
            climb_rate: 0.0,
        }
    }
}

/// One IMU-rate input of the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorInput {
    /// Gyro sample [rad/s].
    pub gyro: Vector3<f64>,
    /// Accelerometer sample (specific force) [m/s²].
    pub accel: Vector3<f64>,
    /// Latest magnetometer sample [gauss].
    pub mag: Vector3<f64>,
    /// Latest pitot airspeed [m/s].
    pub airspeed: f64,
    /// Latest barometric altitude [m].
    pub baro_altitude: f64,
}

impl Estimator {
    /// Start from attitude `att`, altitude `h` and gyro-bias estimate `bias` [rad/s].
    pub fn reset(&mut self, att: UnitQuaternion<f64>, h: f64, bias: Vector3<f64>) {
        *self = Self { att, altitude: h, bias, ..Self::default() };
    }

    /// The gyro-bias estimate after a pre-flight calibration of `p.gyro_calibration_s` on a
    /// gyro with turn-on bias `turn_on` and noise density `noise_density` [rad/s/√Hz]; `n`
    /// holds three standard normals (drawn whatever T_cal, so the stream does not depend on
    /// it). Zero when T_cal = 0.
    pub fn calibrated_bias(
        p: &EstimatorParams,
        turn_on: [f64; 3],
        noise_density: f64,
        n: [f64; 3],
    ) -> Vector3<f64> {
        if p.gyro_calibration_s <= 0.0 {
            return Vector3::zeros();
        }
        let sigma = noise_density / p.gyro_calibration_s.sqrt();
        Vector3::new(
            -turn_on[0] + sigma * n[0],
            -turn_on[1] + sigma * n[1],
            -turn_on[2] + sigma * n[2],
        )
    }

    /// Advance by `dt` [s].
    pub fn update(&mut self, p: &EstimatorParams, g: f64, u: &EstimatorInput, dt: f64) {
        let up_est = self.att.inverse_transform_vector(&Vector3::z());
        let mut f = u.accel;
        if p.centripetal_compensation {
            f -= u.gyro.cross(&Vector3::new(u.airspeed, 0.0, 0.0));
        }
        let mut e = Vector3::zeros();
        let mut correction = Vector3::zeros();
        let fn_ = f.norm();
        if fn_ > 0.5 * g && fn_ < 1.5 * g {
            let ea = (f / fn_).cross(&up_est);
            e += ea;
            correction += p.kp_accel * ea;
        }
        let h = self.att.transform_vector(&u.mag);
        if h.x != 0.0 || h.y != 0.0 {
            // heading only: the field's azimuth in the estimated world frame should be 0
            // (north = world x); rotate about world z by −azimuth, so the magnetometer (and
            // its hard-iron bias) never tilts the estimate
            let az = crate::math::portable::atan2(h.y, h.x);
            let em = self.att.inverse_transform_vector(&Vector3::new(0.0, 0.0, -az));
            e += em;
            correction += p.kp_mag * em;
        }
        let bmax = Vector3::repeat(p.bias_max);
        self.bias = (self.bias + p.ki * e * dt).sup(&(-bmax)).inf(&bmax);
        let w = u.gyro + correction + self.bias;
        let dq = Quaternion::new(1.0, 0.5 * w.x * dt, 0.5 * w.y * dt, 0.5 * w.z * dt);
        self.att = UnitQuaternion::new_normalize(self.att.into_inner() * dq);
        // vertical channel
        let az = self.att.transform_vector(&u.accel).z - g;
        let e = u.baro_altitude - self.altitude;
        let w0 = p.vertical_omega;
        self.altitude += (self.climb_rate + 2.0 * w0 * e) * dt;
        self.climb_rate += (az + w0 * w0 * e) * dt;
    }
}
