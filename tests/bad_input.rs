//! Bad input reaches no one: corrupt, truncated and empty MCAP files give one clear error and
//! a non-zero exit from `knead log check`; a NaN command is rejected and counted by the sim,
//! and nothing non-finite comes out of it; the planner refuses and counts NaN and stale
//! estimates.

use std::process::{Command, Stdio};
use std::time::Duration;

use knead_blocks::{RobotCommand, RobotState};
use knead_bus::{BusNode, PREFIX_ENV};
use knead_tests::{Guarded, TestBus, wait_until, workspace_bin, workspace_root};

#[test]
fn broken_mcap_files_give_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    // A real recording to cut.
    let good = dir.path().join("good.mcap");
    let run = Command::new(workspace_bin("knead"))
        .args(["sim", "run"])
        .arg(workspace_root().join("shared/scenes/flatten.toml"))
        .args(["--seconds", "0.2", "--out"])
        .arg(&good)
        .output()
        .unwrap();
    assert!(run.status.success());
    let bytes = std::fs::read(&good).unwrap();
    let mut state = 0x9E37_79B9_u64;
    let garbage: Vec<u8> = (0..4096)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        })
        .collect();
    // A file cut after its first chunks is still reported on (what was readable), NOT ok, 1.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let out = Command::new(workspace_bin("knead"))
        .args(["log", "check"])
        .arg(&cut)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("truncated") && text.contains("NOT ok"),
        "{text}"
    );
    for (name, content, needle) in [
        ("garbage.mcap", garbage, "Bad magic"),
        ("header-only.mcap", bytes[..40].to_vec(), "truncated"),
        ("empty.mcap", Vec::new(), "truncated after byte 0"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, &content).unwrap();
        let out = Command::new(workspace_bin("knead"))
            .args(["log", "check"])
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        assert!(!err.contains("panicked"));
        // `knead replay` has nothing to replay from any of them: a sentence and exit 2, not
        // a Debug dump and success.
        let out = Command::new(workspace_bin("knead"))
            .args(["replay"])
            .arg(&path)
            .args(["--no-sleep", "--linger-ms", "0"])
            .env(PREFIX_ENV, "kt_badreplay_")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "replay {name}: {err}");
        assert!(
            err.contains(name) && err.contains("nothing to replay") && err.contains(needle),
            "replay {name}: {err}"
        );
        assert!(
            !err.contains("Corrupt {") && !err.contains("Truncated {"),
            "{err}"
        );
    }
    // A cut file replays what precedes the cut and says so in words.
    let out = Command::new(workspace_bin("knead"))
        .args(["replay"])
        .arg(&cut)
        .args(["--no-sleep", "--linger-ms", "0"])
        .env(PREFIX_ENV, "kt_badreplay_")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "replay of the cut file: {err}");
    assert!(
        err.contains("truncated after byte") && err.contains("replayed the"),
        "{err}"
    );
}

#[test]
fn the_sim_rejects_and_counts_nan_commands() {
    let bus = TestBus::new("nancmd");
    let dir = tempfile::tempdir().unwrap();
    let stats = dir.path().join("sim.json");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let mut commands = node.publisher::<RobotCommand>().create().unwrap();
    let mut sim = Guarded::spawn(
        Command::new(workspace_bin("knead-sim"))
            .arg("--scene")
            .arg(workspace_root().join("shared/scenes/flatten.toml"))
            .args([
                "--seconds",
                "0.2",
                "--lockstep",
                "--lockstep-timeout-ms",
                "10",
                "--stats-json",
            ])
            .arg(&stats)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::null()),
    );
    let mut finite = true;
    let mut n = 0;
    assert!(wait_until(Duration::from_secs(60), || {
        while let Some(s) = states.receive().unwrap() {
            n += 1;
            finite &= s
                .ee_position
                .iter()
                .chain(&s.external_wrench)
                .all(|v| v.is_finite());
            commands
                .publish(|c| {
                    c.header.set_input(0, &s.header, s.recv_ns);
                    c.target_position = [f64::NAN, 0.0, 0.1];
                    c.target_orientation = [0.0, 0.0, 0.0, 1.0];
                    c.stiffness = [150.0; 6];
                })
                .unwrap();
        }
        matches!(sim.0.try_wait(), Ok(Some(_)))
    }));
    assert!(sim.wait_timeout(Duration::from_secs(5)).unwrap().success());
    assert!(finite && n > 150, "{n} states, all finite");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(
        report["rejected_commands"].as_u64().unwrap() > 150,
        "{report}"
    );
    assert_eq!(report["commands"], 0, "none applied");
}

