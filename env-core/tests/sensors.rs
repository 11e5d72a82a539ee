//! The v1 onboard sensors, estimator and servo in the environment (issue 17): the
//! accelerometer sees gravity and the flap shake, the Mahony estimate stays close to the true
//! attitude in trimmed flight and follows a turn, the servo's play is a dead zone in c, the v1
//! randomisation stays inside its ranges and changes per seed, and the registry's versions
//! give their defaults. About 2 s in release.

use aifm_core::env::{Env, EnvConfig, Observation, ResetOptions};
use aifm_core::params::Params;
use aifm_core::realism::{Randomization, RANDOMIZATION_DRAWS, V1_RANDOMIZATION_DRAWS};
use aifm_core::rl::controller::Baseline;
use aifm_core::rl::registry;
use aifm_core::task::{wrap_angle, TaskKind};
use rand::{Rng, SeedableRng};

fn v1(task: TaskKind) -> EnvConfig {
    EnvConfig::for_version(task, 1)
}

fn obs_index(env: &Env, name: &str) -> usize {
    env.obs_fields().iter().position(|f| f.name == name).unwrap_or_else(|| panic!("{name}"))
}

#[test]
fn accelerometer_reads_gravity_and_the_flap_rate_shake_in_trimmed_flight() {
    let mut c = v1(TaskKind::Cruise);
    c.initial_perturbation = 0.0;
    c.wind.turbulence = aifm_core::wind::Turbulence::Off;
    let mut env = Env::new(c).unwrap();
    let trim = env.trim().unwrap().throttle;
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(3), &ResetOptions::default(), &mut obs).unwrap();
    let (ix, iz) = (obs_index(&env, "accel_x"), obs_index(&env, "accel_z"));
    let a = [0.0f32, (2.0 * trim - 1.0) as f32];
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
    let mut sum_x = 0.0;
    for k in 0..150 {
        env.step(&a, &mut obs).unwrap();
        if k >= 50 {
            let z = obs[iz] as f64;
            sum += z;
            sq += z * z;
            sum_x += obs[ix] as f64;
            n += 1.0;
        }
    }
    let mean = sum / n;
    let sd = (sq / n - mean * mean).sqrt();
    // level trimmed flight: the mean specific force is the weight's reaction, body z up
    assert!((mean - 9.81).abs() < 0.5, "mean accel_z {mean}");
    assert!((sum_x / n).abs() < 1.5, "mean accel_x {}", sum_x / n);
    // the flap-rate shake (±≈2 m/s², issue 17) survives the 20 ms average: far above the
    // sensor's own noise (0.028 m/s² per reading)
    assert!(sd > 0.3 && sd < 5.0, "accel_z std {sd}");
}

/// Max |estimate − truth| of roll, pitch and heading [deg] over an episode flown by the PID
/// to a target heading `target` [rad]; and the true heading change [deg].
fn fly_heading(seed: u64, target: f64, steps: usize) -> ([f64; 3], f64, f64) {
    let mut c = v1(TaskKind::Heading);
    c.random_initial_heading = false;
    let mut env = Env::new(c).unwrap();
    let trim = env.trim().unwrap().throttle;
    let mut pid = Baseline::new(TaskKind::Heading, trim, env.control_dt());
    let opts = ResetOptions { target_heading: Some(target), ..Default::default() };
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(seed), &opts, &mut obs).unwrap();
    let h0 = env.snapshot().heading;
    let mut worst = [0.0f64; 3];
    let mut last_heading_err = 0.0;
    for _ in 0..steps {
        let o: Vec<f64> = obs.iter().map(|x| *x as f64).collect();
        let a = pid.act(&o);
        let out = env.step(&[a[0] as f32, a[1] as f32], &mut obs).unwrap();
        let (s, r) = (env.snapshot(), env.onboard().unwrap().reading());
        let e = [r.roll - s.roll, r.pitch - s.pitch, wrap_angle(r.heading - s.heading)];
        for i in 0..3 {
            worst[i] = worst[i].max(e[i].abs().to_degrees());
        }
        last_heading_err = e[2].to_degrees();
        if out.done() {
            break;
        }
    }
    (worst, wrap_angle(env.snapshot().heading - h0).to_degrees(), last_heading_err)
}

