//! A run's MCAP opens in Foxglove: the shipped real-time set (depth camera) records `/tf`,
//! `/dough`, `/scene` and `/judge/surface`; the Python `mcap` reader decodes each by the
//! schema embedded in the file, every frame a message places something in resolves through
//! `/tf` at its stamp, and the shipped layout (tools/foxglove) passes its JSON schema and
//! names only topics and numeric fields the log has.

use std::process::Command;

use knead_tests::{TestBus, launch_summary, shipped_launch, venv_python, workspace_root};

#[test]
fn every_foxglove_topic_decodes_and_every_frame_resolves_through_tf() {
    let root = workspace_root();
    let dir = tempfile::tempdir().unwrap();
    let text = shipped_launch("sim.toml", &dir.path().join("run"))
        .replace("\"--realtime\",", "\"--realtime\", \"--pace\", \"0.5\",");
    let launch = dir.path().join("sim.toml");
    std::fs::write(&launch, text).unwrap();
    let bus = TestBus::new("fox");
    let s = launch_summary(&launch, &dir.path().join("run"), 2.0, &bus);
    assert_eq!(s["log"]["complete"], true, "{}", s["log"]);
    let mcap = dir.path().join("run/run.mcap");
    let out = Command::new(venv_python())
        .arg(root.join("tests/python/foxglove_check.py"))
        .arg(&mcap)
        .arg("--layout")
        .arg(root.join("tools/foxglove/knead-layout.json"))
        .arg("--schema")
        .arg(root.join("tools/foxglove/layout.schema.json"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    let r: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    eprintln!("foxglove: {r}");
    let frames: Vec<&str> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    for f in ["table", "ee", "camera", "network"] {
        assert!(frames.contains(&f), "/tf lacks `{f}`: {r}");
    }
    assert!(r["layout_topics"].as_u64().unwrap() >= 6, "{r}");
    for topic in ["/scene", "/tf", "/dough", "/judge/surface"] {
        assert!(r["counts"][topic].as_u64().unwrap() > 10, "{r}");
    }
}
