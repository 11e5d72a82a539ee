//! The asynchronous batch (EnvPool's `send`/`recv`) gives every env the bits the synchronous
//! batch gives it for the same seed and action sequence, whatever the arrival order, the
//! thread count, the batch size or the autoreset mode; a call that breaks the protocol is
//! refused by name and changes nothing.

mod common;

use aifm_core::async_batch::{AsyncBatchEnv, AsyncError};
use aifm_core::batch::{AutoresetMode, BatchEnv};
use aifm_core::env::EnvConfig;
use aifm_core::task::{TaskKind, MAX_METRICS, MAX_TERMS};
use common::{hashed_action as action, Buffers};

/// One env's result of one step (or reset): obs, reward and flag bits, terms, and where the
/// episode ended its final observation and metrics.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    obs: Vec<u32>,
    reward: u64,
    flags: [bool; 6],
    terms: Vec<u64>,
    fin: Option<(Vec<u32>, Vec<u64>)>,
}

fn row(b: &Buffers, k: usize, d: usize) -> Row {
    let flags = std::array::from_fn(|f| b.flags[f][k]);
    let bits32 = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let bits64 = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    Row {
        obs: bits32(&b.obs[k * d..(k + 1) * d]),
        reward: b.rewards[k].to_bits(),
        flags,
        terms: bits64(&b.terms[k * MAX_TERMS..(k + 1) * MAX_TERMS]),
        fin: b.flags[3][k].then(|| {
            (
                bits32(&b.final_obs[k * d..(k + 1) * d]),
                bits64(&b.metrics[k * MAX_METRICS..(k + 1) * MAX_METRICS]),
            )
        }),
    }
}

/// Per env: the reset row, then one row per step of the synchronous batch.
fn synchronous(cfg: &EnvConfig, n: usize, steps: usize, mode: AutoresetMode) -> Vec<Vec<Row>> {
    let mut b = BatchEnv::new(vec![cfg.clone(); n], 1, mode).unwrap();
    let d = b.obs_dim();
    let mut buf = Buffers::new(n, d);
    let seeds: Vec<Option<u64>> = (0..n).map(|i| Some(50 + i as u64)).collect();
    b.reset(&seeds, None, &mut buf.obs).unwrap();
    let mut rows: Vec<Vec<Row>> = (0..n)
        .map(|i| {
            let mut r = row(&buf, i, d);
            r.reward = 0f64.to_bits();
            r.flags = [false; 6];
            r.terms = vec![0; MAX_TERMS];
            vec![r]
        })
        .collect();
    for t in 0..steps {
        let actions: Vec<f32> = (0..n).flat_map(|i| action(i, t)).collect();
        buf.metrics.fill(0.0);
        b.step(&actions, &mut buf.out()).unwrap();
        for (i, r) in rows.iter_mut().enumerate() {
            r.push(row(&buf, i, d));
        }
    }
    rows
}

/// Per env: the rows `recv` returned, driving the envs EnvPool's way (send back what came
/// back), with `hold` envs of every received batch held back for one round and the batch sent
/// in a rotated order, so envs fall out of step with each other and arrive in mixed orders.
fn asynchronous(
    cfg: &EnvConfig,
    n: usize,
    batch: usize,
    threads: usize,
    steps: usize,
    mode: AutoresetMode,
) -> (Vec<Vec<Row>>, Vec<Vec<usize>>) {
    let mut a = AsyncBatchEnv::new(vec![cfg.clone(); n], threads, mode, batch).unwrap();
    assert_eq!((a.len(), a.batch_size(), a.threads()), (n, batch, threads));
    let d = a.obs_dim();
    let mut buf = Buffers::new(batch, d);
    let mut ids = vec![0usize; batch];
    let seeds: Vec<Option<u64>> = (0..n).map(|i| Some(50 + i as u64)).collect();
    a.async_reset(&seeds).unwrap();
    let mut rows: Vec<Vec<Row>> = vec![Vec::new(); n];
    let mut orders = Vec::new();
    let mut held: Vec<usize> = Vec::new();
    let mut round = 0usize;
    while rows.iter().any(|r| r.len() <= steps) {
        if a.in_flight() < batch {
            // everything left is held back: send it now
            let send: Vec<usize> = std::mem::take(&mut held);
            let acts: Vec<f32> = send.iter().flat_map(|&i| action(i, rows[i].len() - 1)).collect();
            a.send(&acts, &send).unwrap();
        }
        a.recv(&mut ids, &mut buf.out()).unwrap();
        orders.push(ids.clone());
        for (k, &i) in ids.iter().enumerate() {
            rows[i].push(row(&buf, k, d));
        }
        // hold back one env every other round, release last round's
        let mut send: Vec<usize> = std::mem::take(&mut held);
        let mut got = ids.clone();
        got.rotate_left(round % batch);
        if round.is_multiple_of(2) && got.len() > 1 {
            held.push(got.pop().unwrap());
        }
        send.extend(got);
        // the action of an env's k-th step is action(i, k)
        let acts: Vec<f32> = send.iter().flat_map(|&i| action(i, rows[i].len() - 1)).collect();
        a.send(&acts, &send).unwrap();
        round += 1;
    }
    (rows, orders)
}

