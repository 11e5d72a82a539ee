//! `Waypoints`: free flight through [`GATES`] random gates in order, navigating on a GNSS-like
//! position fix.
//!
//! Why it is hard: the vehicle turns only through the gearbox offset (yaw, then roll through
//! the dihedral) and climbs only with the throttle (non-minimum-phase, as in
//! [`super::altitude`]); the gates are spheres of radius 2 m, a few turn radii apart, with
//! altitude changes of up to 5 m; the position is a 10 Hz fix 0.12 s old with a slow wander
//! ([`crate::rl::sensors::gnss`]), so the last metres to a gate are flown on a position that
//! is off by about the gate's size.
//!
//! Gates (drawn at reset, 3 draws per gate): gate k is a leg of length U(`min_leg_m`,
//! `max_leg_m`) (15–40 m) from the previous gate (the first from the start position), its
//! horizontal direction turned U(±`max_turn_deg`) (90°) from the previous leg's (the first
//! from the start heading), its altitude the previous one's plus U(±h_max) with h_max =
//! min(`max_climb_m`, `climb_margin` · [`MEASURED_CLIMB_RATE_M_S`] · leg / V_trim) and kept
//! within ±`altitude_span_m` (8 m) of the start altitude. Placement within the vehicle's
//! envelope: every leg is at least [`MEASURED_TURN_RADIUS_M`] × 2 long, so a gate in any
//! direction is reachable from the previous one by a turn no tighter than the measured
//! radius, and each leg's climb is at most 80 % (`climb_margin`) of what the measured climb
//! rate gives over the leg at trim speed (so ±5 m only on legs of 35 m and more). Both
//! figures are measured by `env-core/tests/tasks.rs`
//! (`the_measured_turn_radius_and_climb_rate_hold_and_bound_the_gates`) and `docs/tasks.md`
//! gives the measurement.
//!
//! A gate is passed when the true CG comes within `gate_radius_m` (2 m) of its centre (the
//! closest point of the straight segment flown over the control step), only the next gate
//! counts. After the last gate the episode goes on to the time limit with `gate` and
//! `progress` paying their maximum (so finishing early earns more than lingering), the
//! observation's gate entries zero and the altitude target the last gate's.
//!
//! Observation: the flight block [`super::FLIGHT_OBS`] with the altitude error to the next
//! gate's altitude, then the bearing error to the next gate (bearing from the position fix
//! minus the heading, wrapped; > 0: turn left) with its sine and cosine, the horizontal
//! distance to the gate and the number of gates left. With `observation = "sensors"` (v1) the
//! horizontal position is the GNSS-like fix, the altitude the baro estimate and the heading
//! the magnetometer estimate; with `"state"` the true ones. Reward (sum in [0, 1]): `gate` 0.2
//! on the step a gate is passed, `progress` 0.4 · (1 + clamp(v·û/V_trim, −1, 1))/2 (û toward
//! the next gate, true state), `altitude` 0.2 · closeness(Δh, 1 m), `attitude` 0.1 ·
//! closeness(excess bank over 35°, 0.3 rad), `smoothness` 0.1. Termination: the common
//! free-flight envelope (band about the next gate's altitude). Truncation at the time limit
//! (60 s). Success: every gate passed in order within the limit and no termination.

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::flight::{check_altitude_band, concat, FlightState, FLIGHT_METRICS};
use super::{
    closeness, flight_envelope_exceeded, smoothness_term, wrap_angle, ObsField, Snapshot, TaskStep,
    FLIGHT_OBS, FLIGHT_OBS_SENSED, POWER_OBS,
};
use crate::error::{check, ConfigError};
use crate::rl::sensors::gnss::{Gnss, GnssParams};

