//! `Gust`: free flight, hold altitude and the start heading through MIL-F-8785C discrete gusts
//! on moderate (MAV-scale) turbulence.
//!
//! Why it is hard: a 15 g vehicle at 5 m/s meets gusts of 10–30 % of its airspeed; a
//! vertical gust changes the angle of attack by up to 11°, a lateral one yaws and (through the
//! dihedral) rolls it, a head or tail gust changes the lift by up to 70 %; the only controls
//! are the throttle and the gearbox offset.
//!
//! Gusts: one vertical, one lateral and one longitudinal (head or tail), in a random order, the
//! k-th starting at `first_gust_s + k · gust_interval_s + U(0, jitter_s)`. Each is the
//! standard's discrete gust ([`crate::model::wind::GustShape::MilRamp`], `A/2 (1 − cos(π s/d))`
//! then held), scaled to this vehicle: gust length d_m = U(`min_length_m`, `max_length_m`)
//! flown at the trim airspeed (rise time d = d_m / V), amplitude U(min, max) of its axis
//! (horizontal 0.5–1.5 m/s, vertical 0.3–1.0 m/s: 10–30 % and 6–20 % of V, the standard's
//! gust amplitudes as a fraction of the speed scaled down to the 15 kt "light" turbulence
//! that is itself 29 % of V at this size), either sign; after a hold of U(`min_hold_s`,
//! `max_hold_s`) the same ramp back to zero ends it. Directions are relative to the start
//! heading. 5 draws per gust plus 1 for the order: 16 at reset. The gusts reach the wings at
//! their time and the tail `tail_arm / V` later ([`crate::rl::env`] adds them to the air of
//! every physics step).
//!
//! Observation: as [`super::heading`] (the flight block and the heading error to the start
//! heading). Reward (sum in [0, 1]): `0.4 · closeness(Δh, 0.5 m) + 0.3 · closeness(Δψ, 0.15
//! rad) + 0.2 · closeness(φ̄, 0.15 rad) + 0.1 · smoothness`. Termination: the common
//! free-flight envelope. Truncation at the time limit (20 s). Success: no termination, the
//! altitude never more than `success_altitude_loss_m` (1.5 m) below the target and the heading
//! error never above `success_heading_deg` (15°).

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::flight::{check_altitude_band, concat, FlightState, FLIGHT_METRICS};
use super::{closeness, heading, smoothness_term, wrap_angle, Snapshot, TaskStep};
use crate::error::{check, ConfigError};
use crate::model::wind::{Gust, GustShape};

/// Number of gust encounters per episode (one per axis).
pub const ENCOUNTERS: usize = 3;
/// Gust ramps per episode (each encounter: up and back down).
pub const RAMPS: usize = 2 * ENCOUNTERS;
/// Random draws of a reset.
pub const DRAWS: usize = 5 * ENCOUNTERS + 1;

/// Settings of the gust task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GustConfig {
    /// Smallest horizontal amplitude [m/s].
    pub min_horizontal_m_s: f64,
    /// Largest horizontal amplitude [m/s].
    pub max_horizontal_m_s: f64,
    /// Smallest vertical amplitude [m/s].
    pub min_vertical_m_s: f64,
    /// Largest vertical amplitude [m/s].
    pub max_vertical_m_s: f64,
    /// Shortest gust length d_m [m].
    pub min_length_m: f64,
    /// Longest gust length d_m [m].
    pub max_length_m: f64,
    /// Shortest hold at full amplitude [s].
    pub min_hold_s: f64,
    /// Longest hold [s].
    pub max_hold_s: f64,
    /// Start of the first gust [s] (before its jitter).
    pub first_gust_s: f64,
    /// Time between gust starts [s] (before their jitter).
    pub gust_interval_s: f64,
    /// Each gust is late by U(0, this) [s].
    pub jitter_s: f64,
    /// Success: largest altitude loss [m].
    pub success_altitude_loss_m: f64,
    /// Success: largest |heading error| [deg].
    pub success_heading_deg: f64,
    /// Termination band on |altitude error| [m].
    pub altitude_band: f64,
    /// Action-rate term (as [`super::heading::HeadingConfig::action_rate_scale`]).
    pub action_rate_scale: f64,
}

