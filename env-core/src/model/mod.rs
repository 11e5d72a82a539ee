//! The vehicle model: every physical constant, the linkage, the drive, the aerodynamics, the
//! rigid body, the wind and the integrator. No RL vocabulary (no observations, rewards or
//! episodes) and nothing from [`crate::analysis`] or [`crate::rl`]: the dependencies run
//! `math` → `model` → `analysis` → `rl`.
//!
//! * [`params`]: every physical constant, presets, validation, file loading;
//! * [`kinematics`]: closed-form linkage positions and crank-angle derivatives;
//! * [`mechanism`]: reduced crank inertia J(q1), J'(q1), V'(q1);
//! * [`aero`]: DeLaurier modified strip theory, wing wrenches, the Penaud tail and body drag;
//! * [`motor`], [`actuator`]: DC motor with gear and battery; gearbox servo;
//! * [`flapping`]: the coupled drive (crank equation with both wings and the motor);
//! * [`integrator`]: fixed-step RK4;
//! * [`body`], [`wind`], [`vehicle`]: 6-DOF rigid body, wind and turbulence, the free-flying
//!   vehicle.

pub mod actuator;
pub mod aero;
pub mod body;
pub mod flapping;
pub mod integrator;
pub mod kinematics;
pub mod mechanism;
pub mod motor;
pub mod params;
pub mod vehicle;
pub mod wind;
