//! The vehicle's onboard sensors and estimator: what the free-flight v1 observation is made of
//! (`observation = "sensors"`, [`crate::rl::env::Observation`]).
//!
//! * [`imu`]: 3-axis gyro and accelerometer, sampled at every physics step (150 Hz at the
//!   free-flight dt = 20/3 ms: 3 samples per 20 ms control step) and averaged over the control
//!   step;
//! * [`magnetometer`], [`baro`], [`pitot`]: heading reference, altitude, airspeed, sampled at
//!   the control rate (50 Hz);
//! * [`encoder`]: crank phase and flapping frequency, motor current and battery voltage;
//! * [`gnss`]: a GNSS-like horizontal position fix (10 Hz, 0.12 s late), used by the waypoint
//!   task only (it owns the sensor and its stream, so no other task's draws move);
//! * [`estimator`]: Mahony attitude/heading and baro/accelerometer altitude and climb rate at
//!   the IMU rate.
//!
//! Latency: every sensor reads the vehicle `latency_steps` physics steps late (default 1 step
//! = 6.67 ms at the free-flight dt of 20/3 ms: the MPU-6000's DLPF group delay and the bus transfer are a few ms); the power
//! monitor reads the present step.
//!
//! Determinism: one ChaCha8 stream of its own, seeded at reset by one `next_u64` of the
//! environment's stream (after every other reset draw), so the wind's and the sensors' draws
//! do not interleave; every sample consumes a fixed number of words. No allocation: the
//! latency line is a fixed array.

pub mod baro;
pub mod encoder;
pub mod estimator;
pub mod gnss;
pub mod imu;
pub mod magnetometer;
pub mod pitot;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{check_count, ConfigError};
use crate::math::rng::standard_normal_pair;
use baro::{Baro, BaroParams};
use encoder::{EncoderParams, PowerParams};
use estimator::{Estimator, EstimatorInput, EstimatorParams};
use imu::{InertialNoise, InertialSensor};
use magnetometer::{Magnetometer, MagnetometerParams};
use pitot::{Pitot, PitotParams};

/// Largest sensor latency [physics steps].
pub const MAX_LATENCY_STEPS: usize = 16;

/// Everything that configures the onboard sensors and estimator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnboardConfig {
    /// Gyro noise.
    pub gyro: InertialNoise,
    /// Accelerometer noise.
    pub accelerometer: InertialNoise,
    /// Magnetometer.
    pub magnetometer: MagnetometerParams,
    /// Barometer.
    pub baro: BaroParams,
    /// Pitot airspeed.
    pub pitot: PitotParams,
    /// Crank encoder.
    pub encoder: EncoderParams,
    /// Current and voltage monitor.
    pub power: PowerParams,
    /// Attitude, heading and altitude estimator.
    pub estimator: EstimatorParams,
    /// Sensor latency [physics steps] (0..=16; one step is 6.67 ms in free flight).
    pub latency_steps: usize,
}

impl Default for OnboardConfig {
    fn default() -> Self {
        Self {
            gyro: InertialNoise::gyro(),
            accelerometer: InertialNoise::accelerometer(),
            magnetometer: MagnetometerParams::default(),
            baro: BaroParams::default(),
            pitot: PitotParams::default(),
            encoder: EncoderParams::default(),
            power: PowerParams::default(),
            estimator: EstimatorParams::default(),
            latency_steps: 1,
        }
    }
}

impl OnboardConfig {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.gyro.validate("onboard.gyro")?;
        self.accelerometer.validate("onboard.accelerometer")?;
        self.magnetometer.validate()?;
        self.baro.validate()?;
        self.pitot.validate()?;
        self.power.validate()?;
        self.estimator.validate()?;
        check_count("onboard.latency_steps", self.latency_steps, 0, MAX_LATENCY_STEPS)
    }
}

/// The true vehicle at one physics step, as the sensors see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Body rates [rad/s].
    pub omega_b: Vector3<f64>,
    /// Specific force over the last step, body frame [m/s²].
    pub specific_force_b: Vector3<f64>,
    /// Attitude, body → world.
    pub att: UnitQuaternion<f64>,
    /// Altitude [m].
    pub altitude: f64,
    /// Body-x air velocity [m/s].
    pub air_u: f64,
    /// Crank angle, unwrapped [rad].
    pub crank_angle: f64,
}

