//! Criterion benchmarks of the physics core: one strip, one wing, the linkage, the drive, one
//! 20 ms control step of the motor-driven tethered bed and one flapping cycle, the tail, and the
//! free-flight derivative and control step, at the default (converged) fidelity.
#![allow(missing_docs)]

use aifm_core::math::portable as fastmath;
use std::hint::black_box;

use aifm_core::aero::{CrankMotion, Side, StripInflow, WingModel};
use aifm_core::aero::{SectionModel, SectionMotion, StripGeometry, TailModel};
use aifm_core::flapping::{Drive, FlappingModel};
use aifm_core::kinematics::LinkageGeometry;
use aifm_core::params::Params;
use aifm_core::tethered::{TetheredBed, TetheredConfig, TetheredDrive};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;

fn strip(c: &mut Criterion) {
    let p = Params::paper();
    let m = SectionModel::new(&p.aero, p.wing.aspect_ratio(), p.wing.alpha0, p.wing.c_mac);
    let g = StripGeometry {
        r: 0.2,
        chord: 0.034,
        dr: 0.05,
        log10_c_over_nu: fastmath::log10(0.034 / 15.68e-6),
        laminar_cdf: 2.656 * (15.68e-6f64 / 0.034).sqrt(),
    };
    let s = SectionMotion {
        u: 5.0,
        theta_a: (fastmath::cos(4f64.to_radians()), fastmath::sin(4f64.to_radians())),
        theta_bar: 3.24f64.to_radians(),
        pitch_rel: -0.1,
        twist: -0.09,
        theta_dot: 1.5,
        theta_ddot: 30.0,
        theta_ddot_qdd: 0.1,
        h_dot: 2.0,
        h_ddot: 40.0,
        h_ddot_qdd: -0.05,
        omega: 25.0,
    };
    c.bench_function("strip (one DeLaurier section)", |b| {
        b.iter(|| m.loads(black_box(&g), black_box(&s)))
    });
    let k = m.strip_consts(&g);
    c.bench_function("strip kernel (precomputed strip constants)", |b| {
        b.iter(|| m.loads_with(black_box(&k), black_box(&s)))
    });
}

fn wing(c: &mut Criterion) {
    let p = Params::paper();
    let w = WingModel::new(&p);
    let geom = LinkageGeometry::from(&p.linkage);
    let q1 = 2.0f64;
    let k = geom.pair(fastmath::cos(q1), fastmath::sin(q1), 2e-3);
    let motion = k.right_wing();
    let frame = w.frame(Side::Right, &motion, Vector3::zeros());
    let crank = CrankMotion { cos_q1: fastmath::cos(q1), sin_q1: fastmath::sin(q1), rate: 25.0 };
    c.bench_function("wing (3 GL strips + twist + wrench)", |b| {
        b.iter(|| {
            w.loads(black_box(&frame), black_box(&motion), &crank, |_, _| StripInflow {
                u: 5.0,
                theta_a: 0.07,
                cos_theta_a: fastmath::cos(0.07),
                sin_theta_a: fastmath::sin(0.07),
                thrust_dir: Vector3::x(),
                lift_dir: frame.normal,
                pitch_rate: 0.0,
            })
        })
    });
    c.bench_function("kinematics pair (both halves, q1 to q4''')", |b| {
        b.iter(|| {
            geom.pair(black_box(fastmath::cos(q1)), black_box(fastmath::sin(q1)), black_box(2e-3))
        })
    });
}

fn drive(c: &mut Criterion) {
    let p = Params::paper();
    let m = FlappingModel::new(&p);
    let (st, ct) = fastmath::sin_cos(4f64.to_radians());
    let inflow =
        |_: Side, _: usize, _: &Vector3<f64>, f: &aifm_core::aero::WingFrame| StripInflow {
            u: 5.0,
            theta_a: 4f64.to_radians(),
            cos_theta_a: ct,
            sin_theta_a: st,
            thrust_dir: Vector3::x(),
            lift_dir: f.normal,
            pitch_rate: 0.0,
        };
    let g = [0.0, -9.81];
    c.bench_function("drive evaluate (full outputs, uniform inflow)", |b| {
        b.iter(|| {
            m.evaluate(
                black_box(2.0),
                black_box(25.0),
                black_box(2e-3),
                Drive::Throttle(0.5424),
                g,
                Vector3::zeros(),
                inflow,
            )
        })
    });
    c.bench_function("drive crank equation only (uniform inflow)", |b| {
        b.iter(|| {
            m.crank(
                black_box(2.0),
                black_box(25.0),
                black_box(2e-3),
                Drive::Throttle(0.5424),
                g,
                Vector3::zeros(),
                inflow,
            )
        })
    });
}

fn control_step(c: &mut Criterion) {
    let p = Params::paper();
    let cfg = TetheredConfig {
        drive: TetheredDrive::Throttle(0.5424),
        offset: 2e-3,
        ..Default::default()
    };
    let mut bed = TetheredBed::new(&p, cfg).unwrap();
    let steps = (0.02 / p.numerics.dt).round() as usize;
    c.bench_function("tethered control step (20 ms, motor driven)", |b| {
        b.iter(|| {
            for _ in 0..steps {
                bed.step();
            }
            black_box(bed.time())
        })
    });
    let cycle_steps = (0.25 / p.numerics.dt).round() as usize;
    c.bench_function("tethered flapping cycle (~0.25 s at 4 Hz)", |b| {
        b.iter(|| {
            for _ in 0..cycle_steps {
                bed.step();
            }
            black_box(bed.time())
        })
    });
}

fn free_flight(c: &mut Criterion) {
    let mut p = Params::free_flight();
    let tr = aifm_core::trim::trim(&p, Some(5.0)).unwrap();
    p.tail.horizontal.incidence = tr.tail_incidence;
    let tail = TailModel::new(&p.tail, &p.body, p.aero.rho, p.aero.cd_cf);
    let (v_b, w_b) = (Vector3::new(5.0, 0.1, -0.3), Vector3::new(0.1, 0.2, -0.1));
    c.bench_function("tail and body drag", |b| {
        b.iter(|| {
            let z = Vector3::zeros();
            tail.loads(black_box(&v_b), black_box(&w_b), &z, &z, 0.02, &z)
        })
    });
    let v = aifm_core::vehicle::Vehicle::new(&p).unwrap();
    let mut x = tr.state;
    let u = aifm_core::vehicle::Controls { throttle: tr.throttle, offset_cmd: 1e-3 };
    let wind = Vector3::zeros();
    let steps = (0.02 / p.numerics.dt).round() as usize;
    c.bench_function("free-flight derivative (6-DOF + drive + tail)", |b| {
        b.iter(|| v.derivative(black_box(&x), &u, &wind))
    });
    c.bench_function("free-flight control step (20 ms)", |b| {
        b.iter(|| {
            for _ in 0..steps {
                v.step(&mut x, &u, &wind, p.numerics.dt);
            }
            black_box(x[0])
        })
    });
}

criterion_group!(benches, strip, wing, drive, control_step, free_flight);
criterion_main!(benches);
