//! The run report of `summary.json`, computed from the run's MCAP after the set has stopped
//! (so it judges what was recorded, not what a process believed): the task result by
//! `knead task judge` on the simulator's particles in the log ([`crate::judge_cmd`]), the
//! planner's cycle times, modes and missed budgets from `plan`, lost samples from the header
//! sequence numbers, the `knead latency` object, and the sim's real-time factor.
//!
//! The `task` object is the judge's (`task`, `reached`, `reached_at_s`, `metrics`, …); the
//! mean height of the network's top extreme points stays beside it as a diagnostic of the
//! network (`network_top_extreme_mm`), never as the result.

use std::path::Path;

use crate::stats::percentile;
use knead_blocks::{BlockKind, Plan, SimTruth, from_bytes, plan::plan_status};
use knead_model::{Scene, scene_task::TaskKind};
use serde_json::{Value, json};

/// The report of `mcap` for `scene` (None: the launch file names no scene).
/// `planner_deadline`: the planner ran against a deadline (not `--lockstep`); without one,
/// `planner.over_budget` is null.
pub fn report(mcap: &Path, scene: Option<&Scene>, planner_deadline: bool) -> Result<Value, String> {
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
    let task = match scene.and_then(|s| s.task.as_ref()) {
        Some(task) => {
            let judged = crate::judge_cmd::judge_log(mcap, scene.map(|s| s.path.as_path()))?;
            let verdict = judged
                .judge
                .verdict()
                .ok_or_else(|| format!("{}: no particle frame to judge", mcap.display()))?;
            let mut v = crate::judge_cmd::verdict_json(&verdict, judged.missing_frames);
            if let Value::Object(m) = &mut v {
                m.insert("tolerance_mm".into(), json!(task.tolerance * 1e3));
                m.insert(
                    "target".into(),
                    match task.kind {
                        TaskKind::Flatten => json!({"height_mm": task.target_height * 1e3}),
                        TaskKind::Push => {
                            json!({"xy_mm": [task.target[0] * 1e3, task.target[1] * 1e3]})
                        }
                    },
                );
                m.insert("done_at_s".into(), json!(done_at));
                m.insert(
                    "network_top_extreme_mm".into(),
                    json!({
                        "start": first_truth.as_ref().map(|t| t.top_extreme_height * 1e3),
                        "end": last_truth.as_ref().map(|t| t.top_extreme_height * 1e3),
                    }),
                );
            }
            v
        }
        None => Value::Null,
    };
    Ok(json!({
        "task": task,
        "planner": {
            "solves": solve_us.len(),
            "median_us": percentile(&solve_us, 0.5),
            "p99_us": percentile(&solve_us, 0.99),
            "over_budget": planner_deadline.then_some(over_budget),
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
        println!();
        crate::judge_cmd::print(t);
        match t["done_at_s"].as_f64() {
            Some(d) => {
                println!("  the planner retreated at {d:.2} s (its estimate said the task held)")
            }
            None => {
                println!("  the planner never retreated (its estimate never said the task held)")
            }
        }
    }
    let p = &v["planner"];
    println!(
        "planner: {} solves, median {:.0} µs, p99 {:.0} µs, {}",
        p["solves"],
        p["median_us"].as_f64().unwrap_or(0.0),
        p["p99_us"].as_f64().unwrap_or(0.0),
        match p["over_budget"].as_u64() {
            Some(n) => format!("{n} over budget"),
            None => "no deadline (lockstep)".to_string(),
        }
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