#[test]
fn estimator_error_stays_bounded_in_trimmed_flight_and_follows_a_step_turn() {
    for seed in [1, 2, 3] {
        // trimmed flight: hold the start heading for 10 s
        let (worst, turned, _) = fly_heading(seed, 0.0, 500);
        eprintln!("seed {seed} trimmed: worst |error| roll, pitch, heading {worst:?} deg");
        assert!(turned.abs() < 10.0, "seed {seed}: heading drifted {turned}°");
        // roll and pitch: the accelerometer's turn-on bias (0.196 m/s² ≈ 1.1° per σ) plus the
        // flap-cycle mean of q·w that the airspeed-only centripetal compensation leaves
        // (≈ 1.5° of pitch with every bias off): a physical error of the estimator, kept; the
        // gyro's turn-on bias is calibrated out before launch (with T_cal = 0 it adds
        // 0.5 °/s / K_a ≈ 2.5° per σ, removed only slowly by K_i). Measured worst 3.8°.
        assert!(worst[0] < 8.0 && worst[1] < 8.0, "seed {seed}: roll/pitch error {worst:?}");
        // the heading error is the hard-iron bias (σ 20 mG of a 250 mG horizontal field:
        // ≈ 4.6° per σ); 3σ bound
        assert!(worst[2] < 14.0, "seed {seed}: heading error {worst:?}");
        // a 90° step turn: the vehicle turns on the estimate, and the estimate follows it
        let (worst, turned, last) = fly_heading(seed, 90f64.to_radians(), 500);
        eprintln!("seed {seed} turn: worst {worst:?} deg, turned {turned} deg, final {last} deg");
        assert!(turned > 60.0, "seed {seed}: turned only {turned}°");
        // the turn's lateral acceleration tilts the accelerometer reference (the vehicle skids;
        // `rl::sensors::estimator`): measured ≤ 6.2° roll at seed 1
        assert!(worst[0] < 10.0 && worst[1] < 10.0, "seed {seed}: turn roll/pitch {worst:?}");
        assert!(worst[2] < 16.0 && last.abs() < 14.0, "seed {seed}: turn heading {worst:?}");
    }
}

#[test]
fn the_estimator_launches_with_the_preflight_gyro_calibration() {
    // T_cal = 2 s: the bias estimate cancels the turn-on bias (σ 0.5 °/s = 8.7e-3 rad/s) to
    // within the gyro noise averaged over 2 s (8.73e-5 / √2 = 6.2e-5 rad/s per axis)
    let sigma = 8.73e-5 / 2f64.sqrt();
    let (mut worst, mut turn_on) = (0.0f64, 0.0f64);
    for seed in 0..20 {
        let mut env = Env::new(v1(TaskKind::Heading)).unwrap();
        let mut obs = vec![0f32; env.obs_dim()];
        env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        let onboard = env.onboard().unwrap();
        let (b, est) = (onboard.gyro_bias(), onboard.estimator().bias);
        for i in 0..3 {
            worst = worst.max((est[i] + b[i]).abs());
            turn_on = turn_on.max(b[i].abs());
        }
    }
    assert!(worst < 5.0 * sigma, "residual {worst} rad/s vs σ {sigma}");
    assert!(turn_on > 100.0 * sigma, "the turn-on bias {turn_on} is what is calibrated out");
    // T_cal = 0: an uncalibrated gyro, the estimate starts at zero
    let mut c = v1(TaskKind::Heading);
    c.onboard.estimator.gyro_calibration_s = 0.0;
    let mut env = Env::new(c).unwrap();
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(1), &ResetOptions::default(), &mut obs).unwrap();
    assert_eq!(env.onboard().unwrap().estimator().bias, nalgebra::Vector3::zeros());
}

#[test]
fn servo_play_is_a_dead_zone_in_the_gearbox_offset() {
    let mut c = v1(TaskKind::Heading);
    c.initial_perturbation = 0.0;
    c.random_initial_heading = false;
    let width_mm = c.servo.backlash_mm + c.servo.deadband_mm;
    let mut env = Env::new(c).unwrap();
    let travel_mm = env.snapshot().travel * 1e3;
    let travel_mm = if travel_mm > 0.0 { travel_mm } else { 5.0 };
    let thr = (2.0 * env.trim().unwrap().throttle - 1.0) as f32;
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(1), &ResetOptions::default(), &mut obs).unwrap();
    let mut hold = |env: &mut Env, a_mm: f64, steps: usize| {
        for _ in 0..steps {
            env.step(&[(a_mm / travel_mm) as f32, thr], &mut obs).unwrap();
        }
        env.snapshot().offset * 1e3
    };
    let c1 = hold(&mut env, 1.0, 25);
    // up to 1 mm: the output sits at the band's upper edge, w/2 below the command
    assert!((c1 - (1.0 - width_mm / 2.0)).abs() < 1e-3, "c after 1 mm: {c1}");
    // a reversal smaller than the play moves nothing
    let c2 = hold(&mut env, 1.0 - 0.8 * width_mm, 10);
    assert!((c2 - c1).abs() < 1e-3, "a {} mm reversal moved c by {} mm", 0.8 * width_mm, c2 - c1);
    // beyond it, c follows at the lower edge
    let c3 = hold(&mut env, 0.0, 25);
    assert!((c3 - width_mm / 2.0).abs() < 1e-3, "c after the reversal to 0: {c3}");
}

