//! The convergence study behind the numerical defaults (`wing.strips = 3`, `numerics.dt =
//! 10 ms`; docs/model.md §9).
//!
//! Motor driven at throttle 0.5424, U = 5 m/s, c = −5 and 0 mm. Reference: 8 Gauss–Legendre
//! strips per wing at dt = 0.125 ms. Studied: strips ∈ {2, 3, 4, 8} at dt = 0.5 ms, and dt ∈
//! {0.5, 1, 2, 5, 10, 20} ms at 8 strips, plus the defaults. Criteria on the cycle means: lift
//! within 0.1 %, thrust within 0.05 mN, yaw and roll moments within 0.5 % (at c = −5; both are
//! zero at c = 0). The defaults pass; 2 strips miss the yaw moment by ≈ 2.8 %, which is why the
//! default is 3. Run with `--nocapture` for the table.

mod common;

use aifm_core::params::Params;
use aifm_core::tethered::CycleMeans;
use common::*;

/// Deviations of a run from the reference.
#[derive(Debug, Clone, Copy)]
struct Deviation {
    /// Relative lift deviation.
    lift: f64,
    /// Thrust deviation [N].
    thrust: f64,
    /// Relative yaw deviation (NaN at c = 0).
    yaw: f64,
    /// Relative roll deviation (NaN at c = 0).
    roll: f64,
    /// Relative frequency deviation.
    freq: f64,
}

impl Deviation {
    fn of(m: &CycleMeans, r: &CycleMeans) -> Self {
        let moment = |a: f64, b: f64| if b == 0.0 { f64::NAN } else { a / b - 1.0 };
        Self {
            lift: m.lift_n() / r.lift_n() - 1.0,
            thrust: m.thrust_n() - r.thrust_n(),
            yaw: moment(m.yaw_moment_nm, r.yaw_moment_nm),
            roll: moment(m.roll_moment_nm, r.roll_moment_nm),
            freq: m.frequency_hz / r.frequency_hz - 1.0,
        }
    }
    fn lift_ok(&self) -> bool {
        self.lift.abs() <= 1e-3
    }
    fn thrust_ok(&self) -> bool {
        self.thrust.abs() <= 0.05e-3
    }
    fn yaw_ok(&self) -> bool {
        self.yaw.is_nan() || self.yaw.abs() <= 5e-3
    }
    fn roll_ok(&self) -> bool {
        self.roll.is_nan() || self.roll.abs() <= 5e-3
    }
    fn pass(&self) -> bool {
        self.lift_ok() && self.thrust_ok() && self.yaw_ok() && self.roll_ok()
    }
}

fn run(strips: usize, dt: f64, c_mm: f64) -> CycleMeans {
    let mut p = Params::paper();
    p.wing.strips = strips;
    p.numerics.dt = dt;
    motor(&p, 5.0, THROTTLE, c_mm).0
}

/// A relative deviation as "+0.123 %", or "—" where it is undefined (moments at c = 0).
fn pct(x: f64) -> String {
    if x.is_nan() {
        "—".to_string()
    } else {
        format!("{:+.3} %", 100.0 * x)
    }
}

fn print_row(label: &str, m: &CycleMeans, d: &Deviation) {
    println!(
        "{label:<24} | {:.5} {:+8.4} % | {:7.4} {:+7.4} | {:+.4e} {:>9} | {:+.4e} {:>9} | {:.4} {:+.4} % | {}",
        m.lift_n(),
        100.0 * d.lift,
        m.thrust_n() * 1e3,
        d.thrust * 1e3,
        m.yaw_moment_nm,
        pct(d.yaw),
        m.roll_moment_nm,
        pct(d.roll),
        m.frequency_hz,
        100.0 * d.freq,
        if d.pass() { "pass" } else { "FAIL" }
    );
}

#[test]
fn defaults_are_converged_and_two_strips_are_not() {
    let defaults = Params::paper();
    assert_eq!(defaults.wing.strips, 3, "the default this study documents");
    assert_eq!(defaults.numerics.dt, 0.01, "the default this study documents");
    println!(
        "{:<24} | L [N]   ΔL         | T [mN]  ΔT [mN] | M_z [N m]  ΔM_z      | M_x [N m]  ΔM_x      | f [Hz] Δf        | criteria",
        "run (c, strips, dt)"
    );
    for c in [-5.0, 0.0] {
        let r = run(8, 0.125e-3, c);
        print_row(&format!("c={c:+} 8 strips 0.125 ms"), &r, &Deviation::of(&r, &r));
        let mut strips_dev = Vec::new();
        for n in [2, 3, 4, 8] {
            let m = run(n, 0.5e-3, c);
            let d = Deviation::of(&m, &r);
            print_row(&format!("c={c:+} {n} strips 0.5 ms"), &m, &d);
            strips_dev.push((n, d));
        }
        let mut dt_dev = Vec::new();
        for dt_ms in [0.5, 1.0, 2.0, 5.0, 10.0, 20.0] {
            if dt_ms == 0.5 {
                dt_dev.push((dt_ms, strips_dev[3].1)); // the 8-strip row above
                continue;
            }
            let m = run(8, dt_ms * 1e-3, c);
            let d = Deviation::of(&m, &r);
            print_row(&format!("c={c:+} 8 strips {dt_ms} ms"), &m, &d);
            dt_dev.push((dt_ms, d));
        }
        let m = run(defaults.wing.strips, defaults.numerics.dt, c);
        let d = Deviation::of(&m, &r);
        print_row(&format!("c={c:+} defaults (3, 10 ms)"), &m, &d);

        // the defaults meet every criterion
        assert!(d.pass(), "c={c}: defaults {d:?}");
        // 3, 4 and 8 strips pass at a small step; 2 strips keep lift and thrust but not yaw
        for (n, d) in &strips_dev {
            if *n >= 3 {
                assert!(d.pass(), "c={c}: {n} strips {d:?}");
            } else {
                assert!(d.lift_ok() && d.thrust_ok(), "c={c}: {n} strips {d:?}");
                if c != 0.0 {
                    assert!(!d.yaw_ok(), "c={c}: 2 strips should miss the yaw moment: {d:?}");
                    assert!((0.015..0.045).contains(&d.yaw.abs()), "2-strip yaw error {:?}", d.yaw);
                }
            }
        }
        // the time step: RK4 with the apparent mass as inertia converges fast; every step up
        // to the default 10 ms passes
        for (dt_ms, d) in &dt_dev {
            if *dt_ms <= 10.0 {
                assert!(d.pass(), "c={c}: dt {dt_ms} ms {d:?}");
            }
            assert!(d.freq.abs() < 1e-3, "c={c}: dt {dt_ms} ms frequency {d:?}");
        }
        // the errors shrink with the step (fourth order: 2 ms is far below 10 ms)
        let lift_err = |ms: f64| dt_dev.iter().find(|x| x.0 == ms).unwrap().1.lift.abs();
        assert!(lift_err(2.0) < lift_err(10.0) || lift_err(10.0) < 1e-7, "c={c}");
    }
}
