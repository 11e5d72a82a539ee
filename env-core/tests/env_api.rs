//! The environment API (`aifm_core::env::Env`) for the three tasks: determinism and seeding,
//! reward and observation contracts, error handling without side effects, episode ends
//! (truncation, divergence), the realism options, and the success rates of the PID baselines.
//!
//! Numbers are printed (`cargo test --release --test env_api -- --nocapture`).

use aifm_core::controller::{Baseline, FlightGains};
use aifm_core::env::{Env, EnvConfig, EnvError, ResetOptions, StepOutcome};
use aifm_core::task::TaskKind;
use aifm_core::wind::{Gust, Turbulence};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TASKS: [TaskKind; 3] = [TaskKind::Tethered, TaskKind::Cruise, TaskKind::Heading];

fn make(cfg: EnvConfig) -> Env {
    Env::new(cfg).expect("valid configuration")
}

fn bits(o: &[f32]) -> Vec<u32> {
    o.iter().map(|x| x.to_bits()).collect()
}

/// Everything a step returns, as bits.
#[derive(Debug, Clone, PartialEq)]
struct Trace {
    obs: Vec<Vec<u32>>,
    reward: Vec<u64>,
    flags: Vec<(bool, bool, bool, bool)>,
}

/// Seeded uniform actions in [−1, 1]² (a fresh stream per `action_seed`).
fn actions(action_seed: u64, n: usize) -> Vec<[f32; 2]> {
    let mut r = ChaCha8Rng::seed_from_u64(action_seed);
    (0..n).map(|_| [r.gen_range(-1.0f32..1.0), r.gen_range(-1.0f32..1.0)]).collect()
}

/// Small random actions around the trim throttle (keeps free flight inside its envelope).
fn gentle_actions(env: &Env, action_seed: u64, n: usize) -> Vec<[f32; 2]> {
    let thr = env.trim().map(|t| t.throttle).unwrap_or(0.55);
    let mut r = ChaCha8Rng::seed_from_u64(action_seed);
    (0..n)
        .map(|_| [r.gen_range(-0.3f32..0.3), (2.0 * thr - 1.0) as f32 + r.gen_range(-0.1f32..0.1)])
        .collect()
}

/// Reset with `seed`, then apply `acts`; at an episode end reset with `None` and go on.
fn rollout(env: &mut Env, seed: Option<u64>, acts: &[[f32; 2]]) -> Trace {
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(seed, &ResetOptions::default(), &mut obs).unwrap();
    let mut t = Trace { obs: vec![bits(&obs)], reward: Vec::new(), flags: Vec::new() };
    for a in acts {
        let out = env.step(a, &mut obs).unwrap();
        t.obs.push(bits(&obs));
        t.reward.push(out.reward.to_bits());
        t.flags.push((out.terminated, out.truncated, out.diverged, out.is_success));
        if out.done() {
            env.reset(None, &ResetOptions::default(), &mut obs).unwrap();
            t.obs.push(bits(&obs));
        }
    }
    t
}

#[test]
fn same_seed_is_bit_identical_and_different_seeds_differ() {
    for kind in TASKS {
        let acts = actions(11, 200);
        let mut a = make(EnvConfig::for_task(kind));
        let mut b = make(EnvConfig::for_task(kind));
        let ta = rollout(&mut a, Some(42), &acts);
        let tb = rollout(&mut b, Some(42), &acts);
        assert_eq!(ta, tb, "{kind:?}: same seed differs");
        // the same env object reseeded reproduces its own run
        let tc = rollout(&mut a, Some(42), &acts);
        assert_eq!(ta, tc, "{kind:?}: reseeding the same env differs");
        let td = rollout(&mut b, Some(43), &acts);
        assert_ne!(ta.obs[0], td.obs[0], "{kind:?}: seeds 42 and 43 start identically");
        assert_ne!(ta.obs, td.obs, "{kind:?}: seeds 42 and 43 give the same run");
        let ends = ta.flags.iter().filter(|f| f.0 || f.1).count();
        println!("{kind:?}: 200 random steps bit-identical ({ends} episode ends)");
    }
}

