//! The learner side of the transport: a [`Client`] attached to the shards of one run
//! (`docs/shm_protocol.md`). No Python here: the Python binding (`aifm._core.ShmClient`) is a
//! thin class over it, and the crate's integration tests drive it against a live
//! `aifm-server`.
//!
//! [`Client::step`] sends every shard its rows of the actions, then waits for all replies:
//! it spins for a while (hybrid waiting, adapted to the measured reply time), then blocks on
//! the shard's event listener and checks every so often whether the server still lives, so a
//! dead server is [`ClientError::Gone`] within the liveness timeout instead of a hang, and
//! whether the caller was interrupted (the [`Interrupt`] closure given at connection). The
//! reply ([`StepOut`]) keeps the shared-memory chunks, so a caller can view the observations
//! in place ([`StepOut::into_single_sample`]).
//!
//! * `discover`: which shards of a run the domain serves;
//! * `conn`: opening a shard's services, control requests;
//! * `wait`: the waiting strategy.

mod conn;
mod discover;
mod step;
mod wait;

use std::time::{Duration, Instant};

use serde_json::{json, Value};
use thiserror::Error;

use crate::protocol::{
    op, status, ActHeader, CtlHeader, Domain, ObsHeader, ResetLayout, ACT_DIM, LAYOUT_TAG,
    PROTOCOL_VERSION, TARGETS_STRIDE,
};
use crate::services::ServiceError;
use conn::{Conn, ShardConn};
pub use step::{ObsSample, StepOut};
use wait::{wait_for, Waiting};
pub use wait::{Interrupt, WaitMode};

/// Errors of the client. [`ClientError::Status`] carries a protocol status code
/// ([`crate::protocol::status`]): replied by a server, or the same check made by the client
/// before sending.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The server died or vanished, or there is none for the run.
    #[error("{0}")]
    Gone(String),
    /// No reply in time from a living server.
    #[error("{0}")]
    Timeout(String),
    /// Protocol or layout mismatch.
    #[error("{0}")]
    Mismatch(String),
    /// The shard is used by another learner.
    #[error("{0}")]
    Busy(String),
    /// An error status (code, message).
    #[error("{1}")]
    Status(u32, String),
    /// Any other transport failure.
    #[error("{0}")]
    Shm(String),
    /// The caller's [`Interrupt`] asked to stop waiting.
    #[error("interrupted while waiting")]
    Interrupted,
}

impl From<ServiceError> for ClientError {
    fn from(e: ServiceError) -> Self {
        ClientError::Shm(e.0)
    }
}

impl ClientError {
    /// The message with the status name of a [`ClientError::Status`].
    pub fn message(&self) -> String {
        match self {
            ClientError::Status(c, m) => format!("{}: {m}", status::name(*c)),
            e => e.to_string(),
        }
    }
}

/// How to reach and wait for a run's servers.
#[derive(Debug, Clone)]
pub struct Options {
    /// The iceoryx2 domain (usually [`Domain::from_env`]).
    pub domain: Domain,
    /// The run id.
    pub run: String,
    /// Shard indices to attach (None: every shard of the run).
    pub shards: Option<Vec<u32>>,
    /// Waiting strategy.
    pub wait: WaitMode,
    /// Longest spin before blocking (hybrid).
    pub spin_max: Duration,
    /// A silent server is checked for life every quarter of this.
    pub liveness: Duration,
    /// Longest wait for the reply to a step.
    pub step_timeout: Duration,
    /// How long to wait for the run's services to appear.
    pub connect_timeout: Duration,
}

impl Options {
    /// The defaults of `aifm.shm.ShmVectorEnv` for `run`: hybrid waiting, 200 µs spin, 1 s
    /// liveness, 60 s step timeout, 5 s connect timeout, every shard.
    pub fn new(domain: Domain, run: &str) -> Self {
        Self {
            domain,
            run: run.into(),
            shards: None,
            wait: WaitMode::Hybrid,
            spin_max: Duration::from_micros(200),
            liveness: Duration::from_secs(1),
            step_timeout: Duration::from_secs(60),
            connect_timeout: Duration::from_secs(5),
        }
    }
}

