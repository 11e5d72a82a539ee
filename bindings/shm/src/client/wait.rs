//! How the client waits for a reply: spin first (the reply of a short step arrives within
//! microseconds), then block on the shard's event listener in slices, checking between slices
//! that the server still lives, that the caller was not interrupted, and the time limit.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use super::conn::{ShardConn, Svc};
use super::ClientError;

/// How the client waits for replies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Spin for a window adapted to recent reply times, then block on the listener.
    Hybrid,
    /// Block on the listener at once.
    Event,
    /// Spin until the reply (up to the step timeout).
    Poll,
}

/// Settings of the waiting strategy.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Waiting {
    pub mode: WaitMode,
    pub spin_max: Duration,
    /// A silent server is checked for life every `liveness / 4`.
    pub liveness: Duration,
    pub step_timeout: Duration,
    pub request_timeout: Duration,
}

/// The caller's interrupt check (e.g. Python's pending signals), called about every 100 ms
/// while blocked; `true` ends the wait with [`ClientError::Interrupted`].
pub type Interrupt = Box<dyn Fn() -> bool + Send + Sync>;

/// Wait until `poll` yields a value: spin up to `spin`, then block on the shard's listener in
/// slices, checking liveness and `interrupt`, up to `limit`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn wait_for<T>(
    node: &Node<Svc>,
    shard: &ShardConn,
    w: &Waiting,
    spin: Duration,
    limit: Duration,
    what: &str,
    interrupt: &Interrupt,
    mut poll: impl FnMut() -> Result<Option<T>, ClientError>,
) -> Result<T, ClientError> {
    let t0 = Instant::now();
    if let Some(x) = poll()? {
        return Ok(x);
    }
    let spin = if w.mode == WaitMode::Poll { limit } else { spin };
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
        if w.mode == WaitMode::Poll && t0.elapsed() >= w.liveness {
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
                return Err(ClientError::Gone(format!(
                    "the server of shard {} is gone (no reply to {what}; the process died or \
                     closed its ports); call reset() to reconnect to a restarted server",
                    shard.index
                )));
            }
        }
        if last_signal.elapsed() >= Duration::from_millis(100) {
            last_signal = Instant::now();
            if interrupt() {
                return Err(ClientError::Interrupted);
            }
        }
        if t0.elapsed() >= limit {
            return Err(ClientError::Timeout(format!(
                "no reply from shard {} to {what} within {:.1} s although its server is alive",
                shard.index,
                limit.as_secs_f64()
            )));
        }
    }
}