#[test]
fn reset_without_a_seed_continues_the_stream() {
    for kind in TASKS {
        let mut obs = vec![0f32; 32];
        let acts = actions(3, 10);
        let run = |env: &mut Env, obs: &mut Vec<f32>| {
            obs.resize(env.obs_dim(), 0.0);
            env.reset(Some(5), &ResetOptions::default(), obs).unwrap();
            let first = bits(obs);
            for a in &acts {
                env.step(a, obs).unwrap();
            }
            env.reset(None, &ResetOptions::default(), obs).unwrap();
            let second = bits(obs);
            env.reset(None, &ResetOptions::default(), obs).unwrap();
            (first, second, bits(obs))
        };
        let mut a = make(EnvConfig::for_task(kind));
        let mut b = make(EnvConfig::for_task(kind));
        let ra = run(&mut a, &mut obs);
        let rb = run(&mut b, &mut obs);
        assert_eq!(ra, rb, "{kind:?}: reset(None) is not reproducible");
        assert_ne!(ra.0, ra.1, "{kind:?}: reset(None) restarted the stream");
        assert_ne!(ra.1, ra.2, "{kind:?}: consecutive reset(None) gave the same episode");
        // a fresh environment's stream is seed 0
        let mut c = make(EnvConfig::for_task(kind));
        let mut d = make(EnvConfig::for_task(kind));
        let (mut oc, mut od) = (vec![0f32; c.obs_dim()], vec![0f32; d.obs_dim()]);
        c.reset(None, &ResetOptions::default(), &mut oc).unwrap();
        d.reset(Some(0), &ResetOptions::default(), &mut od).unwrap();
        assert_eq!(bits(&oc), bits(&od), "{kind:?}: a fresh env is not seeded with 0");
    }
}

fn check_outcome(env: &Env, out: &StepOutcome, obs: &[f32], what: &str) {
    let n_terms = env.term_names().len();
    let sum: f64 = out.terms.iter().sum();
    assert_eq!(out.reward.to_bits(), sum.to_bits(), "{what}: reward ≠ sum of terms");
    assert!(out.terms[n_terms..].iter().all(|t| *t == 0.0), "{what}: unused terms");
    assert!(out.terms.iter().all(|t| t.is_finite() && *t >= 0.0), "{what}: {:?}", out.terms);
    assert!((0.0..=1.0).contains(&out.reward), "{what}: reward {}", out.reward);
    check_obs(env, obs, what);
}

fn check_obs(env: &Env, obs: &[f32], what: &str) {
    for (i, (o, f)) in obs.iter().zip(env.obs_fields()).enumerate() {
        assert!(o.is_finite(), "{what}: obs[{i}] {} = {o}", f.name);
        assert!(*o >= f.low && *o <= f.high, "{what}: obs[{i}] {} = {o} outside bounds", f.name);
    }
}

#[test]
fn reward_is_the_sum_of_its_terms_and_observations_stay_in_bounds() {
    for kind in TASKS {
        for (label, noise) in [("clean", 0.0), ("noise ×100", 100.0)] {
            let mut cfg = EnvConfig::for_task(kind);
            cfg.sensors.noise_scale = noise;
            let mut env = make(cfg);
            let mut obs = vec![0f32; env.obs_dim()];
            env.reset(Some(1), &ResetOptions::default(), &mut obs).unwrap();
            check_obs(&env, &obs, "reset");
            let (mut steps, mut ends, mut total) = (0, 0, 0.0);
            // full-range random actions, then gentle ones (longer free-flight episodes)
            let mut acts = actions(7, 600);
            acts.extend(gentle_actions(&env, 8, 600));
            for a in &acts {
                let out = env.step(a, &mut obs).unwrap();
                check_outcome(&env, &out, &obs, &format!("{kind:?} {label}"));
                steps += 1;
                total += out.reward;
                if out.done() {
                    ends += 1;
                    env.reset(None, &ResetOptions::default(), &mut obs).unwrap();
                    check_obs(&env, &obs, "reset");
                }
            }
            println!(
                "{kind:?} {label}: {steps} steps, {ends} episode ends, mean reward {:.3}",
                total / steps as f64
            );
        }
    }
}

