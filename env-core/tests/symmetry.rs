//! Left/right symmetry of the mirror gearbox (docs/model.md §2, §11 items 2 and 4):
//!
//! * at c = 0 the roll and yaw moments vanish at every instant, and the two wings carry the
//!   same loads, at constant crank speed and with the motor;
//! * every left/right quantity at c = −5 equals its mirror at c = +5, with M_x and M_z
//!   changing sign, instantaneously and in the cycle means;
//! * the single-crank-pin reading breaks the symmetry at c = 0 (small negative roll moment).

mod common;

use aifm_core::flapping::FlapOutput;
use aifm_core::params::{GearboxReading, Params};
use aifm_core::tethered::{TetheredBed, TetheredDrive};
use common::*;
use std::f64::consts::TAU;

/// Largest |M_x|, |M_z| and largest |L_R − L_L|, |T_R − T_L| over the given outputs.
fn asymmetry(outs: &[FlapOutput]) -> (f64, f64) {
    let mut moment: f64 = 0.0;
    let mut load: f64 = 0.0;
    for o in outs {
        let m = o.right.moment + o.left.moment;
        moment = moment.max(m.x.abs()).max(m.z.abs());
        load = load
            .max((o.right.lift - o.left.lift).abs())
            .max((o.right.thrust - o.left.thrust).abs());
    }
    (moment, load)
}

#[test]
fn roll_and_yaw_vanish_at_every_instant_at_zero_offset() {
    let p = Params::paper();
    // constant crank speed: evaluate every 0.5° of a cycle at 4 Hz
    let b = bed(&p, 5.0, TetheredDrive::Frequency(4.0), 0.0);
    let outs: Vec<FlapOutput> =
        (0..720).map(|i| b.evaluate(i as f64 * TAU / 720.0, TAU * 4.0, 0.0)).collect();
    let (moment, load) = asymmetry(&outs);
    let scale = outs.iter().map(|o| (o.right.moment.x).abs()).fold(0.0, f64::max);
    println!("constant speed c=0: max |M_x|,|M_z| = {moment:e}, max |ΔL|,|ΔT| = {load:e} (one wing's |M_x| up to {scale:.3e})");
    assert!(scale > 1e-3, "one wing's roll moment is large; only the sum cancels");
    assert!(moment < 1e-15, "mirror gearbox, c = 0: M_x, M_z must vanish, got {moment:e}");
    assert!(load < 1e-15, "mirror gearbox, c = 0: L_R = L_L, T_R = T_L, got {load:e}");

    // motor driven: the sampled last cycle of a run (states from the integrator), and the
    // drive evaluated there (crank acceleration included)
    let mut b = bed(&p, 5.0, TetheredDrive::Throttle(THROTTLE), 0.0);
    let (m, samples) = b.run_cycles(1.0, 1);
    assert_eq!(samples.len(), 361);
    for s in &samples {
        assert!(s.moment[0].abs() < 1e-15 && s.moment[2].abs() < 1e-15, "sample {s:?}");
        assert!((s.lift[0] - s.lift[1]).abs() < 1e-15 && (s.thrust[0] - s.thrust[1]).abs() < 1e-15);
        assert_eq!(s.q4, s.q7);
        assert_eq!(s.offset, 0.0);
    }
    let outs: Vec<FlapOutput> =
        samples.iter().map(|s| b.evaluate(s.q1, s.q1_rate, s.offset)).collect();
    let (moment, load) = asymmetry(&outs);
    println!("motor c=0: max |M_x|,|M_z| = {moment:e}, max |ΔL|,|ΔT| = {load:e}");
    assert!(outs.iter().any(|o| o.crank_acc.abs() > 10.0), "the motor-driven crank accelerates");
    assert!(moment < 1e-15 && load < 1e-15);
    assert!(m.roll_moment_nm.abs() < 1e-15 && m.yaw_moment_nm.abs() < 1e-15, "{m:?}");
    assert_eq!(m.lift_right_n, m.lift_left_n);
    assert_eq!(m.thrust_right_n, m.thrust_left_n);
}

/// |a − b| ≤ 1e-12 · max(|a|, |b|, floor).
#[track_caller]
fn assert_close(what: &str, a: f64, b: f64, floor: f64) {
    let tol = 1e-12 * a.abs().max(b.abs()).max(floor);
    assert!((a - b).abs() <= tol, "{what}: {a:e} vs {b:e} (|Δ| = {:e} > {tol:e})", (a - b).abs());
}

