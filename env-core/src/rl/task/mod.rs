//! Tasks: observation, reward terms, termination and episode metrics.
//!
//! A task reads a [`Snapshot`] of the vehicle after each control step (true state plus
//! cycle-mean signals) and turns it into an observation vector, named bounded reward terms, a
//! termination flag and, at the episode end, a success flag and metrics. Each task documents its
//! observation layout (name, unit, bounds, nominal sensor σ) in a static table so the bindings
//! can build spaces and docs from it.
//!
//! Tasks: [`tethered`] (the paper's test bed: track a yaw moment and a frequency), [`cruise`]
//! (hold altitude and airspeed in light turbulence), [`heading`] (turn to a random heading and
//! hold altitude), [`altitude`] (track a schedule of altitude steps and ramps with the
//! throttle), [`gust`] (hold altitude and heading through MIL-F-8785C discrete gusts),
//! [`recovery`] (recover from a random upset), [`waypoints`] (fly through random gates in
//! order on a GNSS-like position fix).

pub mod altitude;
pub mod cruise;
pub mod flight;
pub mod gust;
pub mod heading;
pub mod recovery;
pub mod tethered;
pub mod waypoints;

use serde::{Deserialize, Serialize};

/// Largest observation length of any task.
pub const MAX_OBS: usize = 32;
/// Largest number of reward terms.
pub const MAX_TERMS: usize = 6;
/// Largest number of episode metrics.
pub const MAX_METRICS: usize = 14;
/// Number of task targets of every task (`Env::targets`).
pub const MAX_TARGETS: usize = 2;

/// Which task an environment runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// Tethered test bed: body fixed in a 5 m/s airflow.
    Tethered,
    /// Free flight: hold altitude and airspeed.
    Cruise,
    /// Free flight: turn to a random heading and hold it.
    Heading,
    /// Free flight: track a random schedule of altitude steps and ramps, holding the heading.
    Altitude,
    /// Free flight: hold altitude and heading through discrete gusts in moderate turbulence.
    Gust,
    /// Free flight: recover from a random upset (bank, pitch, rates, airspeed).
    Recovery,
    /// Free flight: fly through random gates in order on a GNSS-like position fix.
    Waypoints,
}

impl TaskKind {
    /// Every task, in registry order.
    pub const ALL: [TaskKind; 7] = [
        Self::Tethered,
        Self::Cruise,
        Self::Heading,
        Self::Altitude,
        Self::Gust,
        Self::Recovery,
        Self::Waypoints,
    ];

    /// Parse a task name ([`Self::name`], case-insensitive).
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.to_ascii_lowercase();
        Self::ALL.into_iter().find(|t| t.name() == s)
    }
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Tethered => "tethered",
            Self::Cruise => "cruise",
            Self::Heading => "heading",
            Self::Altitude => "altitude",
            Self::Gust => "gust",
            Self::Recovery => "recovery",
            Self::Waypoints => "waypoints",
        }
    }
    /// The task names quoted and comma-separated, for error messages.
    pub fn expected() -> String {
        Self::ALL.map(|t| format!("{:?}", t.name())).join(", ")
    }
    /// A free-flight task (every task but the tethered bed).
    pub fn is_free_flight(&self) -> bool {
        *self != Self::Tethered
    }
}

/// One entry of an observation layout.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObsField {
    /// Name.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Lower bound of the observation space (values are clipped into the bounds).
    pub low: f32,
    /// Upper bound.
    pub high: f32,
    /// Nominal sensor noise σ in the entry's unit (scaled by `sensors.noise_scale`).
    pub sigma: f64,
    /// What it is, with frame.
    pub description: &'static str,
}

/// Signals averaged over about one flap period (first-order filter, τ = 0.2 s): what a
/// controller sees once the flap-rate ripple is removed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CycleMean {
    /// Climb rate [m/s].
    pub climb_rate: f64,
    /// Airspeed [m/s].
    pub airspeed: f64,
    /// Roll [rad].
    pub roll: f64,
    /// Pitch [rad].
    pub pitch: f64,
    /// Body yaw rate [rad/s].
    pub yaw_rate: f64,
    /// Wing yaw moment [N m] (tethered: about the hinge-line centre).
    pub yaw_moment: f64,
    /// Flapping frequency [Hz].
    pub frequency: f64,
}

