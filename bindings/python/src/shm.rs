//! `aifm._core.ShmClient`: the learner side of the shared-memory transport (protocol of
//! `aifm_shm::protocol`, documented in `docs/shm_protocol.md`), plus `shm_serve` (the server
//! loop, for a Python process that has no `aifm-server` binary) and `shm_cleanup`.
//!
//! The client talks to one or more shards of one run. `step` sends every shard its rows of the
//! actions, then waits for all replies with the GIL released: it spins for a while (hybrid
//! waiting, adapted to the measured reply time), then blocks on the shard's event listener
//! and checks every so often whether the server is still alive, so that a dead server raises
//! `aifm.shm.ServerGone` within the liveness timeout instead of hanging. With a single shard
//! and `copy_obs = False` the observation array is a read-only view of the shared-memory
//! chunk; the chunk is returned to the server when the last view of it is dropped.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use aifm_core::batch::FLAG_NAMES;
use aifm_shm::iceoryx2;
use aifm_shm::protocol::{
    attr, obs_flags, op, status, ActHeader, CtlHeader, Domain, ObsHeader, ObsLayout, ResetLayout,
    ACT_DIM, LAYOUT_TAG, METRICS_STRIDE, PROTOCOL_VERSION, TARGETS_STRIDE, TERMS_STRIDE,
};
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::publish_subscribe;
use numpy::ndarray::ArrayView2;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{raise, Kind};

type Svc = ipc_threadsafe::Service;
type ObsSample = Sample<Svc, [u8], ObsHeader>;
type CtlPending = PendingResponse<Svc, [u8], CtlHeader, [u8], CtlHeader>;

/// Errors of the client, mapped to Python classes with the GIL held.
#[derive(Debug)]
enum CErr {
    /// The server died or vanished (`aifm.shm.ServerGone`).
    Gone(String),
    /// No reply in time from a living server (`aifm.shm.ShmTimeout`).
    Timeout(String),
    /// Protocol or layout mismatch (`aifm.shm.ProtocolMismatch`).
    Mismatch(String),
    /// The shard is used by another learner (`aifm.shm.ShardBusy`).
    Busy(String),
    /// An error status replied by the server.
    Remote(u32, String),
    /// Anything else (`aifm.shm.ShmError`).
    Shm(String),
    /// A Python exception (KeyboardInterrupt while waiting).
    Py(PyErr),
}

impl CErr {
    fn message(&self) -> String {
        match self {
            CErr::Gone(m) | CErr::Timeout(m) | CErr::Mismatch(m) | CErr::Busy(m) | CErr::Shm(m) => {
                m.clone()
            }
            CErr::Remote(c, m) => format!("{}: {m}", status::name(*c)),
            CErr::Py(e) => e.to_string(),
        }
    }

    fn into_py(self, py: Python<'_>) -> PyErr {
        match self {
            CErr::Gone(m) => raise(py, Kind::ServerGone, m),
            CErr::Timeout(m) => raise(py, Kind::ShmTimeout, m),
            CErr::Mismatch(m) => raise(py, Kind::ProtocolMismatch, m),
            CErr::Busy(m) => raise(py, Kind::ShardBusy, m),
            CErr::Shm(m) => raise(py, Kind::Shm, m),
            CErr::Py(e) => e,
            CErr::Remote(code, m) => match code {
                status::CONFIG => raise(py, Kind::Config, m),
                status::ACTION => raise(py, Kind::Action, m),
                status::NEEDS_RESET => raise(py, Kind::ResetNeeded, m),
                status::TRIM => raise(py, Kind::Trim, m),
                status::VERSION => raise(py, Kind::ProtocolMismatch, m),
                status::BUSY => raise(py, Kind::ShardBusy, m),
                _ => raise(py, Kind::Shm, format!("server error {}: {m}", status::name(code))),
            },
        }
    }
}

fn dbg<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// How the client waits for replies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wait {
    Hybrid,
    Event,
    Poll,
}

/// One attached shard.
struct ShardConn {
    index: u32,
    env_offset: usize,
    n: usize,
    obs_svc: publish_subscribe::PortFactory<Svc, [u8], ObsHeader>,
    ctl: Client<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    act: Publisher<Svc, [f32], ActHeader>,
    obs: Subscriber<Svc, [u8], ObsHeader>,
    notifier: Notifier<Svc>,
    listener: Listener<Svc>,
    seq: u64,
    instance: u64,
    info: serde_json::Value,
    compute_ns: u64,
}

/// Owns one received observation chunk; zero-copy numpy views use it as their `base`.
#[pyclass(module = "aifm._core", name = "ShmChunk", frozen)]
pub struct ShmChunk {
    // Sample is Send but not Sync; the Mutex makes the holder Sync for pyo3.
    _sample: Mutex<Option<ObsSample>>,
}

struct Conn {
    node: Node<Svc>,
    shards: Vec<ShardConn>,
}

/// Settings of the waiting strategy.
#[derive(Debug, Clone, Copy)]
struct Waiting {
    mode: Wait,
    spin_max: Duration,
    liveness: Duration,
    step_timeout: Duration,
    request_timeout: Duration,
}

fn attr_str(set: &AttributeSet, key: &str) -> Option<String> {
    let k = AttributeKey::new(key.as_bytes()).ok()?;
    set.key_value(&k, 0).map(|v| v.to_string())
}

fn svc_name(run: &str, shard: u32, kind: &str) -> Result<ServiceName, CErr> {
    let s = aifm_shm::protocol::service_name(run, shard, kind);
    ServiceName::new(&s).map_err(|e| CErr::Shm(format!("service name {s:?}: {e:?}")))
}

fn verifier() -> Result<AttributeVerifier, CErr> {
    let mut v = AttributeVerifier::new();
    for (k, val) in
        [(attr::PROTOCOL, PROTOCOL_VERSION.to_string()), (attr::LAYOUT, LAYOUT_TAG.into())]
    {
        let key = AttributeKey::new(k.as_bytes()).map_err(|e| CErr::Shm(dbg(e)))?;
        let value = AttributeValue::new(val.as_bytes()).map_err(|e| CErr::Shm(dbg(e)))?;
        v = v.require(&key, &value).map_err(|e| CErr::Shm(dbg(e)))?;
    }
    Ok(v)
}