#[test]
fn invalid_calls_are_rejected_and_change_nothing() {
    for kind in TASKS {
        let mut env = make(EnvConfig::for_task(kind));
        let n = env.obs_dim();
        let mut obs = vec![0f32; n];
        env.reset(Some(9), &ResetOptions::default(), &mut obs).unwrap();
        for a in gentle_actions(&env, 1, 5) {
            env.step(&a, &mut obs).unwrap();
        }
        let twin = env.clone();
        let snap = *env.snapshot();
        let steps = env.elapsed_steps();
        let before = bits(&obs);
        let bad: [(&[f32], usize); 7] = [
            (&[f32::NAN, 0.0], n),
            (&[0.0, f32::INFINITY], n),
            (&[f32::NEG_INFINITY, f32::NAN], n),
            (&[0.0], n),
            (&[0.0, 0.0, 0.0], n),
            (&[], n),
            (&[0.0, 0.0], n + 1),
        ];
        for (a, len) in bad {
            let mut o = obs.clone();
            o.resize(len, 0.0);
            let r = env.step(a, &mut o);
            match (&r, len == n) {
                (Err(EnvError::Action(_)), true) | (Err(EnvError::Buffer { .. }), false) => {}
                _ => panic!("{kind:?}: step({a:?}) with obs length {len} gave {r:?}"),
            }
            assert_eq!(*env.snapshot(), snap, "{kind:?}: the state moved");
            assert_eq!(env.elapsed_steps(), steps);
            assert_eq!(bits(&o[..n]), before, "{kind:?}: the observation buffer was written");
        }
        // a reset with a wrong buffer is rejected too, and changes nothing
        let mut short = vec![0f32; n - 1];
        assert!(matches!(
            env.reset(Some(1), &ResetOptions::default(), &mut short),
            Err(EnvError::Buffer { .. })
        ));
        assert_eq!(*env.snapshot(), snap);
        // the next valid step equals that of an env that never saw the bad calls
        let (mut e1, mut e2) = (env, twin);
        let (mut o1, mut o2) = (vec![0f32; n], vec![0f32; n]);
        for a in gentle_actions(&e1, 2, 20) {
            let r1 = e1.step(&a, &mut o1).unwrap();
            let r2 = e2.step(&a, &mut o2).unwrap();
            assert_eq!(r1, r2, "{kind:?}: outcome differs after the bad calls");
            assert_eq!(bits(&o1), bits(&o2));
        }
    }
}

#[test]
fn step_needs_a_reset_before_the_first_and_after_the_last_step() {
    for kind in TASKS {
        let mut cfg = EnvConfig::for_task(kind);
        cfg.max_episode_steps = 5;
        let mut env = make(cfg);
        let mut obs = vec![0f32; env.obs_dim()];
        let a = [0.0f32, 0.2];
        assert!(matches!(env.step(&a, &mut obs), Err(EnvError::NeedsReset(_))), "{kind:?}");
        env.reset(Some(0), &ResetOptions::default(), &mut obs).unwrap();
        let mut last = None;
        for _ in 0..5 {
            last = Some(env.step(&a, &mut obs).unwrap());
        }
        assert!(last.unwrap().done());
        let after = bits(&obs);
        assert!(matches!(env.step(&a, &mut obs), Err(EnvError::NeedsReset(_))), "{kind:?}");
        assert_eq!(bits(&obs), after);
        env.reset(None, &ResetOptions::default(), &mut obs).unwrap();
        assert!(env.step(&a, &mut obs).is_ok());
    }
}

/// The baseline controller's action as f32.
fn pid_action(pid: &mut Baseline, obs: &[f32]) -> [f32; 2] {
    let o: Vec<f64> = obs.iter().map(|x| *x as f64).collect();
    let a = pid.act(&o);
    [a[0] as f32, a[1] as f32]
}

fn baseline(env: &Env, kind: TaskKind) -> Baseline {
    Baseline::new(kind, env.trim().map(|t| t.throttle).unwrap_or(0.55), env.control_dt())
}

