//! The reinforcement-learning layer over [`crate::model`] and [`crate::analysis`]: tasks
//! (observation, reward terms, termination, metrics), sensor and actuator realism, one
//! environment, N environments on a thread pool, and the PID baselines.
//!
//! * [`task`]: the tasks and their static tables (observation, terms, metrics);
//! * [`realism`]: domain randomisation, sensor noise, delays and biases;
//! * [`registry`]: the one table of env ids, versions and time limits;
//! * [`sensors`]: the onboard sensors and attitude estimator of the v1 observation;
//! * [`env`]: one environment (`reset`, `step`);
//! * [`batch`]: N environments stepped in parallel into flat buffers;
//! * [`async_batch`]: the same envs stepped asynchronously (EnvPool's `send`/`recv`);
//! * [`controller`]: PID baselines for every task;
//! * [`policy`]: an exported MLP policy (`aifm export --format flat`) run in plain Rust;
//! * [`state`]: the true state of an env as named entries (the keys of `Env.state()`);
//! * [`obs_fields`]: an observation-layout entry as named values (the keys of `Env.obs_fields()`).

pub mod async_batch;
pub mod batch;
pub mod controller;
pub mod env;
pub mod obs_fields;
pub mod policy;
pub mod realism;
pub mod registry;
pub mod sensors;
pub mod state;
pub mod task;
