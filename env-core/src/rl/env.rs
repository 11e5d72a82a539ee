//! `Env`: one environment instance — `reset(seed) → obs` and `step(action) → StepOutcome`.
//!
//! * Actions: 2 values in [−1, 1] (clipped): `[0]` gearbox offset command × actuator travel
//!   (> 0 toward the right wing), `[1]` throttle, duty = (a + 1)/2. Non-finite values are
//!   rejected with an error and change nothing.
//! * Control rate `control_rate_hz` (default 50 Hz); each control step integrates
//!   `round(1/(rate·dt))` physics steps of `params.numerics.dt`.
//! * Determinism: one ChaCha8 stream per environment, seeded by `reset(Some(seed))`; draws happen
//!   in a fixed order — at reset: domain randomisation, initial perturbation, task targets, wind
//!   state, sensor biases; per control step: turbulence (per physics step) then sensor noise.
//!   `reset(None)` continues the stream (Gymnasium semantics).
//! * Outcomes: reward = sum of the task's named terms; `terminated` (task criteria or
//!   divergence) and `truncated` (time limit, `max_episode_steps`) are kept apart; at the
//!   episode end `is_success` and the task's metrics are filled. Divergence (non-finite or
//!   absurd state) ends the episode with `diverged = true` and returns the last finite
//!   observation, never a NaN.
//! * No allocation per step: buffers are sized at construction.

use std::sync::Arc;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::tethered::{TetheredBed, TetheredConfig, TetheredDrive};
use crate::analysis::trim::{trim, Trim, TrimError};
use crate::error::{check, check_count, ConfigError};
use crate::math::rng::standard_normal_pair;
use crate::model::body::BodyState;
use crate::model::params::Params;
use crate::model::vehicle::{Controls, Vehicle, IC, IENERGY, IQ1, IQ1D, NX};
use crate::model::wind::{Wind, WindConfig};
use crate::rl::realism::{
    Randomization, SensorConfig, ServoConfig, RANDOMIZATION_DRAWS, V1_RANDOMIZATION_DRAWS,
};
use crate::rl::registry::{self, Setting, LATEST_VERSION};
use crate::rl::sensors::{Onboard, OnboardConfig, Truth};
use crate::rl::task::altitude::{AltitudeConfig, AltitudeTask};
use crate::rl::task::cruise::{CruiseConfig, CruiseTask};
use crate::rl::task::gust::{GustConfig, GustTask};
use crate::rl::task::heading::{HeadingConfig, HeadingTask};
use crate::rl::task::recovery::{RecoveryConfig, RecoveryTask, RECOVERY_START_ALTITUDE_M};
use crate::rl::task::tethered::{TetheredTask, TetheredTaskConfig};
use crate::rl::task::waypoints::{self as waypoints_task, WaypointsConfig, WaypointsTask};
use crate::rl::task::{
    self, CycleMean, ObsField, Snapshot, TaskKind, MAX_METRICS, MAX_OBS, MAX_TARGETS, MAX_TERMS,
};

/// Number of action entries.
pub const ACTION_DIM: usize = 2;

/// Largest free-flight physics step [s]: the default, 20/3 ms. RK4 keeps the body's roll
/// subsidence (−179 1/s at the 5 m/s trim) stable up to 15.5 ms at the trim, but it is faster
/// in an upset (higher airspeed and rates): at 10 ms the Recovery baseline crashes on 18 of
/// 100 held-out seeds, at 20/3 ms on none (`tests/tasks.rs`, docs/flight_modes.md).
pub const MAX_FREE_FLIGHT_DT: f64 = 1.0 / 150.0;

/// What a free-flight environment observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    /// The true state (v0; debugging and privileged critics), with the optional white noise
    /// of `sensors`. Layout: the task's `OBS` table.
    #[default]
    State,
    /// The onboard sensors and estimator ([`crate::rl::sensors`]; v1 free flight). Layout:
    /// the task's `OBS_SENSED` table.
    Sensors,
}

/// Everything that configures an environment (serde: every field optional in files, unknown
/// keys rejected). Build with [`EnvConfig::for_task`] and override fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// The task.
    pub task: TaskKind,
    /// Configuration version whose defaults the other fields start from (0 or 1;
    /// [`crate::rl::registry`]). An override of `version` picks the base before the other
    /// overrides apply.
    #[serde(default)]
    pub version: u32,
    /// Evaluation setting ([`Setting`]: `"default"` or `"robust"`), applied to the version's
    /// defaults before the other overrides.
    #[serde(default)]
    pub setting: Setting,
    /// Free flight: what the observation is made of (`"state"` or `"sensors"`).
    #[serde(default)]
    pub observation: Observation,
    /// The onboard sensors and estimator (used with `observation = "sensors"`).
    #[serde(default)]
    pub onboard: OnboardConfig,
    /// Gearbox servo zero offset, deadband and backlash (free flight).
    #[serde(default)]
    pub servo: ServoConfig,
    /// Vehicle parameters (tethered: the "paper" preset; free flight: "free_flight").
    pub params: Params,
    /// Control (action) rate [Hz]; 1/rate must be a whole number of physics steps.
    pub control_rate_hz: f64,
    /// Time limit in control steps (truncation).
    pub max_episode_steps: usize,
    /// Free flight: trim airspeed [m/s] (the tail incidence is trimmed for it).
    pub trim_airspeed: f64,
    /// Free flight: start altitude above ground [m].
    pub start_altitude: f64,
    /// Free flight: scale of the random initial perturbation (1 = default: ±0.3 m/s speed,
    /// ±3° roll, ±2° pitch, ±0.1 rad/s rates, ±3 % crank speed; 0 = exactly trimmed).
    pub initial_perturbation: f64,
    /// Free flight: draw the initial heading uniformly in ±180° (else 0).
    pub random_initial_heading: bool,
    /// Wind, turbulence and gusts (free flight).
    pub wind: WindConfig,
    /// Sensor noise, bias and observation delay.
    pub sensors: SensorConfig,
    /// Actuator delay in control steps.
    pub actuator_delay_steps: usize,
    /// Domain randomisation.
    pub randomization: Randomization,
    /// Tethered task settings.
    pub tethered: TetheredTaskConfig,
    /// Cruise task settings.
    pub cruise: CruiseConfig,
    /// Heading task settings.
    pub heading: HeadingConfig,
    /// Altitude task settings.
    #[serde(default)]
    pub altitude: AltitudeConfig,
    /// Gust task settings.
    #[serde(default)]
    pub gust: GustConfig,
    /// Recovery task settings.
    #[serde(default)]
    pub recovery: RecoveryConfig,
    /// Waypoint task settings (and its GNSS-like sensor).
    #[serde(default)]
    pub waypoints: WaypointsConfig,
}

