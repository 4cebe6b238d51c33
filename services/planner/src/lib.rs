//! The sampling-based C3+ planner on the scene's nodal network (DESIGN.md, "planner").
//!
//! Each cycle the planner tries several EE states — where the EE is, where it is moving
//! to, and samples over and around the dough — plans C3+ from each on a fixed pool of
//! threads, compares their predicted gains, and either acts from where it is or moves
//! (clear of the dough) to a better place. The optimiser, not hand-written logic, decides
//! where and when the sphere touches the dough.
//!
//! - [`planner`]: one cycle, estimate and robot state → plan;
//! - [`network_model`]: the network in the estimator's frame, and each estimate's model state;
//! - [`latency`]: the start state predicted at the first knot's time, along the previous plan;
//! - [`plastic_state`]: the documented rule that re-initialises unobservable slips;
//! - [`candidates`]: the candidate EE states of a cycle;
//! - [`prune`]: what one candidate's LCS models (contacts, plastic joints);
//! - [`local`]: one candidate's C3+ plan and its rollout;
//! - [`pool`]: the threads that solve the candidates;
//! - [`modes`]: act, reposition, retreat, done — the hysteresis and the stall detector;
//! - [`task_cost`]: the task as a cost on the network, and its condition on the estimate.
//!
//! The bus loop is the `knead-planner` binary (`src/main.rs`).

pub mod candidates;
pub mod latency;
pub mod local;
pub mod modes;
pub mod network_model;
pub mod planner;
pub mod plastic_state;
pub mod pool;
pub mod prune;
pub mod task_cost;

pub use candidates::{Candidate, CandidateKind};
pub use local::{LocalPlan, LocalSettings, LocalSolver};
pub use modes::{Mode, ModeEvent, ModeMachine};
pub use network_model::NetworkModel;
pub use planner::{Budget, PlanError, PlanInput, PlanResult, Planner, PlannerCounters, write_plan};
pub use plastic_state::PlasticState;
pub use prune::{PruneSettings, Selection, kept_mask, select};
pub use task_cost::TaskCost;
