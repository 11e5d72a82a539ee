//! The drivetrain, ESC and battery of the v1 model (issue 16; `docs/model.md` "Drivetrain, ESC
//! and battery"): the gear never creates power, the default ESC never drives current back into
//! the battery, the battery's sag and state of charge reach the flapping frequency, the ESC's
//! duty is slew-limited at the control rate. Each check is also run on the v0 drive
//! (`Motor::v0()`), which it must catch.
//!
//! `cargo test --release -p aifm-core --test drivetrain -- --nocapture` prints the numbers.

mod common;

use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::motor::MotorOutput;
use aifm_core::params::{Motor, Params};
use aifm_core::task::TaskKind;
use aifm_core::tethered::TetheredDrive;
use aifm_core::trim::trim;
use aifm_core::vehicle::{Controls, Vehicle, IQ1D, NX};
use common::bed;
use nalgebra::Vector3;

/// Control period of the throttle schedules [s] (the default 50 Hz).
const CONTROL_DT: f64 = 0.02;

/// The trimmed free-flight vehicle with `motor`, and its trim throttle and state.
fn trimmed(motor: Motor) -> (Params, Vehicle, f64, [f64; NX]) {
    let mut p = Params::free_flight();
    p.motor = motor;
    let tr = trim(&p, Some(5.0)).expect("trim converges at 5 m/s");
    p.tail.horizontal.incidence = tr.tail_incidence;
    let v = Vehicle::new(&p).expect("valid parameters");
    (p, v, tr.throttle, tr.state)
}

/// Fly `duration` [s] from `x0` with the throttle `throttle(t)` held over each control period;
/// call `f(motor, crank rate)` at every physics step.
fn fly(
    p: &Params,
    v: &Vehicle,
    x0: &[f64; NX],
    duration: f64,
    throttle: impl Fn(f64) -> f64,
    mut f: impl FnMut(&MotorOutput, f64),
) {
    let dt = p.numerics.dt;
    let mut x = *x0;
    let per_control = (CONTROL_DT / dt).round() as usize;
    let n = (duration / dt).round() as usize;
    let mut u = Controls::default();
    for k in 0..n {
        if k % per_control == 0 {
            u.throttle = throttle(k as f64 * dt);
        }
        let (_, d, _, _) = v.evaluate(&x, &u, &Vector3::zeros());
        f(&d.motor, x[IQ1D]);
        v.step(&mut x, &u, &Vector3::zeros(), dt);
        assert!(x.iter().all(|e| e.is_finite()), "the flight stays finite");
    }
}

/// Gear loss [W] from the motor's own torque (not from the model's loss): motor shaft power
/// k_t (i − i0 sgn q̇1) N q̇1 less the power reaching the crank.
fn gear_loss(p: &Motor, m: &MotorOutput, crank_rate: f64) -> (f64, f64) {
    let tau_m =
        p.kt() * (m.current - p.no_load_current * aifm_core::fastmath::tanh(crank_rate / 0.5));
    let shaft = tau_m * p.gear_ratio * crank_rate;
    (shaft, shaft - m.crank_torque * crank_rate)
}

/// Over one trimmed cycle and over a throttle square wave (0.47 ↔ 0.75, the chatter of issue
/// 16, switched every 0.125 s ≈ half a flapping cycle and every control step): min gear loss,
/// the number of back-driven steps.
fn gear_loss_extremes(motor: Motor) -> (f64, usize, usize) {
    let (p, v, u0, x0) = trimmed(motor);
    let (mut min_loss, mut back, mut n) = (f64::INFINITY, 0, 0);
    let mut check = |m: &MotorOutput, w: f64| {
        let (shaft, loss) = gear_loss(&p.motor, m, w);
        min_loss = min_loss.min(loss);
        back += usize::from(shaft < -1e-3);
        n += 1;
    };
    fly(&p, &v, &x0, 0.3, |_| u0, &mut check);
    fly(
        &p,
        &v,
        &x0,
        1.0,
        |t| if (t / 0.125).floor() as i64 % 2 == 0 { 0.75 } else { 0.47 },
        &mut check,
    );
    fly(
        &p,
        &v,
        &x0,
        1.0,
        |t| if (t / CONTROL_DT).round() as i64 % 2 == 0 { 0.75 } else { 0.47 },
        &mut check,
    );
    (min_loss, back, n)
}

