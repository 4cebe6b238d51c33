//! Bad input reaches no one: corrupt, truncated and empty MCAP files give one clear error and
//! a non-zero exit from `knead log check`; a NaN command is rejected and counted by the sim,
//! and nothing non-finite comes out of it.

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
    }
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
