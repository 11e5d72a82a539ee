//! The batch equals single environments bit for bit, whatever N, the thread count or the
//! autoreset mode, across autoresets; bad input changes nothing.

mod common;

use aifm_core::batch::{AutoresetMode, BatchEnv};
use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::task::{TaskKind, MAX_METRICS};
use common::{hashed_action as action, Buffers};

/// Per-step observation rows and rewards.
type Rows = Vec<(Vec<f32>, Vec<f64>)>;

/// Run single envs by hand with the same autoreset logic; return per-step (obs, reward) rows.
fn singles(cfg: &EnvConfig, n: usize, seed: u64, steps: usize, mode: AutoresetMode) -> Rows {
    let proto = Env::new(cfg.clone()).unwrap();
    let d = proto.obs_dim();
    let mut envs: Vec<Env> = (0..n).map(|_| proto.clone()).collect();
    let mut obs = vec![0f32; n * d];
    let mut pending = vec![false; n];
    for (i, e) in envs.iter_mut().enumerate() {
        e.reset(Some(seed + i as u64), &ResetOptions::default(), &mut obs[i * d..(i + 1) * d])
            .unwrap();
    }
    let mut rows = vec![(obs.clone(), vec![0.0; n])];
    for t in 0..steps {
        let mut r = vec![0.0; n];
        for (i, e) in envs.iter_mut().enumerate() {
            let o = &mut obs[i * d..(i + 1) * d];
            if pending[i] {
                e.reset(None, &ResetOptions::default(), o).unwrap();
                pending[i] = false;
                continue;
            }
            let s = e.step(&action(i, t), o).unwrap();
            r[i] = s.reward;
            if s.done() {
                match mode {
                    AutoresetMode::SameStep => e.reset(None, &ResetOptions::default(), o).unwrap(),
                    _ => pending[i] = true,
                }
            }
        }
        rows.push((obs.clone(), r));
    }
    rows
}

fn batched(
    cfg: &EnvConfig,
    n: usize,
    threads: usize,
    seed: u64,
    steps: usize,
    mode: AutoresetMode,
) -> (Rows, usize) {
    let mut b = BatchEnv::new(vec![cfg.clone(); n], threads, mode).unwrap();
    let d = b.obs_dim();
    let mut buf = Buffers::new(n, d);
    let seeds: Vec<Option<u64>> = (0..n).map(|i| Some(seed + i as u64)).collect();
    b.reset(&seeds, None, &mut buf.obs).unwrap();
    let mut rows = vec![(buf.obs.clone(), vec![0.0; n])];
    let mut dones = 0;
    for t in 0..steps {
        let actions: Vec<f32> = (0..n).flat_map(|i| action(i, t)).collect();
        b.step(&actions, &mut buf.out()).unwrap();
        dones += buf.flags[3].iter().filter(|x| **x).count();
        rows.push((buf.obs.clone(), buf.rewards.clone()));
    }
    (rows, dones)
}

fn config(task: TaskKind, steps: usize) -> EnvConfig {
    let mut c = EnvConfig::for_task(task);
    c.max_episode_steps = steps;
    c
}

