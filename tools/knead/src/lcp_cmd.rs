//! `knead lcp solve FILE.dat [--max-pivots N] [--json]`.

use std::path::Path;
use std::process::ExitCode;

use knead_lcp::{LcpSettings, LcpSolver, LcpStatus, read_dat};
use serde_json::json;

use crate::CliError;

/// Solves and prints; exit 0 when solved or certified infeasible (an answer), 1 otherwise.
pub fn solve(file: &Path, max_pivots: Option<usize>, as_json: bool) -> Result<ExitCode, CliError> {
    let lcp = read_dat(file).map_err(|e| CliError::input(e.to_string()))?;
    let settings = LcpSettings {
        max_pivots,
        ..LcpSettings::default()
    };
    let mut solver = LcpSolver::new(lcp.n, settings)
        .map_err(|e| CliError::input(format!("--max-pivots: {e}")))?;
    let report = solver
        .solve(&lcp)
        .map_err(|e| CliError::input(format!("{}: {e}", file.display())))?;
    let time_us = report.time.as_secs_f64() * 1e6;
    if as_json {
        println!(
            "{}",
            json!({
                "status": report.status.to_string(),
                "z": solver.z(),
                "w": solver.w(),
                "residual": report.residual,
                "pivots": report.pivots,
                "time_us": time_us,
                "method": report.method.map(|m| m.to_string()),
                "n": lcp.n,
            })
        );
    } else {
        println!("{}: n = {}", file.display(), lcp.n);
        println!(
            "status {} ({}), residual {:.3e}, {} pivots, {:.1} µs",
            report.status,
            report
                .method
                .map(|m| m.to_string())
                .unwrap_or_else(|| "no verified solution".into()),
            report.residual,
            report.pivots,
            time_us
        );
        println!("z = {:?}", solver.z());
        println!("w = {:?}", solver.w());
    }
    Ok(match report.status {
        LcpStatus::Solved | LcpStatus::Infeasible => ExitCode::SUCCESS,
        _ => ExitCode::from(1),
    })
}