/// The vehicle after a control step, as the tasks see it (SI units; world frame x forward at
/// reset, z up; body frame FLU).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Snapshot {
    /// Time since reset [s].
    pub time: f64,
    /// CG position, world frame [m].
    pub position_w: [f64; 3],
    /// CG velocity, world frame [m/s].
    pub velocity_w: [f64; 3],
    /// Velocity relative to the air, body frame [m/s].
    pub air_velocity_b: [f64; 3],
    /// Airspeed [m/s].
    pub airspeed: f64,
    /// Angle of attack [rad].
    pub alpha: f64,
    /// Sideslip [rad] (> 0 air from the right).
    pub beta: f64,
    /// Roll [rad] (> 0 right wing down).
    pub roll: f64,
    /// Pitch [rad] (> 0 nose up).
    pub pitch: f64,
    /// Heading [rad] (> 0 nose left of the reset heading frame's x axis), in (−π, π].
    pub heading: f64,
    /// Body rates p, q, r [rad/s] (FLU).
    pub rates_b: [f64; 3],
    /// Crank angle q1 in [0, 2π) [rad].
    pub crank_angle: f64,
    /// Crank rate [rad/s].
    pub crank_rate: f64,
    /// Gearbox offset [m].
    pub offset: f64,
    /// Actuator travel [m].
    pub travel: f64,
    /// Commanded offset [m].
    pub offset_cmd: f64,
    /// Applied throttle in [0, 1].
    pub throttle: f64,
    /// Motor current [A].
    pub current: f64,
    /// Battery power [W].
    pub battery_power: f64,
    /// Battery energy used since reset [J].
    pub energy: f64,
    /// Battery current [A].
    pub battery_current: f64,
    /// Battery terminal voltage [V] (open-circuit voltage less the internal-resistance sag).
    pub battery_voltage: f64,
    /// Battery state of charge in [0, 1].
    pub state_of_charge: f64,
    /// Instantaneous wing roll moment [N m].
    pub roll_moment: f64,
    /// Instantaneous wing yaw moment [N m].
    pub yaw_moment: f64,
    /// Cycle-mean signals.
    pub mean: CycleMean,
    /// Wing angles now [rad], tip up, above the body's lateral axis: the linkage angle (q4
    /// right, q7 left) plus the wing-root dihedral.
    pub wing_angles: [f64; 2],
}

impl Snapshot {
    /// Gearbox offset over the actuator travel, > 0 toward the right wing (0 with no travel).
    #[inline]
    pub fn offset_fraction(&self) -> f64 {
        if self.travel > 0.0 {
            self.offset / self.travel
        } else {
            0.0
        }
    }
}

/// What a task says after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskStep {
    /// The episode ended by the task's own criteria (crash, envelope).
    pub terminated: bool,
}

/// Running statistics used by several tasks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Running {
    n: f64,
    sum_sq: f64,
    max_abs: f64,
}

impl Running {
    /// Add a sample.
    pub fn push(&mut self, x: f64) {
        self.n += 1.0;
        self.sum_sq += x * x;
        self.max_abs = self.max_abs.max(x.abs());
    }
    /// Root mean square (0 when empty).
    pub fn rms(&self) -> f64 {
        if self.n > 0.0 {
            (self.sum_sq / self.n).sqrt()
        } else {
            0.0
        }
    }
    /// Largest |x|.
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }
}

/// Running mean of the samples pushed (tail errors, action change).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Mean {
    sum: f64,
    n: f64,
}

impl Mean {
    /// Add a sample.
    pub fn push(&mut self, x: f64) {
        self.sum += x;
        self.n += 1.0;
    }
    /// The mean, or `empty` when no sample was pushed.
    pub fn mean_or(&self, empty: f64) -> f64 {
        if self.n > 0.0 {
            self.sum / self.n
        } else {
            empty
        }
    }
}