/// The planner plans only on good input: NaN estimates and estimates stale against the robot
/// state get no plan, each counted by reason; the good ones get finite plans.
#[test]
fn the_planner_refuses_and_counts_nan_and_stale_estimates() {
    use knead_blocks::{DeformableState, Plan};
    let bus = TestBus::new("nanest");
    let dir = tempfile::tempdir().unwrap();
    let stats = dir.path().join("planner.json");
    let scene_path = workspace_root().join("shared/scenes/flatten.toml");
    let scene = knead_model::load_scene(&scene_path).unwrap();
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let mut estimates = node.publisher::<DeformableState>().create().unwrap();
    let mut states = node.publisher::<RobotState>().create().unwrap();
    let plans = node.subscriber::<Plan>().every_sample().create().unwrap();
    let mut planner = Guarded::spawn(
        Command::new(workspace_bin("knead-planner"))
            .arg("--scene")
            .arg(&scene_path)
            .arg("--lockstep")
            .arg("--stats-json")
            .arg(&stats)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    assert!(planner.await_stderr("ready"));
    std::thread::sleep(Duration::from_millis(300));
    let net = &scene.world.network;
    let send = |estimates: &mut knead_bus::Publisher<DeformableState>,
                states: &mut knead_bus::Publisher<RobotState>,
                t_est: i64,
                t_robot: i64,
                nan: bool| {
        states
            .publish(|s| {
                s.header.scene_time_ns = t_robot;
                s.ee_position = [0.0, 0.0, 0.08];
                s.ee_orientation = [1.0, 0.0, 0.0, 0.0];
            })
            .unwrap();
        estimates
            .publish(|e| {
                e.header.scene_time_ns = t_est;
                e.vertex_count = net.len() as u64;
                for (i, v) in net.vertices.iter().enumerate() {
                    e.positions[3 * i..3 * i + 3].copy_from_slice(v);
                }
                if nan {
                    e.positions[5] = f64::NAN;
                }
                e.quality = 1.0;
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
    };
    for k in 0..4 {
        send(
            &mut estimates,
            &mut states,
            20_000_000 * k,
            20_000_000 * k,
            true,
        );
    }
    for k in 0..3 {
        // 1 s older than the robot state: stale.
        send(
            &mut estimates,
            &mut states,
            20_000_000 * k,
            1_000_000_000 + 20_000_000 * k,
            false,
        );
    }
    // One good estimate per planner period (the planner skips those in between), each sent
    // once the previous one's plan is out: the planner reads the newest estimate, so one sent
    // while it plans would replace, not queue behind, the one before.
    let period_ns = (scene.spec.planner.period * 1e9).round() as i64;
    let mut got = Vec::new();
    for k in 0..3 {
        let t = 2_000_000_000 + period_ns * k;
        send(&mut estimates, &mut states, t, t, false);
        assert!(
            wait_until(Duration::from_secs(20), || {
                while let Some(p) = plans.receive().unwrap() {
                    got.push(*p);
                }
                got.len() > k as usize
            }),
            "no plan for good estimate {k}"
        );
    }
    planner.signal(libc::SIGINT);
    assert!(
        planner
            .wait_timeout(Duration::from_secs(10))
            .unwrap()
            .success()
    );
    for p in &got {
        assert!(
            p.complementarity_violation <= knead_tests::PLAN_VIOLATION_BOUND,
            "complementarity violation {:e}",
            p.complementarity_violation
        );
        assert!(
            p.header.scene_time_ns >= 2_000_000_000,
            "only the good estimates are planned"
        );
        let n = 3 * p.knot_count as usize;
        assert!(
            p.ee_position[..n]
                .iter()
                .chain(&p.ee_force[..n])
                .all(|v| v.is_finite())
        );
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(report["no_plan"]["invalid"], 4, "{report}");
    assert_eq!(report["no_plan"]["stale"], 3, "{report}");
    assert_eq!(report["solves"], 3, "{report}");
}
