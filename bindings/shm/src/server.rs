//! The shard server: one process hosts one or more shards (a `BatchEnv` each) and serves them
//! over iceoryx2 in one event loop (see `docs/shm_protocol.md`).
//!
//! Per shard: a request-response service `.../ctl` (control), a publish-subscribe pair
//! `.../act` (actions in) and `.../obs` (results out), and an event service under each of the
//! two pub-sub names for wake-ups (`.../act`: clients notify the server; `.../obs`: the server
//! notifies clients). The loop spins up to `--spin-us` after each message when the learner
//! answers quickly, and otherwise blocks in a WaitSet on all shards' listeners with a
//! housekeeping interval (dead-node cleanup, session release, parent watch). It never exits on a
//! bad message: every error is a reply with a status code.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use aifm_core::batch::{AutoresetMode, BatchEnv, BatchOut};
use aifm_core::env::{Env, EnvConfig, EnvError, ResetOptions};
use aifm_core::task::TaskKind;
use clap::Parser;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::port_factory::request_response;
use iceoryx2::waitset::WaitSetRunResult;
use serde::Deserialize;
use serde_json::{json, Value};

use crate::protocol::{
    attr, obs_flags, op, status, target_key, ActHeader, CtlHeader, Domain, ObsHeader, ObsLayout,
    ResetLayout, ACT_DIM, LAYOUT_TAG, MAX_OBS_DIM, MAX_SHARD_ENVS, METRICS_STRIDE,
    PROTOCOL_VERSION, TARGETS_STRIDE, TERMS_STRIDE,
};

type Svc = ipc::Service;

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

fn parse_shard(s: &str) -> Result<ShardSpec, String> {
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

/// Map an env id or task name to a task.
pub fn task_of(env: &str) -> Option<TaskKind> {
    let e = env.strip_prefix("aifm:").unwrap_or(env);
    match e {
        "AIFM/Tethered-v0" => Some(TaskKind::Tethered),
        "AIFM/Cruise-v0" => Some(TaskKind::Cruise),
        "AIFM/Heading-v0" => Some(TaskKind::Heading),
        _ => TaskKind::parse(e),
    }
}

fn mode_of(s: &str) -> Option<AutoresetMode> {
    match s {
        "next_step" => Some(AutoresetMode::NextStep),
        "same_step" => Some(AutoresetMode::SameStep),
        "disabled" => Some(AutoresetMode::Disabled),
        _ => None,
    }
}

fn mode_name(m: AutoresetMode) -> &'static str {
    match m {
        AutoresetMode::NextStep => "next_step",
        AutoresetMode::SameStep => "same_step",
        AutoresetMode::Disabled => "disabled",
    }
}

/// An error reply: status code and message.
#[derive(Debug, Clone, PartialEq)]
struct Reply(u32, String);

impl Reply {
    fn malformed(msg: impl Into<String>) -> Self {
        Self(status::MALFORMED, msg.into())
    }
}

fn env_reply(e: EnvError) -> Reply {
    match e {
        EnvError::Config(c) => Reply(status::CONFIG, c.to_string()),
        EnvError::Trim(t) => Reply(status::TRIM, t.to_string()),
        EnvError::Action(m) => Reply(status::ACTION, m),
        EnvError::NeedsReset(m) => Reply(status::NEEDS_RESET, m.to_string()),
        e @ EnvError::Buffer { .. } => Reply(status::INTERNAL, e.to_string()),
    }
}

