//! Bit-identical reruns and a golden digest of the motor-driven tethered bed.
//!
//! `Params::paper()` with its defaults, U = 5 m/s, θa = 4°, throttle 0.5424, the gearbox
//! starting at 0 with the offset command 3 mm, switched to −2 mm after 250 of 500 steps. Every
//! step's state (q1, q̇1, c) and outputs (`TetheredBed::sample`) are hashed bit for bit
//! (`f64::to_bits`, little-endian bytes) with FNV-1a 64. The digest must repeat exactly and match
//! `tests/golden/tethered.digest`.
//!
//! Any intended change of the physics or numerics changes the digest: regenerate it with
//! `make golden` (`AIFM_BLESS=1 cargo test --release -p aifm-core --test golden`) and commit it
//! with the reason. Every transcendental function goes through the portable `math::portable` (the
//! platform libm is banned in env-core), so the digest is the same on every machine: `make
//! determinism` checks it under glibc's generic libm routines and from a `-C target-cpu=native`
//! build (`docs/architecture.md`, "Determinism domain").

mod common;

use aifm_core::params::Params;
use aifm_core::tethered::{TetheredBed, TetheredDrive, TetheredSample};
use common::*;

const STEPS: usize = 500;
const SWITCH_AT: usize = 250;
const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/tethered.digest");

fn new_bed(first_command: f64) -> TetheredBed {
    let mut b = bed(&Params::paper(), 5.0, TetheredDrive::Throttle(THROTTLE), 0.0);
    b.set_offset_command(first_command);
    b
}

/// Digest of `steps` steps of `b`, starting at step index `from` (the command switches at 250).
fn run(b: &mut TetheredBed, from: usize, steps: usize, h: &mut Fnv1a) {
    for i in from..from + steps {
        if i == SWITCH_AT {
            b.set_offset_command(-2e-3);
        }
        b.step();
        h.sample(&b.sample());
    }
}

fn digest(first_command: f64) -> (u64, TetheredSample) {
    let mut b = new_bed(first_command);
    let mut h = Fnv1a::new();
    run(&mut b, 0, STEPS, &mut h);
    (h.0, b.sample())
}

#[test]
fn fnv1a_matches_the_published_test_vectors() {
    // FNV-1a 64 of "" and "a" (Fowler/Noll/Vo reference values)
    assert_eq!(Fnv1a::new().0, 0xcbf2_9ce4_8422_2325);
    let mut h = Fnv1a::new();
    h.0 ^= u64::from(b'a');
    h.0 = h.0.wrapping_mul(0x0000_0100_0000_01b3);
    assert_eq!(h.0, 0xaf63_dc4c_8601_ec8c);
}

#[test]
fn reruns_are_bit_identical_and_match_the_golden_digest() {
    let (d1, end) = digest(3e-3);
    let (d2, _) = digest(3e-3);
    assert_eq!(d1, d2, "two identical runs must give the same digest");
    println!("digest {d1:016x}; final state {end:?}");
    // the run did what it says: 5 s, the gearbox on its way to −2 mm, the crank at ≈ 4 Hz
    assert!((end.t - 5.0).abs() < 1e-9, "t = {}", end.t);
    assert!((end.offset + 2e-3).abs() < 1e-5, "c = {}", end.offset);
    assert!((end.q1_rate / std::f64::consts::TAU - 3.98).abs() < 0.4, "q̇1 = {}", end.q1_rate);

    // a clone continues exactly like the original
    let mut a = new_bed(3e-3);
    let mut h = Fnv1a::new();
    run(&mut a, 0, 200, &mut h);
    let mut b = a.clone();
    let mut hb = Fnv1a(h.0);
    run(&mut a, 200, STEPS - 200, &mut h);
    run(&mut b, 200, STEPS - 200, &mut hb);
    assert_eq!(h.0, d1);
    assert_eq!(hb.0, d1, "a cloned bed must continue bit-identically");

    let text = format!(
        "produced by env-core/tests/golden.rs: TetheredBed, Params::paper() defaults \
         (dt = {} s, {} strips), U = 5 m/s, theta_a = 4 deg, throttle {THROTTLE}, offset 0 with \
         command 3 mm, -2 mm from step {SWITCH_AT} of {STEPS}; FNV-1a 64 over f64::to_bits \
         (little-endian) of every step's TetheredBed::sample(). Regenerate with `make golden`.",
        Params::paper().numerics.dt,
        Params::paper().wing.strips
    );
    check_golden(GOLDEN, d1, &text);
}

#[test]
fn one_bit_of_input_changes_the_digest() {
    let (d, _) = digest(3e-3);
    let (e, end) = digest(3e-3 + 1e-12);
    assert_ne!(d, e, "a 1e-12 m change of the offset command must show in the digest");
    assert!(end.offset.is_finite());
    // and the throttle: one ulp
    let mut b = bed(
        &Params::paper(),
        5.0,
        TetheredDrive::Throttle(f64::from_bits(THROTTLE.to_bits() + 1)),
        0.0,
    );
    b.set_offset_command(3e-3);
    let mut h = Fnv1a::new();
    run(&mut b, 0, STEPS, &mut h);
    assert_ne!(h.0, d, "one ulp of throttle must show in the digest");
}

#[test]
fn step_and_run_cycles_integrate_the_same_trajectory() {
    // run_cycles integrates the output means alongside the state; the state itself must be
    // bit-identical to plain steps
    let mut a = bed(&Params::paper(), 5.0, TetheredDrive::Throttle(THROTTLE), 2.0);
    a.run_cycles(0.3, 1);
    let n = (a.time() / Params::paper().numerics.dt).round() as usize;
    let mut b = bed(&Params::paper(), 5.0, TetheredDrive::Throttle(THROTTLE), 2.0);
    for _ in 0..n {
        b.step();
    }
    assert!(n > 50, "{n} steps");
    let (sa, sb) = (a.sample(), b.sample());
    assert_eq!(sa.q1.to_bits(), sb.q1.to_bits(), "q1 after {n} steps");
    assert_eq!(sa.q1_rate.to_bits(), sb.q1_rate.to_bits(), "q̇1 after {n} steps");
    assert_eq!(sa.offset.to_bits(), sb.offset.to_bits(), "c after {n} steps");
    assert_eq!(sa, sb);
}
