//! Golden digests of free flight: the cruise and heading tasks through `Env` and `BatchEnv`.
//!
//! Each task runs its defaults (`EnvConfig::for_task`, full 6-DOF vehicle) with every random
//! stream on: sensor noise and bias (`noise_scale = bias_scale = 1`; off by default) and light
//! turbulence (cruise's default; heading's default is calm), heading also with 1-step
//! observation and actuator delays and domain randomisation (inertia range 3 %: the default
//! 10 % can break the triangle inequality of the nominal inertia and fail the reset). Episodes
//! are cut to [`EPISODE_STEPS`] control steps so that [`STEPS`] steps see truncations and
//! resets that continue the seeded stream. [`N`] envs (seeds `SEED + k`) each follow policy
//! `k` of [`policy`]: random, feedback, roll and pitch pumped up (crashes: terminations),
//! bang-bang offset at full throttle, feedback plus noise. Heading adds two episodes with an
//! explicit target of ±3.12 rad flown the long way round ([`long_way_turns`]).
//!
//! Every observation (`f32::to_bits`), reward, reward term, flag (terminated, truncated,
//! diverged, is_success), end-of-episode metric (`f64::to_bits`), and after each step (after
//! the reset where the episode ended) the plant state of `Env::snapshot()` and the word
//! position of the env's random stream are hashed with FNV-1a 64 (little-endian bytes), one
//! hash per env (and long-way episode). These, folded into one per task, must match
//! `tests/golden/{cruise,heading}.digest`, and a `BatchEnv` of the same N envs (same-step
//! autoreset, 1 and 2 threads) must give each env's hash exactly. Physics, turbulence and task
//! bookkeeping are pinned to the last bit of f64; sensor noise and bias reach the outputs only
//! through the f32 observations, so they are pinned at f32 resolution (and through the
//! feedback policies, whose actions read the observations).
//!
//! Regenerate with `AIFM_BLESS=1 cargo test --release -p aifm-core --test golden_flight` (part
//! of `make golden`) and commit the digests with the reason; like the tethered digest they do
//! not depend on the machine or libm (`make determinism`; `docs/architecture.md`,
//! "Determinism domain").

mod common;

use aifm_core::batch::{AutoresetMode, BatchEnv};
use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::realism::SensorConfig;
use aifm_core::task::{TaskKind, MAX_METRICS, MAX_TERMS};
use aifm_core::wind::Turbulence;
use common::{check_golden, hashed_action, Buffers, Fnv1a};

/// Envs (and policies) per task.
const N: usize = 5;
/// Control steps of each env.
const STEPS: usize = 160;
/// Time limit of an episode [control steps].
const EPISODE_STEPS: usize = 75;
/// Time limit of the long-way-round heading episodes [control steps].
const LONG_WAY_STEPS: usize = 250;
/// Seed of env 0.
const SEED: u64 = 2024;

fn golden(task: TaskKind) -> String {
    format!("{}/tests/golden/{}.digest", env!("CARGO_MANIFEST_DIR"), task.name())
}

fn config(task: TaskKind) -> EnvConfig {
    let mut c = EnvConfig::for_task(task);
    c.max_episode_steps = EPISODE_STEPS;
    c.sensors = SensorConfig { noise_scale: 1.0, bias_scale: 1.0, ..c.sensors };
    c.wind.turbulence = Turbulence::Light;
    if task == TaskKind::Cruise {
        // the v0 drive (ideal ESC that brakes at duty 0, instant duty): the pumped policy's
        // throttle flips crash it within the run, which the v1 drivetrain's coasting ESC does
        // not; Heading covers the v1 drivetrain
        c.params.motor = aifm_core::params::Motor::v0();
    }
    if task == TaskKind::Heading {
        c.sensors.delay_steps = 1;
        c.actuator_delay_steps = 1;
        c.randomization.enabled = true;
        c.randomization.inertia = 0.03;
    }
    c
}

/// Observation indices the feedback policies read.
struct Layout {
    altitude_error: usize,
    climb_rate: usize,
    roll: usize,
    pitch_rate: usize,
    heading_error: Option<usize>,
}