#[test]
fn batch_equals_single_for_every_size_thread_count_and_mode() {
    for (task, ep) in [(TaskKind::Heading, 17), (TaskKind::Tethered, 11)] {
        let cfg = config(task, ep);
        for mode in [AutoresetMode::SameStep, AutoresetMode::NextStep] {
            for n in [1usize, 7, 64] {
                let steps = if n == 64 { 40 } else { 60 };
                let reference = singles(&cfg, n, 100, steps, mode);
                for threads in [1usize, 2] {
                    let (rows, dones) = batched(&cfg, n, threads, 100, steps, mode);
                    assert!(dones >= n, "{task:?} {mode:?} n={n}: only {dones} episode ends");
                    for (t, (a, b)) in rows.iter().zip(&reference).enumerate() {
                        assert_eq!(
                            a.0, b.0,
                            "{task:?} {mode:?} n={n} threads={threads} obs at step {t}"
                        );
                        let (ra, rb): (Vec<u64>, Vec<u64>) = (
                            a.1.iter().map(|x| x.to_bits()).collect(),
                            b.1.iter().map(|x| x.to_bits()).collect(),
                        );
                        assert_eq!(
                            ra, rb,
                            "{task:?} {mode:?} n={n} threads={threads} rewards at step {t}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn same_step_reports_the_final_observation_and_metrics() {
    // threads = 1 steps inline on the calling thread, 2 on the pool
    for threads in [1, 2] {
        same_step_final_observation_and_metrics(threads);
    }
}

fn same_step_final_observation_and_metrics(threads: usize) {
    let cfg = config(TaskKind::Cruise, 5);
    let mut b = BatchEnv::new(vec![cfg.clone(); 3], threads, AutoresetMode::SameStep).unwrap();
    let mut single = Env::new(cfg).unwrap();
    let d = b.obs_dim();
    let mut buf = Buffers::new(3, d);
    b.reset(&[Some(4), Some(5), Some(6)], None, &mut buf.obs).unwrap();
    let mut so = vec![0f32; d];
    single.reset(Some(5), &ResetOptions::default(), &mut so).unwrap();
    let mut last = None;
    for t in 0..5 {
        let actions: Vec<f32> = (0..3).flat_map(|i| action(i, t)).collect();
        b.step(&actions, &mut buf.out()).unwrap();
        last = Some(single.step(&action(1, t), &mut so).unwrap());
    }
    let s = last.unwrap();
    assert!(s.truncated && buf.flags[1][1] && buf.flags[3][1]);
    assert_eq!(&buf.final_obs[d..2 * d], &so[..], "final observation of env 1");
    assert_eq!(buf.flags[4][1], s.is_success);
    assert_eq!(&buf.metrics[MAX_METRICS..2 * MAX_METRICS], &s.metrics[..]);
    // the row now holds the reset observation of the continued stream
    let mut fresh = so.clone();
    single.reset(None, &ResetOptions::default(), &mut fresh).unwrap();
    assert_eq!(&buf.obs[d..2 * d], &fresh[..]);
}

#[test]
fn bad_actions_and_buffers_change_nothing() {
    for threads in [1, 2] {
        bad_input_changes_nothing(threads);
    }
}

fn bad_input_changes_nothing(threads: usize) {
    let cfg = config(TaskKind::Heading, 100);
    let mut b = BatchEnv::new(vec![cfg.clone(); 4], threads, AutoresetMode::SameStep).unwrap();
    assert_eq!(b.threads(), threads);
    let d = b.obs_dim();
    let mut buf = Buffers::new(4, d);
    let seeds = [Some(1), Some(2), Some(3), Some(4)];
    assert!(b.step(&[0.0; 8], &mut buf.out()).is_err(), "step before reset");
    b.reset(&seeds, None, &mut buf.obs).unwrap();
    let before: Vec<_> = (0..4).map(|i| *b.env(i).snapshot()).collect();
    let mut bad = vec![0.1f32; 8];
    bad[5] = f32::NAN;
    let e = b.step(&bad, &mut buf.out()).unwrap_err().to_string();
    assert!(e.contains("env 2") && e.contains("not finite"), "{e}");
    assert!(b.step(&[0.0; 6], &mut buf.out()).unwrap_err().to_string().contains("expected 4 × 2"));
    assert!(b.reset(&seeds[..3], None, &mut buf.obs).is_err());
    assert!(b.reset(&seeds, Some(&[true, false]), &mut buf.obs).is_err());
    let after: Vec<_> = (0..4).map(|i| *b.env(i).snapshot()).collect();
    assert_eq!(before, after);
    // a masked reset touches only the selected rows
    b.step(&[0.2; 8], &mut buf.out()).unwrap();
    let row0 = buf.obs[..d].to_vec();
    b.reset(&[None, Some(9), None, None], Some(&[false, true, false, false]), &mut buf.obs)
        .unwrap();
    assert_eq!(&buf.obs[..d], &row0[..]);
    assert_eq!(b.env(1).elapsed_steps(), 0);
    assert_eq!(b.env(0).elapsed_steps(), 1);
}

#[test]
fn zero_threads_chooses_one_per_envs_per_thread_at_most_one_per_core() {
    use aifm_core::batch::{auto_threads, envs_per_thread};
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    for task in [TaskKind::Tethered, TaskKind::Cruise, TaskKind::Heading] {
        let k = envs_per_thread(task);
        assert_eq!(auto_threads(task, 1), 1);
        assert_eq!(auto_threads(task, k - 1), 1, "{task:?}: too little work for a pool");
        assert_eq!(auto_threads(task, 2 * k), 2.min(cores));
        assert_eq!(auto_threads(task, 1 << 20), cores);
    }
    assert!(envs_per_thread(TaskKind::Tethered) > envs_per_thread(TaskKind::Heading));
    let b =
        BatchEnv::new(vec![config(TaskKind::Heading, 5); 16], 0, AutoresetMode::NextStep).unwrap();
    assert_eq!(b.threads(), 1);
    let b =
        BatchEnv::new(vec![config(TaskKind::Heading, 5); 64], 0, AutoresetMode::NextStep).unwrap();
    assert_eq!(b.threads(), 2.min(cores));
}