impl Default for Truth {
    fn default() -> Self {
        Self {
            omega_b: Vector3::zeros(),
            specific_force_b: Vector3::zeros(),
            att: UnitQuaternion::identity(),
            altitude: 0.0,
            air_u: 0.0,
            crank_angle: 0.0,
        }
    }
}

/// What the sensors and the estimator give at the end of a control step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Reading {
    /// Gyro, mean over the control step [rad/s] (body FLU).
    pub gyro: [f64; 3],
    /// Accelerometer (specific force), mean over the control step [m/s²] (body FLU).
    pub accel: [f64; 3],
    /// Estimated roll [rad].
    pub roll: f64,
    /// Estimated pitch [rad].
    pub pitch: f64,
    /// Estimated heading [rad] in (−π, π].
    pub heading: f64,
    /// Estimated altitude [m].
    pub altitude: f64,
    /// Estimated climb rate [m/s].
    pub climb_rate: f64,
    /// Pitot airspeed [m/s].
    pub airspeed: f64,
    /// Encoder crank angle in [0, 2π) [rad].
    pub crank_angle: f64,
    /// Encoder flapping frequency [Hz].
    pub frequency: f64,
    /// Motor current [A].
    pub current: f64,
    /// Battery voltage [V].
    pub battery_voltage: f64,
}

/// The onboard sensors and estimator of one vehicle.
#[derive(Debug, Clone)]
pub struct Onboard {
    cfg: OnboardConfig,
    gravity: f64,
    rho: f64,
    rng: ChaCha8Rng,
    line: [Truth; MAX_LATENCY_STEPS + 1],
    head: usize,
    gyro: InertialSensor,
    accel: InertialSensor,
    mag: Magnetometer,
    baro: Baro,
    pitot: Pitot,
    estimator: Estimator,
    last_mag: Vector3<f64>,
    last_airspeed: f64,
    last_baro: f64,
    last_crank: f64,
    gyro_sum: Vector3<f64>,
    accel_sum: Vector3<f64>,
    samples: usize,
    reading: Reading,
}

