//! Brushed/outrunner DC motor with gear reduction and battery (physics.md §3.4).
//!
//! Quasi-static electrical model (L/R ≈ 10 µs ≪ dt):
//!
//! ```text
//! V_m = u V_bat,   ω_m = N q̇1,   i = (V_m − k_e ω_m) / R      (i ≥ 0 without regeneration)
//! τ_m = k_t (i − i0 sgn ω_m),    τ_crank = η_g N τ_m
//! i_bat = u i,    P_bat = u V_bat i,    P_mech = τ_crank q̇1
//! ```
//!
//! With a battery internal resistance R_b the terminal voltage sags: V_bat = V_oc − R_b i_bat,
//! solved in closed form (i is linear in V_bat). `u` ∈ [0, 1] is the ESC duty (throttle).
//! Units: V, A, Ω, N m, rad/s, W. `sgn` uses a smooth tanh of width 0.5 rad/s at the crank so
//! the friction torque is continuous when the crank stops.

use crate::model::params::Motor;

/// Motor operating point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorOutput {
    /// Torque delivered to the crank [N m].
    pub crank_torque: f64,
    /// Motor (winding) current [A].
    pub current: f64,
    /// Battery current [A].
    pub battery_current: f64,
    /// Electrical power drawn from the battery [W].
    pub battery_power: f64,
    /// Battery terminal voltage [V].
    pub battery_voltage: f64,
}

/// tanh(x) from the portable exponential.
#[inline]
pub(crate) fn smooth_sign(x: f64) -> f64 {
    // beyond |x| = 19.5, 2/(e^{2x} + 1) < 2^-54 and the result rounds to ±1 exactly
    if x.abs() >= 19.5 {
        return 1.0f64.copysign(x);
    }
    1.0 - 2.0 / (crate::math::portable::exp(2.0 * x) + 1.0)
}

/// Precomputed motor model.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorModel {
    p: Motor,
    kt: f64,
}

/// Crank speed [rad/s] over which the friction sign is smoothed.
const FRICTION_SMOOTHING: f64 = 0.5;

impl MotorModel {
    /// Build from the parameters.
    pub fn new(p: &Motor) -> Self {
        Self { kt: p.kt(), p: p.clone() }
    }

    /// Torque constant [N m/A].
    pub fn kt(&self) -> f64 {
        self.kt
    }

    /// Operating point at throttle `u` ∈ [0, 1] and crank speed `crank_rate` [rad/s].
    #[inline]
    pub fn output(&self, u: f64, crank_rate: f64) -> MotorOutput {
        let p = &self.p;
        let u = u.clamp(0.0, 1.0);
        let wm = p.gear_ratio * crank_rate;
        let emf = self.kt * wm;
        // i = (u V − emf)/R with V = V_oc − R_b u i  →  i = (u V_oc − emf)/(R + u² R_b)
        let mut i = (u * p.battery_voltage - emf) / (p.resistance + u * u * p.battery_resistance);
        if !p.regenerative {
            i = i.max(0.0);
        }
        let friction = p.no_load_current * smooth_sign(crank_rate / FRICTION_SMOOTHING);
        let tau_m = self.kt * (i - friction);
        let i_bat = u * i;
        let v_bat = p.battery_voltage - p.battery_resistance * i_bat;
        MotorOutput {
            crank_torque: p.gear_efficiency * p.gear_ratio * tau_m,
            current: i,
            battery_current: i_bat,
            battery_power: v_bat * i_bat,
            battery_voltage: v_bat,
        }
    }

    /// Throttle giving a steady crank speed `crank_rate` [rad/s] against a mean load torque
    /// `load` [N m] (quasi-static inverse; the initial guess of trims).
    pub fn throttle_for(&self, crank_rate: f64, load: f64) -> f64 {
        let p = &self.p;
        let i = load / (p.gear_efficiency * p.gear_ratio * self.kt) + p.no_load_current;
        ((p.resistance * i + self.kt * p.gear_ratio * crank_rate) / p.battery_voltage)
            .clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stall_torque_and_no_load_speed_match_physics_md() {
        let m = MotorModel::new(&Motor::default());
        // physics.md §3.4: crank stall torque 9.7e-2 N m, no-load crank speed 51.9 rad/s
        // stall torque with friction fully on: extrapolate from 3 rad/s with the EMF damping
        let p = Motor::default();
        let w = 3.0;
        let emf_damping =
            p.gear_efficiency * (p.gear_ratio * m.kt()) * (p.gear_ratio * m.kt()) / p.resistance;
        let stall = m.output(1.0, w).crank_torque + emf_damping * w;
        assert!((stall - 9.658e-2).abs() < 1e-5, "{stall}");
        let mut lo = 0.0;
        let mut hi = 100.0;
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if m.output(1.0, mid).crank_torque > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        assert!((lo - 51.9).abs() < 0.05, "no-load speed {lo}");
        // back-EMF damping at the crank η N² k_t k_e / R = 1.9e-3 N m s
        let d = -(m.output(0.5, 20.001).crank_torque - m.output(0.5, 19.999).crank_torque) / 0.002;
        assert!((d - 1.86e-3).abs() < 0.02e-3, "damping {d}");
    }

    #[test]
    fn energy_balance_electrical_equals_mechanical_plus_losses() {
        for rb in [0.0, 0.3] {
            let p = Motor { battery_resistance: rb, ..Motor::default() };
            let m = MotorModel::new(&p);
            for (u, w) in [(0.54, 25.0), (1.0, 40.0), (0.3, 10.0)] {
                let o = m.output(u, w);
                let wm = p.gear_ratio * w;
                let p_shaft = m.kt() * (o.current - p.no_load_current * smooth_sign(w / 0.5)) * wm;
                let p_copper = o.current * o.current * p.resistance;
                let p_friction = m.kt() * p.no_load_current * smooth_sign(w / 0.5) * wm;
                let p_battery_loss = o.battery_current * o.battery_current * rb;
                // battery power at terminals = u·V·i: PWM-averaged, the ESC passes u V i
                let p_in = o.battery_power;
                assert!((p_in - (p_shaft + p_copper + p_friction)).abs() < 1e-12, "{u} {w}");
                // open-circuit power covers the battery loss too
                let p_oc = p.battery_voltage * o.battery_current;
                assert!((p_oc - p_in - p_battery_loss).abs() < 1e-12);
                // crank power = gear efficiency × shaft power
                assert!((o.crank_torque * w - p.gear_efficiency * p_shaft).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn smooth_sign_saturates_exactly_where_it_is_cut_short() {
        let slow = |x: f64| {
            let x = x.clamp(-20.0, 20.0);
            1.0 - 2.0 / (crate::math::portable::exp(2.0 * x) + 1.0)
        };
        for i in 0..=4000 {
            let x = 18.0 + i as f64 * 1e-3;
            assert_eq!(smooth_sign(x).to_bits(), slow(x).to_bits(), "{x}");
            assert_eq!(smooth_sign(-x).to_bits(), slow(-x).to_bits(), "{x}");
        }
        for x in [25.0, 1e3, f64::INFINITY] {
            assert_eq!(smooth_sign(x), 1.0);
            assert_eq!(smooth_sign(-x), -1.0);
        }
    }

    #[test]
    fn no_regeneration_clamps_current() {
        let m = MotorModel::new(&Motor { regenerative: false, ..Motor::default() });
        assert_eq!(m.output(0.1, 50.0).current, 0.0);
        let r = MotorModel::new(&Motor::default());
        assert!(r.output(0.1, 50.0).current < 0.0);
    }
}
