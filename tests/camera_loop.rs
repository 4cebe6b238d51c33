//! The same loop, sim or hardware: the shipped real-time set (`shared/launch/sim.toml`) with
//! the sim's own camera off (`--camera external`) and knead-camera on the software device in
//! its place, rendering the sim's particles and the EE sphere into z16 frames and running its
//! real pipeline (deprojection, extrinsics, crop, table-plane fit, sphere removal). The
//! estimator and planner run unchanged; nothing is lost; the estimates follow the truth; the
//! task judge applies to the run.

use std::collections::BTreeMap;
use std::path::Path;

use knead_blocks::{
    BlockKind, DeformableState, PointCloud, SimTruth, from_bytes,
    perception::{cloud_mode, deformable_flags},
};
use knead_tests::{TestBus, launch_summary, shipped_launch, workspace_root};

/// sim.toml at `pace`, its run folder in `dir`; with `external`, knead-camera feeds
/// camera/points in place of the sim's own depth camera.
fn camera_set(dir: &Path, pace: f64, external: bool) -> std::path::PathBuf {
    let root = workspace_root();
    let mut text = shipped_launch("sim.toml", &dir.join("run"));
    if !external {
        let from = "\"--realtime\",";
        assert!(text.contains(from));
        let path = dir.join("sim-set.toml");
        std::fs::write(
            &path,
            text.replace(from, &format!("\"--realtime\", \"--pace\", \"{pace}\",")),
        )
        .unwrap();
        return path;
    }
    for (from, to) in [
        (
            "\"--camera\", \"depth\"",
            "\"--camera\", \"external\"".to_string(),
        ),
        // The sim no longer makes camera/points: knead-camera does, from the sim's particles.
        (
            "ready_services = [\"robot/state\", \"camera/points\"]",
            "ready_services = [\"robot/state\"]".to_string(),
        ),
        (
            "\"--realtime\",",
            format!("\"--realtime\", \"--pace\", \"{pace}\","),
        ),
    ] {
        assert!(text.contains(from), "sim.toml: `{from}` not found");
        text = text.replace(from, &to);
    }
    text.push_str(&format!(
        r#"
[[process]]
name = "camera"
binary = "{camera}"
args = ["--scene", "{{scene}}", "--source", "sim", "--extrinsics", "{extrinsics}",
        "--stats-json", "{{run_dir}}/camera.json"]
after = ["sim"]
ready_services = ["camera/points"]
"#,
        camera = root.join("services/camera/knead-camera").display(),
        extrinsics = root.join("services/camera/sim-camera.toml").display(),
    ));
    let path = dir.join("camera-set.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// What one run of the set showed.
struct Run {
    summary: serde_json::Value,
    clouds: usize,
    depth: usize,
    frames: usize,
    estimates: usize,
    flagged: usize,
    plans: usize,
    armed_ticks: usize,
    median: f64,
    p90: f64,
}

fn run(external: bool) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let launch = camera_set(dir.path(), 0.5, external);
    let bus = TestBus::new(if external { "camloop" } else { "simloop" });
    let s = launch_summary(&launch, &dir.path().join("run"), 6.0, &bus);
    for p in s["launch"]["processes"].as_array().unwrap() {
        assert_eq!(p["exit"], "exit 0", "{p}");
    }
    assert_eq!(s["log"]["complete"], true);
    assert_eq!(s["log"]["lost_samples"], 0, "{}", s["log"]);

    let mcap = dir.path().join("run/run.mcap");
    let mut clouds = 0usize;
    let mut depth = 0usize;
    let mut truths: BTreeMap<i64, Box<SimTruth>> = BTreeMap::new();
    let mut estimates: Vec<Box<DeformableState>> = Vec::new();
    let mut plans = 0usize;
    let mut armed_ticks = 0usize;
    knead_log::read_blocks(&mcap, |m| match m.kind {
        BlockKind::PointCloud => {
            if let Some(c) = from_bytes::<PointCloud>(m.body) {
                clouds += 1;
                depth += (c.mode == cloud_mode::DEPTH) as usize;
            }
        }
        BlockKind::SimTruth => {
            if let Some(t) = from_bytes::<SimTruth>(m.body) {
                truths.insert(t.header.scene_time_ns, t);
            }
        }
        BlockKind::DeformableState => {
            if let Some(e) = from_bytes::<DeformableState>(m.body) {
                estimates.push(e);
            }
        }
        BlockKind::Plan => plans += 1,
        BlockKind::BridgeStatus => {
            if let Some(b) = from_bytes::<knead_blocks::BridgeStatus>(m.body) {
                armed_ticks += (b.mode == knead_blocks::status::bridge_mode::ARMED) as usize;
            }
        }
        _ => {}
    })
    .unwrap();
    // camera/points came from knead-camera only: depth frames, about one per sim frame.
    assert!(
        clouds > 0 && depth == clouds,
        "{depth} of {clouds} clouds are depth"
    );
    assert!(
        clouds as f64 >= 0.8 * truths.len() as f64,
        "{clouds} camera frames for {} sim frames",
        truths.len()
    );
    // The estimates follow the truth: each unflagged estimate's visible vertices against the
    // sim's extremes at the same scene time.
    let mut errors = Vec::new();
    let bad = deformable_flags::TOO_FEW_POINTS | deformable_flags::UNMASKED;
    let mut flagged = 0usize;
    for e in &estimates {
        if e.flags & bad != 0 {
            flagged += 1;
            continue;
        }
        let Some(t) = truths.get(&e.header.scene_time_ns) else {
            continue;
        };
        for v in 0..e.vertex_count as usize {
            if e.occluded & (1 << v) != 0 {
                continue;
            }
            let d: f64 = (0..3)
                .map(|k| (e.positions[3 * v + k] - t.extreme_points[3 * v + k]).powi(2))
                .sum::<f64>()
                .sqrt();
            errors.push(d);
        }
    }
    assert!(!errors.is_empty(), "no estimate matched a truth frame");
    errors.sort_by(f64::total_cmp);
    Run {
        clouds,
        depth,
        frames: truths.len(),
        estimates: estimates.len(),
        flagged,
        plans,
        armed_ticks,
        median: errors[errors.len() / 2],
        p90: errors[errors.len() * 9 / 10],
        summary: s,
    }
}

#[test]
fn knead_camera_on_the_software_device_feeds_the_closed_loop_against_the_sim() {
    let sim_camera = run(false);
    let knead_camera = run(true);
    for (name, r) in [("sim camera", &sim_camera), ("knead-camera", &knead_camera)] {
        eprintln!(
            "{name}: {} clouds for {} sim frames, {} estimates ({} flagged), vertex error median {:.2} mm, p90 {:.2} mm",
            r.clouds,
            r.frames,
            r.estimates,
            r.flagged,
            r.median * 1e3,
            r.p90 * 1e3
        );
    }
    let r = &knead_camera;
    // camera/points came from knead-camera only: depth frames (`run` checks their share).
    assert!(
        r.clouds > 0 && r.depth == r.clouds,
        "{} of {} clouds are depth",
        r.depth,
        r.clouds
    );
    // The loop closed on them: plans were made and the bridge followed them.
    assert!(r.plans > 0, "no plan from knead-camera's frames");
    assert!(r.armed_ticks > 0, "the bridge never followed a plan");
    // A flag here is a frame without an EE pose near it (UNMASKED) or nearly empty: a
    // descheduled camera may cause a few, the loop must not live on them.
    assert!(
        r.flagged * 10 <= r.estimates,
        "{} of {} flagged",
        r.flagged,
        r.estimates
    );
    // The estimator cannot tell the cameras apart: its error on knead-camera's frames is the
    // error on the sim's own depth camera, within 1.5 mm.
    assert!(
        r.median <= sim_camera.median + 0.0015,
        "median vertex error {:.2} mm against {:.2} mm with the sim's camera",
        r.median * 1e3,
        sim_camera.median * 1e3
    );
    // The judge applies: a verdict on the sim's truth, every frame of it in the log, its
    // surface measures finite numbers.
    let task = &r.summary["task"];
    assert!(task.is_object(), "no task verdict: {}", r.summary);
    assert!(task["reached"].is_boolean(), "{task}");
    assert!(task["frames"].as_u64().is_some_and(|n| n > 0), "{task}");
    assert_eq!(task["missing_frames"].as_u64(), Some(0), "{task}");
    let metrics = task["metrics"].as_object().expect("task.metrics");
    assert!(
        !metrics.is_empty()
            && metrics
                .values()
                .all(|v| !v.is_number() || v.as_f64().is_some_and(f64::is_finite)),
        "{task}"
    );
}

/// The camera dies mid-run (SIGKILL: a vanished device or a crashed service looks the same
/// downstream): the estimator republishes its last estimate flagged STALE_INPUT, the planner
/// plans on none of them, and the bridge holds on its stale plan; the run goes on and the
/// log is complete.
#[test]
fn a_silent_camera_is_flagged_by_the_estimator_and_the_bridge_holds() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    use knead_blocks::{BridgeStatus, Plan, status::bridge_mode, status::hold_reason};
    use knead_tests::{Guarded, workspace_bin};

    let dir = tempfile::tempdir().unwrap();
    let launch = camera_set(dir.path(), 0.5, true);
    let text = std::fs::read_to_string(&launch).unwrap().replace(
        "ready_services = [\"camera/points\"]",
        "ready_services = [\"camera/points\"]\nrequired = false",
    );
    std::fs::write(&launch, text).unwrap();
    let bus = TestBus::new("camdie");
    let mut set = Guarded::spawn(
        Command::new(workspace_bin("knead"))
            .arg("launch")
            .arg(&launch)
            .args(["--duration", "10s"])
            .env(knead_bus::PREFIX_ENV, &bus.prefix)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    );
    let stderr = set.0.stderr.take().unwrap();
    let mut lines = std::io::BufReader::new(stderr).lines();
    let pid: i32 = lines
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| {
            l.strip_prefix("knead launch: started camera (pid ")?
                .strip_suffix(')')?
                .parse()
                .ok()
        })
        .expect("the camera started");
    let log: std::sync::Arc<std::sync::Mutex<Vec<String>>> = Default::default();
    let sink = log.clone();
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            sink.lock().unwrap().push(l);
        }
    });
    // About 3 s of scene time with the camera (6 s of wall time at pace 0.5), then silence.
    std::thread::sleep(Duration::from_secs(8));
    // SAFETY: a signal to the launcher's child, our grandchild.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let start = Instant::now();
    let status = loop {
        if let Some(s) = set.wait_timeout(Duration::from_millis(200)) {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the set did not end"
        );
    };
    let stderr = log.lock().unwrap().join("\n");
    assert!(
        stderr.contains("knead-estimator: no camera/points for"),
        "{stderr}"
    );
    let _ = status;

    let mcap = dir.path().join("run/run.mcap");
    let mut last_cloud_ns = 0i64;
    let mut last_cloud_stamp = 0u64;
    let mut stale_seqs = std::collections::HashSet::new();
    let mut stale_after_cloud = 0usize;
    let mut plan_inputs = Vec::new();
    let mut plans_after = Vec::new();
    let mut holds_after = Vec::new();
    let mut armed_before = false;
    knead_log::read_blocks(&mcap, |m| match m.kind {
        BlockKind::PointCloud => {
            if let Some(c) = from_bytes::<PointCloud>(m.body) {
                last_cloud_ns = last_cloud_ns.max(c.header.scene_time_ns);
                last_cloud_stamp = last_cloud_stamp.max(c.header.stamp_ns);
            }
        }
        BlockKind::DeformableState => {
            if let Some(e) = from_bytes::<DeformableState>(m.body)
                && e.flags & deformable_flags::STALE_INPUT != 0
            {
                stale_seqs.insert(e.header.seq);
                // Published (wall clock) after the camera's last cloud: the silence, not
                // an earlier flag.
                if e.header.stamp_ns > last_cloud_stamp {
                    stale_after_cloud += 1;
                }
            }
        }
        BlockKind::Plan => {
            if let Some(p) = from_bytes::<Plan>(m.body) {
                plans_after.push(p.header.scene_time_ns);
                plan_inputs.push(p.header.inputs[0].seq);
            }
        }
        BlockKind::BridgeStatus => {
            if let Some(s) = from_bytes::<BridgeStatus>(m.body) {
                if s.mode == bridge_mode::ARMED {
                    armed_before = true;
                }
                if s.mode == bridge_mode::HOLD {
                    holds_after.push((s.header.scene_time_ns, s.hold_reason));
                }
            }
        }
        _ => {}
    })
    .unwrap();
    assert!(
        last_cloud_ns > 1_000_000_000,
        "the camera ran: last frame at {last_cloud_ns} ns"
    );
    assert!(
        armed_before,
        "the bridge followed plans while the camera ran"
    );
    assert!(
        stale_after_cloud > 0,
        "no STALE_INPUT estimate after the camera died"
    );
    // No plan from the silence. A republished estimate keeps its scene time, so a plan's
    // stamp cannot tell: its input can. No plan stands on a STALE_INPUT estimate, and the
    // planner counted the ones it refused.
    let on_stale = plan_inputs
        .iter()
        .filter(|s| stale_seqs.contains(s))
        .count();
    assert_eq!(
        on_stale, 0,
        "{on_stale} plans made from STALE_INPUT estimates"
    );
    let planner: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("run/planner.json")).expect("planner.json"),
    )
    .unwrap();
    // The planner's period gate would also pass over a republication (its scene time is
    // old): the count of STALE_INPUT refusals shows the flag itself was read.
    let refused = planner["no_plan"]["stale_input"]
        .as_u64()
        .expect("no_plan.stale_input");
    assert!(
        refused > 0,
        "the planner refused no STALE_INPUT estimate; {stale_after_cloud} were published after the camera died"
    );
    let late_plans = plans_after.iter().filter(|t| **t > last_cloud_ns).count();
    assert_eq!(late_plans, 0, "plans stamped after the last camera frame");
    // The bridge holds on its stale plan after the last frame.
    let hold = holds_after
        .iter()
        .find(|(t, _)| *t > last_cloud_ns)
        .expect("the bridge never held after the camera died");
    assert_eq!(hold.1, hold_reason::STALE_PLAN, "{hold:?}");
}
