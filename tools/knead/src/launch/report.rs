//! The run report of `summary.json`, computed from the run's MCAP after the set has stopped
//! (so it judges what was recorded, not what a process believed): the task result by
//! `knead task judge` on the simulator's particles in the log ([`crate::judge_cmd`]), the
//! planner's cycle times, modes and missed budgets from `plan`, lost samples from the header
//! sequence numbers, the `knead latency` object, and the `realtime` object: the sim's
//! real-time factor and overruns (its own count from `sim/truth`, and the count the log's
//! `robot/state` stamps give against scene time, so the claim is checked), the planner's
//! deadline misses (plans whose cycle, `plan.solve_ns`, ran past `planner.budget`: late),
//! the cycles its deadline cut short (`planner_truncated`: status OVER_BUDGET, on time but
//! with fewer ADMM iterations or candidates) and missed periods; the launcher adds each
//! process's CPU share.
//!
//! The `task` object is the judge's (`task`, `reached`, `reached_at_s`, `metrics`, …); the
//! mean height of the network's top extreme points stays beside it as a diagnostic of the
//! network (`network_top_extreme_mm`), never as the result.

use std::path::Path;

use crate::stats::percentile;
use knead_blocks::{BlockKind, Header, Plan, SimTruth, from_bytes, plan::plan_status};
use knead_model::{Scene, scene_task::TaskKind};
use serde_json::{Value, json};

