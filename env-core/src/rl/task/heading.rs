//! `Heading`: free flight, turn to a random target heading (uniform in ±180°) and hold it
//! without losing altitude.
//!
//! Episodes start from the perturbed trimmed orbit at 5 m/s, no wind by default. The gearbox
//! offset yaws the vehicle and the 15° wing-root dihedral banks it into the turn (c > 0 turns
//! left, about 50°/s at 2.5 mm); the throttle holds altitude.
//!
//! Observation (23 entries): the flight block [`super::FLIGHT_OBS`] plus the heading error
//! ψ* − ψ [rad] wrapped to (−π, π] and its sine and cosine. Reward (sum in [0, 1]):
//! `0.5 · closeness(Δψ, 0.15 rad) + 0.25 · closeness(Δh, 0.5 m) + 0.15 · closeness(excess
//! bank, 0.3 rad) + 0.1 · smoothness`, with excess bank = max(0, |φ̄| − 35°). Termination as
//! in cruise. Truncation at the time limit (default 20 s). Success: no termination, final
//! |Δψ| < 10° (mean over the last second) and final |Δh| < 2 m.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::flight::{check_altitude_band, concat, FlightState, FLIGHT_METRICS};
use super::{
    closeness, smoothness_term, wrap_angle, Mean, ObsField, Snapshot, TaskStep, FLIGHT_OBS,
    FLIGHT_OBS_SENSED, POWER_OBS,
};
use crate::error::{check, ConfigError};

/// Settings of the heading task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingConfig {
    /// Targets are drawn uniformly in ± this many degrees from the initial heading.
    pub target_range_deg: f64,
    /// Success tolerance on the final heading error [deg].
    pub success_tolerance_deg: f64,
    /// Success tolerance on the final altitude error [m].
    pub success_altitude_m: f64,
    /// Settling band for the settling-time metric [deg].
    pub settle_band_deg: f64,
    /// Termination band on |altitude error| [m].
    pub altitude_band: f64,
    /// Action-rate term: 0 = the v0 quadratic smoothness `1 − |Δa|²/8`; > 0 = the v1
    /// `closeness(mean |Δa|, scale)` (½ at a mean action change of `scale` per step).
    pub action_rate_scale: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            target_range_deg: 180.0,
            success_tolerance_deg: 10.0,
            success_altitude_m: 2.0,
            settle_band_deg: 5.0,
            altitude_band: 10.0,
            action_rate_scale: 0.0,
        }
    }
}

impl HeadingConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("heading.target_range_deg", self.target_range_deg, 0.0, 180.0)?;
        check("heading.success_tolerance_deg", self.success_tolerance_deg, 0.1, 180.0)?;
        check("heading.success_altitude_m", self.success_altitude_m, 0.01, 100.0)?;
        check("heading.settle_band_deg", self.settle_band_deg, 0.1, 90.0)?;
        check_altitude_band("heading.altitude_band", self.altitude_band)?;
        check("heading.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        Ok(())
    }
}

/// The heading task's own entries (after the flight block).
pub const TAIL: [ObsField; 3] = [
    ObsField {
        name: "heading_error",
        unit: "rad",
        low: -std::f32::consts::PI,
        high: std::f32::consts::PI,
        sigma: 0.01,
        description: "target heading minus heading, wrapped to (-pi, pi]; > 0: turn left",
    },
    ObsField {
        name: "heading_error_sin",
        unit: "-",
        low: -1.0,
        high: 1.0,
        sigma: 0.0,
        description: "sin of the heading error",
    },
    ObsField {
        name: "heading_error_cos",
        unit: "-",
        low: -1.0,
        high: 1.0,
        sigma: 0.0,
        description: "cos of the heading error",
    },
];

/// Observation layout of `observation = "state"` (v0).
pub const OBS: [ObsField; 23] = concat(FLIGHT_OBS, TAIL);

/// Observation layout of `observation = "sensors"` (v1): the sensed flight block, the heading
/// error from the estimated (magnetometer) heading, then the power monitor.
pub const OBS_SENSED: [ObsField; 25] =
    concat(concat::<ObsField, 20, 3, 23>(FLIGHT_OBS_SENSED, TAIL), POWER_OBS);

