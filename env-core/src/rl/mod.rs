//! The reinforcement-learning layer over [`crate::model`] and [`crate::analysis`]: tasks
//! (observation, reward terms, termination, metrics), sensor and actuator realism, one
//! environment, N environments on a thread pool, and the PID baselines.
//!
//! * [`task`]: the tasks and their static tables (observation, terms, metrics);
//! * [`realism`]: domain randomisation, sensor noise, delays and biases;
//! * [`env`]: one environment (`reset`, `step`);
//! * [`batch`]: N environments stepped in parallel into flat buffers;
//! * [`controller`]: PID baselines for every task;
//! * [`policy`]: an exported MLP policy (`aifm export --format flat`) run in plain Rust;
//! * [`state`]: the true state of an env as named entries (the keys of `Env.state()`).

pub mod batch;
pub mod controller;
pub mod env;
pub mod policy;
pub mod realism;
pub mod state;
pub mod task;
