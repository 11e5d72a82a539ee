//! Low airspeed (docs/model.md §4, §11 item 5): the attached-flow model divides by U, so below
//! U_hi = 1.5 m/s it is blended (C¹ smoothstep) into the separated branch, which is used alone
//! below U_lo = 0.5 m/s. At fixed crank states, sweeping U from 0 to 3 m/s in 0.01 m/s steps,
//! every output must be finite and continuous, in particular across the blend-band edges.

mod common;

use aifm_core::flapping::{Drive, FlapOutput, FlappingModel};
use aifm_core::params::Params;
use common::uniform_inflow;
use nalgebra::Vector3;
use std::f64::consts::TAU;

/// Drive evaluated at a crank state in the tethered bed's uniform inflow of speed `u`.
fn eval(m: &FlappingModel, u: f64, q1_deg: f64, rate: f64, c: f64, drive: Drive) -> FlapOutput {
    let th = 4f64.to_radians();
    m.evaluate(q1_deg.to_radians(), rate, c, drive, [0.0, -9.81], Vector3::zeros(), |_, _, _, f| {
        uniform_inflow(u, th, f.normal)
    })
}

/// The outputs followed along the sweep.
fn outputs(o: &FlapOutput) -> [f64; 6] {
    let m = o.right.moment + o.left.moment;
    [
        o.right.lift + o.left.lift,
        o.right.thrust + o.left.thrust,
        o.right.hinge,
        o.left.hinge,
        m.x,
        m.z,
    ]
}
const NAMES: [&str; 6] = ["lift", "thrust", "hinge R", "hinge L", "M_x", "M_z"];

fn all_finite(o: &FlapOutput) -> bool {
    let v = [
        o.crank_acc,
        o.crank_torque,
        o.q_aero,
        o.added_inertia,
        o.right.lift,
        o.left.lift,
        o.right.thrust,
        o.left.thrust,
        o.right.hinge,
        o.left.hinge,
        o.right.hinge_qdd,
        o.left.hinge_qdd,
        o.right.attached,
        o.left.attached,
    ];
    v.iter().all(|x| x.is_finite())
        && [o.right.force, o.left.force, o.right.moment, o.left.moment]
            .iter()
            .all(|w| w.iter().all(|x| x.is_finite()))
}

const ANGLES: [f64; 8] = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 330.0];

#[test]
fn forces_are_finite_and_continuous_from_zero_to_three_metres_per_second() {
    let p = Params::paper();
    let model = FlappingModel::new(&p);
    let rate = TAU * 4.0;
    let speeds: Vec<f64> = (0..=300).map(|i| i as f64 * 0.01).collect();
    // worst neighbour step / scale: up to 1.6 m/s (blend band) and over the whole sweep
    let (mut worst_low, mut worst_all) = ([0.0f64; 6], [0.0f64; 6]);
    let mut worst_kink: f64 = 0.0;
    for c in [0.0, 5e-3] {
        for drive in [Drive::PrescribedSpeed, Drive::Throttle(0.5424), Drive::Coast] {
            let at = |q1: f64, u: f64| eval(&model, u, q1, rate, c, drive);
            let sweeps: Vec<Vec<[f64; 6]>> = ANGLES
                .iter()
                .map(|&q1| {
                    speeds
                        .iter()
                        .map(|&u| {
                            let o = at(q1, u);
                            assert!(all_finite(&o), "non-finite at U={u} q1={q1} c={c} {drive:?}");
                            assert!((0.0..=1.0).contains(&o.right.attached));
                            outputs(&o)
                        })
                        .collect()
                })
                .collect();
            // scales over the whole sweep (all crank angles and speeds): forces share the
            // largest |lift|, |thrust|; each moment has its own largest magnitude
            let max_of = |k: usize| sweeps.iter().flatten().map(|v| v[k].abs()).fold(0.0, f64::max);
            let fscale = max_of(0).max(max_of(1));
            let scales: Vec<f64> =
                (0..6).map(|k| if k < 2 { fscale } else { max_of(k).max(1e-9) }).collect();
            for (q1, vals) in ANGLES.iter().zip(&sweeps) {
                for k in 0..6 {
                    let scale = scales[k];
                    let tag = format!("{} at q1={q1} c={c} {drive:?}", NAMES[k]);
                    let jumps: Vec<f64> =
                        vals.windows(2).map(|w| (w[1][k] - w[0][k]).abs()).collect();
                    let (i_max, jump) = jumps.iter().copied().enumerate().fold((0, 0.0), |a, b| {
                        if b.1 > a.1 {
                            b
                        } else {
                            a
                        }
                    });
                    let low = jumps[..160].iter().copied().fold(0.0, f64::max) / scale;
                    worst_low[k] = worst_low[k].max(low);
                    worst_all[k] = worst_all[k].max(jump / scale);
                    // up to the top of the blend band the steps are small everywhere
                    assert!(low < 0.02, "{tag}: steps by {:.2} % below 1.6 m/s", 100.0 * low);
                    // above it the stall switch (δ = 1°) can reattach a strip within ≈ 0.1 m/s:
                    // bound the step, then refine the worst step 100× to show it is a steep
                    // but continuous change, not a discontinuity
                    assert!(jump < 0.07 * scale, "{tag}: steps by {:.2} %", 100.0 * jump / scale);
                    let (u0, u1) = (speeds[i_max], speeds[i_max + 1]);
                    let fine: Vec<f64> = (0..=100)
                        .map(|j| outputs(&at(*q1, u0 + (u1 - u0) * j as f64 / 100.0))[k])
                        .collect();
                    let sub = fine.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
                    assert!(
                        sub <= 0.05 * jump + 1e-12 * scale,
                        "{tag}: the step {jump:e} at U={u0} does not shrink when refined ({sub:e})"
                    );
                    // the blend edges: the step across U_lo and U_hi matches the steps next to
                    // it (C¹ blend: the first difference is continuous)
                    for edge in [50usize, 150] {
                        let d = |i: usize| vals[i + 1][k] - vals[i][k];
                        let (before, across, after) =
                            (d(edge - 2), d(edge - 1) + d(edge), d(edge + 1));
                        let kink = (across - before - after).abs() / scale;
                        worst_kink = worst_kink.max(kink);
                        assert!(kink < 1e-3, "{tag}: kink {kink:e} at U={}", edge as f64 * 0.01);
                    }
                }
            }
        }
    }
    let show = |w: [f64; 6]| {
        NAMES.iter().zip(w).map(|(n, x)| format!("{n} {:.3} %", 100.0 * x)).collect::<Vec<_>>()
    };
    println!("largest neighbour step / scale, 0..1.6 m/s: {:?}", show(worst_low));
    println!("largest neighbour step / scale, 0..3 m/s:   {:?}", show(worst_all));
    println!("largest second difference at the blend edges / scale: {worst_kink:e}");
}