fn config(task: TaskKind, steps: usize) -> EnvConfig {
    let mut c = EnvConfig::for_task(task);
    c.max_episode_steps = steps;
    c
}

#[test]
fn async_results_equal_the_synchronous_batch_whatever_the_arrival_order() {
    let steps = 24;
    for (task, ep) in [(TaskKind::Heading, 7), (TaskKind::Tethered, 5)] {
        let cfg = config(task, ep);
        for mode in [AutoresetMode::SameStep, AutoresetMode::NextStep] {
            let n = 6;
            let reference = synchronous(&cfg, n, steps, mode);
            for (batch, threads) in [(2, 1), (3, 2), (5, 2), (6, 2)] {
                let (rows, orders) = asynchronous(&cfg, n, batch, threads, steps, mode);
                let mut dones = 0;
                for i in 0..n {
                    for (k, (a, b)) in rows[i].iter().zip(&reference[i]).take(steps + 1).enumerate()
                    {
                        assert_eq!(
                            a, b,
                            "{task:?} {mode:?} batch {batch} threads {threads}: env {i}, step {k}"
                        );
                        dones += usize::from(a.flags[3]);
                    }
                }
                assert!(dones >= n, "{task:?} {mode:?}: only {dones} episode ends");
                // the envs did not arrive in lock step: some batch is not in id order
                let mixed = orders.iter().any(|o| o.windows(2).any(|w| w[0] > w[1]));
                assert!(mixed || batch == n, "{task:?} batch {batch}: orders {orders:?}");
            }
        }
    }
}

#[test]
fn protocol_errors_are_refused_and_change_nothing() {
    let cfg = config(TaskKind::Heading, 100);
    let n = 4;
    let reference = synchronous(&cfg, n, 3, AutoresetMode::SameStep);
    let mut a = AsyncBatchEnv::new(vec![cfg.clone(); n], 2, AutoresetMode::SameStep, 2).unwrap();
    let d = a.obs_dim();
    let mut buf = Buffers::new(2, d);
    let mut ids = vec![0usize; 2];
    let err = |r: Result<(), AsyncError>| r.unwrap_err().to_string();
    // batch size 0 or > N
    for b in [0, 5] {
        let e = AsyncBatchEnv::new(vec![cfg.clone(); n], 1, AutoresetMode::SameStep, b);
        assert!(e.unwrap_err().to_string().contains("batch_size"));
    }
    assert!(err(a.send(&[0.0; 2], &[0])).contains("async_reset"), "send before reset");
    assert!(err(a.recv(&mut ids, &mut buf.out())).contains("in flight"), "recv before reset");
    let seeds: Vec<Option<u64>> = (0..n).map(|i| Some(50 + i as u64)).collect();
    a.async_reset(&seeds).unwrap();
    assert!(err(a.async_reset(&seeds)).contains("in flight"));
    assert!(err(a.send(&[0.0; 2], &[1])).contains("env_id 1"), "send to an env in flight");
    let mut got = Vec::new();
    for _ in 0..2 {
        a.recv(&mut ids, &mut buf.out()).unwrap();
        for (k, &i) in ids.iter().enumerate() {
            assert_eq!(row(&buf, k, d).obs, reference[i][0].obs, "reset obs of env {i}");
            got.push(i);
        }
    }
    got.sort_unstable();
    assert_eq!(got, vec![0, 1, 2, 3]);
    assert!(err(a.recv(&mut ids, &mut buf.out())).contains("only 0 are in flight"));
    // bad ids and actions: refused, nothing sent
    assert!(err(a.send(&[0.0; 4], &[1, 4])).contains("env_id 4 is not an env"));
    assert!(err(a.send(&[0.0; 4], &[2, 2])).contains("env_id 2 appears more than once"));
    assert!(err(a.send(&[0.0; 2], &[0, 1])).contains("expected 2 env ids"));
    assert!(err(a.send(&[0.0, f32::NAN], &[3])).contains("env_id 3"));
    assert_eq!(a.in_flight(), 0);
    // the refused calls moved nothing: every env's next step is the synchronous step 1
    let all = [3usize, 0, 2, 1];
    let acts: Vec<f32> = all.iter().flat_map(|&i| action(i, 0)).collect();
    a.send(&acts, &all).unwrap();
    assert!(err(a.send(&action(0, 1), &[0])).contains("env_id 0"), "send while not recv'd");
    for _ in 0..2 {
        a.recv(&mut ids, &mut buf.out()).unwrap();
        for (k, &i) in ids.iter().enumerate() {
            assert_eq!(row(&buf, k, d), reference[i][1], "env {i} after refused calls");
        }
    }
    // a wrongly sized output is refused before waiting
    let mut small = Buffers::new(1, d);
    assert!(a.recv(&mut ids[..1], &mut small.out()).is_err());
}