#[test]
fn truncation_at_the_time_limit_is_not_termination() {
    for kind in TASKS {
        let mut cfg = EnvConfig::for_task(kind);
        cfg.max_episode_steps = 60;
        let mut env = make(cfg);
        let mut pid = baseline(&env, kind);
        let mut obs = vec![0f32; env.obs_dim()];
        for seed in 0..3 {
            env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
            pid.reset();
            for k in 1..=60 {
                let out = env.step(&pid_action(&mut pid, &obs), &mut obs).unwrap();
                if k < 60 {
                    assert!(!out.done(), "{kind:?} seed {seed}: ended at step {k}: {out:?}");
                } else {
                    assert!(out.truncated && !out.terminated && !out.diverged, "{out:?}");
                    // the metrics are filled at the end; the last one is the episode time
                    let names = env.metric_names();
                    if let Some(i) = names.iter().position(|n| *n == "episode_time_s") {
                        assert!((out.metrics[i] - 1.2).abs() < 1e-9, "{:?}", out.metrics);
                    }
                }
            }
            assert_eq!(env.elapsed_steps(), 60);
            assert!((env.snapshot().time - 60.0 * env.control_dt()).abs() < 1e-9);
        }
    }
}

#[test]
fn forced_divergence_ends_with_a_finite_observation() {
    for kind in TASKS {
        let mut cfg = EnvConfig::for_task(kind);
        match kind {
            // a 100 V battery on the tethered bed: the crank runs away at full throttle
            TaskKind::Tethered => {
                cfg.params.motor.battery_ocv = aifm_core::params::BatteryOcv::Constant;
                cfg.params.motor.battery_voltage = 100.0;
            }
            // free flight: an absurd 10 km/s vertical gust from t = 0.1 s
            _ => {
                cfg.wind.gusts = vec![Gust {
                    start_s: 0.1,
                    duration_s: 0.2,
                    amplitude_w: [0.0, 0.0, 1e4],
                    ..Gust::default()
                }]
            }
        }
        let mut env = make(cfg);
        let mut obs = vec![0f32; env.obs_dim()];
        env.reset(Some(4), &ResetOptions::default(), &mut obs).unwrap();
        let thr = env.trim().map(|t| 2.0 * t.throttle - 1.0).unwrap_or(1.0) as f32;
        let mut prev = bits(&obs);
        let mut end = None;
        for k in 1..=200 {
            let out = env.step(&[0.0, thr], &mut obs).unwrap();
            check_obs(&env, &obs, &format!("{kind:?} step {k}"));
            if out.done() {
                end = Some((k, out));
                break;
            }
            prev = bits(&obs);
        }
        let (k, out) = end.expect("the episode should end");
        println!("{kind:?}: diverged at control step {k} (t = {:.2} s)", env.snapshot().time);
        assert!(out.diverged && out.terminated && !out.truncated && !out.is_success, "{out:?}");
        // the observation returned with the divergence is the last finite one
        assert_eq!(bits(&obs), prev);
        assert!(obs.iter().all(|x| x.is_finite()));
        assert!(out.reward.is_finite() && out.metrics.iter().all(|m| !m.is_nan()));
        assert!(matches!(env.step(&[0.0, thr], &mut obs), Err(EnvError::NeedsReset(_))));
        // the environment recovers with a reset
        env.reset(Some(4), &ResetOptions::default(), &mut obs).unwrap();
        check_obs(&env, &obs, "after divergence");
        assert!(env.step(&[0.0, thr], &mut obs).is_ok());
    }
}

/// Observations (and the applied throttle) of one episode prefix with fixed actions.
fn obs_run(cfg: &EnvConfig, seed: u64, acts: &[[f32; 2]]) -> (Vec<Vec<f32>>, Vec<f64>) {
    let mut env = make(cfg.clone());
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
    let (mut o, mut thr) = (vec![obs.clone()], vec![env.snapshot().throttle]);
    for a in acts {
        let out = env.step(a, &mut obs).unwrap();
        assert!(!out.done(), "episode ended early");
        o.push(obs.clone());
        thr.push(env.snapshot().throttle);
    }
    (o, thr)
}

fn same_bits(a: &[Vec<f32>], b: &[Vec<f32>]) -> bool {
    a.iter().zip(b).all(|(x, y)| bits(x) == bits(y))
}

