//! One served shard ([`Shard`]): its ports, its envs and the session of the learner that
//! owns it; answers control requests and steps, never exits on a bad message (every error is
//! a reply with a status code).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use aifm_core::rl::batch::AutoresetMode;
use aifm_core::rl::env::{EnvConfig, ResetOptions};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::request_response;
use serde_json::{json, Value};

use super::args::{mode_name, mode_of, task_of, with_version, ServerArgs, ShardSpec};
use super::made::{Made, Spec};
use super::meta::state_json;
use super::requests::{
    parse_json, parse_json_required, AttachReq, CloseReq, MakeReq, Reply, ResetReq, SpacesReq,
    StateReq,
};
use super::Svc;
use crate::protocol::{
    op, status, ActHeader, CtlHeader, ObsHeader, ACT_DIM, LAYOUT_TAG, METRICS_STRIDE,
    PROTOCOL_VERSION, TARGETS_STRIDE, TERMS_STRIDE,
};

/// Session of the learner that owns a shard.
#[derive(Debug, Default)]
pub(crate) struct Session {
    pub(crate) owner: Option<UniqueClientId>,
    pub(crate) last_seq: u64,
    /// A full RESET is needed before the next step (after ATTACH or MAKE).
    pub(crate) needs_reset: bool,
}

pub(crate) struct Shard {
    pub(crate) spec: ShardSpec,
    pub(crate) ctl_svc: request_response::PortFactory<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    pub(crate) ctl: Server<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    pub(crate) act: Subscriber<Svc, [f32], ActHeader>,
    pub(crate) obs: Publisher<Svc, [u8], ObsHeader>,
    pub(crate) notifier: Notifier<Svc>,
    pub(crate) made: Option<Made>,
    pub(crate) session: Session,
    /// Time of the last reply on the data plane and the learner's mean answer time [µs].
    pub(crate) last_reply: Option<Instant>,
    pub(crate) think_us: f64,
    pub(crate) steps: u64,
}

/// What the event loop must do after a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum After {
    Continue,
    Shutdown,
}

pub(crate) struct Ctx<'a> {
    pub(crate) instance: u64,
    pub(crate) args: &'a ServerArgs,
    pub(crate) num_shards: u32,
    pub(crate) total_envs: usize,
    /// Shards of this process that have an owner other than the one asking.
    pub(crate) other_sessions: usize,
}

impl Shard {
    pub(crate) fn info(&self, ctx: &Ctx<'_>) -> Value {
        let mut v = json!({
            "protocol": PROTOCOL_VERSION,
            "layout_tag": LAYOUT_TAG,
            "instance": ctx.instance.to_string(),
            "run_id": ctx.args.run_id,
            "shard": self.spec.index,
            "num_shards": ctx.num_shards,
            "env_offset": self.spec.env_offset,
            "num_envs": self.spec.n,
            "total_envs": ctx.total_envs,
            "server_pid": std::process::id(),
            "terms_stride": TERMS_STRIDE,
            "metrics_stride": METRICS_STRIDE,
            "targets_stride": TARGETS_STRIDE,
            "made": self.made.is_some(),
        });
        if let (Some(m), Value::Object(o)) = (&self.made, &mut v) {
            if let Value::Object(meta) = &m.meta {
                for (k, x) in meta {
                    o.insert(k.clone(), x.clone());
                }
            }
            o.insert("autoreset_mode".into(), json!(mode_name(m.spec.mode)));
            o.insert("num_threads".into(), json!(m.batch.threads()));
            o.insert("obs_layout".into(), serde_json::to_value(m.layout).unwrap_or(Value::Null));
            o.insert("initialized".into(), json!(m.initialized));
        }
        v
    }