/// What a MAKE builds: the resolved configurations and the mode.
#[derive(Debug, Clone, PartialEq)]
struct Spec {
    task: TaskKind,
    /// Shared overrides (the source of spaces/config/trim, like the in-process probe env).
    overrides: Value,
    /// Resolved shared configuration.
    base: EnvConfig,
    /// Per-env resolved configurations.
    configs: Vec<EnvConfig>,
    mode: AutoresetMode,
    threads: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MakeReq {
    task: Option<String>,
    config: Option<Value>,
    configs: Option<Vec<Value>>,
    autoreset_mode: Option<String>,
    num_threads: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ResetReq {
    seeds: Vec<Option<u64>>,
    mask: Option<Vec<bool>>,
    /// Per-env reset options (absent or null: the defaults of every env).
    #[serde(default)]
    options: Option<Vec<ResetOpt>>,
}

/// One env's reset options in a RESET request (`aifm_core::env::ResetOptions`).
#[derive(Debug, Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct ResetOpt {
    #[serde(default)]
    target_heading: Option<f64>,
    #[serde(default)]
    initial_heading: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateReq {
    env: usize,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct CloseReq {
    #[serde(default)]
    shutdown: bool,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct AttachReq {
    protocol: Option<u32>,
    layout: Option<String>,
}

fn parse_json<'a, T: Deserialize<'a> + Default>(bytes: &'a [u8], what: &str) -> Result<T, Reply> {
    if bytes.is_empty() {
        return Ok(T::default());
    }
    serde_json::from_slice(bytes)
        .map_err(|e| Reply::malformed(format!("{what}: invalid JSON: {e}")))
}

fn parse_json_required<'a, T: Deserialize<'a>>(bytes: &'a [u8], what: &str) -> Result<T, Reply> {
    serde_json::from_slice(bytes)
        .map_err(|e| Reply::malformed(format!("{what}: invalid JSON: {e}")))
}

/// The built envs of a shard and their output buffers.
struct Made {
    spec: Spec,
    batch: BatchEnv,
    /// Metadata JSON (spaces etc.) of the shared configuration.
    meta: Value,
    n_terms: usize,
    n_metrics: usize,
    layout: ObsLayout,
    /// The observation payload, assembled in place (u64 for alignment); padding stays zero.
    stage: Vec<u64>,
    flags: [Vec<bool>; 6],
    /// Every env was reset at least once since MAKE.
    initialized: bool,
}

fn obs_fields_json(env: &Env) -> Value {
    Value::Array(
        env.obs_fields()
            .iter()
            .map(|f| {
                json!({
                    "name": f.name, "unit": f.unit, "low": f.low as f64, "high": f.high as f64,
                    "sigma": f.sigma, "description": f.description,
                })
            })
            .collect(),
    )
}

fn meta_of(env: &Env) -> Value {
    json!({
        "task": env.config().task.name(),
        "obs_dim": env.obs_dim(),
        "action_dim": ACT_DIM,
        "obs_fields": obs_fields_json(env),
        "term_names": env.term_names(),
        "metric_names": env.metric_names(),
        "target_names": env.targets().iter().map(|(n, _, u)| target_key(n, u)).collect::<Vec<_>>(),
        "config": serde_json::to_value(env.config()).unwrap_or(Value::Null),
        "trim": env.trim().and_then(|t| serde_json::to_value(t).ok()),
        "control_dt": env.control_dt(),
        "max_episode_steps": env.config().max_episode_steps,
    })
}

/// The same keys as `aifm._core.Env.state()`.
fn state_json(env: &Env) -> Value {
    let s = env.snapshot();
    let mut d = json!({
        "time_s": s.time,
        "position_m": s.position_w,
        "velocity_m_s": s.velocity_w,
        "air_velocity_body_m_s": s.air_velocity_b,
        "airspeed_m_s": s.airspeed,
        "alpha_rad": s.alpha,
        "beta_rad": s.beta,
        "roll_rad": s.roll,
        "pitch_rad": s.pitch,
        "heading_rad": s.heading,
        "rates_body_rad_s": s.rates_b,
        "crank_angle_rad": s.crank_angle,
        "crank_rate_rad_s": s.crank_rate,
        "frequency_hz": s.crank_rate / std::f64::consts::TAU,
        "offset_m": s.offset,
        "offset_command_m": s.offset_cmd,
        "travel_m": s.travel,
        "throttle": s.throttle,
        "current_a": s.current,
        "battery_power_w": s.battery_power,
        "energy_j": s.energy,
        "battery_current_a": s.battery_current,
        "battery_voltage_v": s.battery_voltage,
        "state_of_charge": s.state_of_charge,
        "roll_moment_nm": s.roll_moment,
        "yaw_moment_nm": s.yaw_moment,
        "cycle_mean": {
            "climb_rate_m_s": s.mean.climb_rate,
            "airspeed_m_s": s.mean.airspeed,
            "roll_rad": s.mean.roll,
            "pitch_rad": s.mean.pitch,
            "yaw_rate_rad_s": s.mean.yaw_rate,
            "yaw_moment_nm": s.mean.yaw_moment,
            "frequency_hz": s.mean.frequency,
        },
    });
    if let Value::Object(m) = &mut d {
        for (name, value, unit) in env.targets() {
            m.insert(target_key(name, unit), json!(value));
        }
    }
    d
}

impl Made {
    fn build(spec: Spec) -> Result<Self, Reply> {
        let n = spec.configs.len();
        let batch =
            BatchEnv::new(spec.configs.clone(), spec.threads, spec.mode).map_err(env_reply)?;
        let probe_owned;
        let probe = if spec.configs.iter().all(|c| *c == spec.base) {
            batch.env(0)
        } else {
            probe_owned = Env::new(spec.base.clone()).map_err(env_reply)?;
            &probe_owned
        };
        let meta = meta_of(probe);
        let n_terms = probe.term_names().len();
        let n_metrics = probe.metric_names().len();
        let layout = ObsLayout::new(n, batch.obs_dim());
        let flags = std::array::from_fn(|_| vec![false; n]);
        Ok(Self {
            spec,
            batch,
            meta,
            n_terms,
            n_metrics,
            layout,
            stage: vec![0u64; layout.total / 8],
            flags,
            initialized: false,
        })
    }

    /// Write the targets section of `stage`: the targets of the envs where `reset` is true,
    /// zero elsewhere. No allocation.
    fn fill_targets(
        stage: &mut [u64],
        batch: &BatchEnv,
        l: &ObsLayout,
        reset: impl Fn(usize) -> bool,
    ) {
        let rows: &mut [f64] = bytemuck::cast_slice_mut(
            &mut stage[l.targets / 8..(l.targets + l.n * TARGETS_STRIDE * 8) / 8],
        );
        for (i, row) in rows.chunks_exact_mut(TARGETS_STRIDE).enumerate() {
            if reset(i) {
                for (x, (_, v, _)) in row.iter_mut().zip(batch.env(i).targets()) {
                    *x = v;
                }
            } else {
                row.fill(0.0);
            }
        }
    }

    /// Reset and return the RESET reply ([`ResetLayout`]): every env's observation, then the
    /// targets of the envs reset.
    fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: Option<&[ResetOptions]>,
    ) -> Result<Vec<u8>, Reply> {
        let l = self.layout;
        let obs: &mut [f32] = bytemuck::cast_slice_mut(&mut self.stage[l.obs / 8..l.final_obs / 8]);
        self.batch
            .reset_with(seeds, mask, options, &mut obs[..l.n * l.obs_dim])
            .map_err(env_reply)?;
        self.initialized = true;
        Self::fill_targets(&mut self.stage, &self.batch, &l, |i| mask.is_none_or(|m| m[i]));
        let r = ResetLayout::new(l.n, l.obs_dim);
        let stage: &[u8] = bytemuck::cast_slice(&self.stage);
        let mut reply = vec![0u8; r.total];
        let obs_len = l.n * l.obs_dim * 4;
        reply[r.obs..r.obs + obs_len].copy_from_slice(&stage[l.obs..l.obs + obs_len]);
        let tgt_len = l.n * TARGETS_STRIDE * 8;
        reply[r.targets..r.targets + tgt_len]
            .copy_from_slice(&stage[l.targets..l.targets + tgt_len]);
        Ok(reply)
    }

    /// Step and assemble the payload in `stage`. Returns the [`obs_flags`] of the reply.
    fn step(&mut self, actions: &[f32]) -> Result<u32, Reply> {
        let l = self.layout;
        let (n, d) = (l.n, l.obs_dim);
        let (head, flags_part) = self.stage.split_at_mut(l.terminated / 8);
        let (obs, rest) = head.split_at_mut(l.final_obs / 8);
        let (final_obs, rest) = rest.split_at_mut((l.rewards - l.final_obs) / 8);
        let (rewards, rest) = rest.split_at_mut((l.terms - l.rewards) / 8);
        let (terms, rest) = rest.split_at_mut((l.metrics - l.terms) / 8);
        let (metrics, _targets) = rest.split_at_mut((l.targets - l.metrics) / 8);
        let obs: &mut [f32] = bytemuck::cast_slice_mut(obs);
        let final_obs: &mut [f32] = bytemuck::cast_slice_mut(final_obs);
        let rewards: &mut [f64] = bytemuck::cast_slice_mut(rewards);
        let terms: &mut [f64] = bytemuck::cast_slice_mut(terms);
        let metrics: &mut [f64] = bytemuck::cast_slice_mut(metrics);
        metrics.fill(0.0);
        let mut out = BatchOut::new(
            &mut obs[..n * d],
            &mut final_obs[..n * d],
            &mut rewards[..n],
            &mut terms[..n * TERMS_STRIDE],
            &mut metrics[..n * METRICS_STRIDE],
            &mut self.flags,
        );
        self.batch.step(actions, &mut out).map_err(env_reply)?;
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(flags_part);
        for (off, f) in l.flag_offsets().iter().zip(&self.flags) {
            let start = off - l.terminated;
            for (b, &v) in bytes[start..start + n].iter_mut().zip(f) {
                *b = v as u8;
            }
        }
        let mut flags = 0;
        if self.flags[3].iter().any(|&x| x) {
            flags |= obs_flags::ANY_DONE;
        }
        // the envs reset within this step: next-step autoreset marks them was_reset, same-step
        // autoreset resets the envs that are done now
        let same_step = self.spec.mode == AutoresetMode::SameStep;
        let (done, was_reset) = (&self.flags[3], &self.flags[5]);
        let reset_now = |i: usize| was_reset[i] || (same_step && done[i]);
        if (0..n).any(reset_now) {
            flags |= obs_flags::TARGETS;
            Self::fill_targets(&mut self.stage, &self.batch, &l, reset_now);
        }
        Ok(flags)
    }
}

/// Session of the learner that owns a shard.
#[derive(Debug, Default)]
struct Session {
    owner: Option<UniqueClientId>,
    last_seq: u64,
    /// A full RESET is needed before the next step (after ATTACH or MAKE).
    needs_reset: bool,
}

struct Shard {
    spec: ShardSpec,
    ctl_svc: request_response::PortFactory<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    ctl: Server<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    act: Subscriber<Svc, [f32], ActHeader>,
    obs: Publisher<Svc, [u8], ObsHeader>,
    notifier: Notifier<Svc>,
    made: Option<Made>,
    session: Session,
    /// Time of the last reply on the data plane and the learner's mean answer time [µs].
    last_reply: Option<Instant>,
    think_us: f64,
    steps: u64,
}

/// What the event loop must do after a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum After {
    Continue,
    Shutdown,
}

struct Ctx<'a> {
    instance: u64,
    args: &'a ServerArgs,
    num_shards: u32,
    total_envs: usize,
    /// Shards of this process that have an owner other than the one asking.
    other_sessions: usize,
}

impl Shard {
    fn info(&self, ctx: &Ctx<'_>) -> Value {
        let mut v = json!({
            "protocol": PROTOCOL_VERSION,
            "layout_tag": LAYOUT_TAG,
            "instance": ctx.instance.to_string(),
            "run_id": ctx.args.run_id,
            "shard": self.spec.index,
            "num_shards": ctx.num_shards,
            "env_offset": self.spec.env_offset,
            "num_envs": self.spec.n,
            "total_envs": ctx.total_envs,
            "server_pid": std::process::id(),
            "terms_stride": TERMS_STRIDE,
            "metrics_stride": METRICS_STRIDE,
            "targets_stride": TARGETS_STRIDE,
            "made": self.made.is_some(),
        });
        if let (Some(m), Value::Object(o)) = (&self.made, &mut v) {
            if let Value::Object(meta) = &m.meta {
                for (k, x) in meta {
                    o.insert(k.clone(), x.clone());
                }
            }
            o.insert("autoreset_mode".into(), json!(mode_name(m.spec.mode)));
            o.insert("num_threads".into(), json!(m.batch.threads()));
            o.insert("obs_layout".into(), serde_json::to_value(m.layout).unwrap_or(Value::Null));
            o.insert("initialized".into(), json!(m.initialized));
        }
        v
    }

