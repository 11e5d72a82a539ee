//! Energy (docs/model.md §3, §5, §11 item 6).
//!
//! * In vacuum (ρ = 0), without gravity and with the motor disconnected, the crank equation
//!   `J q̈ + ½ J' q̇² = 0` conserves ½ J(q1) q̇1² (integrated with the crate's RK4).
//! * With gravity, `d/dt(½ J q̇²) = −V'(q1) q̇1`: the kinetic energy change equals the work of
//!   gravity integrated along the run, and ½ J q̇² + V is conserved with V rebuilt from the
//!   positions of the moving parts (the code only computes V').
//! * Motor driven, over a cycle: battery power = aerodynamic power + copper, friction and gear
//!   losses (+ the change of kinetic energy), and at constant speed crank power = aero power.

mod common;

use aifm_core::fastmath;
use aifm_core::flapping::{Drive, FlapOutput, FlappingModel};
use aifm_core::integrator::rk4;
use aifm_core::kinematics::{HalfChain, V2};
use aifm_core::params::{GearboxReading, Params};
use aifm_core::tethered::TetheredDrive;
use common::*;
use nalgebra::Vector3;

fn coast(m: &FlappingModel, q1: f64, q1_rate: f64, c: f64, g: V2) -> FlapOutput {
    let th = 4f64.to_radians();
    m.evaluate(q1, q1_rate, c, Drive::Coast, g, Vector3::zeros(), |_, _, _, f| {
        uniform_inflow(5.0, th, f.normal)
    })
}

fn vacuum(mut p: Params) -> Params {
    p.aero.rho = 0.0;
    p.validate().unwrap();
    p
}

fn kinetic(o: &FlapOutput, q1_rate: f64) -> f64 {
    0.5 * (o.inertia.j + o.added_inertia) * q1_rate * q1_rate
}

#[test]
fn kinetic_energy_is_conserved_in_vacuum_without_gravity() {
    for (gearbox, c, preset) in [
        (GearboxReading::Mirror, 0.0, Params::paper()),
        (GearboxReading::Mirror, 4e-3, Params::paper()),
        (GearboxReading::Single, 2e-3, Params::paper()),
        (GearboxReading::Mirror, -3e-3, Params::free_flight()),
    ] {
        let mut p = vacuum(preset);
        p.gravity = 0.0;
        p.linkage.gearbox = gearbox;
        let m = FlappingModel::new(&p);
        let f = |y: &[f64; 2]| [y[1], coast(&m, y[0], y[1], c, [0.0, 0.0]).crank_acc];
        let mut y = [0.3, 25.0];
        let o = coast(&m, y[0], y[1], c, [0.0, 0.0]);
        assert_eq!(o.added_inertia, 0.0, "no air, no apparent mass");
        assert_eq!(o.q_aero, 0.0);
        let e0 = kinetic(&o, y[1]);
        let (mut worst, mut qd_lo, mut qd_hi): (f64, f64, f64) = (0.0, f64::MAX, f64::MIN);
        for _ in 0..10_000 {
            y = rk4(&y, 1e-4, f);
            let e = kinetic(&coast(&m, y[0], y[1], c, [0.0, 0.0]), y[1]);
            worst = worst.max((e - e0).abs() / e0);
            qd_lo = qd_lo.min(y[1]);
            qd_hi = qd_hi.max(y[1]);
        }
        println!(
            "{gearbox:?} c={c}: {:.2} turns, q̇1 in [{qd_lo:.3}, {qd_hi:.3}] rad/s, max |ΔE|/E = {worst:.2e}",
            (y[0] - 0.3) / std::f64::consts::TAU
        );
        // the speed does vary (J changes by ≈ 18 % over a turn), the energy does not
        assert!(qd_hi - qd_lo > 1.0, "q̇1 ripple {qd_lo}..{qd_hi}");
        assert!(worst < 1e-8, "{gearbox:?} c={c}: kinetic energy drifts by {worst:e}");
    }
}