impl Layout {
    fn of(env: &Env) -> Self {
        let at = |name: &str| env.obs_fields().iter().position(|f| f.name == name);
        let need = |name: &str| at(name).unwrap_or_else(|| panic!("no observation {name:?}"));
        Self {
            altitude_error: need("altitude_error"),
            climb_rate: need("climb_rate"),
            roll: need("roll"),
            pitch_rate: need("pitch_rate"),
            heading_error: at("heading_error"),
        }
    }

    /// Throttle action holding the altitude about the trim action `u0`.
    fn hold_altitude(&self, o: &[f32], u0: f32) -> f32 {
        (u0 - 0.3 * o[self.altitude_error] - 0.3 * o[self.climb_rate]).clamp(-1.0, 1.0)
    }
}

/// Action of policy `k` at step `t` from observation `o`; `u0` is the trim throttle action.
fn policy(k: usize, t: usize, o: &[f32], l: &Layout, u0: f32) -> [f32; 2] {
    let [ra, rb] = hashed_action(k, t);
    let turn = l.heading_error.map_or(0.0, |i| 1.5 * o[i]);
    let feedback = [(turn - 1.2 * o[l.roll]).clamp(-1.0, 1.0), l.hold_altitude(o, u0)];
    match k % 5 {
        0 => [ra, rb],
        1 => feedback,
        // roll and pitch pumped up: crashes within about 25 (cruise) or 65 (heading) steps
        2 => [-o[l.roll].signum(), o[l.pitch_rate].signum()],
        3 => [if (t / 10).is_multiple_of(2) { 1.0 } else { -1.0 }, 1.0],
        _ => [feedback[0] + 0.3 * ra, feedback[1] + 0.3 * rb],
    }
}

/// Plant state of the env's snapshot and the position of its random stream (the number of
/// draws so far).
fn hash_env(h: &mut Fnv1a, env: &Env) {
    h.bytes(&env.rng_state().1.to_le_bytes());
    let s = env.snapshot();
    let m = &s.mean;
    for x in s.position_w.iter().chain(&s.velocity_w).chain(&s.air_velocity_b).chain(&s.rates_b) {
        h.f64(*x);
    }
    for x in [s.time, s.airspeed, s.alpha, s.beta, s.roll, s.pitch, s.heading, s.crank_angle] {
        h.f64(x);
    }
    for x in [s.crank_rate, s.offset, s.offset_cmd, s.throttle, s.current, s.energy] {
        h.f64(x);
    }
    for x in [m.climb_rate, m.airspeed, m.roll, m.pitch, m.yaw_rate, m.yaw_moment, m.frequency] {
        h.f64(x);
    }
}

fn hash_obs(h: &mut Fnv1a, o: &[f32]) {
    o.iter().for_each(|x| h.f32(*x));
}

/// One step as both drivers report it: the step's observation, reward, terms and flags
/// [terminated, truncated, diverged, is_success], and the metrics where the episode ended.
fn hash_step(h: &mut Fnv1a, o: &[f32], reward: f64, terms: &[f64], flags: [bool; 4]) {
    hash_obs(h, o);
    h.f64(reward);
    terms.iter().for_each(|x| h.f64(*x));
    flags.iter().for_each(|x| h.flag(*x));
}

/// Episode ends seen: (terminated, truncated, successes).
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct Ends(usize, usize, usize);

impl Ends {
    fn add(&mut self, flags: [bool; 4]) {
        self.0 += usize::from(flags[0]);
        self.1 += usize::from(flags[1]);
        self.2 += usize::from(flags[3]);
    }
}

/// Digest of one env run alone for `steps` steps from `seed`, resetting with `opts` (also in
/// the same step where an episode ends); `act(t, obs, layout, trim throttle action)`.
fn run_alone(
    cfg: &EnvConfig,
    seed: u64,
    opts: &ResetOptions,
    steps: usize,
    mut act: impl FnMut(usize, &[f32], &Layout, f32) -> [f32; 2],
) -> (u64, Ends) {
    let mut env = Env::new(cfg.clone()).unwrap();
    let (l, u0) = (Layout::of(&env), 2.0 * env.trim().unwrap().throttle as f32 - 1.0);
    let mut o = vec![0f32; env.obs_dim()];
    let (mut h, mut ends) = (Fnv1a::new(), Ends::default());
    env.reset(Some(seed), opts, &mut o).unwrap();
    hash_obs(&mut h, &o);
    hash_env(&mut h, &env);
    for t in 0..steps {
        let a = act(t, &o, &l, u0);
        let s = env.step(&a, &mut o).unwrap();
        let flags = [s.terminated, s.truncated, s.diverged, s.is_success];
        hash_step(&mut h, &o, s.reward, &s.terms, flags);
        if s.done() {
            ends.add(flags);
            s.metrics.iter().for_each(|x| h.f64(*x));
            env.reset(None, opts, &mut o).unwrap();
            hash_obs(&mut h, &o);
        }
        hash_env(&mut h, &env);
    }
    (h.0, ends)
}

