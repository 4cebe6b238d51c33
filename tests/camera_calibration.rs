//! `knead calibrate camera` against the simulator, through the real bridge: the sim's depth
//! camera is miscalibrated by a known pose error (it renders from one pose and reports
//! another, as a camera whose extrinsics are off); the calibration moves the EE sphere to ten
//! positions, and the extrinsics it writes are the camera's real pose within 1 mm and 0.2°.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use knead_bus::PREFIX_ENV;
use knead_perception::{CameraPose, Extrinsics};
use knead_tests::{Guarded, TestBus, camera_at, workspace_bin, workspace_root};

/// The camera's pose error: (8, −5, 6) mm and (0.8, −0.5, 1.2)° (as `knead-sim
/// --camera-pose-error` takes it: millimetres, then degrees).
const POSE_ERROR: [f64; 6] = [8.0, -5.0, 6.0, 0.8, -0.5, 1.2];

/// The scene camera's reported pose, and where it is with POSE_ERROR.
fn poses(scene: &knead_model::Scene) -> (CameraPose, CameraPose) {
    let cam = camera_at(scene.spec.camera.position, scene.spec.camera.look_at);
    let reported = CameraPose::from_xyz_quat(&cam.pose());
    let e = POSE_ERROR;
    let actual = cam
        .with_pose_error([e[0] * 1e-3, e[1] * 1e-3, e[2] * 1e-3], [e[3], e[4], e[5]])
        .actual_pose();
    (reported, CameraPose::from_xyz_quat(&actual))
}

