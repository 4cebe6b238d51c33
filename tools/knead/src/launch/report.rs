//! The run report of `summary.json`, computed from the run's MCAP after the set has stopped
//! (so it judges what was recorded, not what a process believed): the task result on
//! `sim/truth`, the planner's solve times and missed budgets from `plan`, lost samples from
//! the header sequence numbers, the `knead latency` object, and the sim's real-time factor.
//!
//! Task result: for flatten the error is the final mean height of the top extreme points
//! minus the target (the mean top-surface height, highest 10% of particles, beside it), and
//! the plastic set is the top-extreme height lost between the first frame and the last
//! (the EE has retreated by then when the task completed); for push the error is the
//! centroid's distance to the target. `reached` means |error| ≤ tolerance at the end.

use std::path::Path;

use crate::stats::percentile;
use knead_blocks::{BlockKind, Plan, SimTruth, from_bytes, plan::plan_status};
use knead_model::{Scene, scene_task::TaskKind};
use serde_json::{Value, json};

/// The report of `mcap` for `scene` (None: the launch file names no scene).
pub fn report(mcap: &Path, scene: Option<&Scene>) -> Result<Value, String> {
    let mut first_truth: Option<Box<SimTruth>> = None;
    let mut last_truth: Option<Box<SimTruth>> = None;
    let mut solve_us: Vec<f64> = Vec::new();
    let mut over_budget = 0u64;
    let mut done_at: Option<f64> = None;
    // Camera sample → first bridge command using its plan: plan seq → origin stamp, and the
    // commands that carry a plan in their second input slot (the tick it arrived).
    let mut plan_origin: std::collections::BTreeMap<u64, u64> = Default::default();
    let mut first_use: Vec<(u64, u64)> = Vec::new();
    knead_log::read_blocks(mcap, |s| match s.kind {
        BlockKind::RobotCommand => {
            if let Some(h) = knead_blocks::Header::read_from(s.body)
                && h.inputs[1].seq != 0
            {
                first_use.push((h.inputs[1].seq, h.stamp_ns));
            }
        }
        BlockKind::SimTruth => {
            if let Some(t) = from_bytes::<SimTruth>(s.body) {
                if first_truth.is_none() {
                    first_truth = Some(t.clone());
                }
                last_truth = Some(t);
            }
        }
        BlockKind::Plan => {
            if let Some(p) = from_bytes::<Plan>(s.body) {
                plan_origin.insert(p.header.seq, p.header.origin_stamp_ns);
                solve_us.push(p.solve_ns as f64 * 1e-3);
                over_budget += u64::from(p.status == plan_status::OVER_BUDGET);
                if p.phase == knead_blocks::plan::plan_phase::DONE && done_at.is_none() {
                    done_at = Some(p.header.scene_time_ns as f64 * 1e-9);
                }
            }
        }
        _ => {}
    })
    .map_err(|e| format!("{}: {e}", mcap.display()))?;
    solve_us.sort_by(f64::total_cmp);
    let mut e2e: Vec<f64> = first_use
        .iter()
        .filter_map(|(seq, stamp)| {
            let origin = *plan_origin.get(seq)?;
            (origin > 0 && *stamp >= origin).then(|| (stamp - origin) as f64 * 1e-3)
        })
        .collect();
    e2e.sort_by(f64::total_cmp);
    let log = knead_log::check(mcap).map_err(|e| format!("{}: {e}", mcap.display()))?;
    let lost: u64 = log.topics.values().map(|t| t.gaps).sum();
    let mut latency = crate::latency_cmd::measure(mcap)?;
    let latency = crate::latency_cmd::to_json(&mut latency, 1000.0);
    let task = match (
        scene.and_then(|s| s.task.as_ref()),
        &first_truth,
        &last_truth,
    ) {
        (Some(task), Some(first), Some(last)) => {
            let (error, extra) = match task.kind {
                TaskKind::Flatten => (
                    last.top_extreme_height - task.target_height,
                    json!({
                        "target_height_mm": task.target_height * 1e3,
                        "top_extreme_height_mm": last.top_extreme_height * 1e3,
                        "top_surface_height_mm": last.top_surface_height * 1e3,
                        "start_top_extreme_height_mm": first.top_extreme_height * 1e3,
                    }),
                ),
                TaskKind::Push => {
                    let (dx, dy) = (
                        last.centroid[0] - task.target[0],
                        last.centroid[1] - task.target[1],
                    );
                    (
                        (dx * dx + dy * dy).sqrt(),
                        json!({
                            "target_mm": [task.target[0] * 1e3, task.target[1] * 1e3],
                            "centroid_mm": [last.centroid[0] * 1e3, last.centroid[1] * 1e3],
                            "start_centroid_mm": [first.centroid[0] * 1e3, first.centroid[1] * 1e3],
                        }),
                    )
                }
            };
            let plastic_set = first.top_extreme_height - last.top_extreme_height;
            json!({
                "name": task.kind.name(),
                "reached": error.abs() <= task.tolerance,
                "final_error_mm": error * 1e3,
                "tolerance_mm": task.tolerance * 1e3,
                "plastic_set_mm": plastic_set * 1e3,
                "done_at_s": done_at,
                "ended_at_s": last.header.scene_time_ns as f64 * 1e-9,
                "details": extra,
            })
        }
        _ => Value::Null,
    };
    Ok(json!({
        "task": task,
        "planner": {
            "solves": solve_us.len(),
            "median_us": percentile(&solve_us, 0.5),
            "p99_us": percentile(&solve_us, 0.99),
            "over_budget": over_budget,
        },
        "log": {
            "path": mcap.display().to_string(),
            "lost_samples": lost,
            "complete": log.ok(),
        },
        "latency": latency,
        "camera_to_command_us": {
            "p50": percentile(&e2e, 0.5),
            "p99": percentile(&e2e, 0.99),
            "count": e2e.len(),
        },
        "realtime_factor": last_truth.as_ref().map(|t| t.realtime_factor),
    }))
}

