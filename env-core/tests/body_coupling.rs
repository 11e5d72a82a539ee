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
    // coefficient (the body's and the wings' momentum are the model's, `Vehicle::momentum`,
    // which `vacuum_momentum_of_body_wings_and_drive_converges_at_fourth_order` checks). The v0 model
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
    let h_model = aifm_core::vehicle::spin_momentum_per_crank_rate(&p);
    let (mut peak, mut worst) = (0.0_f64, 0.0_f64);
    for _ in 0..1500 {
        v.step(&mut x, &u, &Vector3::zeros(), 2e-4);
        // the model's total angular momentum (world frame) with its drive part −h q̇1 x̂_b
        // replaced by the gear train's: the body, the wings and this drive
        let att = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            x[6], x[7], x[8], x[9],
        ));
        let x_axis = att * Vector3::x();
        let l = v.momentum(&x).1 + x_axis * (h_model * x[IQ1D]);
        let total = (l + x_axis * h_drive(x[IQ1D])).x;
        peak = peak.max(h_drive(x[IQ1D]).abs());
        worst = worst.max(total.abs());
    }
    assert!(x[IQ1D] > 20.0, "the crank spun up: {} rad/s", x[IQ1D]);
    // truncation error of the flapping wings at dt = 0.2 ms: 5e-8 of the drive momentum
    assert!(worst < 1e-6 * peak, "roll momentum drifts by {worst:e} of a drive momentum {peak:e}");
}

/// Largest drift of the total linear and angular momentum (body + wings + drive) from their
/// initial values over 0.2 s in vacuum, each divided by the peak momentum of the moving parts.
fn vacuum_momentum_drift(dt: f64) -> (f64, f64) {
    use aifm_core::vehicle::IC;
    let mut p = Params::free_flight();
    p.aero.rho = 0.0;
    p.gravity = 0.0;
    let v = Vehicle::new(&p).expect("valid parameters");
    // crank already turning at 120 rad/s, gearbox held off-centre (asymmetric strokes: every
    // component of the coupling is exercised), body at rest and rolled/pitched off the axes
    let mut x = v.level_state(0.0, 0.3, 120.0, 0.0);
    x[IC] = 2e-3;
    let u = Controls { throttle: 0.6, offset_cmd: 2e-3 };
    let (p0, l0) = v.momentum(&x);
    let m = p.mass;
    let i0 = v.mass_props().inertia_b();
    let (mut dp, mut dl, mut peak_p, mut peak_l) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let steps = (0.2 / dt).round() as usize;
    for _ in 0..steps {
        v.step(&mut x, &u, &Vector3::zeros(), dt);
        let (pt, lt) = v.momentum(&x);
        let pos = Vector3::new(x[0], x[1], x[2]);
        let vel = Vector3::new(x[3], x[4], x[5]);
        let att = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            x[6], x[7], x[8], x[9],
        ));
        let w = Vector3::new(x[10], x[11], x[12]);
        // the moving parts' own share: total less the rigid body at its mean pose
        let parts_p = pt - vel * m;
        let parts_l = lt - pos.cross(&pt) - att * (i0 * w);
        peak_p = peak_p.max(parts_p.norm());
        peak_l = peak_l.max(parts_l.norm());
        dp = dp.max((pt - p0).norm());
        dl = dl.max((lt - l0).norm());
    }
    assert!(x[IQ1D] > 50.0, "the crank kept turning: {} rad/s", x[IQ1D]);
    (dp / peak_p, dl / peak_l)
}

