//! The environment ids: one table of every registered id (task, version, time limit), read by
//! the Python package (`aifm.envs.registry`) and every transport, so no id or limit is
//! declared twice.
//!
//! Versions:
//! * **v0** (`AIFM/Tethered-v0`, `AIFM/Cruise-v0`, `AIFM/Heading-v0`): never released; kept so
//!   earlier runs and digests reproduce. The free-flight observation is the true state
//!   (`observation = "state"`), with optional white noise (`sensors.noise_scale`), the
//!   v0 quadratic smoothness term, the ideal gearbox servo. The drivetrain is the v1 one
//!   (directional gear loss, unidirectional ESC, LiPo with R_b; issue 16) since its merge.
//! * **v1** (`AIFM/Tethered-v1`, `AIFM/Cruise-v1`, `AIFM/Heading-v1`): the first release
//!   candidate. Free flight observes through the onboard sensors and estimator
//!   (`observation = "sensors"`, [`crate::rl::sensors`], datasheet noise); the gearbox servo
//!   has backlash and a deadband ([`crate::rl::realism::ServoConfig`]); the smoothness term is
//!   an action-rate penalty (`action_rate_scale = 0.05`). The tethered bed's instruments get
//!   their nominal noise (`sensors.noise_scale = 1`). Turbulence (Cruise: light, as in v0)
//!   and domain randomisation stay options; `randomization` carries the v1 ranges of the
//!   aerodynamic, tail, battery and servo parameters, used when `randomization.enabled`.
//! * **v1 only** (`AIFM/Altitude-v1`, `AIFM/Gust-v1`, `AIFM/Recovery-v1`): the task suite's
//!   first tasks (issue 19), built on the v1 vehicle; their first version is v1; likewise
//!   `AIFM/Waypoints-v1` (gates flown on a GNSS-like position fix).
//!
//! The table is generated per task × version ([`ENV_SPECS`] from the task list in
//! `env_specs!`): an id is `AIFM/<Task>-v<version>`, each task is registered at every version
//! from its first to [`LATEST_VERSION`]. A bare task name (`"heading"`) means the task's first
//! registered id (v0 for the first three tasks).
//!
//! Every id also has a **robust evaluation setting** ([`Setting::Robust`], `setting =
//! "robust"` in the configuration): the same for every algorithm, declared here once.

use serde::{Deserialize, Serialize};

use crate::model::wind::Turbulence;
use crate::rl::env::{EnvConfig, Observation};
use crate::rl::task::TaskKind;

/// One registered environment id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnvSpec {
    /// The Gymnasium id.
    pub id: &'static str,
    /// The task.
    pub task: TaskKind,
    /// The configuration version ([`crate::rl::env::EnvConfig::for_version`]).
    pub version: u32,
    /// Time limit in control steps (50 Hz).
    pub max_episode_steps: usize,
}

/// The table of ids: for each task (Gymnasium name, time limit in control steps, its
/// versions) one [`EnvSpec`] per version, id `AIFM/<Name>-v<version>`.
macro_rules! env_specs {
    ($($task:ident $steps:literal [$($v:literal),+]);+ $(;)?) => {
        [$($(EnvSpec {
            id: concat!("AIFM/", stringify!($task), "-v", stringify!($v)),
            task: TaskKind::$task,
            version: $v,
            max_episode_steps: $steps,
        },)+)+]
    };
}

/// Every registered id, oldest version first per task.
pub const ENV_SPECS: [EnvSpec; 10] = env_specs! {
    Tethered 500 [0, 1];
    Cruise 1000 [0, 1];
    Heading 1000 [0, 1];
    Altitude 1500 [1];
    Gust 1000 [1];
    Recovery 300 [1];
    Waypoints 3000 [1];
};

/// The newest configuration version.
pub const LATEST_VERSION: u32 = 1;

/// The spec of `task` at `version`.
pub fn spec(task: TaskKind, version: u32) -> Option<&'static EnvSpec> {
    ENV_SPECS.iter().find(|s| s.task == task && s.version == version)
}

/// The first registered version of `task` (0 for the first three tasks, 1 for the suite's).
pub fn first_version(task: TaskKind) -> u32 {
    ENV_SPECS.iter().filter(|s| s.task == task).map(|s| s.version).min().unwrap_or(0)
}

