//! The discrete algebraic Riccati equation P = Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA, for the
//! terminal cost Q_N, by fixed-point iteration of the Riccati recursion (monotone from P = Q
//! for stabilisable (A, B)).

use nalgebra::DMatrix;

/// The DARE has no stabilising solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DareError {
    /// The iteration diverged: (A, B) is not stabilisable (e.g. a free-floating body such as
    /// the dough); use Q_N = Q instead.
    #[error(
        "the Riccati iteration diverges: (A, B) is not stabilisable (free-floating bodies such as the dough are not); use QN = Q"
    )]
    NotStabilisable,
    /// R + BᵀPB became singular.
    #[error("R + BᵀPB is singular: R must be positive definite")]
    Singular,
}

/// Solves the DARE to relative tolerance 1e-12 in at most 100 000 iterations.
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, DareError> {
    let mut p = q.clone();
    let scale = q.norm().max(1e-300);
    for _ in 0..100_000 {
        let bt_p = b.transpose() * &p;
        let s = r + &bt_p * b;
        let gain = s
            .clone()
            .cholesky()
            .ok_or(DareError::Singular)?
            .solve(&(&bt_p * a));
        let next = q + a.transpose() * &p * a - a.transpose() * p.transpose() * b * &gain;
        let next = (&next + next.transpose()) * 0.5;
        if !next.iter().all(|v| v.is_finite()) || next.norm() > 1e12 * scale {
            return Err(DareError::NotStabilisable);
        }
        let change = (&next - &p).norm();
        p = next;
        if change <= 1e-12 * p.norm() {
            return Ok(p);
        }
    }
    Err(DareError::NotStabilisable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_dare_matches_the_closed_form() {
        // p = q + a²p − a²p²b²/(r + b²p) with a = 1, b = 1, q = 1, r = 1: p² − p − 1 = 0.
        let one = DMatrix::from_element(1, 1, 1.0);
        let p = dare(&one, &one, &one, &one).unwrap();
        assert!((p[(0, 0)] - (1.0 + 5f64.sqrt()) / 2.0).abs() < 1e-10);
    }

    #[test]
    fn an_uncontrollable_unstable_mode_is_refused() {
        let a = DMatrix::from_row_slice(2, 2, &[1.1, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1);
        assert_eq!(dare(&a, &b, &q, &r), Err(DareError::NotStabilisable));
    }
}