    fn make(&mut self, req: MakeReq) -> Result<(), Reply> {
        let cur = self.made.as_ref().map(|m| &m.spec);
        let task = match &req.task {
            Some(t) => task_of(t).ok_or_else(|| {
                Reply(
                    status::CONFIG,
                    format!("unknown task {t:?}: expected \"tethered\", \"cruise\" or \"heading\""),
                )
            })?,
            None => cur.map(|c| c.task).ok_or_else(|| {
                Reply(status::CONFIG, "MAKE needs a task: the shard has no envs yet".into())
            })?,
        };
        let same_task = cur.is_some_and(|c| c.task == task);
        let shared_given = req.config.is_some();
        let overrides = match req.config {
            Some(v) => v,
            None if same_task => cur.map(|c| c.overrides.clone()).unwrap_or(json!({})),
            None => json!({}),
        };
        if !overrides.is_object() {
            return Err(Reply::malformed("MAKE: config must be a JSON object"));
        }
        let base = EnvConfig::with_overrides(task, overrides.clone())
            .map_err(|e| Reply(status::CONFIG, e.to_string()))?;
        let configs = match req.configs {
            Some(list) => {
                if list.len() != self.spec.n {
                    return Err(Reply(
                        status::CONFIG,
                        format!(
                            "configs has {} entries, expected the shard's {} envs",
                            list.len(),
                            self.spec.n
                        ),
                    ));
                }
                let mut v = Vec::with_capacity(list.len());
                for (i, c) in list.into_iter().enumerate() {
                    if !c.is_object() {
                        return Err(Reply::malformed(format!("configs[{i}] must be an object")));
                    }
                    v.push(EnvConfig::with_overrides(task, c).map_err(|e| {
                        Reply(status::CONFIG, format!("configs[{}]: {e}", self.spec.env_offset + i))
                    })?);
                }
                v
            }
            None if !shared_given && same_task => {
                cur.map(|c| c.configs.clone()).unwrap_or_else(|| vec![base.clone(); self.spec.n])
            }
            None => vec![base.clone(); self.spec.n],
        };
        let mode = match &req.autoreset_mode {
            Some(m) => mode_of(m).ok_or_else(|| {
                Reply(
                    status::CONFIG,
                    format!(
                        "autoreset_mode {m:?}: expected \"same_step\", \"next_step\" or \"disabled\""
                    ),
                )
            })?,
            None => cur.map(|c| c.mode).unwrap_or(AutoresetMode::NextStep),
        };
        let threads = req.num_threads.or(cur.map(|c| c.threads)).unwrap_or(1);
        if threads > 1024 {
            return Err(Reply(status::CONFIG, format!("num_threads = {threads} must be ≤ 1024")));
        }
        let spec = Spec { task, overrides, base, configs, mode, threads };
        if cur != Some(&spec) {
            // build first: a failed MAKE keeps the previous envs
            let made = Made::build(spec)?;
            self.made = Some(made);
        }
        self.session.needs_reset = true;
        Ok(())
    }

