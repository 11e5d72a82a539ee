//! `Altitude`: free flight, track a random schedule of altitude steps and ramps while holding
//! the start heading.
//!
//! Why it is hard: the vehicle has no elevator. The throttle is the only longitudinal control,
//! and the climb it commands comes through the flapping frequency, the lift and the phugoid:
//! more throttle first raises the speed and the nose, the climb follows (non-minimum-phase
//! in the altitude with respect to the throttle over the first fraction of a second, and
//! lightly damped after it). The gearbox offset holds the heading.
//!
//! Schedule: [`CHANGES`] changes of the target altitude h*, the k-th at
//! `first_change_s + k · change_interval_s + U(0, jitter_s)`; each of size U(`min_step_m`,
//! `max_step_m`) up or down (the sign flipped when the target would leave ± `max_offset_m`
//! of the start), a step with probability `step_probability`, else a ramp at U(`min_ramp_m_s`,
//! `max_ramp_m_s`). 5 draws per change, 20 at reset.
//!
//! Observation: the flight block [`super::FLIGHT_OBS`] with the altitude error taken against
//! h*(t), the heading error to the start heading (as [`super::heading::TAIL`]) and the
//! target's climb rate dh*/dt (known to the vehicle: the schedule is its mission). Reward (sum
//! in [0, 1]): `0.5 · closeness(Δh, 0.5 m) + 0.2 · closeness(Δψ, 0.15 rad) + 0.2 ·
//! closeness(φ̄, 0.15 rad) + 0.1 · smoothness`. Termination: the common free-flight envelope
//! ([`super::flight_envelope_exceeded`]) with an altitude band of 15 m around h*(t).
//! Truncation at the time limit (30 s). Success: no termination and an RMS altitude error over
//! the second half of the episode below `success_altitude_rms` (0.5 m).

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::flight::{check_altitude_band, concat, FlightState, FLIGHT_METRICS};
use super::{
    closeness, heading, smoothness_term, wrap_angle, ObsField, Running, Snapshot, TaskStep,
    FLIGHT_OBS, FLIGHT_OBS_SENSED, POWER_OBS,
};
use crate::error::{check, ConfigError};

/// Number of target changes per episode.
pub const CHANGES: usize = 4;
/// Random draws of a reset.
pub const DRAWS: usize = 5 * CHANGES;

/// Settings of the altitude task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AltitudeConfig {
    /// Smallest size of a change [m].
    pub min_step_m: f64,
    /// Largest size of a change [m].
    pub max_step_m: f64,
    /// The target stays within ± this of the start altitude [m].
    pub max_offset_m: f64,
    /// Probability of a step (else a ramp).
    pub step_probability: f64,
    /// Slowest ramp [m/s].
    pub min_ramp_m_s: f64,
    /// Fastest ramp [m/s].
    pub max_ramp_m_s: f64,
    /// Time of the first change [s] (before its jitter).
    pub first_change_s: f64,
    /// Time between changes [s] (before their jitter).
    pub change_interval_s: f64,
    /// Each change is late by U(0, this) [s].
    pub jitter_s: f64,
    /// Success: RMS altitude error over the second half [m].
    pub success_altitude_rms: f64,
    /// Termination band on |altitude error| [m].
    pub altitude_band: f64,
    /// Action-rate term (as [`super::heading::HeadingConfig::action_rate_scale`]).
    pub action_rate_scale: f64,
}

impl Default for AltitudeConfig {
    fn default() -> Self {
        Self {
            min_step_m: 2.0,
            max_step_m: 8.0,
            max_offset_m: 10.0,
            step_probability: 0.5,
            min_ramp_m_s: 0.5,
            max_ramp_m_s: 1.0,
            first_change_s: 2.0,
            change_interval_s: 3.5,
            jitter_s: 1.0,
            success_altitude_rms: 0.5,
            altitude_band: 15.0,
            action_rate_scale: 0.0,
        }
    }
}