#[test]
fn realism_options_change_the_outputs_deterministically() {
    for kind in TASKS {
        let mut base = EnvConfig::for_task(kind);
        // the exact actuator-delay check below needs the command applied as is (no ESC slew)
        base.params.motor.duty_slew_per_s = 0.0;
        let acts = gentle_actions(&make(base.clone()), 5, 100);
        let (nominal, nominal_thr) = obs_run(&base, 21, &acts);
        let options: Vec<(&str, EnvConfig)> = vec![
            ("noise", {
                let mut c = base.clone();
                c.sensors.noise_scale = 1.0;
                c
            }),
            ("bias", {
                let mut c = base.clone();
                c.sensors.bias_scale = 1.0;
                c
            }),
            ("sensor delay 2", {
                let mut c = base.clone();
                c.sensors.delay_steps = 2;
                c
            }),
            ("actuator delay 2", {
                let mut c = base.clone();
                c.actuator_delay_steps = 2;
                c
            }),
            ("randomisation", {
                let mut c = base.clone();
                c.randomization.enabled = true;
                c
            }),
        ];
        for (name, cfg) in &options {
            let (a, thr) = obs_run(cfg, 21, &acts);
            let (b, _) = obs_run(cfg, 21, &acts);
            let (c, _) = obs_run(cfg, 22, &acts);
            assert!(same_bits(&a, &b), "{kind:?} {name}: same seed differs");
            assert!(!same_bits(&a, &nominal), "{kind:?} {name}: no effect");
            assert!(!same_bits(&a, &c), "{kind:?} {name}: seeds 21 and 22 agree");
            // exact checks where the dynamics are unchanged (no turbulence draws in the way)
            let calm = kind != TaskKind::Cruise;
            match *name {
                "sensor delay 2" => {
                    // a pure observation delay: step k shows the nominal observation of k − 2
                    for k in 0..a.len() {
                        let j = k.saturating_sub(2);
                        assert_eq!(bits(&a[k]), bits(&nominal[j]), "{kind:?} delay at {k}");
                    }
                }
                "actuator delay 2" => {
                    // step k applies the command of step k − 2
                    for k in 3..thr.len() {
                        let want = 0.5 * (acts[k - 3][1] as f64 + 1.0);
                        assert_eq!(thr[k], want, "{kind:?} applied throttle at step {k}");
                        assert_eq!(nominal_thr[k], 0.5 * (acts[k - 1][1] as f64 + 1.0));
                    }
                }
                "noise" if calm => {
                    // (noisy − clean)/σ is standard normal on the noisy entries
                    let fields = make(base.clone()).obs_fields();
                    let (mut s2, mut m) = (0.0, 0usize);
                    for (x, y) in a.iter().zip(&nominal) {
                        for (i, f) in fields.iter().enumerate() {
                            let z = (x[i] as f64 - y[i] as f64) / f.sigma;
                            let clipped = x[i] <= f.low || x[i] >= f.high;
                            if f.sigma > 0.0 && !clipped {
                                s2 += z * z;
                                m += 1;
                            }
                        }
                    }
                    let sd = (s2 / m as f64).sqrt();
                    println!("{kind:?}: normalised sensor noise sd {sd:.3} over {m} samples");
                    assert!((sd - 1.0).abs() < 0.1, "{kind:?}: noise sd {sd}");
                }
                "bias" if calm => {
                    // a constant offset per entry over the episode
                    let fields = make(base.clone()).obs_fields();
                    for (i, f) in fields.iter().enumerate() {
                        let d0 = a[0][i] as f64 - nominal[0][i] as f64;
                        for (x, y) in a.iter().zip(&nominal) {
                            let d = x[i] as f64 - y[i] as f64;
                            let tol = 1e-5 * (1.0 + (y[i] as f64).abs());
                            let clipped = x[i] <= f.low || x[i] >= f.high;
                            assert!(clipped || (d - d0).abs() < tol, "{kind:?} bias {}", f.name);
                        }
                        assert_eq!(f.sigma > 0.0, d0 != 0.0, "{kind:?} bias on {}", f.name);
                    }
                }
                _ => {}
            }
        }
    }
}

