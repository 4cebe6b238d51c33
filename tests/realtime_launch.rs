//! The shipped real-time set (`shared/launch/sim.toml`: the sim paced to the wall clock, the
//! depth camera, the planner against its deadline) under `knead launch`, with the sim held to
//! 50 scene seconds per wall second so that no machine keeps up: the run must end normally at
//! its duration, lose no sample, and *report* its overruns — the sim's own count and the late
//! `robot/state` stamps the log shows — with the planner's deadline misses and each process's
//! CPU share. And the lockstep set (`sim-lockstep.toml`) must not claim any of it.

use std::path::Path;

use knead_blocks::{BlockKind, PointCloud, from_bytes, perception::cloud_mode};
use knead_tests::{TestBus, launch_summary, shipped_launch};

/// `file` from shared/launch with its run folder in `dir`, the scene by absolute path and
/// `sim_extra` appended to the sim's arguments; the summary.json of a `seconds` run.
fn run_shipped(file: &str, dir: &Path, sim_extra: &str, seconds: f64) -> serde_json::Value {
    let mut text = shipped_launch(file, &dir.join("run"));
    if !sim_extra.is_empty() {
        let marker = "\"--realtime\",";
        assert!(text.contains(marker), "{file}: the sim is not paced");
        text = text.replace(marker, &format!("{marker} {sim_extra},"));
    }
    let launch = dir.join(file);
    std::fs::write(&launch, text).unwrap();
    let bus = TestBus::new(&format!("rt{}", file.len()));
    launch_summary(&launch, &dir.join("run"), seconds, &bus)
}

#[test]
fn a_realtime_launch_that_cannot_keep_up_reports_its_overruns() {
    let dir = tempfile::tempdir().unwrap();
    let s = run_shipped("sim.toml", dir.path(), r#""--pace", "50""#, 1.0);
    assert!(
        s["launch"]["ended_by"]
            .as_str()
            .unwrap()
            .contains("duration"),
        "{}",
        s["launch"]
    );
    for p in s["launch"]["processes"].as_array().unwrap() {
        assert_eq!(p["exit"], "exit 0", "{p}");
    }
    assert_eq!(s["log"]["complete"], true);
    assert_eq!(
        s["log"]["lost_samples"], 0,
        "a late sim must not lose samples"
    );
    let r = &s["realtime"];
    assert_eq!(r["paced"], true, "{r}");
    assert_eq!(r["pace"], 50.0);
    let periods = r["sim_periods"].as_u64().unwrap();
    assert!(periods >= 990, "{r}");
    assert_eq!(
        r["sim_reported_pace"], 50.0,
        "sim/truth carries the pace: {r}"
    );
    // Each 1 ms of scene time had 20 µs of wall time, a tenth or less of what one MPM period
    // takes on any machine: (nearly) every period is late, by the sim's own count and,
    // independently, by the log's robot/state stamps against scene time.
    let overruns = r["sim_overruns"].as_u64().unwrap();
    let fraction = r["sim_overrun_fraction"].as_f64().unwrap();
    assert!(fraction > 0.9 && fraction <= 1.0, "{r}");
    let late = r["late_states_in_log"].as_u64().unwrap();
    assert!(late as f64 > 0.9 * periods as f64, "{r}");
    assert!(r["sim_slow_periods"].as_u64().unwrap() > 0, "{r}");
    assert!(r["sim_max_lag_ms"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["late_states_max_lag_ms"].as_f64().unwrap() > 0.0, "{r}");
    let rtf = r["realtime_factor"].as_f64().unwrap();
    assert!(rtf.is_finite() && rtf > 0.0 && rtf < 50.0, "{r}");
    // The planner ran against its deadline: its misses are counted (a number, not the null
    // of a lockstep run).
    assert!(r["planner_deadline_misses"].is_u64(), "{r}");
    assert!(r["planner_truncated"].is_u64(), "{r}");
    assert!(r["planner_missed_periods"].is_u64(), "{r}");
    let shares = r["cpu_share"].as_object().unwrap();
    for name in ["recorder", "estimator", "planner", "bridge", "sim"] {
        let share = shares[name].as_f64().unwrap();
        assert!(share.is_finite() && share >= 0.0, "{name}: {share}");
    }
    assert!(shares["sim"].as_f64().unwrap() > 0.0, "{r}");
    // The shipped set runs the depth camera, at the scene's real-time resolution.
    let (mut depth, mut frames) = (0, 0);
    let mut particles = std::collections::BTreeSet::new();
    knead_log::read_blocks(&dir.path().join("run/run.mcap"), |b| {
        let Some(c) = from_bytes::<PointCloud>(b.body) else {
            return;
        };
        match b.kind {
            BlockKind::PointCloud => {
                frames += 1;
                depth += u64::from(c.mode == cloud_mode::DEPTH);
            }
            BlockKind::SimParticles => {
                particles.insert(c.count);
            }
            _ => {}
        }
    })
    .unwrap();
    assert!(
        frames > 0 && depth == frames,
        "camera/points: {depth} of {frames} frames from the depth camera"
    );
    assert_eq!(
        particles,
        [1152].into(),
        "sim/particles: mpm.realtime_dx 10 mm"
    );
    // The sim's own statistics file says the same as sim/truth's last count or more (the
    // last frame is published before the run's final periods).
    let sim: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/sim.json")).unwrap())
            .unwrap();
    assert!(sim["overruns"].as_u64().unwrap() >= overruns, "{sim}");
}

#[test]
fn a_lockstep_launch_claims_no_pacing() {
    let dir = tempfile::tempdir().unwrap();
    let s = run_shipped("sim-lockstep.toml", dir.path(), "", 0.5);
    let r = &s["realtime"];
    assert_eq!(r["paced"], false, "{r}");
    assert!(r["sim_overruns"].is_null(), "{r}");
    assert!(r["late_states_in_log"].is_null(), "{r}");
    assert!(
        r["planner_deadline_misses"].is_null(),
        "lockstep has no deadline: {r}"
    );
    assert!(r["cpu_share"]["sim"].as_f64().unwrap() > 0.0, "{r}");
}
