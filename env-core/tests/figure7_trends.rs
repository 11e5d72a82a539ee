//! The seed paper's Fig. 7 / §V trends (docs/model.md §11 table) as assertions, at constant
//! crank speed (4 Hz) and with the motor-driven crank (U = 5 m/s, θa = 4°, c ∈ {−5, −2.5, 0,
//! 2.5, 5} mm).
//!
//! Motor driven, the comparison is made at the same throttle (0.5424; the frequency then drops
//! at ±5, as the seed observed) and, where the seed compares at equal frequency, with the
//! throttle trimmed per offset to the c = 0 frequency.

mod common;

use aifm_core::params::Params;
use aifm_core::tethered::{CycleMeans, TetheredSample};
use common::*;

const OFFSETS: [f64; 5] = [-5.0, -2.5, 0.0, 2.5, 5.0];

/// Crank angle [deg, 90..450] of the largest and smallest value of `f` over the sampled cycle.
fn arg_extremes(samples: &[TetheredSample], f: impl Fn(&TetheredSample) -> f64) -> (f64, f64) {
    let deg = |s: &TetheredSample| (s.q1 - samples[0].q1).to_degrees() + 90.0;
    let max = samples.iter().max_by(|a, b| f(a).total_cmp(&f(b))).unwrap();
    let min = samples.iter().min_by(|a, b| f(a).total_cmp(&f(b))).unwrap();
    (deg(max), deg(min))
}

/// The trends both drive modes share.
fn check_common_trends(label: &str, runs: &[(f64, CycleMeans, Vec<TetheredSample>)]) {
    let at = |c: f64| runs.iter().find(|r| r.0 == c).unwrap();
    for (c, m, samples) in runs {
        // in phase: both wings reverse at q1 = 90° (top) and 270° (bottom)
        for (w, a) in [("right", m.reversal_right_deg), ("left", m.reversal_left_deg)] {
            assert!((a[0] - 90.0).abs() < 0.1, "{label} c={c}: {w} top reversal at {}°", a[0]);
            assert!((a[1] - 270.0).abs() < 0.1, "{label} c={c}: {w} bottom reversal at {}°", a[1]);
        }
        assert!((m.reversal_right_deg[0] - m.reversal_left_deg[0]).abs() < 0.1);
        assert!((m.reversal_right_deg[1] - m.reversal_left_deg[1]).abs() < 0.1);
        // ... and in the sampled trajectory: the wing-angle extremes at 90°(=450°) and 270°
        for (w, (top, bottom)) in
            [("q4", arg_extremes(samples, |s| s.q4)), ("q7", arg_extremes(samples, |s| s.q7))]
        {
            let top = if top > 270.0 { top - 360.0 } else { top };
            assert!((top - 90.0).abs() <= 1.0, "{label} c={c}: {w} max at {top}°");
            assert!((bottom - 270.0).abs() <= 1.0, "{label} c={c}: {w} min at {bottom}°");
        }
        // amplitude: the right wing swings more for c > 0
        if *c > 0.0 {
            assert!(m.amplitude_right_deg > m.amplitude_left_deg + 5.0, "{label} c={c}: {m:?}");
        } else if *c < 0.0 {
            assert!(m.amplitude_right_deg < m.amplitude_left_deg - 5.0, "{label} c={c}: {m:?}");
        } else {
            assert_eq!(m.amplitude_right_deg, m.amplitude_left_deg);
        }
        // net positive thrust in all configurations
        assert!(m.thrust_n() > 5e-3, "{label} c={c}: thrust {}", m.thrust_n());
        // no stall anywhere (the "rate" twist keeps the flow attached)
        assert!(m.separated_fraction < 1e-12, "{label} c={c}: separated {}", m.separated_fraction);
        // yaw: more thrust on the larger-amplitude wing; c > 0 turns the nose left (M_z > 0)
        if *c != 0.0 {
            assert_eq!(m.yaw_moment_nm > 0.0, *c > 0.0, "{label} c={c}: M_z {}", m.yaw_moment_nm);
            assert_eq!(m.thrust_right_n > m.thrust_left_n, *c > 0.0, "{label} c={c}");
            // the larger-Φ wing has the larger lift peak (biased peaks)
            let peak = |i: usize| samples.iter().map(|s| s.lift[i]).fold(f64::MIN, f64::max);
            let (big, small) = if *c > 0.0 { (peak(0), peak(1)) } else { (peak(1), peak(0)) };
            println!("{label} c={c}: lift peaks {big:.4} (larger Φ) vs {small:.4} N");
            assert!(big > small * (1.0 + 0.02 * c.abs()), "{label} c={c}: lift peaks");
        }
    }
    let (m0, m5, m5n) = (&at(0.0).1, &at(5.0).1, &at(-5.0).1);
    // roll moment: zero at c = 0, opposite signs at ±5
    assert_eq!(m0.roll_moment_nm, 0.0, "{label}");
    assert_eq!(m0.yaw_moment_nm, 0.0, "{label}");
    assert!(m5.roll_moment_nm * m5n.roll_moment_nm < 0.0, "{label}: roll signs at ±5");
    assert!(m5.roll_moment_nm.abs() > 1e-5, "{label}: roll at +5 {}", m5.roll_moment_nm);
    // yaw grows monotonically with c
    for w in runs.windows(2) {
        assert!(w[1].1.yaw_moment_nm > w[0].1.yaw_moment_nm, "{label}: yaw not monotonic in c");
        assert!(w[1].1.amplitude_right_deg > w[0].1.amplitude_right_deg);
    }
}

