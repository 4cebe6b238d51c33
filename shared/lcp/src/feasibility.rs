//! Is {z ≥ 0, M z + q ≥ 0} empty? Decided as an LP with clarabel when Lemke ray-terminates:
//! an empty set certifies that the LCP has no solution; a non-empty one means Lemke could not
//! process a problem that may well have one.
//!
//! The infeasibility answer is checked, not trusted: a Farkas certificate y ≥ 0 with
//! Mᵀy ≤ 0 and qᵀy < 0 proves the set empty (for z ≥ 0, yᵀ(Mz + q) = (Mᵀy)ᵀz + qᵀy < 0).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

/// The LP's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Feasibility {
    /// A point of the set was found (z ≥ 0, Mz + q ≥ 0 to tolerance).
    Feasible,
    /// The set is empty; `certificate` is a checked Farkas vector y.
    Infeasible {
        /// y ≥ 0 with Mᵀy ≤ 0 and qᵀy < 0.
        certificate: Vec<f64>,
    },
    /// The LP solver could not decide.
    Unknown,
}

/// Decides feasibility of {z ≥ 0, M z + q ≥ 0} (M row-major n × n).
pub fn feasibility(n: usize, m: &[f64], q: &[f64]) -> Feasibility {
    // Constraints A z + s = b, s ≥ 0: rows 0..n are −z ≤ 0, rows n..2n are −M z ≤ q.
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        rows.push(i);
        cols.push(i);
        vals.push(-1.0);
        for j in 0..n {
            let v = m[i * n + j];
            if v != 0.0 {
                rows.push(n + i);
                cols.push(j);
                vals.push(-v);
            }
        }
    }
    let a = CscMatrix::new_from_triplets(2 * n, n, rows, cols, vals);
    let p = CscMatrix::<f64>::zeros((n, n));
    let c = vec![0.0; n];
    let mut b = vec![0.0; 2 * n];
    b[n..].copy_from_slice(q);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .expect("valid settings");
    let cones = [NonnegativeConeT(2 * n)];
    let Ok(mut solver) = DefaultSolver::new(&p, &c, &a, &b, &cones, settings) else {
        return Feasibility::Unknown;
    };
    solver.solve();
    let qn = q.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let mn = m.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let z = &solver.solution.x;
            let ok = (0..n).all(|i| {
                let w = q[i] + (0..n).map(|j| m[i * n + j] * z[j]).sum::<f64>();
                z[i] >= -1e-7 * qn && w >= -1e-7 * qn
            });
            if ok {
                Feasibility::Feasible
            } else {
                Feasibility::Unknown
            }
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            let y: Vec<f64> = solver.solution.z[n..].iter().map(|v| v.max(0.0)).collect();
            let ynorm = y.iter().fold(0.0f64, |a, v| a.max(*v));
            if ynorm <= 0.0 {
                return Feasibility::Unknown;
            }
            let qty: f64 = q.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>() / ynorm;
            let mty_ok = (0..n).all(|j| {
                let v: f64 = (0..n).map(|i| m[i * n + j] * y[i]).sum::<f64>() / ynorm;
                v <= 1e-9 * mn
            });
            if mty_ok && qty < -1e-9 * qn {
                Feasibility::Infeasible { certificate: y }
            } else {
                Feasibility::Unknown
            }
        }
        _ => Feasibility::Unknown,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn certifies_an_empty_set() {
        // w = -z - 1 can never be ≥ 0 with z ≥ 0.
        match feasibility(1, &[-1.0], &[-1.0]) {
            Feasibility::Infeasible { certificate } => assert!(certificate[0] > 0.0),
            other => panic!("{other:?}"),
        }
        assert_eq!(feasibility(1, &[1.0], &[-1.0]), Feasibility::Feasible);
    }
}
