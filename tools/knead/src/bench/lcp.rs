//! `knead bench lcp`: LCP solve time and pivots on the problems knead solves — the step LCP
//! of the dough cube and of 27- and 64-vertex lattices (all contacts on, the EE pressing the
//! top face) — and on random Stewart–Trinkle problems; optionally against Drake's
//! MobyLcpSolver on the same problems in the same run (`--vs drake`).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::stats::percentile;
use knead_lcp::generate::{Rng, stewart_trinkle};
use knead_lcp::{Lcp, LcpSettings, LcpSolver, write_dat};
use knead_model::{ContactSet, Element, Material, Stepper, World, lattice, step_lcp};
use serde_json::{Map, Value, json};

/// A benchmark problem.
pub struct Case {
    /// Name in the report.
    pub name: String,
    /// The LCP.
    pub lcp: Lcp,
}

fn dough_world(per_axis: usize) -> World {
    let material = Material {
        youngs_modulus: 8000.0,
        poisson_ratio: 0.3,
        yield_stress: 800.0,
        density: 1200.0,
        hardening_ratio: 0.0,
    };
    World {
        network: lattice(
            [per_axis; 3],
            [0.06, 0.06, 0.04],
            [-0.03, -0.03, 0.0],
            Element::Series,
            &material,
        )
        .expect("valid lattice"),
        ee_radius: 0.02,
        ee_mass: 1.0,
        table_height: 0.0,
        table_friction: 0.3,
        ee_friction: 0.2,
        friction_directions: 4,
        gravity: [0.0, 0.0, -9.81],
        dt: 0.01,
    }
}

/// The step LCP of a dough network pressed by the EE (20 steps of pressing first).
fn dough_case(name: &str, per_axis: usize) -> Result<Case, String> {
    let world = dough_world(per_axis);
    let contacts = ContactSet::all(&world);
    let mut state = world.rest_state([0.004, -0.003, 0.0605]);
    let mut stepper = Stepper::new();
    let u = [0.2, 0.0, -3.0];
    for _ in 0..20 {
        state = stepper
            .step(&world, &state, &contacts, u)
            .map_err(|e| e.to_string())?
            .0;
    }
    let (n, m, q) = step_lcp(&world, &state, &contacts, u).map_err(|e| e.to_string())?;
    Ok(Case {
        name: name.to_string(),
        lcp: Lcp { n, m, q },
    })
}

/// 200 consecutive step LCPs of the pressed dough cube (the EE pressing, then sliding).
fn cube_sequence() -> Result<Vec<Lcp>, String> {
    let world = dough_world(2);
    let contacts = ContactSet::all(&world);
    let mut state = world.rest_state([0.004, -0.003, 0.0605]);
    let mut stepper = Stepper::new();
    let mut out = Vec::new();
    for k in 0..220 {
        let u = if k < 120 {
            [0.2, 0.0, -3.0]
        } else {
            [1.5, 0.5, -3.0]
        };
        let (n, m, q) = step_lcp(&world, &state, &contacts, u).map_err(|e| e.to_string())?;
        if k >= 20 {
            out.push(Lcp { n, m, q });
        }
        state = stepper
            .step(&world, &state, &contacts, u)
            .map_err(|e| e.to_string())?
            .0;
    }
    Ok(out)
}

