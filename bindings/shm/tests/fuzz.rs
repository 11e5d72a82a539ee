//! Fuzz of a live `aifm-server` through the protocol-level calls of `aifm_shm::client`
//! (`raw_request`, `raw_actions`), driven by proptest with a fixed seed: ≥ 10,000 random and
//! mutated control requests and action messages — random bytes, truncated and oversized
//! payloads, valid JSON with wrong types, unknown ops, non-zero reserved header fields,
//! out-of-order sequence numbers, wrong header sizes, non-finite actions, interleaved
//! ATTACH / MAKE / RESET / CLOSE. Checked for every message:
//!
//! * exactly one reply, within a time limit (no hang), echoing the request id / sequence
//!   number and op, from the same server instance (no restart, no panic: INTERNAL never
//!   appears);
//! * every invalid message gets an error status and changes nothing; every valid one gets
//!   the status a model of the session predicts (§5–§7 of `docs/shm_protocol.md`);
//! * every OK reset, step and state reply equals, bit for bit, an in-process `BatchEnv`
//!   mirror that saw only the valid messages (so no refused message moved an env);
//!
//! and afterwards a well-formed session through the typed client on a free-flight task is
//! bit-identical to the in-process env. `AIFM_FUZZ_SEED` (a number) and `AIFM_FUZZ_CASES`
//! vary the run.

mod common;

use std::cell::RefCell;
use std::time::Duration;

use aifm_core::rl::batch::{AutoresetMode, BatchBuffers, BatchEnv};
use aifm_core::rl::env::{EnvConfig, ResetOptions};
use aifm_core::rl::state::{self, StateValue};
use aifm_core::rl::task::TaskKind;
use aifm_shm::client::{Client, RawReply};
use aifm_shm::protocol::{
    op, status, ActHeader, CtlHeader, ObsLayout, ResetLayout, ACT_DIM, LAYOUT_TAG, TARGETS_STRIDE,
};
use common::{bits32, bits64, Server};
use proptest::prelude::*;
use proptest::test_runner::{
    Config as RunnerConfig, RngAlgorithm, TestCaseError, TestError, TestRng, TestRunner,
};
use serde_json::{json, Value};

/// Envs of the fuzzed shard.
const N: usize = 3;
/// Messages per proptest case (each case starts with ATTACH and MAKE).
const MESSAGES: usize = 600;
/// Default cases: 20 × 600 = 12,000 fuzz messages.
const CASES: u32 = 20;
/// Longest wait for one reply: a server that takes longer hangs.
const LIMIT: Duration = Duration::from_secs(20);

// ---------------------------------------------------------------------------------------
// messages

/// The valid messages, with what they do.
#[derive(Debug, Clone, PartialEq)]
enum Effect {
    Attach,
    /// `None`: `{}` (keep everything).
    Make(Option<Spec>),
    Reset {
        seeds: Vec<Option<u64>>,
        mask: Option<Vec<bool>>,
        options: Option<Vec<Opt>>,
    },
    Spaces,
    Close,
    State(usize),
}

type Opt = (Option<f64>, Option<f64>);

/// What a full MAKE of the fuzz sets (the task is always `tethered`: no trim per MAKE).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Spec {
    max_episode_steps: usize,
    same_step: bool,
    threads: usize,
}

impl Spec {
    const START: Spec = Spec { max_episode_steps: 40, same_step: false, threads: 1 };

    fn body(&self) -> Value {
        json!({
            "task": "tethered",
            "config": {"max_episode_steps": self.max_episode_steps},
            "autoreset_mode": if self.same_step { "same_step" } else { "next_step" },
            "num_threads": self.threads,
        })
    }

    fn batch(&self) -> BatchEnv {
        let cfg = EnvConfig::with_overrides(
            TaskKind::Tethered,
            json!({"max_episode_steps": self.max_episode_steps}),
        )
        .expect("the fuzz configuration");
        let mode = if self.same_step { AutoresetMode::SameStep } else { AutoresetMode::NextStep };
        // one thread whatever the server uses: the bits may not depend on it
        BatchEnv::new(vec![cfg; N], 1, mode).expect("the mirror batch")
    }
}