/// V(q1) of the moving parts as the mechanism model places them: crank arm at O + l1/2 e(q1);
/// per half the coupler at mid AB, the rocker BC at mid CB, the extension at mid CD, the slider
/// at D, the wing arm at E + l5/2 e(q_w) and the wing CG at E + r_cg e(q_w + Γ). `g` is the
/// gravity vector in the mechanism plane; the left half lives in the mirrored frame.
fn potential(p: &Params, m: &FlappingModel, q1: f64, c: f64, g: V2) -> f64 {
    let k = m.geometry.pair(fastmath::cos(q1), fastmath::sin(q1), c);
    let ms = &p.masses;
    let (l1, l3, l4, l5) = (m.geometry.l1, m.geometry.l3, m.geometry.l4, m.geometry.l5);
    let gamma = p.wing.root_dihedral;
    let half = |h: &HalfChain, g: V2| {
        let mid = |a: V2, b: V2| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        let along = |a: V2, e: V2, s: f64| [a[0] + s * e[0], a[1] + s * e[1]];
        let (cw, sw) = (h.e_wing[0], h.e_wing[1]);
        let spar = [
            cw * fastmath::cos(gamma) - sw * fastmath::sin(gamma),
            sw * fastmath::cos(gamma) + cw * fastmath::sin(gamma),
        ];
        let parts = [
            (ms.m2, mid(h.a_pin, h.b_pin)),
            (ms.m3, along(h.c_pin, h.e_rocker, 0.5 * l3)),
            (ms.m4, along(h.c_pin, h.e_rocker, -0.5 * l4)),
            (ms.slider, h.d_pin),
            (ms.m5, along(h.e_pin, h.e_wing, 0.5 * l5)),
            (ms.wing, along(h.e_pin, spar, ms.wing_cg_r)),
        ];
        parts.iter().map(|(mass, pos)| -mass * (g[0] * pos[0] + g[1] * pos[1])).sum::<f64>()
    };
    let crank = [c + 0.5 * l1 * fastmath::cos(q1), 0.5 * l1 * fastmath::sin(q1)];
    -ms.m1 * (g[0] * crank[0] + g[1] * crank[1]) + half(&k.right, g) + half(&k.left, [-g[0], g[1]])
}

#[test]
fn gravity_torque_is_the_gradient_of_the_potential() {
    for (preset, gearbox, c, g) in [
        (Params::paper(), GearboxReading::Mirror, 0.0, [0.0, -9.81]),
        (Params::paper(), GearboxReading::Mirror, 3e-3, [0.0, -9.81]),
        (Params::free_flight(), GearboxReading::Mirror, -4e-3, [4.0, -8.9]),
        (Params::paper(), GearboxReading::Single, 2e-3, [-3.0, -9.3]),
    ] {
        let mut p = vacuum(preset);
        p.linkage.gearbox = gearbox;
        let m = FlappingModel::new(&p);
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for i in 0..360 {
            let q1 = (i as f64 + 0.5).to_radians();
            let h = 1e-5;
            let fd =
                (potential(&p, &m, q1 + h, c, g) - potential(&p, &m, q1 - h, c, g)) / (2.0 * h);
            let dv = coast(&m, q1, 0.0, c, g).inertia.dv;
            worst = worst.max((fd - dv).abs());
            scale = scale.max(dv.abs());
        }
        println!(
            "{gearbox:?} c={c} g={g:?}: max |V'| = {scale:.3e} N m, max |FD − V'| = {worst:.2e}"
        );
        assert!(scale > 1e-4, "gravity torque scale {scale}");
        assert!(worst < 1e-7 * scale, "{gearbox:?} c={c}: V' is not dV/dq1 ({worst:e})");
    }
}

#[test]
fn kinetic_energy_change_equals_the_work_of_gravity() {
    for (q1_rate, c) in [(25.0, 0.0), (25.0, 4e-3), (6.0, -2e-3)] {
        let p = vacuum(Params::paper());
        let m = FlappingModel::new(&p);
        let g = [0.0, -p.gravity];
        // state q1, q̇1 and W = ∫ V'(q1) q̇1 dt (the energy given to the potential)
        let f = |y: &[f64; 3]| {
            let o = coast(&m, y[0], y[1], c, g);
            [y[1], o.crank_acc, o.inertia.dv * y[1]]
        };
        let mut y = [0.3, q1_rate, 0.0];
        let e0 = kinetic(&coast(&m, y[0], y[1], c, g), y[1]);
        let v0 = potential(&p, &m, y[0], c, g);
        let (mut work_max, mut err_w, mut err_v): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for _ in 0..10_000 {
            y = rk4(&y, 1e-4, f);
            let e = kinetic(&coast(&m, y[0], y[1], c, g), y[1]);
            let dv = potential(&p, &m, y[0], c, g) - v0;
            work_max = work_max.max(y[2].abs());
            err_w = err_w.max((e - e0 + y[2]).abs());
            err_v = err_v.max((e - e0 + dv).abs());
            assert!(y[1] > 0.0, "the crank keeps turning");
        }
        println!(
            "q̇1(0)={q1_rate} c={c}: max |W_gravity| = {work_max:.3e} J ({:.2} % of E0), \
             max |ΔKE + W| = {err_w:.2e} J, max |ΔKE + ΔV| = {err_v:.2e} J",
            100.0 * work_max / e0
        );
        assert!(work_max > 1e-3 * e0, "gravity must matter in this test: {work_max:e}");
        assert!(err_w < 1e-6 * work_max, "ΔKE ≠ −∫V'q̇ dt: {err_w:e} vs {work_max:e}");
        assert!(err_v < 1e-6 * work_max, "½Jq̇² + V not conserved: {err_v:e} vs {work_max:e}");
    }
}

