//! Vehicle and model parameters.
//!
//! Every physical constant of the model lives here, in serde structs with documented defaults,
//! units and sources (`docs/model.md` section numbers; `[SEED]` = the seed paper, `[ASSUMED]` = our
//! engineering choice, `[DERIVED]` = follows from the others). Linkage lengths are in **mm**
//! (as in the seed's Table I); everything else is SI.
//!
//! Two presets exist:
//! * [`Params::paper`]: the configuration of docs/model.md §2–§3, §11 used by the tethered study and
//!   its reference values (§4.1). No root dihedral, the §3.5 tail.
//! * [`Params::free_flight`] (also [`Default`]): the free-flight design of docs/model.md §10.1:
//!   15° wing-root dihedral, fin area 1.2e-3 m², tail incidence −8°.
//!
//! Files: [`Params::from_toml_str`], [`Params::from_json_str`] and [`Params::load`] accept a
//! partial document; missing fields keep the preset's value, unknown fields are rejected.
//! Every load runs [`Params::validate`], which names the offending field.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::ConfigError;

/// Which physical gearbox reading of the seed to model (docs/model.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GearboxReading {
    /// Left half is the exact mirror of the right half (two counter-rotating crank pins).
    /// Reproduces the seed's "exactly symmetric at c = 0". Recommended default.
    Mirror,
    /// Both couplers on one crank pin (literal reading): small roll moment at c = 0.
    Single,
}

/// Dynamic twist law (docs/model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TwistLaw {
    /// δθ = β0 r q_w'(q1) / G0: each wing twists with its own flapping velocity. Default.
    Rate,
    /// δθ = β0 r cos(q1), the seed's form, identical for both wings.
    Seed,
}

/// Dynamic pressure used in the circulatory normal force (docs/model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CirculationForm {
    /// DeLaurier's ρ U V / 2. Default.
    Uv,
    /// Sane–Dickinson-style ρ V² / 2 ("V2" variant): much stronger direct roll moment.
    V2,
}

/// Skin-friction law (docs/model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkinFriction {
    /// DeLaurier / Hoerner turbulent flat plate, C_df = 0.89 / (log10 Re)^2.58 (both sides).
    Turbulent,
    /// Blasius laminar flat plate, both sides, C_df = 2.656 / sqrt(Re).
    Laminar,
}

/// AIFM linkage geometry in the mechanism plane, millimetres (docs/model.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Linkage {
    /// Crank OA [mm]. [SEED Table I] 7.
    pub l1_mm: f64,
    /// Coupler AB [mm]. [SEED] 30.
    pub l2_mm: f64,
    /// Rocker CB [mm]. [SEED] 13.
    pub l3_mm: f64,
    /// Rocker extension CD, collinear with BC beyond C [mm]. [SEED length, ASSUMED straight] 12.
    pub l4_mm: f64,
    /// Wing arm EF, used for its inertia only [mm]. [SEED] 17.
    pub l5_mm: f64,
    /// Lateral offset of the rocker pivots C from the crank centre O [mm].
    /// [DERIVED] sqrt(l3² − l1²) = 10.954 gives in-phase reversals at q1 = 90°/270°.
    pub y_c_mm: f64,
    /// Height of C (and E) above O [mm]. [DERIVED] l2 = 30.
    pub h_c_mm: f64,
    /// Lateral position of the fixed wing hinges E on the shell [mm]. [ASSUMED] 37.5.
    pub y_e_mm: f64,
    /// Gearbox reading (mirror or single crank pin).
    pub gearbox: GearboxReading,
}

impl Default for Linkage {
    fn default() -> Self {
        Self {
            l1_mm: 7.0,
            l2_mm: 30.0,
            l3_mm: 13.0,
            l4_mm: 12.0,
            l5_mm: 17.0,
            y_c_mm: (13.0f64 * 13.0 - 7.0 * 7.0).sqrt(),
            h_c_mm: 30.0,
            y_e_mm: 37.5,
            gearbox: GearboxReading::Mirror,
        }
    }
}

/// Masses and inertias of the moving parts of the mechanism (docs/model.md §3), SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechanismMasses {
    /// Crank mass m1 [kg]. [SEED Table I] 0.05 g.
    pub m1: f64,
    /// Coupler mass m2 (each half) [kg]. [SEED] 0.16 g.
    pub m2: f64,
    /// Rocker BC mass m3 [kg]. [SEED] 0.07 g.
    pub m3: f64,
    /// Rocker extension CD mass m4 [kg]. [SEED] 0.07 g.
    pub m4: f64,
    /// Wing arm EF mass m5 [kg]. [SEED] 0.08 g.
    pub m5: f64,
    /// Slider block at D [kg]. [ASSUMED] 0.02 g.
    pub slider: f64,
    /// One wing [kg]. [ASSUMED] 0.5 g.
    pub wing: f64,
    /// One wing's moment of inertia about its hinge [kg m²]. [ASSUMED] 1.0e-5.
    pub wing_inertia: f64,
    /// Wing centre of gravity distance from the hinge [m]. [ASSUMED] 0.11.
    pub wing_cg_r: f64,
    /// Motor rotor inertia [kg m²] (reflected by N²). [ASSUMED] 1e-8.
    pub rotor_inertia: f64,
    /// Intermediate gears, reflected to the crank [kg m²]. [ASSUMED] 2e-7.
    pub gear_inertia: f64,
}

