//! DC motor, gear train, ESC and battery (docs/model.md §5; `docs/model.md` "Drivetrain, ESC and
//! battery").
//!
//! Quasi-static electrical model (L/R ≈ 10 µs ≪ dt), PWM-averaged ESC (carrier ≫ electrical
//! pole, so the bridge applies u·V_bat on average):
//!
//! ```text
//! V_oc = OCV(SoC)                      1-cell LiPo resting curve (Ampow chart) or a constant
//! ω_m = N q̇1,   e = k_e ω_m
//! i_src = (u V_oc − e) / (R + u² R_b)   the circuit current with the sag V_bat = V_oc − R_b u i
//! i = i_src                                          ideal (v0) drive
//!   = s⁺(i_src)                                      unidirectional ESC: i ≥ 0, coasts at u = 0
//!   = s⁺(i_src + I_r) − I_r                          active freewheeling, i ≥ −I_r
//!   with s⁺(x) = ½(x + √(x² + ε²)) a smooth max(x, 0)
//! τ_m = k_t (i − i0 sgn ω_m),  P = τ_m ω_m            motor shaft torque and power
//! τ_crank = N τ_m η^tanh(P/P_th)                     gear: η forward, 1/η back-driven
//! i_bat = u i,  V_bat = V_oc − R_b i_bat,  P_bat = V_bat i_bat
//! ```
//!
//! The gear loss P − τ_crank q̇1 = P (1 − η^tanh(P/P_th)) is ≥ 0 for either sign of P and smooth
//! through P = 0 (Simscape Driveline's efficiency blend across a power threshold, with the
//! efficiency as a power of η so that no intermediate value creates power). A Coulomb-friction
//! gear model would add a loss at zero power (stall); the motor's no-load current i0 already
//! carries the speed-independent friction. `u` ∈ [0, 1] is the ESC duty; its slew limit acts at
//! the control rate (`env`). Units: V, A, Ω, N m, rad/s, W, C. `sgn` is a tanh of width
//! 0.5 rad/s at the crank so the friction torque is continuous when the crank stops.

use crate::model::params::{BatteryOcv, Esc, GearLoss, Motor};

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
    /// Power lost in the gear train [W] (≥ 0 with the directional gear loss).
    pub gear_loss: f64,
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

/// Smooth max(x, 0): ½(x + √(x² + ε²)) > 0, within ε/2 of max(x, 0).
#[inline]
fn smooth_positive(x: f64, eps: f64) -> f64 {
    0.5 * (x + (x * x + eps * eps).sqrt())
}

/// Resting open-circuit voltage of a 1-cell LiPo [V] at state of charge 0, 0.05, 0.1, 0.2, …,
/// 1.0: the Ampow LiPo voltage chart (blog.ampow.com/lipo-voltage-chart), as tabulated in
/// docs/model.md §5; the Crazyflie 250 mAh table (`pm_stm32f4.c`) is within 0.1 V.
pub const LIPO_1S_OCV: [(f64, f64); 12] = [
    (0.0, 3.27),
    (0.05, 3.61),
    (0.1, 3.69),
    (0.2, 3.73),
    (0.3, 3.77),
    (0.4, 3.80),
    (0.5, 3.84),
    (0.6, 3.87),
    (0.7, 3.95),
    (0.8, 4.02),
    (0.9, 4.11),
    (1.0, 4.20),
];

/// Precomputed motor model.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorModel {
    p: Motor,
    kt: f64,
    /// ln η_g (0 with the symmetric v0 gear, whose η multiplies the torque directly).
    ln_eta: f64,
    /// 1 / P_th [1/W].
    inv_p_th: f64,
    /// Capacity [C].
    capacity: f64,
}

/// Crank speed [rad/s] over which the friction sign is smoothed.
const FRICTION_SMOOTHING: f64 = 0.5;

impl MotorModel {
    /// Build from the parameters.
    pub fn new(p: &Motor) -> Self {
        Self {
            kt: p.kt(),
            ln_eta: crate::math::portable::ln(p.gear_efficiency),
            inv_p_th: 1.0 / p.gear_loss_smoothing_w,
            capacity: p.battery_capacity_mah * 3.6,
            p: p.clone(),
        }
    }

    /// Torque constant [N m/A].
    pub fn kt(&self) -> f64 {
        self.kt
    }

    /// The parameters.
    pub fn params(&self) -> &Motor {
        &self.p
    }

    /// Battery capacity [C].
    pub fn capacity(&self) -> f64 {
        self.capacity
    }

    /// State of charge after drawing `charge` [C] from the reset state (clamped to [0, 1]).
    #[inline]
    pub fn state_of_charge(&self, charge: f64) -> f64 {
        (self.p.battery_soc0 - charge / self.capacity).clamp(0.0, 1.0)
    }