#[test]
fn gear_losses_are_non_negative_over_a_cycle_and_a_throttle_square_wave() {
    let (min_loss, back, n) = gear_loss_extremes(Motor::default());
    println!("v1 gear: min loss {min_loss:.3e} W, back-driven {back} of {n} steps");
    assert!(back > n / 20, "the crank back-drives the motor in this test: {back} of {n}");
    assert!(min_loss >= -1e-12, "the gear creates {:.3e} W", -min_loss);
    let (v0_min, v0_back, _) = gear_loss_extremes(Motor::v0());
    println!("v0 gear: min loss {v0_min:.3e} W, back-driven {v0_back} steps");
    assert!(v0_min < -1e-3, "the check catches the v0 gear, which creates power: {v0_min:e}");
}

/// Min battery current [A] and its mean under throttle chatter at the control rate (0.47 ↔ 0.75)
/// and across throttle cuts to 0 (held 0.1 s).
fn battery_current_extremes(motor: Motor) -> (f64, f64) {
    let (p, v, _, x0) = trimmed(motor);
    let (mut min_i, mut sum, mut n) = (f64::INFINITY, 0.0, 0);
    let mut check = |m: &MotorOutput, _: f64| {
        min_i = min_i.min(m.battery_current);
        sum += m.battery_current;
        n += 1;
    };
    fly(
        &p,
        &v,
        &x0,
        1.0,
        |t| if (t / CONTROL_DT).round() as i64 % 2 == 0 { 0.75 } else { 0.47 },
        &mut check,
    );
    fly(
        &p,
        &v,
        &x0,
        0.6,
        |t| if (t / 0.1).floor() as i64 % 2 == 0 { 0.75 } else { 0.0 },
        &mut check,
    );
    (min_i, sum / n as f64)
}

#[test]
fn battery_current_is_non_negative_with_the_default_esc_under_throttle_chatter() {
    let (min_i, mean_i) = battery_current_extremes(Motor::default());
    println!("v1 (unidirectional ESC): battery current min {min_i:.3e} A, mean {mean_i:.3} A");
    assert!(min_i >= 0.0, "the default ESC drives {min_i} A into the battery");
    assert!(mean_i > 0.1, "the motor works: {mean_i}");
    let (v0_min, _) = battery_current_extremes(Motor::v0());
    println!("v0 (ideal drive): battery current min {v0_min:.3} A");
    assert!(v0_min < -0.1, "the check catches the v0 regenerating drive: {v0_min}");
}

