//! The task suite's tasks (issue 19: Altitude, Gust, Recovery, Waypoints) and the robust
//! evaluation setting, end to end through `Env`: the registry, the settings' effect on the
//! configuration, the gusts reaching the physics, the upset at reset, reward = sum of the
//! terms, and the baseline controllers succeeding on some seeds. The grid search that chose
//! the baselines' gains is `baseline_gain_search` (`--ignored`).

use aifm_core::controller::{Baseline, FlightGains};
use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::fastmath;
use aifm_core::registry::{self, Setting};
use aifm_core::task::wrap_angle;
use aifm_core::task::{TaskKind, MAX_METRICS, MAX_OBS, MAX_TARGETS, MAX_TERMS};
use aifm_core::wind::Turbulence;

const NEW: [TaskKind; 4] =
    [TaskKind::Altitude, TaskKind::Gust, TaskKind::Recovery, TaskKind::Waypoints];

fn v1(task: TaskKind) -> EnvConfig {
    EnvConfig::for_version(task, 1)
}

fn baseline(env: &Env) -> Baseline {
    Baseline::new(env.config().task, env.trim().unwrap().throttle, env.control_dt())
}

/// One baseline episode: (success, terminated, metrics).
fn episode(env: &mut Env, pid: &mut Baseline, seed: u64) -> (bool, bool, Vec<f64>) {
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
    pid.reset();
    loop {
        let o: Vec<f64> = obs.iter().map(|x| *x as f64).collect();
        let a = pid.act(&o);
        let out = env.step(&[a[0] as f32, a[1] as f32], &mut obs).unwrap();
        let sum: f64 = out.terms.iter().sum();
        assert_eq!(out.reward.to_bits(), sum.to_bits(), "reward = sum of the terms");
        if out.done() {
            let m = out.metrics[..env.metric_names().len()].to_vec();
            return (out.is_success, out.terminated, m);
        }
    }
}

fn successes(cfg: EnvConfig, gains: Option<FlightGains>, seeds: std::ops::Range<u64>) -> usize {
    summary(cfg, gains, seeds).0
}

/// Successes, crashes and the mean of the first metric over `seeds`.
fn summary(
    cfg: EnvConfig,
    gains: Option<FlightGains>,
    seeds: std::ops::Range<u64>,
) -> (usize, usize, f64) {
    let mut env = Env::new(cfg).unwrap();
    let mut pid = baseline(&env);
    if let Some(g) = gains {
        *pid.gains_mut() = g;
    }
    let (mut ok, mut crashed, mut m0, n) = (0, 0, 0.0, seeds.end - seeds.start);
    for s in seeds {
        let (success, terminated, m) = episode(&mut env, &mut pid, s);
        ok += success as usize;
        crashed += terminated as usize;
        m0 += m[0] / n as f64;
    }
    (ok, crashed, m0)
}

#[test]
fn the_new_tasks_are_registered_from_v1_with_their_time_limits_and_fit_the_shared_layout() {
    for (task, id, steps) in [
        (TaskKind::Altitude, "AIFM/Altitude-v1", 1500),
        (TaskKind::Gust, "AIFM/Gust-v1", 1000),
        (TaskKind::Recovery, "AIFM/Recovery-v1", 300),
        (TaskKind::Waypoints, "AIFM/Waypoints-v1", 3000),
    ] {
        let s = registry::lookup(id).expect("registered");
        assert_eq!((s.task, s.version, s.max_episode_steps), (task, 1, steps));
        assert_eq!(registry::lookup(task.name()).map(|s| s.id), Some(id));
        assert_eq!(registry::first_version(task), 1);
        let env = Env::new(EnvConfig::for_task(task)).unwrap();
        assert_eq!(env.config().version, 1);
        assert_eq!(env.config().max_episode_steps, steps);
        assert!(env.obs_dim() <= MAX_OBS && env.term_names().len() <= MAX_TERMS);
        assert!(env.metric_names().len() <= MAX_METRICS && env.targets().len() == MAX_TARGETS);
        let names: Vec<_> = env.obs_fields().iter().map(|f| f.name).collect();
        assert!(names.contains(&"accel_z") && !names.contains(&"air_u"), "{task:?}: sensed");
    }
    assert_eq!(EnvConfig::for_task(TaskKind::Gust).wind.turbulence, Turbulence::Moderate);
}

