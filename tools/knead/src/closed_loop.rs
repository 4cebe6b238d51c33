//! The whole loop in one process, deterministic: the MPM sim, the estimator, the planner and
//! the bridge core, stepped in scene time exactly as `--lockstep` steps the process set
//! (1 kHz robot ticks; per camera frame an estimate, then a plan whose first knot is the
//! estimate's time plus the planner's charged latency). `knead bench closed-loop` runs it
//! over configurations; it scores the task on the MPM truth and the LCS model's one-horizon
//! prediction of the vertices against the truth's extreme points.

use std::time::{Duration, Instant};

use knead_blocks::{DeformableState, Plan, PointCloud, RobotCommand, RobotState, boxed_zeroed};
use knead_bridge::core::{BridgeCore, BridgeSettings};
use knead_estimator::{EstimatorStats, estimate_frame, estimator_for};
use knead_model::{Scene, scene_task::TaskKind};
use knead_planner::{Budget, PlanInput, Planner, write_plan};
use knead_sim::{Preset, SimWorld};

/// One configuration.
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Scene time to run (s).
    pub seconds: f64,
    /// MPM threads.
    pub threads: Option<usize>,
    /// Override pruning.
    pub prune: Option<bool>,
    /// Print progress every this many seconds of scene time (0: quiet).
    pub progress: f64,
}

/// What a run measured.
#[derive(Debug, Clone, Default)]
pub struct LoopReport {
    /// Task error on the truth at the end (m): flatten top-extreme height − target; push
    /// centroid distance.
    pub final_error: f64,
    /// Flatten: the mean top-surface height at the end (m).
    pub top_surface: f64,
    /// The truth's task figure at the end (flatten: top-extreme height; push: centroid xy).
    pub figure: [f64; 3],
    /// The phase machine reached DONE.
    pub done: bool,
    /// Scene time of DONE (s).
    pub done_at: Option<f64>,
    /// Solve times (µs).
    pub solve_us: Vec<f64>,
    /// Over-budget plans.
    pub over_budget: u64,
    /// Failed plans.
    pub failed: u64,
    /// One-horizon prediction errors of the vertices (m, RMS over vertices, per plan).
    pub prediction_error: Vec<f64>,
    /// LCS sizes seen (n_x, max m).
    pub nx: usize,
    /// See `nx`.
    pub max_m: usize,
    /// Wall time (s).
    pub wall_s: f64,
    /// (time, top-extreme height or centroid x, EE z) samples per frame, for plots.
    pub trace: Vec<[f64; 4]>,
}