/// Action change of a step: mean |Δa| of the two channels (the `mean_abs_action_change`
/// metric averages it over the episode).
#[inline]
pub fn action_change(action: [f64; 2], prev: [f64; 2]) -> f64 {
    0.5 * ((action[0] - prev[0]).abs() + (action[1] - prev[1]).abs())
}

/// gym-jsbsim style bounded shaping: `s / (s + |e|)` ∈ (0, 1], 1 at zero error, ½ at |e| = s.
#[inline]
pub fn closeness(error: f64, scale: f64) -> f64 {
    scale / (scale + error.abs())
}

/// Smoothness term in [0, 1]: 1 − |Δa|²/8 for actions in [−1, 1]².
#[inline]
pub fn smoothness(action: [f64; 2], prev: [f64; 2]) -> f64 {
    let d0 = action[0] - prev[0];
    let d1 = action[1] - prev[1];
    (1.0 - (d0 * d0 + d1 * d1) / 8.0).clamp(0.0, 1.0)
}

/// The smoothness reward term in [0, 1]: [`smoothness`] when `scale` is 0 (v0), else
/// [`closeness`] of the step's [`action_change`] with half value at `scale` (v1: an
/// action-rate penalty that is not negligible at the learnt policies' action changes).
#[inline]
pub fn smoothness_term(action: [f64; 2], prev: [f64; 2], scale: f64) -> f64 {
    if scale > 0.0 {
        closeness(action_change(action, prev), scale)
    } else {
        smoothness(action, prev)
    }
}

/// Wrap an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

// Observation entries every task has, whatever its table: the gearbox offset, the flap
// phase and the previous action.

/// Gearbox offset over the travel ([`Snapshot::offset_fraction`]).
pub(crate) const OFFSET_OBS: ObsField = ObsField {
    name: "offset",
    unit: "-",
    low: -1.0,
    high: 1.0,
    sigma: 0.0,
    description: "gearbox offset c / travel, > 0 toward the right wing",
};

/// Flap phase: sine of the crank angle.
pub(crate) const FLAP_SIN_OBS: ObsField = ObsField {
    name: "flap_sin",
    unit: "-",
    low: -1.0,
    high: 1.0,
    sigma: 0.0,
    description: "sin q1 (q1 = 90°: top of the stroke)",
};

/// Flap phase: cosine of the crank angle.
pub(crate) const FLAP_COS_OBS: ObsField = ObsField {
    name: "flap_cos",
    unit: "-",
    low: -1.0,
    high: 1.0,
    sigma: 0.0,
    description: "cos q1",
};

/// The previous offset action.
pub(crate) const PREV_OFFSET_OBS: ObsField = ObsField {
    name: "prev_offset_action",
    unit: "-",
    low: -1.0,
    high: 1.0,
    sigma: 0.0,
    description: "previous action[0]",
};

/// The previous throttle action.
pub(crate) const PREV_THROTTLE_OBS: ObsField = ObsField {
    name: "prev_throttle_action",
    unit: "-",
    low: -1.0,
    high: 1.0,
    sigma: 0.0,
    description: "previous action[1]",
};