#[derive(Debug, Clone)]
struct Ctl {
    op: u32,
    request_id: u64,
    /// `instance`, `status`, `shard`, `reserved` of the request header (ignored by the
    /// server, §7).
    noise: (u64, u32, u32, u32),
    body: Vec<u8>,
    /// `None`: invalid (an error status is required).
    effect: Option<Effect>,
}

#[derive(Debug, Clone, Copy)]
enum Seq {
    Next,
    Repeat,
    Back(u64),
    Ahead(u64),
    Any(u64),
}

#[derive(Debug, Clone)]
struct Act {
    seq: Seq,
    n_envs: Option<u32>,
    act_dim: Option<u32>,
    flags: u32,
    reserved: u32,
    actions: Vec<f32>,
}

#[derive(Debug, Clone)]
enum Msg {
    Ctl(Ctl),
    Act(Act),
}

fn bytes(v: &Value) -> Vec<u8> {
    v.to_string().into_bytes()
}

fn valid_ctl() -> impl Strategy<Value = (u32, Vec<u8>, Effect)> {
    let attach = prop_oneof![
        Just(Vec::new()),
        Just(b"{}".to_vec()),
        Just(bytes(&json!({"protocol": 2}))),
        Just(bytes(&json!({"protocol": 2, "layout": LAYOUT_TAG}))),
    ]
    .prop_map(|b| (op::ATTACH, b, Effect::Attach));
    let make = prop_oneof![
        1 => Just(None),
        3 => (1usize..60, any::<bool>(), 0usize..3).prop_map(|(k, s, t)| Some(Spec {
            max_episode_steps: k,
            same_step: s,
            threads: t,
        })),
    ]
    .prop_map(|spec| {
        let body = spec.map(|s| s.body()).unwrap_or_else(|| json!({}));
        (op::MAKE, bytes(&body), Effect::Make(spec))
    });
    let angle = || prop::option::of(-10.0f64..10.0);
    let reset = (
        prop::collection::vec(prop::option::of(any::<u64>()), N),
        prop::option::weighted(0.4, prop::collection::vec(any::<bool>(), N)),
        prop::option::weighted(0.3, prop::collection::vec((angle(), angle()), N)),
    )
        .prop_map(|(seeds, mask, options)| {
            let mut body = json!({"seeds": seeds, "mask": mask});
            if let Some(o) = &options {
                body["options"] = o
                    .iter()
                    .map(|(t, i)| json!({"target_heading": t, "initial_heading": i}))
                    .collect();
            }
            (op::RESET, bytes(&body), Effect::Reset { seeds, mask, options })
        });
    let spaces = prop_oneof![Just(Vec::new()), Just(b"{}".to_vec())]
        .prop_map(|b| (op::SPACES, b, Effect::Spaces));
    let close = prop_oneof![
        Just(Vec::new()),
        Just(b"{}".to_vec()),
        Just(bytes(&json!({"shutdown": false}))),
    ]
    .prop_map(|b| (op::CLOSE, b, Effect::Close));
    let state = (0..N).prop_map(|k| (op::STATE, bytes(&json!({"env": k})), Effect::State(k)));
    prop_oneof![4 => attach, 2 => make, 8 => reset, 2 => spaces, 1 => close, 3 => state]
}