/// Reward term names.
pub const TERMS: [&str; 4] = ["heading", "altitude", "attitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 13] = concat(
    [
        "final_heading_error_deg",
        "settling_time_s",
        "rise_time_s",
        "overshoot_deg",
        "max_altitude_loss_m",
        "rmse_altitude_m",
        "max_bank_deg",
    ],
    FLIGHT_METRICS,
);

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingTask {
    cfg: HeadingConfig,
    /// Target heading [rad] (set by [`Self::reset`] or [`Self::set_target`]).
    pub target_heading: f64,
    /// Target altitude and the shared free-flight statistics.
    pub flight: FlightState,
    initial_error: f64,
    /// Wrapped heading error of the previous step (starts at the initial error).
    error_prev: f64,
    /// Whole turns added to the wrapped error to unwrap it along the path flown.
    turns: f64,
    /// Once the unwrapped error first reaches the target (a multiple of 2π): that multiple and
    /// the direction (±1) the error was moving in.
    reached: Option<(f64, f64)>,
    max_loss: f64,
    max_bank: f64,
    overshoot: f64,
    /// First step inside the band [s] (NaN until then).
    rise_time: f64,
    /// First step of the stretch inside the band that lasts to the episode end [s] (NaN while
    /// outside): so settling time ≥ rise time.
    settle_time: f64,
    tail: Mean,
}