/// Gates per episode.
pub const GATES: usize = 4;
/// Random draws of a reset (3 per gate), then one `next_u64` seeding the GNSS stream.
pub const DRAWS: usize = 3 * GATES;
/// The vehicle's turn radius at the free-flight loops' default 30° bank limit and trim speed
/// [m], measured (`docs/tasks.md`; checked by `env-core/tests/tasks.rs`).
pub const MEASURED_TURN_RADIUS_M: f64 = 6.1;
/// The vehicle's sustained climb rate at the free-flight loops' throttle limit (trim + 0.35)
/// [m/s], measured as [`MEASURED_TURN_RADIUS_M`].
pub const MEASURED_CLIMB_RATE_M_S: f64 = 0.9;

/// Settings of the waypoint task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaypointsConfig {
    /// Gate sphere radius [m].
    pub gate_radius_m: f64,
    /// Shortest leg [m] (at least twice [`MEASURED_TURN_RADIUS_M`]).
    pub min_leg_m: f64,
    /// Longest leg [m].
    pub max_leg_m: f64,
    /// Largest turn between legs [deg].
    pub max_turn_deg: f64,
    /// Largest altitude change of a leg [m].
    pub max_climb_m: f64,
    /// Fraction of the measured climb rate a leg may ask for.
    pub climb_margin: f64,
    /// Gate altitudes stay within ± this of the start altitude [m].
    pub altitude_span_m: f64,
    /// Termination band on |altitude − next gate's altitude| [m].
    pub altitude_band: f64,
    /// Action-rate term (as [`super::heading::HeadingConfig::action_rate_scale`]).
    pub action_rate_scale: f64,
    /// The GNSS-like position fix (used with `observation = "sensors"`).
    pub gnss: GnssParams,
}

impl Default for WaypointsConfig {
    fn default() -> Self {
        Self {
            gate_radius_m: 2.0,
            min_leg_m: 15.0,
            max_leg_m: 40.0,
            max_turn_deg: 90.0,
            max_climb_m: 5.0,
            climb_margin: 0.8,
            altitude_span_m: 8.0,
            altitude_band: 10.0,
            action_rate_scale: 0.0,
            gnss: GnssParams::default(),
        }
    }
}

impl WaypointsConfig {
    /// Check the settings (`control_rate_hz`: the env's, bounding the GNSS rate and latency).
    pub fn validate(&self, control_rate_hz: f64) -> Result<(), ConfigError> {
        check("waypoints.gate_radius_m", self.gate_radius_m, 0.1, 50.0)?;
        check("waypoints.min_leg_m", self.min_leg_m, 2.0 * MEASURED_TURN_RADIUS_M, 1000.0)?;
        check("waypoints.max_leg_m", self.max_leg_m, self.min_leg_m, 1000.0)?;
        check("waypoints.max_turn_deg", self.max_turn_deg, 0.0, 180.0)?;
        check("waypoints.max_climb_m", self.max_climb_m, 0.0, 50.0)?;
        check("waypoints.climb_margin", self.climb_margin, 0.0, 1.0)?;
        check("waypoints.altitude_span_m", self.altitude_span_m, 0.0, 50.0)?;
        check_altitude_band("waypoints.altitude_band", self.altitude_band)?;
        check("waypoints.action_rate_scale", self.action_rate_scale, 0.0, 2.0)?;
        self.gnss.validate(control_rate_hz)
    }
}

/// The waypoint task's own entries (after the flight block).
pub const TAIL: [ObsField; 5] = [
    ObsField {
        name: "gate_bearing_error",
        unit: "rad",
        low: -std::f32::consts::PI,
        high: std::f32::consts::PI,
        sigma: 0.02,
        description: "bearing to the next gate minus heading, wrapped to (-pi, pi]; > 0: turn left (0 after the last gate)",
    },
    ObsField {
        name: "gate_bearing_error_sin",
        unit: "-",
        low: -1.0,
        high: 1.0,
        sigma: 0.0,
        description: "sin of the gate bearing error",
    },
    ObsField {
        name: "gate_bearing_error_cos",
        unit: "-",
        low: -1.0,
        high: 1.0,
        sigma: 0.0,
        description: "cos of the gate bearing error",
    },
    ObsField {
        name: "gate_distance",
        unit: "m",
        low: 0.0,
        high: 200.0,
        sigma: 0.5,
        description: "horizontal distance to the next gate's centre (0 after the last gate)",
    },
    ObsField {
        name: "gates_left",
        unit: "-",
        low: 0.0,
        high: GATES as f32,
        sigma: 0.0,
        description: "gates still to pass",
    },
];