#[test]
fn no_step_at_the_blend_edges_and_at_rest() {
    let p = Params::paper();
    let model = FlappingModel::new(&p);
    let rate = TAU * 4.0;
    let mut worst: f64 = 0.0;
    for c in [0.0, 5e-3] {
        for q1 in ANGLES {
            for (a, b) in [(0.5, 0.5), (1.5, 1.5), (0.0, 0.0)] {
                let lo = eval(&model, (a - 1e-9f64).max(0.0), q1, rate, c, Drive::Throttle(0.5424));
                let hi = eval(&model, b + 1e-9, q1, rate, c, Drive::Throttle(0.5424));
                let (vl, vh) = (outputs(&lo), outputs(&hi));
                let scale = vl[0].abs().max(vl[1].abs()).max(1e-3);
                for k in 0..6 {
                    let d = (vh[k] - vl[k]).abs() / scale;
                    worst = worst.max(d);
                    assert!(d < 1e-6, "{} steps by {d:e} at U={a} q1={q1} c={c}", NAMES[k]);
                }
                let d = (hi.crank_acc - lo.crank_acc).abs() / lo.crank_acc.abs().max(1.0);
                assert!(d < 1e-6, "crank acceleration steps by {d:e} at U={a} q1={q1} c={c}");
            }
        }
    }
    println!("largest relative step over ±1e-9 m/s at U = 0, 0.5, 1.5: {worst:e}");
    // the attached weight is exactly 0 below U_lo and the blend covers [U_lo, U_hi]
    let o = eval(&model, 0.49, 200.0, rate, 0.0, Drive::PrescribedSpeed);
    assert_eq!(o.right.attached, 0.0);
    let mid = eval(&model, 1.0, 0.0, rate, 0.0, Drive::PrescribedSpeed);
    assert!(mid.right.attached > 0.0 && mid.right.attached < 1.0, "{}", mid.right.attached);
}

#[test]
fn a_stopped_crank_in_still_air_carries_no_load() {
    // q̇1 = 0, U = 0: no flow at all, so every aerodynamic output is exactly zero and finite
    let p = Params::paper();
    let model = FlappingModel::new(&p);
    for q1 in ANGLES {
        let o = eval(&model, 0.0, q1, 0.0, 2e-3, Drive::PrescribedSpeed);
        assert!(all_finite(&o));
        assert_eq!(o.q_aero, 0.0, "q1={q1}");
        assert_eq!(o.right.force.norm() + o.left.force.norm(), 0.0, "q1={q1}");
        assert_eq!(o.right.moment.norm() + o.left.moment.norm(), 0.0, "q1={q1}");
        // holding the crank takes exactly the gravity torque V'
        assert_eq!(o.crank_torque, o.inertia.dv, "q1={q1}");
        // released, the crank moves under gravity only: q̈1 = −V'/(J + J_am)
        let f = eval(&model, 0.0, q1, 0.0, 2e-3, Drive::Coast);
        assert!(all_finite(&f));
        let expected = -f.inertia.dv / (f.inertia.j + f.added_inertia);
        assert!(f.added_inertia > 0.0, "the air's apparent mass is carried as inertia");
        assert!((f.crank_acc - expected).abs() <= 1e-12 * expected.abs(), "q1={q1}");
    }
}

#[test]
fn the_sweep_sees_the_same_inflow_as_the_tethered_bed() {
    // the closure above reproduces TetheredBed's uniform inflow
    let p = Params::paper();
    let model = FlappingModel::new(&p);
    for u in [0.0, 0.5, 1.0, 1.5, 3.0] {
        let b = common::bed(&p, u, aifm_core::tethered::TetheredDrive::Frequency(4.0), 5.0);
        for q1 in ANGLES {
            let a = b.evaluate(q1.to_radians(), 25.0, 5e-3);
            let o = eval(&model, u, q1, 25.0, 5e-3, Drive::PrescribedSpeed);
            let (va, vo) = (outputs(&a), outputs(&o));
            for k in 0..6 {
                let tol = 1e-12 * va[k].abs().max(1e-6);
                assert!((va[k] - vo[k]).abs() <= tol, "{} at U={u} q1={q1}", NAMES[k]);
            }
        }
    }
}
