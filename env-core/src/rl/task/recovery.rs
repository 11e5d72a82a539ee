//! `Recovery`: free flight from a random upset back to trimmed, wings-level flight.
//!
//! Why it is hard: the vehicle has no elevator and no ailerons. The gearbox offset rolls and
//! yaws it through the asymmetric stroke and the wing-root dihedral; pitch comes back only
//! through the tail's static stability and the throttle; at 2 m/s the wings are far past the
//! trim angle of attack, at 9 m/s the flapping lift is large; the estimator (Mahony) is fed by
//! an accelerometer that sees the upset's accelerations.
//!
//! Upset (drawn at reset, 6 draws after the common initial perturbation): bank U(±`max_bank_deg`)
//! (120°), pitch U(±`max_pitch_deg`) (60°) about the trim pitch, body rates p, q, r each
//! U(±`max_rate_rad_s`) (3 rad/s) added to the trim's, airspeed U(`min_airspeed_m_s`,
//! `max_airspeed_m_s`) (2–9 m/s) along the trim's body-axis velocity direction (still air).
//! The episode starts [`RECOVERY_START_ALTITUDE_M`] above the ground.
//!
//! Recovered: |φ̄| < `bank_tolerance_deg` (10°), |θ̄ − θ_trim| < `pitch_tolerance_deg` (10°) and
//! each of |p̄|, |q̄|, |r̄| < `rate_tolerance_rad_s` (0.5 rad/s), with the bars the cycle means
//! (first-order filter, τ = 0.2 s: the flap-rate ripple of the body rates is larger than the
//! tolerance). Success: a recovered stretch of `hold_s` (1 s) that starts within `window_s`
//! (5 s) of the upset, no termination. The altitude lost (start altitude minus the lowest
//! altitude) is a metric.
//!
//! Observation: the flight block [`super::FLIGHT_OBS`] (altitude error to the start altitude)
//! plus the pitch error θ − θ_trim. Reward (sum in [0, 1]): `0.3 · closeness(φ̄, 0.2 rad) +
//! 0.25 · closeness(θ̄ − θ_trim, 0.2 rad) + 0.2 · closeness(max |ω̄|, 0.5 rad/s) + 0.15 ·
//! closeness(altitude lost, 1 m) + 0.1 · smoothness`. Termination: ground contact (z < 0.2 m),
//! airspeed above 20 m/s, or divergence (the attitude envelope of the other tasks would end
//! every episode at its start). Truncation at the time limit (6 s: the window plus the hold).

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::flight::{concat, FlightState, FLIGHT_METRICS};
use super::{
    closeness, smoothness_term, ObsField, Snapshot, TaskStep, FLIGHT_OBS, FLIGHT_OBS_SENSED,
    POWER_OBS,
};
use crate::error::{check, ConfigError};
use crate::model::body::{attitude_from_euler, BodyState};
use crate::model::vehicle::NX;

/// Start altitude of the recovery task [m] (room for the dive of a 60° nose-down upset).
pub const RECOVERY_START_ALTITUDE_M: f64 = 40.0;
/// Random draws of the upset.
pub const DRAWS: usize = 6;
/// Time constant of the cycle-mean body rates [s] (as the env's cycle means).
const RATE_TAU: f64 = 0.2;

/// Settings of the recovery task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryConfig {
    /// Largest initial |bank| [deg].
    pub max_bank_deg: f64,
    /// Largest initial |pitch − trim pitch| [deg].
    pub max_pitch_deg: f64,
    /// Largest initial |p|, |q|, |r| added to the trim's [rad/s].
    pub max_rate_rad_s: f64,
    /// Lowest initial airspeed [m/s].
    pub min_airspeed_m_s: f64,
    /// Highest initial airspeed [m/s].
    pub max_airspeed_m_s: f64,
    /// Recovered: |bank| below [deg].
    pub bank_tolerance_deg: f64,
    /// Recovered: |pitch − trim pitch| below [deg].
    pub pitch_tolerance_deg: f64,
    /// Recovered: each |body rate| below [rad/s].
    pub rate_tolerance_rad_s: f64,
    /// The recovered stretch must start within this time [s].
    pub window_s: f64,
    /// ... and last this long [s].
    pub hold_s: f64,
    /// Action-rate term (as [`super::heading::HeadingConfig::action_rate_scale`]).
    pub action_rate_scale: f64,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        Self {
            max_bank_deg: 120.0,
            max_pitch_deg: 60.0,
            max_rate_rad_s: 3.0,
            min_airspeed_m_s: 2.0,
            max_airspeed_m_s: 9.0,
            bank_tolerance_deg: 10.0,
            pitch_tolerance_deg: 10.0,
            rate_tolerance_rad_s: 0.5,
            window_s: 5.0,
            hold_s: 1.0,
            action_rate_scale: 0.0,
        }
    }
}