impl EnvConfig {
    /// Defaults of a task at its first registered version (0 for the first three tasks).
    pub fn for_task(task: TaskKind) -> Self {
        Self::for_version(task, registry::first_version(task))
    }

    /// Defaults of a task at a configuration version ([`crate::rl::registry`]; versions
    /// above [`LATEST_VERSION`] give the latest).
    pub fn for_version(task: TaskKind, version: u32) -> Self {
        let version = version.min(LATEST_VERSION);
        let mut c = Self::v0(task);
        c.version = version;
        if let Some(s) = registry::spec(task, version) {
            c.max_episode_steps = s.max_episode_steps;
        }
        if version >= 1 {
            match task {
                TaskKind::Tethered => c.sensors.noise_scale = 1.0,
                _ => {
                    c.observation = Observation::Sensors;
                    c.servo = ServoConfig::v1();
                    c.randomization = Randomization::v1();
                    c.cruise.action_rate_scale = 0.05;
                    c.heading.action_rate_scale = 0.05;
                    c.altitude.action_rate_scale = 0.05;
                    c.gust.action_rate_scale = 0.05;
                    c.recovery.action_rate_scale = 0.05;
                    c.waypoints.action_rate_scale = 0.05;
                }
            }
        }
        c
    }

    fn v0(task: TaskKind) -> Self {
        let (params, steps, wind) = match task {
            TaskKind::Tethered => (Params::paper(), 500, WindConfig::default()),
            TaskKind::Cruise | TaskKind::Waypoints => (
                Params::free_flight(),
                1000,
                WindConfig {
                    turbulence: crate::model::wind::Turbulence::Light,
                    ..WindConfig::default()
                },
            ),
            TaskKind::Gust => (
                Params::free_flight(),
                1000,
                WindConfig {
                    turbulence: crate::model::wind::Turbulence::Moderate,
                    ..WindConfig::default()
                },
            ),
            TaskKind::Heading | TaskKind::Altitude | TaskKind::Recovery => {
                (Params::free_flight(), 1000, WindConfig::default())
            }
        };
        Self {
            task,
            version: 0,
            observation: Observation::State,
            onboard: OnboardConfig::default(),
            servo: ServoConfig::default(),
            params,
            control_rate_hz: 50.0,
            max_episode_steps: steps,
            trim_airspeed: 5.0,
            start_altitude: if task == TaskKind::Recovery {
                RECOVERY_START_ALTITUDE_M
            } else {
                20.0
            },
            initial_perturbation: 1.0,
            random_initial_heading: true,
            wind,
            sensors: SensorConfig::default(),
            actuator_delay_steps: 0,
            randomization: Randomization::default(),
            tethered: TetheredTaskConfig::default(),
            cruise: CruiseConfig::default(),
            heading: HeadingConfig::default(),
            altitude: AltitudeConfig::default(),
            gust: GustConfig::default(),
            recovery: RecoveryConfig::default(),
            waypoints: WaypointsConfig::default(),
            setting: Setting::Default,
        }
    }

    /// Defaults of `task` with a (partial) JSON object of overrides applied: objects merge key
    /// by key, unknown keys are rejected by name; the result is validated.
    pub fn with_overrides(task: TaskKind, over: serde_json::Value) -> Result<Self, ConfigError> {
        let version = match over.get("version") {
            None => registry::first_version(task),
            Some(v) => match v.as_u64() {
                Some(n) if n <= LATEST_VERSION as u64 => n as u32,
                _ => {
                    return Err(ConfigError::Invalid {
                        field: "version".into(),
                        message: format!(
                            "{v} is not a configuration version (0..={LATEST_VERSION})"
                        ),
                    })
                }
            },
        };
        let mut base = Self::for_version(task, version);
        // the setting's sensor part depends on the observation the configuration ends with
        // (an invalid value is refused by name by the overlay below)
        if let Some(o) = over.get("observation") {
            if let Ok(o) = serde_json::from_value::<Observation>(o.clone()) {
                base.observation = o;
            }
        }
        match over.get("setting") {
            None => {}
            Some(v) => match v.as_str().and_then(Setting::parse) {
                Some(setting) => setting.apply(&mut base),
                None => {
                    return Err(ConfigError::Invalid {
                        field: "setting".into(),
                        message: format!(
                            "{v} is not an evaluation setting (\"default\" or \"robust\")"
                        ),
                    })
                }
            },
        }
        if let Some(t) = over.get("task") {
            if t.as_str() != Some(task.name()) {
                return Err(ConfigError::Invalid {
                    field: "task".into(),
                    message: format!("{t} does not match the environment's task {:?}", task.name()),
                });
            }
        }
        let cfg: Self = crate::model::params::overlay_value(&base, over)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Physics substeps per control step.
    pub fn substeps(&self) -> Result<usize, ConfigError> {
        check("control_rate_hz", self.control_rate_hz, 1.0, 1000.0)?;
        let ratio = 1.0 / (self.control_rate_hz * self.params.numerics.dt);
        let n = ratio.round();
        if n < 1.0 || (ratio - n).abs() > 1e-6 {
            return Err(ConfigError::Invalid {
                field: "control_rate_hz".into(),
                message: format!(
                    "1/control_rate_hz = {} s is not a whole number of physics steps of params.numerics.dt = {} s",
                    1.0 / self.control_rate_hz,
                    self.params.numerics.dt
                ),
            });
        }
        Ok(n as usize)
    }

    /// Check every setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.params.validate()?;
        self.substeps()?;
        if self.task != TaskKind::Tethered && self.params.numerics.dt > MAX_FREE_FLIGHT_DT + 1e-12 {
            return Err(ConfigError::OutOfRange {
                field: "params.numerics.dt".into(),
                value: self.params.numerics.dt,
                lo: 1e-6,
                hi: MAX_FREE_FLIGHT_DT,
            });
        }
        check_count("max_episode_steps", self.max_episode_steps, 1, 10_000_000)?;
        check("trim_airspeed", self.trim_airspeed, 3.0, 9.0)?;
        check("start_altitude", self.start_altitude, 1.0, 1000.0)?;
        check("initial_perturbation", self.initial_perturbation, 0.0, 5.0)?;
        self.wind
            .validate()
            .map_err(|e| ConfigError::Invalid { field: "wind".into(), message: e.to_string() })?;
        self.sensors.validate()?;
        check_count("version", self.version as usize, 0, LATEST_VERSION as usize)?;
        if self.task == TaskKind::Tethered && self.observation == Observation::Sensors {
            return Err(ConfigError::Invalid {
                field: "observation".into(),
                message: "\"sensors\" is the free-flight onboard sensor model; the tethered bed observes its instruments (\"state\")".into(),
            });
        }
        self.onboard.validate()?;
        self.servo.validate()?;
        check_count("actuator_delay_steps", self.actuator_delay_steps, 0, 50)?;
        self.randomization.validate()?;
        self.tethered.validate()?;
        self.cruise.validate()?;
        self.heading.validate()?;
        self.altitude.validate()?;
        self.gust.validate()?;
        self.recovery.validate()?;
        self.waypoints.validate(self.control_rate_hz)?;
        Ok(())
    }