#[test]
fn v1_randomised_parameters_stay_inside_their_ranges_and_change_per_seed() {
    let nominal = Params::free_flight();
    let r = Randomization { enabled: true, ..Randomization::v1() };
    r.validate().unwrap();
    let mut seen = Vec::new();
    for seed in 0..200u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let u: [f64; RANDOMIZATION_DRAWS] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let w: [f64; V1_RANDOMIZATION_DRAWS] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let mut p = r.apply(&nominal, &u);
        let bias = r.apply_v1(&mut p, &w);
        p.validate().expect("drawn parameters validate");
        let within = |what: &str, x: f64, x0: f64, half: f64| {
            assert!((x - x0).abs() <= half * (1.0 + 1e-12), "{what}: {x} outside {x0} ± {half}")
        };
        within("alpha0", p.wing.alpha0, nominal.wing.alpha0, r.alpha0_deg.to_radians());
        within("c_mac", p.wing.c_mac, nominal.wing.c_mac, r.c_mac);
        within("stall_max", p.aero.stall_max, nominal.aero.stall_max, r.stall_deg.to_radians());
        within("stall_min", p.aero.stall_min, nominal.aero.stall_min, r.stall_deg.to_radians());
        within("beta0", p.wing.beta0, nominal.wing.beta0, r.twist * nominal.wing.beta0.abs());
        within(
            "tail incidence",
            p.tail.horizontal.incidence,
            nominal.tail.horizontal.incidence,
            r.tail_incidence_deg.to_radians(),
        );
        within("soc0", p.motor.battery_soc0, nominal.motor.battery_soc0, r.battery_soc);
        within(
            "R_b",
            p.motor.battery_resistance,
            nominal.motor.battery_resistance,
            r.battery_resistance * nominal.motor.battery_resistance,
        );
        within("servo bias", bias, 0.0, r.servo_bias_mm);
        seen.push([p.wing.alpha0, p.wing.c_mac, p.aero.stall_max, p.wing.beta0, bias]);
    }
    // every parameter changes per seed and spans most of its range
    for i in 0..5 {
        let (lo, hi) =
            seen.iter().fold((f64::MAX, f64::MIN), |(l, h), s| (l.min(s[i]), h.max(s[i])));
        assert!(hi > lo, "parameter {i} did not change over seeds");
        let mut distinct: Vec<u64> = seen.iter().map(|s| s[i].to_bits()).collect();
        distinct.sort();
        distinct.dedup();
        assert!(distinct.len() > 190, "parameter {i}: only {} distinct values", distinct.len());
    }
    // in the env: the drawn episode differs per seed (randomisation on), and repeats per seed
    let mut c = v1(TaskKind::Heading);
    c.randomization.enabled = true;
    let mut env = Env::new(c).unwrap();
    let mut obs = vec![0f32; env.obs_dim()];
    let mut run = |seed| {
        env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        for _ in 0..20 {
            env.step(&[0.0, 0.1], &mut obs).unwrap();
        }
        env.snapshot().state_of_charge
    };
    let (a, b, a2) = (run(1), run(2), run(1));
    assert_ne!(a, b);
    assert_eq!(a.to_bits(), a2.to_bits());
}

#[test]
fn registry_versions_give_their_defaults() {
    for s in registry::ENV_SPECS {
        let c =
            EnvConfig::with_overrides(s.task, serde_json::json!({ "version": s.version })).unwrap();
        assert_eq!(c, EnvConfig::for_version(s.task, s.version), "{}", s.id);
        assert_eq!(c.max_episode_steps, s.max_episode_steps, "{}", s.id);
        let sensed = s.version >= 1 && s.task != TaskKind::Tethered;
        assert_eq!(c.observation == Observation::Sensors, sensed, "{}", s.id);
        let env = Env::new(c).unwrap();
        // no 3-axis air-data probe in the sensed layout
        assert_eq!(
            env.obs_fields().iter().any(|f| f.name == "air_u"),
            !sensed && s.task != TaskKind::Tethered
        );
    }
    // v0 is the default and unchanged by the registry
    assert_eq!(
        EnvConfig::with_overrides(TaskKind::Heading, serde_json::json!({})).unwrap(),
        EnvConfig::for_task(TaskKind::Heading)
    );
    let bad = EnvConfig::with_overrides(TaskKind::Heading, serde_json::json!({"version": 7}));
    assert!(bad.unwrap_err().to_string().contains("version"));
    let bad = EnvConfig::with_overrides(
        TaskKind::Tethered,
        serde_json::json!({"observation": "sensors"}),
    );
    assert!(bad.unwrap_err().to_string().contains("observation"));
}