impl RecoveryConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("recovery.max_bank_deg", self.max_bank_deg, 0.0, 180.0)?;
        check("recovery.max_pitch_deg", self.max_pitch_deg, 0.0, 85.0)?;
        check("recovery.max_rate_rad_s", self.max_rate_rad_s, 0.0, 20.0)?;
        check("recovery.min_airspeed_m_s", self.min_airspeed_m_s, 0.5, 15.0)?;
        check("recovery.max_airspeed_m_s", self.max_airspeed_m_s, self.min_airspeed_m_s, 15.0)?;
        check("recovery.bank_tolerance_deg", self.bank_tolerance_deg, 0.1, 90.0)?;
        check("recovery.pitch_tolerance_deg", self.pitch_tolerance_deg, 0.1, 90.0)?;
        check("recovery.rate_tolerance_rad_s", self.rate_tolerance_rad_s, 0.01, 20.0)?;
        check("recovery.window_s", self.window_s, 0.0, 1000.0)?;
        check("recovery.hold_s", self.hold_s, 0.0, 1000.0)?;
        check("recovery.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        Ok(())
    }
}

/// The recovery task's own entry (after the flight block).
pub const TAIL: [ObsField; 1] = [ObsField {
    name: "pitch_error",
    unit: "rad",
    low: -std::f32::consts::PI,
    high: std::f32::consts::PI,
    sigma: 0.01,
    description: "pitch minus the trim pitch, > 0 nose above the trim attitude",
}];

/// Observation layout of `observation = "state"`.
pub const OBS: [ObsField; 21] = concat(FLIGHT_OBS, TAIL);
/// Observation layout of `observation = "sensors"` (v1).
pub const OBS_SENSED: [ObsField; 23] =
    concat(concat::<ObsField, 20, 1, 21>(FLIGHT_OBS_SENSED, TAIL), POWER_OBS);

/// Reward term names.
pub const TERMS: [&str; 5] = ["bank", "pitch", "rates", "altitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 12] = concat(
    [
        "recovery_time_s",
        "altitude_loss_m",
        "final_bank_error_deg",
        "final_pitch_error_deg",
        "initial_bank_deg",
        "initial_airspeed_m_s",
    ],
    FLIGHT_METRICS,
);

/// The upset drawn at reset.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Upset {
    /// Bank [rad].
    pub bank: f64,
    /// Pitch relative to the trim pitch [rad].
    pub pitch: f64,
    /// Body rates added to the trim's [rad/s].
    pub rates: [f64; 3],
    /// Airspeed [m/s].
    pub airspeed: f64,
}

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryTask {
    cfg: RecoveryConfig,
    /// Trim pitch [rad] (the target pitch).
    pub trim_pitch: f64,
    /// This episode's upset.
    pub upset: Upset,
    /// Start altitude and the shared free-flight statistics.
    pub flight: FlightState,
    rates: [f64; 3],
    primed: bool,
    /// Start of the current recovered stretch [s] (NaN outside one).
    since: f64,
    /// Start of the first recovered stretch that lasted `hold_s` [s] (NaN: none yet).
    recovered_at: f64,
    lowest: f64,
}

