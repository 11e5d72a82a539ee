//! The shard server: one process hosts one or more shards (a `BatchEnv` each) and serves them
//! over iceoryx2 in one event loop ([`run`]; see `docs/shm_protocol.md`).
//!
//! Per shard: a request-response service `.../ctl` (control), a publish-subscribe pair
//! `.../act` (actions in) and `.../obs` (results out), and an event service under each of the
//! two pub-sub names for wake-ups (`.../act`: clients notify the server; `.../obs`: the server
//! notifies clients). The loop spins up to `--spin-us` after each message when the learner
//! answers quickly, and otherwise blocks in a WaitSet on all shards' listeners with a
//! housekeeping interval (dead-node cleanup, session release, parent watch). It never exits on a
//! bad message: every error is a reply with a status code.
//!
//! * [`args`]: the command line;
//! * `requests`: the control requests and the error reply;
//! * `made`: the built envs of a shard and their payload;
//! * `meta`: the info and state JSON;
//! * `shard`: one shard's ports, session and request handling;
//! * `open`: creating a shard's services;
//! * `cleanup`: orphaned services, dead nodes.

pub mod args;
mod cleanup;
mod made;
mod meta;
mod open;
mod requests;
mod shard;

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use serde_json::{json, Value};
use thiserror::Error;

pub use args::{task_of, ServerArgs, ShardSpec, WaitMode};
pub use cleanup::cleanup_dead_nodes;
use cleanup::remove_orphans;
use open::open_shard;
use requests::{MakeReq, Reply};
use shard::{log, After, Ctx};

use crate::protocol::{status, Domain, PROTOCOL_VERSION};
use crate::services::ServiceError;

/// The iceoryx2 service flavour of the server.
pub(crate) type Svc = ipc::Service;

/// Why the server could not start or had to stop (a bad message is never one: it gets an
/// error reply).
#[derive(Debug, Error)]
pub enum ServerError {
    /// Inconsistent arguments: run id, shards, `--env`, `--config-json`.
    #[error("{0}")]
    Args(String),
    /// The iceoryx2 domain (root directory, prefix) is unusable.
    #[error("{0}")]
    Domain(String),
    /// iceoryx2 refused a node, service, port or WaitSet.
    #[error("{0}")]
    Service(String),
}

impl From<ServiceError> for ServerError {
    fn from(e: ServiceError) -> Self {
        ServerError::Service(e.0)
    }
}