fn assert_mirror(plus: &FlapOutput, minus: &FlapOutput, at: &str) {
    let (r, l) = (&plus.right, &minus.left);
    assert_close(&format!("{at} lift R(+c) = L(−c)"), r.lift, l.lift, 1e-3);
    assert_close(&format!("{at} lift L(+c) = R(−c)"), plus.left.lift, minus.right.lift, 1e-3);
    assert_close(&format!("{at} thrust R(+c) = L(−c)"), r.thrust, l.thrust, 1e-3);
    assert_close(&format!("{at} thrust L(+c) = R(−c)"), plus.left.thrust, minus.right.thrust, 1e-3);
    assert_close(&format!("{at} hinge R(+c) = L(−c)"), r.hinge, l.hinge, 1e-4);
    assert_close(&format!("{at} hinge L(+c) = R(−c)"), plus.left.hinge, minus.right.hinge, 1e-4);
    assert_close(&format!("{at} attached"), r.attached, l.attached, 1.0);
    let (mp, mm) = (plus.right.moment + plus.left.moment, minus.right.moment + minus.left.moment);
    assert_close(&format!("{at} M_x(+c) = −M_x(−c)"), mp.x, -mm.x, 1e-4);
    assert_close(&format!("{at} M_y(+c) = M_y(−c)"), mp.y, mm.y, 1e-4);
    assert_close(&format!("{at} M_z(+c) = −M_z(−c)"), mp.z, -mm.z, 1e-4);
    // per-wing moments mirror too: (x, y, z) → (−x, y, −z)
    assert_close(&format!("{at} wing M_x"), r.moment.x, -l.moment.x, 1e-4);
    assert_close(&format!("{at} wing M_z"), r.moment.z, -l.moment.z, 1e-4);
    assert_close(&format!("{at} wing F_y"), r.force.y, -l.force.y, 1e-3);
    assert_close(&format!("{at} wing F_z"), r.force.z, l.force.z, 1e-3);
    let (kp, km) = (plus.kin.right_wing(), minus.kin.left_wing());
    assert_close(&format!("{at} q4(+c) = q7(−c)"), kp.angle(), km.angle(), 1.0);
    assert_close(&format!("{at} q4'(+c) = q7'(−c)"), kp.d[0], km.d[0], 1.0);
    assert_close(&format!("{at} crank acc"), plus.crank_acc, minus.crank_acc, 10.0);
    assert_close(&format!("{at} crank torque"), plus.crank_torque, minus.crank_torque, 1e-3);
    assert_close(&format!("{at} Q_aero"), plus.q_aero, minus.q_aero, 1e-3);
    assert_close(&format!("{at} J"), plus.inertia.j, minus.inertia.j, 1e-5);
    assert_close(&format!("{at} J_am"), plus.added_inertia, minus.added_inertia, 1e-6);
    assert_close(&format!("{at} current"), plus.motor.current, minus.motor.current, 0.1);
}