#[test]
fn motor_power_balance_over_a_cycle() {
    let p = Params::paper();
    let mo = &p.motor;
    let kt = mo.kt();
    for c in [0.0, 5.0, -2.5] {
        let mut b = bed(&p, 5.0, TetheredDrive::Throttle(THROTTLE), c);
        let (m, s) = b.run_cycles(1.0, 1);
        let period = s[360].t - s[0].t;
        assert_rel("sampled period", period, 1.0 / m.frequency_hz, 1e-9);
        let copper = time_mean(&s, |s| s.current * s.current * mo.resistance);
        // i0 friction: k_t i0 sgn(ω_m) ω_m, with the motor's smooth sign (width 0.5 rad/s)
        let friction = time_mean(&s, |s| {
            kt * mo.no_load_current * fastmath::tanh(s.q1_rate / 0.5) * mo.gear_ratio * s.q1_rate
        });
        let crank = time_mean(&s, |s| s.crank_torque * s.q1_rate);
        // gear loss = motor shaft power − crank power, required ≥ 0 at every sample (η forward,
        // 1/η back-driven): not an identity of the model's η
        let shaft = |s: &aifm_core::tethered::TetheredSample| {
            let tau_m = kt * (s.current - mo.no_load_current * fastmath::tanh(s.q1_rate / 0.5));
            tau_m * mo.gear_ratio * s.q1_rate
        };
        for x in &s {
            let loss = shaft(x) - x.crank_torque * x.q1_rate;
            assert!(loss >= -1e-12, "c={c}: gear loss {loss:e} W < 0 at q1 = {}", x.q1);
        }
        let gear = time_mean(&s, |s| shaft(s) - s.crank_torque * s.q1_rate);
        let battery = time_mean(&s, |s| s.battery_power);
        let aero = time_mean(&s, |s| s.aero_power);
        // the change of mechanism kinetic energy over the sampled cycle (≈ 0 when periodic)
        let ke = |s: &aifm_core::tethered::TetheredSample| {
            0.5 * b.evaluate(s.q1, s.q1_rate, s.offset).inertia.j * s.q1_rate * s.q1_rate
        };
        let dke = (ke(&s[360]) - ke(&s[0])) / period;
        let balance = aero + copper + friction + gear + dke;
        println!(
            "c={c:+}: P_bat {:.5} W (trapezoid {battery:.5}) = P_aero {:.5} + copper {copper:.5} \
             + friction {friction:.5} + gear {gear:.5} + dKE/T {dke:+.1e} → {balance:.5} W \
             ({:+.3} %)",
            m.power_w,
            m.aero_power_w,
            100.0 * (balance / m.power_w - 1.0)
        );
        // the 1° samples reproduce the integrated cycle means
        assert_rel("trapezoid battery power", battery, m.power_w, 2e-3);
        assert_rel("trapezoid aero power", aero, m.aero_power_w, 2e-3);
        assert_rel("trapezoid current", time_mean(&s, |s| s.current), m.current_mean_a, 2e-3);
        assert!(dke.abs() < 1e-3 * m.power_w, "the cycle is periodic: dKE/T = {dke:e}");
        assert_rel("battery = aero + copper + friction + gear", balance, m.power_w, 0.01);
        // mechanical power reaching the wings ≈ aerodynamic power: the rest is motor loss
        assert_rel("crank power = aero power", crank + dke, aero, 2e-3);
        assert!(m.aero_power_w < 0.4 * m.power_w, "the motor is ≈ 30 % efficient here");
    }
}

#[test]
fn prescribed_speed_crank_power_equals_aero_power() {
    // at constant q̇1 the crank torque holds the speed: ½J'q̇² and V' average out over a turn,
    // so the mean crank power is the aerodynamic power (exactly, up to the integration)
    let p = Params::paper();
    for c in [0.0, 5.0] {
        let (m, _) = constant_speed(&p, 5.0, c);
        println!("c={c}: crank power {:.6} W, aero power {:.6} W", m.power_w, m.aero_power_w);
        assert_rel("crank power = aero power at constant speed", m.power_w, m.aero_power_w, 1e-6);
    }
}
