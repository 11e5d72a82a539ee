//! Three-axis MEMS gyro and accelerometer: white noise from a noise density, a turn-on bias
//! and a bias random walk (the kalibr / PX4-SITL IMU noise model).
//!
//! Model, per axis and per sample at interval Δt: `y = x + b + σ_d·n`, `σ_d = N/√Δt`
//! (N: noise density, two-sided, in unit/√Hz), and `b ← b + σ_w·√Δt·n'` (σ_w: bias random
//! walk, unit/s/√Hz) with the turn-on bias `b(0) ~ N(0, σ_b²)` drawn at reset (the residual
//! after the boot-time calibration). `n, n'` are independent standard normals.
//!
//! Defaults (SI units; frame: body FLU, the IMU at the CG):
//! * gyro: N = 0.005 °/s/√Hz = 8.73e-5 rad/s/√Hz (InvenSense MPU-6000 datasheet
//!   PS-MPU-6000A-00 rev 3.4 §6.1), σ_b = 0.5 °/s and σ_w = 3.88e-5 rad/s²/√Hz (PX4
//!   Gazebo-classic `gazebo_imu_plugin.h` defaults);
//! * accelerometer: N = 400 µg/√Hz = 3.92e-3 m/s²/√Hz (MPU-6000 §6.2), σ_b = 0.196 m/s² and
//!   σ_w = 6e-3 m/s³/√Hz (PX4 Gazebo-classic).
//!
//! The accelerometer measures the specific force f = a − g over each sample interval (the
//! delta-velocity an IMU's decimation filter outputs), so it sees the flap-rate body shake.

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Noise parameters of one three-axis inertial sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InertialNoise {
    /// White-noise density N [unit/√Hz] (gyro rad/s/√Hz, accelerometer m/s²/√Hz).
    pub noise_density: f64,
    /// Turn-on bias σ_b [unit], drawn per axis at reset.
    pub bias_sigma: f64,
    /// Bias random walk σ_w [unit/s/√Hz].
    pub bias_random_walk: f64,
}

impl InertialNoise {
    /// The MPU-6000 gyro with PX4's bias model.
    pub fn gyro() -> Self {
        Self {
            noise_density: 0.005f64.to_radians(),
            bias_sigma: 0.5f64.to_radians(),
            bias_random_walk: 3.88e-5,
        }
    }
    /// The MPU-6000 accelerometer with PX4's bias model.
    pub fn accelerometer() -> Self {
        Self { noise_density: 400e-6 * 9.80665, bias_sigma: 0.196, bias_random_walk: 6e-3 }
    }
    /// Check the values (`field` names the sensor).
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        check(format!("{field}.noise_density"), self.noise_density, 0.0, 1.0)?;
        check(format!("{field}.bias_sigma"), self.bias_sigma, 0.0, 10.0)?;
        check(format!("{field}.bias_random_walk"), self.bias_random_walk, 0.0, 1.0)?;
        Ok(())
    }
    /// Per-sample white-noise σ at sample interval `dt` [s].
    pub fn sample_sigma(&self, dt: f64) -> f64 {
        self.noise_density / dt.sqrt()
    }
}

impl Default for InertialNoise {
    fn default() -> Self {
        Self::gyro()
    }
}

/// State of one three-axis inertial sensor (its bias).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InertialSensor {
    /// Current bias per axis [unit].
    pub bias: [f64; 3],
}

impl InertialSensor {
    /// Draw the turn-on bias (2 normal pairs).
    pub fn reset<R: RngCore + ?Sized>(&mut self, p: &InertialNoise, rng: &mut R) {
        let (a, b) = standard_normal_pair(rng);
        let (c, _) = standard_normal_pair(rng);
        self.bias = [a * p.bias_sigma, b * p.bias_sigma, c * p.bias_sigma];
    }

    /// One sample of the true value `x` over interval `dt`: the bias walks, then noise is
    /// added (3 normal pairs, whatever the values).
    pub fn sample<R: RngCore + ?Sized>(
        &mut self,
        p: &InertialNoise,
        x: [f64; 3],
        dt: f64,
        rng: &mut R,
    ) -> [f64; 3] {
        let (n0, n1) = standard_normal_pair(rng);
        let (n2, w0) = standard_normal_pair(rng);
        let (w1, w2) = standard_normal_pair(rng);
        let sw = p.bias_random_walk * dt.sqrt();
        self.bias[0] += sw * w0;
        self.bias[1] += sw * w1;
        self.bias[2] += sw * w2;
        let sd = p.sample_sigma(dt);
        [
            x[0] + self.bias[0] + sd * n0,
            x[1] + self.bias[1] + sd * n1,
            x[2] + self.bias[2] + sd * n2,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The sample σ of a still sensor's noise, the spread of the turn-on bias over seeds and
    /// the growth of the bias variance (σ_w² t) match the parameters.
    #[test]
    fn still_imu_statistics_match_noise_density_bias_and_random_walk() {
        let p = InertialNoise::gyro();
        let dt = 0.005;
        // white noise: bias walk off, 40 000 samples, σ within 3 %
        let q = InertialNoise { bias_random_walk: 0.0, bias_sigma: 0.0, ..p.clone() };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut s = InertialSensor::default();
        let (mut sum, mut sq, n) = (0.0, 0.0, 40_000);
        for _ in 0..n {
            let y = s.sample(&q, [0.1, 0.0, 0.0], dt, &mut rng);
            sum += y[0] - 0.1;
            sq += (y[0] - 0.1) * (y[0] - 0.1);
        }
        let mean = sum / n as f64;
        let sd = (sq / n as f64 - mean * mean).sqrt();
        let want = p.noise_density / dt.sqrt();
        assert!((sd / want - 1.0).abs() < 0.03, "σ {sd} vs {want}");
        assert!(mean.abs() < 4.0 * want / (n as f64).sqrt());
        // turn-on bias over 2000 seeds: σ within 5 %; random walk: var(b(T) − b(0)) = σ_w² T
        let (mut b0, mut db, m, steps) = (0.0, 0.0, 2000, 400);
        for seed in 0..m {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut s = InertialSensor::default();
            s.reset(&p, &mut rng);
            let start = s.bias[1];
            b0 += start * start;
            for _ in 0..steps {
                s.sample(&p, [0.0; 3], dt, &mut rng);
            }
            db += (s.bias[1] - start) * (s.bias[1] - start);
        }
        let bias_sd = (b0 / m as f64).sqrt();
        assert!((bias_sd / p.bias_sigma - 1.0).abs() < 0.05, "bias σ {bias_sd}");
        let walk_var = db / m as f64;
        let want = p.bias_random_walk * p.bias_random_walk * dt * steps as f64;
        assert!((walk_var / want - 1.0).abs() < 0.1, "walk variance {walk_var} vs {want}");
    }
}