    /// Handle one control request; returns the reply (status, payload).
    fn control(
        &mut self,
        ctx: &Ctx<'_>,
        hdr: &CtlHeader,
        origin: UniqueClientId,
        payload: &[u8],
    ) -> (Result<Vec<u8>, Reply>, After) {
        let owned = self.session.owner == Some(origin);
        let r = match hdr.op {
            op::ATTACH => (|| {
                let req: AttachReq = parse_json(payload, "ATTACH")?;
                if let Some(p) = req.protocol {
                    if p != PROTOCOL_VERSION {
                        return Err(Reply(
                            status::VERSION,
                            format!("client speaks protocol v{p}, server v{PROTOCOL_VERSION}"),
                        ));
                    }
                }
                if let Some(l) = req.layout {
                    if l != LAYOUT_TAG {
                        return Err(Reply(
                            status::VERSION,
                            format!("client layout {l:?} ≠ server layout {LAYOUT_TAG:?}"),
                        ));
                    }
                }
                // a new session: forget the previous one and drop its pending actions
                self.session = Session { owner: Some(origin), last_seq: 0, needs_reset: true };
                while let Ok(Some(_stale)) = self.act.receive() {}
                Ok(self.info(ctx).to_string().into_bytes())
            })(),
            _ if !owned => Err(Reply(
                status::NOT_ATTACHED,
                "no session: send ATTACH first (or another client took the shard over)".into(),
            )),
            op::MAKE => parse_json_required::<MakeReq>(payload, "MAKE")
                .and_then(|req| self.make(req))
                .map(|()| self.info(ctx).to_string().into_bytes()),
            op::SPACES => Ok(self.info(ctx).to_string().into_bytes()),
            op::RESET => (|| {
                let req: ResetReq = parse_json_required(payload, "RESET")?;
                let n = self.spec.n;
                let m = self.made.as_mut().ok_or_else(|| {
                    Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
                })?;
                if req.seeds.len() != n {
                    return Err(Reply::malformed(format!(
                        "RESET: seeds has {} entries, expected {n}",
                        req.seeds.len()
                    )));
                }
                if let Some(mask) = &req.mask {
                    if mask.len() != n {
                        return Err(Reply::malformed(format!(
                            "RESET: mask has {} entries, expected {n}",
                            mask.len()
                        )));
                    }
                    if self.session.needs_reset {
                        return Err(Reply(
                            status::NEEDS_RESET,
                            "the first reset of a session must reset every env".into(),
                        ));
                    }
                }
                let options: Option<Vec<ResetOptions>> = match &req.options {
                    None => None,
                    Some(o) if o.len() != n => {
                        return Err(Reply::malformed(format!(
                            "RESET: options has {} entries, expected {n}",
                            o.len()
                        )))
                    }
                    Some(o) => {
                        let finite = |v: Option<f64>| v.is_none_or(f64::is_finite);
                        if let Some(i) = o
                            .iter()
                            .position(|x| !finite(x.target_heading) || !finite(x.initial_heading))
                        {
                            return Err(Reply::malformed(format!(
                                "RESET: options[{i}] is not finite"
                            )));
                        }
                        Some(
                            o.iter()
                                .map(|x| ResetOptions {
                                    target_heading: x.target_heading,
                                    initial_heading: x.initial_heading,
                                })
                                .collect(),
                        )
                    }
                };
                let reply = m.reset(&req.seeds, req.mask.as_deref(), options.as_deref())?;
                self.session.needs_reset = false;
                Ok(reply)
            })(),
            op::STATE => (|| {
                let req: StateReq = parse_json_required(payload, "STATE")?;
                let m = self.made.as_ref().ok_or_else(|| {
                    Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
                })?;
                if req.env >= self.spec.n {
                    return Err(Reply(
                        status::CONFIG,
                        format!("env index {} out of range 0..{}", req.env, self.spec.n),
                    ));
                }
                Ok(state_json(m.batch.env(req.env)).to_string().into_bytes())
            })(),
            op::CLOSE => {
                let req: Result<CloseReq, Reply> = parse_json(payload, "CLOSE");
                match req {
                    Err(e) => Err(e),
                    Ok(req) if req.shutdown && ctx.other_sessions > 0 => Err(Reply(
                        status::BUSY,
                        format!(
                            "shutdown refused: {} other shard(s) of this server have a session",
                            ctx.other_sessions
                        ),
                    )),
                    Ok(req) => {
                        self.session = Session::default();
                        return (
                            Ok(b"{}".to_vec()),
                            if req.shutdown { After::Shutdown } else { After::Continue },
                        );
                    }
                }
            }
            other => Err(Reply(status::UNKNOWN_OP, format!("unknown op {other}"))),
        };
        (r, After::Continue)
    }

