//! `knead c3 solve FILE.json [--steps K] [--json]`: closed-loop C3+ on an LCS problem file.

use std::path::Path;
use std::process::ExitCode;

use knead_c3::{C3Plus, load_problem};
use serde_json::json;

use crate::CliError;

/// Runs K closed-loop steps and prints the trajectory and statistics.
pub fn solve(file: &Path, steps: usize, as_json: bool) -> Result<ExitCode, CliError> {
    let problem = load_problem(file).map_err(|e| CliError::input(e.to_string()))?;
    if steps == 0 || steps > 1_000_000 {
        return Err(CliError::input(format!(
            "--steps must be in 1..=1000000, got {steps}"
        )));
    }
    let simulator = problem.lcs.clone();
    let mut c3 = C3Plus::new(
        problem.lcs.clone(),
        problem.cost.clone(),
        problem.bounds.clone(),
        problem.g.clone(),
        problem.u_weight.clone(),
        problem.settings.clone(),
    );
    let mut x = problem.x0.clone();
    let (mut xs, mut us, mut times, mut violations) = (
        vec![x.as_slice().to_vec()],
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let mut cost = 0.0;
    let mut status = "solved".to_string();
    let q = &problem.cost.q;
    let r = &problem.cost.r;
    for k in 0..steps {
        let plan = match c3.solve(&x) {
            Ok(p) => p,
            Err(e) => {
                status = format!("qp_failed at step {k}: {e}");
                break;
            }
        };
        times.push(plan.stats.total.as_secs_f64() * 1e6);
        violations.push(c3.complementarity_violation(0, &plan.z[0]));
        let dx = &x - &problem.cost.x_des;
        cost += (dx.transpose() * q * &dx)[(0, 0)] + (plan.u0.transpose() * r * &plan.u0)[(0, 0)];
        let Some((next, _)) = simulator.simulate(k, &x, &plan.u0) else {
            status =
                format!("simulation_failed at step {k}: the LCS's LCP has no verified solution");
            break;
        };
        us.push(plan.u0.as_slice().to_vec());
        x = next;
        xs.push(x.as_slice().to_vec());
    }
    if as_json {
        println!(
            "{}",
            json!({ "status": status, "x": xs, "u": us, "solve_us": times, "complementarity_violation": violations, "cost": cost })
        );
    } else {
        let med = {
            let mut t = times.clone();
            t.sort_by(f64::total_cmp);
            t.get(t.len() / 2).copied().unwrap_or(f64::NAN)
        };
        println!("{}: {status} after {} steps", file.display(), us.len());
        println!("final x = {:?}", xs.last().expect("x0"));
        println!("closed-loop cost {cost:.6}, median solve {med:.1} µs");
    }
    Ok(if status == "solved" {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