impl Default for MechanismMasses {
    fn default() -> Self {
        Self {
            m1: 0.05e-3,
            m2: 0.16e-3,
            m3: 0.07e-3,
            m4: 0.07e-3,
            m5: 0.08e-3,
            slider: 0.02e-3,
            wing: 0.5e-3,
            wing_inertia: 1.0e-5,
            wing_cg_r: 0.11,
            rotor_inertia: 1.0e-8,
            gear_inertia: 2.0e-7,
        }
    }
}

/// Wing planform, section and twist (docs/model.md §4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Wing {
    /// Semi-span R, hinge to tip [m]. [ASSUMED] 0.25.
    pub semi_span: f64,
    /// Root chord [m] (straight LE spar, tapered TE). [ASSUMED] 0.050.
    pub chord_root: f64,
    /// Tip chord [m]. [ASSUMED] 0.030.
    pub chord_tip: f64,
    /// Mean chord pitch relative to the flapping axis θ_w [rad]. [DERIVED] −0.763°, trimmed so
    /// that the constant-speed cycle-mean lift equals the weight at c = 0, U = 5 m/s, 4 Hz.
    pub theta_w: f64,
    /// Wing-root dihedral Γ: the spar is set up by Γ at the hinge E [rad].
    /// 0 in the paper preset; +15° for free flight (docs/model.md §10.1).
    pub root_dihedral: f64,
    /// Zero-lift-line angle α0 of the 2 %-camber section [rad]. [ASSUMED] 2°.
    pub alpha0: f64,
    /// Section moment coefficient about the aerodynamic centre. [ASSUMED] −0.02.
    pub c_mac: f64,
    /// Dynamic twist law.
    pub twist: TwistLaw,
    /// Twist coefficient β0 [rad/m]. [ASSUMED] 1.5 (the seed's "0.01 degree/m" is a misprint,
    /// docs/model.md §4.1).
    pub beta0: f64,
    /// Normalising flap-rate gain G0 = max |dq4/dq1| at c = 0 for the rate twist law. [DERIVED]
    /// 0.4696 for the default linkage.
    pub twist_g0: f64,
    /// Number of Gauss–Legendre strips per wing (1..=8). Default 3 from the convergence test
    /// (`tests/convergence.rs`): with 3 strips lift, thrust and the yaw moment are within
    /// 0.05 % of 8 strips; 2 strips miss the yaw moment by 2.8 %.
    pub strips: usize,
}

impl Default for Wing {
    fn default() -> Self {
        Self {
            semi_span: 0.25,
            chord_root: 0.050,
            chord_tip: 0.030,
            theta_w: -0.763f64.to_radians(),
            root_dihedral: 0.0,
            alpha0: 2.0f64.to_radians(),
            c_mac: -0.02,
            twist: TwistLaw::Rate,
            beta0: 1.5,
            twist_g0: 0.4696,
            strips: 3,
        }
    }
}

impl Wing {
    /// Chord at distance `r` [m] from the hinge.
    pub fn chord(&self, r: f64) -> f64 {
        self.chord_root + (self.chord_tip - self.chord_root) * r / self.semi_span
    }
    /// Area of one wing [m²].
    pub fn area(&self) -> f64 {
        0.5 * (self.chord_root + self.chord_tip) * self.semi_span
    }
    /// Aspect ratio b²/S of the pair, with b = 2R (body gap ignored, seed eq. 22).
    pub fn aspect_ratio(&self) -> f64 {
        let b = 2.0 * self.semi_span;
        b * b / (2.0 * self.area())
    }
}

/// Air and DeLaurier model constants (docs/model.md §4, seed Table III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Aero {
    /// Air density [kg/m³]. [SEED] 1.225.
    pub rho: f64,
    /// Kinematic viscosity [m²/s]. [SEED] 15.68e-6.
    pub nu: f64,
    /// Leading-edge suction efficiency η_s. 0.98 (docs/model.md §4).
    pub eta_s: f64,
    /// Cross-flow drag coefficient of the separated branch. 1.98.
    pub cd_cf: f64,
    /// Upper stall limit [rad]. 13°.
    pub stall_max: f64,
    /// Lower stall limit [rad]. [ASSUMED] −10°.
    pub stall_min: f64,
    /// Width δ of the smooth stall switch [rad]: the attached-flow weight is 1 inside the stall
    /// limits and falls to 0 with a C¹ smoothstep over δ beyond them; 0 gives the hard switch
    /// of the reference codes. Default 1° (docs/model.md §4 asks for a smooth switch for RL; a
    /// logistic centred on the limit, as there, already removes attached lift 2° inside the
    /// limit and costs 0.3 mN of thrust at c = ±5, so the blend starts at the limit).
    pub stall_width: f64,
    /// Circulatory dynamic-pressure form.
    pub circulation: CirculationForm,
    /// Skin-friction law. Default laminar (Blasius): docs/model.md §4 recommends it below
    /// Re = 5e5 (here Re ≈ 1.3e4); it changes the cycle-mean thrust by < 0.1 mN against the
    /// turbulent law of the reference tables and costs one square root instead of three
    /// transcendental functions per strip.
    pub skin_friction: SkinFriction,
    /// Below this local speed the separated branch is used alone [m/s]. [ASSUMED] 0.5.
    pub blend_u_lo: f64,
    /// Above this local speed DeLaurier's attached/stall model is used alone [m/s]. 1.5.
    pub blend_u_hi: f64,
    /// Include the chordwise couples about the leading-edge spar in the wing moment: the
    /// normal forces acting behind the LE (dN_c at c/4, dN_a and the cross-flow force at c/2)
    /// and the section couples dM_ac, dM_a (docs/model.md §4.5). They give the pitch
    /// moment and, about a tilted spar, a small yaw/roll part that the reference scripts'
    /// scalar formulas leave out (false reproduces those formulas exactly).
    pub pitching_couples: bool,
}

