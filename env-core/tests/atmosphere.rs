//! The air's coupling to the free-flight vehicle (docs/model.md §8): the rotary turbulence
//! acts through the body's rate relative to the air at every wing strip and tail surface, and
//! the discrete gust's delayed value reaches only the tail surfaces.

use aifm_core::params::Params;
use aifm_core::vehicle::{Controls, Vehicle};
use aifm_core::wind::AirSample;
use nalgebra::Vector3;

fn vehicle() -> Vehicle {
    Vehicle::new(&Params::free_flight()).expect("valid parameters")
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).norm() <= tol * (1.0 + b.norm())
}

#[test]
fn rotary_turbulence_acts_through_the_rate_relative_to_the_air() {
    // A body rolling, pitching and yawing with the air (ω = ω_g) feels the same aerodynamic
    // loads as a body at rest in non-rotating air: only ω − ω_g enters the wings and the tail.
    let v = vehicle();
    let u = Controls { throttle: 0.6, offset_cmd: 0.0 };
    let wind = Vector3::new(0.3, -0.2, 0.1);
    let mut still = v.level_state(5.0, 0.12, 28.0, 20.0);
    still[14] = 28.0;
    let omega_g_w = Vector3::new(0.4, -0.3, 0.25);
    let mut turning = still;
    let att = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        still[6], still[7], still[8], still[9],
    ));
    let omega_b = att.inverse_transform_vector(&omega_g_w);
    turning[10..13].copy_from_slice(omega_b.as_slice());
    let rotating = AirSample { wings_w: wind, tail_w: wind, rotation_w: omega_g_w };
    let (_, a, _, _) = v.evaluate_in(&turning, &u, &rotating);
    let (_, b, _, _) = v.evaluate_in(&still, &u, &AirSample::uniform(wind));
    for (x, y, what) in [
        (a.wings.force, b.wings.force, "wing force"),
        (a.wings.moment, b.wings.moment, "wing moment"),
        (a.tail.horizontal.force, b.tail.horizontal.force, "tail force"),
        (a.tail.vertical.moment, b.tail.vertical.moment, "fin moment"),
        (a.tail.body.force, b.tail.body.force, "body drag"),
    ] {
        assert!(close(&x, &y, 1e-12), "{what}: {x} vs {y}");
    }
    // and the rotation of the air alone moves the loads: p_g rolls the wings, q_g pitches the
    // tail, r_g yaws the fin (each opposes the relative rate −ω_g, i.e. follows the air)
    let (_, c, _, _) = v.evaluate_in(&still, &u, &rotating);
    assert!((c.wings.moment.x - b.wings.moment.x).abs() > 1e-6, "p_g roll moment");
    assert!((c.tail.horizontal.moment.y - b.tail.horizontal.moment.y).abs() > 1e-6);
    assert!((c.tail.vertical.moment.z - b.tail.vertical.moment.z).abs() > 1e-6);
}

#[test]
fn delayed_gust_reaches_only_the_tail_surfaces() {
    // The wind's tail sample (the gust front tail_arm / V behind) changes the tail and fin
    // loads and nothing on the wings; the wings' sample changes the wings (and the body drag).
    let v = vehicle();
    assert!((v.airframe().tail_arm_m - 0.192).abs() < 1e-12 && v.airframe().span_m == 0.5);
    let u = Controls { throttle: 0.6, offset_cmd: 0.0 };
    let x = v.level_state(5.0, 0.12, 28.0, 20.0);
    let calm = AirSample::uniform(Vector3::zeros());
    let up = Vector3::new(0.0, 0.0, 1.0);
    let tail_only = AirSample { tail_w: up, ..calm };
    let wings_only = AirSample { wings_w: up, ..calm };
    let (_, c, _, _) = v.evaluate_in(&x, &u, &calm);
    let (_, t, _, _) = v.evaluate_in(&x, &u, &tail_only);
    let (_, w, _, _) = v.evaluate_in(&x, &u, &wings_only);
    assert_eq!((t.wings.force, t.wings.moment), (c.wings.force, c.wings.moment));
    assert!(t.tail.horizontal.force.z > c.tail.horizontal.force.z + 1e-4, "updraft lifts the tail");
    assert_eq!(w.tail.horizontal.force, c.tail.horizontal.force);
    assert!((w.wings.force - c.wings.force).norm() > 1e-4);
}
