//! The main job end to end: sim, estimator, planner, bridge and recorder as separate
//! processes under `knead launch`, in lockstep, on the default scenes — flatten the 4 cm
//! block to 2.5 cm, push it 4 cm — judged on the MPM truth in the recorded MCAP; the pruned
//! contacts checked against that truth; a lockstep replay into a fresh planner reproduces
//! the recorded plans bit for bit; a slow target ends at the duration as "not reached"; an
//! unreachable one is refused at load.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use knead_blocks::{BlockKind, Plan, SimTruth, capacity::MAX_VERTICES, from_bytes};
use knead_bus::PREFIX_ENV;
use knead_tests::{Guarded, SimSet, TestBus, workspace_bin, workspace_root};

/// The simulated set of shared/launch/sim.toml, every binary by absolute path, the run
/// folder in `dir`.
fn launch_file(dir: &Path, scene: &Path) -> PathBuf {
    SimSet {
        name: "closed-loop",
        scene,
        run_dir: &dir.join("run"),
        recorder_args: r#""--out", "{run_dir}/run.mcap", "--scene", "{scene}", "--quiet""#,
        recorder_policy: "required = true",
        planner_policy: "",
        bridge_policy: "",
        sim_policy: "",
        sim_lockstep_timeout_ms: 2000,
    }
    .write(&dir.join("closed_loop.toml"))
}