/// Bodies of the right shape but wrong types, values or keys, per op.
fn wrong_typed() -> impl Strategy<Value = (u32, Vec<u8>)> {
    let s = |x: &str| x.as_bytes().to_vec();
    let seeds = "[1, 2, 3]";
    let table: Vec<(u32, Vec<u8>)> = vec![
        (op::ATTACH, s(r#"{"protocol": "2"}"#)),
        (op::ATTACH, s(r#"{"protocol": -2}"#)),
        (op::ATTACH, s(r#"{"protocol": 1}"#)),
        (op::ATTACH, s(r#"{"layout": 7}"#)),
        (op::ATTACH, s(r#"{"layout": "act1"}"#)),
        (op::ATTACH, s(r#"{"x": 1}"#)),
        (op::ATTACH, s("null")),
        (op::ATTACH, s("[]")),
        (op::MAKE, s(r#"{"task": 5}"#)),
        (op::MAKE, s(r#"{"task": "nope"}"#)),
        (op::MAKE, s(r#"{"config": 3}"#)),
        (op::MAKE, s(r#"{"config": [1]}"#)),
        (op::MAKE, s(r#"{"config": {"max_episode_steps": 0}}"#)),
        (op::MAKE, s(r#"{"config": {"max_episode_steps": "7"}}"#)),
        (op::MAKE, s(r#"{"config": {"no_such_key": 1}}"#)),
        (op::MAKE, s(r#"{"task": "tethered", "config": {"task": "cruise"}}"#)),
        (op::MAKE, s(r#"{"configs": "x"}"#)),
        (op::MAKE, s(r#"{"configs": [{}]}"#)),
        (op::MAKE, s(r#"{"configs": [1, 2, 3]}"#)),
        (op::MAKE, s(r#"{"autoreset_mode": "sometimes"}"#)),
        (op::MAKE, s(r#"{"autoreset_mode": 1}"#)),
        (op::MAKE, s(r#"{"num_threads": -1}"#)),
        (op::MAKE, s(r#"{"num_threads": 1.5}"#)),
        (op::MAKE, s(r#"{"num_threads": "2"}"#)),
        (op::MAKE, s(r#"{"num_threads": 5000}"#)),
        (op::MAKE, s(r#"{"bogus": 1}"#)),
        (op::MAKE, s("[]")),
        (op::MAKE, Vec::new()),
        (op::RESET, s("{}")),
        (op::RESET, s(r#"{"seeds": 1}"#)),
        (op::RESET, s(r#"{"seeds": [1.5, 2, 3]}"#)),
        (op::RESET, s(r#"{"seeds": [-1, 2, 3]}"#)),
        (op::RESET, s(r#"{"seeds": ["1", 2, 3]}"#)),
        (op::RESET, s(r#"{"seeds": [18446744073709551616, 2, 3]}"#)),
        (op::RESET, s(r#"{"seeds": [1, 2]}"#)),
        (op::RESET, s(r#"{"seeds": [1, 2, 3, 4]}"#)),
        (op::RESET, format!(r#"{{"seeds": {seeds}, "mask": [1, 0, 1]}}"#).into_bytes()),
        (op::RESET, format!(r#"{{"seeds": {seeds}, "mask": [true]}}"#).into_bytes()),
        (op::RESET, format!(r#"{{"seeds": {seeds}, "options": [{{}}]}}"#).into_bytes()),
        (
            op::RESET,
            format!(r#"{{"seeds": {seeds}, "options": [{{"target_heading": "x"}}, {{}}, {{}}]}}"#)
                .into_bytes(),
        ),
        (
            op::RESET,
            format!(r#"{{"seeds": {seeds}, "options": [{{"foo": 1}}, {{}}, {{}}]}}"#).into_bytes(),
        ),
        (
            op::RESET,
            format!(
                r#"{{"seeds": {seeds}, "options": [{{"target_heading": 1e999}}, {{}}, {{}}]}}"#
            )
            .into_bytes(),
        ),
        (op::RESET, format!(r#"{{"seeds": {seeds}, "extra": 1}}"#).into_bytes()),
        (op::RESET, Vec::new()),
        (op::SPACES, s(r#"{"x": 1}"#)),
        (op::SPACES, s("null")),
        (op::SPACES, s("[1]")),
        (op::CLOSE, s(r#"{"shutdown": "yes"}"#)),
        (op::CLOSE, s(r#"{"shutdown": 1}"#)),
        (op::CLOSE, s(r#"{"x": true}"#)),
        (op::CLOSE, s("null")),
        (op::STATE, format!(r#"{{"env": {N}}}"#).into_bytes()),
        (op::STATE, s(r#"{"env": 1000000}"#)),
        (op::STATE, s(r#"{"env": -1}"#)),
        (op::STATE, s(r#"{"env": "0"}"#)),
        (op::STATE, s(r#"{"env": 0.5}"#)),
        (op::STATE, s(r#"{"env": 0, "x": 1}"#)),
        (op::STATE, s("{}")),
        (op::STATE, Vec::new()),
    ];
    prop::sample::select(table)
}

/// Bytes that are never JSON (the first byte cannot start a JSON text).
fn garbage(max: usize) -> impl Strategy<Value = Vec<u8>> {
    (
        prop::sample::select(vec![b'#', b'}', b']', b'@', b'!', 0xff, 0x00]),
        prop::collection::vec(any::<u8>(), 0..max),
    )
        .prop_map(|(first, rest)| {
            let mut v = vec![first];
            v.extend(rest);
            v
        })
}

/// A valid body made invalid: truncated inside the JSON object, or followed by junk.
fn mutated() -> impl Strategy<Value = (u32, Vec<u8>)> {
    (valid_ctl(), any::<prop::sample::Index>(), garbage(64), any::<bool>()).prop_map(
        |((op, body, _), cut, junk, truncate)| {
            if truncate && body.len() > 1 {
                (op, body[..1 + cut.index(body.len() - 1)].to_vec())
            } else {
                let mut b = body;
                b.extend(junk);
                (op, b)
            }
        },
    )
}

fn invalid_ctl() -> impl Strategy<Value = (u32, Vec<u8>)> {
    let known = prop::sample::select(vec![1u32, 2, 3, 4, 5, 6]);
    let unknown = prop_oneof![Just(0u32), 7u32..64, Just(u32::MAX), any::<u32>()]
        .prop_filter("an unknown op", |x| !(1..=6).contains(x));
    prop_oneof![
        4 => (known.clone(), garbage(300)),
        1 => (known, (1usize..100_000).prop_map(|n| {
            let mut v = vec![b'#'; n];
            v[n / 2] = b'{';
            v
        })),
        5 => mutated(),
        6 => wrong_typed(),
        2 => (unknown, prop_oneof![Just(Vec::new()), garbage(32), Just(b"{}".to_vec())]),
    ]
}

fn header_noise() -> impl Strategy<Value = (u64, u32, u32, u32)> {
    prop_oneof![
        4 => Just((0, 0, 0, 0)),
        1 => (any::<u64>(), any::<u32>(), any::<u32>(), any::<u32>()),
    ]
}

fn ctl() -> impl Strategy<Value = Msg> {
    let body = prop_oneof![
        3 => valid_ctl().prop_map(|(op, b, e)| (op, b, Some(e))),
        2 => invalid_ctl().prop_map(|(op, b)| (op, b, None)),
    ];
    (body, any::<u64>(), header_noise()).prop_map(|((op, body, effect), request_id, noise)| {
        Msg::Ctl(Ctl { op, request_id, noise, body, effect })
    })
}

fn action_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        20 => -1.5f32..1.5,
        1 => Just(1e30f32),
        1 => Just(-1e30f32),
        1 => Just(-0.0f32),
    ]
}

fn act() -> impl Strategy<Value = Msg> {
    let seq = prop_oneof![
        40 => Just(Seq::Next),
        1 => Just(Seq::Repeat),
        1 => (1u64..5).prop_map(Seq::Back),
        1 => (2u64..5).prop_map(Seq::Ahead),
        1 => any::<u64>().prop_map(Seq::Any),
    ];
    let dim = || prop_oneof![30 => Just(None), 1 => any::<u32>().prop_map(Some)];
    let small = || prop_oneof![15 => Just(0u32), 1 => any::<u32>()];
    let nonfinite = prop::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY]);
    let actions = prop_oneof![
        30 => prop::collection::vec(action_value(), N * ACT_DIM),
        2 => (prop::collection::vec(action_value(), N * ACT_DIM), any::<prop::sample::Index>(), nonfinite)
            .prop_map(|(mut a, i, x)| {
                let k = i.index(a.len());
                a[k] = x;
                a
            }),
        1 => prop::collection::vec(action_value(), 0..N * ACT_DIM),
        1 => prop::collection::vec(action_value(), N * ACT_DIM + 1..64),
        1 => (N * ACT_DIM + 1..10_000usize).prop_map(|n| vec![0.5; n]),
    ];
    (seq, dim(), dim(), small(), small(), actions).prop_map(
        |(seq, n_envs, act_dim, flags, reserved, actions)| {
            Msg::Act(Act { seq, n_envs, act_dim, flags, reserved, actions })
        },
    )
}

fn msg() -> impl Strategy<Value = Msg> {
    prop_oneof![9 => act(), 11 => ctl()]
}

// ---------------------------------------------------------------------------------------
// the model of the session and the in-process mirror

struct Mirror {
    /// The shard has a session of this client.
    attached: bool,
    /// A full RESET is due (after ATTACH or MAKE).
    needs_reset: bool,
    last_seq: u64,
    spec: Spec,
    batch: BatchEnv,
    buf: BatchBuffers,
    /// Messages sent and the fuzz messages among them.
    sent: usize,
    fuzz: usize,
    /// Replies by status code.
    statuses: [usize; 16],
}

impl Mirror {
    fn new(spec: Spec) -> Self {
        let batch = spec.batch();
        let buf = BatchBuffers::new(N, batch.obs_dim());
        Self {
            attached: false,
            needs_reset: false,
            last_seq: 0,
            spec,
            batch,
            buf,
            sent: 0,
            fuzz: 0,
            statuses: [0; 16],
        }
    }
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn f64s(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8)
        .map(|c| f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect()
}

macro_rules! check {
    ($cond:expr, $($fmt:tt)*) => {
        if !$cond {
            return Err(TestCaseError::fail(format!($($fmt)*)));
        }
    };
}

/// Send one control request and check the reply against the model; the reply.
fn control(
    client: &mut Client,
    server: &Server,
    m: &mut Mirror,
    c: &Ctl,
) -> Result<RawReply<CtlHeader>, TestCaseError> {
    let header = CtlHeader {
        request_id: c.request_id,
        instance: c.noise.0,
        op: c.op,
        status: c.noise.1,
        shard: c.noise.2,
        reserved: c.noise.3,
    };
    m.sent += 1;
    let r = client
        .raw_request(0, header, &c.body, LIMIT)
        .map_err(|e| TestCaseError::fail(format!("no reply to {c:?}: {e:?}")))?;
    let h = r.header;
    m.statuses[(h.status as usize).min(15)] += 1;
    check!(r.extra == 0, "{} extra replies to {c:?}", r.extra);
    check!(
        (h.request_id, h.op, h.instance, h.shard) == (c.request_id, c.op, server.instance, 0),
        "reply header {h:?} to {c:?}"
    );
    check!(h.status != status::INTERNAL, "INTERNAL (a server panic?) for {c:?}: {:?}", text(&r));
    check!(
        h.status == status::OK
            || (!r.payload.is_empty() && std::str::from_utf8(&r.payload).is_ok()),
        "an error reply without a UTF-8 message for {c:?}"
    );
    // what the model expects
    let expect = match (&c.effect, c.op) {
        (None, _) => None,
        (Some(Effect::Attach), _) => Some(status::OK),
        (Some(_), _) if !m.attached => Some(status::NOT_ATTACHED),
        (Some(Effect::Reset { mask: Some(_), .. }), _) if m.needs_reset => {
            Some(status::NEEDS_RESET)
        }
        (Some(_), _) => Some(status::OK),
    };
    match expect {
        None => {
            check!(h.status != status::OK, "an invalid request was accepted: {c:?}");
            if !m.attached && c.op != op::ATTACH {
                check!(h.status == status::NOT_ATTACHED, "{c:?} without a session: {h:?}");
            }
            return Ok(r);
        }
        Some(code) => {
            check!(h.status == code, "{c:?}: status {} ({}), expected {code}", h.status, text(&r))
        }
    }
    if h.status != status::OK {
        return Ok(r);
    }
    match c.effect.as_ref().expect("valid") {
        Effect::Attach => {
            m.attached = true;
            m.needs_reset = true;
            m.last_seq = 0;
        }
        Effect::Make(spec) => {
            if let Some(s) = spec {
                if *s != m.spec {
                    m.spec = *s;
                    m.batch = s.batch();
                }
            }
            m.needs_reset = true;
        }
        Effect::Reset { seeds, mask, options } => {
            let opts: Option<Vec<ResetOptions>> = options.as_ref().map(|o| {
                o.iter()
                    .map(|&(t, i)| ResetOptions {
                        target_heading: t,
                        initial_heading: i,
                        ..Default::default()
                    })
                    .collect()
            });
            m.batch
                .reset_with(seeds, mask.as_deref(), opts.as_deref(), &mut m.buf.obs)
                .map_err(|e| TestCaseError::fail(format!("mirror reset: {e}")))?;
            m.needs_reset = false;
            let d = m.batch.obs_dim();
            let l = ResetLayout::new(N, d);
            check!(r.payload.len() == l.total, "RESET reply of {} bytes", r.payload.len());
            check!(
                bits32(&f32s(&r.payload[l.obs..l.obs + N * d * 4])) == bits32(&m.buf.obs),
                "RESET observations differ from the in-process batch ({c:?})"
            );
            let targets = f64s(&r.payload[l.targets..l.targets + N * TARGETS_STRIDE * 8]);
            for i in 0..N {
                let want: Vec<f64> = if mask.as_ref().is_none_or(|k| k[i]) {
                    m.batch.env(i).targets().iter().map(|t| t.1).collect()
                } else {
                    vec![0.0; TARGETS_STRIDE]
                };
                let got = &targets[i * TARGETS_STRIDE..(i + 1) * TARGETS_STRIDE];
                check!(bits64(got) == bits64(&want), "RESET targets of env {i}");
            }
        }
        Effect::Spaces => {
            let info: Value = serde_json::from_slice(&r.payload)
                .map_err(|e| TestCaseError::fail(format!("SPACES reply is not JSON: {e}")))?;
            check!(info["num_envs"] == json!(N), "SPACES info {info}");
        }
        Effect::Close => {
            m.attached = false;
            m.needs_reset = false;
            m.last_seq = 0;
        }
        Effect::State(k) => {
            let got: Value = serde_json::from_slice(&r.payload)
                .map_err(|e| TestCaseError::fail(format!("STATE reply is not JSON: {e}")))?;
            let env = m.batch.env(*k);
            for (key, value) in state::entries(env.snapshot()) {
                let want = match value {
                    StateValue::Scalar(x) => json!(x),
                    StateValue::Vector(v) => json!(v),
                };
                check!(got[key] == want, "STATE of env {k}: {key} = {} ≠ {want}", got[key]);
            }
        }
    }
    Ok(r)
}

fn text<H>(r: &RawReply<H>) -> String {
    String::from_utf8_lossy(&r.payload).into_owned()
}

/// Send one action message and check the reply against the model.
fn step(
    client: &mut Client,
    server: &Server,
    m: &mut Mirror,
    a: &Act,
) -> Result<(), TestCaseError> {
    let next = m.last_seq.wrapping_add(1);
    let seq = match a.seq {
        Seq::Next => next,
        Seq::Repeat => m.last_seq,
        Seq::Back(k) => m.last_seq.wrapping_sub(k),
        Seq::Ahead(k) => m.last_seq.wrapping_add(k),
        Seq::Any(x) => x,
    };
    let header = ActHeader {
        seq,
        n_envs: a.n_envs.unwrap_or(N as u32),
        act_dim: a.act_dim.unwrap_or(ACT_DIM as u32),
        flags: a.flags,
        reserved: a.reserved,
    };
    m.sent += 1;
    let r = client
        .raw_actions(0, header, &a.actions, LIMIT)
        .map_err(|e| TestCaseError::fail(format!("no reply to {header:?}: {e:?}")))?;
    let h = r.header;
    m.statuses[(h.status as usize).min(15)] += 1;
    check!(r.extra == 0, "{} extra replies to {header:?}", r.extra);
    check!(
        (h.seq, h.instance, h.n_envs) == (seq, server.instance, N as u32),
        "reply header {h:?} to {header:?}"
    );
    check!(h.status != status::INTERNAL, "INTERNAL (a server panic?) for {header:?}: {}", text(&r));
    let expect = if !m.attached {
        status::NOT_ATTACHED
    } else if seq != next {
        status::SEQUENCE
    } else {
        // a message with the right sequence number consumes it (§6)
        m.last_seq = seq;
        if header.n_envs as usize != N
            || header.act_dim as usize != ACT_DIM
            || a.actions.len() != N * ACT_DIM
        {
            status::MALFORMED
        } else if m.needs_reset {
            status::NEEDS_RESET
        } else if a.actions.iter().any(|x| !x.is_finite()) {
            status::ACTION
        } else {
            status::OK
        }
    };
    check!(h.status == expect, "{header:?}: status {} ({}), expected {expect}", h.status, text(&r));
    if h.status != status::OK {
        check!(!r.payload.is_empty(), "an error reply without a message");
        return Ok(());
    }
    m.batch
        .step(&a.actions, &mut m.buf.out())
        .map_err(|e| TestCaseError::fail(format!("mirror step: {e}")))?;
    let d = m.batch.obs_dim();
    let l = ObsLayout::new(N, d);
    check!(r.payload.len() == l.total && h.obs_dim as usize == d, "step reply layout {h:?}");
    check!(
        bits32(&f32s(&r.payload[l.obs..l.obs + N * d * 4])) == bits32(&m.buf.obs),
        "step observations differ from the in-process batch at message {}",
        m.sent
    );
    check!(
        bits64(&f64s(&r.payload[l.rewards..l.rewards + N * 8])) == bits64(&m.buf.rewards),
        "step rewards differ"
    );
    for (k, off) in l.flag_offsets().iter().enumerate() {
        let got: Vec<bool> = r.payload[*off..*off + N].iter().map(|&b| b != 0).collect();
        check!(got == m.buf.flags[k], "step flag {k} differs");
    }
    Ok(())
}

/// Start a case: a fresh session with the start configuration (kept if unchanged).
fn begin(client: &mut Client, server: &Server, m: &mut Mirror) -> Result<(), TestCaseError> {
    for (op, body, effect) in [
        (op::ATTACH, Vec::new(), Effect::Attach),
        (op::MAKE, bytes(&Spec::START.body()), Effect::Make(Some(Spec::START))),
    ] {
        let c = Ctl { op, request_id: 7, noise: (0, 0, 0, 0), body, effect: Some(effect) };
        control(client, server, m, &c)?;
    }
    Ok(())
}

fn env_number(name: &str) -> Option<u64> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

#[test]
fn ten_thousand_random_and_mutated_messages_each_get_one_right_reply_and_move_nothing() {
    let mut server = Server::start("fuzz", None, &[(0, 0, N)]);
    let client = Client::connect(server.options(), Box::new(|| false)).expect("connect");
    assert_eq!(client.num_envs(), N);
    let cases = env_number("AIFM_FUZZ_CASES").map_or(CASES, |c| c as u32);
    let rng = match env_number("AIFM_FUZZ_SEED") {
        Some(s) => {
            let mut seed = [0u8; 32];
            seed[..8].copy_from_slice(&s.to_le_bytes());
            TestRng::from_seed(RngAlgorithm::ChaCha, &seed)
        }
        None => TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    };
    let config = RunnerConfig {
        cases,
        failure_persistence: None,
        // each shrink step replays a case against the live server
        max_shrink_iters: 16,
        max_shrink_time: 30_000,
        ..RunnerConfig::default()
    };
    let mut runner = TestRunner::new_with_rng(config, rng);
    let state = RefCell::new((client, Mirror::new(Spec::START)));
    let result = runner.run(&prop::collection::vec(msg(), MESSAGES), |msgs| {
        let (client, m) = &mut *state.borrow_mut();
        begin(client, &server, m)?;
        for x in &msgs {
            m.fuzz += 1;
            match x {
                Msg::Ctl(c) => {
                    control(client, &server, m, c)?;
                }
                Msg::Act(a) => step(client, &server, m, a)?,
            }
        }
        Ok(())
    });
    let (mut client, m) = state.into_inner();
    match result {
        Err(TestError::Fail(why, msgs)) => {
            panic!("{why} (in a case of {} messages, after shrinking)", msgs.len())
        }
        Err(e @ TestError::Abort(_)) => panic!("{e}"),
        Ok(()) => {}
    }
    eprintln!(
        "fuzz: {} messages ({} random), replies by status {:?}",
        m.sent,
        m.fuzz,
        m.statuses.iter().enumerate().filter(|(_, &k)| k > 0).collect::<Vec<_>>()
    );
    assert!(m.fuzz >= 10_000 || cases < CASES, "only {} fuzz messages", m.fuzz);
    assert!(server.alive(), "the server exited");
    // every kind of reply was exercised
    for code in [status::OK, status::MALFORMED, status::UNKNOWN_OP, status::NOT_ATTACHED] {
        assert!(m.statuses[code as usize] > 0, "no reply with status {}", status::name(code));
    }
    for code in [status::SEQUENCE, status::NEEDS_RESET, status::CONFIG, status::ACTION] {
        assert!(m.statuses[code as usize] > 0, "no reply with status {}", status::name(code));
    }

    // afterwards: a well-formed session through the typed client, on a free-flight task
    // (trimmed once), bit for bit like the in-process env
    client.reconnect().expect("reconnect after the fuzz");
    let overrides = json!({"max_episode_steps": 25});
    client
        .make(&json!({"task": "cruise", "config": overrides, "autoreset_mode": "same_step"}))
        .expect("MAKE cruise");
    let cfg = EnvConfig::with_overrides(TaskKind::Cruise, overrides).unwrap();
    let mut local = BatchEnv::new(vec![cfg; N], 1, AutoresetMode::SameStep).unwrap();
    let d = local.obs_dim();
    let mut buf = BatchBuffers::new(N, d);
    let seeds: Vec<Option<u64>> = (0..N as u64).map(|i| Some(9 + i)).collect();
    let obs = client.reset(&seeds, None, None).unwrap();
    local.reset(&seeds, None, &mut buf.obs).unwrap();
    assert_eq!(bits32(&obs), bits32(&buf.obs));
    let mut ended = 0;
    for t in 0..60 {
        let a: Vec<f32> =
            (0..N * ACT_DIM).map(|k| (((t * 5 + k * 3) % 9) as f32 / 4.0 - 1.0) * 0.8).collect();
        let r = client.step(&a).unwrap();
        local.step(&a, &mut buf.out()).unwrap();
        assert_eq!(bits32(&r.obs().unwrap()), bits32(&buf.obs), "obs at step {t}");
        assert_eq!(bits64(&r.rewards), bits64(&buf.rewards), "rewards at step {t}");
        assert_eq!(r.flags, buf.flags.to_vec(), "flags at step {t}");
        if let Some((final_obs, _)) = &r.finals {
            ended += 1;
            assert_eq!(bits32(final_obs), bits32(&buf.final_obs), "final obs at step {t}");
        }
    }
    assert!(ended > 0, "no episode ended: the autoreset path was not covered");
    client.close(false);
    assert!(server.alive(), "the server exited");
}