/// Prints the report's headline lines.
pub fn print(v: &Value) {
    let t = &v["task"];
    if !t.is_null() {
        println!(
            "\ntask {}: {} — final error {:+.2} mm (tolerance {:.1} mm), plastic set {:.2} mm{}",
            t["name"].as_str().unwrap_or("?"),
            if t["reached"].as_bool() == Some(true) {
                "reached"
            } else {
                "NOT reached"
            },
            t["final_error_mm"].as_f64().unwrap_or(f64::NAN),
            t["tolerance_mm"].as_f64().unwrap_or(f64::NAN),
            t["plastic_set_mm"].as_f64().unwrap_or(f64::NAN),
            match t["done_at_s"].as_f64() {
                Some(d) => format!(", done (retreated) at {d:.2} s"),
                None => ", never retreated (not done at the end)".to_string(),
            }
        );
        if let Some(s) = t["details"]["top_surface_height_mm"].as_f64() {
            println!("  top surface (highest 10% of particles): {s:.2} mm");
        }
    }
    let p = &v["planner"];
    println!(
        "planner: {} solves, median {:.0} µs, p99 {:.0} µs, {} over budget",
        p["solves"],
        p["median_us"].as_f64().unwrap_or(0.0),
        p["p99_us"].as_f64().unwrap_or(0.0),
        p["over_budget"]
    );
    println!(
        "camera sample -> first bridge command on its plan: p50 {:.0} µs, p99 {:.0} µs ({} plans)",
        v["camera_to_command_us"]["p50"].as_f64().unwrap_or(0.0),
        v["camera_to_command_us"]["p99"].as_f64().unwrap_or(0.0),
        v["camera_to_command_us"]["count"]
    );
    println!(
        "lost samples: {}; real-time factor {}",
        v["log"]["lost_samples"],
        v["realtime_factor"]
            .as_f64()
            .map_or("n/a".to_string(), |r| format!("{r:.2}"))
    );
}