impl Onboard {
    /// Sensors for a vehicle with gravity `g` [m/s²] and air density `rho` [kg/m³].
    pub fn new(cfg: OnboardConfig, g: f64, rho: f64) -> Self {
        Self {
            cfg,
            gravity: g,
            rho,
            rng: ChaCha8Rng::seed_from_u64(0),
            line: [Truth::default(); MAX_LATENCY_STEPS + 1],
            head: 0,
            gyro: InertialSensor::default(),
            accel: InertialSensor::default(),
            mag: Magnetometer::default(),
            baro: Baro::default(),
            pitot: Pitot::default(),
            estimator: Estimator::default(),
            last_mag: Vector3::zeros(),
            last_airspeed: 0.0,
            last_baro: 0.0,
            last_crank: 0.0,
            gyro_sum: Vector3::zeros(),
            accel_sum: Vector3::zeros(),
            samples: 0,
            reading: Reading::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &OnboardConfig {
        &self.cfg
    }

    /// The estimator's state.
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// The gyro's true bias now, per body axis [rad/s] (for tests and diagnostics).
    pub fn gyro_bias(&self) -> [f64; 3] {
        self.gyro.bias
    }

    /// The last reading.
    pub fn reading(&self) -> &Reading {
        &self.reading
    }

    /// Start an episode at `truth` (unaccelerated: the accelerometer reads g·up): reseed from
    /// `rng` (one word), draw the turn-on biases, fill the latency line, start the estimator
    /// at the true attitude and altitude with its pre-flight gyro-bias estimate (2 normal
    /// pairs), and take the first control-rate samples.
    pub fn reset<R: RngCore + ?Sized>(
        &mut self,
        rng: &mut R,
        truth: Truth,
        current: f64,
        voltage: f64,
    ) {
        self.rng = ChaCha8Rng::seed_from_u64(rng.next_u64());
        self.gyro.reset(&self.cfg.gyro, &mut self.rng);
        self.accel.reset(&self.cfg.accelerometer, &mut self.rng);
        self.mag.reset(&self.cfg.magnetometer, &mut self.rng);
        self.pitot.reset(&self.cfg.pitot, &mut self.rng);
        self.baro.reset(truth.altitude);
        let mut t = truth;
        t.specific_force_b = t.att.inverse_transform_vector(&Vector3::new(0.0, 0.0, self.gravity));
        self.line = [t; MAX_LATENCY_STEPS + 1];
        self.head = 0;
        let (n0, n1) = standard_normal_pair(&mut self.rng);
        let (n2, _) = standard_normal_pair(&mut self.rng);
        let bias = Estimator::calibrated_bias(
            &self.cfg.estimator,
            self.gyro.bias,
            self.cfg.gyro.noise_density,
            [n0, n1, n2],
        );
        self.estimator.reset(truth.att, truth.altitude, bias);
        self.last_crank = self.cfg.encoder.quantise(truth.crank_angle);
        self.gyro_sum = t.omega_b;
        self.accel_sum = t.specific_force_b;
        self.samples = 1;
        self.control_step(0.0, current, voltage);
    }

    /// The delayed truth the sensors read now.
    fn delayed(&self) -> &Truth {
        let n = MAX_LATENCY_STEPS + 1;
        &self.line[(self.head + n - self.cfg.latency_steps) % n]
    }

    /// One physics step of `dt` ending at `truth`: sample the IMU on the delayed truth and
    /// advance the estimator (6 normal pairs).
    pub fn physics_step(&mut self, truth: Truth, dt: f64) {
        self.head = (self.head + 1) % (MAX_LATENCY_STEPS + 1);
        self.line[self.head] = truth;
        let d = *self.delayed();
        let g = self.gyro.sample(&self.cfg.gyro, d.omega_b.into(), dt, &mut self.rng);
        let a = self.accel.sample(
            &self.cfg.accelerometer,
            d.specific_force_b.into(),
            dt,
            &mut self.rng,
        );
        let (g, a) = (Vector3::from(g), Vector3::from(a));
        self.gyro_sum += g;
        self.accel_sum += a;
        self.samples += 1;
        let input = EstimatorInput {
            gyro: g,
            accel: a,
            mag: self.last_mag,
            airspeed: self.last_airspeed,
            baro_altitude: self.last_baro,
        };
        self.estimator.update(&self.cfg.estimator, self.gravity, &input, dt);
    }

    /// End of a control step of `dt` [s] (0 at reset): sample the control-rate sensors on the
    /// delayed truth, average the IMU, read the estimate (4 normal pairs).
    pub fn control_step(&mut self, dt: f64, current: f64, voltage: f64) -> &Reading {
        let d = *self.delayed();
        self.last_mag = self.mag.sample(&self.cfg.magnetometer, &d.att, &mut self.rng);
        self.last_baro = self.baro.sample(&self.cfg.baro, d.altitude, dt, &mut self.rng);
        self.last_airspeed = self.pitot.sample(&self.cfg.pitot, d.air_u, self.rho, &mut self.rng);
        let (i, v) = self.cfg.power.sample(current, voltage, &mut self.rng);
        let crank = self.cfg.encoder.quantise(d.crank_angle);
        let frequency =
            if dt > 0.0 { (crank - self.last_crank) / (std::f64::consts::TAU * dt) } else { 0.0 };
        self.last_crank = crank;
        let n = self.samples.max(1) as f64;
        let (gm, am) = (self.gyro_sum / n, self.accel_sum / n);
        self.gyro_sum = Vector3::zeros();
        self.accel_sum = Vector3::zeros();
        self.samples = 0;
        let e = &self.estimator;
        let body = crate::model::body::BodyState {
            pos_w: Vector3::zeros(),
            vel_w: Vector3::zeros(),
            att: e.att,
            omega_b: Vector3::zeros(),
        };
        let (roll, pitch, heading) = body.euler();
        let freq = if dt > 0.0 { frequency } else { self.reading.frequency };
        self.reading = Reading {
            gyro: gm.into(),
            accel: am.into(),
            roll,
            pitch,
            heading,
            altitude: e.altitude,
            climb_rate: e.climb_rate,
            airspeed: self.last_airspeed,
            crank_angle: crank.rem_euclid(std::f64::consts::TAU),
            frequency: freq,
            current: i,
            battery_voltage: v,
        };
        &self.reading
    }

    /// Set the frequency the first reading reports (before any step there is no interval).
    pub fn set_initial_frequency(&mut self, f: f64) {
        self.reading.frequency = f;
    }
}
