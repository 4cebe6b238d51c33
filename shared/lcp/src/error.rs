//! Errors of building problems and reading files.

use thiserror::Error;

/// An LCP that cannot be solved as given.
#[derive(Debug, Error, PartialEq)]
pub enum ProblemError {
    /// A matrix or vector has the wrong number of entries.
    #[error("{what} has {got} entries, expected {expected}")]
    Shape {
        /// "M" or "q".
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Actual count.
        got: usize,
    },
    /// A NaN or infinite entry.
    #[error("{what}[{row}{}] is not finite", col.map(|c| format!("][{c}")).unwrap_or_default())]
    NonFinite {
        /// "M" or "q".
        what: &'static str,
        /// Row.
        row: usize,
        /// Column (for M).
        col: Option<usize>,
    },
    /// The problem is larger than the solver was sized for.
    #[error("n = {n} exceeds the solver's capacity {capacity}")]
    TooLarge {
        /// Problem size.
        n: usize,
        /// Capacity.
        capacity: usize,
    },
}
