//! The FCI backend against a real protocol peer: PyPI franka-sim 1.1.7 (MuJoCo FR3, the
//! 20-lost-cycles reflex and the FCI motion limits enforced), started in a network namespace
//! of its own (`unshare -n`) with `knead-bridge --robot fci://127.0.0.1` beside it
//! (`knead_bridge::scenario`). The test is the planner: hold the pose for 2 s, then 5 cm along
//! x at 2.5 cm/s. It asserts what scheduling cannot change: no reflex, the tracking bounds and
//! the torque-rate limit on every command the bridge sent (read off the bus, not its own
//! statistics); the loss rate is a bench figure (`knead bench bridge`).

use knead_bridge::scenario::{ScenarioSetup, run_line_scenario};
use knead_tests::{TestBus, venv_python, workspace_bin, workspace_root};

#[test]
fn fci_bridge_holds_and_follows_a_line_on_franka_sim() {
    let bus = TestBus::new("fci");
    let dir = tempfile::tempdir().unwrap();
    let fr3 = std::env::var_os("KNEAD_FR3_MJCF")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target/franka-sim/fr3.xml"));
    assert!(
        fr3.exists(),
        "{} is missing: `cargo xtask test` unpacks it",
        fr3.display()
    );
    let setup = ScenarioSetup {
        bridge: workspace_bin("knead-bridge"),
        server: venv_python().with_file_name("run-franka-sim-server"),
        fr3_mjcf: fr3,
        scene: workspace_root().join("tests/data/fci_scene.toml"),
        prefix: bus.prefix.clone(),
        dir: dir.path().to_path_buf(),
        seconds: 4.5,
        bridge_rt: Default::default(),
    };
    let r = run_line_scenario(&setup).unwrap();
    eprintln!("franka-sim: {r:?}");
    assert!(r.hold_error_mm <= 2.0, "hold error {} mm", r.hold_error_mm);
    // Measured 0.3–4.9 mm: the error grows with the states the VM loses (a 292 Hz state rate
    // on a slow day gave 4.9 mm). 10 mm cannot be failed by lateness; a bridge that does not
    // follow the 5 cm line fails it.
    assert!(r.line_error_mm <= 10.0, "line error {} mm", r.line_error_mm);
    // Counts of packets depend on how many the VM delivered (4 384 pairs on a slow day):
    // enough that the torque steps were measured over seconds of control.
    assert!(
        r.command_pairs >= 2000,
        "the torque steps were measured over {} command pairs",
        r.command_pairs
    );
    assert!(
        r.max_torque_step_nm <= 1.0 + 1e-9,
        "torque step {}",
        r.max_torque_step_nm
    );
    assert!(!r.reflex, "a reflex fired");
    // What the wall clock decides — states lost, whether a late plan made the bridge hold for
    // a moment — is `knead bench bridge`'s figure, not a pass/fail here: on a shared 2-core
    // machine it depends on the load beside the test. The tracking bounds above catch a
    // bridge that holds for long or does not follow.
    assert!(r.ticks >= 2000, "{} ticks", r.ticks);
}

#[test]
fn no_robot_at_the_address_is_a_clear_connection_error() {
    let bus = TestBus::new("fcinone");
    // Nothing listens inside a fresh network namespace.
    let out = std::process::Command::new("unshare")
        .args(["-n", "bash", "-c"])
        .arg(format!(
            "ip link set lo up; exec {} --scene {} --robot fci://127.0.0.1 --fci-realtime ignore",
            workspace_bin("knead-bridge").display(),
            workspace_root().join("tests/data/fci_scene.toml").display()
        ))
        .env(knead_bus::PREFIX_ENV, &bus.prefix)
        .output()
        .expect("unshare -n");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("fci://127.0.0.1: cannot connect"), "{err}");
    assert!(!err.contains("panicked"));
}
