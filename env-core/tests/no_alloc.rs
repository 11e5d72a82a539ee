//! The step loop allocates nothing: `Env::reset`/`Env::step` and `BatchEnv::step` (with
//! autoresets, on one and two threads) run without a heap allocation once the env exists, for
//! every task, with and without the realism layer (sensor noise, bias and delay, actuator
//! delay, domain randomisation, turbulence and a gust).
//!
//! A counting global allocator counts the allocations of the thread under test (exact: other
//! threads, such as idle pool workers or the test harness, do not disturb it) and, for the
//! two-thread batch whose envs step on pool workers, of the whole process (bounded below one
//! allocation per step: rayon's work-stealing deques now and then resize their buffers).

// A counting `GlobalAlloc` needs `unsafe`; this test binary is the only place in the workspace
// that allows it, and it only forwards to the system allocator.
#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::SeqCst};

use aifm_core::batch::{AutoresetMode, BatchEnv};
use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::task::TaskKind;
use aifm_core::wind::{Gust, Turbulence};
use common::{hashed_action as action, Buffers};

struct Counting;

static ANYWHERE: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS_ANYWHERE: AtomicUsize = AtomicUsize::new(0);
/// The tests of this binary run one at a time: `allocations_anywhere` counts every thread's
/// allocations, so a test allocating beside it (cargo runs tests in parallel) would be counted.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
/// Bytes allocated (minus freed) by the thread under test while counting.
static BYTES_HERE: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // const-initialised, no destructor: reading them never allocates
    static HERE: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS_HERE: Cell<usize> = const { Cell::new(0) };
}

fn count(bytes: usize) {
    if ANYWHERE.load(SeqCst) {
        ALLOCATIONS_ANYWHERE.fetch_add(1, SeqCst);
    }
    let _ = HERE.try_with(|on| {
        if on.get() {
            let _ = ALLOCATIONS_HERE.try_with(|n| n.set(n.get() + 1));
            BYTES_HERE.fetch_add(bytes, SeqCst);
        }
    });
}

