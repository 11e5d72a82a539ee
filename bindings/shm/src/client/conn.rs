//! Connection to the shards of a run: open each shard's services (the control client first:
//! the service admits one client, so it is the lock of the shard), send control requests and
//! wait for their replies. Open failures are sorted into the [`ClientError`] kinds: no such
//! service (the server is gone), another layout or protocol (mismatch), a taken port (busy).

use std::time::{Duration, Instant};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::publish_subscribe;

use super::discover::discover;
use super::wait::{wait_for, Interrupt, Waiting};
use super::ClientError;
use crate::protocol::{
    attr, service_name, status, ActHeader, CtlHeader, Domain, ObsHeader, ACT_DIM, LAYOUT_TAG,
    PROTOCOL_VERSION,
};
use crate::services::{attr_str, protocol_attributes, service, verifier};

/// The iceoryx2 service flavour of the client (ports usable from any thread).
pub(crate) type Svc = ipc_threadsafe::Service;
/// A pending control request.
pub(crate) type CtlPending = PendingResponse<Svc, [u8], CtlHeader, [u8], CtlHeader>;

/// One attached shard.
pub(crate) struct ShardConn {
    pub index: u32,
    pub env_offset: usize,
    pub n: usize,
    pub obs_svc: publish_subscribe::PortFactory<Svc, [u8], ObsHeader>,
    pub ctl: Client<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    pub act: Publisher<Svc, [f32], ActHeader>,
    pub obs: Subscriber<Svc, [u8], ObsHeader>,
    pub notifier: Notifier<Svc>,
    pub listener: Listener<Svc>,
    pub seq: u64,
    pub instance: u64,
    pub info: serde_json::Value,
    pub compute_ns: u64,
}

/// The node and the attached shards (sorted by first env).
pub(crate) struct Conn {
    pub node: Node<Svc>,
    pub shards: Vec<ShardConn>,
}

/// Service `name` exists with another message layout or other protocol attributes (`e`).
fn layout_mismatch(name: &str, e: impl std::fmt::Debug) -> ClientError {
    ClientError::Mismatch(format!(
        "service {name} exists but its message layout or protocol attributes differ ({e:?}): \
         the server was built for another protocol/layout than this client \
         (v{PROTOCOL_VERSION}, {LAYOUT_TAG}); rebuild or restart it"
    ))
}

fn open_err_rr(run: &str, shard: u32, e: RequestResponseOpenError) -> ClientError {
    let name = service_name(run, shard, "ctl");
    match e {
        RequestResponseOpenError::DoesNotExist => {
            ClientError::Gone(format!("no server: service {name} does not exist"))
        }
        e @ (RequestResponseOpenError::IncompatibleRequestOrResponseType
        | RequestResponseOpenError::IncompatibleAttributes) => layout_mismatch(&name, e),
        e => ClientError::Shm(format!("cannot open {name}: {e:?}")),
    }
}

fn open_err_ps(run: &str, shard: u32, kind: &str, e: PublishSubscribeOpenError) -> ClientError {
    let name = service_name(run, shard, kind);
    match e {
        PublishSubscribeOpenError::DoesNotExist => {
            ClientError::Gone(format!("no server: service {name} does not exist"))
        }
        e @ (PublishSubscribeOpenError::IncompatibleTypes
        | PublishSubscribeOpenError::IncompatibleAttributes) => layout_mismatch(&name, e),
        e => ClientError::Shm(format!("cannot open {name}: {e:?}")),
    }
}

fn busy(run: &str, shard: u32) -> ClientError {
    ClientError::Busy(format!(
        "shard {shard} of run {run:?} is in use by another learner (one client per shard)"
    ))
}

