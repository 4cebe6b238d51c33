//! The main job end to end: sim, estimator, planner, bridge and recorder as separate
//! processes under `knead launch`, in lockstep, judged by `knead task judge` on the MPM
//! particles in the recorded MCAP (never on what the planner believed): the default flatten
//! for a few seconds, the pruned contacts checked against the truth;
//! the default block pushed toward its target; a short run ends at the duration as "not reached";
//! an unreachable target is refused at load; a lockstep replay into a fresh planner gives
//! back every plan bit for bit. (A flatten the judge calls reached, issue 14's acceptance
//! test, is not here: sampling C3+ does not reach it yet.)

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use knead_blocks::{BlockKind, Plan, SimTruth, capacity::MAX_VERTICES, from_bytes};
use knead_bus::PREFIX_ENV;
use knead_tests::{
    Guarded, SimSet, TestBus, assert_plans_complementary, launch_summary, workspace_bin,
    workspace_root,
};

/// The simulated set of shared/launch/sim-lockstep.toml, every binary by absolute path, the run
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
    let summary = launch_summary(&launch_file(dir, scene), &dir.join("run"), seconds, bus);
    assert_plans_complementary(&dir.join("run/run.mcap"));
    summary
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

/// Contacts that closed within a plan's horizon on the truth, and of those the ones the plan
/// had pruned, per kind.
#[derive(Debug, Default)]
struct Closures {
    /// EE–face pairs (EE–vertex pairs on a network without surface faces).
    ee: (usize, usize),
    /// Vertex–table pairs.
    table: (usize, usize),
}

/// For every plan and every truth sample within its horizon: which contacts closed (the EE
/// sphere reached the triangle of the truth's extreme points, or the extreme point itself on a
/// network without faces; a vertex reached the table), each within `slack` (extreme points are
/// particle centres, half a particle spacing inside the dough), and whether the plan had kept
/// them.
fn closures(mcap: &Path, scene: &knead_model::Scene, slack: f64) -> Closures {
    use nalgebra::Vector3;
    let net = &scene.world.network;
    let radius = scene.world.ee_radius;
    let table = scene.world.table_height;
    let horizon_ns = (scene.spec.planner.horizon as f64 * scene.world.dt * 1e9) as i64;
    let truth = truths(mcap);
    let mut out = Closures::default();
    for p in &plans(mcap) {
        let kept = |bit: usize| p.contacts_kept[bit / 64] >> (bit % 64) & 1 == 1;
        let t0 = p.header.scene_time_ns;
        for t in truth
            .iter()
            .filter(|t| t.header.scene_time_ns > t0 && t.header.scene_time_ns <= t0 + horizon_ns)
        {
            let vertex = |i: usize| Vector3::from_column_slice(&t.extreme_points[3 * i..3 * i + 3]);
            let ee = Vector3::from(t.ee_position);
            let count = |closed: bool, kept: bool, into: &mut (usize, usize)| {
                if closed {
                    into.0 += 1;
                    into.1 += usize::from(!kept);
                }
            };
            for i in 0..t.vertex_count as usize {
                if net.surface.is_empty() {
                    count(
                        (ee - vertex(i)).norm() <= radius + slack,
                        kept(i),
                        &mut out.ee,
                    );
                }
                count(
                    vertex(i)[2] <= table + slack,
                    kept(MAX_VERTICES + i),
                    &mut out.table,
                );
            }
            for (f, tri) in net.surface.iter().enumerate() {
                let (a, b, c) = (vertex(tri[0]), vertex(tri[1]), vertex(tri[2]));
                let w = knead_model::assembly::nearest_on_triangle(&ee, &a, &b, &c);
                let q = a * w[0] + b * w[1] + c * w[2];
                count(
                    (ee - q).norm() <= radius + slack,
                    kept(2 * MAX_VERTICES + f),
                    &mut out.ee,
                );
            }
        }
    }
    out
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
        p.mode,
        p.mode_reason,
        p.candidate_count,
        p.chosen_candidate,
    ];
    for x in p.ee_position[..n]
        .iter()
        .chain(&p.ee_velocity[..n])
        .chain(&p.ee_force[..n])
        .chain(&p.candidate_costs[..p.candidate_count as usize])
        .chain(&p.target_position)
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
            // The planner answers only the estimates a planner period apart and drops the
            // others at once; a quarter second is ample for it to have dropped one.
            "--lockstep-timeout-ms",
            "250",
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

