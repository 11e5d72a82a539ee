//! Offline analyses built on [`crate::model`]: the seed paper's tethered test bed and study,
//! periodic trim of level flight and its Floquet (monodromy) analysis. Used by the RL layer
//! (the tethered task drives the bed; free-flight episodes start from the trim) and by the
//! `aifm-sim` binary; nothing here knows of tasks or episodes.
//!
//! * [`tethered`]: body fixed in a uniform airflow, cycle means per gearbox offset;
//! * [`trim`]: the periodic orbit of level flight (shooting on one crank cycle);
//! * [`floquet`]: monodromy matrix, Floquet multipliers and flight modes of the trim.

pub mod floquet;
pub mod tethered;
pub mod trim;