/// Observation layout of `observation = "state"`: the true flight block, the gate entries
/// from the true position and heading.
pub const OBS: [ObsField; 25] = concat(FLIGHT_OBS, TAIL);

/// The gate entries of the sensed layout (GNSS fix, magnetometer heading).
const TAIL_SENSED: [ObsField; 5] = {
    let mut t = TAIL;
    t[0].sigma = 0.03;
    t[0].description = "bearing to the next gate from the GNSS-like fix minus the estimated heading, wrapped; > 0: turn left (0 after the last gate)";
    t[3].sigma = 0.54;
    t[3].description =
        "horizontal distance to the next gate's centre from the GNSS-like fix (0 after the last gate)";
    t
};

/// Observation layout of `observation = "sensors"` (v1): the sensed flight block (altitude
/// error from the baro estimate), the gate entries from the GNSS-like fix, the power monitor.
pub const OBS_SENSED: [ObsField; 27] =
    concat(concat::<ObsField, 20, 5, 25>(FLIGHT_OBS_SENSED, TAIL_SENSED), POWER_OBS);

/// Reward term names.
pub const TERMS: [&str; 5] = ["gate", "progress", "altitude", "attitude", "smoothness"];
/// Metric names (the task's own, then [`FLIGHT_METRICS`]).
pub const METRICS: [&str; 12] = concat(
    [
        "gates_passed",
        "completion_time_s",
        "closest_approach_m",
        "rmse_altitude_m",
        "max_bank_deg",
        "mean_gnss_error_m",
    ],
    FLIGHT_METRICS,
);

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointsTask {
    cfg: WaypointsConfig,
    /// Gate centres, world frame [m].
    pub gates: [[f64; 3]; GATES],
    /// Gates passed so far.
    pub passed: usize,
    /// Target altitude (the next gate's) and the shared free-flight statistics.
    pub flight: FlightState,
    /// Whether the observation uses the GNSS-like fix (`observation = "sensors"`).
    sensed: bool,
    gnss: Gnss,
    gnss_rng: ChaCha8Rng,
    prev_pos: [f64; 3],
    completion_time: f64,
    closest: f64,
    max_bank: f64,
    gnss_error_sum: f64,
    steps: f64,
    bearing: f64,
}

impl WaypointsTask {
    /// New task (`sensed`: the observation's horizontal position is the GNSS-like fix).
    pub fn new(
        cfg: WaypointsConfig,
        trim_airspeed: f64,
        episode_s: f64,
        control_dt: f64,
        sensed: bool,
    ) -> Self {
        Self {
            flight: FlightState::new(trim_airspeed, episode_s, cfg.altitude_band),
            gnss: Gnss::new(&cfg.gnss, control_dt),
            cfg,
            gates: [[0.0; 3]; GATES],
            passed: 0,
            sensed,
            gnss_rng: ChaCha8Rng::seed_from_u64(0),
            prev_pos: [0.0; 3],
            completion_time: f64::NAN,
            closest: f64::INFINITY,
            max_bank: 0.0,
            gnss_error_sum: 0.0,
            steps: 0.0,
            bearing: 0.0,
        }
    }

