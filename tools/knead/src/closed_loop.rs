//! The whole loop in one process, deterministic: the MPM sim, the estimator, the planner and
//! the bridge core, stepped in scene time exactly as `--lockstep` steps the process set
//! (1 kHz robot ticks; per camera frame an estimate, then a plan whose first knot is the
//! estimate's time plus the planner's charged latency). `knead bench closed-loop` runs it
//! over strategies and scenes; every result is the judge's, on every MPM particle of every
//! camera frame (the same judge `knead task judge` runs on a log), and the LCS model's
//! one-horizon prediction of the vertices is scored against the truth's extreme points.
//!
//! Strategies (the ablations of `knead bench closed-loop`):
//! - **sampling**: the planner as the scene configures it (sampling-based C3+);
//! - **no-sampling**: the same planner with no samples (C3+ from where the EE is);
//! - **scripted**: the earlier press sequence ([`crate::bench::scripted`]), C3+ tracking
//!   its hand-written carrot — a baseline, kept only here;
//! - **impedance**: that carrot straight to the bridge as knots, no C3+;
//! - **raster**: an open-loop EE path (grid presses or sweeps), no estimate, no planner.

use std::time::{Duration, Instant};

use knead_blocks::{
    DeformableState, Plan, PointCloud, RobotCommand, RobotState, boxed_zeroed, plan::plan_phase,
};
use knead_bridge::core::{BridgeCore, BridgeSettings};
use knead_estimator::{EstimatorStats, estimate_frame_with_ee, estimator_for};
use knead_judge::{Judge, Verdict};
use knead_model::{Scene, scene_sim::ScriptSpec};
use knead_mpm::ImpedanceTarget;
use knead_planner::{Budget, PlanInput, PlanResult, Planner, write_plan};
use knead_sim::{Preset, SimWorld};

use crate::bench::scripted::ScriptedPhases;

/// How the EE is driven.
#[derive(Debug, Clone, PartialEq)]
pub enum Strategy {
    /// The planner as configured.
    Sampling,
    /// The planner without samples.
    NoSampling,
    /// The scripted press sequence, C3+ tracking its carrot.
    Scripted,
    /// The scripted carrot as knots, no C3+.
    Impedance,
    /// An open-loop path under impedance.
    Raster(ScriptSpec),
}

/// One run.
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Scene time to run (s).
    pub seconds: f64,
    /// MPM threads.
    pub threads: Option<usize>,
    /// The strategy.
    pub strategy: Strategy,
    /// Print progress every this many seconds of scene time (0: quiet).
    pub progress: f64,
}

/// What a run measured.
#[derive(Debug, Clone)]
pub struct LoopReport {
    /// The judge's verdict on the truth.
    pub verdict: Verdict,
    /// The judge, every frame in it (for its picture).
    pub judge: Judge,
    /// Peak contact force magnitude on the EE (N).
    pub peak_force: f64,
    /// Planning cycle times (µs).
    pub solve_us: Vec<f64>,
    /// Over-budget plans.
    pub over_budget: u64,
    /// Failed plans.
    pub failed: u64,
    /// One-horizon prediction errors of the vertices (m, RMS over vertices, per C3 plan).
    pub prediction_error: Vec<f64>,
    /// Per plan, at its first knot's time: the RMS error over the vertices (m) of the start
    /// state C3+ used (the latency-compensated prediction) against the truth, and of the
    /// measured state it came from.
    pub start_error: Vec<(f64, f64)>,
    /// The same for the EE position (m).
    pub ee_start_error: Vec<(f64, f64)>,
    /// LCS sizes seen (n_x, m).
    pub nx: usize,
    /// See `nx`.
    pub m: usize,
    /// Scene time the planner retreated (DONE), if it did.
    pub done_at: Option<f64>,
    /// Plans per mode (C3, reposition, retreat, done).
    pub modes: [u64; 4],
    /// Wall time (s).
    pub wall_s: f64,
}

