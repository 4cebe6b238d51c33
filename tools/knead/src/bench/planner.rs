//! `knead bench planner [--scene S] [--cycles N]`: the planner's cycle alone, on the settled
//! dough of the scene's MPM sim (its first estimate) with the EE over the dough at several
//! places: cycle time (every candidate, all threads) and one candidate's solve, p50 / p99,
//! with the LCS sizes. The closed-loop bench measures the same cycle inside the loop.

use std::time::Instant;

use knead_blocks::{DeformableState, PointCloud, boxed_zeroed};
use knead_estimator::{EstimatorStats, estimate_frame_with_ee, estimator_for};
use knead_planner::{Budget, PlanInput, Planner};
use knead_sim::{Preset, SimWorld};
use serde_json::{Value, json};

use super::closed_loop::percentile;

/// Runs `cycles` planning cycles; `samples` overrides the scene's.
pub fn run(
    scene: &knead_model::Scene,
    cycles: usize,
    samples: Option<usize>,
) -> Result<Value, String> {
    let mut world = SimWorld::new(scene, Preset::Default, None).map_err(|e| e.to_string())?;
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let mut estimator = estimator_for(scene)?;
    let mut cloud: Box<PointCloud> = boxed_zeroed();
    let mut estimate: Box<DeformableState> = boxed_zeroed();
    let mut stats = EstimatorStats::default();
    let mut last = None;
    for _ in 0..20 {
        world.step();
    }
    world.fill_cloud(&mut cloud, 0);
    estimate_frame_with_ee(
        &mut estimator,
        &cloud,
        world.ee_position(),
        scene.world.ee_radius,
        &mut last,
        &mut stats,
        &mut estimate,
    );
    let mut planner = Planner::new(scene).map_err(|e| e.to_string())?;
    if let Some(s) = samples {
        planner.set_samples(s);
    }
    let n = estimate.vertex_count as usize;
    let top = (0..n)
        .map(|i| estimate.positions[3 * i + 2])
        .fold(f64::MIN, f64::max);
    let r = scene.world.ee_radius;
    let mut cycle_us = Vec::with_capacity(cycles);
    let (mut nx, mut m, mut candidates) = (0, 0, 0);
    for k in 0..cycles {
        // The EE over the dough, walking a small circle just above its top.
        let a = k as f64 * 0.7;
        let ee = [0.015 * a.cos(), 0.015 * a.sin(), top + r + 0.001];
        let input = PlanInput {
            time: 0.02 + k as f64 * scene.spec.planner.period,
            vertices: &estimate.positions[..3 * n],
            vertex_velocities: &estimate.velocities[..3 * n],
            ee,
            ee_velocity: [0.0; 3],
            latency: scene.spec.planner.budget,
        };
        let t = Instant::now();
        let result = planner
            .plan(&input, Budget::Iterations)
            .map_err(|e| e.to_string())?;
        cycle_us.push(t.elapsed().as_secs_f64() * 1e6);
        nx = result.nx;
        m = result.m;
        candidates = result.candidates.len();
    }
    let threads = scene.spec.planner.threads;
    Ok(json!({
        "scene": scene.path.display().to_string(),
        "cycles": cycles,
        "candidates": candidates,
        "threads": threads,
        "nx": nx,
        "m": m,
        "N": scene.spec.planner.horizon,
        "admm_iter": scene.spec.planner.admm_iter,
        "cycle_p50_us": percentile(&cycle_us, 0.5),
        "cycle_p99_us": percentile(&cycle_us, 0.99),
        "cycle_max_us": cycle_us.iter().copied().fold(0.0, f64::max),
        "rate_hz_p50": 1e6 / percentile(&cycle_us, 0.5),
    }))
}