/// Runs the loop on `scene`.
pub fn run(scene: &Scene, options: &LoopOptions) -> Result<LoopReport, String> {
    let wall = Instant::now();
    let task = scene
        .task
        .clone()
        .ok_or_else(|| format!("{}: task: no [task] section", scene.path.display()))?;
    let mut world =
        SimWorld::new(scene, Preset::Default, options.threads).map_err(|e| e.to_string())?;
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let mut estimator = estimator_for(scene)?;
    let mut planner = Planner::new(scene).map_err(|e| e.to_string())?;
    if let Some(p) = options.prune {
        planner.set_pruning(p);
    }
    let mut bridge = BridgeCore::new(BridgeSettings {
        ee_mass: scene.spec.end_effector.mass,
        ..BridgeSettings::from_spec(&scene.spec.bridge)
    });
    let mut state: Box<RobotState> = boxed_zeroed();
    let mut command: Box<RobotCommand> = boxed_zeroed();
    let mut cloud: Box<PointCloud> = boxed_zeroed();
    let mut estimate: Box<DeformableState> = boxed_zeroed();
    let mut plan: Box<Plan> = boxed_zeroed();
    let mut have_plan = false;
    let mut est_stats = EstimatorStats::default();
    let mut last_est_time = None;
    let mut truth: Box<knead_blocks::SimTruth> = boxed_zeroed();
    let mut report = LoopReport::default();
    let latency = Duration::from_secs_f64(scene.spec.planner.budget);
    let n = scene.world.vertices();
    // Pending predictions: (due scene time ns, predicted vertex positions).
    let mut pending: Vec<(i64, Vec<f64>)> = Vec::new();
    let ticks = (options.seconds / knead_sim::PERIOD_S).round() as u64;
    let mut seq = 0u64;
    let mut next_progress = options.progress;
    for _ in 0..ticks {
        seq += 1;
        world.fill_state(&mut state, 0);
        state.header.seq = seq;
        let out = bridge.tick(&state, have_plan.then_some(&*plan), true);
        bridge.fill_command(&out, &state, &mut command);
        world.apply_command(&command);
        world.step();
        if world.camera_due() {
            world.fill_cloud(&mut cloud, 0);
            cloud.header.seq = seq;
            estimate_frame(
                &mut estimator,
                &cloud,
                &mut last_est_time,
                &mut est_stats,
                &mut estimate,
            );
            world.fill_truth(&mut truth);
            let t = truth.header.scene_time_ns;
            // Score the predictions that fall due.
            pending.retain(|(due, pred)| {
                if *due > t {
                    return true;
                }
                let mut sq = 0.0;
                for i in 0..n {
                    for k in 0..3 {
                        sq += (pred[3 * i + k] - truth.extreme_points[3 * i + k]).powi(2);
                    }
                }
                report.prediction_error.push((sq / n as f64).sqrt());
                false
            });
            let figure = match task.kind {
                TaskKind::Flatten => truth.top_extreme_height,
                TaskKind::Push => truth.centroid[0],
            };
            report.trace.push([
                t as f64 * 1e-9,
                figure,
                truth.ee_position[2],
                truth.top_surface_height,
            ]);
            let m = estimate.vertex_count as usize;
            let input = PlanInput {
                time: estimate.header.scene_time_ns as f64 * 1e-9,
                vertices: &estimate.positions[..3 * m],
                vertex_velocities: &estimate.velocities[..3 * m],
                ee: state.ee_position,
                ee_velocity: state.ee_linear_velocity,
            };
            match planner.plan(&input, Budget::Iterations) {
                Ok(r) => {
                    report.solve_us.push(r.solve_time.as_secs_f64() * 1e6);
                    report.nx = r.nx;
                    report.max_m = report.max_m.max(r.m);
                    report.over_budget +=
                        u64::from(r.status == knead_blocks::plan::plan_status::OVER_BUDGET);
                    write_plan(&r, &mut plan);
                    plan.header.seq += 1;
                    plan.header.stamp_ns = plan.header.seq;
                    plan.header.scene_time_ns = estimate.header.scene_time_ns;
                    plan.first_knot_time_ns =
                        estimate.header.scene_time_ns + latency.as_nanos() as i64;
                    have_plan = true;
                    if r.phase == knead_blocks::plan::plan_phase::DONE && report.done_at.is_none() {
                        report.done = true;
                        report.done_at = Some(input.time);
                    }
                    if let Some(p) = planner.last_prediction() {
                        pending.push((
                            t + (r.dt * r.positions.len().saturating_sub(1) as f64 * 1e9) as i64,
                            p.to_vec(),
                        ));
                    }
                }
                Err(_) => report.failed += 1,
            }
            if options.progress > 0.0 && input.time >= next_progress {
                next_progress += options.progress;
                eprintln!(
                    "t {:5.2} s  phase {}  goal {:?} ee {:?}  figure {:.2} mm  top surface {:.2} mm  ee z {:.1} mm  solve {:.1} ms",
                    input.time,
                    planner.phases().step(),
                    planner
                        .phases()
                        .goal()
                        .map(|g| g.map(|x| (x * 1e4).round() / 10.0)),
                    state.ee_position.map(|x| (x * 1e4).round() / 10.0),
                    figure * 1e3,
                    truth.top_surface_height * 1e3,
                    state.ee_position[2] * 1e3,
                    report.solve_us.last().copied().unwrap_or(0.0) * 1e-3
                );
            }
        }
    }
    world.fill_truth(&mut truth);
    report.top_surface = truth.top_surface_height;
    match task.kind {
        TaskKind::Flatten => {
            report.final_error = truth.top_extreme_height - task.target_height;
            report.figure = [truth.top_extreme_height, 0.0, 0.0];
        }
        TaskKind::Push => {
            let (dx, dy) = (
                truth.centroid[0] - task.target[0],
                truth.centroid[1] - task.target[1],
            );
            report.final_error = (dx * dx + dy * dy).sqrt();
            report.figure = truth.centroid;
        }
    }
    report.wall_s = wall.elapsed().as_secs_f64();
    Ok(report)
}
