//! The Riccati QP and the clarabel QP give the same solution on random LCSs.

mod common;

use common::random_qp;
use knead_c3::qp::{Bounds, solve_qp};
use knead_c3::riccati::solve_qp_riccati;
use knead_lcp::generate::Rng;

#[test]
fn same_solution_on_random_problems() {
    let mut rng = Rng::new(9);
    for trial in 0..40 {
        let (lcs, cost, g, target, x0) = random_qp(trial, &mut rng);
        let (n, m, p, big_n) = (lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon());
        let clarabel = solve_qp(&lcs, &cost, &Bounds::default(), &x0, &g, &target).unwrap();
        let (riccati, report) = solve_qp_riccati(&lcs, &cost, &x0, &g, &target).unwrap();
        let (zc, xc) = (clarabel.stages, clarabel.x_terminal);
        let (zr, xr) = (riccati.stages, riccati.x_terminal);
        assert_eq!(report.regularised_stages, 0);
        let scale = 1.0 + zc.iter().map(|z| z.amax()).fold(0.0, f64::max);
        for (a, b) in zc.iter().zip(&zr) {
            let err = (a - b).amax();
            assert!(
                err <= 1e-6 * scale,
                "trial {trial} (n {n} m {m} k {p} N {big_n}): {err:e}"
            );
        }
        assert!(
            (&xc - &xr).amax() <= 1e-6 * scale,
            "trial {trial}: terminal state"
        );
    }
}