impl Default for Aero {
    fn default() -> Self {
        Self {
            rho: 1.225,
            nu: 15.68e-6,
            eta_s: 0.98,
            cd_cf: 1.98,
            stall_max: 13.0f64.to_radians(),
            stall_min: -10.0f64.to_radians(),
            stall_width: 1.0f64.to_radians(),
            circulation: CirculationForm::Uv,
            skin_friction: SkinFriction::Laminar,
            blend_u_lo: 0.5,
            blend_u_hi: 1.5,
            pitching_couples: true,
        }
    }
}

/// How the ESC (motor driver) passes current (`docs/model.md` "Drivetrain, ESC and battery").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Esc {
    /// Brushed low-side MOSFET with a freewheel diode (Crazyflie 2.x class), or a brushless ESC
    /// with braking off: the winding current is ≥ 0 and the motor coasts at duty 0. Default.
    Unidirectional,
    /// Complementary PWM ("damped light", active freewheeling: BLHeli_S/32, AM32): the current
    /// reverses when the back-EMF exceeds u·V_bat, limited to `motor.max_regen_current`.
    ActiveFreewheel,
    /// The v0 drive: an ideal bidirectional voltage source u·V_bat with no current limit (kept
    /// for comparison; not a physical ESC).
    Ideal,
}

/// Where the gear loss goes when the crank back-drives the motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GearLoss {
    /// Loss ≥ 0 in both power-flow directions: τ_crank = N τ_m η^tanh(P/P_th) with P the motor
    /// shaft power (η forward, 1/η back-driven, smooth through P = 0). Default.
    Directional,
    /// The v0 convention τ_crank = η N τ_m for either sign of power (creates power when
    /// back-driven; kept for comparison).
    Symmetric,
}

/// Open-circuit voltage of the battery.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatteryOcv {
    /// 1-cell LiPo resting voltage against state of charge (Ampow chart, `docs/model.md`). Default.
    Lipo1s,
    /// A constant `motor.battery_voltage` at any state of charge (the v0 battery).
    Constant,
}

/// DC motor, gear, ESC and battery (docs/model.md §5; `docs/model.md` "Drivetrain, ESC and
/// battery").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Motor {
    /// Speed constant [rpm/V]. [ASSUMED] 7000.
    pub kv_rpm_per_v: f64,
    /// Winding resistance [Ω]. 2.0.
    pub resistance: f64,
    /// No-load current i0 [A] (bearing, iron and ESC friction). 0.08.
    pub no_load_current: f64,
    /// Crank : motor speed reduction N. 50.
    pub gear_ratio: f64,
    /// Gear efficiency η_g (forward; 1/η_g back-driven with [`GearLoss::Directional`]). 0.80.
    pub gear_efficiency: f64,
    /// Gear loss model. `directional`.
    pub gear_loss: GearLoss,
    /// Shaft power P_th [W] over which the gear efficiency turns from η to 1/η (tanh width;
    /// the Simscape Driveline power-threshold blend). 0.02.
    pub gear_loss_smoothing_w: f64,
    /// ESC current model. `unidirectional`.
    pub esc: Esc,
    /// Largest reverse winding current of [`Esc::ActiveFreewheel`] [A]. 0.2.
    pub max_regen_current: f64,
    /// Current [A] over which the ESC's current limits are smoothed (ε of
    /// ½(i + √(i² + ε²)); keeps the right-hand side smooth for RK4). 0.005.
    pub current_smoothing: f64,
    /// ESC duty slew limit [1/s] applied at the control rate (the ArduPilot `THR_SLEWRATE`
    /// default, 100 %/s); 0 = unlimited (the v0 instant throttle). 1.0.
    pub duty_slew_per_s: f64,
    /// Battery open-circuit voltage model. `lipo1s`.
    pub battery_ocv: BatteryOcv,
    /// Battery open-circuit voltage [V] of [`BatteryOcv::Constant`]. 3.7.
    pub battery_voltage: f64,
    /// Battery internal resistance R_b [Ω] (GMB371042 105 mAh cell: ≤ 0.38 Ω at 1 kHz). 0.38.
    pub battery_resistance: f64,
    /// Battery capacity [mAh] (GMB371042, 1S 105 mAh). 105.
    pub battery_capacity_mah: f64,
    /// State of charge at reset, in [0, 1] (0.5: mid-pack, 3.84 V open circuit). 0.5.
    pub battery_soc0: f64,
}

