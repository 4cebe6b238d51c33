//! `knead-planner --scene FILE [--lockstep] [--threads N] [--stats-json FILE]`
//!
//! For each `estimate/deformable` (one per planner period of scene time) with the newest
//! `robot/state`: one cycle of the sampling C3+ planner, published on `plan`. The first
//! knot's scene time is the estimate's plus the expected latency — the estimate's age by the
//! newest robot state plus the filtered cycle time — or, under `--lockstep`, plus
//! `planner.budget` with the solves counted in ADMM iterations, so a run (and its replay) is
//! deterministic. C3+ starts from the state the model predicts at that first knot, along the
//! previous plan (`planner.latency_compensation`, `knead_planner::latency`).
//! Estimates that are flagged, non-finite or older than `planner.stale_estimate` against the
//! newest robot state get no plan, and each such reason is counted; a scene-time reset (a
//! restarted sim) re-initialises the planner instead of planning across it.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use knead_blocks::{
    Block, DeformableState, Plan, RobotState,
    perception::deformable_flags,
    plan::{plan_mode, plan_phase, plan_reason},
};
use knead_bus::{BusNode, Flow, WaitLoop, Wake};
use knead_planner::{Budget, PlanError, PlanInput, Planner, write_plan};

/// Plans the EE's motion and force with C3+ on the scene's nodal network.
#[derive(Parser, Debug)]
#[command(name = "knead-planner", version)]
struct Args {
    /// Scene file (TOML) with a [task] section.
    #[arg(long)]
    scene: PathBuf,
    /// Deterministic: the budget is planner.admm_iter iterations and the charged latency
    /// planner.budget.
    #[arg(long)]
    lockstep: bool,
    /// Solver threads (default: planner.threads of the scene). Lockstep plans do not
    /// depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Write the run's counters and solve-time percentiles as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knead-planner: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Why estimates got no plan.
#[derive(Debug, Default)]
struct Refusals {
    invalid: u64,
    flagged: u64,
    /// Of `flagged`: the estimator's STALE_INPUT republications (a silent camera).
    stale_input: u64,
    stale: u64,
    no_robot_state: u64,
    failed: u64,
    resets: u64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn run(args: &Args) -> Result<(), String> {
    let mut scene = knead_model::load_scene(&args.scene).map_err(|e| e.to_string())?;
    if let Some(t) = args.threads {
        if !(1..=knead_model::scene_task::MAX_PLANNER_THREADS).contains(&t) {
            return Err(format!(
                "--threads: expected 1 ..= {}, got {t}",
                knead_model::scene_task::MAX_PLANNER_THREADS
            ));
        }
        scene.spec.planner.threads = t;
    }
    // Before the solver pool starts, so its threads inherit the CPU affinity.
    knead_rt::apply_from_env("knead-planner", "planner");
    let mut planner = Planner::new(&scene).map_err(|e| e.to_string())?;
    let spec = scene.spec.planner.clone();
    let period_ns = (spec.period * 1e9).round() as i64;
    let half_frame_ns = (scene.spec.camera.period * 0.5e9).round() as i64;
    let stale_ns = (spec.stale_estimate * 1e9).round() as i64;
    let budget = Duration::from_secs_f64(spec.budget);
    let node = BusNode::create("knead-planner").map_err(|e| e.to_string())?;
    let mut notifier = knead_rt::SystemdNotifier::from_env();
    node.cleanup_dead_nodes();
    let e = |e: knead_bus::OpenError| e.to_string();
    let estimates = node.subscriber::<DeformableState>().create().map_err(e)?;
    let states = node.subscriber::<RobotState>().create().map_err(e)?;
    let mut plans = node.publisher::<Plan>().create().map_err(e)?;
    let task = scene.task.as_ref().expect("Planner::new checked it");
    eprintln!(
        "knead-planner: ready: task {} on {} vertices, every {:.0} ms, N {}, admm_iter {}{}",
        task.kind.name(),
        scene.world.vertices(),
        spec.period * 1e3,
        spec.horizon,
        spec.admm_iter,
        if args.lockstep { ", lockstep" } else { "" }
    );
    notifier.ready();
    let mut state: Option<(Box<RobotState>, u64)> = None;
    let mut next_ns: Option<i64> = None;
    let mut last_ns: Option<i64> = None;
    let mut refusals = Refusals::default();
    let mut solve_us: Vec<f64> = Vec::new();
    let mut phase = u64::MAX;
    let mut expected_latency = budget.as_secs_f64() * 0.5;
    let mut failure = None;
    let mut wait = WaitLoop::new().interval(Duration::from_millis(500));
    let id = wait.attach(&estimates);
    wait.run(|wake| {
        notifier.keep_alive();
        match states.latest() {
            Ok(Some(s)) => {
                if s.validate().is_ok() {
                    state = Some((Box::new(*s), s.recv_ns));
                }
            }
            Ok(None) => {}
            Err(err) => {
                failure = Some(err.to_string());
                return Flow::Stop;
            }
        }
        if wake != Wake::Data(id) {
            return Flow::Continue;
        }
        let est = match estimates.latest() {
            Ok(Some(e)) => e,
            Ok(None) => return Flow::Continue,
            Err(err) => {
                failure = Some(err.to_string());
                return Flow::Stop;
            }
        };
        if est.validate().is_err() {
            refusals.invalid += 1;
            return Flow::Continue;
        }
        let t = est.header.scene_time_ns;
        if last_ns.is_some_and(|l| t < l) {
            eprintln!(
                "knead-planner: scene time went back ({} ns): re-initialised",
                t
            );
            planner.reset();
            next_ns = None;
            state = None;
            refusals.resets += 1;
        }
        last_ns = Some(t);
        // Flagged estimates are refused (and counted) whenever they come, before the
        // period's gate: a silent camera's STALE_INPUT republications among them.
        if est.flags
            & (deformable_flags::TOO_FEW_POINTS
                | deformable_flags::UNMASKED
                | deformable_flags::STALE_INPUT)
            != 0
        {
            refusals.flagged += 1;
            refusals.stale_input += (est.flags & deformable_flags::STALE_INPUT != 0) as u64;
            return Flow::Continue;
        }
        if next_ns.is_some_and(|n| t < n - half_frame_ns) {
            return Flow::Continue;
        }
        let Some((robot, robot_recv)) = &state else {
            refusals.no_robot_state += 1;
            return Flow::Continue;
        };
        if robot.header.scene_time_ns - t > stale_ns || t - robot.header.scene_time_ns > stale_ns {
            refusals.stale += 1;
            return Flow::Continue;
        }
        next_ns = Some(t + period_ns);
        let n = est.vertex_count as usize;
        let input = PlanInput {
            time: t as f64 * 1e-9,
            vertices: &est.positions[..3 * n],
            vertex_velocities: &est.velocities[..3 * n],
            ee: robot.ee_position,
            ee_velocity: robot.ee_linear_velocity,
            // Real time: the estimate's age when the cycle starts (camera → estimator →
            // planner, in scene time by the newest robot state) plus the filtered cycle time.
            latency: if args.lockstep {
                budget.as_secs_f64()
            } else {
                (robot.header.scene_time_ns - t).max(0) as f64 * 1e-9 + expected_latency
            },
        };
        let result = planner.plan(
            &input,
            if args.lockstep {
                Budget::Iterations
            } else {
                Budget::Wall(budget)
            },
        );
        let r = match result {
            Ok(r) => r,
            Err(err @ (PlanError::Qp(_) | PlanError::Model(_) | PlanError::Lcs(_)))
            | Err(err @ (PlanError::NonFinite(_) | PlanError::VertexCount { .. }))
            | Err(err @ PlanError::Skipped) => {
                refusals.failed += 1;
                if refusals.failed <= 5 || refusals.failed.is_multiple_of(100) {
                    eprintln!("knead-planner: no plan at t {:.3} s: {err}", input.time);
                }
                return Flow::Continue;
            }
            Err(err) => {
                failure = Some(err.to_string());
                return Flow::Stop;
            }
        };
        let solve_ns = r.solve_time.as_nanos() as u64;
        solve_us.push(solve_ns as f64 * 1e-3);
        if r.mode_reason != plan_reason::KEPT || r.phase != phase {
            phase = r.phase;
            let name = ["approach", "act", "retreat", "done"][phase.min(plan_phase::DONE) as usize];
            let mode = ["c3", "reposition", "retreat", "done"][r.mode.min(plan_mode::DONE) as usize];
            eprintln!(
                "knead-planner: t {:.3} s: phase {name}, mode {mode} ({}) toward [{:.1}, {:.1}, {:.1}] mm",
                input.time,
                plan_reason::name(r.mode_reason),
                r.target[0] * 1e3,
                r.target[1] * 1e3,
                r.target[2] * 1e3
            );
        }
        let latency_ns = (input.latency * 1e9).round() as i64;
        // Real time: the next plan's knots are placed on the filtered cycle time.
        expected_latency = 0.8 * expected_latency + 0.2 * r.solve_time.as_secs_f64();
        let published = plans.publish(|p| {
            write_plan(&r, p);
            p.header.scene_time_ns = t;
            p.header.origin_stamp_ns = est.header.origin_stamp_ns;
            p.header.set_input(0, &est.header, est.recv_ns);
            p.header.set_input(1, &robot.header, *robot_recv);
            p.first_knot_time_ns = t + latency_ns;
            p.solve_ns = solve_ns;
        });
        if let Err(err) = published {
            failure = Some(err.to_string());
            return Flow::Stop;
        }
        Flow::Continue
    })
    .map_err(|e| e.to_string())?;
    let c = planner.counters().clone();
    solve_us.sort_by(f64::total_cmp);
    eprintln!(
        "knead-planner: {} plans ({} cut short by the deadline, {} clipped), solve median {:.0} µs p99 {:.0} µs; no plan: {} invalid, {} flagged, {} stale, {} without robot state, {} failed; {} resets",
        c.plans,
        c.over_budget,
        c.clipped,
        percentile(&solve_us, 0.5),
        percentile(&solve_us, 0.99),
        refusals.invalid,
        refusals.flagged,
        refusals.stale,
        refusals.no_robot_state,
        refusals.failed,
        refusals.resets
    );
    if let Some(path) = &args.stats_json {
        let json = serde_json::json!({
            "solves": c.plans,
            "median_us": percentile(&solve_us, 0.5),
            "p99_us": percentile(&solve_us, 0.99),
            "over_budget": c.over_budget,
            "clipped": c.clipped,
            "failed_candidates": c.failed_candidates,
            "skipped_candidates": c.skipped_candidates,
            "modes": {
                "c3": c.modes[0],
                "reposition": c.modes[1],
                "retreat": c.modes[2],
                "done": c.modes[3],
            },
            "no_plan": {
                "invalid": refusals.invalid,
                "flagged": refusals.flagged,
                "stale_input": refusals.stale_input,
                "stale": refusals.stale,
                "no_robot_state": refusals.no_robot_state,
                "failed": refusals.failed,
            },
            "resets": refusals.resets,
        });
        std::fs::write(path, serde_json::to_string_pretty(&json).expect("JSON"))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    match failure {
        Some(f) => Err(f),
        None => Ok(()),
    }
}
