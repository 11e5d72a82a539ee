//! Aerodynamics: DeLaurier strip theory of the flapping wings ([`section`], [`wing`]).
//!
//! The Penaud tail and body drag of free flight build on the same conventions (FLU body frame,
//! SI units; docs/model.md §4, §7).

pub mod section;
pub mod tail;
pub mod wing;

pub use section::{SectionLoads, SectionModel, SectionMotion, StripGeometry};
pub use tail::{TailLoads, TailModel, Wrench};
pub use wing::{
    AddedMass, CrankMotion, Side, StripInflow, WingFrame, WingLoads, WingModel, MAX_STRIPS,
};