impl Default for Motor {
    fn default() -> Self {
        Self {
            kv_rpm_per_v: 7000.0,
            resistance: 2.0,
            no_load_current: 0.08,
            gear_ratio: 50.0,
            gear_efficiency: 0.80,
            gear_loss: GearLoss::Directional,
            gear_loss_smoothing_w: 0.02,
            esc: Esc::Unidirectional,
            max_regen_current: 0.2,
            current_smoothing: 0.005,
            duty_slew_per_s: 1.0,
            battery_ocv: BatteryOcv::Lipo1s,
            battery_voltage: 3.7,
            battery_resistance: 0.38,
            battery_capacity_mah: 105.0,
            battery_soc0: 0.5,
        }
    }
}

impl Motor {
    /// The v0 drive, for comparison: ideal bidirectional ESC with an instant duty, symmetric
    /// gear efficiency and an ideal 3.7 V battery. As a configuration: `{"esc": "ideal",
    /// "gear_loss": "symmetric", "duty_slew_per_s": 0, "battery_ocv": "constant",
    /// "battery_resistance": 0}`.
    pub fn v0() -> Self {
        Self {
            esc: Esc::Ideal,
            gear_loss: GearLoss::Symmetric,
            duty_slew_per_s: 0.0,
            battery_ocv: BatteryOcv::Constant,
            battery_resistance: 0.0,
            ..Self::default()
        }
    }

    /// Torque constant k_t = back-EMF constant k_e [N m/A] = [V s/rad].
    pub fn kt(&self) -> f64 {
        60.0 / (2.0 * std::f64::consts::PI * self.kv_rpm_per_v)
    }
}

/// Gearbox linear actuator for the offset c (docs/model.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Actuator {
    /// Travel: c ∈ [−travel, +travel] [mm]. [SEED] 5.
    pub travel_mm: f64,
    /// First-order time constant τ_c [s]. [ASSUMED] 0.05.
    pub time_constant: f64,
    /// Rate limit [mm/s]. [ASSUMED] 20.
    pub max_rate_mm_s: f64,
}

impl Default for Actuator {
    fn default() -> Self {
        Self { travel_mm: 5.0, time_constant: 0.05, max_rate_mm_s: 20.0 }
    }
}

/// Rigid airframe: inertia, hinge location, gearbox mass, body drag (docs/model.md §6, §7;
/// docs/model.md §10 and docs/flight_modes.md). Positions are body FLU [m] relative to the centre of
/// gravity with the gearbox centred (c = 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Body {
    /// Principal moments (I_xx, I_yy, I_zz) about the CG [kg m²]. [ASSUMED] (3.5, 3.5, 6.5)e-5.
    pub inertia: [f64; 3],
    /// Product of inertia I_xz [kg m²]. [ASSUMED] 0.
    pub inertia_xz: f64,
    /// Hinge line (the wings' LE spar root) ahead of the CG [m]. 0.012.
    pub hinge_x: f64,
    /// Hinge line above the CG [m]. 0.020 (mechanism above the battery).
    pub hinge_z: f64,
    /// Moving gearbox mass [kg]: the CG shifts by −(m_gb/m)·c along y. 5 g.
    pub gearbox_mass: f64,
    /// Body drag areas C_D·A along body x, y, z [m²]. (3e-4, 6e-4, 6e-4).
    pub drag_area: [f64; 3],
    /// Point where the body drag acts [m]. (0, 0, 0.005).
    pub drag_point: [f64; 3],
    /// Apply the wings' inertial reaction (0.5 g wings flapping) and the rotor/gear reaction
    /// torque to the body.
    pub inertial_reaction: bool,
    /// Carry the wings' apparent mass against the body's own acceleration in the body's mass
    /// matrix (docs/model.md §6.2).
    pub apparent_mass: bool,
}

impl Default for Body {
    fn default() -> Self {
        Self {
            inertia: [3.5e-5, 3.5e-5, 6.5e-5],
            inertia_xz: 0.0,
            hinge_x: 0.012,
            hinge_z: 0.020,
            gearbox_mass: 0.005,
            drag_area: [3e-4, 6e-4, 6e-4],
            drag_point: [0.0, 0.0, 0.005],
            inertial_reaction: true,
            apparent_mass: true,
        }
    }
}

/// One tail surface (docs/model.md §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TailSurface {
    /// Planform area [m²].
    pub area: f64,
    /// Effective aspect ratio (Helmbold lift slope 2πA/(2 + sqrt(A² + 4))).
    pub aspect_ratio: f64,
    /// Oswald efficiency of the induced drag.
    pub oswald: f64,
    /// Aerodynamic centre relative to the CG [m], body FLU.
    pub position: [f64; 3],
    /// Fixed incidence relative to body x [rad] (horizontal surface; the fin has none).
    pub incidence: f64,
}

impl Default for TailSurface {
    /// The free-flight horizontal stabiliser.
    fn default() -> Self {
        Tail::default().horizontal
    }
}