/// The spec of an id (`"AIFM/Heading-v1"`, also with an `aifm:` prefix) or of a task name
/// (its first id); None for anything else.
pub fn lookup(name: &str) -> Option<&'static EnvSpec> {
    let n = name.strip_prefix("aifm:").unwrap_or(name);
    if let Some(s) = ENV_SPECS.iter().find(|s| s.id == n) {
        return Some(s);
    }
    TaskKind::parse(n).and_then(|t| spec(t, first_version(t)))
}

/// The evaluation setting of an environment: its defaults, or the robust setting every
/// algorithm is also evaluated in (issue 19).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Setting {
    /// The id's defaults.
    #[default]
    Default,
    /// Robust evaluation: on top of the id's defaults,
    /// * turbulence at least MAV-scale moderate ([`Turbulence::Moderate`], W20 = 3 m/s) on
    ///   free flight (a task's stronger level is kept);
    /// * domain randomisation on (the version's ranges, [`crate::rl::realism::Randomization`]);
    /// * worst-case sensors within their datasheet ranges: onboard sensors (v1) with the
    ///   barometer at the BMP390's ±3 Pa relative accuracy (0.25 m instead of the MS5611's
    ///   0.10 m), gyro and accelerometer turn-on biases at twice their 1σ calibration residual
    ///   (the 2σ corner of the part-to-part spread), two physics steps of sensor latency, and
    ///   on the waypoint task the GNSS-like fix's wander and noise doubled and its latency
    ///   0.22 s (ArduPilot's u-blox 5/6 lag, [`crate::rl::sensors::gnss`]); the
    ///   true-state observation (v0) and the tethered bed's instruments with their nominal
    ///   noise and a per-episode bias of 1σ (`sensors.noise_scale`, `sensors.bias_scale` at
    ///   least 1).
    Robust,
}

impl Setting {
    /// Parse "default" | "robust".
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "default" => Some(Self::Default),
            "robust" => Some(Self::Robust),
            _ => None,
        }
    }

    /// Apply the setting to a configuration (before the user's overrides, which win; the
    /// sensor part follows `c.observation`, which
    /// [`EnvConfig::with_overrides`](crate::rl::env::EnvConfig::with_overrides) sets to the
    /// overrides' observation first).
    pub fn apply(self, c: &mut EnvConfig) {
        c.setting = self;
        if self == Self::Default {
            return;
        }
        c.randomization.enabled = true;
        if c.task.is_free_flight() {
            let weaker = matches!(c.wind.turbulence, Turbulence::Off | Turbulence::Light);
            if weaker {
                c.wind.turbulence = Turbulence::Moderate;
            }
        }
        if c.observation == Observation::Sensors {
            let o = &mut c.onboard;
            o.baro.noise_m = o.baro.noise_m.max(0.25);
            o.gyro.bias_sigma *= 2.0;
            o.accelerometer.bias_sigma *= 2.0;
            o.latency_steps = o.latency_steps.max(2);
            if c.task == TaskKind::Waypoints {
                let g = &mut c.waypoints.gnss;
                g.wander_m *= 2.0;
                g.noise_m *= 2.0;
                g.latency_s = g.latency_s.max(0.22);
            }
        } else {
            c.sensors.noise_scale = c.sensors.noise_scale.max(1.0);
            c.sensors.bias_scale = c.sensors.bias_scale.max(1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_has_every_version_from_its_first_once_and_ids_are_unique() {
        for t in TaskKind::ALL {
            for v in first_version(t)..=LATEST_VERSION {
                assert_eq!(ENV_SPECS.iter().filter(|s| s.task == t && s.version == v).count(), 1);
            }
            assert!(ENV_SPECS.iter().all(|s| s.task != t || s.version >= first_version(t)));
        }
        for (i, a) in ENV_SPECS.iter().enumerate() {
            assert!(ENV_SPECS[i + 1..].iter().all(|b| b.id != a.id));
            assert!(a.id.ends_with(&format!("-v{}", a.version)));
        }
        assert_eq!(lookup("heading").map(|s| s.id), Some("AIFM/Heading-v0"));
        assert_eq!(lookup("aifm:AIFM/Cruise-v1").map(|s| s.version), Some(1));
        assert!(lookup("AIFM/Heading-v9").is_none());
        assert_eq!(lookup("gust").map(|s| s.id), Some("AIFM/Gust-v1"));
        assert_eq!(lookup("AIFM/Recovery-v1").map(|s| s.max_episode_steps), Some(300));
        assert!(lookup("AIFM/Altitude-v0").is_none());
        assert_eq!(
            lookup("waypoints").map(|s| (s.id, s.max_episode_steps)),
            Some(("AIFM/Waypoints-v1", 3000))
        );
    }
}
