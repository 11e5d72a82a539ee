//! `aifm-shm`: the shared-memory transport of aifm's vector environments over iceoryx2.
//!
//! * [`protocol`]: service names, message headers, payload layout, status codes and the
//!   iceoryx2 domain (documented for third parties in `docs/shm_protocol.md`).
//! * [`server`]: the server that hosts one or more shards (batches of envs stepped together)
//!   in one process; the `aifm-server` binary and `aifm._core.shm_serve` run it.

pub mod protocol;
pub mod server;

pub use iceoryx2;
