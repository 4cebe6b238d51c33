//! Every file of the Siconos collection (copied into `tests/data/siconos/`, with its provenance and SHA-256 sums) comes back with the right
//! status and, being solvable, a residual ≤ 1e-10 and the known solution where it is unique.

use std::path::PathBuf;

use knead_lcp::{LcpSettings, LcpSolver, LcpStatus, read_dat};

fn suite(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/siconos")
        .join(file)
}

fn solve(file: &str) -> (Vec<f64>, Vec<f64>) {
    let lcp = read_dat(&suite(file)).unwrap_or_else(|e| panic!("{e}"));
    let mut solver = LcpSolver::new(lcp.n, LcpSettings::default()).unwrap();
    let report = solver.solve(&lcp).unwrap();
    assert_eq!(report.status, LcpStatus::Solved, "{file}: {report:?}");
    assert!(
        report.residual <= 1e-10,
        "{file}: residual {}",
        report.residual
    );
    (solver.z().to_vec(), solver.w().to_vec())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn murty_6() {
    let (z, _) = solve("lcp_exp_murty.dat");
    assert!(
        z.iter().take(5).all(|v| *v == 0.0) && close(z[5], 1.0),
        "{z:?}"
    );
}

#[test]
fn cps_1_psd_rank_one_solution_set() {
    let (z, _) = solve("lcp_CPS_1.dat");
    assert!(close(z[0] + z[1], 1.0), "z₁ + z₂ = 1: {z:?}");
}

#[test]
fn cps_5_tie_where_the_artificial_variable_leaves() {
    let (z, w) = solve("lcp_CPS_5.dat");
    assert!(close(z[1], z[0] + 1.0), "z₂ = z₁ + 1: {z:?}");
    assert!(w.iter().all(|v| v.abs() <= 1e-12));
}

#[test]
fn pang_isolated_degenerate_solution() {
    let (z, _) = solve("lcp_Pang_isolated_sol.dat");
    assert!(close(z[0], 1.0) && z[1] == 0.0 && z[2] == 0.0, "{z:?}");
}

#[test]
fn mmc_spd_with_large_entries() {
    let (z, _) = solve("lcp_mmc.dat");
    assert_eq!(z.len(), 26);
}

#[test]
fn enum_fails_stewart_trinkle_friction() {
    let (z, _) = solve("lcp_enum_fails.dat");
    assert_eq!(z.len(), 9);
}
