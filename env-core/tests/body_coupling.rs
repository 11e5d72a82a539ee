//! The body's coupling to the spinning drive (docs/model.md §6): the reaction of the rotor, the
//! intermediate gear shaft and the crank follows the gear train's senses of rotation.

use aifm_core::params::Params;
use aifm_core::vehicle::{Controls, Vehicle, IQ1D};
use nalgebra::Vector3;

#[test]
fn drive_angular_momentum_follows_the_gear_train_in_vacuum() {
    // Vacuum, no gravity, body at rest, motor at full throttle: the crank spins up and the body
    // rolls against it. Nothing external acts, so the roll angular momentum of body + drive is
    // conserved. The drive's momentum is computed here from the gear train itself (two-stage
    // spur reduction: the rotor turns with the crank at N q̇1, the intermediate shaft against
    // them at √N q̇1, its inertia given reflected to the crank), not from the model's lumped
    // coefficient. The symmetric wings (gearbox centred) add nothing about x. The v0 model
    // took the intermediate shaft with the crank's sense and its reflected inertia (48 % more
    // drive momentum than this balance allows).
    let mut p = Params::free_flight();
    p.aero.rho = 0.0;
    p.gravity = 0.0;
    let v = Vehicle::new(&p).expect("valid parameters");
    let mut x = v.level_state(0.0, 0.0, 0.0, 20.0);
    let u = Controls { throttle: 1.0, offset_cmd: 0.0 };
    let (m, n) = (&p.masses, p.motor.gear_ratio);
    let l1 = p.linkage.l1_mm * 1e-3;
    let rotor = |q1d: f64| m.rotor_inertia * (n * q1d);
    let intermediate = |q1d: f64| (m.gear_inertia / n) * (-n.sqrt() * q1d);
    let crank = |q1d: f64| m.m1 * l1 * l1 / 3.0 * q1d;
    // drive momentum along −x (the crank turns about −x as q1 grows)
    let h_drive = |q1d: f64| -(rotor(q1d) + intermediate(q1d) + crank(q1d));
    let ixx = p.body.inertia[0];
    let (mut peak, mut worst) = (0.0_f64, 0.0_f64);
    for _ in 0..1500 {
        v.step(&mut x, &u, &Vector3::zeros(), 2e-4);
        let total = ixx * x[10] + h_drive(x[IQ1D]);
        peak = peak.max(h_drive(x[IQ1D]).abs());
        worst = worst.max(total.abs());
    }
    assert!(x[IQ1D] > 20.0, "the crank spun up: {} rad/s", x[IQ1D]);
    assert!(worst < 1e-9 * peak, "roll momentum drifts by {worst:e} of a drive momentum {peak:e}");
}
