//! Free flight of the trimmed vehicle: trim against the prototype, hands-off hold, turns from
//! the gearbox offset, the physics step, the motor energy balance, the paper preset's spiral
//! divergence and the Floquet modes (docs/model.md §10 and docs/flight_modes.md,
//! `notes/free_flight_spec.md` §3).
//!
//! Every test prints its numbers (`cargo test --release --test free_flight -- --nocapture`).

use aifm_core::body::BodyState;
use aifm_core::fastmath;
use aifm_core::floquet::{self, FloquetOptions, ModeKind, ReducedState};
use aifm_core::params::{Motor, Params};
use aifm_core::trim::{trim, Trim};
use aifm_core::vehicle::{Controls, Vehicle, IENERGY, NX};
use nalgebra::{DVector, Vector3};

/// Trim at 5 m/s and set the trimmed tail incidence.
fn trimmed(mut p: Params) -> (Params, Trim, Vehicle) {
    let tr = trim(&p, Some(5.0)).expect("trim converges at 5 m/s");
    p.tail.horizontal.incidence = tr.tail_incidence;
    let v = Vehicle::new(&p).expect("valid parameters");
    (p, tr, v)
}

/// One sample of a flight record.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    pos: Vector3<f64>,
    speed: f64,
    roll: f64,
    /// Unwrapped heading [rad].
    heading: f64,
    /// u·V_oc·i [W] at the sample.
    power: f64,
    energy: f64,
}

/// A flight record with one sample per physics step (including t = 0).
struct Record {
    s: Vec<Sample>,
    diverged: bool,
}