impl ShardConn {
    pub fn open(node: &Node<Svc>, run: &str, shard: u32) -> Result<Self, ClientError> {
        let v = verifier(&protocol_attributes())?;
        // the control client first: max_clients = 1 makes it the lock of the shard
        let ctl_svc = node
            .service_builder(&service(run, shard, "ctl")?)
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
                e => ClientError::Shm(format!("shard {shard}: control client: {e:?}")),
            })?;
        let act_svc = node
            .service_builder(&service(run, shard, "act")?)
            .publish_subscribe::<[f32]>()
            .user_header::<ActHeader>()
            .open_with_attributes(&v)
            .map_err(|e| open_err_ps(run, shard, "act", e))?;
        let obs_svc = node
            .service_builder(&service(run, shard, "obs")?)
            .publish_subscribe::<[u8]>()
            .user_header::<ObsHeader>()
            .open_with_attributes(&v)
            .map_err(|e| open_err_ps(run, shard, "obs", e))?;
        let a = act_svc.attributes();
        let n: usize = attr_str(a, attr::NUM_ENVS).and_then(|x| x.parse().ok()).unwrap_or(0);
        let env_offset: usize =
            attr_str(a, attr::ENV_OFFSET).and_then(|x| x.parse().ok()).unwrap_or(0);
        if n == 0 {
            return Err(ClientError::Mismatch(format!(
                "shard {shard}: service attributes lack num_envs"
            )));
        }
        let act = act_svc
            .publisher_builder()
            .initial_max_slice_len(n * ACT_DIM)
            // a longer (malformed) message is sent too, for the server to refuse
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => busy(run, shard),
                e => ClientError::Shm(format!("shard {shard}: action publisher: {e:?}")),
            })?;
        let obs = obs_svc.subscriber_builder().create().map_err(|e| match e {
            SubscriberCreateError::ExceedsMaxSupportedSubscribers => busy(run, shard),
            e => ClientError::Shm(format!("shard {shard}: observation subscriber: {e:?}")),
        })?;
        let act_ev = node
            .service_builder(&service(run, shard, "act")?)
            .event()
            .open_with_attributes(&v)
            .map_err(|e| ClientError::Shm(format!("shard {shard}: act event: {e:?}")))?;
        let obs_ev = node
            .service_builder(&service(run, shard, "obs")?)
            .event()
            .open_with_attributes(&v)
            .map_err(|e| ClientError::Shm(format!("shard {shard}: obs event: {e:?}")))?;
        let notifier = act_ev
            .notifier_builder()
            .create()
            .map_err(|e| ClientError::Shm(format!("shard {shard}: notifier: {e:?}")))?;
        let listener = obs_ev
            .listener_builder()
            .create()
            .map_err(|e| ClientError::Shm(format!("shard {shard}: listener: {e:?}")))?;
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

    pub fn server_alive(&self, node: &Node<Svc>) -> bool {
        node.try_cleanup_dead_nodes();
        self.obs_svc.dynamic_config().number_of_publishers() > 0
    }

    /// Send control request `op_code` with `body`; the pending response.
    pub fn send_request(
        &self,
        op_code: u32,
        request_id: u64,
        body: &[u8],
    ) -> Result<CtlPending, ClientError> {
        let header =
            CtlHeader { request_id, instance: 0, op: op_code, status: 0, shard: 0, reserved: 0 };
        self.send_request_with(header, body)
    }

    /// Send a control request with the given header (any field values) and body.
    pub fn send_request_with(
        &self,
        header: CtlHeader,
        body: &[u8],
    ) -> Result<CtlPending, ClientError> {
        let mut req = self
            .ctl
            .loan_slice_uninit(body.len())
            .map_err(|e| ClientError::Shm(format!("shard {}: loan request: {e:?}", self.index)))?;
        *req.user_header_mut() = header;
        let pending = req
            .write_from_slice(body)
            .send()
            .map_err(|e| ClientError::Shm(format!("shard {}: send request: {e:?}", self.index)))?;
        let _ = self.notifier.notify();
        Ok(pending)
    }
}

impl Conn {
    pub fn connect(
        domain: &Domain,
        cfg: &Config,
        run: &str,
        shards: Option<&[u32]>,
        connect_timeout: Duration,
    ) -> Result<Self, ClientError> {
        let node = NodeBuilder::new()
            .name(&NodeName::new("aifm-client").map_err(|e| ClientError::Shm(format!("{e:?}")))?)
            .config(cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| ClientError::Shm(format!("cannot create the iceoryx2 node: {e:?}")))?;
        domain.restrict_files();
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
                return Err(ClientError::Mismatch(format!(
                    "run {run:?} is served with protocol {} but this client speaks \
                     v{PROTOCOL_VERSION} (layout {LAYOUT_TAG}): use matching builds",
                    foreign.join(", ")
                )));
            }
            if t0.elapsed() >= connect_timeout {
                return Err(ClientError::Gone(if found.is_empty() {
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
    pub fn request_all(
        &self,
        w: &Waiting,
        op_code: u32,
        bodies: &[Vec<u8>],
        request_id: u64,
        interrupt: &Interrupt,
    ) -> Result<Vec<(CtlHeader, Vec<u8>)>, ClientError> {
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
                interrupt,
                || match p.receive() {
                    Ok(Some(r)) => Ok(Some((*r.user_header(), r.payload().to_vec()))),
                    Ok(None) => Ok(None),
                    Err(e) => {
                        Err(ClientError::Shm(format!("shard {}: receive response: {e:?}", s.index)))
                    }
                },
            )?;
            if r.0.request_id != request_id || r.0.op != op_code {
                return Err(ClientError::Shm(format!(
                    "shard {}: response to request {} op {} instead of {request_id} op {op_code}",
                    s.index, r.0.request_id, r.0.op
                )));
            }
            out.push(r);
        }
        Ok(out)
    }
}

pub(crate) fn remote(h: &CtlHeader, body: &[u8]) -> Result<(), ClientError> {
    if h.status == status::OK {
        Ok(())
    } else {
        Err(ClientError::Status(h.status, String::from_utf8_lossy(body).into_owned()))
    }
}