    pub(crate) fn make(&mut self, req: MakeReq) -> Result<(), Reply> {
        let cur = self.made.as_ref().map(|m| &m.spec);
        let (task, version) = match &req.task {
            Some(t) => task_of(t).ok_or_else(|| {
                Reply(
                    status::CONFIG,
                    format!(
                        "unknown task {t:?}: expected one of {}",
                        aifm_core::task::TaskKind::expected()
                    ),
                )
            })?,
            None => cur.map(|c| (c.task, 0)).ok_or_else(|| {
                Reply(status::CONFIG, "MAKE needs a task: the shard has no envs yet".into())
            })?,
        };
        let same_task = cur.is_some_and(|c| c.task == task);
        let shared_given = req.config.is_some();
        let overrides = match req.config {
            Some(v) => v,
            None if same_task => cur.map(|c| c.overrides.clone()).unwrap_or(json!({})),
            None => json!({}),
        };
        if !overrides.is_object() {
            return Err(Reply::malformed("MAKE: config must be a JSON object"));
        }
        let overrides = with_version(overrides, version);
        let base = EnvConfig::with_overrides(task, overrides.clone())
            .map_err(|e| Reply(status::CONFIG, e.to_string()))?;
        let configs = match req.configs {
            Some(list) => {
                if list.len() != self.spec.n {
                    return Err(Reply(
                        status::CONFIG,
                        format!(
                            "configs has {} entries, expected the shard's {} envs",
                            list.len(),
                            self.spec.n
                        ),
                    ));
                }
                let mut v = Vec::with_capacity(list.len());
                for (i, c) in list.into_iter().enumerate() {
                    if !c.is_object() {
                        return Err(Reply::malformed(format!("configs[{i}] must be an object")));
                    }
                    v.push(EnvConfig::with_overrides(task, c).map_err(|e| {
                        Reply(status::CONFIG, format!("configs[{}]: {e}", self.spec.env_offset + i))
                    })?);
                }
                v
            }
            None if !shared_given && same_task => {
                cur.map(|c| c.configs.clone()).unwrap_or_else(|| vec![base.clone(); self.spec.n])
            }
            None => vec![base.clone(); self.spec.n],
        };
        let mode = match &req.autoreset_mode {
            Some(m) => mode_of(m).ok_or_else(|| {
                Reply(
                    status::CONFIG,
                    format!(
                        "autoreset_mode {m:?}: expected \"same_step\", \"next_step\" or \"disabled\""
                    ),
                )
            })?,
            None => cur.map(|c| c.mode).unwrap_or(AutoresetMode::NextStep),
        };
        let threads = req.num_threads.or(cur.map(|c| c.threads)).unwrap_or(1);
        if threads > 1024 {
            return Err(Reply(status::CONFIG, format!("num_threads = {threads} must be ≤ 1024")));
        }
        let spec = Spec { task, overrides, base, configs, mode, threads };
        if cur != Some(&spec) {
            // build first: a failed MAKE keeps the previous envs
            let made = Made::build(spec)?;
            self.made = Some(made);
        }
        self.session.needs_reset = true;
        Ok(())
    }

    /// Handle one control request; returns the reply (status, payload).
    pub(crate) fn control(
        &mut self,
        ctx: &Ctx<'_>,
        hdr: &CtlHeader,
        origin: UniqueClientId,
        payload: &[u8],
    ) -> (Result<Vec<u8>, Reply>, After) {
        let owned = self.session.owner == Some(origin);
        let r = match hdr.op {
            op::ATTACH => (|| {
                let req: AttachReq = parse_json(payload, "ATTACH")?;
                if let Some(p) = req.protocol {
                    if p != PROTOCOL_VERSION {
                        return Err(Reply(
                            status::VERSION,
                            format!("client speaks protocol v{p}, server v{PROTOCOL_VERSION}"),
                        ));
                    }
                }
                if let Some(l) = req.layout {
                    if l != LAYOUT_TAG {
                        return Err(Reply(
                            status::VERSION,
                            format!("client layout {l:?} ≠ server layout {LAYOUT_TAG:?}"),
                        ));
                    }
                }
                // a new session: forget the previous one and drop its pending actions
                self.session = Session { owner: Some(origin), last_seq: 0, needs_reset: true };
                while let Ok(Some(_stale)) = self.act.receive() {}
                Ok(self.info(ctx).to_string().into_bytes())
            })(),
            _ if !owned => Err(Reply(
                status::NOT_ATTACHED,
                "no session: send ATTACH first (or another client took the shard over)".into(),
            )),
            op::MAKE => parse_json_required::<MakeReq>(payload, "MAKE")
                .and_then(|req| self.make(req))
                .map(|()| self.info(ctx).to_string().into_bytes()),
            op::SPACES => parse_json::<SpacesReq>(payload, "SPACES")
                .map(|_| self.info(ctx).to_string().into_bytes()),
            op::RESET => (|| {
                let req: ResetReq = parse_json_required(payload, "RESET")?;
                let n = self.spec.n;
                let m = self.made.as_mut().ok_or_else(|| {
                    Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
                })?;
                if req.seeds.len() != n {
                    return Err(Reply::malformed(format!(
                        "RESET: seeds has {} entries, expected {n}",
                        req.seeds.len()
                    )));
                }
                if let Some(mask) = &req.mask {
                    if mask.len() != n {
                        return Err(Reply::malformed(format!(
                            "RESET: mask has {} entries, expected {n}",
                            mask.len()
                        )));
                    }
                    if self.session.needs_reset {
                        return Err(Reply(
                            status::NEEDS_RESET,
                            "the first reset of a session must reset every env".into(),
                        ));
                    }
                }
                let options: Option<Vec<ResetOptions>> = match &req.options {
                    None => None,
                    Some(o) if o.len() != n => {
                        return Err(Reply::malformed(format!(
                            "RESET: options has {} entries, expected {n}",
                            o.len()
                        )))
                    }
                    Some(o) => {
                        let finite = |v: Option<f64>| v.is_none_or(f64::is_finite);
                        if let Some(i) = o
                            .iter()
                            .position(|x| !finite(x.target_heading) || !finite(x.initial_heading))
                        {
                            return Err(Reply::malformed(format!(
                                "RESET: options[{i}] is not finite"
                            )));
                        }
                        Some(
                            o.iter()
                                .map(|x| ResetOptions {
                                    target_heading: x.target_heading,
                                    initial_heading: x.initial_heading,
                                    ..ResetOptions::default()
                                })
                                .collect(),
                        )
                    }
                };
                let reply = m.reset(&req.seeds, req.mask.as_deref(), options.as_deref())?;
                self.session.needs_reset = false;
                Ok(reply)
            })(),
            op::STATE => (|| {
                let req: StateReq = parse_json_required(payload, "STATE")?;
                let m = self.made.as_ref().ok_or_else(|| {
                    Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
                })?;
                if req.env >= self.spec.n {
                    return Err(Reply(
                        status::CONFIG,
                        format!("env index {} out of range 0..{}", req.env, self.spec.n),
                    ));
                }
                Ok(state_json(m.batch.env(req.env)).to_string().into_bytes())
            })(),
            op::CLOSE => {
                let req: Result<CloseReq, Reply> = parse_json(payload, "CLOSE");
                match req {
                    Err(e) => Err(e),
                    Ok(req) if req.shutdown && ctx.other_sessions > 0 => Err(Reply(
                        status::BUSY,
                        format!(
                            "shutdown refused: {} other shard(s) of this server have a session",
                            ctx.other_sessions
                        ),
                    )),
                    Ok(req) => {
                        self.session = Session::default();
                        return (
                            Ok(b"{}".to_vec()),
                            if req.shutdown { After::Shutdown } else { After::Continue },
                        );
                    }
                }
            }
            other => Err(Reply(status::UNKNOWN_OP, format!("unknown op {other}"))),
        };
        (r, After::Continue)
    }

