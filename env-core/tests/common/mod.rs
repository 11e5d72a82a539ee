//! Shared helpers of the integration tests (each test binary uses a subset).
#![allow(dead_code)]

use aifm_core::fastmath;
use aifm_core::params::Params;
use aifm_core::tethered::{CycleMeans, TetheredBed, TetheredConfig, TetheredDrive, TetheredSample};

/// Throttle that gives ≈ 4 Hz at c = 0, U = 5 m/s (docs/model.md §5, dyn_out.txt).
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
        m.lift_n(),
        m.thrust_right_n * 1e3,
        m.thrust_left_n * 1e3,
        m.thrust_n() * 1e3,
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
        cos_theta_a: fastmath::cos(theta_a),
        sin_theta_a: fastmath::sin(theta_a),
        thrust_dir: nalgebra::Vector3::x(),
        lift_dir: normal,
        pitch_rate: 0.0,
    }
}

/// FNV-1a, 64 bit, over little-endian bytes (the golden digests).
pub struct Fnv1a(pub u64);

impl Fnv1a {
    pub fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    pub fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn u64(&mut self, x: u64) {
        self.bytes(&x.to_le_bytes());
    }
    pub fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    pub fn f32(&mut self, x: f32) {
        self.bytes(&x.to_bits().to_le_bytes());
    }
    pub fn flag(&mut self, x: bool) {
        self.bytes(&[u8::from(x)]);
    }
    pub fn sample(&mut self, s: &TetheredSample) {
        for x in [s.t, s.q1, s.q1_rate, s.offset, s.q4, s.q7, s.q4_rate, s.q7_rate] {
            self.f64(x);
        }
        for x in s.lift.iter().chain(&s.thrust).chain(&s.moment) {
            self.f64(*x);
        }
        for x in [s.crank_torque, s.current, s.battery_power, s.aero_power, s.separated_fraction] {
            self.f64(x);
        }
    }
}

/// With `AIFM_BLESS=1` (`make golden`): write `digest` (first line, 16 hex digits) and
/// `description` to the golden file `path`. Otherwise: assert that `digest` equals the file's.
#[track_caller]
pub fn check_golden(path: &str, digest: u64, description: &str) {
    if std::env::var("AIFM_BLESS").as_deref() == Ok("1") {
        std::fs::create_dir_all(std::path::Path::new(path).parent().unwrap()).unwrap();
        std::fs::write(path, format!("{digest:016x}\n{description}\n")).unwrap();
        println!("blessed {path}");
        return;
    }
    let stored = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e} (create it with `make golden`)"));
    let hex = stored.lines().next().unwrap_or("").trim();
    let golden = u64::from_str_radix(hex, 16)
        .unwrap_or_else(|e| panic!("{path}: first line {hex:?} is not a hex digest: {e}"));
    assert_eq!(
        digest, golden,
        "digest {digest:016x} differs from the golden {golden:016x} of {path}: the physics or \
         numerics changed. If that is intended, run `make golden` and commit the new digest with \
         the reason."
    );
}

/// Deterministic pseudo-random actions in [−1, 1]² per (env, step).
pub fn hashed_action(i: usize, t: usize) -> [f32; 2] {
    let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (t as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    let a = ((h >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
    let b = ((h.rotate_left(17) >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
    [a as f32, b as f32]
}

/// Output buffers of a `BatchEnv` (flags: terminated, truncated, diverged, done, is_success,
/// was_reset).
#[allow(unused_imports)] // not every test binary steps a batch
pub use aifm_core::batch::BatchBuffers as Buffers;
