//! The command line of `aifm-server` ([`ServerArgs`], also accepted by
//! `aifm._core.shm_serve`) and the names of its enumerations.

use aifm_core::rl::batch::AutoresetMode;
use aifm_core::rl::registry;
use aifm_core::rl::task::TaskKind;
use clap::Parser;

use crate::protocol::MAX_SHARD_ENVS;

/// How the server waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitMode {
    /// Spin up to `--spin-us` after a message if the learner answers within that time, then block.
    Hybrid,
    /// Always block on the WaitSet.
    Event,
    /// Spin until the next message (a full core while a learner is attached; blocks when idle).
    Poll,
}

/// One shard on the command line: `INDEX:ENV_OFFSET:NUM_ENVS`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardSpec {
    /// Global shard index.
    pub index: u32,
    /// Global index of the shard's first env.
    pub env_offset: usize,
    /// Envs in the shard.
    pub n: usize,
}

pub(crate) fn parse_shard(s: &str) -> Result<ShardSpec, String> {
    let p: Vec<&str> = s.split(':').collect();
    let bad = || format!("--shard {s:?}: expected INDEX:ENV_OFFSET:NUM_ENVS");
    if p.len() != 3 {
        return Err(bad());
    }
    let index = p[0].parse().map_err(|_| bad())?;
    let env_offset = p[1].parse().map_err(|_| bad())?;
    let n: usize = p[2].parse().map_err(|_| bad())?;
    if n == 0 || n > MAX_SHARD_ENVS {
        return Err(format!("--shard {s:?}: NUM_ENVS must be in 1..={MAX_SHARD_ENVS}"));
    }
    Ok(ShardSpec { index, env_offset, n })
}

/// Command line of `aifm-server` (also accepted by `aifm._core.shm_serve`).
#[derive(Debug, Clone, Parser)]
#[command(
    name = "aifm-server",
    version,
    about = "Serve shards of aifm environments over iceoryx2 shared memory (protocol v2)",
    long_about = "Serve shards of aifm environments over iceoryx2 shared memory.\n\n\
                  Usually started by `aifm serve` / `python -m aifm.shm serve` or by \
                  aifm.shm.ShmVectorEnv, which split N envs over K such processes. The wire \
                  protocol is documented in docs/shm_protocol.md."
)]
pub struct ServerArgs {
    /// Run id (1-64 of [A-Za-z0-9_-]); part of every service name.
    #[arg(long)]
    pub run_id: String,
    /// A shard hosted by this process, INDEX:ENV_OFFSET:NUM_ENVS (repeatable).
    #[arg(long = "shard", value_parser = parse_shard, required = true)]
    pub shards: Vec<ShardSpec>,
    /// Shards of the whole run (default: highest index + 1).
    #[arg(long)]
    pub num_shards: Option<u32>,
    /// Envs of the whole run (default: end of the last shard).
    #[arg(long)]
    pub total_envs: Option<usize>,
    /// Build the envs at start: an env id (AIFM/Heading-v0) or a task name; without it a
    /// client must send MAKE.
    #[arg(long)]
    pub env: Option<String>,
    /// JSON overrides of the task's default configuration (with --env).
    #[arg(long, default_value = "{}")]
    pub config_json: String,
    /// Autoreset mode at start: next_step, same_step or disabled.
    #[arg(long, default_value = "next_step")]
    pub autoreset: String,
    /// Threads per shard.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Waiting strategy.
    #[arg(long, value_enum, default_value_t = WaitMode::Hybrid)]
    pub wait: WaitMode,
    /// Spin budget after a message [µs] (hybrid).
    #[arg(long, default_value_t = 100)]
    pub spin_us: u64,
    /// Housekeeping interval [ms]: dead-node cleanup, release of sessions of dead clients.
    #[arg(long, default_value_t = 100)]
    pub housekeeping_ms: u64,
    /// Exit when the parent process dies (used by launchers and owning clients).
    #[arg(long)]
    pub exit_with_parent: bool,
    /// Print nothing but errors on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// Map an env id (any version of the core's registry, `AIFM/Heading-v1`) or task name (its v0)
/// to a task and configuration version.
pub fn task_of(env: &str) -> Option<(TaskKind, u32)> {
    registry::lookup(env).map(|s| (s.task, s.version))
}

/// `config` (a JSON object) with the configuration `version` of an env id added, unless it is 0
/// or the object already names one.
pub fn with_version(mut config: serde_json::Value, version: u32) -> serde_json::Value {
    if let Some(o) = config.as_object_mut() {
        if version != 0 && !o.contains_key("version") {
            o.insert("version".into(), version.into());
        }
    }
    config
}

pub(crate) fn mode_of(s: &str) -> Option<AutoresetMode> {
    match s {
        "next_step" => Some(AutoresetMode::NextStep),
        "same_step" => Some(AutoresetMode::SameStep),
        "disabled" => Some(AutoresetMode::Disabled),
        _ => None,
    }
}

pub(crate) fn mode_name(m: AutoresetMode) -> &'static str {
    match m {
        AutoresetMode::NextStep => "next_step",
        AutoresetMode::SameStep => "same_step",
        AutoresetMode::Disabled => "disabled",
    }
}
