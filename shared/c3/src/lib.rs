//! Linear complementarity systems and C3+ (consensus complementarity control).
//!
//! - [`lcs`]: time-varying LCS with validation, simulation with Lemke, λ scaling;
//! - [`problem`]: JSON problem files for `knead c3 solve`;
//! - [`c3plus`]: the C3+ ADMM loop with the closed-form projection and warm start;
//! - [`riccati`] (default; a workspace sized once, allocation-free, its dense kernels from
//!   [`dense`]: knead's own [`gemm`] or faer) and [`qp`] (clarabel, also for box bounds): the
//!   QP of each iteration;
//! - [`miqp`]: original C3's exact projection by branch and bound (m ≤ 16);
//! - [`dare`]: Q_N from the discrete algebraic Riccati equation.

pub mod c3plus;
pub mod dare;
pub mod dense;
pub mod gemm;
pub mod lcs;
pub mod miqp;
pub mod problem;
pub mod qp;
pub mod riccati;

pub use c3plus::{C3Plan, C3Plus, C3Settings, C3Stats, C3Status};
pub use dare::{DareError, dare};
pub use dense::Linalg;
pub use lcs::{Lcs, LcsError, LcsStepper, Stage};
pub use problem::{Problem, ProblemFileError, Projection, QpPath, load_problem, parse_problem};
pub use qp::{Bounds, Cost, QpError, QpSolution};
pub use riccati::StageSolve;
