//! Tethered test bed against the reference tables of docs/model.md §11
//! (restated there from the reference scripts' outputs `aero_out.txt` and `dyn_out.txt`).
//!
//! * constant crank speed, U = 5 m/s, θa = 4°, 4 Hz (§4.1 first table);
//! * the U = 0 bench (§4.3 model columns);
//! * motor driven at throttle 0.5424 (§4.1 second table, `dyn_out.txt`), and the motor-driven
//!   roll moment of docs/model.md §11 and §9.
//!
//! Run with `--nocapture` to see the measured rows.

mod common;

use aifm_core::params::{Motor, Params};
use aifm_core::tethered::{CycleMeans, TetheredDrive, TetheredSample};
use common::*;

/// One row of docs/model.md §11 (constant crank speed, aero_out.txt BASELINE).
struct AeroRow {
    c_mm: f64,
    lift: [f64; 2],
    thrust_mn: [f64; 2],
    roll: f64,
    yaw: f64,
    aero_power: f64,
    aero_torque_peak: f64,
    crank_torque_mean: f64,
}

const AERO_TABLE: [AeroRow; 3] = [
    AeroRow {
        c_mm: -5.0,
        lift: [0.0744, 0.0714],
        thrust_mn: [1.0, 12.0],
        roll: 3.81e-5,
        yaw: -2.30e-3,
        aero_power: 0.1160,
        aero_torque_peak: 2.116e-2,
        crank_torque_mean: 4.614e-3,
    },
    AeroRow {
        c_mm: 0.0,
        lift: [0.0736, 0.0736],
        thrust_mn: [4.5, 4.5],
        roll: 0.0,
        yaw: 0.0,
        aero_power: 0.0956,
        aero_torque_peak: 1.737e-2,
        crank_torque_mean: 3.806e-3,
    },
    AeroRow {
        c_mm: 5.0,
        lift: [0.0714, 0.0744],
        thrust_mn: [12.0, 1.0],
        roll: -3.81e-5,
        yaw: 2.30e-3,
        aero_power: 0.1160,
        aero_torque_peak: 2.116e-2,
        crank_torque_mean: 4.614e-3,
    },
];

/// Peak over the sampled cycle of the aerodynamic crank torque −Q_aero (the reference's
/// "peak aero crank torque"; the bed's crank torque also carries the inertia term ½J'q̇²).
fn aero_torque_peak(p: &Params, c_mm: f64, samples: &[TetheredSample]) -> f64 {
    let b = bed(p, 5.0, TetheredDrive::Frequency(4.0), c_mm);
    samples.iter().map(|s| -b.evaluate(s.q1, s.q1_rate, s.offset).q_aero).fold(f64::MIN, f64::max)
}

fn check_constant_speed_row(m: &CycleMeans, r: &AeroRow, label: &str) {
    let c = r.c_mm;
    assert_rel(&format!("{label} c={c} L_R"), m.lift_right_n, r.lift[0], 0.01);
    assert_rel(&format!("{label} c={c} L_L"), m.lift_left_n, r.lift[1], 0.01);
    assert_rel(&format!("{label} c={c} L_tot"), m.lift_n(), r.lift[0] + r.lift[1], 0.01);
    assert_abs(&format!("{label} c={c} T_R"), m.thrust_right_n, r.thrust_mn[0] * 1e-3, 0.2e-3);
    assert_abs(&format!("{label} c={c} T_L"), m.thrust_left_n, r.thrust_mn[1] * 1e-3, 0.2e-3);
    assert_abs(
        &format!("{label} c={c} T_tot"),
        m.thrust_n(),
        (r.thrust_mn[0] + r.thrust_mn[1]) * 1e-3,
        0.2e-3,
    );
    assert_rel(&format!("{label} c={c} P_aero"), m.aero_power_w, r.aero_power, 0.01);
    assert_rel(
        &format!("{label} c={c} mean crank torque"),
        m.crank_torque_mean_nm,
        r.crank_torque_mean,
        0.01,
    );
    assert_eq!(m.separated_fraction, 0.0, "{label} c={c}: separated fraction");
    assert_abs(&format!("{label} c={c} f"), m.frequency_hz, 4.0, 1e-9);
    if c == 0.0 {
        assert_eq!(m.roll_moment_nm, 0.0, "{label}: roll at c = 0");
        assert_eq!(m.yaw_moment_nm, 0.0, "{label}: yaw at c = 0");
    } else {
        assert_rel(&format!("{label} c={c} M_x"), m.roll_moment_nm, r.roll, 0.10);
    }
}