/// The default flatten for a few seconds under `knead launch` in lockstep: the judge reads
/// the particles in the log; the planner chose contact (the sphere pressed into the dough);
/// of the contacts that close within a plan's horizon on the truth, few were pruned.
#[test]
fn flatten_in_lockstep_is_judged_on_the_particles_and_keeps_the_contacts_that_close() {
    let bus = TestBus::new("clflat");
    let dir = tempfile::tempdir().unwrap();
    let scene_path = workspace_root().join("shared/scenes/flatten.toml");
    let scene = knead_model::load_scene(&scene_path).unwrap();
    let summary = run_set(&bus, dir.path(), &scene_path, FLATTEN_SECONDS);
    let task = &summary["task"];
    eprintln!("summary task: {task}\nplanner: {}", summary["planner"]);
    assert_eq!(task["task"], "flatten");
    assert_eq!(task["lost_particles"], 0, "{task}");
    assert_eq!(task["missing_frames"], 0, "{task}");
    assert!(
        f(&task["metrics"]["time_s"]) >= FLATTEN_SECONDS - 0.05,
        "{task}"
    );
    assert_eq!(summary["log"]["lost_samples"], 0);
    assert!(
        summary["planner"]["over_budget"].is_null(),
        "a lockstep planner has no deadline: {}",
        summary["planner"]
    );
    let period = scene.spec.planner.period;
    assert!(f(&summary["planner"]["solves"]) >= 0.9 * FLATTEN_SECONDS / period);
    // Every stage of the loop shows in the latency report with its samples, ordered
    // percentiles, and the bridge's loop ran its 1 kHz ticks in scene time.
    let stages = &summary["latency"]["stages"];
    for stage in ["estimator", "planner", "bridge"] {
        let compute = &stages[stage]["compute_us"];
        let count = compute["count"].as_u64().unwrap_or(0);
        assert!(count > 0, "latency: no {stage} samples: {stages}");
        assert!(
            f(&compute["p50"]) > 0.0 && f(&compute["p50"]) <= f(&compute["p99"]),
            "latency of {stage}: {compute}"
        );
    }
    assert_eq!(
        stages["planner"]["compute_us"]["count"], summary["planner"]["solves"],
        "one planner latency sample per plan"
    );
    let ticks = summary["latency"]["loops"]["bridge"]["ticks"]
        .as_u64()
        .unwrap_or(0) as f64;
    assert!(
        ticks >= 0.95 * FLATTEN_SECONDS * 1000.0,
        "{ticks} bridge ticks in {FLATTEN_SECONDS} s"
    );
    let mcap = dir.path().join("run/run.mcap");
    let top = f(&task["start"]["p90_mm"]) * 1e-3;
    let pressed = truths(&mcap)
        .iter()
        .any(|t| t.ee_position[2] - scene.world.ee_radius < top - 0.002);
    assert!(pressed, "the sphere never went 2 mm into the dough");
    // Pruning, judged on the truth: of the contacts that closed within a plan's horizon, the
    // share the plan had pruned. The candidate's nearest contacts, not a margin, decide what is
    // kept, so this is a bound that holds on this run, not a guarantee.
    let slack = 0.5 * scene.spec.mpm.dx / scene.spec.mpm.particles_per_cell_axis as f64;
    let c = closures(&mcap, &scene, slack);
    eprintln!("closed within the horizon (closed, of those pruned): {c:?}");
    assert!(c.ee.0 > 0 && c.table.0 > 0, "contacts closed: {c:?}");
    let share = |(closed, pruned): (usize, usize)| pruned as f64 / closed as f64;
    assert!(share(c.ee) <= PRUNED_SHARE_EE, "{c:?}");
    assert!(share(c.table) <= PRUNED_SHARE_TABLE, "{c:?}");
}

