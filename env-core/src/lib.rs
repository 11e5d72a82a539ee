//! # aifm-core
//!
//! Deterministic simulation core of a 15 g tailed flapping-wing micro air vehicle driven by the
//! Asymmetric In-phase Flapping Mechanism (AIFM): one motor and crank drive both wings through
//! two four-bar linkages and RRPR wing linkages; shifting the gearbox sideways by `c` changes the
//! left and right flapping amplitudes while the wings stay exactly in phase.
//!
//! The crate knows nothing of Python or IPC. Four layers, each using only those before it:
//!
//! * [`math`]: [`math::portable`] elementary functions (same bits on every machine) and
//!   [`math::rng`] normal draws;
//! * [`model`]: the vehicle: parameters, linkage kinematics, mechanism, motor and actuator,
//!   flapping drive, aerodynamics, rigid body, wind and turbulence, the free-flying vehicle,
//!   the RK4 integrator;
//! * [`analysis`]: offline studies: the tethered test bed and study, trim, Floquet modes;
//! * [`rl`]: tasks, realism, one environment, the batch on a thread pool, PID baselines, and
//!   [`rl::policy`]: dependency-free inference of an exported MLP policy;
//!
//! and [`error`]: typed configuration errors shared by all of them.
//!
//! The architecture and its contracts (determinism, errors, buffers, units) are described in
//! `docs/architecture.md`, the model in `docs/model.md`.
//!
//! Frames and signs (`docs/model.md` §1; the team reference's §0.1): body frame FLU (x
//! forward, y left, z up); `M_x > 0` puts the right wing down, `M_y > 0` the nose down,
//! `M_z > 0` turns the nose left; `c > 0` shifts the gearbox toward the right wing (larger
//! right amplitude).

pub mod analysis;
#[cfg(aifm_clippy_canary)]
pub mod clippy_canary;
pub mod error;
pub mod math;
pub mod model;
pub mod rl;

pub use error::ConfigError;
pub use model::params::Params;

// The flat paths of the modules before they were grouped into layers (`aifm_core::env`,
// `aifm_core::params`, ...): kept so that the integration tests, benches, bindings and
// out-of-tree code keep compiling; new code names the layer (`aifm_core::rl::env`).
#[doc(hidden)]
pub use analysis::{floquet, tethered, trim};
#[doc(hidden)]
pub use math::portable as fastmath;
#[doc(hidden)]
pub use model::{
    actuator, aero, body, flapping, integrator, kinematics, mechanism, motor, params, vehicle, wind,
};
#[doc(hidden)]
pub use rl::{async_batch, batch, controller, env, realism, registry, sensors, task};