    /// Draw the gates ([`DRAWS`] draws, then one word seeding the GNSS stream) for a start at
    /// `start` (world, [m]) with heading `start_heading` [rad].
    pub fn reset<R: Rng>(&mut self, rng: &mut R, start: [f64; 3], start_heading: f64) {
        let mut u = [0.0; DRAWS];
        for v in &mut u {
            *v = rng.gen_range(-1.0..1.0);
        }
        let seed = rng.next_u64();
        let c = &self.cfg;
        let v = self.flight.trim_airspeed;
        let mut gates = [[0.0; 3]; GATES];
        let (mut p, mut dir) = (start, start_heading);
        for (k, d) in u.chunks_exact(3).enumerate() {
            let leg = c.min_leg_m + 0.5 * (d[0] + 1.0) * (c.max_leg_m - c.min_leg_m);
            dir += d[1] * c.max_turn_deg.to_radians();
            let h_max = c.max_climb_m.min(c.climb_margin * MEASURED_CLIMB_RATE_M_S * leg / v);
            let (s, co) = crate::math::portable::sin_cos(dir);
            let z = (p[2] + d[2] * h_max)
                .clamp(start[2] - c.altitude_span_m, start[2] + c.altitude_span_m);
            p = [p[0] + leg * co, p[1] + leg * s, z];
            gates[k] = p;
        }
        self.start(gates, start, seed);
    }

    /// Replace the gates by `relative` (x forward along `start_heading`, y left, z up, from
    /// `start`) after [`Self::reset`], before the first step ([`check_gates`] first).
    pub fn set_gates(&mut self, relative: &[[f64; 3]; GATES], start: [f64; 3], start_heading: f64) {
        let (s, c) = crate::math::portable::sin_cos(start_heading);
        let gates = relative.map(|r| {
            [start[0] + c * r[0] - s * r[1], start[1] + s * r[0] + c * r[1], start[2] + r[2]]
        });
        let seed = self.gnss_rng.clone().next_u64();
        self.start(gates, start, seed);
    }

    fn start(&mut self, gates: [[f64; 3]; GATES], start: [f64; 3], seed: u64) {
        let (sensed, episode_s) = (self.sensed, self.flight.episode_s);
        // a fresh episode; the GNSS keeps its rate and latency (built for the control step)
        *self = Self {
            gnss: self.gnss,
            ..Self::new(self.cfg.clone(), self.flight.trim_airspeed, episode_s, 1.0, sensed)
        };
        self.gates = gates;
        self.flight.target_altitude = gates[0][2];
        self.prev_pos = start;
        self.gnss_rng = ChaCha8Rng::seed_from_u64(seed);
        self.gnss.reset(&self.cfg.gnss, [start[0], start[1]], &mut self.gnss_rng);
        self.bearing = self.bearing_from([start[0], start[1]]);
    }

    /// World bearing [rad] of the next gate from the horizontal position `xy` (the last gate
    /// once all are passed).
    fn bearing_from(&self, xy: [f64; 2]) -> f64 {
        let g = self.gates[self.passed.min(GATES - 1)];
        crate::math::portable::atan2(g[1] - xy[1], g[0] - xy[0])
    }

    /// World bearing of the next gate from the true position [rad] (a target in the infos).
    pub fn target_bearing(&self) -> f64 {
        self.bearing
    }

    /// The horizontal position the observation uses: the GNSS-like fix or the truth.
    fn position(&self, s: &Snapshot) -> [f64; 2] {
        if self.sensed {
            self.gnss.fix()
        } else {
            [s.position_w[0], s.position_w[1]]
        }
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        self.flight.observe(s, prev, out);
        if self.passed >= GATES {
            out[20..25].copy_from_slice(&[0.0, 0.0, 1.0, 0.0, 0.0]);
            return;
        }
        let xy = self.position(s);
        let g = self.gates[self.passed];
        let e = wrap_angle(self.bearing_from(xy) - s.heading);
        super::heading_error_obs(e, out);
        out[23] = crate::math::portable::hypot(g[0] - xy[0], g[1] - xy[1]);
        out[24] = (GATES - self.passed) as f64;
    }

