//! `Cruise`: free flight, hold altitude and airspeed in light turbulence.
//!
//! Episodes start from the trimmed periodic orbit at 5 m/s (`crate::analysis::trim`), perturbed: the
//! target altitude differs from the start by up to ±`initial_altitude_error` m, and the
//! attitude, speed and rates get small random offsets. MAV-scale light Dryden turbulence is on
//! by default. With no elevator the airspeed is set by the trim (tail incidence); the throttle
//! mainly sets the climb rate, the gearbox offset keeps the wings level.
//!
//! Observation (21 entries): the common flight block [`super::FLIGHT_OBS`] plus the cycle-mean
//! airspeed error. Reward (sum in [0, 1]): `0.4 · closeness(Δh, 0.5 m) + 0.3 · closeness(ΔV̄,
//! 0.5 m/s) + 0.2 · closeness(φ̄, 0.15 rad) + 0.1 · smoothness`. Termination: ground, |Δh| >
//! 10 m, |roll| > 80°, |pitch| > 60°, airspeed outside 1.5–15 m/s, or divergence. Truncation at
//! the time limit (default 20 s). Success: no termination and, over the second half of the
//! episode, RMS altitude error < 0.5 m and RMS cycle-mean airspeed error < 0.5 m/s.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::flight::{check_altitude_band, concat, FlightState, FLIGHT_METRICS};
use super::{
    closeness, smoothness_term, ObsField, Running, Snapshot, TaskStep, FLIGHT_OBS,
    FLIGHT_OBS_SENSED, POWER_OBS,
};
use crate::error::{check, ConfigError};

/// Settings of the cruise task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CruiseConfig {
    /// Largest initial |altitude − target| [m].
    pub initial_altitude_error: f64,
    /// Success: RMS altitude error over the second half [m].
    pub success_altitude_rms: f64,
    /// Success: RMS cycle-mean airspeed error over the second half [m/s].
    pub success_airspeed_rms: f64,
    /// Termination band on |altitude error| [m].
    pub altitude_band: f64,
    /// Action-rate term: 0 = the v0 quadratic smoothness `1 − |Δa|²/8`; > 0 = the v1
    /// `closeness(mean |Δa|, scale)` (½ at a mean action change of `scale` per step).
    pub action_rate_scale: f64,
}

impl Default for CruiseConfig {
    fn default() -> Self {
        Self {
            initial_altitude_error: 1.0,
            success_altitude_rms: 0.5,
            success_airspeed_rms: 0.5,
            altitude_band: 10.0,
            action_rate_scale: 0.0,
        }
    }
}

impl CruiseConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("cruise.initial_altitude_error", self.initial_altitude_error, 0.0, 5.0)?;
        check("cruise.success_altitude_rms", self.success_altitude_rms, 0.01, 10.0)?;
        check("cruise.success_airspeed_rms", self.success_airspeed_rms, 0.01, 10.0)?;
        check_altitude_band("cruise.altitude_band", self.altitude_band)?;
        check("cruise.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        Ok(())
    }
}

/// Observation layout: the flight block and the cycle-mean airspeed error.
pub const OBS: [ObsField; 21] = concat(FLIGHT_OBS, TAIL);

/// The cruise task's own entry (after the flight block).
pub const TAIL: [ObsField; 1] = [ObsField {
    name: "mean_airspeed_error",
    unit: "m/s",
    low: -20.0,
    high: 20.0,
    sigma: 0.1,
    description: "airspeed error averaged over ~one flap period",
}];

/// Observation layout of `observation = "sensors"` (v1): the sensed flight block, the
/// averaged pitot airspeed error, then the power monitor.
pub const OBS_SENSED: [ObsField; 23] =
    concat(concat::<ObsField, 20, 1, 21>(FLIGHT_OBS_SENSED, TAIL), POWER_OBS);

/// Reward term names.
pub const TERMS: [&str; 4] = ["altitude", "airspeed", "attitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 10] = concat(
    ["rmse_altitude_m", "rmse_airspeed_m_s", "max_altitude_error_m", "final_altitude_error_m"],
    FLIGHT_METRICS,
);

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct CruiseTask {
    cfg: CruiseConfig,
    /// Targets and the shared free-flight statistics.
    pub flight: FlightState,
    speed: Running,
    alt_tail: Running,
    speed_tail: Running,
}

impl CruiseTask {
    /// New task.
    pub fn new(cfg: CruiseConfig, trim_airspeed: f64, episode_s: f64) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, cfg.altitude_band),
            cfg,
            speed: Running::default(),
            alt_tail: Running::default(),
            speed_tail: Running::default(),
        }
    }

    /// Draw the target altitude relative to the start altitude (1 draw).
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start_altitude: f64) {
        let u: f64 = rng.gen_range(-1.0..1.0);
        *self = Self::new(self.cfg.clone(), self.flight.trim_airspeed, self.flight.episode_s);
        self.flight.target_altitude = start_altitude + u * self.cfg.initial_altitude_error;
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        self.flight.observe(s, prev, out);
        out[20] = s.mean.airspeed - self.flight.trim_airspeed;
    }

    /// Reward terms and termination.
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terms: &mut [f64],
    ) -> TaskStep {
        let (dh, step) = self.flight.step(s, action, prev);
        let dv = s.mean.airspeed - self.flight.trim_airspeed;
        terms[0] = 0.4 * closeness(dh, 0.5);
        terms[1] = 0.3 * closeness(dv, 0.5);
        terms[2] = 0.2 * closeness(s.mean.roll, 0.15);
        terms[3] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        self.speed.push(dv);
        if s.time >= 0.5 * self.flight.episode_s {
            self.alt_tail.push(dh);
            self.speed_tail.push(dv);
        }
        step
    }

    /// Success and metrics at the episode end (`diverged` counts as a crash).
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let alt = self.flight.altitude();
        let own = [alt.rms(), self.speed.rms(), alt.max_abs(), self.flight.altitude_error(s)];
        self.flight.finish(s, diverged, own, metrics)
            && self.alt_tail.rms() < self.cfg.success_altitude_rms
            && self.speed_tail.rms() < self.cfg.success_airspeed_rms
    }
}