/// Success count of the baseline over `seeds`, and per failure (seed, second-half RMS altitude
/// error, second-half RMS cycle-mean airspeed error, terminated).
fn success_rate(
    cfg: EnvConfig,
    seeds: std::ops::Range<u64>,
    gains: Option<FlightGains>,
) -> (usize, Vec<(u64, f64, f64, bool)>) {
    let kind = cfg.task;
    let half = 0.5 * cfg.episode_seconds();
    let mut env = make(cfg);
    let mut pid = baseline(&env, kind);
    if let Some(g) = gains {
        *pid.gains_mut() = g;
    }
    let target = |env: &Env| env.targets()[0].1;
    let mut obs = vec![0f32; env.obs_dim()];
    let (mut ok, mut fails) = (0, Vec::new());
    for seed in seeds {
        env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        pid.reset();
        let (mut ez, mut ev, mut n) = (0.0, 0.0, 0.0);
        loop {
            let out = env.step(&pid_action(&mut pid, &obs), &mut obs).unwrap();
            let s = env.snapshot();
            if kind == TaskKind::Cruise && s.time >= half {
                let dz = s.position_w[2] - target(&env);
                let dv = s.mean.airspeed - env.trim().unwrap().airspeed;
                ez += dz * dz;
                ev += dv * dv;
                n += 1.0;
            }
            if out.done() {
                if out.is_success {
                    ok += 1;
                } else {
                    let n = f64::max(n, 1.0);
                    fails.push((seed, (ez / n).sqrt(), (ev / n).sqrt(), out.terminated));
                }
                break;
            }
        }
    }
    (ok, fails)
}

#[test]
fn pid_baselines_succeed() {
    let t0 = std::time::Instant::now();
    let (teth, _) = success_rate(EnvConfig::for_task(TaskKind::Tethered), 0..100, None);
    let (head, hf) = success_rate(EnvConfig::for_task(TaskKind::Heading), 0..100, None);
    let (cruise, cf) = success_rate(EnvConfig::for_task(TaskKind::Cruise), 0..100, None);
    println!("PID baseline, 100 seeds: tethered {teth}, heading {head}, cruise {cruise} %");
    println!("heading failures: {hf:?}");
    let breakdown = |f: &[(u64, f64, f64, bool)]| {
        let alt = f.iter().filter(|x| x.1 >= 0.5).count();
        let spd = f.iter().filter(|x| x.2 >= 0.5).count();
        let term = f.iter().filter(|x| x.3).count();
        format!("{} failures: altitude RMS ≥ 0.5 m in {alt}, airspeed RMS ≥ 0.5 m/s in {spd}, terminated {term}", f.len())
    };
    println!("cruise, default gains: {}", breakdown(&cf));
    assert!(teth >= 90, "tethered {teth}");
    assert!(head >= 90, "heading {head}");
    // default gains (K_z 0.10): 71/100 measured; the second half of a 20 s episode is too soon
    // for the slow altitude loop to remove a start error of up to 1 m in light turbulence
    assert!(cruise >= 60, "cruise {cruise}");
    // the failures come from the turbulence: in calm air the default gains succeed
    let mut calm = EnvConfig::for_task(TaskKind::Cruise);
    calm.wind.turbulence = Turbulence::Off;
    let (calm_ok, calm_f) = success_rate(calm, 0..100, None);
    println!("cruise, default gains, no turbulence: {calm_ok} ({})", breakdown(&calm_f));
    assert!(calm_ok >= 95, "calm cruise {calm_ok}");
    // doubling the altitude gain K_z (0.10 → 0.20 /m, K_vz and K_i unchanged) reaches ≥ 90 %;
    // 0.25 and above excites the phugoid through the throttle (airspeed RMS > 0.5)
    let tuned = FlightGains { k_z: 0.2, ..FlightGains::default() };
    let (ct, ctf) = success_rate(EnvConfig::for_task(TaskKind::Cruise), 0..100, Some(tuned));
    println!("cruise, K_z = 0.20: {ct} ({})", breakdown(&ctf));
    assert!(ct >= 90, "cruise with K_z = 0.2: {ct}");
    let (ht, _) = success_rate(EnvConfig::for_task(TaskKind::Heading), 0..100, Some(tuned));
    println!("heading, K_z = 0.20: {ht}");
    assert!(ht >= 90, "heading with K_z = 0.2: {ht}");
    println!("took {:?}", t0.elapsed());
}
