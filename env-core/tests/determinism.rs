//! Determinism across machines (`docs/architecture.md`, "Determinism domain"): one full episode
//! of every task with every random stream and disturbance on, hashed bit for bit against
//! `tests/golden/episode_{task}.digest`.
//!
//! Each task runs its defaults (`EnvConfig::for_task`) with moderate Dryden turbulence, a
//! steady wind and a 1-cosine gust, sensor noise and bias (`noise_scale = bias_scale = 1`),
//! 1-step observation and actuator delays and domain randomisation (inertia range 3 %, see
//! `golden_flight.rs`), from seed [`SEED`], until the episode ends (the time limit, unless it
//! crashes first). The policy is the task's PID baseline (`controller::Baseline`, whose bank
//! compensation takes a cosine) plus a small deterministic perturbation, so that the episode
//! flies the whole envelope the tasks are trained in: turbulence draws (ln, sin_cos),
//! Dryden coefficients (powf, exp, exp_m1), the gust (cos), Euler angles (atan2, hypot), the
//! motor (exp), trim and the reset's randomised parameters. Every observation (`f32::to_bits`),
//! reward, reward term, flag, end metric, plant state of `Env::snapshot()` and the position of
//! the random stream are hashed with FNV-1a 64.
//!
//! `make determinism` (part of `make test`) runs this binary, `golden.rs` and `golden_flight.rs`
//! again with glibc forced onto its generic (non-FMA) libm routines — first proving with
//! [`glibc_generic_routines_are_in_use`] that the tunable took effect — and once more from a
//! `-C target-cpu=native` build; every run must give the committed digests. Regenerate with
//! `make golden` and commit the digests with the reason.

mod common;

use aifm_core::controller::Baseline;
use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::realism::SensorConfig;
use aifm_core::registry;
use aifm_core::task::TaskKind;
use aifm_core::wind::{Gust, GustShape, Turbulence};
use common::{check_golden, hashed_action, Fnv1a};

/// Seed of every episode.
const SEED: u64 = 77;
/// Amplitude of the perturbation added to the baseline's action.
const NUDGE: f64 = 0.15;

fn config(task: TaskKind, version: u32) -> EnvConfig {
    let mut c = EnvConfig::for_version(task, version);
    c.sensors = SensorConfig { noise_scale: 1.0, bias_scale: 1.0, delay_steps: 1 };
    c.actuator_delay_steps = 1;
    c.wind.turbulence = Turbulence::Moderate;
    c.wind.steady_w = [0.8, -0.5, 0.1];
    c.wind.gusts = vec![Gust {
        start_s: 3.0,
        duration_s: 1.5,
        amplitude_w: [0.6, 1.2, -0.4],
        shape: GustShape::MilRamp,
    }];
    c.randomization.enabled = true;
    c.randomization.inertia = 0.03;
    c
}

/// Plant state, random-stream position and the task's view of one step.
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

/// Digest and length (control steps) of one full episode of `task` at configuration `version`.
fn episode(task: TaskKind, version: u32) -> (u64, usize) {
    let cfg = config(task, version);
    let mut env = Env::new(cfg.clone()).expect("valid configuration");
    let trim_throttle = env.trim().map_or(0.5, |t| t.throttle);
    let mut ctl = Baseline::new(task, trim_throttle, env.control_dt());
    let mut o = vec![0f32; env.obs_dim()];
    let mut h = Fnv1a::new();
    env.reset(Some(SEED), &ResetOptions::default(), &mut o).expect("reset");
    o.iter().for_each(|x| h.f32(*x));
    hash_env(&mut h, &env);
    for t in 0..=cfg.max_episode_steps {
        let obs: Vec<f64> = o.iter().map(|&x| f64::from(x)).collect();
        let base = ctl.act(&obs);
        let n = hashed_action(task as usize, t);
        let a = [0, 1].map(|i| (base[i] + NUDGE * f64::from(n[i])).clamp(-1.0, 1.0) as f32);
        let s = env.step(&a, &mut o).expect("step");
        o.iter().for_each(|x| h.f32(*x));
        h.f64(s.reward);
        s.terms.iter().for_each(|x| h.f64(*x));
        [s.terminated, s.truncated, s.diverged, s.is_success].iter().for_each(|x| h.flag(*x));
        hash_env(&mut h, &env);
        if s.done() {
            s.metrics.iter().for_each(|x| h.f64(*x));
            return (h.0, t + 1);
        }
    }
    panic!("{task:?}: the episode did not end within its time limit");
}