/// Runs the loop on `scene`.
pub fn run(scene: &Scene, options: &LoopOptions) -> Result<LoopReport, String> {
    let wall = Instant::now();
    let judge_task = crate::judge_task::judge_task(scene)
        .ok_or_else(|| format!("{}: task: no [task] section", scene.path.display()))?;
    let mut world =
        SimWorld::new(scene, Preset::Default, options.threads).map_err(|e| e.to_string())?;
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let mut estimator = estimator_for(scene)?;
    let mut planner = Planner::new(scene).map_err(|e| e.to_string())?;
    if options.strategy == Strategy::NoSampling {
        planner.set_samples(0);
    }
    let mut scripted = ScriptedPhases::for_scene(scene);
    let mut bridge = BridgeCore::new(BridgeSettings {
        ee_mass: scene.spec.end_effector.mass,
        ..BridgeSettings::from_spec(&scene.spec.bridge)
    });
    let mut state: Box<RobotState> = boxed_zeroed();
    let mut command: Box<RobotCommand> = boxed_zeroed();
    let mut cloud: Box<PointCloud> = boxed_zeroed();
    let mut particles: Box<PointCloud> = boxed_zeroed();
    let mut estimate: Box<DeformableState> = boxed_zeroed();
    let mut plan: Box<Plan> = boxed_zeroed();
    let mut have_plan = false;
    let mut est_stats = EstimatorStats::default();
    let mut last_est_time = None;
    let mut truth: Box<knead_blocks::SimTruth> = boxed_zeroed();
    let mut judge = Judge::new(judge_task);
    let mut solve_us = Vec::new();
    let mut prediction_error = Vec::new();
    let (mut over_budget, mut failed, mut nx, mut m) = (0, 0, 0, 0);
    let mut done_at = None;
    let mut peak_force: f64 = 0.0;
    let latency = Duration::from_secs_f64(scene.spec.planner.budget);
    let period_ns = (scene.spec.planner.period * 1e9).round() as i64;
    let mut next_plan_ns = 0i64;
    let half_frame_ns = (scene.spec.camera.period * 0.5e9).round() as i64;
    let n = scene.world.vertices();
    let raster_k = 2000.0;
    let raster_d = 2.0 * (raster_k * scene.spec.end_effector.mass).sqrt();
    // Pending predictions: (due scene time ns, predicted vertex positions).
    let mut pending: Vec<(i64, Vec<f64>)> = Vec::new();
    // Pending start states: (first knot's scene time ns, the start C3+ used, the measured
    // state), vertices then the EE.
    let mut starts: Vec<(i64, Vec<f64>, Vec<f64>)> = Vec::new();
    let (mut start_error, mut ee_start_error) = (Vec::new(), Vec::new());
    let latency_ns = latency.as_nanos() as i64;
    let ticks = (options.seconds / knead_sim::PERIOD_S).round() as u64;
    let mut seq = 0u64;
    let mut next_progress = options.progress;
    for _ in 0..ticks {
        seq += 1;
        world.fill_state(&mut state, 0);
        state.header.seq = seq;
        if let Strategy::Raster(script) = &options.strategy {
            let (p, v) = script.target(world.scene_time_ns() as f64 * 1e-9);
            world.set_target(ImpedanceTarget {
                position: p,
                velocity: v,
                stiffness: [raster_k; 3],
                damping: [raster_d; 3],
                feedforward: [0.0; 3],
            });
        } else {
            let out = bridge.tick(&state, have_plan.then_some(&*plan), true);
            bridge.fill_command(&out, &state, &mut command);
            world.apply_command(&command);
        }
        let report = world.step();
        if let Some(i) = starts
            .iter()
            .position(|(due, ..)| *due <= world.scene_time_ns())
        {
            let (_, start, measured) = starts.swap_remove(i);
            let ee = world.ee_position();
            let truth = world.truth_extremes();
            let rms = |x: &[f64]| {
                let sq: f64 = (0..n)
                    .map(|v| {
                        (0..3)
                            .map(|k| (x[3 * v + k] - truth[v][k]).powi(2))
                            .sum::<f64>()
                    })
                    .sum();
                (sq / n as f64).sqrt()
            };
            let ee_err = |x: &[f64]| {
                (0..3)
                    .map(|k| (x[3 * n + k] - ee[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            start_error.push((rms(&start), rms(&measured)));
            ee_start_error.push((ee_err(&start), ee_err(&measured)));
        }
        let f = report.contact_force;
        peak_force = peak_force.max((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt());
        if !world.camera_due() {
            continue;
        }
        world.fill_particles(&mut particles, 0);
        let t_ns = world.scene_time_ns();
        let t = t_ns as f64 * 1e-9;
        let frame = judge.push_frame(t, &particles.points[..3 * particles.count as usize]);
        let (a, b) = match (frame.flatten, frame.push) {
            (Some(fm), _) => (fm.p90, fm.max),
            (_, Some(pm)) => (pm.error, pm.yaw),
            _ => (f64::NAN, f64::NAN),
        };
        world.fill_truth(&mut truth);
        pending.retain(|(due, pred)| {
            if *due > t_ns {
                return true;
            }
            let mut sq = 0.0;
            for i in 0..n {
                for k in 0..3 {
                    sq += (pred[3 * i + k] - truth.extreme_points[3 * i + k]).powi(2);
                }
            }
            prediction_error.push((sq / n as f64).sqrt());
            false
        });
        if matches!(options.strategy, Strategy::Raster(_)) {
            continue;
        }
        world.fill_cloud(&mut cloud, 0);
        cloud.header.seq = seq;
        estimate_frame_with_ee(
            &mut estimator,
            &cloud,
            world.ee_position(),
            scene.world.ee_radius,
            &mut last_est_time,
            &mut est_stats,
            &mut estimate,
        );
        // The planner service's gate (and the lockstep sim's): plan on the first frame within
        // half a frame of the planner being due.
        if t_ns < next_plan_ns - half_frame_ns {
            continue;
        }
        next_plan_ns = t_ns + period_ns;
        let nv = estimate.vertex_count as usize;
        let input = PlanInput {
            time: estimate.header.scene_time_ns as f64 * 1e-9,
            vertices: &estimate.positions[..3 * nv],
            vertex_velocities: &estimate.velocities[..3 * nv],
            ee: state.ee_position,
            ee_velocity: state.ee_linear_velocity,
            latency: latency.as_secs_f64(),
        };
        let result: Result<PlanResult, String> = match options.strategy {
            Strategy::Sampling | Strategy::NoSampling => planner
                .plan(&input, Budget::Iterations)
                .map_err(|e| e.to_string()),
            Strategy::Scripted => {
                let goal = scripted.update(input.time, input.vertices, input.ee);
                planner
                    .track(&input, Budget::Iterations, goal, scripted.ee_weight())
                    .map(|mut r| {
                        r.phase = scripted.phase_code();
                        r
                    })
                    .map_err(|e| e.to_string())
            }
            Strategy::Impedance => {
                let goal = scripted.update(input.time, input.vertices, input.ee);
                Ok(scripted.carrot_plan(goal, scene.world.dt, scene.spec.planner.horizon))
            }
            Strategy::Raster(_) => unreachable!("rasters do not plan"),
        };
        match result {
            Ok(r) => {
                solve_us.push(r.solve_time.as_secs_f64() * 1e6);
                nx = r.nx;
                m = m.max(r.m);
                over_budget += u64::from(r.status == knead_blocks::plan::plan_status::OVER_BUDGET);
                write_plan(&r, &mut plan);
                plan.header.seq += 1;
                plan.header.stamp_ns = plan.header.seq;
                plan.header.scene_time_ns = estimate.header.scene_time_ns;
                plan.first_knot_time_ns = estimate.header.scene_time_ns + latency.as_nanos() as i64;
                have_plan = true;
                if matches!(options.strategy, Strategy::Sampling | Strategy::NoSampling)
                    && r.start.len() == 3 * n + 3
                {
                    let measured = input.vertices.iter().chain(&input.ee).copied().collect();
                    starts.push((
                        estimate.header.scene_time_ns + latency_ns,
                        r.start.clone(),
                        measured,
                    ));
                }
                if r.phase == plan_phase::DONE && done_at.is_none() {
                    done_at = Some(input.time);
                }
                if matches!(options.strategy, Strategy::Sampling | Strategy::NoSampling)
                    && let Some(p) = planner.last_prediction()
                {
                    // The horizon starts at the first knot: the start state is predicted
                    // there (latency compensation).
                    pending.push((
                        t_ns + latency_ns
                            + (r.dt * r.positions.len().saturating_sub(1) as f64 * 1e9) as i64,
                        p.to_vec(),
                    ));
                }
            }
            Err(_) => failed += 1,
        }
        if options.progress > 0.0 && input.time >= next_progress {
            next_progress += options.progress;
            eprintln!(
                "t {:5.2} s  mode {} reason {}  ee [{:.1} {:.1} {:.1}] mm  truth {:.2} / {:.2}  solve {:.1} ms",
                input.time,
                plan.mode,
                knead_blocks::plan::plan_reason::name(plan.mode_reason),
                state.ee_position[0] * 1e3,
                state.ee_position[1] * 1e3,
                state.ee_position[2] * 1e3,
                a * 1e3,
                b * 1e3,
                solve_us.last().copied().unwrap_or(0.0) * 1e-3
            );
        }
    }
    let verdict = judge
        .verdict()
        .ok_or_else(|| "the run had no camera frame to judge".to_string())?;
    Ok(LoopReport {
        verdict,
        judge,
        peak_force,
        solve_us,
        over_budget,
        failed,
        prediction_error,
        start_error,
        ee_start_error,
        nx,
        m,
        done_at,
        modes: planner.counters().modes,
        wall_s: wall.elapsed().as_secs_f64(),
    })
}