/// Solves the sequence in order, each warm-started from the previous solution's basis (as
/// the simulation and the planner do).
fn warm_sequence(sequence: &[Lcp]) -> Result<Value, String> {
    let n = sequence[0].n;
    let mut solver = LcpSolver::new(n, LcpSettings::default()).map_err(|e| e.to_string())?;
    let mut times = Vec::new();
    let mut pivots = Vec::new();
    let mut worst: f64 = 0.0;
    let mut unsolved = 0;
    let mut basis: Option<Vec<bool>> = None;
    for lcp in sequence {
        let t = Instant::now();
        let report = match &basis {
            Some(b) => solver.solve_warm(lcp, b),
            None => solver.solve(lcp),
        }
        .map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64() * 1e6);
        pivots.push(report.pivots as f64);
        if report.status == knead_lcp::LcpStatus::Solved {
            worst = worst.max(report.residual);
            basis = Some(solver.basis().to_vec());
        } else {
            unsolved += 1;
            basis = None;
        }
    }
    times.sort_by(f64::total_cmp);
    pivots.sort_by(f64::total_cmp);
    Ok(json!({
        "n": n,
        "solves": times.len(),
        "median_us": percentile(&times, 0.5),
        "p99_us": percentile(&times, 0.99),
        "pivots": percentile(&pivots, 0.5),
        "residual": worst,
        "unsolved": unsolved,
        "status": if unsolved == 0 { "solved".to_string() } else { format!("{unsolved} of {} not solved", sequence.len()) },
        "method": "warm start from the previous step's basis (pivots: median)",
    }))
}

/// Every case, in report order.
pub fn cases() -> Result<Vec<Case>, String> {
    let mut out = vec![
        dough_case("dough_cube_step", 2)?,
        dough_case("lattice27_step", 3)?,
        dough_case("lattice64_step", 4)?,
    ];
    let mut rng = Rng::new(2026);
    for (n, contacts, dofs) in [(50, 8, 12), (100, 17, 24), (200, 33, 48)] {
        out.push(Case {
            name: format!("stewart_trinkle_{n}"),
            lcp: stewart_trinkle(contacts, 4, dofs, &mut rng),
        });
    }
    Ok(out)
}

/// Wall-time budget per case: large cases stop repeating after it (at least 3 solves).
const CASE_BUDGET_S: f64 = 3.0;

/// Name of the warm-started sequence case.
const WARM_SEQUENCE: &str = "dough_cube_step_sequence_warm";