#[test]
fn vacuum_momentum_of_body_wings_and_drive_converges_at_fourth_order() {
    // ρ = 0, g = 0, motor on: nothing external acts, so the linear and angular momentum of the
    // body, the flapping wings and the spinning drive stay constant; the integrator's
    // truncation error is all that moves them, so the drift falls 16-fold per halving of dt.
    // The v0/v1.0 body (a constant-inertia rigid body pushed by −m a_rel and −h_rel°, no
    // ω × h_rel, (dI/dt) ω, ω̇ × S, 2 ω × S°, ω × (ω × S)) drifts by a fixed fraction of the
    // wings' momentum whatever the step.
    let dts = [1e-3, 5e-4, 2.5e-4];
    let drift: Vec<(f64, f64)> = dts.iter().map(|&dt| vacuum_momentum_drift(dt)).collect();
    for (dt, (dp, dl)) in dts.iter().zip(&drift) {
        println!(
            "dt {:.2e} s: linear drift {dp:.3e}, angular drift {dl:.3e} of the parts' peak",
            dt
        );
    }
    for k in 1..dts.len() {
        for (what, a, b) in
            [("linear", drift[k - 1].0, drift[k].0), ("angular", drift[k - 1].1, drift[k].1)]
        {
            let ratio = a / b;
            assert!(
                (11.0..24.0).contains(&ratio),
                "{what} momentum drift falls {ratio:.2}x from dt {} to {} (4th order: 16x)",
                dts[k - 1],
                dts[k]
            );
        }
    }
    assert!(drift[0].0 < 1e-3 && drift[0].1 < 1e-3, "drift at dt = 1 ms: {:?}", drift[0]);
}

#[test]
fn a_body_released_in_still_air_heaves_against_the_wings_apparent_mass() {
    // Crank stopped, body released from rest, level, in still air: nothing moves through the
    // air yet, so the only aerodynamic load is the apparent mass of the wing sections, which
    // resists the body's own acceleration. The body falls at g·M/(M + m_am), m_am = Σ ρπc²/4 dr
    // (n_c · ẑ)² over both wings' strips, halved because the flow is separated at U = 0
    // (docs/model.md §6.2). The mechanism's masses are zero (the crank stays put: no weight on
    // the linkage; an ideal driver at duty 0), the hinge line is over the CG and the chord has no incidence or twist, so heave
    // couples to nothing else. The v1.0 body fell at g: the air's apparent mass entered the
    // crank equation only.
    let mut p = Params::free_flight();
    let m = &mut p.masses;
    (m.m1, m.m2, m.m3, m.m4, m.m5, m.slider, m.wing, m.wing_inertia) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    p.body.hinge_x = 0.0;
    p.wing.theta_w = 0.0;
    p.wing.beta0 = 0.0;
    // the default ESC's smoothed diode passes a trickle of current at duty 0 and rest
    p.motor.esc = aifm_core::params::Esc::Ideal;
    let v = Vehicle::new(&p).expect("valid parameters");
    let x = v.level_state(0.0, 0.0, 0.0, 20.0);
    let u = Controls { throttle: 0.0, offset_cmd: 0.0 };
    let (dx, diag) = v.derivative(&x, &u, &Vector3::zeros());
    assert_eq!(diag.crank_acc, 0.0, "the crank stays stopped");
    let (flap, ..) = v.evaluate(&x, &u, &Vector3::zeros());
    let strips = v.flapping().wing.strips();
    let n_z: f64 = flap.right_frame.normal.z;
    assert!((n_z - flap.left_frame.normal.z).abs() < 1e-15);
    let m_am: f64 = 2.0
        * strips
            .iter()
            .map(|s| 0.5 * p.aero.rho * std::f64::consts::PI * s.chord * s.chord / 4.0 * s.dr)
            .sum::<f64>()
        * n_z
        * n_z;
    let expected = -p.gravity * p.mass / (p.mass + m_am);
    println!(
        "m_am = {:.4} g: heave acceleration {:.5} m/s² (expected {expected:.5})",
        m_am * 1e3,
        dx[5]
    );
    assert!(m_am > 1e-4, "the wings carry a noticeable apparent mass: {m_am} kg");
    assert!((dx[5] - expected).abs() < 1e-12 * p.gravity, "heave {} vs {expected}", dx[5]);
    for (i, w) in dx[10..13].iter().enumerate() {
        assert!(w.abs() < 1e-12, "heave alone: angular acceleration [{i}] = {w}");
    }
}