/// The common free-flight observation (entries 0..20), shared by cruise and heading.
pub const FLIGHT_OBS: [ObsField; 20] = [
    ObsField {
        name: "altitude_error",
        unit: "m",
        low: -50.0,
        high: 50.0,
        sigma: 0.1,
        description: "altitude minus target altitude (world z)",
    },
    ObsField {
        name: "climb_rate",
        unit: "m/s",
        low: -20.0,
        high: 20.0,
        sigma: 0.05,
        description: "vertical speed, world z, up +",
    },
    ObsField {
        name: "airspeed_error",
        unit: "m/s",
        low: -20.0,
        high: 20.0,
        sigma: 0.1,
        description: "airspeed minus the trim airspeed",
    },
    ObsField {
        name: "roll",
        unit: "rad",
        low: -std::f32::consts::PI,
        high: std::f32::consts::PI,
        sigma: 0.01,
        description: "bank angle, > 0 right wing down",
    },
    ObsField {
        name: "pitch",
        unit: "rad",
        low: -std::f32::consts::FRAC_PI_2,
        high: std::f32::consts::FRAC_PI_2,
        sigma: 0.01,
        description: "pitch angle, > 0 nose up",
    },
    ObsField {
        name: "roll_rate",
        unit: "rad/s",
        low: -50.0,
        high: 50.0,
        sigma: 0.02,
        description: "body rate p about x (FLU)",
    },
    ObsField {
        name: "pitch_rate",
        unit: "rad/s",
        low: -50.0,
        high: 50.0,
        sigma: 0.02,
        description: "body rate q about y (FLU; > 0 nose down)",
    },
    ObsField {
        name: "yaw_rate",
        unit: "rad/s",
        low: -50.0,
        high: 50.0,
        sigma: 0.02,
        description: "body rate r about z (FLU; > 0 nose left)",
    },
    ObsField {
        name: "air_u",
        unit: "m/s",
        low: -30.0,
        high: 30.0,
        sigma: 0.1,
        description: "air-relative velocity, body x",
    },
    ObsField {
        name: "air_v",
        unit: "m/s",
        low: -30.0,
        high: 30.0,
        sigma: 0.1,
        description: "air-relative velocity, body y (left +)",
    },
    ObsField {
        name: "air_w",
        unit: "m/s",
        low: -30.0,
        high: 30.0,
        sigma: 0.1,
        description: "air-relative velocity, body z (up +)",
    },
    OFFSET_OBS,
    ObsField {
        name: "frequency",
        unit: "Hz",
        low: 0.0,
        high: 20.0,
        sigma: 0.02,
        description: "flapping frequency q̇1/2π",
    },
    FLAP_SIN_OBS,
    FLAP_COS_OBS,
    PREV_OFFSET_OBS,
    PREV_THROTTLE_OBS,
    ObsField {
        name: "mean_climb_rate",
        unit: "m/s",
        low: -20.0,
        high: 20.0,
        sigma: 0.05,
        description: "climb rate averaged over ~one flap period",
    },
    ObsField {
        name: "mean_roll",
        unit: "rad",
        low: -std::f32::consts::PI,
        high: std::f32::consts::PI,
        sigma: 0.01,
        description: "roll averaged over ~one flap period",
    },
    ObsField {
        name: "mean_yaw_rate",
        unit: "rad/s",
        low: -50.0,
        high: 50.0,
        sigma: 0.02,
        description: "yaw rate averaged over ~one flap period",
    },
];

/// Replace `name`, `sigma` and `description` of an entry (for the sensed layout).
const fn sensed(
    f: ObsField,
    name: &'static str,
    sigma: f64,
    description: &'static str,
) -> ObsField {
    ObsField { name, unit: f.unit, low: f.low, high: f.high, sigma, description }
}

/// An accelerometer entry of the sensed layout.
const fn accel_obs(name: &'static str, description: &'static str) -> ObsField {
    ObsField { name, unit: "m/s^2", low: -100.0, high: 100.0, sigma: 0.028, description }
}

