//! `aifm_shm::client` against a live `aifm-server` process, without Python: attach, parity of
//! reset and step with an in-process `BatchEnv` bit for bit, refusal of bad requests, and a
//! dead server detected within the liveness timeout.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aifm_core::rl::batch::{AutoresetMode, BatchBuffers, BatchEnv};
use aifm_core::rl::env::EnvConfig;
use aifm_core::rl::task::TaskKind;
use aifm_shm::client::{Client, ClientError, Options};
use aifm_shm::protocol::{status, Domain};
use common::{bits32, bits64, Server};
use serde_json::json;

/// Deterministic actions of step `t` for `n` envs (a sweep through the action box).
fn actions(t: usize, n: usize) -> Vec<f32> {
    (0..n * 2).map(|k| (((t * 7 + k * 3) % 11) as f32 / 5.0 - 1.0) * 0.9).collect()
}

#[test]
fn two_shards_reset_and_step_bit_for_bit_like_an_in_process_batch() {
    let n = 5;
    let server = Server::start("parity", Some("AIFM/Tethered-v0"), &[(0, 0, 3), (1, 3, 2)]);
    let mut client = server.connect();
    assert_eq!((client.num_envs(), client.shards()), (n, vec![0, 1]));
    let cfg = EnvConfig::for_task(TaskKind::Tethered);
    let mut local = BatchEnv::new(vec![cfg; n], 1, AutoresetMode::NextStep).unwrap();
    let d = local.obs_dim();
    assert_eq!(client.obs_dim(), d);
    let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(100 + i)).collect();
    let remote_obs = client.reset(&seeds, None, None).unwrap();
    let mut buf = BatchBuffers::new(n, d);
    local.reset(&seeds, None, &mut buf.obs).unwrap();
    assert_eq!(bits32(&remote_obs), bits32(&buf.obs));
    // long enough for episodes to end and autoreset (the tethered task has 500 steps)
    let steps = 520;
    let mut ended = 0;
    for t in 0..steps {
        let a = actions(t, n);
        let r = client.step(&a).unwrap();
        local.step(&a, &mut buf.out()).unwrap();
        assert_eq!(bits32(&r.obs().unwrap()), bits32(&buf.obs), "obs at step {t}");
        assert_eq!(bits64(&r.rewards), bits64(&buf.rewards), "rewards at step {t}");
        for (k, f) in r.flags.iter().enumerate() {
            assert_eq!(f, &buf.flags[k], "flag {k} at step {t}");
        }
        let nt = r.n_terms;
        let local_terms: Vec<f64> =
            buf.terms.chunks(buf.terms.len() / n).flat_map(|row| row[..nt].to_vec()).collect();
        assert_eq!(bits64(&r.terms), bits64(&local_terms), "terms at step {t}");
        if buf.done().iter().any(|&x| x) {
            ended += 1;
            assert!(r.finals.is_some(), "final observations at step {t}");
        }
    }
    assert!(ended > 0, "no episode ended in {steps} steps: the autoreset path was not covered");
    let state: serde_json::Value = serde_json::from_str(&client.state_json(4).unwrap()).unwrap();
    assert!(state["crank_angle_rad"].as_f64().unwrap().is_finite());
    client.close(true);
}

#[test]
fn bad_requests_are_refused_and_leave_the_client_usable() {
    let server = Server::start("refuse", Some("AIFM/Tethered-v0"), &[(0, 0, 2)]);
    let mut client = server.connect();
    // stepping before the first reset: the server refuses (the envs did not move)
    match client.step(&actions(0, 2)) {
        Err(ClientError::Status(code, m)) => {
            assert_eq!(code, status::NEEDS_RESET, "{m}");
        }
        other => panic!("step before reset: {:?}", other.err()),
    }
    let err = client.reset(&[Some(1)], None, None).unwrap_err();
    assert!(matches!(err, ClientError::Status(status::ACTION, _)), "{err:?}");
    let err = client.step(&[0.0; 3]).unwrap_err();
    assert!(matches!(err, ClientError::Status(status::ACTION, _)), "{err:?}");
    let err = client.make(&json!({"task": "nope"})).unwrap_err();
    assert!(
        matches!(&err, ClientError::Status(status::CONFIG, m) if m.contains("nope")),
        "{err:?}"
    );
    let err = client.make(&json!({"config": {"control_rate_hz": -1.0}})).unwrap_err();
    assert!(matches!(err, ClientError::Status(status::CONFIG, _)), "{err:?}");
    let err = client.state_json(2).unwrap_err();
    assert!(matches!(err, ClientError::Status(status::CONFIG, _)), "{err:?}");
    assert_eq!(client.broken(), None);
    // a failed MAKE kept the envs: the batch still resets and steps
    client.reset(&[Some(1), Some(2)], None, None).unwrap();
    let r = client.step(&actions(1, 2)).unwrap();
    assert!(r.rewards.iter().all(|x| x.is_finite()));
    // a second learner is refused the taken shard
    match Client::connect(server.options(), Box::new(|| false)) {
        Err(ClientError::Busy(m)) => assert!(m.contains("in use"), "{m}"),
        other => panic!("second client: {:?}", other.err()),
    }
}

