//! # aifm-core
//!
//! Deterministic simulation core of a 15 g tailed flapping-wing micro air vehicle driven by the
//! Asymmetric In-phase Flapping Mechanism (AIFM): one motor and crank drive both wings through
//! two four-bar linkages and RRPR wing linkages; shifting the gearbox sideways by `c` changes the
//! left and right flapping amplitudes while the wings stay exactly in phase.
//!
//! The crate knows nothing of Python or IPC. Modules, each named for what it models:
//!
//! * [`params`]: every physical constant, presets, validation, file loading;
//! * [`kinematics`]: closed-form linkage positions and crank-angle derivatives;
//! * [`mechanism`]: reduced crank inertia J(q1), J'(q1), V'(q1);
//! * [`aero`]: DeLaurier modified strip theory, wing wrenches, the Penaud tail and body drag;
//! * [`motor`], [`actuator`]: DC motor with gear and battery; gearbox servo;
//! * [`flapping`]: the coupled drive (crank equation with both wings and the motor);
//! * [`integrator`]: fixed-step RK4;
//! * [`tethered`]: the seed paper's test bed (body fixed in a uniform airflow);
//! * [`body`], [`wind`], [`vehicle`]: 6-DOF rigid body, wind and turbulence, the free-flying
//!   vehicle;
//! * [`trim`], [`floquet`]: periodic trim of level flight; monodromy and flight modes;
//! * [`task`], [`realism`], [`env`], [`batch`]: tasks (observation, reward terms, termination,
//!   metrics), sensor and actuator realism, one environment, N environments on a thread pool;
//! * [`controller`]: PID baselines; [`fastmath`]: portable elementary functions;
//!   [`error`]: typed errors.
//!
//! The architecture and its contracts (determinism, errors, buffers, units) are described in
//! `docs/architecture.md`, the model in `docs/model.md`.
//!
//! Frames and signs (`docs/model.md` §1; the team reference's §0.1): body frame FLU (x
//! forward, y left, z up); `M_x > 0` puts the right wing down, `M_y > 0` the nose down,
//! `M_z > 0` turns the nose left; `c > 0` shifts the gearbox toward the right wing (larger
//! right amplitude).

pub mod actuator;
pub mod aero;
pub mod batch;
pub mod body;
pub mod controller;
pub mod env;
pub mod error;
pub mod fastmath;
pub mod flapping;
pub mod floquet;
pub mod integrator;
pub mod kinematics;
pub mod mechanism;
pub mod motor;
pub mod params;
pub mod realism;
pub mod task;
pub mod tethered;
pub mod trim;
pub mod vehicle;
pub mod wind;

pub use error::ConfigError;
pub use params::Params;