#[test]
fn a_full_turbulent_noisy_randomised_episode_of_every_task_matches_its_golden_digest() {
    // every registered (task, version): v0 and v1 of the first three, v1 of the suite's others
    // (v1: onboard sensors and estimator, servo play, the v1 drivetrain)
    for spec in registry::ENV_SPECS {
        let (task, version) = (spec.task, spec.version);
        if task == TaskKind::Tethered && version == 1 {
            continue; // v1 only turns the sensor noise on, which this configuration does anyway
        }
        let (d, steps) = episode(task, version);
        assert_eq!(episode(task, version), (d, steps), "{task:?} v{version}: rerun differs");
        println!("{task:?} v{version}: {steps} control steps, digest {d:016x}");
        let name = if version == 0 {
            task.name().to_string()
        } else {
            format!("{}_v{version}", task.name())
        };
        check_golden(
            &format!("{}/tests/golden/episode_{name}.digest", env!("CARGO_MANIFEST_DIR")),
            d,
            &format!(
                "FNV-1a 64 of one full {name} episode ({steps} control steps, seed {SEED}) with \
                 moderate turbulence, steady wind, a gust, sensor noise and bias, 1-step delays \
                 and randomisation, flown by the baseline plus a perturbation \
                 (tests/determinism.rs)"
            ),
        );
    }
}

/// `std::f64::exp` (the platform libm) at `n` points spread over [−10, 10].
#[allow(clippy::disallowed_methods)] // the platform libm is what this looks at
fn std_exp_samples(n: usize) -> Vec<(f64, u64)> {
    (1..=n)
        .map(|i| {
            let x = (i as f64 * 0.618_033_988_749_894_9).fract() * 20.0 - 10.0;
            (x, x.exp().to_bits())
        })
        .collect()
}

const CANARY_POINTS: usize = 20_000;

/// Run by [`glibc_generic_routines_are_in_use`] in a child process without `GLIBC_TUNABLES`.
#[test]
#[ignore = "the child half of glibc_generic_routines_are_in_use"]
fn glibc_canary_child() {
    let lines: Vec<String> =
        std_exp_samples(CANARY_POINTS).iter().map(|(_, b)| format!("{b:016x}")).collect();
    println!("canary {}", lines.join(" "));
}

/// Run by `make determinism` under `GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX`: glibc
/// ignores tunables it does not know without a word, so this proves that the generic routines
/// are really in use by finding an x where this process's `exp(x)` differs from that of a child
/// process started without the tunable (the default, FMA routines of this CPU).
#[test]
#[ignore = "run by make determinism under GLIBC_TUNABLES"]
fn glibc_generic_routines_are_in_use() {
    let tunables = std::env::var("GLIBC_TUNABLES").expect("run under GLIBC_TUNABLES");
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "glibc_canary_child", "--ignored", "--nocapture", "--test-threads=1"])
        .env_remove("GLIBC_TUNABLES")
        .output()
        .expect("start the child");
    assert!(out.status.success(), "child failed: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    // libtest prints "test glibc_canary_child ... " before the test's own output
    let line = stdout.lines().find_map(|l| l.split_once("canary ").map(|(_, r)| r));
    let line = line.unwrap_or_else(|| panic!("no canary line in the child's output: {stdout}"));
    let default: Vec<u64> =
        line.split_whitespace().map(|w| u64::from_str_radix(w, 16).unwrap()).collect();
    let here = std_exp_samples(CANARY_POINTS);
    assert_eq!(default.len(), here.len());
    let differ: Vec<_> = here.iter().zip(&default).filter(|((_, a), b)| a != *b).collect();
    let Some(((x, a), b)) = differ.first() else {
        panic!(
            "exp gives the same bits with and without GLIBC_TUNABLES={tunables} at all \
             {CANARY_POINTS} points: the tunable did not switch glibc's routines (unknown name, \
             glibc < 2.33 or not glibc), so this run would not test the generic path"
        );
    };
    println!(
        "glibc routines differ: exp({x:e}) = {:e} ({a:016x}) here, {:e} ({b:016x}) by default; \
         {} of {CANARY_POINTS} points differ",
        f64::from_bits(*a),
        f64::from_bits(**b),
        differ.len()
    );
}
