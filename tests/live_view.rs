//! The live view: `knead view` beside the shipped real-time set serves every block service
//! and the view channels over the Foxglove WebSocket protocol; a Python client (the PyPI
//! `websockets` package) connects, takes the advertisements, subscribes and decodes what
//! comes on every channel by its advertised schema. The set loses no sample with the viewer
//! attached, and the viewer reports what it lost itself.

use std::process::{Command, Stdio};

use knead_tests::{TestBus, shipped_launch, venv_python, workspace_bin, workspace_root};

#[test]
fn a_websocket_client_receives_every_channel_of_a_running_set() {
    let root = workspace_root();
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let port = 20_000 + std::process::id() % 10_000;
    let mut text = shipped_launch("sim.toml", &run_dir)
        .replace("\"--realtime\",", "\"--realtime\", \"--pace\", \"0.5\",");
    text.push_str(&format!(
        r#"
[[process]]
name = "view"
binary = "{knead}"
args = ["view", "--scene", "{{scene}}", "--listen", "127.0.0.1:{port}",
        "--stats-json", "{{run_dir}}/view.json"]
after = ["recorder"]
"#,
        knead = workspace_bin("knead").display(),
    ));
    let launch = dir.path().join("view-set.toml");
    std::fs::write(&launch, text).unwrap();
    let bus = TestBus::new("view");
    let set = Command::new(workspace_bin("knead"))
        .arg("launch")
        .arg(&launch)
        .args(["--duration", "8s", "--json"])
        .env(knead_bus::PREFIX_ENV, &bus.prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let topics = [
        "/knead/robot/state",
        "/knead/robot/command",
        "/knead/camera/points",
        "/knead/estimate/deformable",
        "/knead/plan",
        "/knead/bridge/status",
        "/knead/sim/truth",
        "/knead/sim/particles",
        "/scene",
        "/tf",
        "/dough",
        "/judge/surface",
    ];
    let client = Command::new(venv_python())
        .arg(root.join("tests/python/foxglove_ws_client.py"))
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg("10")
        .args(topics)
        .output()
        .unwrap();
    let out = set.wait_with_output().unwrap();
    let client_out = String::from_utf8_lossy(&client.stdout);
    assert!(
        client.status.success(),
        "client: {client_out}{}\nset: {}",
        String::from_utf8_lossy(&client.stderr),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("client received: {client_out}");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["log"]["complete"], true);
    assert_eq!(
        summary["log"]["lost_samples"], 0,
        "the recorder lost samples with a viewer attached"
    );
    let view: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("view.json")).unwrap()).unwrap();
    eprintln!("view: lost {} to a slow view", view["lost"]);
    assert!(view["lost"].is_u64(), "{view}");
    assert!(
        view["topics"]["/knead/robot/state"]["served"]
            .as_u64()
            .unwrap()
            > 0
    );
}
