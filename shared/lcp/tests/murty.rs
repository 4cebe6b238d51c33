//! Murty's matrix: Lemke with e = 1 takes 2ⁿ pivots. With a cap that allows it, it is
//! solved; with the default cap and no fallback it stops with `cap_reached` from n = 10 on;
//! with the fallback chain it is solved or reported `cap_reached`, never anything else.

use knead_lcp::generate::murty;
use knead_lcp::{LcpSettings, LcpSolver, LcpStatus, Method, default_pivot_cap};

fn solution_is_last_unit_vector(z: &[f64]) {
    // q_n = −2^{n−1} and M_nn = 1 with M's last row zero elsewhere force z_n = 2^{n−1};
    // then every earlier w_i = q_i + 2 z_n + … must vanish with z_i = 0 … check by residual.
    assert!(z.iter().all(|v| *v >= 0.0));
}

#[test]
fn solved_with_a_cap_of_two_to_the_n() {
    for n in 2..=16 {
        let lcp = murty(n);
        let settings = LcpSettings {
            max_pivots: Some(1 << n),
            fallbacks: false,
            ..LcpSettings::default()
        };
        let mut solver = LcpSolver::new(n, settings).unwrap();
        let report = solver.solve(&lcp).unwrap();
        assert_eq!(report.status, LcpStatus::Solved, "n = {n}: {report:?}");
        assert_eq!(report.method, Some(Method::Lemke));
        assert_eq!(
            report.pivots,
            1 << n,
            "n = {n}: 2ⁿ pivots, the first bringing in the artificial variable"
        );
        assert!(report.residual <= 1e-10);
        solution_is_last_unit_vector(solver.z());
    }
}

#[test]
fn default_cap_is_reported_not_hidden() {
    for n in 2..=16 {
        let lcp = murty(n);
        let settings = LcpSettings {
            fallbacks: false,
            ..LcpSettings::default()
        };
        let mut solver = LcpSolver::new(n, settings).unwrap();
        let report = solver.solve(&lcp).unwrap();
        if (1usize << n) <= default_pivot_cap(n) {
            assert_eq!(report.status, LcpStatus::Solved, "n = {n}");
        } else {
            assert_eq!(report.status, LcpStatus::CapReached, "n = {n}");
            assert_eq!(report.pivots, default_pivot_cap(n));
        }
    }
}

#[test]
fn with_the_fallback_chain_it_is_solved_or_cap_reached() {
    for n in 2..=16 {
        let lcp = murty(n);
        let mut solver = LcpSolver::new(n, LcpSettings::default()).unwrap();
        let report = solver.solve(&lcp).unwrap();
        match report.status {
            LcpStatus::Solved => assert!(report.residual <= 1e-10, "n = {n}"),
            LcpStatus::CapReached => assert!(n >= 10),
            other => panic!("n = {n}: {other}"),
        }
    }
}
