//! [`FlightState`]: the bookkeeping the free-flight tasks ([`super::cruise`],
//! [`super::heading`], [`super::altitude`], [`super::gust`], [`super::recovery`]) share (targets, altitude-error statistics, action change, crash flag,
//! the common metrics and the common part of success), so each task keeps only what is its own.
//! The common observation block and envelope are [`super::FLIGHT_OBS`], [`super::flight_obs`]
//! and [`super::flight_envelope_exceeded`].

use super::{
    action_change, flight_envelope_exceeded, flight_obs, Mean, Running, Snapshot, TaskStep,
};
use crate::error::{check, ConfigError};

/// Check a free-flight task's termination band on |altitude error| [m] (`field` names it).
pub(crate) fn check_altitude_band(field: &str, band: f64) -> Result<(), ConfigError> {
    check(field, band, 1.0, 100.0)
}

/// The metrics every free-flight task reports after its own ([`FlightState::finish`]).
pub const FLIGHT_METRICS: [&str; 6] = [
    "mean_abs_action_change",
    "energy_used_j",
    "final_state_of_charge",
    "final_battery_voltage_v",
    "crashed",
    "episode_time_s",
];

/// `a` followed by `b`, for the observation and metric tables (`N` must be `A + B`).
pub(crate) const fn concat<T: Copy, const A: usize, const B: usize, const N: usize>(
    a: [T; A],
    b: [T; B],
) -> [T; N] {
    assert!(N == A + B && N > 0, "concat: N must be A + B");
    let mut o = [if A > 0 { a[0] } else { b[0] }; N];
    let mut i = 0;
    while i < A {
        o[i] = a[i];
        i += 1;
    }
    while i < N {
        o[i] = b[i - A];
        i += 1;
    }
    o
}

/// Bookkeeping of a free-flight episode shared by cruise and heading.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightState {
    /// Target altitude [m].
    pub target_altitude: f64,
    /// Trim airspeed [m/s] (the airspeed reference).
    pub(super) trim_airspeed: f64,
    /// Episode length [s].
    pub(super) episode_s: f64,
    /// Termination band on |altitude error| [m].
    altitude_band: f64,
    /// Altitude error over the episode.
    alt: Running,
    /// [`action_change`] over the steps.
    action_change: Mean,
    crashed: bool,
}

impl FlightState {
    /// A fresh episode with target altitude 0.
    pub fn new(trim_airspeed: f64, episode_s: f64, altitude_band: f64) -> Self {
        Self {
            target_altitude: 0.0,
            trim_airspeed,
            episode_s,
            altitude_band,
            alt: Running::default(),
            action_change: Mean::default(),
            crashed: false,
        }
    }

    /// Altitude minus target altitude [m].
    pub fn altitude_error(&self, s: &Snapshot) -> f64 {
        s.position_w[2] - self.target_altitude
    }

    /// Altitude-error statistics so far.
    pub fn altitude(&self) -> &Running {
        &self.alt
    }

    /// Fill the common observation block (entries 0..20).
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        flight_obs(s, self.target_altitude, self.trim_airspeed, prev, out);
    }

    /// Record a step (altitude error, action change, envelope); returns the altitude error and
    /// the termination.
    pub fn step(&mut self, s: &Snapshot, action: [f64; 2], prev: [f64; 2]) -> (f64, TaskStep) {
        let terminated = flight_envelope_exceeded(s, self.target_altitude, self.altitude_band);
        self.record(s, action, prev, terminated)
    }

    /// [`Self::step`] with the task's own termination `terminated` instead of the common
    /// envelope (the recovery task starts outside it).
    pub fn record(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terminated: bool,
    ) -> (f64, TaskStep) {
        let dh = self.altitude_error(s);
        self.alt.push(dh);
        self.action_change.push(action_change(action, prev));
        self.crashed |= terminated;
        (dh, TaskStep { terminated })
    }

    /// Whether the episode has ended in a crash (termination or divergence) so far.
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Termination band on |altitude error| [m].
    pub fn altitude_band(&self) -> f64 {
        self.altitude_band
    }

    /// Episode end (`diverged` counts as a crash): write the task's `own` metrics followed by
    /// [`FLIGHT_METRICS`] into `metrics`; returns the common part of success (no crash and the
    /// full episode flown).
    pub fn finish<const N: usize>(
        &mut self,
        s: &Snapshot,
        diverged: bool,
        own: [f64; N],
        metrics: &mut [f64],
    ) -> bool {
        self.crashed |= diverged;
        let common = [
            self.action_change.mean_or(0.0),
            s.energy,
            s.state_of_charge,
            s.battery_voltage,
            if self.crashed { 1.0 } else { 0.0 },
            s.time,
        ];
        metrics[..N].copy_from_slice(&own);
        metrics[N..N + common.len()].copy_from_slice(&common);
        !self.crashed && s.time >= self.episode_s - 1e-6
    }
}