    /// Handle one action message; the result is published on `.../obs`.
    fn data(&mut self, hdr: &ActHeader, actions: &[f32]) -> Result<u32, Reply> {
        if self.session.owner.is_none() {
            return Err(Reply(status::NOT_ATTACHED, "no session: send ATTACH first".into()));
        }
        if hdr.seq != self.session.last_seq.wrapping_add(1) {
            return Err(Reply(
                status::SEQUENCE,
                format!("seq {} ≠ expected {}", hdr.seq, self.session.last_seq.wrapping_add(1)),
            ));
        }
        self.session.last_seq = hdr.seq;
        let n = self.spec.n;
        if hdr.n_envs as usize != n || hdr.act_dim as usize != ACT_DIM {
            return Err(Reply::malformed(format!(
                "header says {} envs × {} actions, the shard has {n} × {ACT_DIM}",
                hdr.n_envs, hdr.act_dim
            )));
        }
        if actions.len() != n * ACT_DIM {
            return Err(Reply::malformed(format!(
                "payload has {} values, expected {n} × {ACT_DIM} = {}",
                actions.len(),
                n * ACT_DIM
            )));
        }
        let m = self.made.as_mut().ok_or_else(|| {
            Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
        })?;
        if self.session.needs_reset {
            return Err(Reply(
                status::NEEDS_RESET,
                "reset() the envs before stepping them (after attach or make)".into(),
            ));
        }
        m.step(actions)
    }

    fn publish(&self, ctx: &Ctx<'_>, seq: u64, compute_ns: u64, r: Result<u32, Reply>) {
        let made = self.made.as_ref();
        let mut hdr = ObsHeader {
            seq,
            instance: ctx.instance,
            compute_ns,
            n_envs: self.spec.n as u32,
            ..ObsHeader::default()
        };
        if let Some(m) = made {
            hdr.obs_dim = m.layout.obs_dim as u32;
            hdr.n_terms = m.n_terms as u32;
            hdr.n_metrics = m.n_metrics as u32;
        }
        let res = match r {
            Ok(flags) => {
                let Some(m) = made else { return };
                hdr.flags = flags;
                self.obs.loan_slice_uninit(m.layout.total).map(|mut s| {
                    *s.user_header_mut() = hdr;
                    s.write_from_slice(&bytemuck::cast_slice::<u64, u8>(&m.stage)[..m.layout.total])
                })
            }
            Err(Reply(code, msg)) => {
                hdr.status = code;
                let b = msg.as_bytes();
                self.obs.loan_slice_uninit(b.len()).map(|mut s| {
                    *s.user_header_mut() = hdr;
                    s.write_from_slice(b)
                })
            }
        };
        match res {
            Ok(s) => {
                if let Err(e) = s.send() {
                    log(ctx, &format!("shard {}: send failed: {e:?}", self.spec.index));
                }
            }
            Err(e) => log(ctx, &format!("shard {}: loan failed: {e:?}", self.spec.index)),
        }
        if let Err(e) = self.notifier.notify() {
            log(ctx, &format!("shard {}: notify failed: {e:?}", self.spec.index));
        }
    }

