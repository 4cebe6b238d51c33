//! Dense linear complementarity problems: find z with w = Mz + q, 0 ≤ z ⊥ w ≥ 0.
//!
//! [`LcpSolver`] runs lexicographic Lemke (revised: the basis inverse in product form, see
//! [`lemke`]) with tolerances relative to ‖M‖, polishes the final
//! basis with an exact LU solve, and falls back through a documented chain (see [`solver`])
//! that only ever returns a solution it has verified. Its status is honest: `solved`,
//! `infeasible` (certified by an LP), `not_processable` or `cap_reached`.
//!
//! [`read_dat`] reads the Siconos `.dat` test format.

pub mod dat;
mod error;
pub mod feasibility;
pub mod generate;
pub mod lemke;
pub(crate) mod lu;
mod problem;
pub mod solver;

pub use dat::{DatError, parse_dat, read_dat, write_dat};
pub use error::ProblemError;
pub use feasibility::{Feasibility, feasibility};
pub use problem::{Lcp, residual, w_of};
pub use solver::{
    LcpReport, LcpSettings, LcpSolver, LcpStatus, Method, SettingsError, default_pivot_cap,
};
