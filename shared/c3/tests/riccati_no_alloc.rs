//! The Riccati path allocates nothing per solve once its workspace is sized, on every back
//! end of its dense kernels (knead's own on each kernel the CPU runs, faer): a counting
//! global allocator watches repeated solves of a dough-size QP (n_x 54, m 72, n_u 3, N 10,
//! the same LCS at every stage, λ acting through the velocity rows only: the low-rank
//! recursion, and the dense one) and of a time-varying one.

mod common;

use common::dough_size_qp;
use knead_c3::Linalg;
use knead_c3::riccati::{RiccatiWorkspace, StageSolve};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

#[test]
fn riccati_solves_allocate_nothing_once_sized() {
    let cases = [
        (false, StageSolve::Auto),
        (false, StageSolve::Dense),
        (true, StageSolve::Auto),
    ];
    for ((time_varying, stage_solve), linalg) in cases
        .into_iter()
        .flat_map(|c| Linalg::available().into_iter().map(move |l| (c, l)))
    {
        let (lcs, cost, g, target, x0) = dough_size_qp(time_varying);
        let mut ws = RiccatiWorkspace::new(lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon())
            .with_linalg(linalg)
            .with_stage_solve(stage_solve);
        let mut out = ws.solution();
        let report = ws.solve(&lcs, &cost, &x0, &g, &target, &mut out).unwrap();
        let low_rank = !time_varying && stage_solve == StageSolve::Auto;
        assert_eq!(report.low_rank.is_some(), low_rank, "{report:?}");
        let first = out.clone();
        let (result, n) = knead_alloc_count::on_this_thread(|| {
            for _ in 0..5 {
                ws.solve(&lcs, &cost, &x0, &g, &target, &mut out)?;
            }
            Ok::<(), knead_c3::QpError>(())
        });
        result.unwrap();
        assert_eq!(
            n,
            0,
            "{}, time-varying {time_varying}, {stage_solve:?}: {n} allocations in 5 solves",
            linalg.name()
        );
        assert_eq!(out, first, "the same QP gives the same solution");
        assert!(out.x_terminal.iter().all(|v| v.is_finite()));
    }
}