    /// Handle one action message; the result is published on `.../obs`.
    pub(crate) fn data(&mut self, hdr: &ActHeader, actions: &[f32]) -> Result<u32, Reply> {
        if self.session.owner.is_none() {
            return Err(Reply(status::NOT_ATTACHED, "no session: send ATTACH first".into()));
        }
        if hdr.seq != self.session.last_seq.wrapping_add(1) {
            return Err(Reply(
                status::SEQUENCE,
                format!("seq {} ≠ expected {}", hdr.seq, self.session.last_seq.wrapping_add(1)),
            ));
        }
        self.session.last_seq = hdr.seq;
        let n = self.spec.n;
        if hdr.n_envs as usize != n || hdr.act_dim as usize != ACT_DIM {
            return Err(Reply::malformed(format!(
                "header says {} envs × {} actions, the shard has {n} × {ACT_DIM}",
                hdr.n_envs, hdr.act_dim
            )));
        }
        if actions.len() != n * ACT_DIM {
            return Err(Reply::malformed(format!(
                "payload has {} values, expected {n} × {ACT_DIM} = {}",
                actions.len(),
                n * ACT_DIM
            )));
        }
        let m = self.made.as_mut().ok_or_else(|| {
            Reply(status::NOT_MADE, "the shard has no envs yet: send MAKE".into())
        })?;
        if self.session.needs_reset {
            return Err(Reply(
                status::NEEDS_RESET,
                "reset() the envs before stepping them (after attach or make)".into(),
            ));
        }
        m.step(actions)
    }

    pub(crate) fn publish(&self, ctx: &Ctx<'_>, seq: u64, compute_ns: u64, r: Result<u32, Reply>) {
        let made = self.made.as_ref();
        let mut hdr = ObsHeader {
            seq,
            instance: ctx.instance,
            compute_ns,
            n_envs: self.spec.n as u32,
            ..ObsHeader::default()
        };
        if let Some(m) = made {
            hdr.obs_dim = m.layout.obs_dim as u32;
            hdr.n_terms = m.n_terms as u32;
            hdr.n_metrics = m.n_metrics as u32;
        }
        let res = match r {
            Ok(flags) => {
                let Some(m) = made else { return };
                hdr.flags = flags;
                self.obs.loan_slice_uninit(m.layout.total).map(|mut s| {
                    *s.user_header_mut() = hdr;
                    s.write_from_slice(&bytemuck::cast_slice::<u64, u8>(&m.stage)[..m.layout.total])
                })
            }
            Err(Reply(code, msg)) => {
                hdr.status = code;
                let b = msg.as_bytes();
                self.obs.loan_slice_uninit(b.len()).map(|mut s| {
                    *s.user_header_mut() = hdr;
                    s.write_from_slice(b)
                })
            }
        };
        match res {
            Ok(s) => {
                if let Err(e) = s.send() {
                    log(ctx, &format!("shard {}: send failed: {e:?}", self.spec.index));
                }
            }
            Err(e) => log(ctx, &format!("shard {}: loan failed: {e:?}", self.spec.index)),
        }
        if let Err(e) = self.notifier.notify() {
            log(ctx, &format!("shard {}: notify failed: {e:?}", self.spec.index));
        }
    }

