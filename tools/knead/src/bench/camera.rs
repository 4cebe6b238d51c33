//! `knead bench camera`: the camera service's cost on this machine, in two parts, both run by
//! the venv's Python (knead-camera is Python):
//! - the pipeline per 640 × 480 depth frame (services/camera/bench.py): librealsense's own
//!   deprojection of the whole frame and a per-pixel ray grid as baselines in the same run,
//!   against the service's pipeline (crop, table plane, EE sphere, decimation);
//! - the service end to end (tests/python/camera_check.py --soak): the software device at
//!   30 Hz for `seconds`, frame arrival → `camera/points` published, frames lost and dropped.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Value, json};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> PathBuf {
    std::env::var_os("KNEAD_VENV_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/venv/bin/python"))
}

fn run_json(script: &Path, args: &[String]) -> Result<Value, String> {
    let py = python();
    let out = Command::new(&py)
        .arg(script)
        .args(args)
        .env(
            knead_bus::PREFIX_ENV,
            format!("kbench{}_", std::process::id()),
        )
        .output()
        .map_err(|e| {
            format!(
                "{}: {e} (run `cargo xtask test` once to create target/venv, or set KNEAD_VENV_PYTHON)",
                py.display()
            )
        })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "{} failed: {}{}",
            script.display(),
            stdout,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).map_err(|e| format!("{}: not JSON ({e}): {last}", script.display()))
}

/// Both parts as one JSON object.
pub fn run(frames: usize, seconds: f64) -> Result<Value, String> {
    let root = root();
    let pipeline = run_json(
        &root.join("services/camera/bench.py"),
        &["--frames".into(), frames.to_string()],
    )?;
    let service = run_json(
        &root.join("tests/python/camera_check.py"),
        &["--soak".into(), seconds.to_string()],
    )?;
    Ok(json!({ "frame": "640x480 z16", "pipeline_ms": pipeline, "service": service }))
}

/// A table of the report.
pub fn print(report: &Value) {
    println!("camera pipeline per 640 × 480 frame (ms):");
    println!("{:<40} {:>8} {:>8}", "", "p50", "p99");
    for (key, label) in [
        (
            "rs_pointcloud",
            "librealsense pointcloud + world (baseline)",
        ),
        ("ray_grid", "ray grid, whole frame (baseline)"),
        ("pipeline", "knead-camera pipeline"),
    ] {
        let v = &report["pipeline_ms"][key];
        println!(
            "{label:<40} {:>8.2} {:>8.2}",
            v["p50_ms"].as_f64().unwrap_or(f64::NAN),
            v["p99_ms"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let s = &report["service"];
    let ms = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "service, {} s at 30 Hz: {} frames published, {} lost, {} dropped; points p99 {:.2} σ off the geometry",
        s["soak_s"],
        s["frames"],
        s["frames_lost"],
        s["frames_dropped"],
        ms("p99_sigma"),
    );
    println!(
        "  frame arrival → camera/points: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        ms("latency_p50_ms"),
        ms("latency_p99_ms"),
        ms("latency_max_ms"),
    );
    println!(
        "  injection → camera/points (with librealsense's queue): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        ms("inject_to_publish_p50_ms"),
        ms("inject_to_publish_p99_ms"),
        ms("inject_to_publish_max_ms"),
    );
}