impl AltitudeConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("altitude.min_step_m", self.min_step_m, 0.0, 50.0)?;
        check("altitude.max_step_m", self.max_step_m, self.min_step_m, 50.0)?;
        check("altitude.max_offset_m", self.max_offset_m, self.max_step_m, 100.0)?;
        check("altitude.step_probability", self.step_probability, 0.0, 1.0)?;
        check("altitude.min_ramp_m_s", self.min_ramp_m_s, 0.01, 5.0)?;
        check("altitude.max_ramp_m_s", self.max_ramp_m_s, self.min_ramp_m_s, 5.0)?;
        check("altitude.first_change_s", self.first_change_s, 0.0, 1000.0)?;
        check("altitude.change_interval_s", self.change_interval_s, 0.0, 1000.0)?;
        check("altitude.jitter_s", self.jitter_s, 0.0, 1000.0)?;
        check("altitude.success_altitude_rms", self.success_altitude_rms, 0.01, 100.0)?;
        check_altitude_band("altitude.altitude_band", self.altitude_band)?;
        check("altitude.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        Ok(())
    }
}

/// The target-rate entry (after the heading error).
pub const RATE_OBS: ObsField = ObsField {
    name: "target_climb_rate",
    unit: "m/s",
    low: -20.0,
    high: 20.0,
    sigma: 0.0,
    description: "climb rate of the target altitude schedule dh*/dt, up +",
};

/// The altitude task's own entries (after the flight block).
pub const TAIL: [ObsField; 4] = concat(heading::TAIL, [RATE_OBS]);

/// Observation layout of `observation = "state"`.
pub const OBS: [ObsField; 24] = concat(FLIGHT_OBS, TAIL);

/// Observation layout of `observation = "sensors"` (v1).
pub const OBS_SENSED: [ObsField; 26] =
    concat(concat::<ObsField, 20, 4, 24>(FLIGHT_OBS_SENSED, TAIL), POWER_OBS);

/// Reward term names.
pub const TERMS: [&str; 4] = ["altitude", "heading", "attitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 10] = concat(
    [
        "rmse_altitude_second_half_m",
        "rmse_altitude_m",
        "max_altitude_error_m",
        "max_heading_error_deg",
    ],
    FLIGHT_METRICS,
);

/// One change of the target altitude.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Change {
    /// Start [s].
    pub start_s: f64,
    /// Size [m] (signed).
    pub delta_m: f64,
    /// Ramp rate [m/s] (> 0), or 0 for a step.
    pub rate_m_s: f64,
}

impl Change {
    /// Contribution to h* and dh*/dt at time `t`.
    fn at(&self, t: f64) -> (f64, f64) {
        if t < self.start_s {
            return (0.0, 0.0);
        }
        if self.rate_m_s <= 0.0 {
            return (self.delta_m, 0.0);
        }
        let r = self.rate_m_s * self.delta_m.signum();
        let s = t - self.start_s;
        if s * self.rate_m_s < self.delta_m.abs() {
            (r * s, r)
        } else {
            (self.delta_m, 0.0)
        }
    }
}

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct AltitudeTask {
    cfg: AltitudeConfig,
    /// Heading to hold [rad] (the start heading).
    pub target_heading: f64,
    /// Start altitude [m] (the schedule's base).
    pub base_altitude: f64,
    /// The schedule.
    pub changes: [Change; CHANGES],
    /// Current target altitude and the shared free-flight statistics.
    pub flight: FlightState,
    alt_tail: Running,
    max_heading_error: f64,
}

