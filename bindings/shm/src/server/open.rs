//! Creating (or opening after a crash) the services and ports of one shard, with the
//! attributes clients verify (`crate::services`).

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use super::args::{ServerArgs, ShardSpec};
use super::shard::{Session, Shard};
use super::{ServerError, Svc};
use crate::protocol::{
    attr, service_name, ActHeader, CtlHeader, ObsHeader, ObsLayout, MAX_OBS_DIM, SECTION_ALIGN,
};
use crate::services::{protocol_attributes, service, verifier};

pub(crate) fn open_shard(
    node: &Node<Svc>,
    args: &ServerArgs,
    s: ShardSpec,
    num_shards: u32,
    total: usize,
) -> Result<(Shard, Listener<Svc>), ServerError> {
    let run = &args.run_id;
    let mut pairs = protocol_attributes().to_vec();
    pairs.extend([
        (attr::SHARD, s.index.to_string()),
        (attr::NUM_SHARDS, num_shards.to_string()),
        (attr::ENV_OFFSET, s.env_offset.to_string()),
        (attr::NUM_ENVS, s.n.to_string()),
        (attr::TOTAL_ENVS, total.to_string()),
    ]);
    let v = verifier(&pairs)?;
    let which = |kind: &str, e: String| {
        ServerError::Service(format!(
            "shard {}: service {}: {e}",
            s.index,
            service_name(run, s.index, kind)
        ))
    };
    let busy = |e: &dyn std::fmt::Debug| {
        format!("{e:?} (another aifm-server already serves this shard of run {run:?})")
    };
    let ctl_svc = node
        .service_builder(&service(run, s.index, "ctl")?)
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
        .service_builder(&service(run, s.index, "act")?)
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
        .service_builder(&service(run, s.index, "obs")?)
        .publish_subscribe::<[u8]>()
        .user_header::<ObsHeader>()
        .payload_alignment(Alignment::new(SECTION_ALIGN).expect("a power of two"))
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
        .service_builder(&service(run, s.index, "act")?)
        .event()
        .max_listeners(2)
        .max_notifiers(4)
        .max_nodes(4)
        .open_or_create_with_attributes(&v)
        .map_err(|e| which("act (event)", format!("{e:?}")))?;
    let obs_ev = node
        .service_builder(&service(run, s.index, "obs")?)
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
