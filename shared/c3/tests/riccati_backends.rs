//! The Riccati recursion gives the same solution on every back end of its dense kernels and
//! both stage solves (the dense recursion, and the low-rank one where `Auto` takes it):
//! faer, and knead's own on each kernel this CPU runs, against the previous path (knead's own
//! on the fastest kernel, dense stages: the path the recursion took before faer), to 1e-12 of the
//! solution's size — on the dough-size QP (time-invariant: the G-scaled products and B̄'s
//! compressed rows; time-varying: every stage formed afresh) and on the 40 small random QPs
//! of `riccati_vs_clarabel` (the unblocked small-product path); and a QP whose every input
//! block is singular, so each back end's failed factorisation is retried with a shift alike.

mod common;

use common::{Qp, dough_size_qp, random_qp};
use knead_c3::Linalg;
use knead_c3::riccati::{RiccatiReport, RiccatiWorkspace, StageSolve};
use knead_c3::{QpError, QpSolution};

fn solve(qp: &Qp, linalg: Linalg) -> Result<(QpSolution, RiccatiReport), QpError> {
    solve_with(qp, linalg, StageSolve::Dense)
}

fn solve_with(
    qp: &Qp,
    linalg: Linalg,
    stage_solve: StageSolve,
) -> Result<(QpSolution, RiccatiReport), QpError> {
    let (lcs, cost, g, target, x0) = qp;
    let mut ws = RiccatiWorkspace::new(lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon())
        .with_linalg(linalg)
        .with_stage_solve(stage_solve);
    let mut out = ws.solution();
    let report = ws.solve(lcs, cost, x0, g, target, &mut out)?;
    Ok((out, report))
}

/// max |a − b| over every stage and the terminal state, and the solution's size max |a|.
fn difference(a: &QpSolution, b: &QpSolution) -> (f64, f64) {
    let mut diff = (&a.x_terminal - &b.x_terminal).amax();
    let mut size = a.x_terminal.amax();
    for (za, zb) in a.stages.iter().zip(&b.stages) {
        diff = diff.max((za - zb).amax());
        size = size.max(za.amax());
    }
    (diff, size)
}

fn assert_backends_agree(name: &str, qp: &Qp) -> f64 {
    let (reference, report) = solve(qp, Linalg::Knead).unwrap();
    let mut worst: f64 = 0.0;
    for (linalg, stage_solve) in Linalg::available()
        .into_iter()
        .flat_map(|l| [(l, StageSolve::Dense), (l, StageSolve::Auto)])
    {
        let (out, r) = solve_with(qp, linalg, stage_solve).unwrap();
        if r.low_rank.is_none() {
            assert_eq!(
                r.regularised_stages,
                report.regularised_stages,
                "{name}: {}",
                linalg.name()
            );
        }
        let (diff, size) = difference(&out, &reference);
        let relative = diff / (1.0 + size);
        assert!(
            relative <= 1e-12,
            "{name}: {} ({stage_solve:?}) differs from the previous path by {diff:.3e} (solution size {size:.3e})",
            linalg.name()
        );
        worst = worst.max(relative);
    }
    worst
}

#[test]
fn every_back_end_solves_the_dough_size_qp_alike() {
    for time_varying in [false, true] {
        let worst = assert_backends_agree(
            &format!("dough size, time-varying {time_varying}"),
            &dough_size_qp(time_varying),
        );
        eprintln!("dough size, time-varying {time_varying}: worst relative difference {worst:.2e}");
    }
}

#[test]
fn every_back_end_solves_the_random_qps_alike() {
    let mut rng = knead_lcp::generate::Rng::new(9);
    let mut worst: f64 = 0.0;
    for trial in 0..40 {
        worst = worst.max(assert_backends_agree(
            &format!("random trial {trial}"),
            &random_qp(trial, &mut rng),
        ));
    }
    eprintln!("random QPs: worst relative difference {worst:.2e}");
}

#[test]
fn faer_is_not_the_default_path() {
    // A check that could not fail would prove nothing: the two back ends must actually
    // differ in their rounding somewhere on the dough-size QP (they share no kernel).
    let qp = dough_size_qp(false);
    let (a, _) = solve(&qp, Linalg::Knead).unwrap();
    let (b, _) = solve(&qp, Linalg::Faer).unwrap();
    assert_ne!(
        a, b,
        "faer gave knead's result bit for bit: is it really called?"
    );
}

#[test]
fn every_back_end_regularises_a_singular_input_block_alike() {
    // No consensus weight on λ or η: the stage's λ block is DᵀPD alone, of rank ≤ 27 < m 72,
    // so every stage's factorisation fails and is retried with a diagonal shift.
    let (lcs, cost, mut g, target, x0) = dough_size_qp(false);
    let (nx, m, nu) = (lcs.nx(), lcs.nlambda(), lcs.nu());
    for gk in &mut g {
        for i in nx..nx + m {
            gk[i] = 0.0;
        }
        for i in nx + m + nu..gk.len() {
            gk[i] = 0.0;
        }
    }
    let qp = (lcs, cost, g, target, x0);
    let (reference, report) = solve(&qp, Linalg::Knead).unwrap();
    assert!(report.regularised_stages > 0, "{report:?}");
    for linalg in Linalg::available() {
        let (out, r) = solve(&qp, linalg).unwrap();
        assert_eq!(r, report, "{}", linalg.name());
        let (diff, size) = difference(&out, &reference);
        eprintln!(
            "regularised, {}: difference {diff:.3e} (solution size {size:.3e})",
            linalg.name()
        );
        // The shift (10⁻¹² of the block's largest diagonal, grown by 10² until it factors)
        // leaves a condition number near 10¹²: rounding differs in the sixth digit, not the
        // twelfth. The check is that faer's failed factorisation is reported and retried as
        // knead's is, to a solution of the same size and shape.
        assert!(
            diff <= 1e-5 * (1.0 + size),
            "{}: differs by {diff:.3e}",
            linalg.name()
        );
    }
}