#[test]
fn offsets_of_opposite_sign_are_mirror_images() {
    let p = Params::paper();
    for c_mm in [5.0, 2.0] {
        for drive in [TetheredDrive::Frequency(4.0), TetheredDrive::Throttle(THROTTLE)] {
            let bp = bed(&p, 5.0, drive, c_mm);
            let bm = bed(&p, 5.0, drive, -c_mm);
            // instantaneous: a grid of crank angles and rates
            for i in 0..144 {
                let q1 = i as f64 * TAU / 144.0;
                for rate in [18.0, 25.0, 31.0] {
                    let (op, om) =
                        (bp.evaluate(q1, rate, c_mm * 1e-3), bm.evaluate(q1, rate, -c_mm * 1e-3));
                    assert_mirror(&op, &om, &format!("{drive:?} c=±{c_mm} q1={q1:.3} rate={rate}"));
                }
            }
            // cycle means of whole runs
            let run = |c: f64| match drive {
                TetheredDrive::Frequency(_) => constant_speed(&p, 5.0, c),
                TetheredDrive::Throttle(u) => motor(&p, 5.0, u, c),
            };
            let ((mp, sp), (mm, sm)) = (run(c_mm), run(-c_mm));
            let at = format!("{drive:?} c=±{c_mm} means");
            assert_close(&format!("{at} L_R(+) = L_L(−)"), mp.lift_right_n, mm.lift_left_n, 1e-3);
            assert_close(&format!("{at} L_L(+) = L_R(−)"), mp.lift_left_n, mm.lift_right_n, 1e-3);
            assert_close(
                &format!("{at} T_R(+) = T_L(−)"),
                mp.thrust_right_n,
                mm.thrust_left_n,
                1e-3,
            );
            assert_close(
                &format!("{at} T_L(+) = T_R(−)"),
                mp.thrust_left_n,
                mm.thrust_right_n,
                1e-3,
            );
            assert_close(&format!("{at} M_x"), mp.roll_moment_nm, -mm.roll_moment_nm, 1e-4);
            assert_close(&format!("{at} M_y"), mp.pitch_moment_nm, mm.pitch_moment_nm, 1e-4);
            assert_close(&format!("{at} M_z"), mp.yaw_moment_nm, -mm.yaw_moment_nm, 1e-4);
            assert_close(&format!("{at} f"), mp.frequency_hz, mm.frequency_hz, 1.0);
            assert_close(
                &format!("{at} τ peak"),
                mp.crank_torque_peak_nm,
                mm.crank_torque_peak_nm,
                1e-3,
            );
            assert_close(
                &format!("{at} τ mean"),
                mp.crank_torque_mean_nm,
                mm.crank_torque_mean_nm,
                1e-3,
            );
            assert_close(&format!("{at} P"), mp.power_w, mm.power_w, 0.1);
            assert_close(&format!("{at} P_aero"), mp.aero_power_w, mm.aero_power_w, 0.1);
            assert_close(
                &format!("{at} Φ_R(+) = Φ_L(−)"),
                mp.amplitude_right_deg,
                mm.amplitude_left_deg,
                1.0,
            );
            assert!(mp.roll_moment_nm != 0.0 && mp.yaw_moment_nm > 0.0, "{mp:?}");
            for (a, b) in sp.iter().zip(&sm) {
                assert_close(&format!("{at} sample L"), a.lift[0], b.lift[1], 1e-3);
                assert_close(&format!("{at} sample T"), a.thrust[0], b.thrust[1], 1e-3);
                assert_close(&format!("{at} sample M_x"), a.moment[0], -b.moment[0], 1e-4);
                assert_close(&format!("{at} sample M_z"), a.moment[2], -b.moment[2], 1e-4);
                assert_close(&format!("{at} sample q̇1"), a.q1_rate, b.q1_rate, 10.0);
                assert_close(&format!("{at} sample q4 = q7"), a.q4, b.q7, 1.0);
            }
        }
    }
}

#[test]
fn single_crank_pin_gives_a_small_negative_roll_moment_at_zero_offset() {
    let mut p = Params::paper();
    p.linkage.gearbox = GearboxReading::Single;
    let mut q = p.clone();
    q.aero.pitching_couples = false;
    let (m, _) = constant_speed(&p, 5.0, 0.0);
    let (m0, _) = constant_speed(&q, 5.0, 0.0);
    println!("{}", row("single", &m));
    println!("{}", row("single, no cpl", &m0));
    // aero_out.txt "gearbox=single": M_x = −2.85e-5, M_z = −4.78e-6 at c = 0
    for m in [&m, &m0] {
        assert!(m.roll_moment_nm < -1e-5 && m.roll_moment_nm > -1e-4, "{}", m.roll_moment_nm);
        assert_rel("single c=0 M_x", m.roll_moment_nm, -2.85e-5, 0.10);
        // lift and thrust within 0.4 mN of the mirror gearbox (docs/model.md §11 variants)
        assert_abs("single c=0 L_tot", m.lift_n(), 0.1471, 0.4e-3);
        assert_abs("single c=0 T_tot", m.thrust_n(), 9.0e-3, 0.4e-3);
    }
    assert_rel("single c=0 M_z, couples off", m0.yaw_moment_nm, -4.78e-6, 0.10);
    // the reversals stay at 90°/270° for both wings: still in phase
    for a in [m.reversal_right_deg, m.reversal_left_deg] {
        assert!((a[0] - 90.0).abs() < 0.1 && (a[1] - 270.0).abs() < 0.1, "{a:?}");
    }
    // and a motor-driven crank with one pin is not mirror-symmetric at c = 0 either
    let mut b = TetheredBed::new(
        &p,
        aifm_core::tethered::TetheredConfig {
            speed: 5.0,
            theta_a: theta_a(),
            drive: TetheredDrive::Throttle(THROTTLE),
            offset: 0.0,
        },
    )
    .unwrap();
    let (mm, _) = b.run_cycles(1.0, 2);
    println!("{}", row("single motor", &mm));
    assert!(mm.roll_moment_nm.abs() > 1e-6, "{}", mm.roll_moment_nm);
}