#[test]
fn constant_speed_trends() {
    let p = Params::paper();
    let runs: Vec<_> = OFFSETS
        .iter()
        .map(|&c| {
            let (m, s) = constant_speed(&p, 5.0, c);
            println!("{}", row("4 Hz", &m));
            (c, m, s)
        })
        .collect();
    check_common_trends("constant speed", &runs);
    let m0 = &runs[2].1;
    for (c, m, _) in &runs {
        // total lift the same for all c ("marginally consistent"): −0.9 % at ±5
        let dl = m.lift_n() / m0.lift_n() - 1.0;
        assert!(dl.abs() < 0.015, "c={c}: total lift changes by {:.2} %", 100.0 * dl);
        if c.abs() == 5.0 {
            // total thrust at ±5 higher than at 0: +44 %
            let dt = m.thrust_n() / m0.thrust_n() - 1.0;
            assert!((0.30..0.60).contains(&dt), "c={c}: thrust gain {:.1} %", 100.0 * dt);
            // roll sign of seed Table III: c = +5 → M_x < 0 (more lift further out on the right)
            assert_eq!(m.roll_moment_nm < 0.0, *c > 0.0, "c={c}: M_x {}", m.roll_moment_nm);
            // known deviation (docs/model.md §11 "partial ✗"): the larger-Φ wing's mean lift is
            // ≈ 4 % lower than the smaller wing's (cos q_w and DeLaurier's ρUV scaling)
            let (big, small) = if *c > 0.0 {
                (m.lift_right_n, m.lift_left_n)
            } else {
                (m.lift_left_n, m.lift_right_n)
            };
            let d = big / small - 1.0;
            assert!((-0.06..-0.02).contains(&d), "c={c}: larger-Φ wing lift {:.2} %", 100.0 * d);
            // the prescribed drive needs more torque for asymmetric flapping
            assert!(m.crank_torque_mean_nm > 1.1 * m0.crank_torque_mean_nm);
            assert!(m.crank_torque_peak_nm > 1.1 * m0.crank_torque_peak_nm);
        }
    }
}