/// A shard found by discovery.
#[derive(Debug, Clone)]
struct Found {
    index: u32,
    num_shards: u32,
}

/// Services of `run` in the domain: our shards, and the versions of foreign ones.
fn discover(cfg: &Config, run: &str) -> Result<(Vec<Found>, Vec<String>), CErr> {
    let mut found = Vec::new();
    let mut foreign = Vec::new();
    <Svc as iceoryx2::service::Service>::list(cfg, |d| {
        let name = d.static_details.name().to_string();
        let parts: Vec<&str> = name.split('/').collect();
        if parts.len() == 5 && parts[0] == "aifm" && parts[2] == run && parts[4] == "ctl" {
            if parts[1] != format!("v{PROTOCOL_VERSION}") {
                foreign.push(parts[1].to_string());
            } else if let Some(idx) = parts[3].strip_prefix('s').and_then(|x| x.parse().ok()) {
                let a = d.static_details.attributes();
                let layout = attr_str(a, attr::LAYOUT).unwrap_or_default();
                if layout != LAYOUT_TAG {
                    foreign.push(format!("v{PROTOCOL_VERSION} with layout {layout:?}"));
                } else {
                    let num_shards =
                        attr_str(a, attr::NUM_SHARDS).and_then(|x| x.parse().ok()).unwrap_or(0);
                    found.push(Found { index: idx, num_shards });
                }
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| CErr::Shm(format!("cannot list the services: {e:?}")))?;
    found.sort_by_key(|f| f.index);
    found.dedup_by_key(|f| f.index);
    Ok((found, foreign))
}

/// Service `name` exists with another message layout or other protocol attributes (`e`).
fn layout_mismatch(name: &str, e: impl std::fmt::Debug) -> CErr {
    CErr::Mismatch(format!(
        "service {name} exists but its message layout or protocol attributes differ ({e:?}): \
         the server was built for another protocol/layout than this client \
         (v{PROTOCOL_VERSION}, {LAYOUT_TAG}); rebuild or restart it"
    ))
}

fn open_err_rr(run: &str, shard: u32, e: RequestResponseOpenError) -> CErr {
    let name = aifm_shm::protocol::service_name(run, shard, "ctl");
    match e {
        RequestResponseOpenError::DoesNotExist => {
            CErr::Gone(format!("no server: service {name} does not exist"))
        }
        e @ (RequestResponseOpenError::IncompatibleRequestOrResponseType
        | RequestResponseOpenError::IncompatibleAttributes) => layout_mismatch(&name, e),
        e => CErr::Shm(format!("cannot open {name}: {e:?}")),
    }
}

fn open_err_ps(run: &str, shard: u32, kind: &str, e: PublishSubscribeOpenError) -> CErr {
    let name = aifm_shm::protocol::service_name(run, shard, kind);
    match e {
        PublishSubscribeOpenError::DoesNotExist => {
            CErr::Gone(format!("no server: service {name} does not exist"))
        }
        e @ (PublishSubscribeOpenError::IncompatibleTypes
        | PublishSubscribeOpenError::IncompatibleAttributes) => layout_mismatch(&name, e),
        e => CErr::Shm(format!("cannot open {name}: {e:?}")),
    }
}

fn busy(run: &str, shard: u32) -> CErr {
    CErr::Busy(format!(
        "shard {shard} of run {run:?} is in use by another learner (one client per shard)"
    ))
}

impl ShardConn {
    fn open(node: &Node<Svc>, run: &str, shard: u32) -> Result<Self, CErr> {
        let v = verifier()?;
        // the control client first: max_clients = 1 makes it the lock of the shard
        let ctl_svc = node
            .service_builder(&svc_name(run, shard, "ctl")?)
            .request_response::<[u8], [u8]>()
            .request_user_header::<CtlHeader>()
            .response_user_header::<CtlHeader>()
            .open_with_attributes(&v)
            .map_err(|e| open_err_rr(run, shard, e))?;
        let ctl = ctl_svc
            .client_builder()
            .initial_max_slice_len(1 << 16)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| match e {
                ClientCreateError::ExceedsMaxSupportedClients => busy(run, shard),
                e => CErr::Shm(format!("shard {shard}: control client: {e:?}")),
            })?;
        let act_svc = node
            .service_builder(&svc_name(run, shard, "act")?)
            .publish_subscribe::<[f32]>()
            .user_header::<ActHeader>()
            .open_with_attributes(&v)
            .map_err(|e| open_err_ps(run, shard, "act", e))?;
        let obs_svc = node
            .service_builder(&svc_name(run, shard, "obs")?)
            .publish_subscribe::<[u8]>()
            .user_header::<ObsHeader>()
            .open_with_attributes(&v)
            .map_err(|e| open_err_ps(run, shard, "obs", e))?;
        let a = act_svc.attributes();
        let n: usize = attr_str(a, attr::NUM_ENVS).and_then(|x| x.parse().ok()).unwrap_or(0);
        let env_offset: usize =
            attr_str(a, attr::ENV_OFFSET).and_then(|x| x.parse().ok()).unwrap_or(0);
        if n == 0 {
            return Err(CErr::Mismatch(format!("shard {shard}: service attributes lack num_envs")));
        }
        let act = act_svc
            .publisher_builder()
            .initial_max_slice_len(n * ACT_DIM)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => busy(run, shard),
                e => CErr::Shm(format!("shard {shard}: action publisher: {e:?}")),
            })?;
        let obs = obs_svc.subscriber_builder().create().map_err(|e| match e {
            SubscriberCreateError::ExceedsMaxSupportedSubscribers => busy(run, shard),
            e => CErr::Shm(format!("shard {shard}: observation subscriber: {e:?}")),
        })?;
        let act_ev = node
            .service_builder(&svc_name(run, shard, "act")?)
            .event()
            .open_with_attributes(&v)
            .map_err(|e| CErr::Shm(format!("shard {shard}: act event: {e:?}")))?;
        let obs_ev = node
            .service_builder(&svc_name(run, shard, "obs")?)
            .event()
            .open_with_attributes(&v)
            .map_err(|e| CErr::Shm(format!("shard {shard}: obs event: {e:?}")))?;
        let notifier = act_ev
            .notifier_builder()
            .create()
            .map_err(|e| CErr::Shm(format!("shard {shard}: notifier: {e:?}")))?;
        let listener = obs_ev
            .listener_builder()
            .create()
            .map_err(|e| CErr::Shm(format!("shard {shard}: listener: {e:?}")))?;
        Ok(Self {
            index: shard,
            env_offset,
            n,
            obs_svc,
            ctl,
            act,
            obs,
            notifier,
            listener,
            seq: 0,
            instance: 0,
            info: serde_json::Value::Null,
            compute_ns: 0,
        })
    }

    fn server_alive(&self, node: &Node<Svc>) -> bool {
        node.try_cleanup_dead_nodes();
        self.obs_svc.dynamic_config().number_of_publishers() > 0
    }

    fn send_request(&self, op_code: u32, request_id: u64, body: &[u8]) -> Result<CtlPending, CErr> {
        let mut req = self
            .ctl
            .loan_slice_uninit(body.len())
            .map_err(|e| CErr::Shm(format!("shard {}: loan request: {e:?}", self.index)))?;
        *req.user_header_mut() =
            CtlHeader { request_id, instance: 0, op: op_code, status: 0, shard: 0, reserved: 0 };
        let pending = req
            .write_from_slice(body)
            .send()
            .map_err(|e| CErr::Shm(format!("shard {}: send request: {e:?}", self.index)))?;
        let _ = self.notifier.notify();
        Ok(pending)
    }
}