/// The reply to a message sent with [`Client::raw_request`] or [`Client::raw_actions`].
#[derive(Debug, Clone, PartialEq)]
pub struct RawReply<H> {
    /// The reply's user header.
    pub header: H,
    /// The reply's payload (copied out of shared memory).
    pub payload: Vec<u8>,
    /// Further replies found right after the first (0 when the server keeps to one reply per
    /// message).
    pub extra: usize,
}

/// A client of the shards of one run.
pub struct Client {
    conn: Option<Conn>,
    opts: Options,
    cfg: iceoryx2::config::Config,
    waiting: Waiting,
    interrupt: Interrupt,
    broken: Option<String>,
    request_id: u64,
    /// Mean reply wait of recent steps [s] (adapts the spin window).
    ema_wait: f64,
    num_envs: usize,
    obs_dim: usize,
    mode: String,
    /// Autoreset disabled: envs whose episode ended (need a reset before the next step).
    pending_reset: Vec<bool>,
    never_reset: bool,
    /// Info keys of the task targets (`target_names` of the info JSON).
    target_names: Vec<String>,
    /// `f64[num_envs][target_names.len()]`: the targets of the envs reset by the last reply
    /// that reset some env (zero for the other envs).
    targets: Vec<f64>,
}

impl Client {
    /// Attach to the shards of `opts.run` (waiting up to the connect timeout for them to
    /// appear). `interrupt` is polled while blocked.
    pub fn connect(opts: Options, interrupt: Interrupt) -> Result<Self, ClientError> {
        if !crate::protocol::valid_run_id(&opts.run) {
            return Err(ClientError::Status(
                status::CONFIG,
                format!("run id {:?} must be 1-64 of [A-Za-z0-9_-]", opts.run),
            ));
        }
        let cfg = opts.domain.config().map_err(ClientError::Shm)?;
        let waiting = Waiting {
            mode: opts.wait,
            spin_max: opts.spin_max,
            liveness: opts.liveness,
            step_timeout: opts.step_timeout,
            request_timeout: opts.step_timeout.max(Duration::from_secs(300)),
        };
        let mut c = Self {
            conn: None,
            opts,
            cfg,
            waiting,
            interrupt,
            broken: None,
            request_id: 0,
            ema_wait: 0.0,
            num_envs: 0,
            obs_dim: 0,
            mode: String::new(),
            pending_reset: Vec::new(),
            never_reset: true,
            target_names: Vec::new(),
            targets: Vec::new(),
        };
        c.attach()?;
        Ok(c)
    }

    fn conn(&self) -> Result<&Conn, ClientError> {
        if let Some(why) = &self.broken {
            return Err(ClientError::Shm(format!(
                "the connection broke ({why}); call reset() to reconnect"
            )));
        }
        self.conn
            .as_ref()
            .ok_or_else(|| ClientError::Shm("the client is closed or not connected".into()))
    }

    fn next_id(&mut self) -> u64 {
        self.request_id += 1;
        self.request_id
    }

    /// A transport failure breaks the connection until the next reset (reconnect).
    fn mark(&mut self, e: &ClientError) {
        if self.broken.is_some() {
            return; // keep the first reason (a call on a broken connection fails with it)
        }
        self.broken = match e {
            ClientError::Gone(m) | ClientError::Timeout(m) | ClientError::Shm(m) => Some(m.clone()),
            ClientError::Interrupted => Some("interrupted while waiting".into()),
            _ => return,
        };
    }