#[test]
fn constant_speed_matches_physics_md_table_4_1() {
    let p = Params::paper();
    assert!(p.aero.pitching_couples, "the paper preset adds the chordwise couples");
    let mut q = Params::paper();
    q.aero.pitching_couples = false;
    for r in &AERO_TABLE {
        let (m, samples) = constant_speed(&p, 5.0, r.c_mm);
        let (m0, _) = constant_speed(&q, 5.0, r.c_mm);
        let peak = aero_torque_peak(&p, r.c_mm, &samples);
        println!("{}", row("couples on", &m));
        println!("{}", row("couples off", &m0));
        println!("    peak aero crank torque −Q_aero = {peak:.4e} N m");
        check_constant_speed_row(&m, r, "couples on");
        check_constant_speed_row(&m0, r, "couples off");
        // the couples act about the spar: they leave lift, thrust, hinge moment and power alone
        assert_eq!(m.lift_right_n, m0.lift_right_n);
        assert_eq!(m.thrust_left_n, m0.thrust_left_n);
        assert_eq!(m.aero_power_w, m0.aero_power_w);
        assert_rel(&format!("c={} peak aero crank torque", r.c_mm), peak, r.aero_torque_peak, 0.02);
        if r.c_mm != 0.0 {
            // reference scalar formula (couples off) within 1 %; with the couples about the
            // tilted spar the yaw moment grows to ≈ 2.38e-3, within 5 % of the reference
            assert_rel(&format!("c={} M_z couples off", r.c_mm), m0.yaw_moment_nm, r.yaw, 0.01);
            assert_rel(&format!("c={} M_z couples on", r.c_mm), m.yaw_moment_nm, r.yaw, 0.05);
            assert!(
                m.yaw_moment_nm.abs() > m0.yaw_moment_nm.abs() * 1.02,
                "the couples should add ≈ +3.5 % yaw: {} vs {}",
                m.yaw_moment_nm,
                m0.yaw_moment_nm
            );
        }
    }
}

#[test]
fn bench_at_zero_airspeed_matches_physics_md_table_4_3() {
    // (c, F_x [mN], F_z [mN], M_x, M_z) from aero_out.txt, β0 = 1.5 rows
    let table = [
        (-5.0, 7.76, 0.07, 3.58e-5, -1.28e-3),
        (0.0, 4.68, -0.04, 0.0, 0.0),
        (5.0, 7.76, 0.07, -3.58e-5, 1.28e-3),
    ];
    let p = Params::paper();
    let mut q = Params::paper();
    q.aero.pitching_couples = false;
    for (c, fx, fz, mx, mz) in table {
        let (m, _) = constant_speed(&p, 0.0, c);
        let (m0, _) = constant_speed(&q, 0.0, c);
        println!("{}", row("U=0 couples on", &m));
        println!("{}", row("U=0 couples off", &m0));
        for (label, m) in [("couples on", &m), ("couples off", &m0)] {
            let f_x = m.thrust_n();
            let f_z = m.lift_n();
            assert_rel(&format!("U=0 {label} c={c} F_x"), f_x, fx * 1e-3, 0.01);
            // a rigid symmetric-stroke wing gives ≈ 0 mean vertical force at U = 0
            assert_abs(&format!("U=0 {label} c={c} F_z"), f_z, fz * 1e-3, 0.15e-3);
            // U = 0 uses the separated branch only (1 up to the rounding of the time integral)
            assert_abs(&format!("U=0 {label} c={c} separated"), m.separated_fraction, 1.0, 1e-12);
            if c == 0.0 {
                assert_eq!(m.roll_moment_nm, 0.0);
                assert_eq!(m.yaw_moment_nm, 0.0);
            } else {
                assert_rel(&format!("U=0 {label} c={c} M_x"), m.roll_moment_nm, mx, 0.02);
            }
        }
        if c != 0.0 {
            // the reference's scalar yaw formula: couples off within 1 %; with the
            // couples the cross-flow force acts at c/2 behind the tilted spar: within 3 %
            assert_rel(&format!("U=0 c={c} M_z couples off"), m0.yaw_moment_nm, mz, 0.01);
            assert_rel(&format!("U=0 c={c} M_z couples on"), m.yaw_moment_nm, mz, 0.03);
        }
        // the trend the seed measured: c = ±5 gives ≈ 66 % more thrust than c = 0
    }
    let t = |c: f64| {
        let (m, _) = constant_speed(&p, 0.0, c);
        m.thrust_n()
    };
    let gain = t(5.0) / t(0.0) - 1.0;
    assert!((0.60..0.72).contains(&gain), "U = 0 thrust gain at c = 5: {gain}");
}

#[test]
fn motor_driven_matches_dyn_out() {
    // (c, f [Hz], peak crank torque, mean crank torque, mean current, battery power) dyn_out.txt
    let table = [
        (-5.0, 3.940, 1.233e-2, 4.312e-3, 0.159, 0.319),
        (0.0, 3.984, 1.140e-2, 3.803e-3, 0.150, 0.300),
        (5.0, 3.940, 1.233e-2, 4.312e-3, 0.159, 0.319),
    ];
    // the reference is the v0 drive (ideal 3.7 V source, symmetric η, instant duty)
    let p = Params { motor: Motor::v0(), ..Params::paper() };
    for (c, f, peak, mean, i, pw) in table {
        let (m, _) = motor(&p, 5.0, THROTTLE, c);
        println!("{}", row("motor", &m));
        assert_rel(&format!("motor c={c} f"), m.frequency_hz, f, 0.005);
        assert_rel(&format!("motor c={c} peak crank torque"), m.crank_torque_peak_nm, peak, 0.03);
        assert_rel(&format!("motor c={c} mean crank torque"), m.crank_torque_mean_nm, mean, 0.03);
        assert_rel(&format!("motor c={c} mean current"), m.current_mean_a, i, 0.03);
        assert_rel(&format!("motor c={c} battery power"), m.power_w, pw, 0.03);
        assert_eq!(m.separated_fraction, 0.0, "motor c={c}: separated fraction");
        // crank-speed ripple ≈ 26 % at c = 0 and 28 % at ±5 (dyn_out.txt)
        let ripple = if c == 0.0 { 0.2599 } else { 0.2816 };
        assert_rel(&format!("motor c={c} speed ripple"), m.speed_ripple, ripple, 0.05);
    }
}

