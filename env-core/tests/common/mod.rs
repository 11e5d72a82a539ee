//! Shared helpers of the integration tests (each test binary uses a subset).
#![allow(dead_code)]

use aifm_core::params::Params;
use aifm_core::tethered::{CycleMeans, TetheredBed, TetheredConfig, TetheredDrive, TetheredSample};

/// Throttle that gives ≈ 4 Hz at c = 0, U = 5 m/s (physics.md §3.4, dyn_out.txt).
pub const THROTTLE: f64 = 0.5424;

/// The seed's 4° pitch of the flapping axis.
pub fn theta_a() -> f64 {
    4f64.to_radians()
}

/// A tethered bed at airflow `speed` [m/s], offset `c_mm` [mm] (command = initial state).
pub fn bed(p: &Params, speed: f64, drive: TetheredDrive, c_mm: f64) -> TetheredBed {
    TetheredBed::new(p, TetheredConfig { speed, theta_a: theta_a(), drive, offset: c_mm * 1e-3 })
        .expect("valid tethered configuration")
}

/// Constant crank speed at 4 Hz: 0.25 s of settling (the offset starts at its command), then
/// two whole cycles.
pub fn constant_speed(p: &Params, speed: f64, c_mm: f64) -> (CycleMeans, Vec<TetheredSample>) {
    bed(p, speed, TetheredDrive::Frequency(4.0), c_mm).run_cycles(0.25, 2)
}

/// Motor driven at `u`: 1 s to settle the speed transient, then two whole cycles.
pub fn motor(p: &Params, speed: f64, u: f64, c_mm: f64) -> (CycleMeans, Vec<TetheredSample>) {
    bed(p, speed, TetheredDrive::Throttle(u), c_mm).run_cycles(1.0, 2)
}

/// Throttle that gives the frequency `f` at offset `c_mm` (secant iteration).
pub fn trim_throttle(p: &Params, c_mm: f64, f: f64) -> (f64, CycleMeans) {
    let freq = |u: f64| motor(p, 5.0, u, c_mm).0.frequency_hz - f;
    let (mut u0, mut u1) = (THROTTLE, THROTTLE * 1.01);
    let (mut g0, mut g1) = (freq(u0), freq(u1));
    for _ in 0..10 {
        if g1.abs() < 1e-9 {
            break;
        }
        let u2 = u1 - g1 * (u1 - u0) / (g1 - g0);
        (u0, g0) = (u1, g1);
        u1 = u2;
        g1 = freq(u1);
    }
    assert!(g1.abs() < 1e-6, "throttle trim at c={c_mm} did not converge: {g1}");
    (u1, motor(p, 5.0, u1, c_mm).0)
}

/// Relative deviation of `x` from `reference`.
pub fn rel(x: f64, reference: f64) -> f64 {
    (x - reference).abs() / reference.abs()
}

/// Assert `|x − reference| ≤ tol·|reference|`, naming the quantity.
#[track_caller]
pub fn assert_rel(what: &str, x: f64, reference: f64, tol: f64) {
    assert!(
        x.is_finite() && rel(x, reference) <= tol,
        "{what}: {x:.6e} vs reference {reference:.6e} (deviation {:.3} %, allowed {:.3} %)",
        100.0 * rel(x, reference),
        100.0 * tol
    );
}

/// Assert `|x − reference| ≤ tol` (absolute), naming the quantity.
#[track_caller]
pub fn assert_abs(what: &str, x: f64, reference: f64, tol: f64) {
    assert!(
        x.is_finite() && (x - reference).abs() <= tol,
        "{what}: {x:.6e} vs reference {reference:.6e} (|Δ| = {:.3e}, allowed {tol:.3e})",
        (x - reference).abs()
    );
}

/// Time average of `f(sample)` over the sampled cycle (trapezoid in time: the samples are
/// uniform in crank angle, not in time).
pub fn time_mean(samples: &[TetheredSample], f: impl Fn(&TetheredSample) -> f64) -> f64 {
    let mut acc = 0.0;
    for w in samples.windows(2) {
        acc += 0.5 * (f(&w[0]) + f(&w[1])) * (w[1].t - w[0].t);
    }
    acc / (samples[samples.len() - 1].t - samples[0].t)
}

/// One-line summary of a run for the test logs.
pub fn row(label: &str, m: &CycleMeans) -> String {
    format!(
        "{label:>14} c={:+.1} | L_R {:.5} L_L {:.5} L {:.5} N | T_R {:+.3} T_L {:+.3} T {:+.3} mN | \
         Mx {:+.4e} My {:+.4e} Mz {:+.4e} | f {:.4} Hz τpk {:.4e} τm {:.4e} i {:.4} A P {:.4} W \
         Paero {:.4} W sep {:.4} ripple {:.4}",
        m.offset_mm,
        m.lift_right_n,
        m.lift_left_n,
        m.lift_right_n + m.lift_left_n,
        m.thrust_right_n * 1e3,
        m.thrust_left_n * 1e3,
        (m.thrust_right_n + m.thrust_left_n) * 1e3,
        m.roll_moment_nm,
        m.pitch_moment_nm,
        m.yaw_moment_nm,
        m.frequency_hz,
        m.crank_torque_peak_nm,
        m.crank_torque_mean_nm,
        m.current_mean_a,
        m.power_w,
        m.aero_power_w,
        m.separated_fraction,
        m.speed_ripple
    )
}

/// The tethered bed's uniform inflow for one strip: speed `u`, flapping-axis pitch `theta_a`,
/// thrust along +x, lift along the wing's upward normal `normal` (the one place the tests build
/// a [`aifm_core::aero::StripInflow`]).
pub fn uniform_inflow(
    u: f64,
    theta_a: f64,
    normal: nalgebra::Vector3<f64>,
) -> aifm_core::aero::StripInflow {
    aifm_core::aero::StripInflow {
        u,
        theta_a,
        cos_theta_a: theta_a.cos(),
        sin_theta_a: theta_a.sin(),
        thrust_dir: nalgebra::Vector3::x(),
        lift_dir: normal,
        pitch_rate: 0.0,
    }
}
