//! The C3+ planner on the scene's nodal network (DESIGN.md, "planner").
//!
//! - [`planner`]: one plan from an estimate and a robot state (model state, pruning, LCS,
//!   C3+, knots and modes);
//! - [`phase`]: the task's phase logic (approach / act / retreat), which sets the EE goal;
//! - [`plastic_state`]: the documented rule that re-initialises unobservable slips;
//! - [`prune`]: which external contacts the LCS models;
//!
//! The bus loop is the `knead-planner` binary (`src/main.rs`).

pub mod phase;
pub mod planner;
pub mod plastic_state;
pub mod prune;

pub use phase::{PhaseEvent, Phases, Step};
pub use planner::{Budget, PlanError, PlanInput, PlanResult, Planner, PlannerCounters, write_plan};
pub use plastic_state::PlasticState;
pub use prune::{PruneSettings, kept_mask, select_contacts};
