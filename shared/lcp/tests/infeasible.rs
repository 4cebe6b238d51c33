//! Problems without a solution are certified infeasible, never reported solved.

use knead_lcp::generate::Rng;
use knead_lcp::{Feasibility, Lcp, LcpSettings, LcpSolver, LcpStatus, feasibility};

#[test]
fn a_one_dimensional_empty_set() {
    let lcp = Lcp::new(1, vec![-1.0], vec![-1.0]).unwrap();
    let mut solver = LcpSolver::new(1, LcpSettings::default()).unwrap();
    let report = solver.solve(&lcp).unwrap();
    assert_eq!(report.status, LcpStatus::Infeasible);
}

#[test]
fn random_infeasible_problems_are_never_solved() {
    // w = −(A) z + q with A ≥ 0 entrywise and q < 0 in some row that A cannot lift: row 0 of
    // M is ≤ 0, q₀ < 0, so w₀ < 0 for every z ≥ 0.
    let mut rng = Rng::new(7);
    for trial in 0..200 {
        let n = 1 + trial % 12;
        let mut m: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
        for v in m.iter_mut().take(n) {
            *v = -v.abs();
        }
        let mut q: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        q[0] = -rng.range(0.1, 1.0);
        let lcp = Lcp::new(n, m, q).unwrap();
        assert!(matches!(
            feasibility(n, &lcp.m, &lcp.q),
            Feasibility::Infeasible { .. }
        ));
        let mut solver = LcpSolver::new(n, LcpSettings::default()).unwrap();
        let report = solver.solve(&lcp).unwrap();
        assert_eq!(
            report.status,
            LcpStatus::Infeasible,
            "trial {trial}: {report:?}"
        );
    }
}

#[test]
fn bad_problems_are_errors_not_panics() {
    assert!(Lcp::new(2, vec![1.0; 3], vec![0.0; 2]).is_err());
    assert!(Lcp::new(1, vec![f64::NAN], vec![0.0]).is_err());
    let lcp = Lcp::new(3, vec![1.0; 9], vec![-1.0; 3]).unwrap();
    let mut small = LcpSolver::new(2, LcpSettings::default()).unwrap();
    assert!(small.solve(&lcp).is_err());
    assert!(
        LcpSolver::new(
            2,
            LcpSettings {
                tolerance: -1.0,
                ..LcpSettings::default()
            }
        )
        .is_err()
    );
}
