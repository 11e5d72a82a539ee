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
//!
//! A bare task name (`"heading"`) means its v0 id.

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

/// Every registered id, oldest version first per task.
pub const ENV_SPECS: [EnvSpec; 6] = [
    EnvSpec {
        id: "AIFM/Tethered-v0",
        task: TaskKind::Tethered,
        version: 0,
        max_episode_steps: 500,
    },
    EnvSpec { id: "AIFM/Cruise-v0", task: TaskKind::Cruise, version: 0, max_episode_steps: 1000 },
    EnvSpec { id: "AIFM/Heading-v0", task: TaskKind::Heading, version: 0, max_episode_steps: 1000 },
    EnvSpec {
        id: "AIFM/Tethered-v1",
        task: TaskKind::Tethered,
        version: 1,
        max_episode_steps: 500,
    },
    EnvSpec { id: "AIFM/Cruise-v1", task: TaskKind::Cruise, version: 1, max_episode_steps: 1000 },
    EnvSpec { id: "AIFM/Heading-v1", task: TaskKind::Heading, version: 1, max_episode_steps: 1000 },
];

/// The newest configuration version.
pub const LATEST_VERSION: u32 = 1;

/// The spec of `task` at `version`.
pub fn spec(task: TaskKind, version: u32) -> Option<&'static EnvSpec> {
    ENV_SPECS.iter().find(|s| s.task == task && s.version == version)
}

/// The spec of an id (`"AIFM/Heading-v1"`, also with an `aifm:` prefix) or of a task name
/// (its v0 id); None for anything else.
pub fn lookup(name: &str) -> Option<&'static EnvSpec> {
    let n = name.strip_prefix("aifm:").unwrap_or(name);
    if let Some(s) = ENV_SPECS.iter().find(|s| s.id == n) {
        return Some(s);
    }
    TaskKind::parse(n).and_then(|t| spec(t, 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_has_every_version_once_and_ids_are_unique() {
        for t in [TaskKind::Tethered, TaskKind::Cruise, TaskKind::Heading] {
            for v in 0..=LATEST_VERSION {
                assert_eq!(ENV_SPECS.iter().filter(|s| s.task == t && s.version == v).count(), 1);
            }
        }
        for (i, a) in ENV_SPECS.iter().enumerate() {
            assert!(ENV_SPECS[i + 1..].iter().all(|b| b.id != a.id));
            assert!(a.id.ends_with(&format!("-v{}", a.version)));
        }
        assert_eq!(lookup("heading").map(|s| s.id), Some("AIFM/Heading-v0"));
        assert_eq!(lookup("aifm:AIFM/Cruise-v1").map(|s| s.version), Some(1));
        assert!(lookup("AIFM/Heading-v9").is_none());
    }
}