#[test]
fn motor_driven_roll_moment_has_the_opposite_sign_of_the_constant_speed_case() {
    // docs/model.md §11: with the motor the roll moment at c = +5 is positive and ≈ 19× larger
    // than the constant-speed −3.8e-5 (+7.2e-4 at 4.00 Hz; +7.39e-4 at u = 0.5424, 3.94 Hz in
    // docs/model.md §9's Python reference run).
    let p = Params::paper();
    let (m, _) = motor(&p, 5.0, THROTTLE, 5.0);
    let (k, _) = constant_speed(&p, 5.0, 5.0);
    println!(
        "motor c=+5 M_x = {:+.4e}, constant speed {:+.4e}",
        m.roll_moment_nm, k.roll_moment_nm
    );
    assert!(m.roll_moment_nm > 0.0 && k.roll_moment_nm < 0.0);
    assert_rel("motor c=+5 M_x", m.roll_moment_nm, 7.39e-4, 0.05);
    // perf_limit.md: L = 0.1336 N at c = +5 in the same run
    assert_rel("motor c=+5 L_tot", m.lift_n(), 0.1336, 0.01);
}

#[test]
fn motor_driven_at_four_hertz_matches_perf_limit() {
    // docs/model.md §9 (Rust prototype, motor driven, throttle trimmed to 4.00 Hz):
    // L = 0.1365 N at c = 0 and 0.1339 N at ±5 (7–8 % below the constant-speed table),
    // M_x = +7.2e-4 and M_z = +1.95e-3 N m at c = +5; the v0 drive, as the reference ran
    let p = Params { motor: Motor::v0(), ..Params::paper() };
    let (u0, m0) = trim_throttle(&p, 0.0, 4.0);
    let (u5, m5) = trim_throttle(&p, 5.0, 4.0);
    println!("{} (throttle {u0:.5})", row("motor 4.00 Hz", &m0));
    println!("{} (throttle {u5:.5})", row("motor 4.00 Hz", &m5));
    assert_rel("4 Hz c=0 throttle", u0, THROTTLE, 0.005);
    assert_rel("4 Hz c=0 L_tot", m0.lift_n(), 0.1365, 0.005);
    assert_rel("4 Hz c=5 L_tot", m5.lift_n(), 0.1339, 0.005);
    assert_rel("4 Hz c=5 M_x", m5.roll_moment_nm, 7.2e-4, 0.05);
    assert_rel("4 Hz c=5 M_z", m5.yaw_moment_nm, 1.95e-3, 0.03);
    // docs/model.md §11: the motor-driven lift is 7–9 % below the constant-speed value
    let (k0, _) = constant_speed(&p, 5.0, 0.0);
    let drop = (m0.lift_n()) / (k0.lift_n()) - 1.0;
    assert!((-0.09..-0.06).contains(&drop), "motor-driven lift drop {:.2} %", 100.0 * drop);
}

#[test]
fn skin_friction_laws_differ_by_less_than_a_tenth_of_a_millinewton() {
    // docs/model.md §4 / aero_out.txt: turbulent (table 4.1) T_tot = 13.0 / 9.0 mN, laminar
    // variant 12.9 / 8.9 mN; the law changes the thrust by ≤ 0.1 mN and nothing else visibly
    use aifm_core::params::SkinFriction;
    for (c, turbulent, laminar) in [(-5.0, 13.0e-3, 12.9e-3), (0.0, 9.0e-3, 8.9e-3)] {
        let mut pt = Params::paper();
        pt.aero.skin_friction = SkinFriction::Turbulent;
        let mut pl = Params::paper();
        pl.aero.skin_friction = SkinFriction::Laminar;
        let (mt, _) = constant_speed(&pt, 5.0, c);
        let (ml, _) = constant_speed(&pl, 5.0, c);
        let (tt, tl) = (mt.thrust_n(), ml.thrust_n());
        println!("c={c}: T turbulent {:.4} mN, laminar {:.4} mN", tt * 1e3, tl * 1e3);
        assert_abs(&format!("c={c} T_tot turbulent"), tt, turbulent, 0.06e-3);
        assert_abs(&format!("c={c} T_tot laminar"), tl, laminar, 0.06e-3);
        assert!(tt > tl && tt - tl < 0.1e-3, "c={c}: {tt} vs {tl}");
        let (lt, ll) = (mt.lift_n(), ml.lift_n());
        assert_rel(&format!("c={c} lift independent of the friction law"), ll, lt, 1e-3);
    }
}