impl AltitudeTask {
    /// New task.
    pub fn new(cfg: AltitudeConfig, trim_airspeed: f64, episode_s: f64) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, cfg.altitude_band),
            cfg,
            target_heading: 0.0,
            base_altitude: 0.0,
            changes: [Change::default(); CHANGES],
            alt_tail: Running::default(),
            max_heading_error: 0.0,
        }
    }

    /// Draw the schedule ([`DRAWS`] draws).
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start_heading: f64, start_altitude: f64) {
        let mut u = [0.0; DRAWS];
        for v in &mut u {
            *v = rng.gen_range(0.0..1.0);
        }
        *self = Self::new(self.cfg.clone(), self.flight.trim_airspeed, self.flight.episode_s);
        self.target_heading = wrap_angle(start_heading);
        self.base_altitude = start_altitude;
        self.flight.target_altitude = start_altitude;
        let c = &self.cfg;
        let mut offset = 0.0;
        for (k, d) in u.chunks_exact(5).enumerate() {
            let size = c.min_step_m + d[0] * (c.max_step_m - c.min_step_m);
            let mut delta = if d[1] < 0.5 { size } else { -size };
            if (offset + delta).abs() > c.max_offset_m {
                delta = -delta;
            }
            offset += delta;
            let rate = if d[2] < c.step_probability {
                0.0
            } else {
                c.min_ramp_m_s + d[3] * (c.max_ramp_m_s - c.min_ramp_m_s)
            };
            self.changes[k] = Change {
                start_s: c.first_change_s + k as f64 * c.change_interval_s + d[4] * c.jitter_s,
                delta_m: delta,
                rate_m_s: rate,
            };
        }
    }

    /// Target altitude [m] and its rate [m/s] at time `t`.
    pub fn target(&self, t: f64) -> (f64, f64) {
        let (mut h, mut r) = (self.base_altitude, 0.0);
        for c in &self.changes {
            let (dh, dr) = c.at(t);
            h += dh;
            r += dr;
        }
        (h, r)
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        let (h, rate) = self.target(s.time);
        super::flight_obs(s, h, self.flight.trim_airspeed, prev, out);
        super::heading_error_obs(wrap_angle(self.target_heading - s.heading), out);
        out[23] = rate;
    }

    /// Reward terms and termination.
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terms: &mut [f64],
    ) -> TaskStep {
        self.flight.target_altitude = self.target(s.time).0;
        let (dh, step) = self.flight.step(s, action, prev);
        let e = wrap_angle(self.target_heading - s.heading);
        terms[0] = 0.5 * closeness(dh, 0.5);
        terms[1] = 0.2 * closeness(e, 0.15);
        terms[2] = 0.2 * closeness(s.mean.roll, 0.15);
        terms[3] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        self.max_heading_error = self.max_heading_error.max(e.abs());
        if s.time >= 0.5 * self.flight.episode_s {
            self.alt_tail.push(dh);
        }
        step
    }

    /// Success and metrics at the episode end.
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let alt = self.flight.altitude();
        let own =
            [self.alt_tail.rms(), alt.rms(), alt.max_abs(), self.max_heading_error.to_degrees()];
        self.flight.finish(s, diverged, own, metrics)
            && self.alt_tail.rms() < self.cfg.success_altitude_rms
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn schedule_is_inside_its_ranges_and_steps_and_ramps_reach_their_size() {
        let cfg = AltitudeConfig::default();
        let (mut steps, mut ramps) = (0, 0);
        for seed in 0..200 {
            let mut t = AltitudeTask::new(cfg.clone(), 5.0, 30.0);
            t.reset(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), 0.3, 20.0);
            let mut total = 0.0;
            for (k, c) in t.changes.iter().enumerate() {
                assert!((cfg.min_step_m..=cfg.max_step_m).contains(&c.delta_m.abs()), "{c:?}");
                let t0 = cfg.first_change_s + k as f64 * cfg.change_interval_s;
                assert!((t0..=t0 + cfg.jitter_s).contains(&c.start_s));
                total += c.delta_m;
                assert!(total.abs() <= cfg.max_offset_m + 1e-12);
                if c.rate_m_s == 0.0 {
                    steps += 1;
                    // a step: the full size just after its start, nothing before
                    assert_eq!(c.at(c.start_s - 1e-9), (0.0, 0.0));
                    assert_eq!(c.at(c.start_s), (c.delta_m, 0.0));
                } else {
                    ramps += 1;
                    assert!((cfg.min_ramp_m_s..=cfg.max_ramp_m_s).contains(&c.rate_m_s));
                    // a ramp: the rate times the time, then held at its size
                    let half = 0.5 * c.delta_m.abs() / c.rate_m_s;
                    let (h, r) = c.at(c.start_s + half);
                    assert!(
                        (h - 0.5 * c.delta_m).abs() < 1e-9 && (r.abs() - c.rate_m_s).abs() < 1e-12
                    );
                    assert_eq!(c.at(c.start_s + 3.0 * half), (c.delta_m, 0.0));
                }
            }
            let (h, _) = t.target(1e6);
            assert!((h - 20.0 - total).abs() < 1e-9);
        }
        assert!(steps > 300 && ramps > 300, "{steps} steps, {ramps} ramps");
    }
}
