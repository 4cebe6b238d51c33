//! The solver allocates nothing per solve once its workspace is sized: a counting global
//! allocator watches cold and warm-started solves of Stewart–Trinkle contact problems, a
//! Murty problem (long pivot paths through refactorisations) and a P-matrix problem.

use knead_lcp::generate::{Rng, murty, random_p_matrix, stewart_trinkle};
use knead_lcp::{Lcp, LcpSettings, LcpSolver, LcpStatus};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

#[test]
fn solves_allocate_nothing_once_sized() {
    let mut rng = Rng::new(7);
    let problems: Vec<Lcp> = vec![
        stewart_trinkle(17, 4, 24, &mut rng),
        stewart_trinkle(33, 4, 48, &mut rng),
        murty(10),
        random_p_matrix(60, &mut rng),
    ];
    let capacity = problems.iter().map(|p| p.n).max().unwrap();
    let settings = LcpSettings {
        max_pivots: Some(1 << 12),
        ..LcpSettings::default()
    };
    let mut solver = LcpSolver::new(capacity, settings).unwrap();
    let mut bases = Vec::new();
    // The workspace is sized at construction; these first solves give the bases for the
    // warm starts.
    for lcp in &problems {
        let report = solver.solve(lcp).unwrap();
        assert_eq!(report.status, LcpStatus::Solved, "n {}", lcp.n);
        bases.push(solver.basis().to_vec());
    }
    let (worst, allocations) = knead_alloc_count::on_this_thread(|| {
        let mut worst: f64 = 0.0;
        for (lcp, basis) in problems.iter().zip(&bases) {
            let cold = solver.solve(lcp).unwrap();
            let warm = solver.solve_warm(lcp, basis).unwrap();
            worst = worst.max(cold.residual).max(warm.residual);
            assert!(cold.status == LcpStatus::Solved && warm.status == LcpStatus::Solved);
        }
        worst
    });
    assert_eq!(allocations, 0, "{allocations} allocations in 8 solves");
    assert!(worst <= 1e-10, "worst residual {worst:e}");
}
