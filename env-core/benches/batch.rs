//! Criterion benchmarks of `BatchEnv::step`: the per-step latency of a batch of free-flight
//! (cruise) environments, for N = 1 and N = 256, on one thread (stepped inline on the calling
//! thread) and on two pool threads.
#![allow(missing_docs)]

use aifm_core::batch::{AutoresetMode, BatchEnv, BatchOut};
use aifm_core::env::{EnvConfig, ACTION_DIM};
use aifm_core::task::{TaskKind, MAX_METRICS, MAX_TERMS};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn batch_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch step (cruise, SameStep)");
    for (n, threads) in [(1usize, 1usize), (1, 2), (256, 1), (256, 2)] {
        let cfg = EnvConfig::for_task(TaskKind::Cruise);
        let mut b = BatchEnv::new(vec![cfg; n], threads, AutoresetMode::SameStep).unwrap();
        let d = b.obs_dim();
        let (mut obs, mut final_obs) = (vec![0f32; n * d], vec![0f32; n * d]);
        let mut rewards = vec![0f64; n];
        let mut flags: [Vec<bool>; 7] = std::array::from_fn(|_| vec![false; n]);
        let (mut terms, mut metrics) = (vec![0f64; n * MAX_TERMS], vec![0f64; n * MAX_METRICS]);
        let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
        b.reset(&seeds, None, &mut obs).unwrap();
        let actions = vec![0f32; n * ACTION_DIM];
        g.bench_function(BenchmarkId::new(format!("threads={threads}"), n), |bench| {
            bench.iter(|| {
                let [te, tr, dv, dn, su, wr, _] = &mut flags;
                let mut out = BatchOut {
                    obs: &mut obs,
                    rewards: &mut rewards,
                    terminated: te,
                    truncated: tr,
                    diverged: dv,
                    done: dn,
                    is_success: su,
                    final_obs: &mut final_obs,
                    terms: &mut terms,
                    metrics: &mut metrics,
                    was_reset: wr,
                };
                b.step(&actions, &mut out).unwrap();
            })
        });
    }
    g.finish();
}

criterion_group!(benches, batch_step);
criterion_main!(benches);