    /// Process everything pending on this shard. Returns (messages handled, after).
    fn poll(&mut self, ctx: &Ctx<'_>) -> (usize, After) {
        let mut handled = 0;
        let mut after = After::Continue;
        loop {
            let req = match self.ctl.receive() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    log(ctx, &format!("shard {}: ctl receive: {e:?}", self.spec.index));
                    break;
                }
            };
            handled += 1;
            if self.answer(ctx, req) == After::Shutdown {
                after = After::Shutdown;
            }
        }
        loop {
            let sample = match self.act.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    log(ctx, &format!("shard {}: act receive: {e:?}", self.spec.index));
                    break;
                }
            };
            handled += 1;
            let now = Instant::now();
            if let Some(t) = self.last_reply {
                let gap = now.duration_since(t).as_secs_f64() * 1e6;
                self.think_us = 0.8 * self.think_us + 0.2 * gap.min(1e6);
            }
            let hdr = *sample.user_header();
            let t0 = Instant::now();
            let r = catch_unwind(AssertUnwindSafe(|| self.data(&hdr, sample.payload())))
                .unwrap_or_else(|_| {
                    Err(Reply(status::INTERNAL, "the server panicked while stepping".into()))
                });
            let compute_ns = t0.elapsed().as_nanos() as u64;
            drop(sample);
            if matches!(&r, Err(Reply(status::INTERNAL, _))) {
                self.made = None; // unknown state: must be made again
            }
            if r.is_ok() {
                self.steps += 1;
            }
            self.publish(ctx, hdr.seq, compute_ns, r);
            self.last_reply = Some(Instant::now());
        }
        (handled, after)
    }

    fn answer(
        &mut self,
        ctx: &Ctx<'_>,
        req: ActiveRequest<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    ) -> After {
        let hdr = *req.user_header();
        let origin = req.origin();
        let (r, after) =
            catch_unwind(AssertUnwindSafe(|| self.control(ctx, &hdr, origin, req.payload())))
                .unwrap_or_else(|_| {
                    self.made = None;
                    (Err(Reply(status::INTERNAL, "the server panicked".into())), After::Continue)
                });
        let (code, body) = match r {
            Ok(b) => (status::OK, b),
            Err(Reply(c, m)) => (c, m.into_bytes()),
        };
        let resp_hdr = CtlHeader {
            request_id: hdr.request_id,
            instance: ctx.instance,
            op: hdr.op,
            status: code,
            shard: self.spec.index,
            reserved: 0,
        };
        let sent = req.loan_slice_uninit(body.len()).map(|mut r| {
            *r.user_header_mut() = resp_hdr;
            r.write_from_slice(&body)
        });
        match sent {
            Ok(r) => {
                if let Err(e) = r.send() {
                    log(ctx, &format!("shard {}: ctl send: {e:?}", self.spec.index));
                }
            }
            Err(e) => log(ctx, &format!("shard {}: ctl loan: {e:?}", self.spec.index)),
        }
        drop(req);
        if let Err(e) = self.notifier.notify() {
            log(ctx, &format!("shard {}: notify failed: {e:?}", self.spec.index));
        }
        after
    }

    /// Release the session if its client is gone.
    fn housekeeping(&mut self, ctx: &Ctx<'_>) {
        if self.session.owner.is_some() && self.ctl_svc.dynamic_config().number_of_clients() == 0 {
            log(
                ctx,
                &format!(
                    "shard {}: client gone after {} steps; session released",
                    self.spec.index, self.steps
                ),
            );
            self.session = Session::default();
            self.last_reply = None;
            while let Ok(Some(_stale)) = self.act.receive() {}
        }
    }
}

fn log(ctx: &Ctx<'_>, msg: &str) {
    if !ctx.args.quiet {
        eprintln!("[aifm-server {}] {msg}", ctx.args.run_id);
    }
}

fn svc_name(run: &str, shard: u32, kind: &str) -> Result<ServiceName, String> {
    let s = crate::protocol::service_name(run, shard, kind);
    ServiceName::new(&s).map_err(|e| format!("service name {s:?}: {e:?}"))
}

fn verifier(
    args: &ServerArgs,
    s: &ShardSpec,
    num_shards: u32,
    total: usize,
) -> Result<AttributeVerifier, String> {
    let kv = [
        (attr::PROTOCOL, PROTOCOL_VERSION.to_string()),
        (attr::LAYOUT, LAYOUT_TAG.to_string()),
        (attr::SHARD, s.index.to_string()),
        (attr::NUM_SHARDS, num_shards.to_string()),
        (attr::ENV_OFFSET, s.env_offset.to_string()),
        (attr::NUM_ENVS, s.n.to_string()),
        (attr::TOTAL_ENVS, total.to_string()),
    ];
    let _ = args;
    let mut v = AttributeVerifier::new();
    for (k, val) in kv {
        let key = AttributeKey::new(k.as_bytes()).map_err(|e| format!("{e:?}"))?;
        let value = AttributeValue::new(val.as_bytes()).map_err(|e| format!("{e:?}"))?;
        v = v.require(&key, &value).map_err(|e| format!("attribute {k}: {e:?}"))?;
    }
    Ok(v)
}