/// Run the server until SIGTERM/SIGINT, a CLOSE with shutdown, or (with
/// `--exit-with-parent`) the death of the parent. Errors are startup failures.
pub fn run(args: ServerArgs) -> Result<(), ServerError> {
    set_log_level_from_env_or(LogLevel::Error);
    if !crate::protocol::valid_run_id(&args.run_id) {
        return Err(ServerError::Args(format!(
            "run id {:?} must be 1-64 of [A-Za-z0-9_-]",
            args.run_id
        )));
    }
    let num_shards = args
        .num_shards
        .unwrap_or_else(|| args.shards.iter().map(|s| s.index + 1).max().unwrap_or(1));
    let total_envs = args
        .total_envs
        .unwrap_or_else(|| args.shards.iter().map(|s| s.env_offset + s.n).max().unwrap_or(0));
    for s in &args.shards {
        if s.index >= num_shards || s.env_offset + s.n > total_envs {
            return Err(ServerError::Args(format!(
                "shard {s:?} lies outside {num_shards} shards / {total_envs} envs"
            )));
        }
    }
    let mut seen = std::collections::HashSet::new();
    if !args.shards.iter().all(|s| seen.insert(s.index)) {
        return Err(ServerError::Args("a shard index is given twice".into()));
    }
    let parent = std::os::unix::process::parent_id();
    let domain = Domain::from_env();
    let cfg = domain.config().map_err(ServerError::Domain)?;
    let node = NodeBuilder::new()
        .name(
            &NodeName::new(&format!("aifm-server-{}", args.run_id))
                .map_err(|e| ServerError::Args(format!("run id {:?}: {e:?}", args.run_id)))?,
        )
        .config(&cfg)
        .create::<Svc>()
        .map_err(|e| {
            ServerError::Service(format!(
                "cannot create the iceoryx2 node in {}: {e:?}",
                domain.root.display()
            ))
        })?;
    // iceoryx2 installs its SIGTERM/SIGINT handler lazily, on the first check: do it now, so
    // that a termination request from here on ends in a clean shutdown (not the default
    // action, which would leave every file behind)
    if node.wait(Duration::ZERO).is_err() {
        return Ok(());
    }
    domain.restrict_files();
    let instance = crate::protocol::new_instance_id();
    let ctx0 = Ctx { instance, args: &args, num_shards, total_envs, other_sessions: 0 };
    let cleaned = node.try_cleanup_dead_nodes();
    let orphans = remove_orphans(&node, &cfg, &args);
    if orphans > 0 {
        log(&ctx0, &format!("removed {orphans} orphaned service(s)"));
    }
    let _ = cleaned;

    let mut shards = Vec::new();
    let mut listeners = Vec::new();
    for s in &args.shards {
        let (shard, l) = open_shard(&node, &args, *s, num_shards, total_envs)?;
        shards.push(shard);
        listeners.push(l);
    }
    if let Some(env) = &args.env {
        let (task, version) =
            task_of(env).ok_or_else(|| ServerError::Args(format!("unknown env {env:?}")))?;
        let config: Value = serde_json::from_str(&args.config_json)
            .map_err(|e| ServerError::Args(format!("--config-json: invalid JSON: {e}")))?;
        let config = args::with_version(config, version);
        for sh in &mut shards {
            let req = MakeReq {
                task: Some(task.name().into()),
                config: Some(config.clone()),
                configs: None,
                autoreset_mode: Some(args.autoreset.clone()),
                num_threads: Some(args.threads),
            };
            sh.make(req)
                .map_err(|Reply(c, m)| ServerError::Args(format!("{}: {m}", status::name(c))))?;
        }
    }

    let waitset = WaitSetBuilder::new()
        .create::<Svc>()
        .map_err(|e| ServerError::Service(format!("cannot create the WaitSet: {e:?}")))?;
    let mut guards = Vec::new();
    for l in &listeners {
        guards.push(
            waitset
                .attach_notification(l)
                .map_err(|e| ServerError::Service(format!("WaitSet: {e:?}")))?,
        );
    }
    let hk = Duration::from_millis(args.housekeeping_ms.max(1));
    let _tick =
        waitset.attach_interval(hk).map_err(|e| ServerError::Service(format!("WaitSet: {e:?}")))?;

    let ready = json!({
        "ready": true, "pid": std::process::id(), "run_id": args.run_id, "instance": instance.to_string(),
        "shards": args.shards.iter().map(|s| s.index).collect::<Vec<_>>(),
        "protocol": PROTOCOL_VERSION, "root": domain.root.display().to_string(), "prefix": domain.prefix,
    });
    println!("READY {ready}");
    {
        use std::io::Write;
        let _ = std::io::stdout().flush();
    }
    log(
        &ctx0,
        &format!(
            "serving shards {:?} ({} envs) as pid {}",
            args.shards.iter().map(|s| s.index).collect::<Vec<_>>(),
            args.shards.iter().map(|s| s.n).sum::<usize>(),
            std::process::id()
        ),
    );

    let spin = Duration::from_micros(args.spin_us);
    let mut last_hk = Instant::now();
    let mut spins = 0u32;
    let mut last_msg = Instant::now();
    loop {
        // serve everything pending, then spin while a learner answers quickly (the spin
        // budget counts from the last message, so an idle server always ends up blocking)
        loop {
            let sessions = shards.iter().filter(|s| s.session.owner.is_some()).count();
            let mut handled = 0;
            for sh in shards.iter_mut() {
                let mine = sh.session.owner.is_some() as usize;
                let ctx = Ctx { other_sessions: sessions - mine, ..ctx0 };
                let (h, after) = sh.poll(&ctx);
                handled += h;
                if after == After::Shutdown {
                    log(&ctx0, "shutdown requested by the client");
                    return Ok(());
                }
            }
            if handled > 0 {
                last_msg = Instant::now();
                continue;
            }
            let budget = match args.wait {
                WaitMode::Event => Duration::ZERO,
                WaitMode::Poll if sessions > 0 => Duration::from_secs(1),
                WaitMode::Poll => Duration::ZERO,
                WaitMode::Hybrid => {
                    // spin only when some attached learner answers within the budget
                    let quick = shards.iter().any(|s| {
                        s.session.owner.is_some()
                            && s.last_reply.is_some()
                            && s.think_us <= args.spin_us as f64
                    });
                    if quick {
                        spin
                    } else {
                        Duration::ZERO
                    }
                }
            };
            if last_msg.elapsed() >= budget || last_hk.elapsed() >= hk {
                break;
            }
            // spin politely: on a busy machine the learner may need this core
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(16) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        if last_hk.elapsed() >= hk {
            last_hk = Instant::now();
            node.try_cleanup_dead_nodes();
            for sh in shards.iter_mut() {
                sh.housekeeping(&ctx0);
            }
            if args.exit_with_parent && std::os::unix::process::parent_id() != parent {
                log(&ctx0, "parent process gone; exiting");
                return Ok(());
            }
        }
        let res = waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, hk);
        for l in &listeners {
            let _ = l.try_wait(|_| {});
        }
        match res {
            Ok(WaitSetRunResult::TerminationRequest) => {
                log(&ctx0, "termination requested; shutting down");
                return Ok(());
            }
            // a signal interrupted the wait (EINTR): SIGINT and SIGTERM set iceoryx2's
            // termination flag, so the next wait returns TerminationRequest; any other signal
            // (SIGCONT after a SIGSTOP, SIGCHLD, SIGWINCH, ...) must not stop the server
            Ok(WaitSetRunResult::Interrupt) => {}
            Ok(_) => {}
            Err(e) => return Err(ServerError::Service(format!("WaitSet: {e:?}"))),
        }
        let _ = &guards;
    }
}