/// Penaud tail: a horizontal stabiliser and a fin on a boom at CG height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Tail {
    /// Horizontal stabiliser: 0.090 × 0.030 m, AR 3, 0.18 m behind the CG, i_t = −8°
    /// (free-flight trim at 5 m/s, docs/model.md §10.1).
    pub horizontal: TailSurface,
    /// Fin above the boom: 1.2e-3 m² (e.g. 42 × 28 mm), AR_eff 1.5, centroid 27.5 mm up.
    pub vertical: TailSurface,
    /// Profile drag coefficient C_D0. 0.02.
    pub cd0: f64,
    /// Stall angle [rad]; beyond it the lift turns into cross-flow drag. 20°.
    pub stall_angle: f64,
    /// Width of the (logistic) stall blend [rad]. 2°.
    pub stall_width: f64,
    /// Dynamic-pressure ratio η_t at the tail. 0.9.
    pub efficiency: f64,
    /// Time constant of the wing downwash at the tail, ε = 2 C̄_L/(π AR) lagged [s]. 0.1.
    pub downwash_lag: f64,
}

impl Default for Tail {
    fn default() -> Self {
        Self {
            horizontal: TailSurface {
                area: 2.7e-3,
                aspect_ratio: 3.0,
                oswald: 0.85,
                position: [-0.18, 0.0, 0.0],
                incidence: -8.0f64.to_radians(),
            },
            vertical: TailSurface {
                area: 1.2e-3,
                aspect_ratio: 1.5,
                oswald: 0.8,
                position: [-0.18, 0.0, 0.0275],
                incidence: 0.0,
            },
            cd0: 0.02,
            stall_angle: 20f64.to_radians(),
            stall_width: 2f64.to_radians(),
            efficiency: 0.9,
            downwash_lag: 0.1,
        }
    }
}

/// Numerical settings of the physics integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Numerics {
    /// Fixed RK4 step of the crank (and body) dynamics [s]. Default 10 ms, from the
    /// convergence test `tests/convergence.rs` (cycle means within 0.02 % of dt = 0.125 ms:
    /// the apparent mass is carried as inertia, so the scheme is fourth order).
    pub dt: f64,
}

impl Default for Numerics {
    fn default() -> Self {
        Self { dt: 0.01 }
    }
}

// ---- wing asymmetry (issue 17 point 4) ----

/// Left/right wing asymmetry (docs/model.md §4.7): what a hand-built vehicle's two wings differ
/// by, as differences right minus left split evenly between the wings, so the mean wing is the
/// nominal one. Default: none (the nominal vehicle is the drawing, mirror-symmetric); the v1
/// domain randomisation draws both (`Randomization::v1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WingAsymmetry {
    /// Relative lifting-area difference (A_R − A_L)/A: the right wing's strip loads are scaled
    /// by 1 + δ_A/2, the left's by 1 − δ_A/2 (same planform shape, span and mass). 0.
    pub area: f64,
    /// Root-angle difference Γ_R − Γ_L [rad]: the right spar is set up by Γ + δ_Γ/2, the left
    /// by Γ − δ_Γ/2 (a wing mounted higher on its arm). 0.
    pub root_angle: f64,
}

impl Default for WingAsymmetry {
    fn default() -> Self {
        Self { area: 0.0, root_angle: 0.0 }
    }
}

impl WingAsymmetry {
    /// Right and left load scales `1 ± δ_A/2`.
    pub fn area_scales(&self) -> [f64; 2] {
        [1.0 + 0.5 * self.area, 1.0 - 0.5 * self.area]
    }

    /// Right and left root-angle offsets `±δ_Γ/2` [rad].
    pub fn root_offsets(&self) -> [f64; 2] {
        [0.5 * self.root_angle, -0.5 * self.root_angle]
    }

    fn validate(&self) -> Result<(), ConfigError> {
        use crate::error::check;
        check("asymmetry.area", self.area, -0.5, 0.5)?;
        check("asymmetry.root_angle", self.root_angle, -0.2, 0.2)?;
        Ok(())
    }
}

// ---- end of wing asymmetry ----

/// All parameters of the vehicle model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Gravitational acceleration [m/s²]. 9.81.
    pub gravity: f64,
    /// Total vehicle mass [kg]. [SEED] 15 g.
    pub mass: f64,
    /// AIFM linkage geometry.
    pub linkage: Linkage,
    /// Mechanism masses and inertias.
    pub masses: MechanismMasses,
    /// Wing planform, section and twist.
    pub wing: Wing,
    /// Aerodynamic model constants.
    pub aero: Aero,
    /// Motor, gear, battery.
    pub motor: Motor,
    /// Gearbox actuator.
    pub actuator: Actuator,
    /// Airframe.
    pub body: Body,
    /// Penaud tail.
    pub tail: Tail,
    /// Integration settings.
    pub numerics: Numerics,
    /// Left/right wing asymmetry of a hand-built vehicle.
    pub asymmetry: WingAsymmetry,
}

impl Default for Params {
    fn default() -> Self {
        Self::free_flight()
    }
}

