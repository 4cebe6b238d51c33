//! knead-sim and knead-estimator as real processes on real iceoryx2 services: the 1 kHz state
//! stream in scene time, commands under the impedance law, lockstep, the communication reflex,
//! camera frames and ground truth, the estimator against the truth, and bad scene files.

use std::process::{Command, Stdio};
use std::time::Duration;

use knead_blocks::{
    DeformableState, PointCloud, RobotCommand, RobotState, SimTruth,
    robot::{command_kind, robot_error, robot_mode},
};
use knead_bus::{BusNode, PREFIX_ENV, Publisher};
use knead_tests::{Guarded, TestBus, wait_until, workspace_bin, workspace_root};

fn scene() -> String {
    workspace_root()
        .join("shared/scenes/flatten.toml")
        .display()
        .to_string()
}

fn sim(prefix: &str, args: &[&str]) -> Guarded {
    Guarded::spawn(
        Command::new(workspace_bin("knead-sim"))
            .arg("--scene")
            .arg(scene())
            .args(args)
            .env(PREFIX_ENV, prefix)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    )
}

/// A subscriber that sees every sample of `B`.
fn every<B: knead_blocks::Block>(node: &BusNode) -> knead_bus::Subscriber<B> {
    node.subscriber::<B>().every_sample().create().unwrap()
}

/// Answers state `s` with an impedance command toward `target`.
fn command(publisher: &mut Publisher<RobotCommand>, s: &RobotState, target: [f64; 3]) {
    publisher
        .publish(|c| {
            c.header.set_input(0, &s.header, s.header.stamp_ns);
            c.header.scene_time_ns = s.header.scene_time_ns;
            c.target_position = target;
            c.target_orientation = [1.0, 0.0, 0.0, 0.0];
            c.stiffness = [150.0, 150.0, 150.0, 10.0, 10.0, 10.0];
            c.damping = [24.5, 24.5, 24.5, 6.3, 6.3, 6.3];
            c.kind = command_kind::CARTESIAN_IMPEDANCE;
        })
        .unwrap();
}

#[test]
fn lockstep_sim_answers_every_state_and_follows_the_impedance_target() {
    let bus = TestBus::new("simlock");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = every::<RobotState>(&node);
    let clouds = every::<PointCloud>(&node);
    let truths = every::<SimTruth>(&node);
    let mut commands = node.publisher::<RobotCommand>().create().unwrap();
    let mut child = sim(&bus.prefix, &["--seconds", "2", "--lockstep"]);
    // In the air: 1 cm down from the start (8 cm); the sphere stays clear of the dough.
    let target = [0.0, 0.0, 0.07];
    let mut seen: Vec<(u64, i64, f64, u64)> = Vec::new();
    let (mut frames, mut truth_frames) = (0, 0);
    let done = wait_until(Duration::from_secs(120), || {
        while let Some(s) = states.receive().unwrap() {
            seen.push((
                s.header.seq,
                s.header.scene_time_ns,
                s.ee_position[2],
                s.mode,
            ));
            command(&mut commands, &s, target);
        }
        while let Some(c) = clouds.receive().unwrap() {
            assert_eq!(c.count, 2816, "particle mode sends every particle");
            frames += 1;
        }
        while truths.receive().unwrap().is_some() {
            truth_frames += 1;
        }
        matches!(child.0.try_wait(), Ok(Some(_)))
    });
    assert!(done, "the sim did not finish");
    assert!(
        child
            .wait_timeout(Duration::from_secs(5))
            .unwrap()
            .success()
    );
    while let Some(s) = states.receive().unwrap() {
        seen.push((
            s.header.seq,
            s.header.scene_time_ns,
            s.ee_position[2],
            s.mode,
        ));
    }
    frames += std::iter::from_fn(|| clouds.receive().unwrap()).count();
    truth_frames += std::iter::from_fn(|| truths.receive().unwrap()).count();
    // States 1 ..= 2001 at scene times 0, 1, …, 2000 ms: none missing, none repeated.
    assert_eq!(seen.len(), 2001);
    for (i, (seq, t, _, _)) in seen.iter().enumerate() {
        assert_eq!(*seq, i as u64 + 1);
        assert_eq!(*t, i as i64 * 1_000_000);
    }
    assert!(seen[1..].iter().all(|s| s.3 == robot_mode::MOVE));
    // K = 150 N/m, D = 24.5 N·s/m on 1 kg: settled well within 2 s.
    let z = seen.last().unwrap().2;
    assert!((z - target[2]).abs() < 1e-4, "EE at {z}");
    assert_eq!(frames, 100, "one frame per 20 ms");
    assert_eq!(truth_frames, 100);
}

#[test]
fn silent_commands_trip_the_communication_reflex_after_20_ms() {
    let bus = TestBus::new("simreflex");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = every::<RobotState>(&node);
    let mut commands = Some(node.publisher::<RobotCommand>().create().unwrap());
    let mut child = sim(&bus.prefix, &["--seconds", "0.5", "--lockstep"]);
    let mut last_commanded: Option<i64> = None;
    let mut reflex_at: Option<(i64, u64)> = None;
    let done = wait_until(Duration::from_secs(60), || {
        while let Some(s) = states.receive().unwrap() {
            let t = s.header.scene_time_ns;
            if let Some(p) = commands.as_mut() {
                command(p, &s, [0.0, 0.0, 0.08]);
                last_commanded = Some(t);
                // Stop after 100 ms: the bridge died. Dropping the port lets lockstep go on.
                if t >= 100_000_000 {
                    commands = None;
                }
            } else if reflex_at.is_none() && s.mode == robot_mode::REFLEX {
                reflex_at = Some((t, s.error_flags));
            }
        }
        matches!(child.0.try_wait(), Ok(Some(_)))
    });
    assert!(done);
    let (t, flags) = reflex_at.expect("the reflex fired");
    assert_eq!(
        flags & robot_error::COMMUNICATION,
        robot_error::COMMUNICATION
    );
    let silence_ms = (t - last_commanded.unwrap()) as f64 * 1e-6;
    assert!(
        (20.0..=22.0).contains(&silence_ms),
        "reflex after {silence_ms} ms of silence"
    );
}

