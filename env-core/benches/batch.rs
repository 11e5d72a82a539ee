//! Criterion benchmarks of `BatchEnv::step`: the per-step latency of a batch of free-flight
//! (cruise) environments, for N = 1 and N = 256, on one thread (stepped inline on the calling
//! thread) and on two pool threads.
#![allow(missing_docs)]

use aifm_core::batch::{AutoresetMode, BatchBuffers, BatchEnv};
use aifm_core::env::{EnvConfig, ACTION_DIM};
use aifm_core::task::TaskKind;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn batch_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch step (cruise, SameStep)");
    for (n, threads) in [(1usize, 1usize), (1, 2), (256, 1), (256, 2)] {
        let cfg = EnvConfig::for_task(TaskKind::Cruise);
        let mut b = BatchEnv::new(vec![cfg; n], threads, AutoresetMode::SameStep).unwrap();
        let mut buf = BatchBuffers::new(n, b.obs_dim());
        let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
        b.reset(&seeds, None, &mut buf.obs).unwrap();
        let actions = vec![0f32; n * ACTION_DIM];
        g.bench_function(BenchmarkId::new(format!("threads={threads}"), n), |bench| {
            bench.iter(|| {
                b.step(&actions, &mut buf.out()).unwrap();
            })
        });
    }
    g.finish();
}

criterion_group!(benches, batch_step);
criterion_main!(benches);