impl Params {
    /// The configuration of docs/model.md §2–§3, §11 (tethered study, reference values of §4.1).
    pub fn paper() -> Self {
        Self {
            gravity: 9.81,
            mass: 0.015,
            linkage: Linkage::default(),
            masses: MechanismMasses::default(),
            wing: Wing::default(),
            aero: Aero::default(),
            motor: Motor::default(),
            actuator: Actuator::default(),
            body: Body::default(),
            tail: Tail {
                vertical: TailSurface { area: 2.0e-3, ..Tail::default().vertical },
                horizontal: TailSurface {
                    incidence: -4.2f64.to_radians(),
                    ..Tail::default().horizontal
                },
                ..Tail::default()
            },
            numerics: Numerics::default(),
            asymmetry: WingAsymmetry::default(),
        }
    }

    /// The free-flight design of docs/model.md §10.1: 15° root dihedral, fin 1.2e-3 m², tail
    /// incidence −8° (the paper preset keeps the §3.5 fin of 2.0e-3 m² and the −4.2° its
    /// as-specified trim needs, docs/model.md §10 and docs/flight_modes.md).
    pub fn free_flight() -> Self {
        let mut p = Self::paper();
        p.wing.root_dihedral = 15.0f64.to_radians();
        p.tail = Tail::default();
        // the coupled body adds fast modes (roll subsidence −179 1/s at 1 ms; −283 without the
        // wings' apparent mass in its mass matrix, docs/model.md §6.2) and flap-rate bobbing:
        // 20/3 ms (3 RK4 steps per 20 ms control step, λ dt = −1.19 inside RK4's −2.785, a
        // discrete −171 1/s roll mode) matches 1 ms to 0.005° of heading 5 s into a turn; 10 ms
        // is inside the stability interval at the trim too (λ dt = −1.79, a discrete −125.8 1/s
        // roll mode, 0.005° of roll off), but not in the Recovery task's upsets: its baseline
        // crashes on 18 of 100 held-out seeds at 10 ms, on none at 20/3 or 5 ms (`tests/tasks.rs`,
        // docs/flight_modes.md)
        p.numerics.dt = 1.0 / 150.0;
        p
    }