fn uncount(bytes: usize) {
    let _ = HERE.try_with(|on| {
        if on.get() {
            BYTES_HERE.fetch_sub(bytes, SeqCst);
        }
    });
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        uncount(layout.size());
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        uncount(layout.size());
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_here(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS_HERE.with(Cell::get);
    HERE.with(|on| on.set(true));
    f();
    HERE.with(|on| on.set(false));
    ALLOCATIONS_HERE.with(Cell::get) - before
}

/// Allocations made anywhere in the process while `f` runs.
fn allocations_anywhere(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS_ANYWHERE.load(SeqCst);
    ANYWHERE.store(true, SeqCst);
    f();
    ANYWHERE.store(false, SeqCst);
    ALLOCATIONS_ANYWHERE.load(SeqCst) - before
}

/// A task's defaults with short episodes; `realism` turns every source of randomness on (on
/// the v1 defaults: onboard sensors and estimator, servo play, the v1 randomisation ranges).
fn config(task: TaskKind, realism: bool) -> EnvConfig {
    let mut c = if realism { EnvConfig::for_version(task, 1) } else { EnvConfig::for_task(task) };
    c.max_episode_steps = 12;
    if realism {
        c.sensors.noise_scale = 1.0;
        c.sensors.bias_scale = 1.0;
        c.sensors.delay_steps = 2;
        c.actuator_delay_steps = 1;
        c.randomization.enabled = true;
        if task != TaskKind::Tethered {
            c.wind.steady_w = [0.5, -0.3, 0.0];
            c.wind.turbulence = Turbulence::Moderate;
            c.wind.gusts = vec![Gust {
                start_s: 0.05,
                duration_s: 0.1,
                amplitude_w: [0.0, 0.8, -0.4],
                ..Gust::default()
            }];
        }
    }
    c.validate().expect("valid test configuration");
    c
}

#[test]
fn reset_and_step_do_not_allocate() {
    let _serial = serial();
    let opts = ResetOptions::default();
    let mut checked = 0;
    // a dropped pool's threads exit in the background (and allocate while they do): keep every
    // batch alive until the end
    let mut keep = Vec::new();
    for task in TaskKind::ALL {
        for realism in [false, true] {
            let what = format!("{task:?}, realism {realism}");
            let cfg = config(task, realism);

            // one env: two whole episodes, each reset and every step counted
            let mut env = Env::new(cfg.clone()).unwrap();
            let mut obs = vec![0f32; env.obs_dim()];
            let mut ends = 0;
            let n = allocations_here(|| {
                for episode in 0..2u64 {
                    env.reset(Some(7 + episode), &opts, &mut obs).unwrap();
                    for t in 0..cfg.max_episode_steps {
                        let s = env.step(&action(0, t), &mut obs).unwrap();
                        if s.done() {
                            ends += 1;
                            break;
                        }
                    }
                }
            });
            assert_eq!(n, 0, "{what}: Env reset/step allocated {n} times");
            assert_eq!(ends, 2, "{what}: both episodes must end within the test");
            assert!(obs.iter().all(|x| x.is_finite()), "{what}: observation not finite");

            // a batch across autoresets: steps counted (the buffers are the caller's)
            for (threads, mode) in [
                (1, AutoresetMode::NextStep),
                (1, AutoresetMode::SameStep),
                (2, AutoresetMode::NextStep),
                (2, AutoresetMode::SameStep),
            ] {
                let nenv = 5;
                let mut b = BatchEnv::new(vec![cfg.clone(); nenv], threads, mode).unwrap();
                let mut buf = Buffers::new(nenv, b.obs_dim());
                let seeds: Vec<Option<u64>> = (0..nenv as u64).map(|i| Some(3 + i)).collect();
                b.reset(&seeds, None, &mut buf.obs).unwrap();
                let steps = 3 * cfg.max_episode_steps;
                let actions: Vec<Vec<f32>> =
                    (0..steps).map(|t| (0..nenv).flat_map(|i| action(i, t)).collect()).collect();
                // rayon's workers allocate their own state on first use: warm the pool up
                for a in &actions[..steps / 3] {
                    b.step(a, &mut buf.out()).unwrap();
                }
                let mut ends = 0;
                let counted = &actions[steps / 3..];
                let measure = if threads == 1 { allocations_here } else { allocations_anywhere };
                let n = measure(&mut || {
                    for a in counted {
                        b.step(a, &mut buf.out()).unwrap();
                        ends += buf.flags[3].iter().filter(|d| **d).count();
                    }
                });
                assert!(ends >= nenv, "{what}: the batch must autoreset within the test");
                if threads == 1 {
                    assert_eq!(n, 0, "{what}: batch step ({mode:?}) allocated {n} times");
                } else {
                    // rayon's deques (not aifm) now and then resize (observed: 0–6 in these
                    // 24 steps); one per step (24) or per env step (120) would be ours, so the
                    // bound is strictly below one per step
                    assert!(
                        n < counted.len(),
                        "{what}: batch step ({threads} threads, {mode:?}) allocated {n} times \
                         in {} steps",
                        counted.len()
                    );
                }
                keep.push(b);
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 2 * TaskKind::ALL.len());
}

/// Heap bytes `f` leaves allocated on this thread (allocated minus freed).
fn bytes_here<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = BYTES_HERE.load(SeqCst);
    HERE.with(|on| on.set(true));
    let r = f();
    HERE.with(|on| on.set(false));
    (r, BYTES_HERE.load(SeqCst).wrapping_sub(before))
}

#[test]
fn memory_per_env_is_stated_and_bounded() {
    let _serial = serial();
    // an env's memory: its inline size plus the heap a copy of it holds (an env's clone
    // allocates exactly its containers; the configuration and the nominal parameters are
    // shared by the clones, as a batch of identical configurations shares them)
    let opts = ResetOptions::default();
    let shared =
        std::mem::size_of::<EnvConfig>() + std::mem::size_of::<aifm_core::params::Params>();
    println!("shared by the envs of one configuration: {shared} B (EnvConfig and nominal Params)");
    for task in [TaskKind::Tethered, TaskKind::Cruise, TaskKind::Heading] {
        for realism in [false, true] {
            let mut env = Env::new(config(task, realism)).unwrap();
            let mut obs = vec![0f32; env.obs_dim()];
            env.reset(Some(1), &opts, &mut obs).unwrap();
            env.step(&action(0, 0), &mut obs).unwrap();
            let (copy, heap) = bytes_here(|| env.clone());
            let inline = std::mem::size_of::<Env>();
            let total = inline + heap;
            println!(
                "memory per env, {task:?} realism {realism}: {inline} B inline + {heap} B heap = {total} B ({:.2} KiB)",
                total as f64 / 1024.0
            );
            // measured: 5.2-5.7 KiB on the v0 defaults, 8.8 KiB with every realism source on
            // (v1 sensors and estimator, moderate turbulence, a gust), plus the 2.5 KiB of
            // configuration shared per batch; 7.7-8.1 and 11.3 KiB when every env held its
            // own configuration (EnvConfig 1792 B with every task's section, Params 768 B)
            let bound = if realism { 9 * 1024 + 256 } else { 6 * 1024 };
            assert!(total <= bound, "{task:?} realism {realism}: {total} B per env");
            drop(copy);
        }
    }
}

#[test]
fn async_send_and_recv_do_not_allocate() {
    let _serial = serial();
    use aifm_core::async_batch::AsyncBatchEnv;
    let cfg = config(TaskKind::Heading, true);
    let (n, b) = (6, 3);
    let mut a = AsyncBatchEnv::new(vec![cfg.clone(); n], 2, AutoresetMode::SameStep, b).unwrap();
    let mut buf = Buffers::new(b, a.obs_dim());
    let mut ids = vec![0usize; b];
    let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
    a.async_reset(&seeds).unwrap();
    let acts = vec![0.1f32; 2 * b];
    let round = |a: &mut AsyncBatchEnv, buf: &mut Buffers, ids: &mut Vec<usize>| {
        a.recv(ids, &mut buf.out()).unwrap();
        a.send(&acts, ids).unwrap();
    };
    // the channels' wakers and the workers' thread-locals are set up on first use
    for _ in 0..12 {
        round(&mut a, &mut buf, &mut ids);
    }
    let rounds = 3 * cfg.max_episode_steps;
    let mut ends = 0;
    let k = allocations_anywhere(|| {
        for _ in 0..rounds {
            round(&mut a, &mut buf, &mut ids);
            ends += buf.flags[3].iter().filter(|d| **d).count();
        }
    });
    assert!(ends >= n, "the envs must autoreset within the test ({ends})");
    // the std channels' waiter lists (not aifm) now and then grow when several threads block
    // at once (observed: 0-3 in 36 rounds under load); one per round or per episode end (7)
    // would be ours
    println!("async send/recv: {k} allocations in {rounds} rounds ({ends} episode ends)");
    assert!(k < ends, "async send/recv allocated {k} times in {rounds} rounds");
}