#[test]
fn voltage_sag_and_state_of_charge_set_the_flapping_frequency() {
    let freq = |motor: Motor| {
        let mut p = Params::paper();
        p.motor = motor;
        bed(&p, 5.0, TetheredDrive::Throttle(0.55), 0.0).run_cycles(1.0, 1).0.frequency_hz
    };
    let full = freq(Motor { battery_soc0: 1.0, ..Motor::default() });
    let half = freq(Motor::default());
    let low = freq(Motor { battery_soc0: 0.1, ..Motor::default() });
    let stiff = freq(Motor { battery_resistance: 0.0, ..Motor::default() });
    println!(
        "throttle 0.55, U = 5 m/s: f = {full:.4} Hz at SoC 1.0 (4.20 V), {half:.4} at 0.5 \
         (3.84 V), {low:.4} at 0.1 (3.69 V); {stiff:.4} Hz with R_b = 0 at 0.5"
    );
    assert!(full > half && half > low, "a fuller pack flaps faster");
    // the crank speed scales with the voltage above the load's share: 4.20/3.69 = 1.14
    assert!(full / low > 1.08 && full / low < 1.25, "{}", full / low);
    // the sag of R_b = 0.38 Ω at ≈ 0.3 A costs about 1–3 % of frequency
    let sag = 1.0 - half / stiff;
    assert!(sag > 0.005 && sag < 0.05, "sag {sag}");

    // the bed's battery discharges: SoC falls by ∫ i_bat dt / capacity
    let p = Params::paper();
    let mut b = bed(&p, 5.0, TetheredDrive::Throttle(0.55), 0.0);
    let n = (1.0 / b.dt()).round() as usize;
    let mut q = 0.0;
    for _ in 0..n {
        let (q1, w, c) = b.crank_state();
        let i0 = b.evaluate(q1, w, c).motor.battery_current;
        b.step();
        let (q1, w, c) = b.crank_state();
        q += 0.5 * (i0 + b.evaluate(q1, w, c).motor.battery_current) * b.dt();
    }
    let drop = 0.5 - b.state_of_charge();
    let expected = q / (p.motor.battery_capacity_mah * 3.6);
    println!("1 s at throttle 0.55: SoC −{drop:.3e} (trapezoid of i_bat: −{expected:.3e})");
    assert!(drop > 0.0 && (drop / expected - 1.0).abs() < 1e-3, "{drop} vs {expected}");
}

#[test]
fn esc_duty_is_slew_limited_at_the_control_rate() {
    for (slew, kind) in
        [(1.0, TaskKind::Heading), (0.0, TaskKind::Heading), (1.0, TaskKind::Tethered)]
    {
        let mut cfg = EnvConfig::for_task(kind);
        cfg.params.motor.duty_slew_per_s = slew;
        let mut env = Env::new(cfg).expect("valid configuration");
        let mut obs = vec![0f32; env.obs_dim()];
        env.reset(Some(1), &ResetOptions::default(), &mut obs).unwrap();
        let dt = env.control_dt();
        let mut last = env.snapshot().throttle;
        for k in 0..12 {
            // full throttle, then cut
            let a = if k < 6 { 1.0 } else { -1.0 };
            env.step(&[0.0, a], &mut obs).unwrap();
            let u = env.snapshot().throttle;
            let cmd = 0.5 * (a as f64 + 1.0);
            if slew > 0.0 {
                let step = (u - last).abs();
                assert!(step <= slew * dt + 1e-12, "{kind:?}: duty moved {step} in {dt} s");
                assert!((u - last).signum() == (cmd - last).signum() || u == cmd);
            } else if k == 11 {
                // unlimited: the command (after the actuator delay) is applied as is
                assert_eq!(u, 0.0);
            }
            last = u;
        }
    }
}

#[test]
fn v1_drive_trims_with_more_battery_power_than_v0() {
    let (_, _, u1, _) = trimmed(Motor::default());
    let mut p = Params::free_flight();
    let t1 = trim(&p, Some(5.0)).expect("v1 trim");
    p.motor = Motor::v0();
    let t0 = trim(&p, Some(5.0)).expect("v0 trim");
    println!(
        "trim at 5 m/s: v1 throttle {:.4} f {:.4} Hz P {:.4} W; v0 throttle {:.4} f {:.4} Hz \
         P {:.4} W",
        t1.throttle, t1.frequency, t1.power, t0.throttle, t0.frequency, t0.power
    );
    assert_eq!(u1, t1.throttle);
    // the back-driven part of each cycle now loses power in the gear instead of creating it,
    // and R_b dissipates: more battery power for the same flight (+1.1 %: 0.3290 against 0.3253 W)
    assert!(t1.power > t0.power * 1.005, "{} vs {}", t1.power, t0.power);
    // the mid-pack cell (3.84 V open circuit, ≈ 3.79 V under load) needs less duty than 3.7 V
    assert!(t1.throttle < t0.throttle);
    assert!((t1.frequency / t0.frequency - 1.0).abs() < 0.03, "same flight, similar rate");
}
