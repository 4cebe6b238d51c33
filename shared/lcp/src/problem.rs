//! The problem: find z with w = M z + q, 0 ≤ z ⊥ w ≥ 0.

use crate::error::ProblemError;

/// A dense LCP. `m` is row-major n × n.
#[derive(Debug, Clone, PartialEq)]
pub struct Lcp {
    /// Size.
    pub n: usize,
    /// M, row-major.
    pub m: Vec<f64>,
    /// q.
    pub q: Vec<f64>,
}

impl Lcp {
    /// Builds and validates an LCP (square, finite).
    pub fn new(n: usize, m: Vec<f64>, q: Vec<f64>) -> Result<Lcp, ProblemError> {
        let lcp = Lcp { n, m, q };
        lcp.validate()?;
        Ok(lcp)
    }

    /// Checks shapes and finiteness.
    pub fn validate(&self) -> Result<(), ProblemError> {
        if self.m.len() != self.n * self.n {
            return Err(ProblemError::Shape {
                what: "M",
                expected: self.n * self.n,
                got: self.m.len(),
            });
        }
        if self.q.len() != self.n {
            return Err(ProblemError::Shape {
                what: "q",
                expected: self.n,
                got: self.q.len(),
            });
        }
        if let Some(i) = self.m.iter().position(|v| !v.is_finite()) {
            return Err(ProblemError::NonFinite {
                what: "M",
                row: i / self.n,
                col: Some(i % self.n),
            });
        }
        if let Some(i) = self.q.iter().position(|v| !v.is_finite()) {
            return Err(ProblemError::NonFinite {
                what: "q",
                row: i,
                col: None,
            });
        }
        Ok(())
    }

    /// M[i][j].
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.m[i * self.n + j]
    }

    /// w = M z + q into `w`.
    pub fn w_of(&self, z: &[f64], w: &mut [f64]) {
        w_of(self.n, &self.m, &self.q, z, w);
    }
}

/// w = M z + q for a row-major M.
pub fn w_of(n: usize, m: &[f64], q: &[f64], z: &[f64], w: &mut [f64]) {
    for i in 0..n {
        let row = &m[i * n..(i + 1) * n];
        w[i] = q[i] + row.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
    }
}

/// The natural-map residual ‖z − max(0, z − w)‖∞ / (1 + ‖q‖∞) (equal to ‖min(z, w)‖∞ scaled):
/// zero exactly at a solution.
pub fn residual(z: &[f64], w: &[f64], q: &[f64]) -> f64 {
    let qn = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let r = z
        .iter()
        .zip(w)
        .fold(0.0f64, |a, (z, w)| a.max((z - (z - w).max(0.0)).abs()));
    r / (1.0 + qn)
}