    /// Episode length [s].
    pub fn episode_seconds(&self) -> f64 {
        self.max_episode_steps as f64 / self.control_rate_hz
    }
}

/// Errors of the environment API.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The free-flight trim failed.
    #[error(transparent)]
    Trim(#[from] TrimError),
    /// An invalid action (the environment is unchanged).
    #[error("invalid action: {0}")]
    Action(String),
    /// `step` before `reset`, or after the episode ended.
    #[error("{0}")]
    NeedsReset(&'static str),
    /// An output buffer of the wrong length.
    #[error("observation buffer has length {got}, expected {expected}")]
    Buffer {
        /// Given length.
        got: usize,
        /// Required length.
        expected: usize,
    },
}

/// Result of one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Reward (sum of the terms).
    pub reward: f64,
    /// Episode ended by the task or divergence.
    pub terminated: bool,
    /// Episode ended by the time limit.
    pub truncated: bool,
    /// The physics diverged (implies `terminated`).
    pub diverged: bool,
    /// Reward terms, in the order of [`Env::term_names`].
    pub terms: [f64; MAX_TERMS],
    /// At the episode end: success.
    pub is_success: bool,
    /// At the episode end: metrics in the order of [`Env::metric_names`].
    pub metrics: [f64; MAX_METRICS],
}

impl StepOutcome {
    /// Episode over (terminated or truncated).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

#[derive(Debug, Clone)]
enum Plant {
    Tethered(Box<TetheredBed>),
    Free { vehicle: Box<Vehicle>, x: [f64; NX], wind: Box<Wind> },
}

#[derive(Debug, Clone)]
enum Task {
    Tethered(Box<TetheredTask>),
    Cruise(CruiseTask),
    Heading(HeadingTask),
    Altitude(AltitudeTask),
    Gust(GustTask),
    Recovery(RecoveryTask),
    Waypoints(Box<WaypointsTask>),
}

/// Optional per-reset overrides.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResetOptions {
    /// Heading task: target heading relative to the initial heading [rad].
    pub target_heading: Option<f64>,
    /// Free flight: initial heading [rad].
    pub initial_heading: Option<f64>,
    /// Waypoint task: the gate centres [m] relative to the start position, in the start
    /// heading's frame (x forward, y left, z up), instead of the random ones.
    pub gates: Option<[[f64; 3]; waypoints_task::GATES]>,
}

/// One environment.
#[derive(Debug, Clone)]
pub struct Env {
    /// The configuration (immutable; shared by the clones a batch makes of one env).
    cfg: Arc<EnvConfig>,
    /// The nominal parameters with the trimmed tail incidence (immutable, shared as `cfg`).
    nominal: Arc<Params>,
    trim: Option<Trim>,
    plant: Plant,
    task: Task,
    rng: ChaCha8Rng,
    substeps: usize,
    dt: f64,
    obs_dim: usize,
    steps: usize,
    active: bool,
    prev_action: [f64; 2],
    throttle: f64,
    applied_offset: f64,
    action_queue: Vec<[f64; 2]>,
    queue_head: usize,
    obs_queue: Vec<f64>,
    obs_head: usize,
    bias: [f64; MAX_OBS],
    last_obs: [f64; MAX_OBS],
    snap: Snapshot,
    ema: CycleMean,
    /// The onboard sensors (`observation = "sensors"`).
    onboard: Option<Box<Onboard>>,
    /// Cycle-mean filter of the sensed signals.
    sensed_ema: CycleMean,
    /// Output of the servo's play operator [m].
    servo_out: f64,
    /// Servo zero offset of this episode [m].
    servo_bias: f64,
}

/// EMA time constant of the cycle-mean signals [s].
const MEAN_TAU: f64 = 0.2;

/// The key of a task target in infos and states, from its name and unit ([`Env::targets`]):
/// `<name>_<unit>` with the unit lower-cased, spaces dropped and `/` as `_`
/// (`target_heading_rad`, `target_yaw_moment_nm`, `target_airspeed_m_s`). One function for
/// every binding and transport, so their keys cannot drift apart.
pub fn target_key(name: &str, unit: &str) -> String {
    format!("{name}_{}", unit.replace(' ', "").replace('/', "_").to_lowercase())
}

impl Env {
    /// Build an environment (runs the free-flight trim once).
    pub fn new(cfg: EnvConfig) -> Result<Self, EnvError> {
        cfg.validate()?;
        let substeps = cfg.substeps()?;
        let episode_s = cfg.episode_seconds();
        let mut nominal = cfg.params.clone();
        let (plant, trim_result, task) = match cfg.task {
            TaskKind::Tethered => {
                let t = &cfg.tethered;
                let bed = TetheredBed::new(
                    &nominal,
                    TetheredConfig {
                        speed: t.speed,
                        theta_a: t.theta_a_deg.to_radians(),
                        drive: TetheredDrive::Throttle(0.55),
                        offset: 0.0,
                    },
                )?;
                (
                    Plant::Tethered(Box::new(bed)),
                    None,
                    Task::Tethered(Box::new(TetheredTask::new(t.clone(), episode_s))),
                )
            }
            kind => {
                let tr = trim(&nominal, Some(cfg.trim_airspeed))?;
                nominal.tail.horizontal.incidence = tr.tail_incidence;
                let vehicle = Vehicle::new(&nominal)?;
                let wind = Wind::new(cfg.wind.clone(), vehicle.airframe()).map_err(|e| {
                    ConfigError::Invalid { field: "wind".into(), message: e.to_string() }
                })?;
                let v = tr.airspeed;
                let task = match kind {
                    TaskKind::Cruise => {
                        Task::Cruise(CruiseTask::new(cfg.cruise.clone(), v, episode_s))
                    }
                    TaskKind::Altitude => {
                        Task::Altitude(AltitudeTask::new(cfg.altitude.clone(), v, episode_s))
                    }
                    TaskKind::Gust => Task::Gust(GustTask::new(cfg.gust.clone(), v, episode_s)),
                    TaskKind::Recovery => Task::Recovery(RecoveryTask::new(
                        cfg.recovery.clone(),
                        v,
                        tr.pitch_mean,
                        episode_s,
                    )),
                    TaskKind::Waypoints => Task::Waypoints(Box::new(WaypointsTask::new(
                        cfg.waypoints.clone(),
                        v,
                        episode_s,
                        1.0 / cfg.control_rate_hz,
                        cfg.observation == Observation::Sensors,
                    ))),
                    _ => Task::Heading(HeadingTask::new(cfg.heading.clone(), v, episode_s)),
                };
                let x = tr.state;
                (
                    Plant::Free { vehicle: Box::new(vehicle), x, wind: Box::new(wind) },
                    Some(tr),
                    task,
                )
            }
        };
        let obs_dim = Self::fields_of(cfg.task, cfg.observation).len();
        let dt = nominal.numerics.dt;
        let onboard = (cfg.observation == Observation::Sensors).then(|| {
            Box::new(Onboard::new(cfg.onboard.clone(), nominal.gravity, nominal.aero.rho))
        });
        Ok(Self {
            onboard,
            sensed_ema: CycleMean::default(),
            servo_out: 0.0,
            servo_bias: 0.0,
            action_queue: vec![[0.0; 2]; cfg.actuator_delay_steps + 1],
            queue_head: 0,
            obs_queue: vec![0.0; obs_dim * (cfg.sensors.delay_steps + 1)],
            obs_head: 0,
            cfg: Arc::new(cfg),
            nominal: Arc::new(nominal),
            trim: trim_result,
            plant,
            task,
            rng: ChaCha8Rng::seed_from_u64(0),
            substeps,
            dt,
            obs_dim,
            steps: 0,
            active: false,
            prev_action: [0.0; 2],
            throttle: 0.0,
            applied_offset: 0.0,
            bias: [0.0; MAX_OBS],
            last_obs: [0.0; MAX_OBS],
            snap: Snapshot::default(),
            ema: CycleMean::default(),
        })
    }