/// The common free-flight observation of `observation = "sensors"` (the v1 default): the
/// layout of [`FLIGHT_OBS`] with every entry from the onboard sensors and estimator
/// ([`crate::rl::sensors`]) and the body-axis air velocity (no MAV carries a 3-axis air-data
/// probe) replaced by the accelerometer. σ is the sensor's per-reading noise at the defaults
/// (estimates: their typical error in trimmed flight).
pub const FLIGHT_OBS_SENSED: [ObsField; 20] = {
    let f = FLIGHT_OBS;
    let mut o = FLIGHT_OBS;
    o[0] = sensed(
        f[0],
        "altitude_error",
        0.1,
        "estimated altitude (baro + accelerometer complementary filter) minus target altitude",
    );
    o[1] = sensed(f[1], "climb_rate", 0.05, "estimated climb rate (baro + accelerometer), up +");
    o[2] = sensed(f[2], "airspeed_error", 0.03, "pitot airspeed minus the trim airspeed");
    o[3] = sensed(f[3], "roll", 0.01, "estimated bank angle (Mahony filter), > 0 right wing down");
    o[4] = sensed(f[4], "pitch", 0.01, "estimated pitch angle (Mahony filter), > 0 nose up");
    o[5] = sensed(f[5], "roll_rate", 6.2e-4, "gyro p (body x, FLU), mean over the control step");
    o[6] = sensed(
        f[6],
        "pitch_rate",
        6.2e-4,
        "gyro q (body y, FLU; > 0 nose down), mean over the control step",
    );
    o[7] = sensed(
        f[7],
        "yaw_rate",
        6.2e-4,
        "gyro r (body z, FLU; > 0 nose left), mean over the control step",
    );
    o[8] = accel_obs("accel_x", "accelerometer specific force, body x, mean over the control step");
    o[9] = accel_obs(
        "accel_y",
        "accelerometer specific force, body y (left +), mean over the control step",
    );
    o[10] = accel_obs("accel_z", "accelerometer specific force, body z (up +; +g when level and unaccelerated), mean over the control step");
    o[11] = sensed(
        f[11],
        "offset",
        0.0,
        "gearbox offset c / travel from the servo's position feedback, > 0 toward the right wing",
    );
    o[12] = sensed(
        f[12],
        "frequency",
        0.012,
        "flapping frequency from the crank encoder (12 bit) over the control step",
    );
    o[13] = sensed(f[13], "flap_sin", 0.0015, "sin of the encoder crank angle");
    o[14] = sensed(f[14], "flap_cos", 0.0015, "cos of the encoder crank angle");
    o[17] = sensed(
        f[17],
        "mean_climb_rate",
        0.05,
        "estimated climb rate averaged over ~one flap period",
    );
    o[18] = sensed(f[18], "mean_roll", 0.01, "estimated roll averaged over ~one flap period");
    o[19] = sensed(f[19], "mean_yaw_rate", 6.2e-4, "gyro r averaged over ~one flap period");
    o
};

/// The power monitor's entries, last in every sensed free-flight layout.
pub const POWER_OBS: [ObsField; 2] = [
    ObsField {
        name: "motor_current",
        unit: "A",
        low: -5.0,
        high: 5.0,
        sigma: 0.001,
        description: "motor current from the power monitor",
    },
    ObsField {
        name: "battery_voltage",
        unit: "V",
        low: 0.0,
        high: 5.0,
        sigma: 0.004,
        description: "battery terminal voltage from the power monitor",
    },
];

/// Fill the common free-flight observation.
pub fn flight_obs(
    s: &Snapshot,
    target_altitude: f64,
    trim_airspeed: f64,
    prev: [f64; 2],
    out: &mut [f64],
) {
    let (sq, cq) = crate::math::portable::sin_cos(s.crank_angle);
    let v = [
        s.position_w[2] - target_altitude,
        s.velocity_w[2],
        s.airspeed - trim_airspeed,
        s.roll,
        s.pitch,
        s.rates_b[0],
        s.rates_b[1],
        s.rates_b[2],
        s.air_velocity_b[0],
        s.air_velocity_b[1],
        s.air_velocity_b[2],
        s.offset_fraction(),
        s.crank_rate / std::f64::consts::TAU,
        sq,
        cq,
        prev[0],
        prev[1],
        s.mean.climb_rate,
        s.mean.roll,
        s.mean.yaw_rate,
    ];
    out[..v.len()].copy_from_slice(&v);
}

/// The heading-error entries after the shared 20-entry flight block: `e` [rad] (target − ψ,
/// wrapped), then its sine and cosine (`out[20..23]`; heading, gust, altitude and waypoints
/// tasks: the last with the bearing error to the next gate).
pub fn heading_error_obs(e: f64, out: &mut [f64]) {
    let (se, ce) = crate::math::portable::sin_cos(e);
    out[20] = e;
    out[21] = se;
    out[22] = ce;
}

/// Termination of free flight: ground, altitude band, attitude or speed envelope.
pub fn flight_envelope_exceeded(s: &Snapshot, target_altitude: f64, band: f64) -> bool {
    let dh = s.position_w[2] - target_altitude;
    s.position_w[2] < 0.2
        || dh.abs() > band
        || s.roll.abs() > 80f64.to_radians()
        || s.pitch.abs() > 60f64.to_radians()
        || s.airspeed < 1.5
        || s.airspeed > 15.0
}