    /// Open-circuit voltage [V] at state of charge `soc` (piecewise linear in the table).
    #[inline]
    pub fn open_circuit_voltage(&self, soc: f64) -> f64 {
        match self.p.battery_ocv {
            BatteryOcv::Constant => self.p.battery_voltage,
            BatteryOcv::Lipo1s => {
                let s = soc.clamp(0.0, 1.0);
                let mut k = 1;
                while k < LIPO_1S_OCV.len() - 1 && LIPO_1S_OCV[k].0 < s {
                    k += 1;
                }
                let (s0, v0) = LIPO_1S_OCV[k - 1];
                let (s1, v1) = LIPO_1S_OCV[k];
                v0 + (v1 - v0) * (s - s0) / (s1 - s0)
            }
        }
    }

    /// Operating point at duty `u` ∈ [0, 1], crank speed `crank_rate` [rad/s] and the battery at
    /// the reset state of charge.
    #[inline]
    pub fn output(&self, u: f64, crank_rate: f64) -> MotorOutput {
        self.output_at(u, crank_rate, self.open_circuit_voltage(self.p.battery_soc0))
    }

    /// Operating point at duty `u` ∈ [0, 1], crank speed `crank_rate` [rad/s] and battery
    /// open-circuit voltage `v_oc` [V].
    #[inline]
    pub fn output_at(&self, u: f64, crank_rate: f64, v_oc: f64) -> MotorOutput {
        let p = &self.p;
        let u = u.clamp(0.0, 1.0);
        let wm = p.gear_ratio * crank_rate;
        let emf = self.kt * wm;
        // i = (u V − emf)/R with V = V_oc − R_b u i  →  i = (u V_oc − emf)/(R + u² R_b)
        let i_src = (u * v_oc - emf) / (p.resistance + u * u * p.battery_resistance);
        let eps = p.current_smoothing;
        let i = match p.esc {
            Esc::Ideal => i_src,
            Esc::Unidirectional => smooth_positive(i_src, eps),
            Esc::ActiveFreewheel => {
                smooth_positive(i_src + p.max_regen_current, eps) - p.max_regen_current
            }
        };
        let friction = p.no_load_current * smooth_sign(crank_rate / FRICTION_SMOOTHING);
        let tau_m = self.kt * (i - friction);
        let shaft = tau_m * wm;
        let crank_torque = match p.gear_loss {
            GearLoss::Symmetric => p.gear_efficiency * p.gear_ratio * tau_m,
            GearLoss::Directional => {
                let f =
                    crate::math::portable::exp(self.ln_eta * smooth_sign(shaft * self.inv_p_th));
                f * p.gear_ratio * tau_m
            }
        };
        let i_bat = u * i;
        let v_bat = v_oc - p.battery_resistance * i_bat;
        MotorOutput {
            crank_torque,
            current: i,
            battery_current: i_bat,
            battery_power: v_bat * i_bat,
            battery_voltage: v_bat,
            gear_loss: shaft - crank_torque * crank_rate,
        }
    }