impl RecoveryTask {
    /// New task (`trim_pitch`: the trim's cycle-mean pitch [rad]).
    pub fn new(cfg: RecoveryConfig, trim_airspeed: f64, trim_pitch: f64, episode_s: f64) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, 100.0),
            cfg,
            trim_pitch,
            upset: Upset::default(),
            rates: [0.0; 3],
            primed: false,
            since: f64::NAN,
            recovered_at: f64::NAN,
            lowest: f64::INFINITY,
        }
    }

    /// Draw the upset ([`DRAWS`] draws).
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start_altitude: f64) {
        let mut u = [0.0; DRAWS];
        for v in &mut u {
            *v = rng.gen_range(-1.0..1.0);
        }
        *self = Self::new(
            self.cfg.clone(),
            self.flight.trim_airspeed,
            self.trim_pitch,
            self.flight.episode_s,
        );
        self.flight.target_altitude = start_altitude;
        self.lowest = start_altitude;
        let c = &self.cfg;
        let r = c.max_rate_rad_s;
        self.upset = Upset {
            bank: u[0] * c.max_bank_deg.to_radians(),
            pitch: u[1] * c.max_pitch_deg.to_radians(),
            rates: [u[2] * r, u[3] * r, u[4] * r],
            airspeed: c.min_airspeed_m_s
                + 0.5 * (u[5] + 1.0) * (c.max_airspeed_m_s - c.min_airspeed_m_s),
        };
    }

    /// Put the upset on a (trimmed, perturbed) state at heading `heading` [rad]: attitude
    /// (bank, trim pitch + pitch, heading), the body rates added, the body-axis velocity
    /// scaled to the upset airspeed (still air at reset).
    pub fn apply(&self, x: &mut [f64; NX], heading: f64) {
        let mut a = [0.0; 13];
        a.copy_from_slice(&x[..13]);
        let b = BodyState::from_array(&a);
        let v_b = b.vel_b();
        let n = v_b.norm();
        let v_b = if n > 0.0 { v_b * (self.upset.airspeed / n) } else { v_b };
        let att = attitude_from_euler(self.upset.bank, self.trim_pitch + self.upset.pitch, heading);
        let u = self.upset.rates;
        let nb = BodyState {
            pos_w: b.pos_w,
            vel_w: att * v_b,
            att,
            omega_b: b.omega_b + Vector3::new(u[0], u[1], u[2]),
        };
        x[..13].copy_from_slice(&nb.to_array());
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        self.flight.observe(s, prev, out);
        out[20] = s.pitch - self.trim_pitch;
    }

    /// Whether the (cycle-mean) state is recovered.
    fn recovered(&self, s: &Snapshot) -> bool {
        let c = &self.cfg;
        s.mean.roll.abs() < c.bank_tolerance_deg.to_radians()
            && (s.mean.pitch - self.trim_pitch).abs() < c.pitch_tolerance_deg.to_radians()
            && self.rates.iter().all(|w| w.abs() < c.rate_tolerance_rad_s)
    }

    /// Reward terms and termination (`control_dt` [s]: the step, for the rate filter).
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        control_dt: f64,
        terms: &mut [f64],
    ) -> TaskStep {
        if self.primed {
            let f = -crate::math::portable::exp_m1(-control_dt / RATE_TAU);
            for (m, w) in self.rates.iter_mut().zip(s.rates_b) {
                *m += f * (w - *m);
            }
        } else {
            self.rates = s.rates_b;
            self.primed = true;
        }
        let terminated = s.position_w[2] < 0.2 || s.airspeed > 20.0;
        let (_, step) = self.flight.record(s, action, prev, terminated);
        self.lowest = self.lowest.min(s.position_w[2]);
        let loss = (self.flight.target_altitude - s.position_w[2]).max(0.0);
        let rate = self.rates.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        terms[0] = 0.3 * closeness(s.mean.roll, 0.2);
        terms[1] = 0.25 * closeness(s.mean.pitch - self.trim_pitch, 0.2);
        terms[2] = 0.2 * closeness(rate, 0.5);
        terms[3] = 0.15 * closeness(loss, 1.0);
        terms[4] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        if self.recovered(s) {
            if self.since.is_nan() {
                self.since = s.time;
            }
            let held = s.time - self.since >= self.cfg.hold_s - 1e-9;
            if held && self.recovered_at.is_nan() && self.since <= self.cfg.window_s + 1e-9 {
                self.recovered_at = self.since;
            }
        } else {
            self.since = f64::NAN;
        }
        step
    }

    /// Start of the first recovered stretch that was held long enough [s], if any.
    pub fn recovery_time(&self) -> Option<f64> {
        (!self.recovered_at.is_nan()).then_some(self.recovered_at)
    }

    /// Success and metrics at the episode end.
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let own = [
            self.recovery_time().unwrap_or(s.time),
            (self.flight.target_altitude - self.lowest).max(0.0),
            s.mean.roll.to_degrees(),
            (s.mean.pitch - self.trim_pitch).to_degrees(),
            self.upset.bank.to_degrees(),
            self.upset.airspeed,
        ];
        // success needs no termination, not the full episode (a recovery held before a later
        // termination still ends in a crash: not a success)
        let _ = self.flight.finish(s, diverged, own, metrics);
        !self.flight.crashed() && self.recovery_time().is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(t: f64, roll_deg: f64, pitch: f64, rate: f64) -> Snapshot {
        let mut s = Snapshot {
            time: t,
            position_w: [0.0, 0.0, 40.0],
            airspeed: 5.0,
            rates_b: [rate, 0.0, 0.0],
            ..Default::default()
        };
        s.mean.roll = roll_deg.to_radians();
        s.mean.pitch = pitch;
        s
    }

    /// Run a trajectory of (roll [deg], rate [rad/s]) per 20 ms step at the trim pitch;
    /// returns (success, recovery time).
    fn run(path: impl IntoIterator<Item = (f64, f64)>) -> (bool, f64) {
        let theta = 0.1;
        let mut t = RecoveryTask::new(RecoveryConfig::default(), 5.0, theta, 6.0);
        t.flight.target_altitude = 40.0;
        let mut s = Snapshot::default();
        for (i, (roll, rate)) in path.into_iter().enumerate() {
            s = snap(0.02 * (i + 1) as f64, roll, theta, rate);
            t.step(&s, [0.0; 2], [0.0; 2], 0.02, &mut [0.0; 5]);
        }
        let mut m = [0.0; METRICS.len()];
        let ok = t.finish(&s, false, &mut m);
        (ok, m[0])
    }

    #[test]
    fn success_needs_a_recovered_stretch_held_for_the_hold_time_starting_in_the_window() {
        // banked for 2 s, then level and still to the end (6 s): recovered at 2.02 s
        let path = (0..300).map(|i| if i < 100 { (60.0, 0.0) } else { (0.0, 0.0) });
        let (ok, t) = run(path);
        assert!(ok && (t - 2.02).abs() < 1e-9, "{ok} {t}");
        // 8 s of flight, level from 5.5 s and held 2.5 s: held long enough, but started
        // outside the 5 s window (the case fails without the window check); level from 4.9 s:
        // inside it
        let (ok, t) = run((0..400).map(|i| if i < 275 { (60.0, 0.0) } else { (0.0, 0.0) }));
        assert!(!ok && t.is_finite() && t > 5.0, "{ok} {t}");
        let (ok, t) = run((0..400).map(|i| if i < 245 { (60.0, 0.0) } else { (0.0, 0.0) }));
        assert!(ok && (t - 4.92).abs() < 1e-9, "{ok} {t}");
        // level for 0.9 s stretches broken by a 20 ms wobble past 10°: never held 1 s
        let path = (0..300).map(|i| if i % 45 == 44 { (11.0, 0.0) } else { (0.0, 0.0) });
        assert!(!run(path).0);
        // the cycle-mean rate decays after a 2 rad/s roll stops: ln 4 · τ = 0.28 s later
        let (ok, t) = run((0..300).map(|i| if i < 100 { (0.0, 2.0) } else { (0.0, 0.0) }));
        assert!(ok && (t - 2.02 - 0.28).abs() < 0.03, "{ok} {t}");
        // level but rolling at 1 rad/s: the rates are not recovered
        assert!(!run((0..300).map(|_| (0.0, 1.0))).0);
        // level and rates at 0.4 rad/s: recovered from the first step
        let (ok, t) = run((0..300).map(|_| (5.0, 0.4)));
        assert!(ok && (t - 0.02).abs() < 1e-9, "{ok} {t}");
    }
}
