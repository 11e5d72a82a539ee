//! Left/right wing asymmetry (docs/model.md §4.7, issue 17 point 4): a hand-built vehicle's
//! wings differ in lifting area and root angle, which gives roll and yaw moments with the
//! gearbox centred, as the seed bench measured at c = 0; the v1 domain randomisation draws both.

mod common;

use aifm_core::flapping::FlapOutput;
use aifm_core::params::Params;
use aifm_core::realism::{Randomization, RANDOMIZATION_DRAWS, V1_RANDOMIZATION_DRAWS};
use aifm_core::tethered::TetheredDrive;
use common::*;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use std::f64::consts::TAU;

/// Crank-angle means over one cycle at 4 Hz, U = 5 m/s, c = 0: (both wings' moment, the right
/// wing's moment) about the hinge-line centre [N m].
fn cycle_moments(p: &Params) -> (Vector3<f64>, Vector3<f64>) {
    let b = bed(p, 5.0, TetheredDrive::Frequency(4.0), 0.0);
    let outs: Vec<FlapOutput> =
        (0..720).map(|i| b.evaluate(i as f64 * TAU / 720.0, TAU * 4.0, 0.0)).collect();
    let n = outs.len() as f64;
    let total = outs.iter().map(|o| o.right.moment + o.left.moment).sum::<Vector3<f64>>() / n;
    let right = outs.iter().map(|o| o.right.moment).sum::<Vector3<f64>>() / n;
    (total, right)
}

#[test]
fn a_larger_right_wing_rolls_left_and_yaws_left_at_zero_offset() {
    // δ_A scales the right wing's loads by 1 + δ_A/2 and the left's by 1 − δ_A/2. At c = 0 the
    // wings are mirror images (the left wing's M_x, M_z are minus the right's), so the pair's
    // moments are δ_A times one wing's: M_x = δ_A M_x,R (< 0: the right wing rises) and
    // M_z = δ_A M_z,R (> 0: more thrust on the right turns the nose left).
    let nominal = Params::free_flight();
    let (sym, right) = cycle_moments(&nominal);
    assert!(sym.x.abs() < 1e-15 && sym.z.abs() < 1e-15, "symmetric vehicle: {sym:?}");
    let mut p = nominal.clone();
    p.asymmetry.area = 0.03;
    let (m, _) = cycle_moments(&p);
    println!(
        "δ_A = 3 %: M_x {:.3e} N m, M_z {:.3e} N m (one wing {:.3e}, {:.3e})",
        m.x, m.z, right.x, right.z
    );
    assert!(m.x < 0.0 && m.z > 0.0, "a larger right wing rolls and yaws left: {m:?}");
    assert_rel("M_x", m.x, 0.03 * right.x, 1e-9);
    assert_rel("M_z", m.z, 0.03 * right.z, 1e-9);
}

#[test]
fn a_root_angle_difference_gives_the_symmetric_sensitivity_at_zero_offset() {
    // Right spar at Γ + δ_Γ/2, left at Γ − δ_Γ/2: to first order the pair's roll and yaw moments
    // are δ_Γ ∂M_R/∂Γ (the left wing's change mirrors the right's), with ∂M_R/∂Γ the right
    // wing's sensitivity to the common root dihedral of the symmetric vehicle.
    let nominal = Params::free_flight();
    let d = 1.0f64.to_radians();
    let h = 0.5f64.to_radians();
    let moved = |dg: f64| {
        let mut p = nominal.clone();
        p.wing.root_dihedral += dg;
        cycle_moments(&p).1
    };
    let slope = (moved(h) - moved(-h)) / (2.0 * h);
    let mut p = nominal.clone();
    p.asymmetry.root_angle = d;
    let (m, _) = cycle_moments(&p);
    println!(
        "δ_Γ = 1°: M_x {:.3e}, M_z {:.3e} N m; δ_Γ ∂M_R/∂Γ = {:.3e}, {:.3e}",
        m.x,
        m.z,
        d * slope.x,
        d * slope.z
    );
    assert!(m.x.abs() > 1e-6, "a 1° root-angle difference rolls the vehicle: {m:?}");
    assert_rel("M_x", m.x, d * slope.x, 0.02);
    assert_abs("M_z", m.z, d * slope.z, 0.02 * (d * slope.x).abs());
}

#[test]
fn v1_randomisation_draws_the_wing_asymmetry_per_seed_inside_its_range() {
    let nominal = Params::free_flight();
    let r = Randomization { enabled: true, ..Randomization::v1() };
    r.validate().unwrap();
    assert!(r.wing_area_asymmetry > 0.0 && r.wing_root_angle_deg > 0.0);
    let mut seen = Vec::new();
    for seed in 0..200u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let u: [f64; RANDOMIZATION_DRAWS] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let w: [f64; V1_RANDOMIZATION_DRAWS] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let mut p = r.apply(&nominal, &u);
        r.apply_v1(&mut p, &w);
        p.validate().expect("drawn parameters validate");
        let (a, g) = (p.asymmetry.area, p.asymmetry.root_angle);
        assert!(a.abs() <= r.wing_area_asymmetry, "area asymmetry {a}");
        assert!(g.abs() <= r.wing_root_angle_deg.to_radians() * (1.0 + 1e-12), "root angle {g}");
        seen.push([a, g]);
    }
    for i in 0..2 {
        let mut distinct: Vec<u64> = seen.iter().map(|s| s[i].to_bits()).collect();
        distinct.sort();
        distinct.dedup();
        assert!(distinct.len() > 190, "asymmetry {i}: only {} distinct values", distinct.len());
        let (lo, hi) =
            seen.iter().fold((f64::MAX, f64::MIN), |(l, h), s| (l.min(s[i]), h.max(s[i])));
        let half = [r.wing_area_asymmetry, r.wing_root_angle_deg.to_radians()][i];
        assert!(lo < -0.8 * half && hi > 0.8 * half, "asymmetry {i} spans [{lo}, {hi}] of ±{half}");
    }
}