/// Times up to `repeats` cold solves of each case (one solver, sized once); with `only`, just
/// the cases whose name contains it.
pub fn run(repeats: usize, only: Option<&str>, vs_drake: Option<&Path>) -> Result<Value, String> {
    let keep = |name: &str| only.is_none_or(|text| name.contains(text));
    let cases: Vec<Case> = cases()?.into_iter().filter(|c| keep(&c.name)).collect();
    if cases.is_empty() && !keep(WARM_SEQUENCE) {
        return Err(format!(
            "--case `{}`: no case has that in its name (cases: dough_cube_step, lattice27_step, \
             lattice64_step, stewart_trinkle_50|100|200, {WARM_SEQUENCE})",
            only.unwrap_or_default()
        ));
    }
    let mut out = Map::new();
    let kernels = knead_lcp::lemke::AxpyKernel::available();
    for case in &cases {
        let n = case.lcp.n;
        // One solver per Lemke kernel this CPU runs (the widest first: the default), timed
        // interleaved, so AVX2 is timed beside AVX-512 on an AVX-512 machine.
        let mut solvers = kernels
            .iter()
            .map(|&k| {
                LcpSolver::new(
                    n,
                    LcpSettings {
                        kernel: Some(k),
                        ..LcpSettings::default()
                    },
                )
                .map_err(|e| e.to_string())
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut per_kernel = vec![Vec::with_capacity(repeats); kernels.len()];
        let mut last = None;
        let case_start = Instant::now();
        for k in 0..repeats {
            if k >= 3 && case_start.elapsed().as_secs_f64() > CASE_BUDGET_S {
                break;
            }
            for (i, solver) in solvers.iter_mut().enumerate() {
                let t = Instant::now();
                let report = solver.solve(&case.lcp).map_err(|e| e.to_string())?;
                per_kernel[i].push(t.elapsed().as_secs_f64() * 1e6);
                if i == 0 {
                    last = Some(report);
                }
            }
        }
        let by_kernel: Map<String, Value> = kernels
            .iter()
            .zip(&mut per_kernel)
            .map(|(k, t)| {
                t.sort_by(f64::total_cmp);
                (k.name().to_string(), json!(percentile(t, 0.5)))
            })
            .collect();
        let mut times = per_kernel.swap_remove(0);
        let report = last.expect("at least one repeat");
        times.sort_by(f64::total_cmp);
        out.insert(
            case.name.clone(),
            json!({
                "n": n,
                "solves": times.len(),
                "median_us": percentile(&times, 0.5),
                "p99_us": percentile(&times, 0.99),
                "pivots": report.pivots,
                "residual": report.residual,
                "status": report.status.to_string(),
                "method": report.method.map(|m| m.to_string()),
                "median_us_by_kernel": by_kernel,
            }),
        );
    }
    if keep(WARM_SEQUENCE) {
        out.insert(WARM_SEQUENCE.to_string(), warm_sequence(&cube_sequence()?)?);
    }
    let mut result = json!({ "cases": out, "repeats": repeats });
    if let Some(python) = vs_drake {
        result["peer"] = drake(python, &cases, repeats)?;
        let mut ratios = Map::new();
        for case in &cases {
            let ours = result["cases"][&case.name]["median_us"].as_f64();
            let theirs = result["peer"][&case.name]["median_us"].as_f64();
            if let (Some(a), Some(b)) = (ours, theirs) {
                ratios.insert(case.name.clone(), json!(b / a));
            }
        }
        result["drake_over_knead_median"] = Value::Object(ratios);
        result["timing_includes"] = json!({
            "knead": "LcpSolver::solve on a solver allocated once per problem size: Lemke from the \
                      trivial basis to the verified solution, in Rust, no allocation",
            "drake": "MobyLcpSolver.Solve(prog) called from Python on a MathematicalProgram built once \
                      per problem: the pybind11 call, the solver reading M and q out of the program's \
                      LinearComplementarityConstraint, its Lemke (with its own regularisation retries), \
                      and the MathematicalProgramResult it builds; not the program's construction",
        });
    }
    Ok(result)
}

/// Runs tools/peers/drake_lcp.py on the same problems.
fn drake(python: &Path, cases: &[Case], repeats: usize) -> Result<Value, String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let mut files = Vec::new();
    for case in cases {
        let path = dir.path().join(format!("{}.dat", case.name));
        write_dat(&path, case.lcp.n, &case.lcp.m, &case.lcp.q, &case.name)
            .map_err(|e| e.to_string())?;
        files.push(path);
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../peers/drake_lcp.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(repeats.to_string())
        .args(&files)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "drake peer failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let mut peer: Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("drake peer output: {e}"))?;
    // Drake's z measured by knead's residual, so both solvers are judged by one function (its
    // own numpy residual sums in another order: they differ at the 10⁻¹⁷ level).
    for case in cases {
        let entry = &mut peer[&case.name];
        let Some(z) = entry["z"].as_array() else {
            continue;
        };
        let z: Vec<f64> = z.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect();
        if z.len() == case.lcp.n {
            let mut w = vec![0.0; z.len()];
            case.lcp.w_of(&z, &mut w);
            entry["residual_knead_measure"] = json!(knead_lcp::residual(&z, &w, &case.lcp.q));
        }
        if let Some(map) = entry.as_object_mut() {
            map.remove("z");
        }
    }
    Ok(peer)
}

/// Prints the report.
pub fn print(report: &Value) {
    println!(
        "{:<22} {:>5} {:>11} {:>11} {:>7} {:>10} {:>12}",
        "case", "n", "median_us", "p99_us", "pivots", "residual", "drake_med_us"
    );
    if let Some(cases) = report["cases"].as_object() {
        for (name, c) in cases {
            let drake = report["peer"][name]["median_us"]
                .as_f64()
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into());
            println!(
                "{:<22} {:>5} {:>11.1} {:>11.1} {:>7} {:>10.1e} {:>12}",
                name,
                c["n"],
                c["median_us"].as_f64().unwrap_or(f64::NAN),
                c["p99_us"].as_f64().unwrap_or(f64::NAN),
                c["pivots"],
                c["residual"].as_f64().unwrap_or(f64::NAN),
                drake
            );
        }
    }
}
