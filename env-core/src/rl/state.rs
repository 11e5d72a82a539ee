//! The true state of an env as named entries: the one table of the keys of
//! `aifm._core.Env.state()` and of the shm server's `STATE` reply (`aifm_shm`), so that the
//! two cannot drift. Every key carries its SI unit as a suffix (`_m`, `_m_s`, `_rad`, ...);
//! frames as in [`Snapshot`] (world z up, body FLU).

use super::env::{target_key, Env};
use super::task::Snapshot;

/// One value of the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StateValue {
    /// A scalar.
    Scalar(f64),
    /// A 3-vector (world or body frame, as the key says).
    Vector([f64; 3]),
}

/// Key of the nested group of [`cycle_mean_entries`].
pub const CYCLE_MEAN_KEY: &str = "cycle_mean";

/// The top-level entries of the state of `s`, in order (without [`CYCLE_MEAN_KEY`] and the
/// task targets: see [`cycle_mean_entries`] and [`target_entries`]).
pub fn entries(s: &Snapshot) -> [(&'static str, StateValue); 28] {
    use StateValue::{Scalar as S, Vector as V};
    [
        ("time_s", S(s.time)),
        ("position_m", V(s.position_w)),
        ("velocity_m_s", V(s.velocity_w)),
        ("air_velocity_body_m_s", V(s.air_velocity_b)),
        ("airspeed_m_s", S(s.airspeed)),
        ("alpha_rad", S(s.alpha)),
        ("beta_rad", S(s.beta)),
        ("roll_rad", S(s.roll)),
        ("pitch_rad", S(s.pitch)),
        ("heading_rad", S(s.heading)),
        ("rates_body_rad_s", V(s.rates_b)),
        ("crank_angle_rad", S(s.crank_angle)),
        ("crank_rate_rad_s", S(s.crank_rate)),
        ("frequency_hz", S(s.crank_rate / std::f64::consts::TAU)),
        ("offset_m", S(s.offset)),
        ("offset_command_m", S(s.offset_cmd)),
        ("travel_m", S(s.travel)),
        ("throttle", S(s.throttle)),
        ("current_a", S(s.current)),
        ("battery_power_w", S(s.battery_power)),
        ("energy_j", S(s.energy)),
        ("battery_current_a", S(s.battery_current)),
        ("battery_voltage_v", S(s.battery_voltage)),
        ("state_of_charge", S(s.state_of_charge)),
        ("roll_moment_nm", S(s.roll_moment)),
        ("yaw_moment_nm", S(s.yaw_moment)),
        ("wing_angle_right_rad", S(s.wing_angles[0])),
        ("wing_angle_left_rad", S(s.wing_angles[1])),
    ]
}

/// The flapping-cycle means of `s` (the group [`CYCLE_MEAN_KEY`]).
pub fn cycle_mean_entries(s: &Snapshot) -> [(&'static str, f64); 7] {
    let m = &s.mean;
    [
        ("climb_rate_m_s", m.climb_rate),
        ("airspeed_m_s", m.airspeed),
        ("roll_rad", m.roll),
        ("pitch_rad", m.pitch),
        ("yaw_rate_rad_s", m.yaw_rate),
        ("yaw_moment_nm", m.yaw_moment),
        ("frequency_hz", m.frequency),
    ]
}

/// Each wing's stroke at the current gearbox offset ([`Env::wing_strokes`]): its bottom and
/// top wing angles [rad], tip up, as drawn by the renderer.
pub fn stroke_entries(env: &Env) -> [(&'static str, f64); 4] {
    let [r, l] = env.wing_strokes();
    [
        ("stroke_bottom_right_rad", r[0]),
        ("stroke_top_right_rad", r[1]),
        ("stroke_bottom_left_rad", l[0]),
        ("stroke_top_left_rad", l[1]),
    ]
}

/// The task targets of `env` keyed by [`target_key`] (`target_heading_rad`, ...).
pub fn target_entries(env: &Env) -> impl Iterator<Item = (String, f64)> + '_ {
    env.targets().into_iter().map(|(name, value, unit)| (target_key(name, unit), value))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_keys_are_unique_and_carry_units() {
        let s = Snapshot::default();
        let keys: Vec<&str> = entries(&s).iter().map(|(k, _)| *k).collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), keys.len());
        assert!(!keys.contains(&CYCLE_MEAN_KEY));
        let means: Vec<&str> = cycle_mean_entries(&s).iter().map(|(k, _)| *k).collect();
        assert!(means.contains(&"climb_rate_m_s") && means.contains(&"frequency_hz"));
    }

    #[test]
    fn the_state_gives_the_wing_angles_of_the_envs_own_linkage() {
        use crate::rl::env::{EnvConfig, ResetOptions};
        use crate::rl::task::TaskKind;
        for task in [TaskKind::Tethered, TaskKind::Heading] {
            let mut env = Env::new(EnvConfig::for_task(task)).expect("valid configuration");
            let mut obs = vec![0f32; env.obs_dim()];
            env.reset(Some(3), &ResetOptions::default(), &mut obs).expect("reset");
            // the mirror gearbox at c = 0: both strokes equal
            let [r0, l0] = env.wing_strokes();
            assert!(
                (r0[0] - l0[0]).abs() < 1e-12 && (r0[1] - l0[1]).abs() < 1e-12,
                "{r0:?} {l0:?}"
            );
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for _ in 0..50 {
                // full right offset command: the right stroke grows, the left one shrinks (AIFM)
                env.step(&[1.0, 0.6], &mut obs).expect("step");
                let [r, _] = env.wing_strokes();
                let q4 = env.snapshot().wing_angles[0];
                assert!(r[0] - 1e-9 <= q4 && q4 <= r[1] + 1e-9, "{task:?}: q4 {q4} outside {r:?}");
                lo = lo.min(q4);
                hi = hi.max(q4);
            }
            let [r, l] = env.wing_strokes();
            assert!(r[1] - r[0] > l[1] - l[0] + 0.1, "{task:?}: c > 0 enlarges the right stroke");
            // the sampled angles sweep most of the stroke (20 ms samples of a ~4 Hz flap)
            assert!(hi - lo > 0.8 * (r0[1] - r0[0]), "{task:?}: swept {lo}..{hi}");
        }
    }
}