impl Record {
    /// The last sample at or before `t`.
    fn at(&self, t: f64) -> &Sample {
        let i = self.s.partition_point(|s| s.t <= t + 1e-9);
        &self.s[i.max(1) - 1]
    }
    /// Mean of `f` over the samples in (t − window, t].
    fn mean(&self, t: f64, window: f64, f: impl Fn(&Sample) -> f64) -> f64 {
        let v: Vec<f64> =
            self.s.iter().filter(|s| s.t > t - window + 1e-9 && s.t <= t + 1e-9).map(f).collect();
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn sample(v: &Vehicle, x: &[f64; NX], u: &Controls, t: f64, prev_heading: Option<f64>) -> Sample {
    let mut a = [0.0; 13];
    a.copy_from_slice(&x[..13]);
    let b = BodyState::from_array(&a);
    let (roll, _, psi) = b.euler();
    let heading = match prev_heading {
        Some(h) => h + wrap(psi - h),
        None => psi,
    };
    let (_, d, _, _) = v.evaluate(x, u, &Vector3::zeros());
    Sample {
        t,
        pos: b.pos_w,
        speed: b.vel_w.norm(),
        roll,
        heading,
        power: d.motor.battery_power,
        energy: x[IENERGY],
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Fly `x0` for `duration` s at the physics step of `p`, controls from `u(t)` (held over a
/// step), no wind. Stops early if the state turns non-finite or absurd.
fn fly(
    p: &Params,
    v: &Vehicle,
    x0: &[f64; NX],
    duration: f64,
    u: impl Fn(f64) -> Controls,
) -> Record {
    let dt = p.numerics.dt;
    let n = (duration / dt).round() as usize;
    let mut x = *x0;
    let mut s = Vec::with_capacity(n + 1);
    s.push(sample(v, &x, &u(0.0), 0.0, None));
    let mut diverged = false;
    for k in 0..n {
        let t = k as f64 * dt;
        let c = u(t);
        v.step(&mut x, &c, &Vector3::zeros(), dt);
        let speed2 = x[3] * x[3] + x[4] * x[4] + x[5] * x[5];
        if !x.iter().all(|e| e.is_finite()) || speed2 > 2500.0 {
            diverged = true;
            break;
        }
        let h = s.last().map(|q: &Sample| q.heading);
        s.push(sample(v, &x, &u(t + dt), t + dt, h));
    }
    Record { s, diverged }
}

fn hold(throttle: f64, c_mm: f64) -> impl Fn(f64) -> Controls {
    move |_| Controls { throttle, offset_cmd: c_mm * 1e-3 }
}

#[test]
fn trim_converges_and_matches_the_prototype() {
    // free-flight design (spec §3.1: 0.6340, −7.970°, 4.785 Hz, 5.54°) at the default 20/3 ms step;
    // the prototype ran the v0 drive (ideal 3.7 V source, symmetric gear efficiency)
    let t0 = std::time::Instant::now();
    let (_, tr, _) = trimmed(Params { motor: Motor::v0(), ..Params::free_flight() });
    println!(
        "free flight: throttle {:.4} i_t {:.3}° f {:.4} Hz mean pitch {:.3}° section pitch {:.3}° V {:.4} P {:.4} W residual {:.1e} ({:?})",
        tr.throttle,
        tr.tail_incidence.to_degrees(),
        tr.frequency,
        tr.pitch_mean.to_degrees(),
        tr.pitch_section.to_degrees(),
        tr.airspeed,
        tr.power,
        tr.residual,
        t0.elapsed()
    );
    assert!(tr.residual < 1e-7, "residual {}", tr.residual);
    assert!((tr.airspeed - 5.0).abs() < 1e-6);
    // the prototype (no moving-part terms, no apparent mass of the body's motion) trims at
    // throttle 0.634, i_t −7.97°, 4.785 Hz; the wings' relative momentum and apparent mass in the
    // body (docs/model.md §6.1, §6.2) move the trim to 0.6215, −7.64°, 4.705 Hz
    assert!((tr.throttle - 0.6215).abs() < 0.01, "throttle {}", tr.throttle);
    assert!((tr.tail_incidence.to_degrees() + 7.64).abs() < 0.2, "i_t {}", tr.tail_incidence);
    assert!((tr.frequency - 4.705).abs() < 0.05, "f {}", tr.frequency);
    assert!((tr.pitch_mean.to_degrees() - 5.54).abs() < 0.3, "pitch {}", tr.pitch_mean);
    // section pitch: prototype 8.903° (spec §3.1, X0); battery power 0.337 W (here 0.325 W)
    assert!((tr.pitch_section.to_degrees() - 8.903).abs() < 0.5, "{}", tr.pitch_section);
    assert!((tr.power - 0.325).abs() < 0.01, "power {}", tr.power);

    // paper preset (spec §3.1: 0.6027, −4.222°, 4.545 Hz, 4.65°), at 5 ms, the prototype's step
    // (its own 10 ms default is inside RK4's stability interval too, discrete roll −128.2 1/s,
    // docs/flight_modes.md "Physics step", but no turn-convergence run backs it for this preset)
    let mut p = Params { motor: Motor::v0(), ..Params::paper() };
    p.numerics.dt = 0.005;
    let (_, tr, _) = trimmed(p);
    println!(
        "paper: throttle {:.4} i_t {:.3}° f {:.4} Hz mean pitch {:.3}° P {:.4} W",
        tr.throttle,
        tr.tail_incidence.to_degrees(),
        tr.frequency,
        tr.pitch_mean.to_degrees(),
        tr.power
    );
    assert!((tr.throttle - 0.6027).abs() < 0.01, "throttle {}", tr.throttle);
    assert!((tr.tail_incidence.to_degrees() + 4.222).abs() < 0.2, "i_t {}", tr.tail_incidence);
    assert!((tr.frequency - 4.545).abs() < 0.05, "f {}", tr.frequency);
    assert!((tr.pitch_mean.to_degrees() - 4.65).abs() < 0.3, "pitch {}", tr.pitch_mean);
}

/// Largest |altitude|, the cycle-mean airspeed band, the lateral drift and the heading change
/// of the hands-off trimmed vehicle over 10 s.
fn hands_off(p: Params) -> (f64, f64, f64, f64, f64) {
    let (p, tr, v) = trimmed(p);
    let r = fly(&p, &v, &tr.state, 10.0, hold(tr.throttle, 0.0));
    assert!(!r.diverged);
    let period = 1.0 / tr.frequency;
    let max_dz = r.s.iter().map(|s| s.pos.z.abs()).fold(0.0, f64::max);
    let mut dv = 0.0f64;
    let mut t = period;
    while t <= 10.0 {
        dv = dv.max((r.mean(t, period, |s| s.speed) - 5.0).abs());
        t += 0.05;
    }
    let end = r.at(10.0);
    let max_roll = r.s.iter().map(|s| s.roll.abs()).fold(0.0, f64::max);
    (max_dz, dv, end.pos.y, end.heading.to_degrees(), max_roll.to_degrees())
}

#[test]
fn untouched_trimmed_vehicle_holds_altitude_speed_and_heading() {
    let (dz, dv, y, psi, roll) = hands_off(Params::free_flight());
    println!(
        "hands-off 10 s: max |Δz| {dz:.4} m, max |cycle-mean V − 5| {dv:.4} m/s, lateral drift {y:+.4} m, heading change {psi:+.4}°, max |roll| {roll:.4}°"
    );
    assert!(dz < 0.1, "altitude {dz}");
    assert!(dv < 0.1, "airspeed {dv}");
    // measured: y ≈ +3.2 m, ψ ≈ +9.2° (a slow left turn, 0.9 °/s; v1.0 body: −0.11 m, −0.2°):
    // the moving parts' terms (docs/model.md §6.1) with a drive that spins one way break the
    // mirror symmetry more than the v1.0 reaction did (not yet attributed term by term)
    assert!(y.abs() < 5.0, "lateral drift {y}");
    assert!(psi.abs() < 12.0, "heading change {psi}");
    assert!(roll < 1.0, "roll {roll}");

    // without the mechanism's inertial reaction the vehicle is an exact mirror image: no drift
    let mut p = Params::free_flight();
    p.body.inertial_reaction = false;
    let (dz0, dv0, y0, psi0, roll0) = hands_off(p);
    println!(
        "without the inertial reaction: max |Δz| {dz0:.4} m, max |V̄ − 5| {dv0:.4} m/s, drift {y0:+.2e} m, heading {psi0:+.2e}°, max |roll| {roll0:.2e}°"
    );
    assert!(dz0 < 0.1 && dv0 < 0.1);
    assert!(y0.abs() < 1e-9, "drift without reaction {y0}");
    assert!(psi0.abs() < 1e-9, "heading without reaction {psi0}");
}

/// Fly the trimmed vehicle with c held at `c_mm` from t = 0 (servo-limited) at trim throttle.
fn c_hold(p: &Params, tr: &Trim, v: &Vehicle, c_mm: f64, duration: f64) -> Record {
    let r = fly(p, v, &tr.state, duration, hold(tr.throttle, c_mm));
    assert!(!r.diverged, "c = {c_mm} diverged");
    r
}

#[test]
fn offset_steps_turn_the_vehicle_with_mirror_symmetry() {
    let (p, tr, v) = trimmed(Params::free_flight());
    let period = 1.0 / tr.frequency;
    let plus = c_hold(&p, &tr, &v, 2.5, 10.0);
    let minus = c_hold(&p, &tr, &v, -2.5, 10.0);
    for t in [2.0, 5.0] {
        let (hp, hm) = (plus.at(t).heading.to_degrees(), minus.at(t).heading.to_degrees());
        let bp = plus.mean(t, period, |s| s.roll).to_degrees();
        let bm = minus.mean(t, period, |s| s.roll).to_degrees();
        println!(
            "t = {t} s: c = +2.5 mm ψ {hp:+.2}° φ̄ {bp:+.2}°   c = −2.5 mm ψ {hm:+.2}° φ̄ {bm:+.2}°   mirror error {:.3} %",
            100.0 * (hp + hm).abs() / hp.abs()
        );
        // c > 0 turns LEFT (heading increasing) with the left wing down (bank < 0)
        assert!(hp > 10.0, "heading {hp} at {t}");
        assert!(bp < -5.0, "bank {bp} at {t}");
        assert!(hm < -10.0 && bm > 5.0);
        // the drive spins one way only: with the moving parts' terms (docs/model.md §6.1) it
        // breaks the mirror a little (heading 3.6 % at 2 s, 4.7 % at 5 s; bank 5.7 % at 5 s)
        assert!((hp + hm).abs() < 0.06 * hp.abs(), "mirror heading {hp} {hm}");
        assert!((bp + bm).abs() < 0.08 * bp.abs(), "mirror bank {bp} {bm}");
    }
    // the heading keeps increasing (a steady turn, not a transient)
    let mut last = 0.0;
    for k in 1..=10 {
        let h = plus.at(k as f64).heading;
        assert!(h > last, "heading not increasing at {k} s");
        last = h;
    }
    // steady turn rates after settling (t = 8–10 s), against flight_dynamics.md §4.3
    // (22.5 °/s at 1 mm, 50 °/s at 2.5 mm; spec §3.5: 22.9 / 51) and their bank (−11.4°, −25.2°)
    let one = c_hold(&p, &tr, &v, 1.0, 10.0);
    let five = c_hold(&p, &tr, &v, 5.0, 10.0);
    for (c, r, rate_ref, bank_ref) in
        [(1.0, &one, 22.5, -11.4), (2.5, &plus, 50.0, -25.2), (5.0, &five, 67.0, -34.0)]
    {
        let rate = (r.at(10.0).heading - r.at(8.0).heading).to_degrees() / 2.0;
        let bank = r.mean(10.0, 2.0, |s| s.roll).to_degrees();
        let speed = r.mean(10.0, 2.0, |s| s.speed);
        let sink = (r.at(10.0).pos.z - r.at(8.0).pos.z) / 2.0;
        let coordinated = -fastmath::atan(speed * rate.to_radians() / 9.81).to_degrees();
        println!(
            "c = {c} mm held: heading rate {rate:.1} °/s (FD {rate_ref}), bank {bank:.1}° (FD {bank_ref}; coordinated {coordinated:.1}°), V {speed:.2} m/s, climb {sink:+.3} m/s, Δz(10 s) {:+.2} m",
            r.at(10.0).pos.z
        );
        assert!((rate - rate_ref).abs() < 0.2 * rate_ref, "turn rate {rate} vs {rate_ref}");
        assert!((bank - bank_ref).abs() < 0.2 * bank_ref.abs(), "bank {bank} vs {bank_ref}");
        // a coordinated turn: bank ≈ −atan(V ψ̇ / g)
        assert!((bank - coordinated).abs() < 2.0, "bank {bank} vs coordinated {coordinated}");
    }
}

/// Heading [deg] and altitude [m] at 5 s after a +2.5 mm offset step at physics step `dt`
/// (`None` if the run diverged), the trim, and the record.
fn step_response(dt: f64) -> (Option<(f64, f64)>, Trim, Record) {
    let mut p = Params::free_flight();
    p.numerics.dt = dt;
    let (p, tr, v) = trimmed(p);
    let r = fly(&p, &v, &tr.state, 5.0, hold(tr.throttle, 2.5));
    let end = r.at(5.0);
    let ok = !r.diverged && (end.t - 5.0).abs() < 1e-9;
    (ok.then(|| (end.heading.to_degrees(), end.pos.z)), tr, r)
}

/// Largest |roll − roll_ref| [deg] at the 50 Hz control instants of the 5 s step response:
/// the whole trajectory, not only its end (an end value can pass by cancellation: the heading
/// at 5 s is 0.005° off at 20/3 ms and 0.002° at 10 ms).
fn max_roll_error(r: &Record, reference: &Record) -> f64 {
    (0..=250)
        .map(|j| {
            let t = j as f64 * 0.02;
            (r.at(t).roll - reference.at(t).roll).abs().to_degrees()
        })
        .fold(0.0, f64::max)
}

#[test]
fn physics_step_convergence_picks_three_substeps_per_control_step() {
    // the default is 20/3 ms: 3 RK4 steps (12 derivative evaluations) per 20 ms control step
    let default_dt = Params::free_flight().numerics.dt;
    assert_eq!(default_dt, 1.0 / 150.0);
    assert_eq!(default_dt, aifm_core::env::MAX_FREE_FLIGHT_DT);
    let (reference, _, ref_record) = step_response(0.001);
    let (h_ref, z_ref) = reference.expect("1 ms run");
    println!("dt = 1 ms: ψ(5 s) {h_ref:.3}°, z(5 s) {z_ref:+.4} m");
    let mut within = Vec::new();
    let mut roll_errors = Vec::new();
    // 12.5 ms is past the knee: the roll mode (λ dt = −2.2) is still stable at the trim, but
    // the roll trajectory's error jumps ~70× from 10 ms
    for dt in [0.0025, 0.005, 1.0 / 150.0, 0.01, 0.0125] {
        let (r, tr, record) = step_response(dt);
        match r {
            Some((h, z)) => {
                let roll_err = max_roll_error(&record, &ref_record);
                let ok = (h - h_ref).abs() < 0.5 && (z - z_ref).abs() < 0.02 && roll_err < 0.05;
                println!(
                    "dt = {:.2} ms: trim throttle {:.4} f {:.4} Hz; ψ(5 s) {h:.3}° (Δ {:+.3}°), z(5 s) {z:+.4} m (Δ {:+.4} m), max roll error {roll_err:.4}° → {}",
                    dt * 1e3,
                    tr.throttle,
                    tr.frequency,
                    h - h_ref,
                    z - z_ref,
                    if ok { "within" } else { "NOT within" }
                );
                within.push((dt, ok));
                roll_errors.push(roll_err);
                if dt == default_dt {
                    // the default's own error, far inside the criterion (0.5°, 2 cm, 0.05°)
                    assert!((h - h_ref).abs() < 0.05, "heading error {}", h - h_ref);
                    assert!((z - z_ref).abs() < 0.002, "altitude error {}", z - z_ref);
                    assert!(roll_err < 0.005, "roll error {roll_err}");
                }
            }
            None => {
                println!(
                    "dt = {:.2} ms: trim throttle {:.4} f {:.4} Hz; the run DIVERGED",
                    dt * 1e3,
                    tr.throttle,
                    tr.frequency
                );
                within.push((dt, false));
            }
        }
    }
    assert_eq!(
        within,
        vec![(0.0025, true), (0.005, true), (1.0 / 150.0, true), (0.01, true), (0.0125, false)]
    );
    // RK4's global error is O(dt⁴): from 5 ms to 10 ms the roll trajectory's error grows by
    // more than 2⁴/2 (an integrator of order < 4 would not). 10 ms passes at the trim but is not
    // the default: the Recovery task's upsets need 20/3 ms (tests/tasks.rs)
    assert!(roll_errors[3] > 8.0 * roll_errors[1], "roll errors {roll_errors:?}");
    // 10 ms passes since the wings' apparent mass is in the body (docs/model.md §6.2): it adds
    // 55-59 % to I_xx, so the roll subsidence (−283 1/s without it) stays inside RK4's
    // stability interval (|λ dt| < 2.785) at 10 ms; before, 10 ms grew the discrete roll mode
    let mut p = Params::free_flight();
    p.numerics.dt = 0.01;
    let (p, tr, _) = trimmed(p);
    let fa = floquet::floquet(&p, &tr, &FloquetOptions::default()).unwrap();
    let roll = fa.mode(ModeKind::RollSubsidence).unwrap();
    println!(
        "dt = 10 ms: discrete roll mode {:+.2} 1/s (μ = {:.2} per cycle)",
        roll.re,
        fastmath::hypot(roll.multiplier.re, roll.multiplier.im)
    );
    assert!(roll.re < 0.0, "roll mode at 10 ms {}", roll.re);
}

#[test]
fn motor_energy_balance_in_free_flight() {
    // a climbing left turn (throttle +0.1, c = +2.5 mm held): the battery-energy state is the
    // RK4 integral of u·V·i; compare with Simpson's rule on the per-step samples of u·V_oc·i
    let (p, tr, v) = trimmed(Params::free_flight());
    let r = fly(&p, &v, &tr.state, 2.0, hold(tr.throttle + 0.1, 2.5));
    assert!(!r.diverged);
    let n = r.s.len() - 1;
    assert_eq!(n % 2, 0);
    let dt = p.numerics.dt;
    let mut e_int = r.s[0].power + r.s[n].power;
    for i in 1..n {
        e_int += if i % 2 == 1 { 4.0 } else { 2.0 } * r.s[i].power;
    }
    e_int *= dt / 3.0;
    let e_state = r.s[n].energy;
    println!(
        "energy over 2 s: state {e_state:.6} J, Simpson ∫u·V·i dt {e_int:.6} J (rel. diff {:.2e}); mean power {:.4} W (trim {:.4} W)",
        (e_state - e_int) / e_int,
        e_state / 2.0,
        tr.power
    );
    assert!(((e_state - e_int) / e_int).abs() < 1e-4, "{e_state} vs {e_int}");
    // more throttle draws more power than the trim
    assert!(e_state / 2.0 > 1.2 * tr.power);
    // one trimmed cycle: state energy / period = the trim's mean battery power
    let one = fly(&p, &v, &tr.state, 1.0 / tr.frequency, hold(tr.throttle, 0.0));
    let e = one.s.last().unwrap().energy;
    println!("one trimmed cycle: {:.4} W (trim {:.4} W)", e * tr.frequency, tr.power);
    assert!((e * tr.frequency - tr.power).abs() < 0.02 * tr.power);
}

#[test]
fn paper_preset_spirals_and_free_flight_design_recovers() {
    // a 1° right-wing-down bank on the section, hands off
    let bank0 = 1f64.to_radians();
    let run = |mut p: Params| {
        p.numerics.dt = 0.005;
        let (p, tr, v) = trimmed(p);
        let st = floquet::reduced_states(&FloquetOptions::default());
        let mut z = floquet::reduce(&tr.state, &st);
        let i = st.iter().position(|s| *s == ReducedState::Roll).unwrap();
        z[i] += bank0;
        let x0 = floquet::expand(&tr.state, &DVector::from(z), &st);
        let r = fly(&p, &v, &x0, 6.0, hold(tr.throttle, 0.0));
        (r, 1.0 / tr.frequency, p, tr)
    };
    let (paper, period, pp, ptr) = run(Params::paper());
    let (ff, ffperiod, _, _) = run(Params::free_flight());
    // the free-flight design's own orbit banks and turns slowly (the drive's gyroscopic
    // moment, see the hands-off test): the recovery is measured against it
    let ff0 = {
        let mut p = Params::free_flight();
        p.numerics.dt = 0.005;
        let (p, tr, v) = trimmed(p);
        fly(&p, &v, &tr.state, 6.0, hold(tr.throttle, 0.0))
    };
    println!("t [s] | paper φ̄ [°] ψ [°] z [m] V [m/s] | free-flight φ̄ [°] ψ [°]");
    for t in [1.0, 2.0, 3.0, 4.0, 5.0, 6.0] {
        let a = paper.at(t);
        println!(
            "{t:.0} | {:+.2} {:+.2} {:+.3} {:.2} | {:+.3} {:+.3}",
            paper.mean(t, period, |s| s.roll).to_degrees(),
            a.heading.to_degrees(),
            a.pos.z,
            paper.mean(t, period, |s| s.speed),
            ff.mean(t, ffperiod, |s| s.roll).to_degrees(),
            ff.at(t).heading.to_degrees()
        );
    }
    assert!(!paper.diverged && !ff.diverged);
    let b = |r: &Record, per: f64, t: f64| r.mean(t, per, |s| s.roll);
    // paper: the bank grows, to the right, and the vehicle turns right ever faster
    let (b2, b6) = (b(&paper, period, 2.0), b(&paper, period, 6.0));
    let growth = fastmath::ln(b6 / b2) / 4.0;
    let fa = floquet::floquet(&pp, &ptr, &FloquetOptions::default()).unwrap();
    let spiral = fa.mode(ModeKind::Spiral).unwrap().re;
    println!("paper: bank growth rate 2–6 s {growth:.3} 1/s, Floquet spiral {spiral:.3} 1/s");
    assert!(b2 > 0.0 && b6 > 3.0 * b2, "bank {b2} → {b6}");
    assert!((growth - spiral).abs() < 0.1, "growth {growth} vs spiral {spiral}");
    let psi = |t: f64| paper.at(t).heading;
    assert!(psi(6.0) < psi(4.0) && psi(4.0) - psi(6.0) > psi(2.0) - psi(4.0), "heading");
    // the free-flight design rolls back towards level
    let rel = |t: f64| b(&ff, ffperiod, t) - b(&ff0, ffperiod, t);
    let (f1, f6) = (rel(1.0), rel(6.0));
    assert!(f6.abs() < 0.3 * f1.abs(), "free-flight bank {f1} → {f6}");
}

#[test]
fn floquet_modes_match_the_prototype() {
    let t0 = std::time::Instant::now();
    let (p, tr, fa) =
        floquet::analyse(&Params::free_flight(), 5.0, &FloquetOptions::default()).unwrap();
    println!(
        "free flight (dt {} ms, T {:.4} s):\n{}",
        p.numerics.dt * 1e3,
        fa.orbit.period,
        fa.markdown_table()
    );
    let m = |k: ModeKind| fa.mode(k).unwrap_or_else(|| panic!("no {k:?}"));
    // spec §3.8 item 3: spiral −0.40 ± 0.05, DR −5.0 ± 0.5 and 11.2 ± 0.5, phugoid −0.26 ± 0.05
    // and 2.94 ± 0.15
    assert!((m(ModeKind::Spiral).re + 0.40).abs() < 0.05);
    let dr = m(ModeKind::DutchRoll);
    assert!((dr.re + 5.0).abs() < 0.5 && (dr.im - 11.2).abs() < 0.5);
    let ph = m(ModeKind::Phugoid);
    assert!((ph.re + 0.26).abs() < 0.05 && (ph.im - 2.94).abs() < 0.15);
    // heave / downwash lag −8.79 (FD §3.2)
    assert!((m(ModeKind::Heave).re + 8.79).abs() < 0.3);
    // short period: mean Re of its two exponents ≈ −23.2 (FD: −23.2 ± 2.3i, aliased)
    let sp: Vec<f64> =
        fa.modes.iter().filter(|x| x.kind == ModeKind::ShortPeriod).map(|x| x.re).collect();
    let sp_mean = sp.iter().sum::<f64>() / sp.len() as f64;
    assert!((sp_mean + 23.2).abs() < 2.0, "short period {sp:?}");
    // fast modes from the Lyapunov exponents: roll ≈ −171 1/s at the default 20/3 ms (the
    // wings' roll apparent mass, docs/model.md §6.2, adds 55-59 % to I_xx: −179 at 1 ms, −283
    // without it), crank
    let roll = m(ModeKind::RollSubsidence);
    assert!(!roll.resolved && roll.re < -150.0, "roll {}", roll.re);
    assert!(m(ModeKind::Crank).re < -50.0);
    // all modes stable on the free-flight design, the orbit is a fixed point, and the
    // lateral/longitudinal coupling of the (slightly asymmetric) orbit is small
    assert!(fa.max_growth_rate() < 0.0);
    assert!(fa.orbit.residual < 1e-10, "{}", fa.orbit.residual);
    assert!(fa.coupling < 0.05, "coupling {}", fa.coupling);
    assert!(tr.residual < 1e-7);

    // paper preset at 5 ms: spiral +0.43 ± 0.05, DR −6.05 ± 12.99i, phugoid −0.28 ± 2.24i
    let mut pp = Params::paper();
    pp.numerics.dt = 0.005;
    let (_, _, fp) = floquet::analyse(&pp, 5.0, &FloquetOptions::default()).unwrap();
    println!("paper (dt 5 ms, T {:.4} s):\n{}", fp.orbit.period, fp.markdown_table());
    let mp = |k: ModeKind| fp.mode(k).unwrap_or_else(|| panic!("no {k:?}"));
    assert!((mp(ModeKind::Spiral).re - 0.43).abs() < 0.05);
    let dr = mp(ModeKind::DutchRoll);
    assert!((dr.re + 6.05).abs() < 0.5 && (dr.im - 12.99).abs() < 0.5);
    let ph = mp(ModeKind::Phugoid);
    assert!((ph.re + 0.28).abs() < 0.05 && (ph.im - 2.24).abs() < 0.15);
    let sp = mp(ModeKind::ShortPeriod);
    assert!((sp.re + 23.6).abs() < 1.0 && sp.pair);

    // with heading and altitude included, two neutral exponents appear and nothing else moves
    let opts =
        FloquetOptions { include_heading: true, include_altitude: true, ..Default::default() };
    let fn_ = floquet::floquet(&p, &tr, &opts).unwrap();
    let neutral: Vec<f64> = fn_
        .modes
        .iter()
        .filter(|x| x.kind == ModeKind::Neutral)
        .map(|x| fastmath::hypot(x.re, x.im))
        .collect();
    assert_eq!(neutral.len(), 2);
    assert!(neutral.iter().all(|x| *x < 1e-6), "{neutral:?}");
    let s2 = fn_.mode(ModeKind::Spiral).unwrap().re;
    assert!((s2 - m(ModeKind::Spiral).re).abs() < 1e-4, "{s2}");
    println!("Floquet test took {:?}", t0.elapsed());
}