    /// Reward terms and termination.
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terms: &mut [f64],
    ) -> TaskStep {
        let xy = [s.position_w[0], s.position_w[1]];
        self.gnss.step(&self.cfg.gnss, xy, &mut self.gnss_rng);
        let f = self.gnss.fix();
        self.gnss_error_sum += crate::math::portable::hypot(f[0] - xy[0], f[1] - xy[1]);
        self.steps += 1.0;
        let mut gate = 0.0;
        if self.passed < GATES {
            let g = self.gates[self.passed];
            let d = segment_distance(self.prev_pos, s.position_w, g);
            self.closest = self.closest.min(d);
            if d < self.cfg.gate_radius_m {
                self.passed += 1;
                gate = 1.0;
                self.closest = f64::INFINITY;
                if self.passed == GATES {
                    self.completion_time = s.time;
                } else {
                    self.flight.target_altitude = self.gates[self.passed][2];
                }
            }
        }
        self.prev_pos = s.position_w;
        let terminated =
            flight_envelope_exceeded(s, self.flight.target_altitude, self.flight.altitude_band());
        let (dh, step) = self.flight.record(s, action, prev, terminated);
        let progress = if self.passed >= GATES {
            gate = 1.0;
            1.0
        } else {
            self.bearing = self.bearing_from(xy);
            let g = self.gates[self.passed];
            let r = [g[0] - s.position_w[0], g[1] - s.position_w[1], g[2] - s.position_w[2]];
            let n = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt().max(1e-9);
            let v = &s.velocity_w;
            let closing = (v[0] * r[0] + v[1] * r[1] + v[2] * r[2]) / n;
            0.5 * (1.0 + (closing / self.flight.trim_airspeed).clamp(-1.0, 1.0))
        };
        let excess_bank = (s.mean.roll.abs() - 35f64.to_radians()).max(0.0);
        terms[0] = 0.2 * gate;
        terms[1] = 0.4 * progress;
        terms[2] = 0.2 * closeness(dh, 1.0);
        terms[3] = 0.1 * closeness(excess_bank, 0.3);
        terms[4] = 0.1 * smoothness_term(action, prev, self.cfg.action_rate_scale);
        self.max_bank = self.max_bank.max(s.roll.abs());
        step
    }

    /// Success and metrics at the episode end.
    pub fn finish(&mut self, s: &Snapshot, diverged: bool, metrics: &mut [f64]) -> bool {
        let done = self.passed >= GATES;
        let own = [
            self.passed as f64,
            if done { self.completion_time } else { s.time },
            if done || !self.closest.is_finite() { 0.0 } else { self.closest },
            self.flight.altitude().rms(),
            self.max_bank.to_degrees(),
            if self.sensed && self.steps > 0.0 { self.gnss_error_sum / self.steps } else { 0.0 },
        ];
        let full = self.flight.finish(s, diverged, own, metrics);
        // early ends are terminations (crashes): success needs the whole episode flown
        full && done
    }
}

/// Check gates given as a reset option (relative to the start, [`WaypointsTask::set_gates`]):
/// finite, within 10 km, and at 1–1000 m altitude with the start at `start_altitude` [m].
pub fn check_gates(relative: &[[f64; 3]; GATES], start_altitude: f64) -> Result<(), ConfigError> {
    for (k, r) in relative.iter().enumerate() {
        for (i, x) in r.iter().enumerate() {
            if !(-10_000.0..=10_000.0).contains(x) {
                check(format_args!("reset options gates[{k}][{i}]"), *x, -10_000.0, 10_000.0)?;
            }
        }
        let z = start_altitude + r[2];
        if !(1.0..=1000.0).contains(&z) {
            check(
                format_args!("reset options gates[{k}][2] (start altitude + z)"),
                z,
                1.0,
                1000.0,
            )?;
        }
    }
    Ok(())
}