#[test]
fn motor_driven_trends() {
    let p = Params::paper();
    let runs: Vec<_> = OFFSETS
        .iter()
        .map(|&c| {
            let (m, s) = motor(&p, 5.0, THROTTLE, c);
            println!("{}", row("u=0.5424", &m));
            (c, m, s)
        })
        .collect();
    check_common_trends("motor", &runs);
    let m0 = &runs[2].1;
    for (c, m, _) in &runs {
        if *c == 0.0 {
            continue;
        }
        // the seed: asymmetric flapping needs more torque; the frequency at the same throttle
        // drops (≈ −1 % at ±5)
        assert!(m.frequency_hz < m0.frequency_hz, "c={c}: f {}", m.frequency_hz);
        assert!(m.crank_torque_mean_nm > m0.crank_torque_mean_nm, "c={c}: mean torque");
        assert!(m.crank_torque_peak_nm > m0.crank_torque_peak_nm, "c={c}: peak torque");
        assert!(m.current_mean_a > m0.current_mean_a, "c={c}: current");
        // the motor-driven roll moment at c = +5 is positive (docs/model.md §11): opposite to
        // the constant-speed case and to the seed's Table III
        assert_eq!(m.roll_moment_nm > 0.0, *c > 0.0, "c={c}: M_x {}", m.roll_moment_nm);
        // total lift at the same throttle: −2.1 % at ±5, −0.5 % at ±2.5. NOTE: the 1.5 % of
        // the constant-speed case is NOT met with the motor (see the test report).
        let dl = m.lift_n() / m0.lift_n() - 1.0;
        assert!(dl.abs() < 0.025, "c={c}: total lift changes by {:.2} %", 100.0 * dl);
        // total thrust: +27 % at ±5 at the same throttle
        let dt = m.thrust_n() / m0.thrust_n() - 1.0;
        if c.abs() == 5.0 {
            assert!((0.20..0.60).contains(&dt), "c={c}: thrust gain {:.1} %", 100.0 * dt);
            let df = m.frequency_hz / m0.frequency_hz - 1.0;
            assert!((-0.02..-0.005).contains(&df), "c={c}: frequency change {:.2} %", 100.0 * df);
            let dtau = m.crank_torque_mean_nm / m0.crank_torque_mean_nm - 1.0;
            assert!((0.08..0.20).contains(&dtau), "c={c}: mean torque +{:.1} %", 100.0 * dtau);
        }
    }
    // peak crank torque grows with the asymmetry |c|
    assert!(runs[3].1.crank_torque_peak_nm > m0.crank_torque_peak_nm);
    assert!(runs[4].1.crank_torque_peak_nm > runs[3].1.crank_torque_peak_nm);
    assert!(runs[1].1.crank_torque_mean_nm > m0.crank_torque_mean_nm);
    assert!(runs[0].1.crank_torque_mean_nm > runs[1].1.crank_torque_mean_nm);

    // at equal frequency (throttle trimmed to the c = 0 frequency): the seed's "required higher
    // power to reach 3.5 Hz", and the thrust gain of ±5
    for c in [5.0, -5.0] {
        let (u, m) = trim_throttle(&p, c, m0.frequency_hz);
        println!("{} (throttle {u:.5})", row("equal f", &m));
        assert!(u > THROTTLE * 1.005, "c={c}: trimmed throttle {u}");
        assert!(m.power_w > 1.05 * m0.power_w, "c={c}: power {} vs {}", m.power_w, m0.power_w);
        assert!(m.crank_torque_peak_nm > m0.crank_torque_peak_nm * 1.05);
        let dt = m.thrust_n() / m0.thrust_n() - 1.0;
        assert!((0.30..0.60).contains(&dt), "c={c}: equal-f thrust gain {:.1} %", 100.0 * dt);
        let dl = m.lift_n() / m0.lift_n() - 1.0;
        assert!(dl.abs() < 0.025, "c={c}: equal-f total lift changes by {:.2} %", 100.0 * dl);
        assert_eq!(m.yaw_moment_nm > 0.0, c > 0.0);
    }
}
