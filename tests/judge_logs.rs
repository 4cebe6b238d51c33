//! `knead task judge` on real logs written by `knead sim run`: a block that is already flat
//! is judged reached from its first frame on; the default block, pressed once by the sphere,
//! is not (its top is at ≈ 37 mm, the press leaves a dent and a bulge). The judge reads only
//! the MCAP (the scene from its metadata), and draws its picture.

use std::path::Path;
use std::process::Command;

use knead_tests::{workspace_bin, workspace_root};

/// `knead sim run SCENE --seconds 1.5` into `out`, then `knead task judge out --json --png`.
fn simulate_and_judge(scene: &Path, out: &Path, png: &Path) -> serde_json::Value {
    let run = Command::new(workspace_bin("knead"))
        .args(["sim", "run"])
        .arg(scene)
        .args(["--seconds", "1.5", "--json", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let judge = Command::new(workspace_bin("knead"))
        .args(["task", "judge"])
        .arg(out)
        .arg("--json")
        .arg("--png")
        .arg(png)
        .output()
        .unwrap();
    assert!(
        judge.status.success(),
        "{}",
        String::from_utf8_lossy(&judge.stderr)
    );
    let png_bytes = std::fs::read(png).unwrap();
    assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG picture");
    serde_json::from_slice(&judge.stdout).unwrap()
}

fn mm(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn a_flat_log_is_reached_and_a_pressed_block_is_not() {
    let dir = tempfile::tempdir().unwrap();
    // Already flat: 2.7 cm of dough, target 2.5 ± 0.3 cm, the sphere 5 cm clear.
    let flat = simulate_and_judge(
        &workspace_root().join("tests/data/scenes/already_flat.toml"),
        &dir.path().join("flat.mcap"),
        &dir.path().join("flat.png"),
    );
    eprintln!("flat: {flat}");
    assert_eq!(flat["task"], "flatten");
    assert_eq!(flat["reached"], true, "{flat}");
    assert!(mm(&flat["reached_at_s"]) <= 0.1, "{flat}");
    let m = &flat["metrics"];
    assert!(mm(&m["p90_mm"]) <= 28.0 && mm(&m["max_mm"]) <= 31.0, "{m}");
    assert!(mm(&m["p50_mm"]) > 20.0, "the dough is still there: {m}");
    assert_eq!(flat["lost_particles"], 0);
    // The default block, pressed 2 cm in by the scene's script and lifted.
    let pressed = simulate_and_judge(
        &workspace_root().join("shared/scenes/flatten.toml"),
        &dir.path().join("press.mcap"),
        &dir.path().join("press.png"),
    );
    eprintln!("pressed: {pressed}");
    assert_eq!(pressed["reached"], false, "{pressed}");
    assert!(pressed["reached_at_s"].is_null());
    let start = &pressed["start"];
    let end = &pressed["metrics"];
    assert!(
        (mm(&start["p90_mm"]) - 37.0).abs() < 1.0,
        "settled top ≈ 37 mm: {start}"
    );
    assert!(mm(&end["p90_mm"]) > 28.0, "{end}");
    assert!(
        mm(&end["footprint_cm2"]) > mm(&start["footprint_cm2"]),
        "the press spread the block: {start} → {end}"
    );
    assert_eq!(end["particles"], start["particles"]);
    assert_eq!(pressed["lost_particles"], 0);
}