/// Replay determinism: every plan of a lockstep flatten comes back bit for bit from a fresh
/// planner fed the log's estimates and robot states (`knead replay --lockstep plan`, which
/// goes on after 250 ms when the planner drops an estimate between its periods).
#[test]
fn a_lockstep_replay_gives_back_every_plan_bit_for_bit() {
    let bus = TestBus::new("clreplay");
    let dir = tempfile::tempdir().unwrap();
    let scene_path = workspace_root().join("shared/scenes/flatten.toml");
    run_set(&bus, dir.path(), &scene_path, 3.0);
    let mcap = dir.path().join("run/run.mcap");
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

/// The share of closed contacts the planner may have pruned. Measured on this run: the EE
/// closed 11 573 face contacts, 4 271 of them pruned (37 %: the sphere touches more than the
/// `ee_contacts` 4 faces it models, though faces sharing a kept face's nearest point are
/// dropped on purpose; 47 % with the flatten scene's settings before 2026-12-21); the table
/// 22 560, none pruned. Bounds on that, not a guarantee.
const PRUNED_SHARE_EE: f64 = 0.5;
const PRUNED_SHARE_TABLE: f64 = 0.0;

/// Scene seconds for the lockstep flatten: long enough for the first presses (the planner
/// reaches the dough after ≈ 2 s).
const FLATTEN_SECONDS: f64 = 8.0;

#[test]
fn push_the_block_toward_its_target() {
    let bus = TestBus::new("clpush");
    let dir = tempfile::tempdir().unwrap();
    let scene = workspace_root().join("shared/scenes/push.toml");
    let summary = run_set(&bus, dir.path(), &scene, PUSH_SECONDS);
    let task = &summary["task"];
    eprintln!("summary task: {task}");
    assert_eq!(task["task"], "push");
    let start = f(&task["start"]["centroid_error_mm"]);
    let end = f(&task["metrics"]["centroid_error_mm"]);
    assert!(
        end <= PUSH_MAX_END_ERROR_MM,
        "centroid error {start:.1} → {end:.1} mm: {task}"
    );
    assert_eq!(summary["log"]["lost_samples"], 0);
}

/// Scene seconds for the push and the centroid error it must end within (the issue's target
/// is 5 mm; see the closing note of issue 14 for what the planner reaches).
const PUSH_SECONDS: f64 = 10.0;
const PUSH_MAX_END_ERROR_MM: f64 = 20.0;

#[test]
fn a_short_run_ends_at_the_duration_not_reached_while_the_planner_approaches() {
    let bus = TestBus::new("clslow");
    let dir = tempfile::tempdir().unwrap();
    let scene = workspace_root().join("shared/scenes/flatten.toml");
    let summary = run_set(&bus, dir.path(), &scene, 1.0);
    let task = &summary["task"];
    assert_eq!(task["reached"], false, "{task}");
    assert!(task["reached_at_s"].is_null(), "{task}");
    assert!(task["done_at_s"].is_null(), "{task}");
    assert!(f(&task["metrics"]["p90_mm"]) > 30.0, "{task}");
    // Not reached because the time ran out, not because nothing ran: the run ends at its
    // duration, the planner planned every period from the first approach on, and the EE
    // came down toward the dough.
    assert!(f(&task["metrics"]["time_s"]) >= 0.95, "{task}");
    let mcap = dir.path().join("run/run.mcap");
    let plans = plans(&mcap);
    assert!(plans.len() >= 15, "{} plans in 1 s", plans.len());
    assert_eq!(
        (plans[0].mode, plans[0].mode_reason),
        (
            knead_blocks::plan::plan_mode::REPOSITION,
            knead_blocks::plan::plan_reason::FIRST_APPROACH
        )
    );
    let truth = truths(&mcap);
    let (z0, z1) = (
        truth.first().unwrap().ee_position[2],
        truth.last().unwrap().ee_position[2],
    );
    assert!(z1 < z0 - 0.01, "the EE came down {:.1} mm", (z0 - z1) * 1e3);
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