impl Default for GustConfig {
    fn default() -> Self {
        Self {
            min_horizontal_m_s: 0.5,
            max_horizontal_m_s: 1.5,
            min_vertical_m_s: 0.3,
            max_vertical_m_s: 1.0,
            min_length_m: 1.0,
            max_length_m: 5.0,
            min_hold_s: 1.0,
            max_hold_s: 3.0,
            first_gust_s: 3.0,
            gust_interval_s: 5.5,
            jitter_s: 1.0,
            success_altitude_loss_m: 1.5,
            success_heading_deg: 15.0,
            altitude_band: 10.0,
            action_rate_scale: 0.0,
        }
    }
}

impl GustConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("gust.min_horizontal_m_s", self.min_horizontal_m_s, 0.0, 10.0)?;
        check("gust.max_horizontal_m_s", self.max_horizontal_m_s, self.min_horizontal_m_s, 10.0)?;
        check("gust.min_vertical_m_s", self.min_vertical_m_s, 0.0, 10.0)?;
        check("gust.max_vertical_m_s", self.max_vertical_m_s, self.min_vertical_m_s, 10.0)?;
        check("gust.min_length_m", self.min_length_m, 0.01, 100.0)?;
        check("gust.max_length_m", self.max_length_m, self.min_length_m, 100.0)?;
        check("gust.min_hold_s", self.min_hold_s, 0.0, 100.0)?;
        check("gust.max_hold_s", self.max_hold_s, self.min_hold_s, 100.0)?;
        check("gust.first_gust_s", self.first_gust_s, 0.0, 1000.0)?;
        check("gust.gust_interval_s", self.gust_interval_s, 0.0, 1000.0)?;
        check("gust.jitter_s", self.jitter_s, 0.0, 1000.0)?;
        check("gust.success_altitude_loss_m", self.success_altitude_loss_m, 0.01, 100.0)?;
        check("gust.success_heading_deg", self.success_heading_deg, 0.1, 180.0)?;
        check_altitude_band("gust.altitude_band", self.altitude_band)?;
        check("gust.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        Ok(())
    }
}

/// Observation layout of `observation = "state"`: as the heading task's.
pub const OBS: [super::ObsField; 23] = heading::OBS;
/// Observation layout of `observation = "sensors"` (v1): as the heading task's.
pub const OBS_SENSED: [super::ObsField; 25] = heading::OBS_SENSED;

/// Reward term names.
pub const TERMS: [&str; 4] = ["altitude", "heading", "attitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 11] = concat(
    [
        "max_altitude_loss_m",
        "max_heading_error_deg",
        "rmse_altitude_m",
        "max_bank_deg",
        "largest_gust_m_s",
    ],
    FLIGHT_METRICS,
);

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct GustTask {
    cfg: GustConfig,
    /// Heading to hold [rad] (the start heading).
    pub target_heading: f64,
    /// The gust ramps of this episode (world frame; added to the wind's air by the env).
    pub gusts: [Gust; RAMPS],
    /// Target altitude and the shared free-flight statistics.
    pub flight: FlightState,
    max_loss: f64,
    max_heading_error: f64,
    max_bank: f64,
}

