//! Crank encoder (flap phase and frequency) and the power monitor (motor current, battery
//! voltage).
//!
//! * Encoder: a 12-bit absolute magnetic encoder on the crank (AS5600 class, 4096 counts per
//!   turn [L]): the angle is quantised to 2π/4096; the frequency is the quantised angle
//!   advanced over the control step divided by 2π·T. No noise beyond the quantisation.
//! * Power monitor: a shunt amplifier and ADC (INA219 class [L]): current σ = 1 mA, voltage
//!   σ = 4 mV per sample, white.

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Encoder parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderParams {
    /// Counts per crank turn (0 = no quantisation).
    pub counts_per_turn: u32,
}

impl Default for EncoderParams {
    fn default() -> Self {
        Self { counts_per_turn: 4096 }
    }
}

impl EncoderParams {
    /// The angle `q` [rad] quantised to the encoder's counts.
    pub fn quantise(&self, q: f64) -> f64 {
        if self.counts_per_turn == 0 {
            return q;
        }
        let step = std::f64::consts::TAU / self.counts_per_turn as f64;
        (q / step).floor() * step
    }
}

/// Power-monitor parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PowerParams {
    /// Current noise σ [A].
    pub current_noise_a: f64,
    /// Voltage noise σ [V].
    pub voltage_noise_v: f64,
}

impl Default for PowerParams {
    fn default() -> Self {
        Self { current_noise_a: 0.001, voltage_noise_v: 0.004 }
    }
}

impl PowerParams {
    /// Check the values.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("onboard.power.current_noise_a", self.current_noise_a, 0.0, 1.0)?;
        check("onboard.power.voltage_noise_v", self.voltage_noise_v, 0.0, 1.0)?;
        Ok(())
    }

    /// Measured (current [A], voltage [V]) (1 normal pair).
    pub fn sample<R: RngCore + ?Sized>(
        &self,
        current: f64,
        voltage: f64,
        rng: &mut R,
    ) -> (f64, f64) {
        let (a, b) = standard_normal_pair(rng);
        (current + self.current_noise_a * a, voltage + self.voltage_noise_v * b)
    }
}