/// Distance from `c` to the segment `a`–`b` [m].
fn segment_distance(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 {
        ((ab[0] * ac[0] + ab[1] * ac[1] + ab[2] * ac[2]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ac[0] - t * ab[0], ac[1] - t * ab[1], ac[2] - t * ab[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task() -> WaypointsTask {
        WaypointsTask::new(WaypointsConfig::default(), 5.0, 60.0, 0.02, false)
    }

    #[test]
    fn gates_are_drawn_inside_the_leg_turn_and_climb_limits() {
        let cfg = WaypointsConfig::default();
        for seed in 0..200 {
            let mut t = task();
            let start = [0.0, 0.0, 20.0];
            t.reset(&mut ChaCha8Rng::seed_from_u64(seed), start, 0.4);
            let (mut p, mut dir) = (start, 0.4);
            for g in t.gates {
                let leg = crate::math::portable::hypot(g[0] - p[0], g[1] - p[1]);
                assert!((cfg.min_leg_m - 1e-9..=cfg.max_leg_m + 1e-9).contains(&leg), "{leg}");
                let h_max =
                    cfg.max_climb_m.min(cfg.climb_margin * MEASURED_CLIMB_RATE_M_S * leg / 5.0);
                assert!((g[2] - p[2]).abs() <= h_max + 1e-9);
                assert!((g[2] - 20.0).abs() <= cfg.altitude_span_m + 1e-9);
                let d = crate::math::portable::atan2(g[1] - p[1], g[0] - p[0]);
                assert!(wrap_angle(d - dir).abs() <= cfg.max_turn_deg.to_radians() + 1e-9);
                (p, dir) = (g, d);
            }
        }
    }

    #[test]
    fn a_gate_counts_only_in_order_and_the_segment_flown_between_steps_passes_it() {
        let mut t = task();
        let start = [0.0, 0.0, 20.0];
        t.reset(&mut ChaCha8Rng::seed_from_u64(1), start, 0.0);
        let line = [[10.0, 0.0, 0.0], [20.0, 0.0, 0.0], [30.0, 0.0, 0.0], [40.0, 0.0, 0.0]];
        check_gates(&line, 20.0).unwrap();
        t.set_gates(&line, start, 0.0);
        let mut s = Snapshot { position_w: start, airspeed: 5.0, ..Default::default() };
        let mut terms = [0.0; 5];
        let mut fly = |t: &mut WaypointsTask, p: [f64; 3]| {
            s.position_w = p;
            s.time += 0.02;
            t.step(&s, [0.0; 2], [0.0; 2], &mut terms);
            terms[0]
        };
        // 4.5 m beside gate 1 at the segment's closest point: not passed
        assert_eq!(fly(&mut t, [10.0, 5.0, 20.0]), 0.0);
        // onto gate 3 before gates 1 and 2: nothing passed (the segment misses gate 1)
        assert_eq!(fly(&mut t, [30.0, 0.0, 20.0]), 0.0);
        assert_eq!(t.passed, 0, "gates count only in order");
        // back through gates 2 and 1 in one segment: gate 1 passed (only the next counts)
        assert!((fly(&mut t, [10.0, 0.0, 20.0]) - 0.2).abs() < 1e-12);
        assert_eq!(t.passed, 1);
        assert_eq!(t.flight.target_altitude, 20.0);
        // a segment through the gate whose ends are both outside it passes it
        fly(&mut t, [17.0, 1.0, 20.0]);
        assert_eq!(t.passed, 1);
        assert!((fly(&mut t, [23.0, -1.0, 20.0]) - 0.2).abs() < 1e-12);
        assert_eq!(t.passed, 2);
        // out-of-range options are refused by name
        let e = check_gates(&[[f64::NAN, 0.0, 0.0]; GATES], 20.0).unwrap_err();
        assert!(e.to_string().contains("gates[0][0]"), "{e}");
        let e = check_gates(&[[0.0, 0.0, -25.0]; GATES], 20.0).unwrap_err();
        assert!(e.to_string().contains("gates[0][2]"), "{e}");
    }
}