#[test]
fn estimator_vertices_equal_the_truth_on_particle_clouds() {
    let bus = TestBus::new("simest");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let estimates = every::<DeformableState>(&node);
    let truths = every::<SimTruth>(&node);
    let mut estimator = Guarded::spawn(
        Command::new(workspace_bin("knead-estimator"))
            .arg("--scene")
            .arg(scene())
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::null()),
    );
    assert!(wait_until(Duration::from_secs(20), || estimates
        .publisher_count()
        > 0));
    // Lockstep waits for each frame's estimate, so none is skipped.
    let mut child = sim(&bus.prefix, &["--seconds", "1", "--lockstep"]);
    let mut est = Vec::new();
    let mut truth = Vec::new();
    let finished = wait_until(Duration::from_secs(60), || {
        while let Some(e) = estimates.receive().unwrap() {
            est.push(*e);
        }
        while let Some(t) = truths.receive().unwrap() {
            truth.push(*t);
        }
        matches!(child.0.try_wait(), Ok(Some(_)))
    });
    assert!(finished);
    wait_until(Duration::from_secs(2), || {
        while let Some(e) = estimates.receive().unwrap() {
            est.push(*e);
        }
        est.len() >= truth.len()
    });
    estimator.signal(libc::SIGINT);
    assert!(
        estimator
            .wait_timeout(Duration::from_secs(5))
            .unwrap()
            .success()
    );
    assert_eq!(truth.len(), 50);
    assert_eq!(est.len(), truth.len(), "one estimate per frame");
    let vertices = knead_model::load_scene(std::path::Path::new(&scene()))
        .unwrap()
        .world
        .network
        .len();
    for (e, t) in est.iter().zip(&truth) {
        assert_eq!(e.header.scene_time_ns, t.header.scene_time_ns);
        assert_eq!(e.vertex_count as usize, vertices);
        let err = (0..3 * vertices)
            .map(|i| (e.positions[i] - t.extreme_points[i]).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "particle extremes are exact: {err}");
    }
}

#[test]
fn bad_scene_files_fail_with_file_and_field() {
    for (file, needle) in [
        ("scene_mpm_negative_dx.toml", "mpm.dx"),
        ("scene_camera_mode.toml", "camera.mode"),
        ("scene_unknown_key.toml", "material.colour"),
        ("scene_size_in_metres.toml", "network.size"),
        ("scene_huge_grid.toml", "mpm.dx"),
    ] {
        let path = workspace_root().join("tests/data/bad").join(file);
        // `knead sim run`, too: before the bound it aborted in the allocator (65 GB).
        let out = Command::new(workspace_bin("knead"))
            .args(["sim", "run"])
            .arg(&path)
            .args(["--seconds", "0.1", "--out"])
            .arg(std::env::temp_dir().join(format!("kt_badscene_{file}.mcap")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "knead sim run {file}: {err}");
        assert!(
            err.contains(file) && err.contains(needle),
            "knead sim run {file}: {err}"
        );
        for bin in ["knead-sim", "knead-estimator"] {
            let out = Command::new(workspace_bin(bin))
                .arg("--scene")
                .arg(&path)
                .env(PREFIX_ENV, "kt_badscene_")
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{bin} {file}: {err}");
            assert!(
                err.contains(file) && err.contains(needle),
                "{bin} {file}: {err}"
            );
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}

#[test]
fn sim_run_log_reads_back_with_the_python_mcap_reader() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("press.mcap");
    let run = Command::new(workspace_bin("knead"))
        .args(["sim", "run"])
        .arg(scene())
        .args(["--seconds", "1.2", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let py = Command::new(knead_tests::venv_python())
        .arg(workspace_root().join("tests/python/sim_log.py"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let log: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(log["counts"]["/knead/robot/state"], 1200);
    assert_eq!(log["counts"]["/knead/robot/command"], 1200);
    assert_eq!(log["counts"]["/knead/camera/points"], 60);
    assert_eq!(log["counts"]["/knead/sim/truth"], 60);
    assert_eq!(log["steady_1ms"], true);
    assert_eq!(log["finite"], true);
    // The press went down into the dough (sphere bottom below the 4 cm block top) …
    let ee_z_min = log["ee_z_min"].as_f64().unwrap();
    let radius = 0.02;
    assert!(
        ee_z_min - radius < 0.035,
        "sphere bottom reached {ee_z_min}"
    );
    // … and the reader agrees with knead's own summary.
    let deepest = summary["deepest_sphere_bottom_mm"].as_f64().unwrap();
    assert!(((ee_z_min - radius) * 1e3 - deepest).abs() < 1e-9);
    let vertices = knead_model::load_scene(std::path::Path::new(&scene()))
        .unwrap()
        .world
        .network
        .len();
    assert_eq!(log["last_truth"].as_array().unwrap().len(), vertices);
}