/// Wait helper: spin, then block on `listener` in slices, checking liveness and signals.
fn wait_for<T>(
    node: &Node<Svc>,
    shard: &ShardConn,
    w: &Waiting,
    spin: Duration,
    limit: Duration,
    what: &str,
    mut poll: impl FnMut() -> Result<Option<T>, CErr>,
) -> Result<T, CErr> {
    let t0 = Instant::now();
    if let Some(x) = poll()? {
        return Ok(x);
    }
    let spin = if w.mode == Wait::Poll { limit } else { spin };
    let mut k = 0u32;
    while t0.elapsed() < spin {
        if let Some(x) = poll()? {
            return Ok(x);
        }
        // give the core away now and then: on a busy machine the server may need it
        k = k.wrapping_add(1);
        if k.is_multiple_of(16) {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
        if w.mode == Wait::Poll && t0.elapsed() >= w.liveness {
            break;
        }
    }
    let slice = (w.liveness / 4).clamp(Duration::from_millis(1), Duration::from_millis(50));
    let mut last_check = Instant::now();
    let mut last_signal = Instant::now();
    loop {
        // drain stale wake-ups, then look again before sleeping (no lost wake-up)
        let _ = shard.listener.try_wait(|_| {});
        if let Some(x) = poll()? {
            return Ok(x);
        }
        let _ = shard.listener.timed_wait(|_| {}, slice);
        if let Some(x) = poll()? {
            return Ok(x);
        }
        if last_check.elapsed() >= w.liveness / 4 {
            last_check = Instant::now();
            if !shard.server_alive(node) {
                return Err(CErr::Gone(format!(
                    "the server of shard {} is gone (no reply to {what}; the process died or \
                     closed its ports); call reset() to reconnect to a restarted server",
                    shard.index
                )));
            }
        }
        if last_signal.elapsed() >= Duration::from_millis(100) {
            last_signal = Instant::now();
            Python::attach(|py| py.check_signals()).map_err(CErr::Py)?;
        }
        if t0.elapsed() >= limit {
            return Err(CErr::Timeout(format!(
                "no reply from shard {} to {what} within {:.1} s although its server is alive",
                shard.index,
                limit.as_secs_f64()
            )));
        }
    }
}

impl Conn {
    fn connect(
        cfg: &Config,
        run: &str,
        shards: Option<&[u32]>,
        connect_timeout: Duration,
    ) -> Result<Self, CErr> {
        let node = NodeBuilder::new()
            .name(&NodeName::new("aifm-client").map_err(|e| CErr::Shm(dbg(e)))?)
            .config(cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| CErr::Shm(format!("cannot create the iceoryx2 node: {e:?}")))?;
        Domain::from_env().restrict_files();
        let t0 = Instant::now();
        let wanted: Vec<u32> = loop {
            let (found, foreign) = discover(cfg, run)?;
            let all: Option<Vec<u32>> = match shards {
                Some(s) => {
                    let have: Vec<u32> = found.iter().map(|f| f.index).collect();
                    s.iter().all(|x| have.contains(x)).then(|| s.to_vec())
                }
                None => found.first().and_then(|f| {
                    let k = f.num_shards;
                    (k > 0 && (0..k).all(|i| found.iter().any(|f| f.index == i)))
                        .then(|| (0..k).collect())
                }),
            };
            if let Some(w) = all {
                break w;
            }
            if found.is_empty() && !foreign.is_empty() {
                return Err(CErr::Mismatch(format!(
                    "run {run:?} is served with protocol {} but this client speaks \
                     v{PROTOCOL_VERSION} (layout {LAYOUT_TAG}): use matching builds",
                    foreign.join(", ")
                )));
            }
            if t0.elapsed() >= connect_timeout {
                return Err(CErr::Gone(if found.is_empty() {
                    format!("no server for run {run:?} (no aifm/v{PROTOCOL_VERSION}/{run}/... services)")
                } else {
                    format!(
                        "run {run:?}: only shards {:?} are served (wanted {})",
                        found.iter().map(|f| f.index).collect::<Vec<_>>(),
                        shards.map(|s| format!("{s:?}")).unwrap_or_else(|| "all".into())
                    )
                }));
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut conns = Vec::with_capacity(wanted.len());
        for s in &wanted {
            conns.push(ShardConn::open(&node, run, *s)?);
        }
        conns.sort_by_key(|c| c.env_offset);
        Ok(Self { node, shards: conns })
    }

    /// Send a request to every shard (bodies per shard), wait for all replies.
    fn request_all(
        &self,
        w: &Waiting,
        op_code: u32,
        bodies: &[Vec<u8>],
        request_id: u64,
    ) -> Result<Vec<(CtlHeader, Vec<u8>)>, CErr> {
        let mut pendings = Vec::with_capacity(self.shards.len());
        for (s, b) in self.shards.iter().zip(bodies) {
            pendings.push(s.send_request(op_code, request_id, b)?);
        }
        let mut out = Vec::with_capacity(pendings.len());
        for (s, p) in self.shards.iter().zip(&pendings) {
            let r = wait_for(
                &self.node,
                s,
                w,
                w.spin_max,
                w.request_timeout,
                "a control request",
                || match p.receive() {
                    Ok(Some(r)) => Ok(Some((*r.user_header(), r.payload().to_vec()))),
                    Ok(None) => Ok(None),
                    Err(e) => Err(CErr::Shm(format!("shard {}: receive response: {e:?}", s.index))),
                },
            )?;
            if r.0.request_id != request_id || r.0.op != op_code {
                return Err(CErr::Shm(format!(
                    "shard {}: response to request {} op {} instead of {request_id} op {op_code}",
                    s.index, r.0.request_id, r.0.op
                )));
            }
            out.push(r);
        }
        Ok(out)
    }
}

fn remote(h: &CtlHeader, body: &[u8]) -> Result<(), CErr> {
    if h.status == status::OK {
        Ok(())
    } else {
        Err(CErr::Remote(h.status, String::from_utf8_lossy(body).into_owned()))
    }
}

/// Client of the shards of one run (see `aifm.shm.ShmVectorEnv`).
#[pyclass(module = "aifm._core", name = "ShmClient")]
pub struct ShmClient {
    conn: Option<Conn>,
    cfg: Config,
    run: String,
    wanted: Option<Vec<u32>>,
    waiting: Waiting,
    connect_timeout: Duration,
    copy_obs: bool,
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

impl ShmClient {
    fn conn(&self) -> Result<&Conn, CErr> {
        if let Some(why) = &self.broken {
            return Err(CErr::Shm(format!(
                "the connection broke ({why}); call reset() to reconnect"
            )));
        }
        self.conn.as_ref().ok_or_else(|| CErr::Shm("the client is closed or not connected".into()))
    }

    fn next_id(&mut self) -> u64 {
        self.request_id += 1;
        self.request_id
    }

    fn mark(&mut self, e: &CErr) {
        if matches!(e, CErr::Gone(_) | CErr::Timeout(_) | CErr::Shm(_) | CErr::Py(_)) {
            self.broken = Some(match e {
                CErr::Gone(m) | CErr::Timeout(m) | CErr::Shm(m) => m.clone(),
                _ => "interrupted while waiting".into(),
            });
        }
    }

    fn absorb_infos(&mut self, infos: Vec<serde_json::Value>) -> Result<(), CErr> {
        let conn = self.conn.as_mut().ok_or_else(|| CErr::Shm("closed".into()))?;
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
                return Err(CErr::Shm(format!(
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
                return Err(CErr::Shm(format!(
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
            return Err(CErr::Mismatch(format!(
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

    fn attach(&mut self) -> Result<(), CErr> {
        let r = self.attach_inner();
        if let Err(e) = &r {
            self.broken = Some(format!("attach failed: {}", e.message()));
        }
        r
    }

    fn attach_inner(&mut self) -> Result<(), CErr> {
        let conn =
            Conn::connect(&self.cfg, &self.run, self.wanted.as_deref(), self.connect_timeout)?;
        self.conn = Some(conn);
        self.broken = None;
        let body = serde_json::json!({"protocol": PROTOCOL_VERSION, "layout": LAYOUT_TAG})
            .to_string()
            .into_bytes();
        let id = self.next_id();
        let conn = self.conn.as_ref().ok_or_else(|| CErr::Shm("closed".into()))?;
        let bodies = vec![body; conn.shards.len()];
        let replies = conn.request_all(&self.waiting, op::ATTACH, &bodies, id)?;
        let mut infos = Vec::new();
        for (h, b) in &replies {
            remote(h, b)?;
            infos.push(
                serde_json::from_slice(b)
                    .map_err(|e| CErr::Shm(format!("ATTACH reply is not JSON: {e}")))?,
            );
        }
        self.absorb_infos(infos)?;
        for s in &mut self.conn.as_mut().ok_or_else(|| CErr::Shm("closed".into()))?.shards {
            s.seq = 0;
        }
        Ok(())
    }

    fn spin_window(&self) -> Duration {
        match self.waiting.mode {
            Wait::Event => Duration::ZERO,
            Wait::Poll => self.waiting.step_timeout,
            Wait::Hybrid => {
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
    fn roundtrip(&mut self, py: Python<'_>, actions: &[f32]) -> Result<Vec<ObsSample>, CErr> {
        let spin = self.spin_window();
        let w = self.waiting;
        let conn = self.conn.as_mut().ok_or_else(|| CErr::Shm("closed".into()))?;
        let base = conn.shards[0].env_offset;
        for s in conn.shards.iter_mut() {
            s.seq += 1;
            let rows = &actions[(s.env_offset - base) * ACT_DIM..][..s.n * ACT_DIM];
            let mut smp = s
                .act
                .loan_slice_uninit(s.n * ACT_DIM)
                .map_err(|e| CErr::Shm(format!("shard {}: loan actions: {e:?}", s.index)))?;
            *smp.user_header_mut() = ActHeader {
                seq: s.seq,
                n_envs: s.n as u32,
                act_dim: ACT_DIM as u32,
                flags: 0,
                reserved: 0,
            };
            smp.write_from_slice(rows)
                .send()
                .map_err(|e| CErr::Shm(format!("shard {}: send actions: {e:?}", s.index)))?;
            let _ = s.notifier.notify();
        }
        let conn = &*conn;
        let t0 = Instant::now();
        let r = py.detach(|| {
            let mut out = Vec::with_capacity(conn.shards.len());
            for s in &conn.shards {
                let smp = wait_for(&conn.node, s, &w, spin, w.step_timeout, "a step", || loop {
                    match s.obs.receive() {
                        Ok(Some(x)) => {
                            let h = x.user_header();
                            if h.seq == s.seq {
                                return Ok(Some(x));
                            }
                            // a stale reply (e.g. to a step that timed out): skip it
                            if h.seq > s.seq {
                                return Err(CErr::Shm(format!(
                                    "shard {}: reply seq {} ahead of {}",
                                    s.index, h.seq, s.seq
                                )));
                            }
                        }
                        Ok(None) => return Ok(None),
                        Err(e) => {
                            return Err(CErr::Shm(format!(
                                "shard {}: receive failed ({e:?}); more observation arrays of \
                                 earlier steps are alive than the server allows borrowed \
                                 (keep copies: copy=True or np.array(obs))",
                                s.index
                            )))
                        }
                    }
                })?;
                out.push(smp);
            }
            Ok(out)
        });
        let waited = t0.elapsed().as_secs_f64();
        self.ema_wait =
            if self.ema_wait == 0.0 { waited } else { 0.8 * self.ema_wait + 0.2 * waited };
        r
    }

    fn step_impl<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[f32],
    ) -> Result<Bound<'py, PyDict>, CErr> {
        self.conn()?;
        let n_total = self.num_envs;
        if self.mode == "disabled" {
            if self.never_reset {
                return Err(CErr::Remote(
                    status::NEEDS_RESET,
                    "reset() the batch before stepping it".into(),
                ));
            }
            if let Some(i) = self.pending_reset.iter().position(|&p| p) {
                return Err(CErr::Remote(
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
        let samples = match self.roundtrip(py, actions) {
            Ok(s) => s,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let conn = self.conn.as_mut().ok_or_else(|| CErr::Shm("closed".into()))?;
        // errors replied by the server (the envs of that shard did not move)
        for (s, smp) in conn.shards.iter_mut().zip(&samples) {
            let h = smp.user_header();
            s.compute_ns = h.compute_ns;
            if h.instance != s.instance && s.instance != 0 {
                let e = CErr::Gone(format!(
                    "the server of shard {} restarted (instance changed); call reset()",
                    s.index
                ));
                self.broken = Some("server restarted".into());
                return Err(e);
            }
            if h.status != status::OK {
                return Err(CErr::Remote(
                    h.status,
                    String::from_utf8_lossy(smp.payload()).into_owned(),
                ));
            }
        }
        let h0 = *samples[0].user_header();
        let d = h0.obs_dim as usize;
        let (nt, nm) = (h0.n_terms as usize, h0.n_metrics as usize);
        let mut any_done = false;
        for (s, smp) in conn.shards.iter().zip(&samples) {
            let h = smp.user_header();
            let l = ObsLayout::new(s.n, h.obs_dim as usize);
            if h.n_envs as usize != s.n || h.obs_dim as usize != d || smp.payload().len() != l.total
            {
                return Err(CErr::Shm(format!(
                    "shard {}: reply of {} bytes for {} envs × {} obs does not match the layout",
                    s.index,
                    smp.payload().len(),
                    h.n_envs,
                    h.obs_dim
                )));
            }
            any_done |= h.flags & obs_flags::ANY_DONE != 0;
        }
        // the targets of the envs reset in this step: only when some shard reset an env
        if samples.iter().any(|smp| smp.user_header().flags & obs_flags::TARGETS != 0) {
            let nt = self.target_names.len();
            let mut rows = self.targets.chunks_exact_mut(nt.max(1));
            for (s, smp) in conn.shards.iter().zip(&samples) {
                let l = ObsLayout::new(s.n, d);
                let b = &smp.payload()[l.targets..l.targets + s.n * TARGETS_STRIDE * 8];
                let x = bytemuck::try_cast_slice::<u8, f64>(b)
                    .map_err(|e| CErr::Shm(format!("misaligned payload: {e:?}")))?;
                let valid = smp.user_header().flags & obs_flags::TARGETS != 0;
                for (src, dst) in x.chunks_exact(TARGETS_STRIDE).zip(rows.by_ref()) {
                    if valid {
                        dst.copy_from_slice(&src[..nt]);
                    } else {
                        dst.fill(0.0);
                    }
                }
            }
        }
        let n = n_total;
        // copy everything but the observations out of the chunks (gathered over shards)
        let f32s =
            |samples: &[ObsSample], off: fn(&ObsLayout) -> usize| -> Result<Vec<f32>, CErr> {
                let mut v = Vec::with_capacity(n * d);
                for (s, smp) in conn.shards.iter().zip(samples) {
                    let l = ObsLayout::new(s.n, d);
                    let b = &smp.payload()[off(&l)..off(&l) + s.n * d * 4];
                    v.extend_from_slice(
                        bytemuck::try_cast_slice::<u8, f32>(b)
                            .map_err(|e| CErr::Shm(format!("misaligned payload: {e:?}")))?,
                    );
                }
                Ok(v)
            };
        let f64rows =
            |off: fn(&ObsLayout) -> usize, stride: usize, width: usize| -> Result<Vec<f64>, CErr> {
                let mut v = Vec::with_capacity(n * width);
                for (s, smp) in conn.shards.iter().zip(&samples) {
                    let l = ObsLayout::new(s.n, d);
                    let b = &smp.payload()[off(&l)..off(&l) + s.n * stride * 8];
                    let x = bytemuck::try_cast_slice::<u8, f64>(b)
                        .map_err(|e| CErr::Shm(format!("misaligned payload: {e:?}")))?;
                    for row in x.chunks_exact(stride) {
                        v.extend_from_slice(&row[..width]);
                    }
                }
                Ok(v)
            };
        let bools = |k: usize| -> Vec<bool> {
            let mut v = Vec::with_capacity(n);
            for (s, smp) in conn.shards.iter().zip(&samples) {
                let l = ObsLayout::new(s.n, d);
                let off = l.flag_offsets()[k];
                v.extend(smp.payload()[off..off + s.n].iter().map(|&b| b != 0));
            }
            v
        };
        let rewards = f64rows(|l| l.rewards, 1, 1)?;
        let flags: Vec<Vec<bool>> = (0..FLAG_NAMES.len()).map(bools).collect();
        let terms = f64rows(|l| l.terms, TERMS_STRIDE, nt)?;
        let finals = if any_done {
            Some((f32s(&samples, |l| l.final_obs)?, f64rows(|l| l.metrics, METRICS_STRIDE, nm)?))
        } else {
            None
        };
        let pyerr = CErr::Py;
        // observations: a zero-copy view of the chunk when there is one shard
        let obs = if samples.len() == 1 && !self.copy_obs {
            let smp = samples.into_iter().next().ok_or_else(|| CErr::Shm("no reply".into()))?;
            zero_copy_obs(py, n, d, smp).map_err(pyerr)?
        } else {
            let v = f32s(&samples, |l| l.obs)?;
            drop(samples);
            PyArray1::from_vec(py, v).reshape([n, d]).map_err(pyerr)?.into_any()
        };
        let dict = PyDict::new(py);
        dict.set_item("obs", obs).map_err(pyerr)?;
        dict.set_item("rewards", PyArray1::from_vec(py, rewards)).map_err(pyerr)?;
        if self.mode == "disabled" {
            for (p, &dn) in self.pending_reset.iter_mut().zip(&flags[3]) {
                *p |= dn;
            }
        }
        for (name, v) in FLAG_NAMES.iter().zip(flags) {
            dict.set_item(*name, PyArray1::from_vec(py, v)).map_err(pyerr)?;
        }
        let terms = PyArray1::from_vec(py, terms).reshape([n, nt]).map_err(pyerr)?;
        dict.set_item("terms", terms).map_err(pyerr)?;
        if let Some((fo, m)) = finals {
            let fo = PyArray1::from_vec(py, fo).reshape([n, d]).map_err(pyerr)?;
            dict.set_item("final_obs", fo).map_err(pyerr)?;
            let m = PyArray1::from_vec(py, m).reshape([n, nm]).map_err(pyerr)?;
            dict.set_item("metrics", m).map_err(pyerr)?;
        }
        Ok(dict)
    }

    fn reset_impl<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<Vec<bool>>,
        options: Option<Vec<(Option<f64>, Option<f64>)>>,
    ) -> Result<Bound<'py, PyAny>, CErr> {
        if self.broken.is_some() || self.conn.is_none() {
            self.conn = None;
            self.attach()?;
        }
        let n = self.num_envs;
        if seeds.len() != n {
            return Err(CErr::Remote(
                status::ACTION,
                format!("seeds has {} entries, expected {n}", seeds.len()),
            ));
        }
        if let Some(m) = &mask {
            if m.len() != n {
                return Err(CErr::Remote(
                    status::ACTION,
                    format!("mask has {} entries, expected {n}", m.len()),
                ));
            }
            if self.never_reset {
                return Err(CErr::Remote(
                    status::NEEDS_RESET,
                    "the first reset() of a batch must reset every env".into(),
                ));
            }
        }
        if let Some(o) = &options {
            if o.len() != n {
                return Err(CErr::Remote(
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
                let m = mask.as_ref().map(|m| &m[a..a + s.n]);
                let mut body = serde_json::json!({"seeds": &seeds[a..a + s.n], "mask": m});
                if let Some(o) = &options {
                    let rows: Vec<serde_json::Value> = o[a..a + s.n]
                        .iter()
                        .map(
                            |(t, i)| serde_json::json!({"target_heading": t, "initial_heading": i}),
                        )
                        .collect();
                    body["options"] = serde_json::Value::Array(rows);
                }
                body.to_string().into_bytes()
            })
            .collect();
        let w = self.waiting;
        let r = py.detach(|| conn.request_all(&w, op::RESET, &bodies, id));
        let replies = match r {
            Ok(r) => r,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let d = self.obs_dim;
        let nt = self.target_names.len();
        let mut obs = Vec::with_capacity(n * d);
        let mut targets = Vec::with_capacity(n * nt);
        for ((h, b), s) in replies.iter().zip(&conn.shards) {
            remote(h, b)?;
            let l = ResetLayout::new(s.n, d);
            if b.len() != l.total {
                return Err(CErr::Shm(format!(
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
        match &mask {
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
        let arr = PyArray1::from_vec(py, obs).reshape([n, d]).map_err(CErr::Py)?;
        Ok(arr.into_any())
    }

    fn control_all(
        &mut self,
        py: Python<'_>,
        op_code: u32,
        bodies: Vec<Vec<u8>>,
    ) -> Result<Vec<String>, CErr> {
        let id = self.next_id();
        let w = self.waiting;
        let conn = self.conn()?;
        let r = py.detach(|| conn.request_all(&w, op_code, &bodies, id));
        let replies = match r {
            Ok(r) => r,
            Err(e) => {
                self.mark(&e);
                return Err(e);
            }
        };
        let mut out = Vec::new();
        for (h, b) in &replies {
            remote(h, b)?;
            out.push(String::from_utf8_lossy(b).into_owned());
        }
        Ok(out)
    }
}

#[allow(unsafe_code)]
fn zero_copy_obs<'py>(
    py: Python<'py>,
    n: usize,
    d: usize,
    sample: ObsSample,
) -> PyResult<Bound<'py, PyAny>> {
    // the caller checked that the payload has ObsLayout::new(n, d).total bytes; the
    // observation section comes first
    let ptr = {
        let floats: &[f32] = bytemuck::try_cast_slice(&sample.payload()[..n * d * 4])
            .map_err(|e| raise(py, Kind::Shm, format!("misaligned observations: {e:?}")))?;
        floats.as_ptr()
    };
    let owner = Bound::new(py, ShmChunk { _sample: Mutex::new(Some(sample)) })?.into_any();
    // SAFETY: `ptr` points at n·d initialised, 4-aligned f32 inside the shared-memory chunk of
    // the sample now owned by `owner`. Holding the sample keeps the chunk out of the server's
    // pool (nobody writes it) and keeps the data segment mapped (the sample holds the
    // subscriber's shared state). numpy keeps `owner` alive as the array's base for as long as
    // the array or any view of it exists, and the array is made read-only below.
    let arr = unsafe {
        let view = ArrayView2::from_shape_ptr((n, d), ptr);
        PyArray2::borrow_from_array(&view, owner)
    };
    arr.getattr("flags")?.setattr("writeable", false)?;
    Ok(arr.into_any())
}

#[pymethods]
impl ShmClient {
    /// `ShmClient(run_id, shards=None, wait="hybrid", spin_us=200, timeout=1.0,
    /// step_timeout=60.0, connect_timeout=5.0, copy_obs=False)`: attach to the shards of a
    /// running server (all of them, or the given indices).
    #[new]
    #[pyo3(signature = (run_id, shards=None, wait="hybrid", spin_us=200.0, timeout=1.0, step_timeout=60.0, connect_timeout=5.0, copy_obs=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        run_id: &str,
        shards: Option<Vec<u32>>,
        wait: &str,
        spin_us: f64,
        timeout: f64,
        step_timeout: f64,
        connect_timeout: f64,
        copy_obs: bool,
    ) -> PyResult<Self> {
        set_log_level_from_env_or(LogLevel::Fatal);
        if !aifm_shm::protocol::valid_run_id(run_id) {
            return Err(raise(
                py,
                Kind::Config,
                format!("run id {run_id:?} must be 1-64 of [A-Za-z0-9_-]"),
            ));
        }
        let mode = match wait {
            "hybrid" => Wait::Hybrid,
            "event" => Wait::Event,
            "poll" => Wait::Poll,
            _ => {
                return Err(raise(
                    py,
                    Kind::Config,
                    format!("wait={wait:?}: expected \"hybrid\", \"event\" or \"poll\""),
                ))
            }
        };
        let secs = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 && v < 1e7 {
                Ok(Duration::from_secs_f64(v))
            } else {
                Err(raise(
                    py,
                    Kind::Config,
                    format!("{name} = {v} must be a positive number of seconds"),
                ))
            }
        };
        if !(spin_us.is_finite() && (0.0..=1e6).contains(&spin_us)) {
            return Err(raise(
                py,
                Kind::Config,
                format!("spin_us = {spin_us} must be in [0, 1e6]"),
            ));
        }
        let liveness = secs("timeout", timeout)?;
        let step_timeout = secs("step_timeout", step_timeout)?;
        let waiting = Waiting {
            mode,
            spin_max: Duration::from_secs_f64(spin_us * 1e-6),
            liveness,
            step_timeout,
            request_timeout: step_timeout.max(Duration::from_secs(300)),
        };
        let cfg = Domain::from_env().config().map_err(|e| raise(py, Kind::Shm, e))?;
        let mut c = Self {
            conn: None,
            cfg,
            run: run_id.to_string(),
            wanted: shards,
            waiting,
            connect_timeout: secs("connect_timeout", connect_timeout)?,
            copy_obs,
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
        py.detach(|| c.attach()).map_err(|e| e.into_py(py))?;
        Ok(c)
    }

    /// Build (or keep) the envs of every shard: `spec_json` is a JSON object with optional
    /// `task`, `config` (shared overrides), `configs` (a list of per-env overrides for all
    /// envs), `autoreset_mode` and `num_threads` (per shard). Returns each shard's info JSON.
    fn make(&mut self, py: Python<'_>, spec_json: &str) -> PyResult<Vec<String>> {
        let spec: serde_json::Value = serde_json::from_str(spec_json)
            .map_err(|e| raise(py, Kind::Config, format!("invalid JSON: {e}")))?;
        let conn = self.conn().map_err(|e| e.into_py(py))?;
        let base = conn.shards[0].env_offset;
        let mut bodies = Vec::new();
        for s in &conn.shards {
            let mut one = spec.clone();
            if let Some(list) = spec.get("configs").and_then(|c| c.as_array()) {
                if list.len() != self.num_envs {
                    return Err(raise(
                        py,
                        Kind::Config,
                        format!("configs has {} entries, expected {}", list.len(), self.num_envs),
                    ));
                }
                let a = s.env_offset - base;
                one["configs"] = serde_json::Value::Array(list[a..a + s.n].to_vec());
            }
            bodies.push(one.to_string().into_bytes());
        }
        let out = self.control_all(py, op::MAKE, bodies).map_err(|e| e.into_py(py))?;
        let infos: Vec<serde_json::Value> = out
            .iter()
            .map(|s| serde_json::from_str(s).unwrap_or(serde_json::Value::Null))
            .collect();
        self.absorb_infos(infos).map_err(|e| e.into_py(py))?;
        Ok(out)
    }

    /// Info JSON of every shard (spaces, names, configuration, layout).
    fn spaces(&mut self, py: Python<'_>) -> PyResult<Vec<String>> {
        let n = self.conn().map_err(|e| e.into_py(py))?.shards.len();
        let out =
            self.control_all(py, op::SPACES, vec![Vec::new(); n]).map_err(|e| e.into_py(py))?;
        Ok(out)
    }

    /// Reset the envs selected by `mask` (all if None): `seeds` has one entry (int or None)
    /// per env. Returns a copy of all observation rows, shape (N, obs_dim). Reconnects first
    /// if an earlier error broke the connection (e.g. after a server restart).
    #[pyo3(signature = (seeds, mask=None, options=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        options: Option<Vec<(Option<f64>, Option<f64>)>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = crate::parse_mask(py, mask)?;
        self.reset_impl(py, seeds, m, options).map_err(|e| e.into_py(py))
    }

    /// Step with actions of shape (N, 2), float32: the same dict as `BatchEnv.step`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.num_envs;
        let shape = actions.shape().to_vec();
        if shape != [n, ACT_DIM] {
            return Err(raise(
                py,
                Kind::Action,
                format!("actions have shape {shape:?}, expected ({n}, 2)"),
            ));
        }
        let a = actions.as_slice().map_err(|e| raise(py, Kind::Action, format!("actions: {e}")))?;
        self.step_impl(py, a).map_err(|e| e.into_py(py))
    }

    /// The task targets of the envs reset by the last `reset` or by the last `step` that reset
    /// some env (zero for the other envs): a dict of float64 arrays of shape (N,) keyed like
    /// `BatchEnv.targets()` (`target_heading_rad`, ...).
    fn targets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, nt) = (self.num_envs, self.target_names.len());
        let d = PyDict::new(py);
        if self.targets.len() != n * nt {
            return Ok(d);
        }
        for (k, name) in self.target_names.iter().enumerate() {
            let col: Vec<f64> = (0..n).map(|i| self.targets[i * nt + k]).collect();
            d.set_item(name, PyArray1::from_vec(py, col))?;
        }
        Ok(d)
    }

    /// JSON of the true state of env `i` (the keys of `Env.state()`).
    fn state_json(&mut self, py: Python<'_>, i: usize) -> PyResult<String> {
        if i >= self.num_envs {
            return Err(raise(
                py,
                Kind::Config,
                format!("env index {i} out of range 0..{}", self.num_envs),
            ));
        }
        let id = self.next_id();
        let conn = self.conn().map_err(|e| e.into_py(py))?;
        let base = conn.shards[0].env_offset;
        let k = conn.shards.iter().position(|s| i + base < s.env_offset + s.n).unwrap_or(0);
        let s = &conn.shards[k];
        let body = serde_json::json!({"env": i + base - s.env_offset}).to_string().into_bytes();
        let w = self.waiting;
        let node = &conn.node;
        let r = py.detach(|| {
            let pending = s.send_request(op::STATE, id, &body)?;
            wait_for(node, s, &w, w.spin_max, w.request_timeout, "STATE", || {
                match pending.receive() {
                    Ok(Some(r)) => Ok(Some((*r.user_header(), r.payload().to_vec()))),
                    Ok(None) => Ok(None),
                    Err(e) => Err(CErr::Shm(format!("receive response: {e:?}"))),
                }
            })
        });
        let (h, b) = r.map_err(|e| e.into_py(py))?;
        remote(&h, &b).map_err(|e| e.into_py(py))?;
        Ok(String::from_utf8_lossy(&b).into_owned())
    }

    /// End the sessions; with `shutdown` the servers exit (refused by a server that still
    /// serves other learners). Idempotent.
    #[pyo3(signature = (shutdown=false))]
    fn close(&mut self, py: Python<'_>, shutdown: bool) -> PyResult<()> {
        if self.conn.is_some() && self.broken.is_none() {
            let n = self.conn.as_ref().map(|c| c.shards.len()).unwrap_or(0);
            let body = serde_json::json!({"shutdown": shutdown}).to_string().into_bytes();
            let saved = self.waiting;
            self.waiting.request_timeout = Duration::from_secs(2);
            let _ = self.control_all(py, op::CLOSE, vec![body; n]);
            self.waiting = saved;
        }
        self.conn = None;
        Ok(())
    }

    /// Drop the connection and attach again (to a restarted server). The envs must then be
    /// reset.
    fn reconnect(&mut self, py: Python<'_>) -> PyResult<()> {
        self.conn = None;
        py.detach(|| self.attach()).map_err(|e| e.into_py(py))
    }

    /// Run id.
    #[getter]
    fn run_id(&self) -> &str {
        &self.run
    }

    /// Number of envs over all attached shards.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation length (0 if the shards have no envs yet).
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Threads stepping the envs, summed over shards.
    #[getter]
    fn num_threads(&self) -> usize {
        self.conn
            .as_ref()
            .map(|c| {
                c.shards.iter().map(|s| s.info["num_threads"].as_u64().unwrap_or(0) as usize).sum()
            })
            .unwrap_or(0)
    }

    /// Attached shard indices.
    #[getter]
    fn shards(&self) -> Vec<u32> {
        self.conn.as_ref().map(|c| c.shards.iter().map(|s| s.index).collect()).unwrap_or_default()
    }

    /// Info JSON of every attached shard as of the last ATTACH/MAKE.
    #[getter]
    fn shard_info(&self) -> Vec<String> {
        self.conn
            .as_ref()
            .map(|c| c.shards.iter().map(|s| s.info.to_string()).collect())
            .unwrap_or_default()
    }

    /// Server compute time of the last step of each shard [ns].
    #[getter]
    fn last_compute_ns(&self) -> Vec<u64> {
        self.conn
            .as_ref()
            .map(|c| c.shards.iter().map(|s| s.compute_ns).collect())
            .unwrap_or_default()
    }

    /// Whether `step` returns observations as copies (else a view of shared memory when
    /// there is one shard).
    #[getter]
    fn get_copy_obs(&self) -> bool {
        self.copy_obs
    }

    /// Set the copy mode.
    #[setter]
    fn set_copy_obs(&mut self, value: bool) {
        self.copy_obs = value;
    }

    /// The reason the connection is broken (None if healthy).
    #[getter]
    fn broken(&self) -> Option<String> {
        self.broken.clone()
    }
}

/// Run the shard server in this process (the `aifm-server` command line without the program
/// name); returns when it shuts down.
#[pyfunction]
pub fn shm_serve(py: Python<'_>, argv: Vec<String>) -> PyResult<()> {
    use clap::Parser;
    let mut full = vec!["aifm-server".to_string()];
    full.extend(argv);
    let args = aifm_shm::server::ServerArgs::try_parse_from(full)
        .map_err(|e| raise(py, Kind::Config, e.to_string()))?;
    py.detach(|| aifm_shm::server::run(args)).map_err(|e| raise(py, Kind::Shm, e))
}

/// Remove the resources of dead iceoryx2 processes of this user's aifm domain; returns the
/// number of dead nodes cleaned.
#[pyfunction]
pub fn shm_cleanup(py: Python<'_>) -> PyResult<u64> {
    let cfg = Domain::from_env().config().map_err(|e| raise(py, Kind::Shm, e))?;
    let node = NodeBuilder::new()
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| raise(py, Kind::Shm, format!("{e:?}")))?;
    Ok(node.try_cleanup_dead_nodes().cleanups)
}

/// Protocol constants: version, layout tag, header sizes, domain root and prefix.
#[pyfunction]
pub fn shm_protocol(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let dom = Domain::from_env();
    d.set_item("version", PROTOCOL_VERSION)?;
    d.set_item("layout", LAYOUT_TAG)?;
    d.set_item("act_header_size", std::mem::size_of::<ActHeader>())?;
    d.set_item("obs_header_size", std::mem::size_of::<ObsHeader>())?;
    d.set_item("ctl_header_size", std::mem::size_of::<CtlHeader>())?;
    d.set_item("root", dom.root.display().to_string())?;
    d.set_item("prefix", dom.prefix)?;
    Ok(d)
}