impl HeadingTask {
    /// New task.
    pub fn new(cfg: HeadingConfig, trim_airspeed: f64, episode_s: f64) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, cfg.altitude_band),
            cfg,
            target_heading: 0.0,
            initial_error: 0.0,
            error_prev: 0.0,
            turns: 0.0,
            reached: None,
            max_loss: 0.0,
            max_bank: 0.0,
            overshoot: 0.0,
            rise_time: f64::NAN,
            settle_time: f64::NAN,
            tail: Mean::default(),
        }
    }

    /// Draw the target heading relative to the start heading (1 draw).
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start_heading: f64, start_altitude: f64) {
        let u: f64 = rng.gen_range(-1.0..1.0);
        *self = Self::new(self.cfg.clone(), self.flight.trim_airspeed, self.flight.episode_s);
        self.flight.target_altitude = start_altitude;
        self.set_target(start_heading, u * self.cfg.target_range_deg.to_radians());
    }

    /// Set the target heading to `relative` [rad] from the start heading (after [`Self::reset`],
    /// before the first step).
    pub fn set_target(&mut self, start_heading: f64, relative: f64) {
        self.target_heading = wrap_angle(start_heading + relative);
        self.initial_error = wrap_angle(self.target_heading - start_heading);
        self.error_prev = self.initial_error;
    }

    /// Heading error ψ* − ψ wrapped to (−π, π].
    pub fn heading_error(&self, s: &Snapshot) -> f64 {
        wrap_angle(self.target_heading - s.heading)
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        self.flight.observe(s, prev, out);
        super::heading_error_obs(self.heading_error(s), out);
    }

    /// Reward terms and termination.
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terms: &mut [f64],
    ) -> TaskStep {
        let e = self.heading_error(s);
        let (dh, step) = self.flight.step(s, action, prev);
        let excess_bank = (s.mean.roll.abs() - 35f64.to_radians()).max(0.0);
        terms[0] = 0.5 * closeness(e, 0.15);
        terms[1] = 0.25 * closeness(dh, 0.5);
        terms[2] = 0.15 * closeness(excess_bank, 0.3);
        terms[3] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        self.max_loss = self.max_loss.max(-dh);
        self.max_bank = self.max_bank.max(s.roll.abs());
        self.track_overshoot(e);
        let band = self.cfg.settle_band_deg.to_radians();
        if self.rise_time.is_nan() && e.abs() < band {
            self.rise_time = s.time;
        }
        if e.abs() >= band {
            self.settle_time = f64::NAN;
        } else if self.settle_time.is_nan() {
            self.settle_time = s.time;
        }
        if s.time > self.flight.episode_s - 1.0 - 1e-9 {
            self.tail.push(e.abs());
        }
        step
    }

    /// Overshoot: how far the heading error goes beyond zero on the far side of the initial
    /// error, along the path actually flown. The wrapped error is unwrapped step to step (a
    /// turn the long way round from near ±180° runs on past ±π instead of jumping to ∓π); the
    /// target is reached where the unwrapped error first meets a multiple of 2π, and the
    /// overshoot is the largest excursion past that multiple in the direction of the crossing.
    fn track_overshoot(&mut self, e: f64) {
        let tau = std::f64::consts::TAU;
        let d = e - self.error_prev;
        let prev = self.error_prev + self.turns * tau;
        if d > std::f64::consts::PI {
            self.turns -= 1.0;
        } else if d <= -std::f64::consts::PI {
            self.turns += 1.0;
        }
        self.error_prev = e;
        let path = e + self.turns * tau;
        if self.reached.is_none() {
            // at most one multiple of 2π lies between two steps (|Δ| ≤ π)
            let m = (prev.max(path) / tau).floor() * tau;
            let dir = (path - prev).signum();
            if (path - m) * dir >= 0.0 && (prev - m) * dir < 0.0 {
                self.reached = Some((m, dir));
            }
        }
        if let Some((m, dir)) = self.reached {
            self.overshoot = self.overshoot.max((path - m) * dir);
        }
    }

    /// Success and metrics at the episode end.
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let e = self.heading_error(s);
        let tail = self.tail.mean_or(e.abs());
        let own = [
            e.to_degrees(),
            // never settled / never inside: the episode's length
            if self.settle_time.is_nan() { s.time } else { self.settle_time },
            if self.rise_time.is_nan() { s.time } else { self.rise_time },
            self.overshoot.to_degrees(),
            self.max_loss,
            self.flight.altitude().rms(),
            self.max_bank.to_degrees(),
        ];
        self.flight.finish(s, diverged, own, metrics)
            && tail.to_degrees() < self.cfg.success_tolerance_deg
            && self.flight.altitude_error(s).abs() < self.cfg.success_altitude_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Overshoot [deg] of an episode starting at heading 0 with the target `initial_deg` away,
    /// flying through the headings `path_deg` (unwrapped; the task sees them wrapped).
    fn overshoot_deg(initial_deg: f64, path_deg: impl IntoIterator<Item = f64>) -> f64 {
        metrics(initial_deg, path_deg)[3]
    }

    /// The metrics of such an episode (steps of 20 ms from t = 0.02 s).
    fn metrics(initial_deg: f64, path_deg: impl IntoIterator<Item = f64>) -> [f64; METRICS.len()] {
        let mut t = HeadingTask::new(HeadingConfig::default(), 5.0, 20.0);
        t.reset(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), 0.0, 10.0);
        t.set_target(0.0, initial_deg.to_radians());
        let mut s = Snapshot { position_w: [0.0, 0.0, 10.0], airspeed: 5.0, ..Default::default() };
        for (i, psi) in path_deg.into_iter().enumerate() {
            s.time = 0.02 * (i + 1) as f64;
            s.heading = wrap_angle(psi.to_radians());
            t.step(&s, [0.0; 2], [0.0; 2], &mut [0.0; 4]);
        }
        let mut m = [0.0; METRICS.len()];
        t.finish(&s, false, &mut m);
        m
    }

    #[test]
    fn settling_time_is_the_start_of_the_last_stretch_inside_the_band() {
        let band = HeadingConfig::default().settle_band_deg;
        let (inside, outside) = (0.5 * band, 2.0 * band);
        // error 90° → inside at step 3 (t = 0.06 s) → out at step 5 → back in at step 7
        let path = [0.0, 45.0, 90.0 - inside, 90.0, 90.0 + outside, 90.0, 90.0, 90.0];
        let m = metrics(90.0, path);
        assert!((m[2] - 0.06).abs() < 1e-12, "rise {}", m[2]);
        assert!((m[1] - 0.12).abs() < 1e-12, "settling {}", m[1]);
        // never left the band after entering it: settling = rise
        let m = metrics(90.0, [0.0, 45.0, 90.0, 90.0]);
        assert_eq!(m[1], m[2]);
        // outside at the end: not settled, the episode's length
        let m = metrics(90.0, [0.0, 90.0, 90.0 + outside]);
        assert!((m[1] - 0.06).abs() < 1e-12 && (m[2] - 0.04).abs() < 1e-12, "{m:?}");
    }

    /// Headings from `from` to `to` [deg] in steps of 1°, both ends included.
    fn sweep(from: f64, to: f64) -> Vec<f64> {
        let n = (to - from).abs().round() as usize;
        (0..=n).map(|k| from + (to - from) * k as f64 / n as f64).collect()
    }

    #[test]
    fn overshoot_follows_the_path_flown() {
        for sign in [1.0, -1.0] {
            // ψ* = ±179°: the long way round (the error runs 179° → 360°) straight onto the
            // target is no overshoot (the wrapped error jumping to ∓180° is not one)
            let long_way = sweep(0.0, -sign * 181.0);
            assert!(overshoot_deg(sign * 179.0, long_way) < 1e-9);
            // ... 10° past the target and back is 10°
            let mut past = sweep(0.0, -sign * 191.0);
            past.extend(sweep(-sign * 191.0, -sign * 181.0));
            assert!((overshoot_deg(sign * 179.0, past) - 10.0).abs() < 1e-9);
            // the short way, across ψ = ±180°, 10° past the target
            let mut short = sweep(0.0, sign * 189.0);
            short.extend(sweep(sign * 189.0, sign * 179.0));
            assert!((overshoot_deg(sign * 179.0, short) - 10.0).abs() < 1e-9);
            // an ordinary 90° turn: 10° past, and no overshoot when stopping short
            let mut ordinary = sweep(0.0, sign * 100.0);
            ordinary.extend(sweep(sign * 100.0, sign * 90.0));
            assert!((overshoot_deg(sign * 90.0, ordinary) - 10.0).abs() < 1e-9);
            assert_eq!(overshoot_deg(sign * 90.0, sweep(0.0, sign * 85.0)), 0.0);
        }
    }
}