#[test]
fn a_killed_server_is_reported_gone_within_the_liveness_timeout() {
    let mut server = Server::start("death", Some("AIFM/Cruise-v0"), &[(0, 0, 1)]);
    let mut client = server.connect();
    client.reset(&[Some(3)], None, None).unwrap();
    client.step(&actions(0, 1)).unwrap();
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    let t0 = Instant::now();
    let err = client.step(&actions(1, 1)).expect_err("a step on a dead server");
    assert!(matches!(err, ClientError::Gone(_)), "{err:?}");
    assert!(t0.elapsed() < Duration::from_secs(10), "took {:?}", t0.elapsed());
    assert!(client.broken().is_some());
}

#[test]
fn a_stopped_server_ends_a_wait_by_the_interrupt_check_or_the_timeout_and_survives_sigcont() {
    let mut server = Server::start("stopped", Some("AIFM/Tethered-v0"), &[(0, 0, 1)]);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let mut o = server.options();
    o.step_timeout = Duration::from_secs(1);
    let mut client = Client::connect(o, Box::new(move || flag.load(Ordering::Relaxed))).unwrap();
    client.reset(&[Some(3)], None, None).unwrap();
    let pid = server.child.id().to_string();
    let signal = |sig: &str| {
        let ok = Command::new("kill").args([sig, &pid]).status().unwrap().success();
        assert!(ok, "kill {sig} {pid}");
    };
    signal("-STOP");
    stop.store(true, Ordering::Relaxed);
    let err = client.step(&actions(0, 1)).expect_err("a step on a stopped server");
    assert!(matches!(err, ClientError::Interrupted), "{err:?}");
    // the connection is broken until the next reset reconnects
    assert!(client.broken().is_some());
    stop.store(false, Ordering::Relaxed);
    let mut o = server.options();
    o.step_timeout = Duration::from_millis(500);
    o.connect_timeout = Duration::from_millis(500);
    signal("-CONT");
    let mut other = Client::connect(o, Box::new(|| false));
    // the first client still holds the shard: a second one is busy
    assert!(
        matches!(other.as_ref().err(), Some(ClientError::Busy(_))),
        "{:?}",
        other.as_ref().err()
    );
    drop(client);
    other = Client::connect(server.options(), Box::new(|| false));
    let mut c = other.expect("attach after the first client left");
    c.reset(&[Some(3)], None, None).unwrap();
    signal("-STOP");
    let err = c.step(&actions(0, 1)).expect_err("a step on a stopped server");
    signal("-CONT");
    assert!(matches!(err, ClientError::Timeout(_)), "{err:?}");
    // the SIGCONTs did not end the server (it served the second client), SIGTERM does, cleanly
    drop(c);
    signal("-TERM");
    let t0 = Instant::now();
    loop {
        match server.child.try_wait().unwrap() {
            Some(st) => break assert!(st.success(), "exit status after SIGTERM: {st:?}"),
            None if t0.elapsed() > Duration::from_secs(10) => panic!("SIGTERM did not end it"),
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

#[test]
fn an_unknown_run_is_gone_and_a_bad_run_id_refused() {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("shm-none");
    let domain = Domain { root: root.clone(), prefix: "tnone_".into() };
    let mut o = Options::new(domain.clone(), "nobody-serves-this");
    o.connect_timeout = Duration::from_millis(200);
    assert!(matches!(Client::connect(o, Box::new(|| false)), Err(ClientError::Gone(_))));
    let o = Options::new(domain, "bad run id");
    assert!(matches!(
        Client::connect(o, Box::new(|| false)),
        Err(ClientError::Status(status::CONFIG, _))
    ));
    let _ = std::fs::remove_dir_all(root);
}