fn open_shard(
    node: &Node<Svc>,
    args: &ServerArgs,
    s: ShardSpec,
    num_shards: u32,
    total: usize,
) -> Result<(Shard, Listener<Svc>), String> {
    let run = &args.run_id;
    let v = verifier(args, &s, num_shards, total)?;
    let which = |kind: &str, e: String| {
        format!(
            "shard {}: service {}: {e}",
            s.index,
            crate::protocol::service_name(run, s.index, kind)
        )
    };
    let busy = |e: &dyn std::fmt::Debug| {
        format!("{e:?} (another aifm-server already serves this shard of run {run:?})")
    };
    let ctl_svc = node
        .service_builder(&svc_name(run, s.index, "ctl")?)
        .request_response::<[u8], [u8]>()
        .request_user_header::<CtlHeader>()
        .response_user_header::<CtlHeader>()
        .max_servers(1)
        .max_clients(1)
        .max_nodes(4)
        .max_active_requests_per_client(2)
        .max_response_buffer_size(2)
        .max_borrowed_responses_per_pending_response(2)
        .enable_fire_and_forget_requests(false)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("ctl", format!("{e:?}")))?;
    let act_svc = node
        .service_builder(&svc_name(run, s.index, "act")?)
        .publish_subscribe::<[f32]>()
        .user_header::<ActHeader>()
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(4)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(false)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("act", format!("{e:?}")))?;
    let obs_svc = node
        .service_builder(&svc_name(run, s.index, "obs")?)
        .publish_subscribe::<[u8]>()
        .user_header::<ObsHeader>()
        .payload_alignment(Alignment::new(crate::protocol::SECTION_ALIGN).expect("a power of two"))
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(4)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .subscriber_max_borrowed_samples(4)
        .enable_safe_overflow(false)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("obs", format!("{e:?}")))?;
    let act_ev = node
        .service_builder(&svc_name(run, s.index, "act")?)
        .event()
        .max_listeners(2)
        .max_notifiers(4)
        .max_nodes(4)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("act (event)", format!("{e:?}")))?;
    let obs_ev = node
        .service_builder(&svc_name(run, s.index, "obs")?)
        .event()
        .max_listeners(4)
        .max_notifiers(2)
        .max_nodes(4)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("obs (event)", format!("{e:?}")))?;
    let max_obs = ObsLayout::new(s.n, MAX_OBS_DIM).total;
    let ctl = ctl_svc
        .server_builder()
        .initial_max_slice_len(max_obs.max(1 << 16))
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| which("ctl", busy(&e)))?;
    let act = act_svc.subscriber_builder().create().map_err(|e| which("act", busy(&e)))?;
    let obs = obs_svc
        .publisher_builder()
        .initial_max_slice_len(max_obs)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .max_loaned_samples(1)
        .create()
        .map_err(|e| which("obs", busy(&e)))?;
    let listener = act_ev.listener_builder().create().map_err(|e| which("act", busy(&e)))?;
    let notifier = obs_ev.notifier_builder().create().map_err(|e| which("obs", busy(&e)))?;
    Ok((
        Shard {
            spec: s,
            ctl_svc,
            ctl,
            act,
            obs,
            notifier,
            made: None,
            session: Session::default(),
            last_reply: None,
            think_us: 0.0,
            steps: 0,
        },
        listener,
    ))
}

/// Remove services of our shards whose static config survived a crash during creation (no
/// dynamic part left, so no process can be using them); they would make `open` fail forever.
fn remove_orphans(node: &Node<Svc>, cfg: &Config, args: &ServerArgs) -> usize {
    let mine: Vec<String> = args
        .shards
        .iter()
        .flat_map(|s| {
            ["ctl", "act", "obs"]
                .map(|k| crate::protocol::service_name(&args.run_id, s.index, k))
                .into_iter()
        })
        .collect();
    let mut orphans = Vec::new();
    let _ = <Svc as iceoryx2::service::Service>::list(cfg, |d| {
        let name = d.static_details.name().to_string();
        if d.dynamic_details.is_none() && mine.contains(&name) {
            use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Mp;
            let p = match d.static_details.messaging_pattern() {
                Mp::RequestResponse(_) => MessagingPattern::RequestResponse,
                Mp::PublishSubscribe(_) => MessagingPattern::PublishSubscribe,
                Mp::Event(_) => MessagingPattern::Event,
                _ => MessagingPattern::Blackboard,
            };
            orphans.push((*d.static_details.name(), p));
        }
        CallbackProgression::Continue
    });
    let mut removed = 0;
    for (name, pattern) in orphans {
        if force_remove(node, &name, pattern) {
            removed += 1;
        }
    }
    removed
}

#[allow(unsafe_code)]
fn force_remove(node: &Node<Svc>, name: &ServiceName, pattern: MessagingPattern) -> bool {
    // SAFETY: called only for services of this server's own shards whose dynamic config is
    // gone: no living process is attached to them (the precondition of force_remove_service).
    unsafe { node.force_remove_service(name, pattern) }.unwrap_or(false)
}

