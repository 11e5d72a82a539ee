//! Discovery: which shards of a run the domain serves (the `ctl` services named
//! `aifm/v<protocol>/<run>/s<index>/ctl`), and the protocol versions or layouts of services of
//! the run that this client cannot speak.

use iceoryx2::prelude::*;

use super::conn::Svc;
use super::ClientError;
use crate::protocol::{attr, LAYOUT_TAG, PROTOCOL_VERSION};
use crate::services::attr_str;

/// A shard found by discovery.
#[derive(Debug, Clone)]
pub(crate) struct Found {
    pub index: u32,
    /// Shards of the whole run, as the server announces (0: unknown).
    pub num_shards: u32,
}

/// Services of `run` in the domain: our shards (sorted, unique), and the versions of foreign
/// ones.
pub(crate) fn discover(cfg: &Config, run: &str) -> Result<(Vec<Found>, Vec<String>), ClientError> {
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
    .map_err(|e| ClientError::Shm(format!("cannot list the services: {e:?}")))?;
    found.sort_by_key(|f| f.index);
    found.dedup_by_key(|f| f.index);
    Ok((found, foreign))
}
