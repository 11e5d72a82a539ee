//! Clean-up of the domain: services of this server's shards left without a dynamic part by
//! a crash during creation ([`remove_orphans`]), and the resources of dead nodes
//! ([`cleanup_dead_nodes`], `aifm._core.shm_cleanup`).

use iceoryx2::prelude::*;

use super::args::ServerArgs;
use super::{ServerError, Svc};
use crate::protocol::{service_name, Domain};

/// Remove services of our shards whose static config survived a crash during creation (no
/// dynamic part left, so no process can be using them); they would make `open` fail forever.
pub(crate) fn remove_orphans(node: &Node<Svc>, cfg: &Config, args: &ServerArgs) -> usize {
    let mine: Vec<String> = args
        .shards
        .iter()
        .flat_map(|s| {
            ["ctl", "act", "obs"].map(|k| service_name(&args.run_id, s.index, k)).into_iter()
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
pub(crate) fn force_remove(
    node: &Node<Svc>,
    name: &ServiceName,
    pattern: MessagingPattern,
) -> bool {
    // SAFETY: called only for services of this server's own shards whose dynamic config is
    // gone: no living process is attached to them (the precondition of force_remove_service).
    unsafe { node.force_remove_service(name, pattern) }.unwrap_or(false)
}

/// Remove the resources of dead iceoryx2 processes of `domain`; the number of dead nodes
/// cleaned.
pub fn cleanup_dead_nodes(domain: &Domain) -> Result<u64, ServerError> {
    let cfg = domain.config().map_err(ServerError::Domain)?;
    let node = NodeBuilder::new()
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| ServerError::Service(format!("cannot create the iceoryx2 node: {e:?}")))?;
    Ok(node.try_cleanup_dead_nodes().cleanups)
}