impl GustTask {
    /// New task.
    pub fn new(cfg: GustConfig, trim_airspeed: f64, episode_s: f64) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, cfg.altitude_band),
            cfg,
            target_heading: 0.0,
            gusts: std::array::from_fn(|_| Gust::default()),
            max_loss: 0.0,
            max_heading_error: 0.0,
            max_bank: 0.0,
        }
    }

    /// Draw the gusts ([`DRAWS`] draws).
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start_heading: f64, start_altitude: f64) {
        let mut u = [0.0; DRAWS];
        for v in &mut u {
            *v = rng.gen_range(0.0..1.0);
        }
        *self = Self::new(self.cfg.clone(), self.flight.trim_airspeed, self.flight.episode_s);
        self.target_heading = wrap_angle(start_heading);
        self.flight.target_altitude = start_altitude;
        const ORDERS: [[usize; 3]; 6] =
            [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        let order = ORDERS[((u[0] * 6.0) as usize).min(5)];
        let (s, c) = crate::math::portable::sin_cos(start_heading);
        let c_ = &self.cfg;
        let v = self.flight.trim_airspeed;
        for (k, d) in u[1..].chunks_exact(5).enumerate() {
            // axis 0: vertical, 1: lateral (left +), 2: longitudinal (along the nose: tail gust)
            let axis = order[k];
            let (lo, hi) = if axis == 0 {
                (c_.min_vertical_m_s, c_.max_vertical_m_s)
            } else {
                (c_.min_horizontal_m_s, c_.max_horizontal_m_s)
            };
            let a = (lo + d[0] * (hi - lo)) * if d[1] < 0.5 { 1.0 } else { -1.0 };
            let dir = match axis {
                0 => [0.0, 0.0, 1.0],
                1 => [-s, c, 0.0],
                _ => [c, s, 0.0],
            };
            let rise = (c_.min_length_m + d[2] * (c_.max_length_m - c_.min_length_m)) / v;
            let hold = c_.min_hold_s + d[3] * (c_.max_hold_s - c_.min_hold_s);
            let t0 = c_.first_gust_s + k as f64 * c_.gust_interval_s + d[4] * c_.jitter_s;
            let amp = dir.map(|x| a * x);
            self.gusts[2 * k] =
                Gust { start_s: t0, duration_s: rise, amplitude_w: amp, shape: GustShape::MilRamp };
            self.gusts[2 * k + 1] = Gust {
                start_s: t0 + rise + hold,
                duration_s: rise,
                amplitude_w: amp.map(|x| -x),
                shape: GustShape::MilRamp,
            };
        }
    }

    /// Heading error to the start heading, wrapped to (−π, π].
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
        terms[0] = 0.4 * closeness(dh, 0.5);
        terms[1] = 0.3 * closeness(e, 0.15);
        terms[2] = 0.2 * closeness(s.mean.roll, 0.15);
        terms[3] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        self.max_loss = self.max_loss.max(-dh);
        self.max_heading_error = self.max_heading_error.max(e.abs());
        self.max_bank = self.max_bank.max(s.roll.abs());
        step
    }

    /// Largest gust amplitude of the episode [m/s].
    pub fn largest_gust(&self) -> f64 {
        self.gusts
            .iter()
            .map(|g| g.amplitude_w.iter().map(|x| x * x).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
    }

    /// Success and metrics at the episode end.
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let own = [
            self.max_loss,
            self.max_heading_error.to_degrees(),
            self.flight.altitude().rms(),
            self.max_bank.to_degrees(),
            self.largest_gust(),
        ];
        self.flight.finish(s, diverged, own, metrics)
            && self.max_loss < self.cfg.success_altitude_loss_m
            && self.max_heading_error.to_degrees() < self.cfg.success_heading_deg
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn each_episode_has_one_gust_per_axis_inside_its_ranges_that_ends_at_zero() {
        let cfg = GustConfig::default();
        for seed in 0..100 {
            let mut t = GustTask::new(cfg.clone(), 5.0, 20.0);
            let psi = 0.7;
            t.reset(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), psi, 20.0);
            let (s, c) = crate::math::portable::sin_cos(psi);
            let mut axes = [0; 3];
            for pair in t.gusts.chunks_exact(2) {
                let a = pair[0].amplitude_w;
                let along = a[0] * c + a[1] * s;
                let lateral = -a[0] * s + a[1] * c;
                let (axis, amp) = if a[2] != 0.0 {
                    (0, a[2])
                } else if lateral.abs() > along.abs() {
                    (1, lateral)
                } else {
                    (2, along)
                };
                axes[axis] += 1;
                let (lo, hi) = if axis == 0 {
                    (cfg.min_vertical_m_s, cfg.max_vertical_m_s)
                } else {
                    (cfg.min_horizontal_m_s, cfg.max_horizontal_m_s)
                };
                assert!((lo - 1e-12..=hi + 1e-12).contains(&amp.abs()), "{seed}: {a:?}");
                let d = pair[0].duration_s * 5.0;
                assert!((cfg.min_length_m - 1e-9..=cfg.max_length_m + 1e-9).contains(&d));
                // the up ramp then the down ramp: full amplitude held, then back to zero
                let held = pair[1].start_s - 1e-9;
                let v = pair[0].velocity_w(held) + pair[1].velocity_w(held);
                assert!((v.norm() - amp.abs()).abs() < 1e-9);
                let end = pair[1].start_s + pair[1].duration_s + 1e-9;
                let v = pair[0].velocity_w(end) + pair[1].velocity_w(end);
                assert!(v.norm() < 1e-12);
            }
            assert_eq!(axes, [1, 1, 1], "{seed}");
        }
    }
}