/// Digest of env `k` of the batch run alone; `nudge(t, a)` may alter the action.
fn single(cfg: &EnvConfig, k: usize, nudge: impl Fn(usize, &mut [f32; 2])) -> (u64, Ends) {
    run_alone(cfg, SEED + k as u64, &ResetOptions::default(), STEPS, |t, o, l, u0| {
        let mut a = policy(k, t, o, l, u0);
        nudge(t, &mut a);
        a
    })
}

/// Heading only: digests of one episode each with an explicit target just short of ±180°
/// (`ResetOptions::target_heading`), flown the long way round until the error is small, then
/// held (the overshoot metric on the unwrapped error path).
fn long_way_turns(cfg: &EnvConfig) -> Vec<u64> {
    let mut cfg = cfg.clone();
    cfg.max_episode_steps = LONG_WAY_STEPS;
    [3.12, -3.12]
        .iter()
        .enumerate()
        .map(|(j, &target)| {
            let opts = ResetOptions { target_heading: Some(target), ..Default::default() };
            let (mut dir, mut latched) = (0.0, false);
            let seed = SEED + 100 + j as u64;
            let (d, ends) = run_alone(&cfg, seed, &opts, LONG_WAY_STEPS, |t, o, l, u0| {
                let e = o[l.heading_error.unwrap()];
                if t == 0 {
                    dir = -e.signum();
                }
                latched |= e.abs() < 0.3;
                let turn = if latched { (1.5 * e).clamp(-1.0, 1.0) } else { 0.9 * dir };
                [turn, l.hold_altitude(o, u0)]
            });
            println!("long way to {target}: {ends:?}");
            assert_eq!(ends.0 + ends.1, 1, "one episode to {target}");
            d
        })
        .collect()
}

/// Per-env digests of the N envs in one `BatchEnv` with same-step autoreset.
fn batched(cfg: &EnvConfig, threads: usize) -> ([u64; N], Ends) {
    let mut b = BatchEnv::new(vec![cfg.clone(); N], threads, AutoresetMode::SameStep).unwrap();
    let (l, u0) = (Layout::of(b.env(0)), 2.0 * b.env(0).trim().unwrap().throttle as f32 - 1.0);
    let d = b.obs_dim();
    let mut buf = Buffers::new(N, d);
    let mut h: [Fnv1a; N] = std::array::from_fn(|_| Fnv1a::new());
    let mut ends = Ends::default();
    let seeds: Vec<Option<u64>> = (0..N).map(|k| Some(SEED + k as u64)).collect();
    b.reset(&seeds, None, &mut buf.obs).unwrap();
    for (k, h) in h.iter_mut().enumerate() {
        hash_obs(h, &buf.obs[k * d..(k + 1) * d]);
        hash_env(h, b.env(k));
    }
    for t in 0..STEPS {
        let actions: Vec<f32> =
            (0..N).flat_map(|k| policy(k, t, &buf.obs[k * d..(k + 1) * d], &l, u0)).collect();
        b.step(&actions, &mut buf.out()).unwrap();
        for (k, h) in h.iter_mut().enumerate() {
            let f = &buf.flags;
            let (rows, done) = ([k * d, (k + 1) * d], f[3][k]);
            let flags = [f[0][k], f[1][k], f[2][k], f[4][k]];
            assert_eq!(done, flags[0] || flags[1], "done of env {k} at step {t}");
            let step_obs = if done { &buf.final_obs } else { &buf.obs };
            let terms = &buf.terms[k * MAX_TERMS..(k + 1) * MAX_TERMS];
            hash_step(h, &step_obs[rows[0]..rows[1]], buf.rewards[k], terms, flags);
            if done {
                ends.add(flags);
                buf.metrics[k * MAX_METRICS..(k + 1) * MAX_METRICS].iter().for_each(|x| h.f64(*x));
                hash_obs(h, &buf.obs[rows[0]..rows[1]]);
            }
            hash_env(h, b.env(k));
        }
    }
    (h.map(|h| h.0), ends)
}

