//! knead-camera (Python, pyrealsense2's software device standing in for the RealSense) as a
//! real process on a real iceoryx2 service: its cloud lies on the injected geometry within
//! 3σ with the table and the EE sphere removed, its stamps map the device clock onto
//! CLOCK_MONOTONIC, dropped frames are counted, a vanished device is a clear error, a
//! recording plays back every frame, and bad extrinsics or an unknown serial are refused by
//! name. The checks themselves are in tests/python/camera_check.py; this runs it.

use std::process::Command;

use knead_bus::PREFIX_ENV;
use knead_tests::{TestBus, venv_python, workspace_root};

#[test]
fn the_camera_service_passes_its_checks_on_the_software_device() {
    let root = workspace_root();
    let bus = TestBus::new("cam");
    let out = Command::new(venv_python())
        .arg(root.join("tests/python/camera_check.py"))
        .env(PREFIX_ENV, &bus.prefix)
        .current_dir(&root)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "camera_check.py failed:\n{stdout}\n{stderr}"
    );
    let last = stdout.lines().last().unwrap_or_default();
    let figures: serde_json::Value = serde_json::from_str(last)
        .unwrap_or_else(|e| panic!("the last line is not the figures ({e}):\n{stdout}"));
    eprintln!("camera service: {figures}");
    // Gaussian noise of σ puts 0.27 % of the points beyond 3σ: the cloud is on the geometry
    // when its 99th percentile is within 3σ, no more than 0.5 % lie beyond (a bias or a left-
    // over table or sphere point would push more out), and none beyond 6σ.
    let p99 = figures["p99_sigma"].as_f64().expect("p99_sigma");
    let beyond3 = figures["beyond_3_sigma"].as_f64().expect("beyond_3_sigma");
    let beyond6 = figures["beyond_6_sigma"].as_f64().expect("beyond_6_sigma");
    let points = figures["points"].as_f64().expect("points");
    assert!(p99 <= 3.0, "p99 {p99:.2} σ off the geometry");
    assert!(
        beyond3 <= 0.005 * points,
        "{beyond3} of {points} points beyond 3σ"
    );
    assert_eq!(beyond6, 0.0, "points beyond 6σ: {figures}");
}