    /// Process everything pending on this shard. Returns (messages handled, after).
    pub(crate) fn poll(&mut self, ctx: &Ctx<'_>) -> (usize, After) {
        let mut handled = 0;
        let mut after = After::Continue;
        loop {
            let req = match self.ctl.receive() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    log(ctx, &format!("shard {}: ctl receive: {e:?}", self.spec.index));
                    break;
                }
            };
            handled += 1;
            if self.answer(ctx, req) == After::Shutdown {
                after = After::Shutdown;
            }
        }
        loop {
            let sample = match self.act.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    log(ctx, &format!("shard {}: act receive: {e:?}", self.spec.index));
                    break;
                }
            };
            handled += 1;
            let now = Instant::now();
            if let Some(t) = self.last_reply {
                let gap = now.duration_since(t).as_secs_f64() * 1e6;
                self.think_us = 0.8 * self.think_us + 0.2 * gap.min(1e6);
            }
            let hdr = *sample.user_header();
            let t0 = Instant::now();
            let r = catch_unwind(AssertUnwindSafe(|| self.data(&hdr, sample.payload())))
                .unwrap_or_else(|_| {
                    Err(Reply(status::INTERNAL, "the server panicked while stepping".into()))
                });
            let compute_ns = t0.elapsed().as_nanos() as u64;
            drop(sample);
            if matches!(&r, Err(Reply(status::INTERNAL, _))) {
                self.made = None; // unknown state: must be made again
            }
            if r.is_ok() {
                self.steps += 1;
            }
            self.publish(ctx, hdr.seq, compute_ns, r);
            self.last_reply = Some(Instant::now());
        }
        (handled, after)
    }

    pub(crate) fn answer(
        &mut self,
        ctx: &Ctx<'_>,
        req: ActiveRequest<Svc, [u8], CtlHeader, [u8], CtlHeader>,
    ) -> After {
        let hdr = *req.user_header();
        let origin = req.origin();
        let (r, after) =
            catch_unwind(AssertUnwindSafe(|| self.control(ctx, &hdr, origin, req.payload())))
                .unwrap_or_else(|_| {
                    self.made = None;
                    (Err(Reply(status::INTERNAL, "the server panicked".into())), After::Continue)
                });
        let (code, body) = match r {
            Ok(b) => (status::OK, b),
            Err(Reply(c, m)) => (c, m.into_bytes()),
        };
        let resp_hdr = CtlHeader {
            request_id: hdr.request_id,
            instance: ctx.instance,
            op: hdr.op,
            status: code,
            shard: self.spec.index,
            reserved: 0,
        };
        let sent = req.loan_slice_uninit(body.len()).map(|mut r| {
            *r.user_header_mut() = resp_hdr;
            r.write_from_slice(&body)
        });
        match sent {
            Ok(r) => {
                if let Err(e) = r.send() {
                    log(ctx, &format!("shard {}: ctl send: {e:?}", self.spec.index));
                }
            }
            Err(e) => log(ctx, &format!("shard {}: ctl loan: {e:?}", self.spec.index)),
        }
        drop(req);
        if let Err(e) = self.notifier.notify() {
            log(ctx, &format!("shard {}: notify failed: {e:?}", self.spec.index));
        }
        after
    }

    /// Release the session if its client is gone.
    pub(crate) fn housekeeping(&mut self, ctx: &Ctx<'_>) {
        if self.session.owner.is_some() && self.ctl_svc.dynamic_config().number_of_clients() == 0 {
            log(
                ctx,
                &format!(
                    "shard {}: client gone after {} steps; session released",
                    self.spec.index, self.steps
                ),
            );
            self.session = Session::default();
            self.last_reply = None;
            while let Ok(Some(_stale)) = self.act.receive() {}
        }
    }
}

pub(crate) fn log(ctx: &Ctx<'_>, msg: &str) {
    if !ctx.args.quiet {
        eprintln!("[aifm-server {}] {msg}", ctx.args.run_id);
    }
}