    /// Throttle giving a steady crank speed `crank_rate` [rad/s] against a mean load torque
    /// `load` [N m] at the reset state of charge (quasi-static inverse, forward gear efficiency;
    /// the initial guess of trims).
    pub fn throttle_for(&self, crank_rate: f64, load: f64) -> f64 {
        let p = &self.p;
        let i = load / (p.gear_efficiency * p.gear_ratio * self.kt) + p.no_load_current;
        let v = self.open_circuit_voltage(p.battery_soc0);
        ((p.resistance * i + self.kt * p.gear_ratio * crank_rate) / (v - p.battery_resistance * i))
            .clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stall_torque_and_no_load_speed_match_physics_md() {
        // docs/model.md §5 is the v0 drive: ideal source, 3.7 V, symmetric η
        let p = Motor::v0();
        let m = MotorModel::new(&p);
        // crank stall torque 9.7e-2 N m, no-load crank speed 51.9 rad/s
        // stall torque with friction fully on: extrapolate from 3 rad/s with the EMF damping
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
    fn energy_balance_battery_equals_shaft_copper_friction_esc_and_battery_loss() {
        for esc in [Esc::Ideal, Esc::Unidirectional, Esc::ActiveFreewheel] {
            let p = Motor { esc, ..Motor::default() };
            let m = MotorModel::new(&p);
            for (u, w) in [(0.54, 25.0), (1.0, 40.0), (0.3, 10.0), (0.2, 30.0), (0.0, 30.0)] {
                let v_oc = m.open_circuit_voltage(0.5);
                let o = m.output_at(u, w, v_oc);
                let wm = p.gear_ratio * w;
                let p_shaft = m.kt() * (o.current - p.no_load_current * smooth_sign(w / 0.5)) * wm;
                let p_copper = o.current * o.current * p.resistance;
                let p_friction = m.kt() * p.no_load_current * smooth_sign(w / 0.5) * wm;
                // what the ESC passes (u V_bat i) minus what the winding takes (e i + i² R): zero
                // while the circuit equation holds, the freewheel diode's share when clamped
                let p_esc = o.battery_power - (p_shaft + p_copper + p_friction);
                let i_src =
                    (u * v_oc - m.kt() * wm) / (p.resistance + u * u * p.battery_resistance);
                if esc == Esc::Ideal || i_src > 0.05 {
                    assert!(p_esc.abs() < 1e-4, "{esc:?} {u} {w}: {p_esc}");
                }
                // open-circuit power covers the battery loss R_b i_bat²
                let p_oc = v_oc * o.battery_current;
                let p_battery_loss = o.battery_current * o.battery_current * p.battery_resistance;
                assert!((p_oc - o.battery_power - p_battery_loss).abs() < 1e-12);
                // crank power = shaft power − gear loss, the loss ≥ 0
                assert!((o.crank_torque * w - (p_shaft - o.gear_loss)).abs() < 1e-12);
                assert!(o.gear_loss >= 0.0, "{esc:?} {u} {w}: gear loss {}", o.gear_loss);
            }
        }
    }

    #[test]
    fn gear_loss_is_non_negative_and_smooth_in_both_power_directions() {
        let m = MotorModel::new(&Motor::default());
        let (mut forward, mut back) = (0, 0);
        let mut prev: Option<f64> = None;
        for k in 0..=4000 {
            // sweep through the no-load speed at u = 0.5: forward, zero, then back-driven power
            let w = 20.0 + k as f64 * 0.005;
            let o = m.output(0.5, w);
            assert!(o.gear_loss >= 0.0, "ω = {w}: loss {}", o.gear_loss);
            let shaft = o.crank_torque * w + o.gear_loss;
            if shaft > 0.15 {
                forward += 1;
                assert!((o.crank_torque * w / shaft - 0.8).abs() < 1e-6);
            } else if shaft < -0.15 {
                back += 1;
                assert!((o.crank_torque * w / shaft - 1.25).abs() < 1e-6, "1/η back-driven");
            }
            // continuous torque: no step at the power reversal
            if let Some(t) = prev {
                assert!((o.crank_torque - t).abs() < 2e-5, "ω = {w}");
            }
            prev = Some(o.crank_torque);
        }
        assert!(forward > 100 && back > 100, "{forward} {back}");
        // the v0 symmetric gear creates power when back-driven
        let v0 = MotorModel::new(&Motor { gear_loss: GearLoss::Symmetric, ..Motor::default() });
        assert!(v0.output(0.1, 40.0).gear_loss < 0.0);
    }

    #[test]
    fn esc_modes_bound_the_winding_current() {
        let uni = MotorModel::new(&Motor::default());
        let afw = MotorModel::new(&Motor { esc: Esc::ActiveFreewheel, ..Motor::default() });
        let ideal = MotorModel::new(&Motor { esc: Esc::Ideal, ..Motor::default() });
        for (u, w) in [(0.0, 30.0), (0.1, 50.0), (0.3, 30.0), (0.0, 15.0)] {
            let o = uni.output(u, w);
            assert!(o.current >= 0.0 && o.battery_current >= 0.0, "{u} {w}");
            assert!(o.current < 1e-4, "coasting: {}", o.current);
            assert!(afw.output(u, w).current >= -0.2);
            assert!(ideal.output(u, w).current < -0.2, "{u} {w}");
        }
        // unidirectional at duty 0: coasting, the crank torque is the motor friction alone
        let o = uni.output(0.0, 30.0);
        assert_eq!(o.battery_current, 0.0);
        let p = Motor::default();
        let friction = -p.gear_ratio * uni.kt() * p.no_load_current;
        assert!((o.crank_torque / friction - 1.25).abs() < 0.01, "{}", o.crank_torque);
        // the active freewheel brakes, at most −I_r
        let o = afw.output(0.0, 30.0);
        assert!((o.current + 0.2).abs() < 1e-4 && o.crank_torque < 3.0 * friction);
    }

    #[test]
    fn lipo_open_circuit_voltage_follows_the_cited_table() {
        let m = MotorModel::new(&Motor::default());
        assert_eq!(m.open_circuit_voltage(1.0), 4.20);
        assert_eq!(m.open_circuit_voltage(0.0), 3.27);
        assert!((m.open_circuit_voltage(0.5) - 3.84).abs() < 1e-12);
        assert!((m.open_circuit_voltage(0.75) - 3.985).abs() < 1e-12);
        let mut last = 0.0;
        for k in 0..=1000 {
            let v = m.open_circuit_voltage(k as f64 / 1000.0);
            assert!(v > last);
            last = v;
        }
        // 105 mAh: 378 C; drawing 37.8 C takes 10 % of charge
        assert!((m.state_of_charge(37.8) - 0.4).abs() < 1e-12);
        let c = MotorModel::new(&Motor::v0());
        assert_eq!(c.open_circuit_voltage(0.1), 3.7);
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
}