/// knead-bridge on `bus`, once it says it is ready.
fn start_bridge(bus: &TestBus, scene: &Path) -> Guarded {
    let mut bridge = Guarded::spawn(
        Command::new(workspace_bin("knead-bridge"))
            .arg("--scene")
            .arg(scene)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    assert!(bridge.await_stderr("ready"), "knead-bridge did not start");
    bridge
}

/// `knead calibrate camera` on `bus`, writing `out`; its stdout (it must succeed).
fn calibrate(bus: &TestBus, scene: &Path, out: &Path) -> String {
    let run = Command::new(workspace_bin("knead"))
        .args(["calibrate", "camera", "--scene"])
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(["--timeout", "240"])
        .env(PREFIX_ENV, &bus.prefix)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // The residual per position and their rms / max: the README's figures (--no-capture).
    eprintln!("{stdout}");
    stdout
}

#[test]
fn calibration_recovers_a_miscalibrated_camera_through_the_bridge() {
    let bus = TestBus::new("calib");
    let scene_path = workspace_root().join("shared/scenes/flatten.toml");
    let scene = knead_model::load_scene(&scene_path).unwrap();
    let error: Vec<String> = POSE_ERROR.iter().map(|v| v.to_string()).collect();
    let mut sim = Guarded::spawn(
        Command::new(workspace_bin("knead-sim"))
            .arg("--scene")
            .arg(&scene_path)
            .args(["--realtime", "--preset", "realtime", "--threads", "1"])
            .args(["--camera", "depth", "--camera-pose-error", &error.join(",")])
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    assert!(sim.await_stderr("ready"), "knead-sim did not start");
    let mut bridge = start_bridge(&bus, &scene_path);
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("camera.toml");
    let stdout = calibrate(&bus, &scene_path, &out_path);
    bridge.signal(libc::SIGINT);
    sim.signal(libc::SIGINT);
    let _ = bridge.wait_timeout(Duration::from_secs(10));
    let _ = sim.wait_timeout(Duration::from_secs(10));

    // A residual per position, each used.
    let rows = stdout.lines().filter(|l| l.ends_with("mm   yes")).count();
    assert_eq!(rows, 10, "{stdout}");
    let written = Extrinsics::load(&out_path).unwrap();
    let (reported, actual) = poses(&scene);
    // The error to recover is well above the target, and it is recovered.
    assert!(reported.translation_error_m(&actual) > 0.009);
    assert!(reported.rotation_error_deg(&actual) > 1.0);
    let dt = written.pose.translation_error_m(&actual);
    let dr = written.pose.rotation_error_deg(&actual);
    eprintln!("recovered within {:.3} mm, {:.4}°", dt * 1e3, dr);
    assert!(
        dt <= 0.001,
        "translation off by {:.3} mm\n{stdout}",
        dt * 1e3
    );
    assert!(dr <= 0.2, "rotation off by {dr:.4}°\n{stdout}");
    let fit = written.fit.expect("the file carries the fit");
    assert_eq!(fit.positions, 10);
}

/// The hardware path: knead-camera (on the software device, rendering the sim's particles and
/// EE sphere from the scene camera's true pose, `--keep-ee` as for a calibration) reports its
/// points through an extrinsics file that is off by a known error; the calibration recovers
/// the pose the frames were really rendered from, and writes a file knead-camera reads.
#[test]
fn calibration_through_knead_camera_recovers_the_pose_its_frames_come_from() {
    let bus = TestBus::new("calcam");
    let root = workspace_root();
    let scene_path = root.join("shared/scenes/flatten.toml");
    let scene = knead_model::load_scene(&scene_path).unwrap();
    // The frames come from the scene camera's pose; the camera is told the wrong one.
    let (truth, wrong) = poses(&scene);
    let dir = tempfile::tempdir().unwrap();
    let believed = dir.path().join("believed.toml");
    std::fs::write(
        &believed,
        Extrinsics {
            serial: String::new(),
            pose: wrong,
            fit: None,
        }
        .to_toml(),
    )
    .unwrap();
    let mut sim = Guarded::spawn(
        Command::new(workspace_bin("knead-sim"))
            .arg("--scene")
            .arg(&scene_path)
            .args(["--realtime", "--preset", "realtime", "--threads", "1"])
            .args(["--camera", "external"])
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    assert!(sim.await_stderr("ready"), "knead-sim did not start");
    let mut camera = Guarded::spawn(
        Command::new(root.join("services/camera/knead-camera"))
            .args(["--source", "sim", "--keep-ee", "--quiet", "--extrinsics"])
            .arg(&believed)
            .env(PREFIX_ENV, &bus.prefix)
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    );
    assert_eq!(camera.stdout_line(), "ready", "knead-camera did not start");
    let mut bridge = start_bridge(&bus, &scene_path);
    let out_path = dir.path().join("camera.toml");
    let stdout = calibrate(&bus, &scene_path, &out_path);
    for p in [&bridge, &camera, &sim] {
        p.signal(libc::SIGINT);
    }
    for p in [&mut bridge, &mut camera, &mut sim] {
        let _ = p.wait_timeout(Duration::from_secs(10));
    }
    let written = Extrinsics::load(&out_path).unwrap();
    let dt = written.pose.translation_error_m(&truth);
    let dr = written.pose.rotation_error_deg(&truth);
    eprintln!(
        "through knead-camera: recovered within {:.3} mm, {:.4}°",
        dt * 1e3,
        dr
    );
    assert!(
        dt <= 0.001,
        "translation off by {:.3} mm\n{stdout}",
        dt * 1e3
    );
    assert!(dr <= 0.2, "rotation off by {dr:.4}°\n{stdout}");
}

#[test]
fn calibration_refuses_too_few_positions_before_moving_anything() {
    let out = Command::new(workspace_bin("knead"))
        .args(["calibrate", "camera", "--scene"])
        .arg(workspace_root().join("shared/scenes/flatten.toml"))
        .args(["--out", "/nonexistent/x.toml", "--positions", "5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--positions: expected at least 8, got 5"),
        "{err}"
    );
}

/// An EE that starts outside the workspace box: refused by name before anything moves (no
/// plan is published, no file written). The robot here is this test publishing its state.
#[test]
fn calibration_refuses_an_ee_outside_the_workspace_before_moving_anything() {
    use knead_blocks::{Plan, RobotState};
    let bus = TestBus::new("calibws");
    let node = knead_bus::BusNode::create_on("calib-ws-test", &bus.prefix).unwrap();
    let mut states = node.publisher::<RobotState>().create().unwrap();
    let plans = node.subscriber::<Plan>().create().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("camera.toml");
    let mut calibrate = Guarded::spawn(
        Command::new(workspace_bin("knead"))
            .args(["calibrate", "camera", "--scene"])
            .arg(workspace_root().join("shared/scenes/flatten.toml"))
            .arg("--out")
            .arg(&out_path)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::piped()),
    );
    // x = 0.5 m, past the scene's workspace_max x of 0.3 m.
    let started = std::time::Instant::now();
    let status = loop {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "knead calibrate camera did not end"
        );
        states
            .publish(|s| {
                s.header.scene_time_ns = 1_000_000;
                s.ee_position = [0.5, 0.0, 0.2];
            })
            .unwrap();
        if let Some(status) = calibrate.wait_timeout(Duration::from_millis(20)) {
            break status;
        }
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut calibrate.0.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("the EE is at (0.500, 0.000, 0.200) m, outside the workspace box")
            && stderr.contains("nothing was moved"),
        "{stderr}"
    );
    assert!(matches!(plans.latest(), Ok(None)), "a plan was published");
    assert!(!out_path.exists(), "an extrinsics file was written");
}
