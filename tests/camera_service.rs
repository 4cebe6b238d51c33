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
    let max_sigma = figures["max_sigma"].as_f64().expect("max_sigma");
    assert!(
        max_sigma <= 3.0,
        "a point {max_sigma:.2} σ off the geometry"
    );
}