    /// The observation layout of `kind` with `observation`.
    pub fn fields_of(kind: TaskKind, observation: Observation) -> &'static [ObsField] {
        match (kind, observation) {
            (TaskKind::Tethered, _) => &task::tethered::OBS,
            (TaskKind::Cruise, Observation::State) => &task::cruise::OBS,
            (TaskKind::Cruise, Observation::Sensors) => &task::cruise::OBS_SENSED,
            (TaskKind::Heading, Observation::State) => &task::heading::OBS,
            (TaskKind::Heading, Observation::Sensors) => &task::heading::OBS_SENSED,
            (TaskKind::Altitude, Observation::State) => &task::altitude::OBS,
            (TaskKind::Altitude, Observation::Sensors) => &task::altitude::OBS_SENSED,
            (TaskKind::Gust, Observation::State) => &task::gust::OBS,
            (TaskKind::Gust, Observation::Sensors) => &task::gust::OBS_SENSED,
            (TaskKind::Recovery, Observation::State) => &task::recovery::OBS,
            (TaskKind::Recovery, Observation::Sensors) => &task::recovery::OBS_SENSED,
            (TaskKind::Waypoints, Observation::State) => &task::waypoints::OBS,
            (TaskKind::Waypoints, Observation::Sensors) => &task::waypoints::OBS_SENSED,
        }
    }

    /// Observation layout.
    pub fn obs_fields(&self) -> &'static [ObsField] {
        Self::fields_of(self.cfg.task, self.cfg.observation)
    }

    /// The onboard sensors and estimator (`observation = "sensors"`).
    pub fn onboard(&self) -> Option<&Onboard> {
        self.onboard.as_deref()
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Names of the reward terms.
    pub fn term_names(&self) -> &'static [&'static str] {
        match self.cfg.task {
            TaskKind::Tethered => &task::tethered::TERMS,
            TaskKind::Cruise => &task::cruise::TERMS,
            TaskKind::Heading => &task::heading::TERMS,
            TaskKind::Altitude => &task::altitude::TERMS,
            TaskKind::Gust => &task::gust::TERMS,
            TaskKind::Recovery => &task::recovery::TERMS,
            TaskKind::Waypoints => &task::waypoints::TERMS,
        }
    }

    /// Names of the episode metrics.
    pub fn metric_names(&self) -> &'static [&'static str] {
        match self.cfg.task {
            TaskKind::Tethered => &task::tethered::METRICS,
            TaskKind::Cruise => &task::cruise::METRICS,
            TaskKind::Heading => &task::heading::METRICS,
            TaskKind::Altitude => &task::altitude::METRICS,
            TaskKind::Gust => &task::gust::METRICS,
            TaskKind::Recovery => &task::recovery::METRICS,
            TaskKind::Waypoints => &task::waypoints::METRICS,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The free-flight trim (None for the tethered task).
    pub fn trim(&self) -> Option<&Trim> {
        self.trim.as_ref()
    }

    /// Control step [s].
    pub fn control_dt(&self) -> f64 {
        self.dt * self.substeps as f64
    }

    /// The true vehicle state after the last reset or step.
    pub fn snapshot(&self) -> &Snapshot {
        &self.snap
    }

    /// Each wing's stroke at the current gearbox offset: (bottom, top) wing angles [rad] of the
    /// right and the left wing above the body's lateral axis (the linkage angle plus the root
    /// dihedral, as [`Snapshot::wing_angles`]), from the env's own linkage (computed on demand,
    /// for renderers: two linkage evaluations).
    pub fn wing_strokes(&self) -> [[f64; 2]; 2] {
        let (geometry, c) = match &self.plant {
            Plant::Tethered(b) => (&b.model().geometry, b.crank_state().2),
            Plant::Free { vehicle, x, .. } => (&vehicle.flapping().geometry, x[IC]),
        };
        let dih = self.nominal.wing.root_dihedral;
        geometry.strokes(c).map(|[lo, hi]| [lo + dih, hi + dih])
    }

    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> usize {
        self.steps
    }

    /// The random stream's seed and word position (for snapshots: restoring both before a
    /// `reset(None)` replays the same episode).
    pub fn rng_state(&self) -> ([u8; 32], u128) {
        (self.rng.get_seed(), self.rng.get_word_pos())
    }

    /// Restore a state from [`Env::rng_state`].
    pub fn set_rng_state(&mut self, seed: [u8; 32], word_pos: u128) {
        self.rng = ChaCha8Rng::from_seed(seed);
        self.rng.set_word_pos(word_pos);
    }

    /// The waypoint task's gate centres (world frame [m]) and how many are passed (None for
    /// the other tasks): what the renderer draws.
    pub fn gates(&self) -> Option<(&[[f64; 3]; waypoints_task::GATES], usize)> {
        match &self.task {
            Task::Waypoints(t) => Some((&t.gates, t.passed)),
            _ => None,
        }
    }

    /// Task targets: (name, value, unit) for the state readout ([`target_key`] names them).
    pub fn targets(&self) -> [(&'static str, f64, &'static str); MAX_TARGETS] {
        match &self.task {
            Task::Tethered(t) => {
                let (f, m) = t.targets(self.snap.time);
                [("target_frequency", f, "Hz"), ("target_yaw_moment", m, "N m")]
            }
            Task::Cruise(t) => [
                ("target_altitude", t.flight.target_altitude, "m"),
                ("target_airspeed", self.trim_airspeed(), "m/s"),
            ],
            Task::Heading(t) => [
                ("target_heading", t.target_heading, "rad"),
                ("target_altitude", t.flight.target_altitude, "m"),
            ],
            Task::Altitude(t) => [
                ("target_heading", t.target_heading, "rad"),
                ("target_altitude", t.target(self.snap.time).0, "m"),
            ],
            Task::Gust(t) => [
                ("target_heading", t.target_heading, "rad"),
                ("target_altitude", t.flight.target_altitude, "m"),
            ],
            Task::Recovery(t) => [
                ("target_pitch", t.trim_pitch, "rad"),
                ("target_altitude", t.flight.target_altitude, "m"),
            ],
            Task::Waypoints(t) => [
                ("target_bearing", t.target_bearing(), "rad"),
                ("target_altitude", t.flight.target_altitude, "m"),
            ],
        }
    }

    fn trim_airspeed(&self) -> f64 {
        self.trim.as_ref().map(|t| t.airspeed).unwrap_or(0.0)
    }

    fn normals(&mut self, out: &mut [f64]) {
        let mut i = 0;
        while i < out.len() {
            let (a, b) = standard_normal_pair(&mut self.rng);
            out[i] = a;
            if i + 1 < out.len() {
                out[i + 1] = b;
            }
            i += 2;
        }
    }

    /// Start an episode. `seed = Some(s)` reseeds the stream; `None` continues it.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
        obs: &mut [f32],
    ) -> Result<(), EnvError> {
        if obs.len() != self.obs_dim {
            return Err(EnvError::Buffer { got: obs.len(), expected: self.obs_dim });
        }
        if let Some(g) = &options.gates {
            if !matches!(self.task, Task::Waypoints(_)) {
                return Err(EnvError::Config(ConfigError::Invalid {
                    field: "reset options gates".into(),
                    message: format!(
                        "is an option of the waypoints task, not of {:?}",
                        self.cfg.task.name()
                    ),
                }));
            }
            waypoints_task::check_gates(g, self.cfg.start_altitude)?;
        }
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        // 1. domain randomisation
        let mut servo_bias_mm = self.cfg.servo.bias_mm;
        let params = if self.cfg.randomization.enabled {
            let mut u = [0.0; RANDOMIZATION_DRAWS];
            for v in &mut u {
                *v = self.rng.gen_range(-1.0..1.0);
            }
            let mut p = self.cfg.randomization.apply(&self.nominal, &u);
            if self.cfg.randomization.has_v1_ranges() {
                let mut w = [0.0; V1_RANDOMIZATION_DRAWS];
                for v in &mut w {
                    *v = self.rng.gen_range(-1.0..1.0);
                }
                servo_bias_mm += self.cfg.randomization.apply_v1(&mut p, &w);
            }
            p.validate()?;
            Some(p)
        } else {
            None
        };
        self.servo_bias = servo_bias_mm * 1e-3;
        self.servo_out = self.servo_bias;
        // 2. plant and 3. task
        match (&mut self.plant, &mut self.task) {
            (Plant::Tethered(bed), Task::Tethered(t)) => {
                let p = params.as_ref().unwrap_or(&self.nominal);
                let tc = &self.cfg.tethered;
                **bed = TetheredBed::new(
                    p,
                    TetheredConfig {
                        speed: tc.speed,
                        theta_a: tc.theta_a_deg.to_radians(),
                        drive: TetheredDrive::Throttle(0.55),
                        offset: 0.0,
                    },
                )?;
                t.reset(&mut self.rng);
                self.throttle = 0.55;
            }
            (Plant::Free { vehicle, x, wind }, task) => {
                if let Some(p) = &params {
                    **vehicle = Vehicle::new(p)?;
                    wind.set_airframe(vehicle.airframe());
                }
                let tr = self.trim.as_ref().expect("free flight has a trim");
                let k = self.cfg.initial_perturbation;
                let mut u = [0.0; 9];
                for v in &mut u {
                    *v = self.rng.gen_range(-1.0..1.0);
                }
                let heading =
                    options.initial_heading.unwrap_or(if self.cfg.random_initial_heading {
                        u[8] * std::f64::consts::PI
                    } else {
                        0.0
                    });
                *x = perturbed_state(&tr.state, self.cfg.start_altitude, heading, k, &u);
                match task {
                    Task::Cruise(t) => t.reset(&mut self.rng, self.cfg.start_altitude),
                    Task::Heading(t) => {
                        t.reset(&mut self.rng, heading, self.cfg.start_altitude);
                        if let Some(rel) = options.target_heading {
                            t.set_target(heading, rel);
                        }
                    }
                    Task::Altitude(t) => t.reset(&mut self.rng, heading, self.cfg.start_altitude),
                    Task::Gust(t) => t.reset(&mut self.rng, heading, self.cfg.start_altitude),
                    Task::Recovery(t) => {
                        t.reset(&mut self.rng, self.cfg.start_altitude);
                        t.apply(x, heading);
                    }
                    Task::Waypoints(t) => {
                        let start = [x[0], x[1], x[2]];
                        t.reset(&mut self.rng, start, heading);
                        if let Some(g) = &options.gates {
                            t.set_gates(g, start, heading);
                        }
                    }
                    Task::Tethered(_) => unreachable!(),
                }
                wind.reset(&mut self.rng);
                self.throttle = tr.throttle;
            }
            _ => unreachable!("plant and task are built together"),
        }
        // 5. sensor biases
        let mut b = [0.0; MAX_OBS];
        if self.cfg.sensors.bias_scale > 0.0 {
            let n = self.obs_dim;
            self.normals(&mut b[..n]);
            let fields = self.obs_fields();
            for i in 0..n {
                b[i] *= self.cfg.sensors.bias_scale * fields[i].sigma;
            }
        }
        self.bias = b;
        self.steps = 0;
        self.active = true;
        self.applied_offset = 0.0;
        self.prev_action = match &self.plant {
            Plant::Free { .. } => [0.0, 2.0 * self.throttle - 1.0],
            Plant::Tethered(_) => [0.0, 0.1],
        };
        for a in &mut self.action_queue {
            *a = self.prev_action;
        }
        self.queue_head = 0;
        self.ema = CycleMean::default();
        self.snap = self.measure(0.0);
        self.ema = self.snap.mean;
        // 6. onboard sensors (their own stream, seeded by one word of the env's)
        if let (Some(ob), Plant::Free { x, wind, .. }) = (self.onboard.as_deref_mut(), &self.plant)
        {
            let v = Vector3::new(x[3], x[4], x[5]);
            let w = wind.sample(0.0, &Vector3::new(x[0], x[1], x[2]), &v).wings_w;
            let truth = truth_of(x, &v, &w, 0.0, self.nominal.gravity);
            ob.reset(&mut self.rng, truth, self.snap.current, self.snap.battery_voltage);
            ob.set_initial_frequency(x[IQ1D] / std::f64::consts::TAU);
            self.sensed_ema = sensed_mean(ob.reading(), &self.snap.mean);
        }
        let mut o = [0.0; MAX_OBS];
        self.observe(&mut o);
        for k in 0..=self.cfg.sensors.delay_steps {
            self.obs_queue[k * self.obs_dim..(k + 1) * self.obs_dim]
                .copy_from_slice(&o[..self.obs_dim]);
        }
        self.obs_head = 0;
        self.emit(&o, obs);
        Ok(())
    }

    /// Advance one control step.
    pub fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if obs.len() != self.obs_dim {
            return Err(EnvError::Buffer { got: obs.len(), expected: self.obs_dim });
        }
        if action.len() != ACTION_DIM {
            return Err(EnvError::Action(format!(
                "expected {ACTION_DIM} values, got {}",
                action.len()
            )));
        }
        if let Some(i) = action.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::Action(format!("action[{i}] = {} is not finite", action[i])));
        }
        if !self.active {
            return Err(EnvError::NeedsReset(
                "step() called before reset() or after the episode ended; call reset() first",
            ));
        }
        let a = [(action[0] as f64).clamp(-1.0, 1.0), (action[1] as f64).clamp(-1.0, 1.0)];
        // actuator delay: the queue holds the last `delay + 1` commands
        let n = self.action_queue.len();
        self.action_queue[self.queue_head] = a;
        self.queue_head = (self.queue_head + 1) % n;
        let applied = self.action_queue[self.queue_head % n];
        // the ESC takes the duty at the control rate, slew-limited (`motor.duty_slew_per_s`)
        let command = 0.5 * (applied[1] + 1.0);
        let slew = self.nominal.motor.duty_slew_per_s * self.control_dt();
        let throttle = if slew > 0.0 {
            self.throttle + (command - self.throttle).clamp(-slew, slew)
        } else {
            command
        };
        self.throttle = throttle;
        self.applied_offset = applied[0];
        let play = self.cfg.servo.width() > 0.0 || self.servo_bias != 0.0;
        let mut diverged = false;
        let t0 = self.snap.time;
        match &mut self.plant {
            Plant::Tethered(bed) => {
                bed.set_drive(TetheredDrive::Throttle(throttle));
                let travel = bed.offset_command().1;
                bed.set_offset_command(applied[0] * travel);
                for _ in 0..self.substeps {
                    bed.step();
                    let (q, w, c) = bed.crank_state();
                    if !(q.is_finite() && w.is_finite() && c.is_finite()) || w.abs() > 500.0 {
                        diverged = true;
                        break;
                    }
                }
            }
            Plant::Free { vehicle, x, wind } => {
                let mut offset_cmd = applied[0] * vehicle.servo().travel();
                if play {
                    self.servo_out =
                        self.cfg.servo.play(self.servo_out, offset_cmd + self.servo_bias);
                    offset_cmd = self.servo_out;
                }
                let controls = Controls { throttle, offset_cmd };
                // the wind reads its frozen field along the path held over the control step
                let (pos, vel) =
                    (Vector3::from(self.snap.position_w), Vector3::from(self.snap.velocity_w));
                let mut onboard = self.onboard.as_deref_mut();
                let g = self.nominal.gravity;
                let task_gusts = match &self.task {
                    Task::Gust(tk) => Some(&tk.gusts[..]),
                    _ => None,
                };
                for k in 0..self.substeps {
                    let t = t0 + (k + 1) as f64 * self.dt;
                    let mut air = wind.step(t, self.dt, &pos, &vel, &mut self.rng);
                    if let Some(gusts) = task_gusts {
                        add_gusts(&mut air, gusts, t, wind, &pos, &vel);
                    }
                    let v0 = Vector3::new(x[3], x[4], x[5]);
                    vehicle.step_in(x, &controls, &air, self.dt);
                    if !state_is_sane(x) {
                        diverged = true;
                        break;
                    }
                    if let Some(ob) = onboard.as_deref_mut() {
                        ob.physics_step(truth_of(x, &v0, &air.wings_w, self.dt, g), self.dt);
                    }
                }
            }
        }
        self.steps += 1;
        let t = t0 + self.control_dt();
        let mut out = StepOutcome {
            reward: 0.0,
            terminated: false,
            truncated: false,
            diverged,
            terms: [0.0; MAX_TERMS],
            is_success: false,
            metrics: [0.0; MAX_METRICS],
        };
        if diverged {
            out.terminated = true;
            self.snap.time = t;
            let last = self.last_obs;
            self.emit_raw(&last, obs);
        } else {
            let mut snap = self.measure(t);
            let f = -crate::math::portable::exp_m1(-self.control_dt() / MEAN_TAU);
            let m = &mut self.ema;
            let s = &snap.mean;
            m.climb_rate += f * (s.climb_rate - m.climb_rate);
            m.airspeed += f * (s.airspeed - m.airspeed);
            m.roll += f * (s.roll - m.roll);
            m.pitch += f * (s.pitch - m.pitch);
            m.yaw_rate += f * (s.yaw_rate - m.yaw_rate);
            m.yaw_moment += f * (s.yaw_moment - m.yaw_moment);
            m.frequency += f * (s.frequency - m.frequency);
            snap.mean = *m;
            self.snap = snap;
            let cdt = self.control_dt();
            if let Some(ob) = self.onboard.as_deref_mut() {
                let r = ob.control_step(cdt, snap.current, snap.battery_voltage);
                let s = sensed_mean(r, &snap.mean);
                let m = &mut self.sensed_ema;
                m.climb_rate += f * (s.climb_rate - m.climb_rate);
                m.airspeed += f * (s.airspeed - m.airspeed);
                m.roll += f * (s.roll - m.roll);
                m.pitch += f * (s.pitch - m.pitch);
                m.yaw_rate += f * (s.yaw_rate - m.yaw_rate);
                m.yaw_moment = s.yaw_moment;
                m.frequency += f * (s.frequency - m.frequency);
            }
            let prev = self.prev_action;
            let ts = match &mut self.task {
                Task::Tethered(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
                Task::Cruise(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
                Task::Heading(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
                Task::Altitude(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
                Task::Gust(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
                Task::Recovery(tk) => tk.step(&self.snap, a, prev, cdt, &mut out.terms),
                Task::Waypoints(tk) => tk.step(&self.snap, a, prev, &mut out.terms),
            };
            out.terminated = ts.terminated;
            out.reward = out.terms.iter().sum();
            let mut o = [0.0; MAX_OBS];
            self.observe(&mut o);
            self.prev_action = a;
            // observation delay
            let n = self.obs_dim;
            let slots = self.cfg.sensors.delay_steps + 1;
            self.obs_queue[self.obs_head * n..(self.obs_head + 1) * n].copy_from_slice(&o[..n]);
            self.obs_head = (self.obs_head + 1) % slots;
            let mut delayed = [0.0; MAX_OBS];
            delayed[..n]
                .copy_from_slice(&self.obs_queue[self.obs_head * n..(self.obs_head + 1) * n]);
            self.emit(&delayed, obs);
        }
        out.truncated = !out.terminated && self.steps >= self.cfg.max_episode_steps;
        if out.done() {
            self.active = false;
            let s = self.snap;
            out.is_success = match &mut self.task {
                Task::Tethered(tk) => !diverged && tk.finish(&s, &mut out.metrics),
                Task::Cruise(tk) => tk.finish(&s, diverged, &mut out.metrics),
                Task::Heading(tk) => tk.finish(&s, diverged, &mut out.metrics),
                Task::Altitude(tk) => tk.finish(&s, diverged, &mut out.metrics),
                Task::Gust(tk) => tk.finish(&s, diverged, &mut out.metrics),
                Task::Recovery(tk) => tk.finish(&s, diverged, &mut out.metrics),
                Task::Waypoints(tk) => tk.finish(&s, diverged, &mut out.metrics),
            };
        }
        Ok(out)
    }

    fn observe(&self, o: &mut [f64; MAX_OBS]) {
        let prev = self.prev_action;
        let sensed;
        let s = match self.onboard.as_deref() {
            Some(ob) => {
                sensed = sensed_snapshot(&self.snap, ob.reading(), &self.sensed_ema);
                &sensed
            }
            None => &self.snap,
        };
        match &self.task {
            Task::Tethered(t) => t.observe(s, prev, o),
            Task::Cruise(t) => t.observe(s, prev, o),
            Task::Heading(t) => t.observe(s, prev, o),
            Task::Altitude(t) => t.observe(s, prev, o),
            Task::Gust(t) => t.observe(s, prev, o),
            Task::Recovery(t) => t.observe(s, prev, o),
            Task::Waypoints(t) => t.observe(s, prev, o),
        }
        if let Some(ob) = self.onboard.as_deref() {
            // the sensed layout: the accelerometer in place of the air velocity, the power
            // monitor last (`task::FLIGHT_OBS_SENSED`, `task::POWER_OBS`)
            let r = ob.reading();
            o[8..11].copy_from_slice(&r.accel);
            let n = self.obs_dim;
            o[n - 2] = r.current;
            o[n - 1] = r.battery_voltage;
        }
    }

    /// Add sensor noise and bias, clip into the bounds, remember and write as f32.
    fn emit(&mut self, o: &[f64; MAX_OBS], out: &mut [f32]) {
        let n = self.obs_dim;
        let mut v = *o;
        if self.cfg.sensors.noise_scale > 0.0 {
            let mut z = [0.0; MAX_OBS];
            self.normals(&mut z[..n]);
            let fields = self.obs_fields();
            for i in 0..n {
                v[i] += self.cfg.sensors.noise_scale * fields[i].sigma * z[i];
            }
        }
        for i in 0..n {
            v[i] += self.bias[i];
        }
        let fields = self.obs_fields();
        for i in 0..n {
            let x = if v[i].is_finite() { v[i] } else { self.last_obs[i] };
            v[i] = x.clamp(fields[i].low as f64, fields[i].high as f64);
        }
        self.last_obs = v;
        self.emit_raw(&v, out);
    }

    fn emit_raw(&self, v: &[f64; MAX_OBS], out: &mut [f32]) {
        for (o, x) in out.iter_mut().zip(v.iter()) {
            *o = *x as f32;
        }
    }

    /// Build the snapshot at the current plant state (time `t`), with `mean` holding the
    /// instantaneous values (the caller filters them).
    fn measure(&self, t: f64) -> Snapshot {
        let dih = self.nominal.wing.root_dihedral;
        match &self.plant {
            Plant::Tethered(bed) => {
                let s = bed.sample();
                let (q, w, c) = bed.crank_state();
                let m = bed.evaluate(q, w, c).motor;
                let (cmd, travel) = bed.offset_command();
                let tc = &self.cfg.tethered;
                Snapshot {
                    time: t,
                    airspeed: tc.speed,
                    alpha: tc.theta_a_deg.to_radians(),
                    pitch: tc.theta_a_deg.to_radians(),
                    crank_angle: q.rem_euclid(std::f64::consts::TAU),
                    crank_rate: w,
                    offset: c,
                    travel,
                    offset_cmd: cmd,
                    throttle: self.throttle,
                    current: s.current,
                    battery_power: s.battery_power,
                    energy: bed.energy(),
                    battery_current: m.battery_current,
                    battery_voltage: m.battery_voltage,
                    state_of_charge: bed.state_of_charge(),
                    roll_moment: s.moment[0],
                    yaw_moment: s.moment[2],
                    wing_angles: [s.q4 + dih, s.q7 + dih],
                    mean: CycleMean {
                        yaw_moment: s.moment[2],
                        frequency: w / std::f64::consts::TAU,
                        ..Default::default()
                    },
                    ..Default::default()
                }
            }
            Plant::Free { vehicle, x, wind } => {
                let mut a = [0.0; 13];
                a.copy_from_slice(&x[..13]);
                let b = BodyState::from_array(&a);
                let (roll, pitch, heading) = b.euler();
                let air = wind.sample(t, &b.pos_w, &b.vel_w);
                let w_air = air.wings_w;
                let controls = Controls { throttle: self.throttle, offset_cmd: 0.0 };
                let (flap, d, _, bs) = vehicle.evaluate_in(x, &controls, &air);
                let att: UnitQuaternion<f64> = bs.att;
                let air_b = att.inverse_transform_vector(&(b.vel_w - w_air));
                let w = x[IQ1D];
                Snapshot {
                    time: t,
                    position_w: [b.pos_w.x, b.pos_w.y, b.pos_w.z],
                    velocity_w: [b.vel_w.x, b.vel_w.y, b.vel_w.z],
                    air_velocity_b: [air_b.x, air_b.y, air_b.z],
                    airspeed: d.airspeed,
                    alpha: d.alpha,
                    beta: d.beta,
                    roll,
                    pitch,
                    heading,
                    rates_b: [b.omega_b.x, b.omega_b.y, b.omega_b.z],
                    crank_angle: x[IQ1].rem_euclid(std::f64::consts::TAU),
                    crank_rate: w,
                    offset: x[IC],
                    travel: vehicle.servo().travel(),
                    offset_cmd: self.applied_offset * vehicle.servo().travel(),
                    throttle: self.throttle,
                    current: d.motor.current,
                    battery_power: d.motor.battery_power,
                    energy: x[IENERGY],
                    battery_current: d.motor.battery_current,
                    battery_voltage: d.motor.battery_voltage,
                    state_of_charge: vehicle.state_of_charge(x),
                    roll_moment: flap.right.moment.x + flap.left.moment.x,
                    yaw_moment: flap.right.moment.z + flap.left.moment.z,
                    wing_angles: [
                        flap.kin.right_wing().angle() + dih,
                        flap.kin.left_wing().angle() + dih,
                    ],
                    mean: CycleMean {
                        climb_rate: b.vel_w.z,
                        airspeed: d.airspeed,
                        roll,
                        pitch,
                        yaw_rate: b.omega_b.z,
                        yaw_moment: flap.right.moment.z + flap.left.moment.z,
                        frequency: w / std::f64::consts::TAU,
                    },
                }
            }
        }
    }
}

/// Add a task's discrete gusts (the gust task's, world frame) to the wind's air at time `t`:
/// at the wings now, at the tail `tail_arm / V` later, V the speed through the air mass as the
/// wind's own gusts use it (`crate::model::wind::Wind::step`).
fn add_gusts(
    air: &mut crate::model::wind::AirSample,
    gusts: &[crate::model::wind::Gust],
    t: f64,
    wind: &Wind,
    pos: &Vector3<f64>,
    vel: &Vector3<f64>,
) {
    let rel = vel - wind.config().mean_wind_w(pos.z);
    let speed = rel.norm();
    let floor = crate::model::wind::DRYDEN_MIN_AIRSPEED_M_S;
    let speed = if speed.is_finite() { speed.max(floor) } else { floor };
    let t_tail = t - wind.airframe().tail_arm_m / speed;
    for g in gusts {
        air.wings_w += g.velocity_w(t);
        air.tail_w += g.velocity_w(t_tail);
    }
}

/// What the sensors see at the end of a physics step of `dt` (0: unaccelerated) from the
/// world velocity `v0` to the state `x`, in the air moving at `wind_w`.
fn truth_of(x: &[f64; NX], v0: &Vector3<f64>, wind_w: &Vector3<f64>, dt: f64, g: f64) -> Truth {
    let att = UnitQuaternion::new_normalize(Quaternion::new(x[6], x[7], x[8], x[9]));
    let v = Vector3::new(x[3], x[4], x[5]);
    let a_w = if dt > 0.0 { (v - v0) / dt } else { Vector3::zeros() };
    Truth {
        omega_b: Vector3::new(x[10], x[11], x[12]),
        specific_force_b: att.inverse_transform_vector(&(a_w + Vector3::new(0.0, 0.0, g))),
        att,
        altitude: x[2],
        air_u: att.inverse_transform_vector(&(v - wind_w)).x,
        crank_angle: x[IQ1],
    }
}

/// The instantaneous cycle-mean signals of a sensor reading (`true_mean` supplies the yaw
/// moment, which no onboard sensor measures).
fn sensed_mean(r: &crate::rl::sensors::Reading, true_mean: &CycleMean) -> CycleMean {
    CycleMean {
        climb_rate: r.climb_rate,
        airspeed: r.airspeed,
        roll: r.roll,
        pitch: r.pitch,
        yaw_rate: r.gyro[2],
        yaw_moment: true_mean.yaw_moment,
        frequency: r.frequency,
    }
}

/// The snapshot as the onboard sensors see it: the true one with every sensed quantity
/// replaced by its reading (what the tasks' observation functions read).
fn sensed_snapshot(s: &Snapshot, r: &crate::rl::sensors::Reading, mean: &CycleMean) -> Snapshot {
    let mut o = *s;
    o.position_w[2] = r.altitude;
    o.velocity_w[2] = r.climb_rate;
    o.airspeed = r.airspeed;
    o.roll = r.roll;
    o.pitch = r.pitch;
    o.heading = r.heading;
    o.rates_b = r.gyro;
    o.crank_angle = r.crank_angle;
    o.crank_rate = r.frequency * std::f64::consts::TAU;
    o.current = r.current;
    o.battery_voltage = r.battery_voltage;
    o.mean = *mean;
    o
}

/// A trimmed section state moved to `altitude`, turned to `heading`, and perturbed by `k` × the
/// default amplitudes using the uniform draws `u` (u[0..7]; u[7] is reserved, u[8] is the
/// heading draw used by the caller).
fn perturbed_state(
    trim: &[f64; NX],
    altitude: f64,
    heading: f64,
    k: f64,
    u: &[f64; 9],
) -> [f64; NX] {
    let mut a = [0.0; 13];
    a.copy_from_slice(&trim[..13]);
    let b = BodyState::from_array(&a);
    let (roll, pitch, _) = b.euler();
    let v_b = b.vel_b();
    let att = crate::model::body::attitude_from_euler(
        roll + k * 3f64.to_radians() * u[0],
        pitch + k * 2f64.to_radians() * u[1],
        heading,
    );
    let v_b = v_b + Vector3::new(k * 0.3 * u[2], 0.0, 0.0);
    let omega = b.omega_b + Vector3::new(k * 0.1 * u[3], k * 0.1 * u[4], k * 0.1 * u[5]);
    let nb = BodyState {
        pos_w: Vector3::new(0.0, 0.0, altitude),
        vel_w: att * v_b,
        att,
        omega_b: omega,
    };
    let mut x = *trim;
    x[..13].copy_from_slice(&nb.to_array());
    x[IQ1D] *= 1.0 + k * 0.03 * u[6];
    x[IC] = 0.0;
    x[IENERGY] = 0.0;
    x
}

/// Finite and within physical bounds (speed < 100 m/s, rates < 200 rad/s, crank |rate| < 500).
fn state_is_sane(x: &[f64; NX]) -> bool {
    x.iter().all(|v| v.is_finite())
        && (x[3] * x[3] + x[4] * x[4] + x[5] * x[5]) < 1e4
        && (x[10] * x[10] + x[11] * x[11] + x[12] * x[12]) < 4e4
        && x[IQ1D].abs() < 500.0
}