#[test]
fn the_robust_setting_is_one_option_on_every_id_applied_before_the_overrides_for_the_final_observation(
) {
    for spec in registry::ENV_SPECS {
        let over = serde_json::json!({"version": spec.version, "setting": "robust"});
        let r = EnvConfig::with_overrides(spec.task, over).unwrap();
        let d = EnvConfig::for_version(spec.task, spec.version);
        assert_eq!(r.setting, Setting::Robust);
        assert!(r.randomization.enabled, "{}", spec.id);
        if spec.task.is_free_flight() {
            assert!(
                !matches!(r.wind.turbulence, Turbulence::Off | Turbulence::Light),
                "{}",
                spec.id
            );
        }
        if spec.version >= 1 && spec.task.is_free_flight() {
            assert_eq!(r.onboard.baro.noise_m, 0.25);
            assert_eq!(r.onboard.gyro.bias_sigma, 2.0 * d.onboard.gyro.bias_sigma);
            assert_eq!(r.onboard.latency_steps, 2);
            let (rg, dg) = (&r.waypoints.gnss, &d.waypoints.gnss);
            if spec.task == TaskKind::Waypoints {
                assert_eq!((rg.wander_m, rg.noise_m), (2.0 * dg.wander_m, 2.0 * dg.noise_m));
                assert_eq!(rg.latency_s, 0.22);
            } else {
                assert_eq!(rg, dg, "{}: only the waypoint task carries the GNSS", spec.id);
            }
        } else {
            assert!(r.sensors.noise_scale >= 1.0 && r.sensors.bias_scale >= 1.0, "{}", spec.id);
        }
        Env::new(r).unwrap();
    }
    // the user's overrides win over the setting
    let over = serde_json::json!({"setting": "robust", "wind": {"turbulence": "light"}});
    let c = EnvConfig::with_overrides(TaskKind::Heading, over).unwrap();
    assert_eq!(c.wind.turbulence, Turbulence::Light);
    assert!(c.randomization.enabled);
    // the sensor part follows the observation the configuration ends with: the true state
    // asked for on a v1 id gets its noise and bias (it got none: the setting strengthened the
    // unused onboard sensors), the onboard sensors asked for on v0 get the datasheet corners
    let over = serde_json::json!({"version": 1, "setting": "robust", "observation": "state"});
    let c = EnvConfig::with_overrides(TaskKind::Heading, over).unwrap();
    assert!(c.sensors.noise_scale >= 1.0 && c.sensors.bias_scale >= 1.0, "{:?}", c.sensors);
    let over = serde_json::json!({"version": 0, "setting": "robust", "observation": "sensors"});
    let c = EnvConfig::with_overrides(TaskKind::Cruise, over).unwrap();
    assert_eq!((c.onboard.baro.noise_m, c.onboard.latency_steps), (0.25, 2));
    // a bad setting is refused by name
    let e = EnvConfig::with_overrides(TaskKind::Cruise, serde_json::json!({"setting": "hard"}));
    assert!(e.unwrap_err().to_string().contains("setting"));
    // the default setting changes nothing
    let c = EnvConfig::with_overrides(TaskKind::Gust, serde_json::json!({"setting": "default"}));
    assert_eq!(c.unwrap(), EnvConfig::for_task(TaskKind::Gust));
}

#[test]
fn the_gusts_reach_the_physics_at_their_time_and_not_before() {
    // calm air, exactly trimmed: the same episode with and without the task's gusts
    let run = |amplitude: bool| {
        let mut c = v1(TaskKind::Gust);
        c.wind.turbulence = Turbulence::Off;
        c.initial_perturbation = 0.0;
        c.randomization.enabled = false;
        if !amplitude {
            let g = &mut c.gust;
            (g.min_horizontal_m_s, g.max_horizontal_m_s) = (0.0, 0.0);
            (g.min_vertical_m_s, g.max_vertical_m_s) = (0.0, 0.0);
        }
        let mut env = Env::new(c).unwrap();
        let mut obs = vec![0f32; env.obs_dim()];
        env.reset(Some(3), &ResetOptions::default(), &mut obs).unwrap();
        let thr = 2.0 * env.trim().unwrap().throttle - 1.0;
        let mut z = Vec::new();
        for _ in 0..600 {
            env.step(&[0.0, thr as f32], &mut obs).unwrap();
            z.push((env.snapshot().time, env.snapshot().position_w, env.snapshot().rates_b));
        }
        z
    };
    let (with, without) = (run(true), run(false));
    let first = aifm_core::task::gust::GustConfig::default().first_gust_s;
    let mut differ = None;
    for (a, b) in with.iter().zip(&without) {
        if a != b {
            differ = Some(a.0);
            break;
        }
    }
    let t = differ.expect("the gusts change the flight");
    assert!(t > first - 1e-9 && t < first + 1.5, "first difference at {t} s");
}