/// Fold the per-env digests into the task's digest.
fn fold(per_env: &[u64]) -> u64 {
    let mut h = Fnv1a::new();
    per_env.iter().for_each(|x| h.u64(*x));
    h.0
}

#[test]
fn free_flight_matches_the_golden_digests_alone_and_batched() {
    for task in [TaskKind::Cruise, TaskKind::Heading] {
        let cfg = config(task);
        let mut per_env = [0u64; N];
        let mut ends = Ends::default();
        for (k, d) in per_env.iter_mut().enumerate() {
            let (dk, e) = single(&cfg, k, |_, _| ());
            *d = dk;
            ends = Ends(ends.0 + e.0, ends.1 + e.1, ends.2 + e.2);
        }
        let heading = task == TaskKind::Heading;
        let long_way = if heading { long_way_turns(&cfg) } else { vec![] };
        let digest = fold(&[&per_env[..], &long_way].concat());
        println!("{task:?}: digest {digest:016x}, per env {per_env:016x?}, ends {ends:?}");
        // the run covers what it claims: crashes, time limits, resets of the continued stream
        // (Heading flies the v1 drivetrain, under which the pumped policy no longer crashes
        // within the run; its long-way episodes end in terminations)
        assert!(heading || ends.0 >= 1, "{task:?}: {} terminations", ends.0);
        assert!(ends.1 >= 2 * (N - 1), "{task:?}: {} truncations", ends.1);

        for threads in [1, 2] {
            let (b, be) = batched(&cfg, threads);
            for k in 0..N {
                assert_eq!(
                    b[k], per_env[k],
                    "{task:?}: env {k} of a batch (threads {threads}) differs from it alone"
                );
            }
            assert_eq!(be, ends, "{task:?}: episode ends of the batch (threads {threads})");
        }

        let text = format!(
            "produced by env-core/tests/golden_flight.rs: {task:?}, EnvConfig::for_task defaults \
             (dt = {} s, {} Hz control) with max_episode_steps {EPISODE_STEPS}, sensor noise and \
             bias 1, light turbulence{}; envs k = 0..{N} with seed {SEED} + k and policy k, \
             {STEPS} steps, same-step autoreset{}; FNV-1a 64 per env over the bits \
             (little-endian) of every observation, reward, term, flag, end-of-episode metric, \
             snapshot and random-stream position, the per-env digests folded. Equal to BatchEnv \
             (threads 1, 2). Regenerate with `make golden`.",
            cfg.params.numerics.dt,
            cfg.control_rate_hz,
            if heading {
                ", observation and actuator delay 1, domain randomisation (inertia 3 %)"
            } else {
                ""
            },
            if heading {
                format!(
                    ", plus two episodes of {LONG_WAY_STEPS} steps to targets of +-3.12 rad \
                     flown the long way round"
                )
            } else {
                String::new()
            }
        );
        check_golden(&golden(task), digest, &text);
    }
}

#[test]
fn one_ulp_changes_the_digest() {
    let cfg = config(TaskKind::Cruise);
    let (d, _) = single(&cfg, 0, |_, _| ());
    assert_eq!(single(&cfg, 0, |_, _| ()).0, d, "a rerun must repeat bit for bit");
    // one ulp of one action, late in the run
    let (e, _) = single(&cfg, 0, |t, a| {
        if t == STEPS - 20 {
            a[1] = f32::from_bits(a[1].to_bits() + 1);
        }
    });
    assert_ne!(d, e, "one ulp of an action must show in the digest");
    // one ulp of the vehicle mass
    let mut c = cfg.clone();
    c.params.mass = f64::from_bits(c.params.mass.to_bits() + 1);
    assert_ne!(single(&c, 0, |_, _| ()).0, d, "one ulp of the mass must show in the digest");
}