/// Runs the set for `seconds` of scene time; the summary.json.
fn run_set(bus: &TestBus, dir: &Path, scene: &Path, seconds: f64) -> serde_json::Value {
    let out = Command::new(workspace_bin("knead"))
        .arg("launch")
        .arg(launch_file(dir, scene))
        .args(["--duration", &format!("{seconds}s"), "--json"])
        .env(PREFIX_ENV, &bus.prefix)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "launch failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("run/summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn truths(mcap: &Path) -> Vec<SimTruth> {
    let mut v = Vec::new();
    knead_log::read_blocks(mcap, |s| {
        if s.kind == BlockKind::SimTruth {
            v.push(*from_bytes::<SimTruth>(s.body).unwrap());
        }
    })
    .unwrap();
    v
}

fn plans(mcap: &Path) -> Vec<Box<Plan>> {
    let mut v = Vec::new();
    knead_log::read_blocks(mcap, |s| {
        if s.kind == BlockKind::Plan {
            v.push(from_bytes::<Plan>(s.body).unwrap());
        }
    })
    .unwrap();
    v
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// No contact the planner pruned closes within its horizon, judged on the truth: every
/// pruned EE–vertex pair keeps a positive gap between the truth's EE sphere and the truth's
/// extreme point, and every pruned table pair stays above the table.
fn check_pruning(mcap: &Path, radius: f64, horizon_ns: i64) -> (usize, usize) {
    let truth = truths(mcap);
    let plans = plans(mcap);
    let (mut pruned, mut checked) = (0, 0);
    for p in &plans {
        let kept = |bit: usize| p.contacts_kept[bit / 64] >> (bit % 64) & 1 == 1;
        let t0 = p.header.scene_time_ns;
        for t in truth
            .iter()
            .filter(|t| t.header.scene_time_ns > t0 && t.header.scene_time_ns <= t0 + horizon_ns)
        {
            for i in 0..t.vertex_count as usize {
                let v = &t.extreme_points[3 * i..3 * i + 3];
                if !kept(i) {
                    pruned += 1;
                    let d: f64 = (0..3)
                        .map(|k| (t.ee_position[k] - v[k]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        d - radius > 0.0,
                        "pruned EE–vertex pair {i} closed at {} ns (gap {:.2} mm; plan of {t0} ns)",
                        t.header.scene_time_ns,
                        (d - radius) * 1e3
                    );
                }
                if !kept(MAX_VERTICES + i) {
                    assert!(v[2] > 0.0, "pruned table pair {i} closed");
                }
                checked += 1;
            }
        }
    }
    (pruned, checked)
}

/// The fields of a plan that a deterministic replay must reproduce (all but the header and
/// the measured solve time).
fn plan_content(p: &Plan) -> Vec<u64> {
    let n = 3 * p.knot_count as usize;
    let mut v = vec![
        p.knot_count,
        p.first_knot_time_ns as u64,
        p.knot_dt_ns as u64,
        p.contact_count,
        p.plastic_count,
        p.cost.to_bits(),
        p.complementarity_violation.to_bits(),
        p.iterations,
        p.status,
        p.phase,
    ];
    for x in p.ee_position[..n]
        .iter()
        .chain(&p.ee_velocity[..n])
        .chain(&p.ee_force[..n])
    {
        v.push(x.to_bits());
    }
    v.extend_from_slice(&p.contact_modes);
    v.extend_from_slice(&p.plastic_modes);
    v.extend_from_slice(&p.contacts_kept);
    v
}

/// Replays all of `mcap`'s estimates and robot states into a fresh lockstep planner (one
/// estimate at a time: the replay waits for each plan), recording its plans; returns that
/// recording. The whole log, not a window of log time: the wall time a loaded machine took to
/// record it must not decide how much is checked.
fn replay_into_planner(bus: &TestBus, dir: &Path, mcap: &Path, scene: &Path) -> PathBuf {
    let out = dir.join("replay.mcap");
    let mut recorder = Guarded::spawn(
        Command::new(workspace_bin("knead-recorder"))
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::null()),
    );
    let mut planner = Guarded::spawn(
        Command::new(workspace_bin("knead-planner"))
            .arg("--scene")
            .arg(scene)
            .arg("--lockstep")
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    assert!(planner.await_stderr("ready"), "the planner did not come up");
    std::thread::sleep(Duration::from_millis(500));
    let status = Command::new(workspace_bin("knead"))
        .arg("replay")
        .arg(mcap)
        .args([
            "--topics",
            "estimate/deformable,robot/state",
            "--lockstep",
            "plan",
            "--no-sleep",
        ])
        .env(PREFIX_ENV, &bus.prefix)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    for g in [&mut planner, &mut recorder] {
        std::thread::sleep(Duration::from_millis(300));
        g.signal(libc::SIGINT);
        assert!(g.wait_timeout(Duration::from_secs(10)).is_some());
    }
    out
}

#[test]
fn flatten_the_default_block_and_replay_its_plans_bit_for_bit() {
    let bus = TestBus::new("clflat");
    let dir = tempfile::tempdir().unwrap();
    let scene_path = workspace_root().join("shared/scenes/flatten.toml");
    let scene = knead_model::load_scene(&scene_path).unwrap();
    let target = scene.task.as_ref().unwrap().target_height;
    let summary = run_set(&bus, dir.path(), &scene_path, 20.0);
    let task = &summary["task"];
    eprintln!("summary task: {task}\nplanner: {}", summary["planner"]);
    assert_eq!(task["name"], "flatten");
    assert_eq!(task["reached"], true, "{task}");
    assert!(f(&task["final_error_mm"]).abs() <= 3.0, "{task}");
    assert_eq!(summary["log"]["lost_samples"], 0);
    assert!(f(&summary["planner"]["solves"]) >= 900.0);
    assert!(summary["latency"].is_object());
    assert!(f(&summary["realtime_factor"]) > 0.0);
    // One second after the EE has retreated the set is still within 3 mm.
    let done = f(&task["done_at_s"]);
    assert!(done < 19.0, "retreated too late to check: {done}");
    let mcap = dir.path().join("run/run.mcap");
    let truth = truths(&mcap);
    let after = truth
        .iter()
        .find(|t| t.header.scene_time_ns as f64 * 1e-9 >= done + 1.0)
        .unwrap();
    let err = after.top_extreme_height - target;
    assert!(
        err.abs() <= 0.003,
        "1 s after the retreat: error {:.2} mm",
        err * 1e3
    );
    // Pruning, judged on the truth.
    let horizon_ns = (scene.spec.planner.horizon as f64 * scene.world.dt * 1e9) as i64;
    let (pruned, checked) = check_pruning(&mcap, scene.world.ee_radius, horizon_ns);
    assert!(pruned > 0 && checked > 0);
    // Replay determinism: every recorded plan comes back bit for bit.
    let replay = replay_into_planner(&bus, dir.path(), &mcap, &scene_path);
    let live: BTreeMap<u64, Vec<u64>> = plans(&mcap)
        .iter()
        .map(|p| (p.header.inputs[0].seq, plan_content(p)))
        .collect();
    let replayed = plans(&replay);
    assert_eq!(
        replayed.len(),
        live.len(),
        "one replayed plan per recorded plan"
    );
    for p in &replayed {
        let seq = p.header.inputs[0].seq;
        let want = live
            .get(&seq)
            .unwrap_or_else(|| panic!("no live plan for estimate {seq}"));
        assert!(
            *want == plan_content(p),
            "the replayed plan for estimate {seq} differs from the recorded one"
        );
    }
}

#[test]
fn push_the_block_4_cm() {
    let bus = TestBus::new("clpush");
    let dir = tempfile::tempdir().unwrap();
    let scene = workspace_root().join("shared/scenes/push.toml");
    let summary = run_set(&bus, dir.path(), &scene, 5.0);
    let task = &summary["task"];
    eprintln!("summary task: {task}");
    assert_eq!(task["name"], "push");
    assert!(f(&task["final_error_mm"]) <= 5.0, "{task}");
    assert_eq!(task["reached"], true);
    assert_eq!(summary["log"]["lost_samples"], 0);
}

#[test]
fn a_slow_target_ends_at_the_duration_not_reached() {
    let bus = TestBus::new("clslow");
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(workspace_root().join("shared/scenes/flatten.toml"))
        .unwrap()
        .replace(
            "tolerance = 0.003\n",
            "tolerance = 0.003\ngoal_speed = 0.002\n",
        );
    let scene = dir.path().join("slow.toml");
    std::fs::write(&scene, text).unwrap();
    let summary = run_set(&bus, dir.path(), &scene, 2.0);
    let task = &summary["task"];
    assert_eq!(task["reached"], false, "{task}");
    assert!(task["done_at_s"].is_null());
    assert!(f(&task["final_error_mm"]) > 3.0);
}

#[test]
fn an_unreachable_target_is_refused_at_load() {
    let bad = workspace_root().join("tests/data/bad/scene_task_below_table.toml");
    let out = Command::new(workspace_bin("knead-planner"))
        .arg("--scene")
        .arg(&bad)
        .env(PREFIX_ENV, "kt_unreach_")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("scene_task_below_table.toml"), "{err}");
    assert!(err.contains("task.target_height: unreachable"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}
