//! The iceoryx2 side of the protocol's names, one copy for the server and the client: service
//! names ([`service`]), the attribute sets a service is created with and opened against
//! ([`verifier`], [`protocol_attributes`]) and reading one attribute ([`attr_str`]).

use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeSet, AttributeValue};
use thiserror::Error;

use crate::protocol::{attr, service_name, LAYOUT_TAG, PROTOCOL_VERSION};

/// A service name or attribute iceoryx2 refused (a run id or value too long, a bad character).
#[derive(Debug, Error)]
#[error("{0}")]
pub struct ServiceError(pub String);

/// The iceoryx2 name of a shard's service `kind` (`ctl`, `act` or `obs`):
/// [`service_name`] checked by iceoryx2.
pub fn service(run: &str, shard: u32, kind: &str) -> Result<ServiceName, ServiceError> {
    let s = service_name(run, shard, kind);
    ServiceName::new(&s).map_err(|e| ServiceError(format!("service name {s:?}: {e:?}")))
}

/// The attributes every service of this protocol carries and every client requires: the
/// protocol version and the layout tag.
pub fn protocol_attributes() -> [(&'static str, String); 2] {
    [(attr::PROTOCOL, PROTOCOL_VERSION.to_string()), (attr::LAYOUT, LAYOUT_TAG.to_string())]
}

/// An attribute set requiring every `(key, value)` pair: what a server creates its services
/// with, and (with [`protocol_attributes`] only) what a client opens them against.
pub fn verifier(pairs: &[(&str, String)]) -> Result<AttributeVerifier, ServiceError> {
    let mut v = AttributeVerifier::new();
    for (k, val) in pairs {
        let key = AttributeKey::new(k.as_bytes())
            .map_err(|e| ServiceError(format!("attribute key {k}: {e:?}")))?;
        let value = AttributeValue::new(val.as_bytes())
            .map_err(|e| ServiceError(format!("attribute {k} = {val:?}: {e:?}")))?;
        v = v.require(&key, &value).map_err(|e| ServiceError(format!("attribute {k}: {e:?}")))?;
    }
    Ok(v)
}

/// The first value of attribute `key` as a string (None if absent).
pub fn attr_str(set: &AttributeSet, key: &str) -> Option<String> {
    let k = AttributeKey::new(key.as_bytes()).ok()?;
    set.key_value(&k, 0).map(|v| v.to_string())
}