    /// A preset by name: `"paper"` or `"free_flight"`.
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        match name {
            "paper" => Ok(Self::paper()),
            "free_flight" | "default" => Ok(Self::free_flight()),
            _ => Err(ConfigError::UnknownPreset(name.to_string())),
        }
    }

    /// Apply a (partial) JSON value over `self`: objects merge key by key, anything else
    /// replaces. Unknown keys are rejected by name; the result is validated.
    pub fn overlay(&self, over: serde_json::Value) -> Result<Self, ConfigError> {
        let p: Self = overlay_value(self, over)?;
        p.validate()?;
        Ok(p)
    }

    /// Apply a (partial) TOML document over `self` and validate.
    pub fn overlay_toml_str(&self, text: &str) -> Result<Self, ConfigError> {
        let t: toml::Value = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        self.overlay(serde_json::to_value(t).map_err(|e| ConfigError::Parse(e.to_string()))?)
    }

    /// Apply a (partial) JSON document over `self` and validate.
    pub fn overlay_json_str(&self, text: &str) -> Result<Self, ConfigError> {
        self.overlay(serde_json::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?)
    }

    /// Apply a `.toml` or `.json` parameter file over `self` and validate.
    pub fn overlay_file(&self, path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io(format!("{}: {e}", path.display())))?;
        let r = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => self.overlay_json_str(&text),
            Some("toml") => self.overlay_toml_str(&text),
            _ => {
                return Err(ConfigError::Io(format!(
                    "{}: parameter files must end in .toml or .json",
                    path.display()
                )))
            }
        };
        r.map_err(|e| match e {
            ConfigError::Parse(m) => ConfigError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// Parse a (partial) TOML document over the free-flight defaults and validate it.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        Self::free_flight().overlay_toml_str(text)
    }

    /// Parse a (partial) JSON document over the free-flight defaults and validate it.
    pub fn from_json_str(text: &str) -> Result<Self, ConfigError> {
        Self::free_flight().overlay_json_str(text)
    }

    /// Load a `.toml` or `.json` parameter file over the free-flight defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::free_flight().overlay_file(path)
    }

    /// Reject physically meaningless values. The error names the field and its valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::error::check;
        check("gravity", self.gravity, 0.0, 100.0)?;
        check("mass", self.mass, 1e-4, 10.0)?;
        let l = &self.linkage;
        check("linkage.l1_mm", l.l1_mm, 0.1, 100.0)?;
        check("linkage.l2_mm", l.l2_mm, 0.1, 500.0)?;
        check("linkage.l3_mm", l.l3_mm, 0.1, 500.0)?;
        check("linkage.l4_mm", l.l4_mm, 0.1, 500.0)?;
        check("linkage.l5_mm", l.l5_mm, 0.0, 500.0)?;
        check("linkage.y_c_mm", l.y_c_mm, 0.0, 500.0)?;
        check("linkage.h_c_mm", l.h_c_mm, 0.1, 500.0)?;
        check("linkage.y_e_mm", l.y_e_mm, 0.1, 1000.0)?;
        let travel = self.actuator.travel_mm;
        if l.y_e_mm <= l.y_c_mm + travel + l.l4_mm + 1e-3 {
            return Err(ConfigError::Invalid {
                field: "linkage.y_e_mm".into(),
                message: format!(
                    "{} mm places the hinge E inside the rocker's reach (needs > y_c + travel + l4 = {} mm)",
                    l.y_e_mm,
                    l.y_c_mm + travel + l.l4_mm
                ),
            });
        }
        // The four-bar must assemble for every crank angle and gearbox offset (Grashof
        // crank-rocker with the crank as shortest link).
        let d_max = (l.y_c_mm * l.y_c_mm + l.h_c_mm * l.h_c_mm).sqrt() + l.l1_mm;
        let d_min = ((l.y_c_mm * l.y_c_mm + l.h_c_mm * l.h_c_mm).sqrt() - l.l1_mm).abs();
        if d_max > l.l2_mm + l.l3_mm || d_min < (l.l2_mm - l.l3_mm).abs() {
            return Err(ConfigError::Invalid {
                field: "linkage".into(),
                message: format!(
                    "the four-bar does not assemble for a full crank turn (crank-to-pivot distance {d_min:.3}..{d_max:.3} mm must lie within |l2 - l3|..l2 + l3 = {:.3}..{:.3} mm)",
                    (l.l2_mm - l.l3_mm).abs(),
                    l.l2_mm + l.l3_mm
                ),
            });
        }
        let m = &self.masses;
        for (name, v) in [
            ("masses.m1", m.m1),
            ("masses.m2", m.m2),
            ("masses.m3", m.m3),
            ("masses.m4", m.m4),
            ("masses.m5", m.m5),
            ("masses.slider", m.slider),
            ("masses.wing", m.wing),
        ] {
            check(name, v, 0.0, 1.0)?;
        }
        check("masses.wing_inertia", m.wing_inertia, 0.0, 1.0)?;
        check("masses.wing_cg_r", m.wing_cg_r, 0.0, self.wing.semi_span.max(0.0))?;
        check("masses.rotor_inertia", m.rotor_inertia, 0.0, 1.0)?;
        check("masses.gear_inertia", m.gear_inertia, 0.0, 1.0)?;
        let w = &self.wing;
        check("wing.semi_span", w.semi_span, 0.01, 5.0)?;
        check("wing.chord_root", w.chord_root, 1e-3, 1.0)?;
        check("wing.chord_tip", w.chord_tip, 1e-3, 1.0)?;
        check("wing.theta_w", w.theta_w, -0.5, 0.5)?;
        check("wing.root_dihedral", w.root_dihedral, -0.7, 0.7)?;
        check("wing.alpha0", w.alpha0, -0.3, 0.3)?;
        check("wing.c_mac", w.c_mac, -1.0, 1.0)?;
        check("wing.beta0", w.beta0, -20.0, 20.0)?;
        check("wing.twist_g0", w.twist_g0, 1e-3, 10.0)?;
        if !(1..=8).contains(&w.strips) {
            return Err(ConfigError::OutOfRange {
                field: "wing.strips".into(),
                value: w.strips as f64,
                lo: 1.0,
                hi: 8.0,
            });
        }
        let a = &self.aero;
        check("aero.rho", a.rho, 0.0, 10.0)?; // 0: vacuum (energy tests)
        check("aero.nu", a.nu, 1e-7, 1e-3)?;
        check("aero.eta_s", a.eta_s, 0.0, 1.0)?;
        check("aero.cd_cf", a.cd_cf, 0.0, 5.0)?;
        check("aero.stall_max", a.stall_max, 0.0, 1.5)?;
        check("aero.stall_min", a.stall_min, -1.5, 0.0)?;
        check("aero.stall_width", a.stall_width, 0.0, 0.3)?;
        check("aero.blend_u_lo", a.blend_u_lo, 0.01, 10.0)?;
        check("aero.blend_u_hi", a.blend_u_hi, a.blend_u_lo + 1e-3, 20.0)?;
        let mo = &self.motor;
        check("motor.kv_rpm_per_v", mo.kv_rpm_per_v, 1.0, 1e6)?;
        check("motor.resistance", mo.resistance, 1e-3, 1e3)?;
        check("motor.no_load_current", mo.no_load_current, 0.0, 10.0)?;
        check("motor.battery_voltage", mo.battery_voltage, 0.1, 100.0)?;
        check("motor.battery_resistance", mo.battery_resistance, 0.0, 100.0)?;
        check("motor.battery_capacity_mah", mo.battery_capacity_mah, 1.0, 1e5)?;
        check("motor.battery_soc0", mo.battery_soc0, 0.0, 1.0)?;
        check("motor.gear_ratio", mo.gear_ratio, 1.0, 1e4)?;
        check("motor.gear_efficiency", mo.gear_efficiency, 0.5, 1.0)?;
        check("motor.gear_loss_smoothing_w", mo.gear_loss_smoothing_w, 1e-6, 10.0)?;
        check("motor.max_regen_current", mo.max_regen_current, 0.0, 100.0)?;
        check("motor.current_smoothing", mo.current_smoothing, 1e-6, 1.0)?;
        check("motor.duty_slew_per_s", mo.duty_slew_per_s, 0.0, 1e6)?;
        let ac = &self.actuator;
        check("actuator.travel_mm", ac.travel_mm, 0.0, 6.0)?;
        check("actuator.time_constant", ac.time_constant, 1e-4, 10.0)?;
        check("actuator.max_rate_mm_s", ac.max_rate_mm_s, 1e-3, 1e4)?;
        let b = &self.body;
        for (i, v) in b.inertia.iter().enumerate() {
            check(format_args!("body.inertia[{i}]"), *v, 1e-9, 1.0)?;
        }
        let [ixx, iyy, izz] = b.inertia;
        if ixx + iyy < izz || iyy + izz < ixx || izz + ixx < iyy {
            return Err(ConfigError::Invalid {
                field: "body.inertia".into(),
                message: format!(
                    "{:?} violates the triangle inequality of principal moments",
                    b.inertia
                ),
            });
        }
        check("body.inertia_xz", b.inertia_xz, -0.5 * ixx.min(izz), 0.5 * ixx.min(izz))?;
        check("body.hinge_x", b.hinge_x, -0.2, 0.2)?;
        check("body.hinge_z", b.hinge_z, -0.2, 0.2)?;
        check("body.gearbox_mass", b.gearbox_mass, 0.0, self.mass)?;
        for i in 0..3 {
            check(format_args!("body.drag_area[{i}]"), b.drag_area[i], 0.0, 1.0)?;
            check(format_args!("body.drag_point[{i}]"), b.drag_point[i], -1.0, 1.0)?;
        }
        let t = &self.tail;
        for (name, s) in [("tail.horizontal", &t.horizontal), ("tail.vertical", &t.vertical)] {
            check(format_args!("{name}.area"), s.area, 0.0, 1.0)?;
            check(format_args!("{name}.aspect_ratio"), s.aspect_ratio, 0.1, 20.0)?;
            check(format_args!("{name}.oswald"), s.oswald, 0.1, 1.0)?;
            check(format_args!("{name}.incidence"), s.incidence, -0.5, 0.5)?;
            for i in 0..3 {
                check(format_args!("{name}.position[{i}]"), s.position[i], -2.0, 2.0)?;
            }
        }
        check("tail.cd0", t.cd0, 0.0, 1.0)?;
        check("tail.stall_angle", t.stall_angle, 0.05, 1.5)?;
        check("tail.stall_width", t.stall_width, 1e-4, 0.5)?;
        check("tail.efficiency", t.efficiency, 0.0, 1.5)?;
        check("tail.downwash_lag", t.downwash_lag, 1e-3, 10.0)?;
        check("numerics.dt", self.numerics.dt, 1e-6, 0.02)?;
        self.asymmetry.validate()?;
        Ok(())
    }
}

