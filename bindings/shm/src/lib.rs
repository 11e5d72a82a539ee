//! `aifm-shm`: the shared-memory transport of aifm's vector environments over iceoryx2.
//!
//! * [`protocol`]: service names, message headers, payload layout, status codes and the
//!   iceoryx2 domain (documented for third parties in `docs/shm_protocol.md`);
//! * [`services`]: the iceoryx2 names and attribute sets of the protocol (one copy for both
//!   ends);
//! * [`client`]: the learner side, attached to the shards of one run (the Python class
//!   `aifm._core.ShmClient` is a thin layer over it);
//! * [`server`]: the server that hosts one or more shards (batches of envs stepped together)
//!   in one process; the `aifm-server` binary and `aifm._core.shm_serve` run it.

pub mod client;
pub mod protocol;
pub mod server;
pub mod services;

pub use iceoryx2;