/// The report of `mcap` for `scene` (None: the launch file names no scene).
/// `planner_deadline`: the planner ran against a deadline (not `--lockstep`); without one,
/// `planner.over_budget` is null.
/// `sim_pace`: the sim's `--pace` when its launch arguments pace it (`--realtime`).
pub fn report(
    mcap: &Path,
    scene: Option<&Scene>,
    planner_deadline: bool,
    sim_pace: Option<f64>,
) -> Result<Value, String> {
    let mut truth_pacing: Vec<TruthPacing> = Vec::new();
    let mut first_truth: Option<Box<SimTruth>> = None;
    let mut last_truth: Option<Box<SimTruth>> = None;
    let mut solve_us: Vec<f64> = Vec::new();
    let mut over_budget = 0u64;
    let mut done_at: Option<f64> = None;
    // Camera sample → first bridge command using its plan: plan seq → origin stamp, and the
    // commands that carry a plan in their second input slot (the tick it arrived).
    let mut plan_origin: std::collections::BTreeMap<u64, u64> = Default::default();
    let mut first_use: Vec<(u64, u64)> = Vec::new();
    // robot/state (publish stamp, scene time): the sim's pacing as the log saw it.
    let mut states: Vec<(u64, i64)> = Vec::new();
    let mut plan_times: Vec<i64> = Vec::new();
    knead_log::read_blocks(mcap, |s| match s.kind {
        BlockKind::RobotState => {
            if let Some(h) = Header::read_from(s.body) {
                states.push((h.stamp_ns, h.scene_time_ns));
            }
        }
        BlockKind::RobotCommand => {
            if let Some(h) = Header::read_from(s.body)
                && h.inputs[1].seq != 0
            {
                first_use.push((h.inputs[1].seq, h.stamp_ns));
            }
        }
        BlockKind::SimTruth => {
            if let Some(t) = from_bytes::<SimTruth>(s.body) {
                truth_pacing.push(TruthPacing {
                    scene_time_ns: t.header.scene_time_ns,
                    pace: t.pace,
                    overruns: t.overruns,
                    slow_periods: t.slow_periods,
                    max_lag_ns: t.max_lag_ns,
                    realtime_factor: t.realtime_factor,
                });
                if first_truth.is_none() {
                    first_truth = Some(t.clone());
                }
                last_truth = Some(t);
            }
        }
        BlockKind::Plan => {
            if let Some(p) = from_bytes::<Plan>(s.body) {
                plan_origin.insert(p.header.seq, p.header.origin_stamp_ns);
                plan_times.push(p.header.scene_time_ns);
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
        "realtime": realtime_json(
            sim_pace,
            &truth_pacing,
            &states,
            &plan_times,
            scene.map(|s| s.spec.planner.period),
            planner_deadline.then_some(over_budget),
            // A miss: the cycle ran past its budget, so the plan came late.
            planner_deadline
                .then(|| scene.map(|s| s.spec.planner.budget * 1e6))
                .flatten()
                .map(|budget_us| solve_us.iter().filter(|us| **us > budget_us).count() as u64),
        ),
    }))
}

/// Splits samples at every point where scene time goes back (a restarted sim).
fn runs<T>(samples: &[T], scene: impl Fn(&T) -> i64) -> Vec<&[T]> {
    let mut out = Vec::new();
    let mut begin = 0;
    for i in 1..samples.len() {
        if scene(&samples[i]) < scene(&samples[i - 1]) {
            out.push(&samples[begin..i]);
            begin = i;
        }
    }
    if begin < samples.len() {
        out.push(&samples[begin..]);
    }
    out
}

/// Late `robot/state` samples by their stamps: (count, max lateness ns). In each run of the
/// sim (scene time restarting splits them), state n is due at the run's first state's stamp
/// + (its scene time − the first's) / `pace`. `pace` must be positive.
pub fn late_states(states: &[(u64, i64)], pace: f64) -> (u64, i64) {
    assert!(pace > 0.0, "pace {pace}: expected > 0");
    let mut late = 0;
    let mut max_lag = 0i64;
    for run in runs(states, |s| s.1) {
        let (stamp0, scene0) = run[0];
        for &(stamp, scene) in run {
            let due = stamp0 as f64 + (scene - scene0) as f64 / pace;
            let lag = stamp as f64 - due;
            if lag > 0.0 {
                late += 1;
                max_lag = max_lag.max(lag as i64);
            }
        }
    }
    (late, max_lag)
}

/// Planner periods with no plan: over consecutive plans' scene times (within one run of the
/// sim), the whole periods skipped between them.
fn missed_periods(plan_times: &[i64], period_s: f64) -> u64 {
    let period = period_s * 1e9;
    runs(plan_times, |t| *t)
        .iter()
        .flat_map(|run| run.windows(2))
        .map(|w| ((w[1] - w[0]) as f64 / period).round().max(1.0) as u64 - 1)
        .sum()
}

/// One `sim/truth`'s pacing figures.
#[derive(Debug, Clone, Copy)]
struct TruthPacing {
    scene_time_ns: i64,
    pace: f64,
    overruns: u64,
    slow_periods: u64,
    max_lag_ns: i64,
    realtime_factor: f64,
}

/// The `realtime` object (see the module docs). `pace`: the sim's pacing by its launch
/// arguments (`None`: unpaced); the sim's own counts are summed over its runs, each run's
/// last `sim/truth` covering the periods up to that frame.
fn realtime_json(
    pace: Option<f64>,
    truths: &[TruthPacing],
    states: &[(u64, i64)],
    plan_times: &[i64],
    planner_period: Option<f64>,
    truncated: Option<u64>,
    deadline_misses: Option<u64>,
) -> Value {
    let paced = pace.is_some_and(|p| p > 0.0);
    let state_runs = runs(states, |s| s.1);
    let periods: u64 = state_runs.iter().map(|r| r.len() as u64 - 1).sum();
    let (late, late_max) = match pace {
        Some(p) if p > 0.0 => late_states(states, p),
        _ => (0, 0),
    };
    let last: Vec<&TruthPacing> = runs(truths, |t| t.scene_time_ns)
        .iter()
        .filter_map(|r| r.last())
        .collect();
    let overruns: u64 = last.iter().map(|t| t.overruns).sum();
    let slow: u64 = last.iter().map(|t| t.slow_periods).sum();
    let covered: u64 = last
        .iter()
        .map(|t| (t.scene_time_ns / 1_000_000) as u64)
        .sum();
    let max_lag = last.iter().map(|t| t.max_lag_ns).max().unwrap_or(0);
    let fraction = |n: u64, of: u64| (of > 0).then(|| n as f64 / of as f64);
    json!({
        "paced": paced,
        "pace": pace.filter(|_| paced),
        "sim_reported_pace": truths.last().map(|t| t.pace),
        "realtime_factor": truths.last().map(|t| t.realtime_factor),
        "sim_periods": periods,
        "sim_overruns": paced.then_some(overruns),
        "sim_overrun_fraction": if paced { fraction(overruns, covered) } else { None },
        "sim_slow_periods": paced.then_some(slow),
        "sim_max_lag_ms": paced.then_some(max_lag as f64 * 1e-6),
        "sim_runs": state_runs.len(),
        "late_states_in_log": paced.then_some(late),
        "late_states_max_lag_ms": paced.then_some(late_max as f64 * 1e-6),
        "planner_plans": plan_times.len(),
        "planner_truncated": truncated,
        "planner_truncated_fraction": truncated.and_then(|n| fraction(n, plan_times.len() as u64)),
        "planner_deadline_misses": deadline_misses,
        "planner_deadline_miss_fraction": deadline_misses.and_then(|n| fraction(n, plan_times.len() as u64)),
        "planner_missed_periods": planner_period.map(|p| missed_periods(plan_times, p)),
    })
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
            Some(n) => format!("{n} cut short by the deadline"),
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
    let r = &v["realtime"];
    if r["paced"].as_bool() == Some(true) {
        println!(
            "real time (pace ×{}): sim overruns {} ({:.1} % of periods, {} slow; max lag {:.1} ms; the log's stamps: {} of {} late, max {:.1} ms); planner deadline misses {} of {} plans ({} cut short by the deadline), {} periods without a plan",
            r["pace"].as_f64().unwrap_or(0.0),
            r["sim_overruns"],
            r["sim_overrun_fraction"].as_f64().unwrap_or(0.0) * 100.0,
            r["sim_slow_periods"],
            r["sim_max_lag_ms"].as_f64().unwrap_or(0.0),
            r["late_states_in_log"],
            r["sim_periods"],
            r["late_states_max_lag_ms"].as_f64().unwrap_or(0.0),
            r["planner_deadline_misses"],
            r["planner_plans"],
            r["planner_truncated"],
            r["planner_missed_periods"]
        );
    }
    if let Some(shares) = r["cpu_share"].as_object() {
        let list: Vec<String> = shares
            .iter()
            .map(|(k, s)| format!("{k} {:.0} %", s.as_f64().unwrap_or(0.0) * 100.0))
            .collect();
        println!("CPU share of one core: {}", list.join(", "));
    }
}

#[cfg(test)]
mod tests {
    use super::{late_states, missed_periods};

    const MS: u64 = 1_000_000;

    #[test]
    fn a_state_after_its_wall_time_is_late_by_the_difference() {
        // Scene 0, 1, 2, 3 ms published at 0, 0.9, 2.5, 2.9 ms: only the third is late, by
        // 0.5 ms.
        let states = [
            (10 * MS, 0),
            (10 * MS + 900_000, MS as i64),
            (10 * MS + 2_500_000, 2 * MS as i64),
            (10 * MS + 2_900_000, 3 * MS as i64),
        ];
        assert_eq!(late_states(&states, 1.0), (1, 500_000));
        // Twice as fast: due at 0, 0.5, 1, 1.5 ms: all but the first are late.
        assert_eq!(late_states(&states, 2.0), (3, 1_500_000));
        assert_eq!(late_states(&[], 1.0), (0, 0));
        // A restarted sim (scene time back to 0) starts a new reference: on time again.
        let restarted = [
            states[0],
            states[1],
            (50 * MS, 0),
            (50 * MS + 900_000, MS as i64),
        ];
        assert_eq!(late_states(&restarted, 1.0), (0, 0));
    }

    #[test]
    fn periods_without_a_plan_are_the_whole_periods_skipped() {
        let p = 50 * MS as i64;
        // Plans at 0, 50, 150, 160 (a late one, not a skip) and 300 ms of scene time.
        assert_eq!(
            missed_periods(&[0, p, 3 * p, 3 * p + p / 5, 6 * p], 0.05),
            3
        );
        assert_eq!(missed_periods(&[0], 0.05), 0);
        // Across a restart nothing counts as skipped.
        assert_eq!(missed_periods(&[0, p, 0, p], 0.05), 0);
    }
}