/// Run the server until SIGTERM/SIGINT, a CLOSE with shutdown, or (with
/// `--exit-with-parent`) the death of the parent. Errors are startup failures.
pub fn run(args: ServerArgs) -> Result<(), String> {
    set_log_level_from_env_or(LogLevel::Error);
    if !crate::protocol::valid_run_id(&args.run_id) {
        return Err(format!("run id {:?} must be 1-64 of [A-Za-z0-9_-]", args.run_id));
    }
    let num_shards = args
        .num_shards
        .unwrap_or_else(|| args.shards.iter().map(|s| s.index + 1).max().unwrap_or(1));
    let total_envs = args
        .total_envs
        .unwrap_or_else(|| args.shards.iter().map(|s| s.env_offset + s.n).max().unwrap_or(0));
    for s in &args.shards {
        if s.index >= num_shards || s.env_offset + s.n > total_envs {
            return Err(format!(
                "shard {s:?} lies outside {num_shards} shards / {total_envs} envs"
            ));
        }
    }
    let mut seen = std::collections::HashSet::new();
    if !args.shards.iter().all(|s| seen.insert(s.index)) {
        return Err("a shard index is given twice".into());
    }
    let parent = std::os::unix::process::parent_id();
    let domain = Domain::from_env();
    let cfg = domain.config()?;
    let node = NodeBuilder::new()
        .name(
            &NodeName::new(&format!("aifm-server-{}", args.run_id))
                .map_err(|e| format!("{e:?}"))?,
        )
        .config(&cfg)
        .create::<Svc>()
        .map_err(|e| {
            format!("cannot create the iceoryx2 node in {}: {e:?}", domain.root.display())
        })?;
    // iceoryx2 installs its SIGTERM/SIGINT handler lazily, on the first check: do it now, so
    // that a termination request from here on ends in a clean shutdown (not the default
    // action, which would leave every file behind)
    if node.wait(Duration::ZERO).is_err() {
        return Ok(());
    }
    domain.restrict_files();
    let instance = crate::protocol::new_instance_id();
    let ctx0 = Ctx { instance, args: &args, num_shards, total_envs, other_sessions: 0 };
    let cleaned = node.try_cleanup_dead_nodes();
    let orphans = remove_orphans(&node, &cfg, &args);
    if orphans > 0 {
        log(&ctx0, &format!("removed {orphans} orphaned service(s)"));
    }
    let _ = cleaned;

    let mut shards = Vec::new();
    let mut listeners = Vec::new();
    for s in &args.shards {
        let (shard, l) = open_shard(&node, &args, *s, num_shards, total_envs)?;
        shards.push(shard);
        listeners.push(l);
    }
    if let Some(env) = &args.env {
        let task = task_of(env).ok_or_else(|| format!("unknown env {env:?}"))?;
        let config: Value = serde_json::from_str(&args.config_json)
            .map_err(|e| format!("--config-json: invalid JSON: {e}"))?;
        for sh in &mut shards {
            let req = MakeReq {
                task: Some(task.name().into()),
                config: Some(config.clone()),
                configs: None,
                autoreset_mode: Some(args.autoreset.clone()),
                num_threads: Some(args.threads),
            };
            sh.make(req).map_err(|Reply(c, m)| format!("{}: {m}", status::name(c)))?;
        }
    }

    let waitset = WaitSetBuilder::new()
        .create::<Svc>()
        .map_err(|e| format!("cannot create the WaitSet: {e:?}"))?;
    let mut guards = Vec::new();
    for l in &listeners {
        guards.push(waitset.attach_notification(l).map_err(|e| format!("WaitSet: {e:?}"))?);
    }
    let hk = Duration::from_millis(args.housekeeping_ms.max(1));
    let _tick = waitset.attach_interval(hk).map_err(|e| format!("WaitSet: {e:?}"))?;

    let ready = json!({
        "ready": true, "pid": std::process::id(), "run_id": args.run_id, "instance": instance.to_string(),
        "shards": args.shards.iter().map(|s| s.index).collect::<Vec<_>>(),
        "protocol": PROTOCOL_VERSION, "root": domain.root.display().to_string(), "prefix": domain.prefix,
    });
    println!("READY {ready}");
    {
        use std::io::Write;
        let _ = std::io::stdout().flush();
    }
    log(
        &ctx0,
        &format!(
            "serving shards {:?} ({} envs) as pid {}",
            args.shards.iter().map(|s| s.index).collect::<Vec<_>>(),
            args.shards.iter().map(|s| s.n).sum::<usize>(),
            std::process::id()
        ),
    );

    let spin = Duration::from_micros(args.spin_us);
    let mut last_hk = Instant::now();
    let mut spins = 0u32;
    let mut last_msg = Instant::now();
    loop {
        // serve everything pending, then spin while a learner answers quickly (the spin
        // budget counts from the last message, so an idle server always ends up blocking)
        loop {
            let sessions = shards.iter().filter(|s| s.session.owner.is_some()).count();
            let mut handled = 0;
            for sh in shards.iter_mut() {
                let mine = sh.session.owner.is_some() as usize;
                let ctx = Ctx { other_sessions: sessions - mine, ..ctx0 };
                let (h, after) = sh.poll(&ctx);
                handled += h;
                if after == After::Shutdown {
                    log(&ctx0, "shutdown requested by the client");
                    return Ok(());
                }
            }
            if handled > 0 {
                last_msg = Instant::now();
                continue;
            }
            let budget = match args.wait {
                WaitMode::Event => Duration::ZERO,
                WaitMode::Poll if sessions > 0 => Duration::from_secs(1),
                WaitMode::Poll => Duration::ZERO,
                WaitMode::Hybrid => {
                    // spin only when some attached learner answers within the budget
                    let quick = shards.iter().any(|s| {
                        s.session.owner.is_some()
                            && s.last_reply.is_some()
                            && s.think_us <= args.spin_us as f64
                    });
                    if quick {
                        spin
                    } else {
                        Duration::ZERO
                    }
                }
            };
            if last_msg.elapsed() >= budget || last_hk.elapsed() >= hk {
                break;
            }
            // spin politely: on a busy machine the learner may need this core
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(16) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        if last_hk.elapsed() >= hk {
            last_hk = Instant::now();
            node.try_cleanup_dead_nodes();
            for sh in shards.iter_mut() {
                sh.housekeeping(&ctx0);
            }
            if args.exit_with_parent && std::os::unix::process::parent_id() != parent {
                log(&ctx0, "parent process gone; exiting");
                return Ok(());
            }
        }
        let res = waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, hk);
        for l in &listeners {
            let _ = l.try_wait(|_| {});
        }
        match res {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                log(&ctx0, "termination requested; shutting down");
                return Ok(());
            }
            Ok(_) => {}
            Err(e) => return Err(format!("WaitSet: {e:?}")),
        }
        let _ = &guards;
    }
}
