//! The control requests a shard answers (JSON bodies, unknown keys refused) and the error
//! reply ([`Reply`]: a status code of [`crate::protocol::status`] and a message).

use aifm_core::rl::env::EnvError;
use serde::Deserialize;
use serde_json::Value;

use crate::protocol::status;

/// An error reply: status code and message.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Reply(pub(crate) u32, pub(crate) String);

impl Reply {
    pub(crate) fn malformed(msg: impl Into<String>) -> Self {
        Self(status::MALFORMED, msg.into())
    }
}

pub(crate) fn env_reply(e: EnvError) -> Reply {
    match e {
        EnvError::Config(c) => Reply(status::CONFIG, c.to_string()),
        EnvError::Trim(t) => Reply(status::TRIM, t.to_string()),
        EnvError::Action(m) => Reply(status::ACTION, m),
        EnvError::NeedsReset(m) => Reply(status::NEEDS_RESET, m.to_string()),
        e @ EnvError::Buffer { .. } => Reply(status::INTERNAL, e.to_string()),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MakeReq {
    pub(crate) task: Option<String>,
    pub(crate) config: Option<Value>,
    pub(crate) configs: Option<Vec<Value>>,
    pub(crate) autoreset_mode: Option<String>,
    pub(crate) num_threads: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ResetReq {
    pub(crate) seeds: Vec<Option<u64>>,
    pub(crate) mask: Option<Vec<bool>>,
    /// Per-env reset options (absent or null: the defaults of every env).
    #[serde(default)]
    pub(crate) options: Option<Vec<ResetOpt>>,
}

/// One env's reset options in a RESET request (`aifm_core::rl::env::ResetOptions`).
#[derive(Debug, Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub(crate) struct ResetOpt {
    #[serde(default)]
    pub(crate) target_heading: Option<f64>,
    #[serde(default)]
    pub(crate) initial_heading: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StateReq {
    pub(crate) env: usize,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CloseReq {
    #[serde(default)]
    pub(crate) shutdown: bool,
}

/// SPACES takes no fields: an empty payload or `{}` (anything else is MALFORMED).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SpacesReq {}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AttachReq {
    pub(crate) protocol: Option<u32>,
    pub(crate) layout: Option<String>,
}

pub(crate) fn parse_json<'a, T: Deserialize<'a> + Default>(
    bytes: &'a [u8],
    what: &str,
) -> Result<T, Reply> {
    if bytes.is_empty() {
        return Ok(T::default());
    }
    serde_json::from_slice(bytes)
        .map_err(|e| Reply::malformed(format!("{what}: invalid JSON: {e}")))
}

pub(crate) fn parse_json_required<'a, T: Deserialize<'a>>(
    bytes: &'a [u8],
    what: &str,
) -> Result<T, Reply> {
    serde_json::from_slice(bytes)
        .map_err(|e| Reply::malformed(format!("{what}: invalid JSON: {e}")))
}