/// Apply a (partial) JSON value over any serde configuration: objects merge key by key,
/// anything else replaces; unknown keys fail deserialisation with their name. Not validated.
pub fn overlay_value<T>(base: &T, over: serde_json::Value) -> Result<T, ConfigError>
where
    T: Serialize + serde::de::DeserializeOwned,
{
    let mut v = serde_json::to_value(base).map_err(|e| ConfigError::Parse(e.to_string()))?;
    merge(&mut v, over);
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        if path.is_empty() || path == "." {
            ConfigError::Parse(inner)
        } else {
            ConfigError::Parse(format!("{path}: {inner}"))
        }
    })
}

fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_derive_the_planform() {
        Params::paper().validate().unwrap();
        Params::free_flight().validate().unwrap();
        let w = Wing::default();
        assert!((w.area() - 0.0100).abs() < 1e-12);
        assert!((w.aspect_ratio() - 12.5).abs() < 1e-12);
        assert!((Linkage::default().y_c_mm - 10.954451).abs() < 1e-6);
        assert!((Motor::default().kt() - 1.3642e-3).abs() < 1e-7);
    }

    #[test]
    fn partial_files_override_and_unknown_keys_are_named() {
        let p = Params::from_toml_str("mass = 0.016\n[wing]\nbeta0 = 1.0\n").unwrap();
        assert_eq!(p.mass, 0.016);
        assert_eq!(p.wing.beta0, 1.0);
        assert_eq!(p.wing.root_dihedral, Params::free_flight().wing.root_dihedral);
        let e = Params::from_toml_str("[wing]\nbeta_0 = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("beta_0"), "{e}");
        let e = Params::from_json_str(r#"{"motor": {"resistance": -1}}"#).unwrap_err();
        assert!(e.to_string().contains("motor.resistance"), "{e}");
    }

    #[test]
    fn validate_rejects_nonsense_naming_the_field() {
        let mut p = Params::paper();
        p.wing.strips = 0;
        assert!(p.validate().unwrap_err().to_string().contains("wing.strips"));
        let mut p = Params::paper();
        p.aero.rho = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("aero.rho"));
        let mut p = Params::paper();
        p.linkage.l2_mm = 10.0;
        assert!(p.validate().unwrap_err().to_string().contains("linkage"));
        assert!(Params::preset("nope").is_err());
    }
}