#[test]
fn the_recovery_episode_starts_in_the_drawn_upset() {
    let mut env = Env::new(v1(TaskKind::Recovery)).unwrap();
    let mut obs = vec![0f32; env.obs_dim()];
    let (mut banks, mut speeds) = (Vec::new(), Vec::new());
    for seed in 0..40 {
        env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        let s = *env.snapshot();
        assert!(s.roll.abs() <= 120f64.to_radians() + 1e-9);
        assert!((s.position_w[2] - 40.0).abs() < 1e-9);
        let theta = env.targets()[0].1;
        assert!((s.pitch - theta).abs() <= 60f64.to_radians() + 1e-9);
        banks.push(s.roll);
        let v = s.velocity_w;
        speeds.push((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
    }
    // spread over the ranges, not the trim
    assert!(banks.iter().any(|b| b.abs() > 90f64.to_radians()));
    assert!(speeds.iter().any(|v| *v < 3.0) && speeds.iter().any(|v| *v > 8.0), "{speeds:?}");
    assert!(speeds.iter().all(|v| (1.99..=9.01).contains(v)));
}

#[test]
fn baselines_succeed_on_some_seeds() {
    // 10 seeds each (held out: 10_000..); the rates are the documented figures' sample
    let seeds = 10_000..10_010;
    for task in NEW {
        let ok = successes(v1(task), None, seeds.clone());
        println!("{task:?}: baseline {ok}/10");
        assert!(ok >= 1, "{task:?}: the baseline never succeeds");
    }
}

/// The systematic search behind the baselines' gains (docs/tasks.md): each gain of a short
/// grid, 20 seeds (20_000..20_020), success counts printed.
/// `AIFM_SEARCH=altitude|gust|waypoints|recovery` runs one task's grid.
#[test]
#[ignore]
fn baseline_gain_search() {
    let seeds = 20_000..20_020;
    let d = 180.0 / std::f64::consts::PI;
    let base = FlightGains::default(); // each task's search varies these around the defaults
    let only = std::env::var("AIFM_SEARCH").unwrap_or_default();
    let wanted = |task: &str| only.is_empty() || only == task;
    for k_ff in [0.0, 0.05, 0.1, 0.2, 0.3].into_iter().filter(|_| wanted("altitude")) {
        for k_z in [0.1, 0.2, 0.3] {
            let g = FlightGains { k_ff, k_z, ..base };
            let r = summary(v1(TaskKind::Altitude), Some(g), seeds.clone());
            println!(
                "altitude k_ff {k_ff} k_z {k_z}: (successes, crashes, mean second-half RMS) {r:?}"
            );
        }
    }
    for k_psi in [0.5, 1.0, 2.0].into_iter().filter(|_| wanted("gust")) {
        for k_z in [0.1, 0.2, 0.3] {
            let g = FlightGains { k_psi, k_z, ..base };
            let r = summary(v1(TaskKind::Gust), Some(g), seeds.clone());
            println!("gust k_psi {k_psi} k_z {k_z}: (successes, crashes, mean max loss) {r:?}");
        }
    }
    for k_psi in [0.5, 1.0, 2.0].into_iter().filter(|_| wanted("waypoints")) {
        for phi_max in [20.0, 30.0, 40.0] {
            for k_z in [0.1, 0.2] {
                let g = FlightGains { k_psi, phi_max: f64::to_radians(phi_max), k_z, ..base };
                let r = summary(v1(TaskKind::Waypoints), Some(g), seeds.clone());
                println!(
                    "waypoints k_psi {k_psi} phi_max {phi_max} k_z {k_z}: (successes, crashes, mean gates passed) {r:?}"
                );
            }
        }
    }
    for k_phi_r in [0.1, 0.3, 0.6].into_iter().filter(|_| wanted("recovery")) {
        for k_p_r in [0.0, 0.05, 0.1] {
            for k_theta in [-0.5, 0.0, 0.5] {
                let g = FlightGains { k_phi_r: k_phi_r * d, k_p_r: k_p_r * d, k_theta, ..base };
                let r = summary(v1(TaskKind::Recovery), Some(g), seeds.clone());
                println!(
                    "recovery k_phi_r {k_phi_r} k_p_r {k_p_r} k_theta {k_theta}: (successes, crashes, mean recovery time) {r:?}"
                );
            }
        }
    }
}

/// Crashes (terminated episodes) of the Recovery baseline over `seeds` at physics step `dt`.
fn recovery_crashes(dt: f64, seeds: std::ops::Range<u64>) -> usize {
    let mut cfg = v1(TaskKind::Recovery);
    cfg.params.numerics.dt = dt;
    summary(cfg, None, seeds).1
}

#[test]
fn recovery_baseline_never_crashes_at_the_default_physics_step() {
    // 10 ms is stable and accurate at the trim (tests/free_flight.rs), but not in the upsets
    // Recovery starts from: with the limit lifted, its baseline crashed on 5 of these 25
    // held-out seeds at 10 ms (18 of 100), on none at the default 20/3 ms or at 5 ms. That
    // is why MAX_FREE_FLIGHT_DT is 20/3 ms and a control step costs 12 derivative
    // evaluations, not 8 (docs/flight_modes.md).
    let seeds = 1_000_000..1_000_025;
    let default_dt = v1(TaskKind::Recovery).params.numerics.dt;
    assert_eq!(default_dt, aifm_core::env::MAX_FREE_FLIGHT_DT);
    let at_default = recovery_crashes(default_dt, seeds.clone());
    let at_5ms = recovery_crashes(0.005, seeds);
    println!("Recovery baseline crashes: 20/3 ms {at_default}, 5 ms {at_5ms}");
    assert_eq!(at_default, 0, "crashes at the default step");
    assert_eq!(at_5ms, 0, "crashes at 5 ms");
    let mut cfg = v1(TaskKind::Recovery);
    cfg.params.numerics.dt = 0.01;
    assert!(Env::new(cfg).is_err(), "the env refuses 10 ms");
}

/// The Waypoints env in calm air, exactly trimmed, no randomisation, flown by its baseline
/// through `gates` (reset option) for `seconds`: the true (time, position, heading) per step.
fn calm_waypoints_flight(gates: [[f64; 3]; 4], seconds: f64) -> Vec<(f64, [f64; 3], f64)> {
    let mut c = v1(TaskKind::Waypoints);
    c.wind.turbulence = Turbulence::Off;
    c.initial_perturbation = 0.0;
    c.randomization.enabled = false;
    let mut env = Env::new(c).unwrap();
    let mut pid = baseline(&env);
    // the free-flight loops' default limits (30° bank), not the task's tuned ones
    *pid.gains_mut() = FlightGains::default();
    let mut obs = vec![0f32; env.obs_dim()];
    let opts =
        ResetOptions { initial_heading: Some(0.0), gates: Some(gates), ..Default::default() };
    env.reset(Some(5), &opts, &mut obs).unwrap();
    let mut path = Vec::new();
    while env.snapshot().time < seconds - 1e-9 {
        let o: Vec<f64> = obs.iter().map(|x| *x as f64).collect();
        let a = pid.act(&o);
        let out = env.step(&[a[0] as f32, a[1] as f32], &mut obs).unwrap();
        let s = env.snapshot();
        path.push((s.time, s.position_w, s.heading));
        assert!(!out.done(), "the measurement flight ended at {} s", s.time);
    }
    path
}

/// (turn radius [m], climb rate [m/s]) of the vehicle under its baseline's limits (30° bank,
/// throttle trim + 0.35), measured in calm air: the radius of a 180° turn from the ground
/// speed over the heading rate while the bank loop is saturated (heading error > 60°), the
/// climb rate as the mean over 2–6 s of a climb toward a gate 8 m up (throttle saturated).
fn measured_turn_radius_and_climb_rate() -> (f64, f64) {
    let behind = [[-40.0, 1.0, 0.0], [-80.0, 0.0, 0.0], [-120.0, 0.0, 0.0], [-160.0, 0.0, 0.0]];
    let turn = calm_waypoints_flight(behind, 8.0);
    let (mut dist, mut dpsi) = (0.0, 0.0);
    for w in turn.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (dx, dy) = (-40.0 - b.1[0], 1.0 - b.1[1]);
        let err = wrap_angle(fastmath::atan2(dy, dx) - b.2);
        if a.0 > 1.0 && err.abs() > 60f64.to_radians() && fastmath::hypot(dx, dy) > 5.0 {
            dist += fastmath::hypot(b.1[0] - a.1[0], b.1[1] - a.1[1]);
            dpsi += wrap_angle(b.2 - a.2).abs();
        }
    }
    let up = [[200.0, 0.0, 8.0], [400.0, 0.0, 8.0], [600.0, 0.0, 8.0], [800.0, 0.0, 8.0]];
    let climb = calm_waypoints_flight(up, 6.0);
    let z = |t: f64| climb.iter().find(|p| p.0 >= t - 1e-9).unwrap().1[2];
    (dist / dpsi, (z(6.0) - z(2.0)) / 4.0)
}

#[test]
fn the_measured_turn_radius_and_climb_rate_hold_and_bound_the_gates() {
    use aifm_core::task::waypoints::{
        WaypointsConfig, MEASURED_CLIMB_RATE_M_S, MEASURED_TURN_RADIUS_M,
    };
    let (r, climb) = measured_turn_radius_and_climb_rate();
    println!("measured turn radius {r:.2} m, climb rate {climb:.3} m/s");
    assert!((r / MEASURED_TURN_RADIUS_M - 1.0).abs() < 0.1, "turn radius {r} m");
    assert!((climb / MEASURED_CLIMB_RATE_M_S - 1.0).abs() < 0.1, "climb rate {climb} m/s");
    // the gate placement asks for no tighter turn and no faster climb than measured
    let c = WaypointsConfig::default();
    assert!(c.min_leg_m >= 2.0 * r, "a leg of {} m and a turn radius of {r} m", c.min_leg_m);
    assert!(c.climb_margin * MEASURED_CLIMB_RATE_M_S <= climb);
}

#[test]
fn the_gates_reset_option_is_checked_before_anything_moves_and_refused_on_other_tasks() {
    let gates = [[20.0, 0.0, 0.0], [40.0, 0.0, 0.0], [60.0, 0.0, 0.0], [80.0, 0.0, 0.0]];
    let opts = |g| ResetOptions { gates: Some(g), ..Default::default() };
    let mut env = Env::new(v1(TaskKind::Waypoints)).unwrap();
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(1), &ResetOptions::default(), &mut obs).unwrap();
    let before = (env.rng_state(), *env.snapshot());
    let mut bad = gates;
    bad[2][2] = -30.0; // 10 m below ground
    let e = env.reset(Some(2), &opts(bad), &mut obs).unwrap_err().to_string();
    assert!(e.contains("gates[2][2]"), "{e}");
    assert_eq!((env.rng_state(), *env.snapshot()), before, "a refused reset changes nothing");
    // the first gate 20 m straight ahead: its bearing is the start heading, its altitude the
    // start altitude
    let o = ResetOptions { initial_heading: Some(0.5), gates: Some(gates), ..Default::default() };
    env.reset(Some(2), &o, &mut obs).unwrap();
    let t = env.targets();
    assert_eq!(t[0].0, "target_bearing");
    assert!((t[0].1 - 0.5).abs() < 1e-9 && (t[1].1 - 20.0).abs() < 1e-9, "{t:?}");
    let mut heading = Env::new(v1(TaskKind::Heading)).unwrap();
    let mut obs = vec![0f32; heading.obs_dim()];
    let e = heading.reset(Some(1), &opts(gates), &mut obs).unwrap_err().to_string();
    assert!(e.contains("waypoints"), "{e}");
}
