//! Linear complementarity systems and C3+ (consensus complementarity control).
//!
//! This is the reference implementation: its QPs go to clarabel. The structured Riccati QP,
//! the exact MIQP projection of original C3 and the benchmarks are not built yet.

pub mod c3plus;
pub mod dare;
pub mod lcs;
pub mod problem;
pub mod qp;
pub mod riccati;

pub use c3plus::{C3Plan, C3Plus, C3Settings, C3Stats};
pub use dare::{DareError, dare};
pub use lcs::{Lcs, LcsError, Stage};
pub use problem::{Problem, ProblemFileError, Projection, QpPath, load_problem, parse_problem};
pub use qp::{Bounds, Cost, QpError};