    fn absorb_infos(&mut self, infos: Vec<Value>) -> Result<(), ClientError> {
        let conn = self.conn.as_mut().ok_or_else(|| ClientError::Shm("closed".into()))?;
        let mut total = 0;
        for (s, info) in conn.shards.iter_mut().zip(infos) {
            s.instance = info["instance"].as_str().and_then(|x| x.parse().ok()).unwrap_or(0);
            s.info = info;
            total += s.n;
        }
        let first = &conn.shards[0].info;
        self.obs_dim = first["obs_dim"].as_u64().unwrap_or(0) as usize;
        self.mode = first["autoreset_mode"].as_str().unwrap_or("").to_string();
        for s in &conn.shards {
            if s.info["obs_dim"] != first["obs_dim"]
                || s.info["autoreset_mode"] != first["autoreset_mode"]
            {
                return Err(ClientError::Shm(format!(
                    "shards disagree: shard {} has obs_dim {} / mode {}, shard {} has {} / {}",
                    conn.shards[0].index,
                    first["obs_dim"],
                    first["autoreset_mode"],
                    s.index,
                    s.info["obs_dim"],
                    s.info["autoreset_mode"]
                )));
            }
        }
        let mut expect = conn.shards[0].env_offset;
        for s in &conn.shards {
            if s.env_offset != expect {
                return Err(ClientError::Shm(format!(
                    "the attached shards do not cover contiguous envs (shard {} starts at env {}, \
                     expected {expect})",
                    s.index, s.env_offset
                )));
            }
            expect += s.n;
        }
        self.target_names = first["target_names"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
            .unwrap_or_default();
        if self.target_names.len() > TARGETS_STRIDE {
            return Err(ClientError::Mismatch(format!(
                "shard {} reports {} targets, more than the layout's {TARGETS_STRIDE}",
                conn.shards[0].index,
                self.target_names.len()
            )));
        }
        self.num_envs = total;
        self.pending_reset = vec![false; total];
        self.never_reset = true;
        self.targets = vec![0.0; total * self.target_names.len()];
        Ok(())
    }

    fn attach(&mut self) -> Result<(), ClientError> {
        let r = self.attach_inner();
        if let Err(e) = &r {
            self.broken = Some(format!("attach failed: {}", e.message()));
        }
        r
    }

    fn attach_inner(&mut self) -> Result<(), ClientError> {
        let o = &self.opts;
        let conn =
            Conn::connect(&o.domain, &self.cfg, &o.run, o.shards.as_deref(), o.connect_timeout)?;
        self.conn = Some(conn);
        self.broken = None;
        let body =
            json!({"protocol": PROTOCOL_VERSION, "layout": LAYOUT_TAG}).to_string().into_bytes();
        let id = self.next_id();
        let conn = self.conn.as_ref().ok_or_else(|| ClientError::Shm("closed".into()))?;
        let bodies = vec![body; conn.shards.len()];
        let replies = conn.request_all(&self.waiting, op::ATTACH, &bodies, id, &self.interrupt)?;
        let mut infos = Vec::new();
        for (h, b) in &replies {
            conn::remote(h, b)?;
            infos.push(
                serde_json::from_slice(b)
                    .map_err(|e| ClientError::Shm(format!("ATTACH reply is not JSON: {e}")))?,
            );
        }
        self.absorb_infos(infos)?;
        for s in &mut self.conn.as_mut().ok_or_else(|| ClientError::Shm("closed".into()))?.shards {
            s.seq = 0;
        }
        Ok(())
    }

    fn spin_window(&self) -> Duration {
        match self.waiting.mode {
            WaitMode::Event => Duration::ZERO,
            WaitMode::Poll => self.waiting.step_timeout,
            WaitMode::Hybrid => {
                let max = self.waiting.spin_max.as_secs_f64();
                if self.ema_wait > max {
                    Duration::ZERO
                } else {
                    Duration::from_secs_f64((2.0 * self.ema_wait).clamp(20e-6, max.max(20e-6)))
                        .min(self.waiting.spin_max)
                }
            }
        }
    }

    /// Send the actions to every shard and wait for every reply.
    fn roundtrip(&mut self, actions: &[f32]) -> Result<Vec<ObsSample>, ClientError> {
        let spin = self.spin_window();
        let w = self.waiting;
        let conn = self.conn.as_mut().ok_or_else(|| ClientError::Shm("closed".into()))?;
        let base = conn.shards[0].env_offset;
        for s in conn.shards.iter_mut() {
            s.seq += 1;
            let rows = &actions[(s.env_offset - base) * ACT_DIM..][..s.n * ACT_DIM];
            let mut smp = s
                .act
                .loan_slice_uninit(s.n * ACT_DIM)
                .map_err(|e| ClientError::Shm(format!("shard {}: loan actions: {e:?}", s.index)))?;
            *smp.user_header_mut() = ActHeader {
                seq: s.seq,
                n_envs: s.n as u32,
                act_dim: ACT_DIM as u32,
                flags: 0,
                reserved: 0,
            };
            smp.write_from_slice(rows)
                .send()
                .map_err(|e| ClientError::Shm(format!("shard {}: send actions: {e:?}", s.index)))?;
            let _ = s.notifier.notify();
        }
        let conn = &*conn;
        let t0 = Instant::now();
        let mut out = Vec::with_capacity(conn.shards.len());
        let mut r = Ok(());
        for s in &conn.shards {
            let got = wait_for(
                &conn.node,
                s,
                &w,
                spin,
                w.step_timeout,
                "a step",
                &self.interrupt,
                || loop {
                    match s.obs.receive() {
                        Ok(Some(x)) => {
                            let h = x.user_header();
                            if h.seq == s.seq {
                                return Ok(Some(x));
                            }
                            // a stale reply (e.g. to a step that timed out): skip it
                            if h.seq > s.seq {
                                return Err(ClientError::Shm(format!(
                                    "shard {}: reply seq {} ahead of {}",
                                    s.index, h.seq, s.seq
                                )));
                            }
                        }
                        Ok(None) => return Ok(None),
                        Err(e) => {
                            return Err(ClientError::Shm(format!(
                                "shard {}: receive failed ({e:?}); more observation arrays of \
                                 earlier steps are alive than the server allows borrowed \
                                 (keep copies: copy=True or np.array(obs))",
                                s.index
                            )))
                        }
                    }
                },
            );
            match got {
                Ok(smp) => out.push(smp),
                Err(e) => {
                    r = Err(e);
                    break;
                }
            }
        }
        let waited = t0.elapsed().as_secs_f64();
        self.ema_wait =
            if self.ema_wait == 0.0 { waited } else { 0.8 * self.ema_wait + 0.2 * waited };
        r.map(|()| out)
    }

    /// Step with `actions` (`num_envs × 2`, row-major). A transport failure breaks the
    /// connection until the next [`Client::reset`]; an error status leaves it usable.
    pub fn step(&mut self, actions: &[f32]) -> Result<StepOut, ClientError> {
        self.conn()?;
        let n = self.num_envs;
        if actions.len() != n * ACT_DIM {
            return Err(ClientError::Status(
                status::ACTION,
                format!("actions have {} values, expected {n} × {ACT_DIM}", actions.len()),
            ));
        }
        if self.mode == "disabled" {
            if self.never_reset {
                return Err(ClientError::Status(
                    status::NEEDS_RESET,
                    "reset() the batch before stepping it".into(),
                ));
            }
            if let Some(i) = self.pending_reset.iter().position(|&p| p) {
                return Err(ClientError::Status(
                    status::NEEDS_RESET,
                    if i == 0 {
                        "env 0 needs a reset (autoreset is disabled or reset() was never called)"
                    } else {
                        "an env of the batch needs a reset (autoreset is disabled or reset() was never called)"
                    }
                    .into(),
                ));
            }
        }
        let samples = match self.roundtrip(actions) {
            Ok(s) => s,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let conn = self.conn.as_mut().ok_or_else(|| ClientError::Shm("closed".into()))?;
        // errors replied by the server (the envs of that shard did not move)
        for (s, smp) in conn.shards.iter_mut().zip(&samples) {
            let h = smp.user_header();
            s.compute_ns = h.compute_ns;
            if h.instance != s.instance && s.instance != 0 {
                let e = ClientError::Gone(format!(
                    "the server of shard {} restarted (instance changed); call reset()",
                    s.index
                ));
                self.broken = Some("server restarted".into());
                return Err(e);
            }
            if h.status != status::OK {
                return Err(ClientError::Status(
                    h.status,
                    String::from_utf8_lossy(smp.payload()).into_owned(),
                ));
            }
        }
        let sizes: Vec<usize> = conn.shards.iter().map(|s| s.n).collect();
        let indices: Vec<u32> = conn.shards.iter().map(|s| s.index).collect();
        let out =
            StepOut::gather(samples, &sizes, &indices, &self.target_names, &mut self.targets)?;
        if self.mode == "disabled" {
            for (p, &dn) in self.pending_reset.iter_mut().zip(&out.flags[3]) {
                *p |= dn;
            }
        }
        Ok(out)
    }

    /// Reset the envs selected by `mask` (all if None), `seeds` one per env, `options` one
    /// `(target_heading, initial_heading)` per env (None: the defaults); returns every
    /// env's observation (`num_envs × obs_dim`). Reconnects first if an earlier error broke
    /// the connection (e.g. after a server restart).
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: Option<&[(Option<f64>, Option<f64>)]>,
    ) -> Result<Vec<f32>, ClientError> {
        if self.broken.is_some() || self.conn.is_none() {
            self.conn = None;
            self.attach()?;
        }
        let n = self.num_envs;
        if seeds.len() != n {
            return Err(ClientError::Status(
                status::ACTION,
                format!("seeds has {} entries, expected {n}", seeds.len()),
            ));
        }
        if let Some(m) = mask {
            if m.len() != n {
                return Err(ClientError::Status(
                    status::ACTION,
                    format!("mask has {} entries, expected {n}", m.len()),
                ));
            }
            if self.never_reset {
                return Err(ClientError::Status(
                    status::NEEDS_RESET,
                    "the first reset() of a batch must reset every env".into(),
                ));
            }
        }
        if let Some(o) = options {
            if o.len() != n {
                return Err(ClientError::Status(
                    status::ACTION,
                    format!("options has {} entries, expected {n}", o.len()),
                ));
            }
        }
        let id = self.next_id();
        let conn = self.conn()?;
        let base = conn.shards[0].env_offset;
        let bodies: Vec<Vec<u8>> = conn
            .shards
            .iter()
            .map(|s| {
                let a = s.env_offset - base;
                let m = mask.map(|m| &m[a..a + s.n]);
                let mut body = json!({"seeds": &seeds[a..a + s.n], "mask": m});
                if let Some(o) = options {
                    let rows: Vec<Value> = o[a..a + s.n]
                        .iter()
                        .map(|(t, i)| json!({"target_heading": t, "initial_heading": i}))
                        .collect();
                    body["options"] = Value::Array(rows);
                }
                body.to_string().into_bytes()
            })
            .collect();
        let replies = match conn.request_all(&self.waiting, op::RESET, &bodies, id, &self.interrupt)
        {
            Ok(r) => r,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let conn = self.conn()?;
        let d = self.obs_dim;
        let nt = self.target_names.len();
        let mut obs = Vec::with_capacity(n * d);
        let mut targets = Vec::with_capacity(n * nt);
        for ((h, b), s) in replies.iter().zip(&conn.shards) {
            conn::remote(h, b)?;
            let l = ResetLayout::new(s.n, d);
            if b.len() != l.total {
                return Err(ClientError::Shm(format!(
                    "shard {}: RESET reply has {} bytes, expected {}",
                    s.index,
                    b.len(),
                    l.total
                )));
            }
            obs.extend(
                b[l.obs..l.obs + s.n * d * 4]
                    .chunks_exact(4)
                    .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])),
            );
            for row in
                b[l.targets..l.targets + s.n * TARGETS_STRIDE * 8].chunks_exact(TARGETS_STRIDE * 8)
            {
                targets.extend(
                    row[..nt * 8].chunks_exact(8).map(|c| {
                        f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                    }),
                );
            }
        }
        self.targets = targets;
        match mask {
            None => self.pending_reset.iter_mut().for_each(|p| *p = false),
            Some(m) => {
                for (p, &r) in self.pending_reset.iter_mut().zip(m) {
                    if r {
                        *p = false;
                    }
                }
            }
        }
        self.never_reset = false;
        Ok(obs)
    }

    /// Send `op_code` with one body per shard; the reply bodies (as text).
    fn control_all(
        &mut self,
        op_code: u32,
        bodies: Vec<Vec<u8>>,
    ) -> Result<Vec<String>, ClientError> {
        let id = self.next_id();
        let conn = self.conn()?;
        let replies = match conn.request_all(&self.waiting, op_code, &bodies, id, &self.interrupt) {
            Ok(r) => r,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let mut out = Vec::new();
        for (h, b) in &replies {
            conn::remote(h, b)?;
            out.push(String::from_utf8_lossy(b).into_owned());
        }
        Ok(out)
    }

    /// Build (or keep) the envs of every shard: `spec` is a JSON object with optional `task`,
    /// `config` (shared overrides), `configs` (a list of per-env overrides for all envs),
    /// `autoreset_mode` and `num_threads` (per shard). Returns each shard's info JSON.
    pub fn make(&mut self, spec: &Value) -> Result<Vec<String>, ClientError> {
        let conn = self.conn()?;
        let base = conn.shards[0].env_offset;
        let mut bodies = Vec::new();
        for s in &conn.shards {
            let mut one = spec.clone();
            if let Some(list) = spec.get("configs").and_then(|c| c.as_array()) {
                if list.len() != self.num_envs {
                    return Err(ClientError::Status(
                        status::CONFIG,
                        format!("configs has {} entries, expected {}", list.len(), self.num_envs),
                    ));
                }
                let a = s.env_offset - base;
                one["configs"] = Value::Array(list[a..a + s.n].to_vec());
            }
            bodies.push(one.to_string().into_bytes());
        }
        let out = self.control_all(op::MAKE, bodies)?;
        let infos: Vec<Value> =
            out.iter().map(|s| serde_json::from_str(s).unwrap_or(Value::Null)).collect();
        self.absorb_infos(infos)?;
        Ok(out)
    }

    /// Info JSON of every shard (spaces, names, configuration, layout).
    pub fn spaces(&mut self) -> Result<Vec<String>, ClientError> {
        let n = self.conn()?.shards.len();
        self.control_all(op::SPACES, vec![Vec::new(); n])
    }

    /// JSON of the true state of env `i` (the keys of `Env.state()`).
    pub fn state_json(&mut self, i: usize) -> Result<String, ClientError> {
        if i >= self.num_envs {
            return Err(ClientError::Status(
                status::CONFIG,
                format!("env index {i} out of range 0..{}", self.num_envs),
            ));
        }
        let id = self.next_id();
        let conn = self.conn()?;
        let base = conn.shards[0].env_offset;
        let k = conn.shards.iter().position(|s| i + base < s.env_offset + s.n).unwrap_or(0);
        let s = &conn.shards[k];
        let body = json!({"env": i + base - s.env_offset}).to_string().into_bytes();
        let w = self.waiting;
        let pending = s.send_request(op::STATE, id, &body)?;
        let (h, b) = wait_for(
            &conn.node,
            s,
            &w,
            w.spin_max,
            w.request_timeout,
            "STATE",
            &self.interrupt,
            || match pending.receive() {
                Ok(Some(r)) => Ok(Some((*r.user_header(), r.payload().to_vec()))),
                Ok(None) => Ok(None),
                Err(e) => Err(ClientError::Shm(format!("receive response: {e:?}"))),
            },
        )?;
        conn::remote(&h, &b)?;
        Ok(String::from_utf8_lossy(&b).into_owned())
    }

    /// End the sessions; with `shutdown` the servers exit (refused by a server that still
    /// serves other learners). Idempotent; errors are ignored (the server may be gone).
    pub fn close(&mut self, shutdown: bool) {
        if self.conn.is_some() && self.broken.is_none() {
            let n = self.conn.as_ref().map(|c| c.shards.len()).unwrap_or(0);
            let body = json!({"shutdown": shutdown}).to_string().into_bytes();
            let saved = self.waiting;
            self.waiting.request_timeout = Duration::from_secs(2);
            let _ = self.control_all(op::CLOSE, vec![body; n]);
            self.waiting = saved;
        }
        self.conn = None;
    }

    /// Drop the connection and attach again (to a restarted server). The envs must then be
    /// reset.
    pub fn reconnect(&mut self) -> Result<(), ClientError> {
        self.conn = None;
        self.attach()
    }

    /// Run id.
    pub fn run_id(&self) -> &str {
        &self.opts.run
    }

    /// Number of envs over all attached shards.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation length (0 if the shards have no envs yet).
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Threads stepping the envs, summed over shards.
    pub fn num_threads(&self) -> usize {
        self.conn
            .as_ref()
            .map(|c| {
                c.shards.iter().map(|s| s.info["num_threads"].as_u64().unwrap_or(0) as usize).sum()
            })
            .unwrap_or(0)
    }

    /// Attached shard indices.
    pub fn shards(&self) -> Vec<u32> {
        self.conn.as_ref().map(|c| c.shards.iter().map(|s| s.index).collect()).unwrap_or_default()
    }

    /// Info JSON of every attached shard as of the last ATTACH/MAKE.
    pub fn shard_info(&self) -> Vec<String> {
        self.conn
            .as_ref()
            .map(|c| c.shards.iter().map(|s| s.info.to_string()).collect())
            .unwrap_or_default()
    }

    /// Server compute time of the last step of each shard [ns].
    pub fn last_compute_ns(&self) -> Vec<u64> {
        self.conn
            .as_ref()
            .map(|c| c.shards.iter().map(|s| s.compute_ns).collect())
            .unwrap_or_default()
    }

    /// The reason the connection is broken (None if healthy).
    pub fn broken(&self) -> Option<&str> {
        self.broken.as_deref()
    }

    fn raw_shard(&self, shard: usize) -> Result<(&Conn, usize), ClientError> {
        let conn = self.conn()?;
        if shard >= conn.shards.len() {
            return Err(ClientError::Status(
                status::CONFIG,
                format!("no attached shard at position {shard} (of {})", conn.shards.len()),
            ));
        }
        Ok((conn, shard))
    }

    /// Protocol-level access for conformance and fuzz tests: send a control request with
    /// `header` (every field as given, also values a well-behaved client never sends) and
    /// `body` to the attached shard at position `shard` of [`Client::shards`], and wait up to
    /// `timeout` for its response. The client's own bookkeeping (sequence numbers, session,
    /// spaces) is not updated: call [`Client::reconnect`] before the typed calls again.
    pub fn raw_request(
        &mut self,
        shard: usize,
        header: CtlHeader,
        body: &[u8],
        timeout: Duration,
    ) -> Result<RawReply<CtlHeader>, ClientError> {
        self.raw_exchange(
            shard,
            timeout,
            "a raw control request",
            |s| s.send_request_with(header, body),
            |_, pending| match pending.receive() {
                Ok(Some(r)) => Ok(Some((*r.user_header(), r.payload().to_vec()))),
                Ok(None) => Ok(None),
                Err(e) => Err(ClientError::Shm(format!("receive response: {e:?}"))),
            },
        )
    }

    /// Protocol-level access for conformance and fuzz tests: publish one action message with
    /// `header` and `actions` (any length) to the attached shard at position `shard` and wait
    /// up to `timeout` for the next observation message. Like [`Client::raw_request`] it
    /// leaves the client's bookkeeping alone.
    pub fn raw_actions(
        &mut self,
        shard: usize,
        header: ActHeader,
        actions: &[f32],
        timeout: Duration,
    ) -> Result<RawReply<ObsHeader>, ClientError> {
        self.raw_exchange(
            shard,
            timeout,
            "a raw action message",
            |s| {
                let mut smp = s.act.loan_slice_uninit(actions.len()).map_err(|e| {
                    ClientError::Shm(format!("shard {}: loan actions: {e:?}", s.index))
                })?;
                *smp.user_header_mut() = header;
                smp.write_from_slice(actions).send().map_err(|e| {
                    ClientError::Shm(format!("shard {}: send actions: {e:?}", s.index))
                })?;
                let _ = s.notifier.notify();
                Ok(())
            },
            |s, _| match s.obs.receive() {
                Ok(Some(x)) => Ok(Some((*x.user_header(), x.payload().to_vec()))),
                Ok(None) => Ok(None),
                Err(e) => Err(ClientError::Shm(format!("receive: {e:?}"))),
            },
        )
    }

    /// The exchange behind [`Client::raw_request`] and [`Client::raw_actions`]: `send` one
    /// message to the attached shard at position `shard`, wait up to `timeout` for the first
    /// reply `receive` finds, count the further replies right behind it; a transport failure
    /// marks the connection broken, as in the typed calls.
    fn raw_exchange<H, P>(
        &mut self,
        shard: usize,
        timeout: Duration,
        what: &str,
        send: impl FnOnce(&ShardConn) -> Result<P, ClientError>,
        mut receive: impl FnMut(&ShardConn, &P) -> Result<Option<(H, Vec<u8>)>, ClientError>,
    ) -> Result<RawReply<H>, ClientError> {
        let r = (|| {
            let (conn, k) = self.raw_shard(shard)?;
            let s = &conn.shards[k];
            let w = self.waiting;
            let sent = send(s)?;
            let (header, payload) =
                wait_for(&conn.node, s, &w, w.spin_max, timeout, what, &self.interrupt, || {
                    receive(s, &sent)
                })?;
            let mut extra = 0;
            while let Ok(Some(_)) = receive(s, &sent) {
                extra += 1;
            }
            Ok(RawReply { header, payload, extra })
        })();
        if let Err(e) = &r {
            self.mark(e);
        }
        r
    }

    /// The info keys of the task targets and, row-major `num_envs × keys`, the targets of the
    /// envs reset by the last reset or by the last step that reset some env (zero for the
    /// other envs).
    pub fn targets(&self) -> (&[String], &[f64]) {
        (&self.target_names, &self.targets)
    }
}
