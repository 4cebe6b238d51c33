//! Gateway configuration files: the shipped ones load; each bad value is refused naming the
//! file and the field, with what was expected.

use std::path::{Path, PathBuf};

use knead_blocks::BlockKind;
use knead_gateway::config::{ConfigError, load, parse};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

const GOOD: &str = r#"
[gateway]
host = "rt"
peer = "workstation"
listen = ["tcp/10.77.0.1:7447"]
export = ["robot/state", "camera/points"]
import = ["estimate/deformable", "plan"]
"#;

#[test]
fn the_shipped_two_host_configs_load_and_mirror_each_other() {
    let rt = load(&root().join("shared/launch/gateway-rt.toml")).unwrap();
    let ws = load(&root().join("shared/launch/gateway-workstation.toml")).unwrap();
    assert_eq!((rt.host.as_str(), rt.peer.as_str()), ("rt", "workstation"));
    assert_eq!((ws.host.as_str(), ws.peer.as_str()), ("workstation", "rt"));
    // What one host exports the other imports, and nothing crosses twice.
    let mut a = rt.export.clone();
    let mut b = ws.import.clone();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    let mut a = ws.export.clone();
    let mut b = rt.import.clone();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    assert!(rt.import.contains(&BlockKind::Plan));
    assert!(ws.import.contains(&BlockKind::RobotState));
}

#[test]
fn defaults_are_documented_values() {
    let c = parse(GOOD, Path::new("g.toml")).unwrap();
    assert_eq!(c.clock_probe_period, 0.1);
    assert_eq!(c.link_timeout, 0.3);
    assert!(c.connect.is_empty());
}

fn refusal(text: &str) -> String {
    let e = parse(text, Path::new("conf/gw.toml")).unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("conf/gw.toml"), "{msg}");
    msg
}

#[test]
fn an_unknown_service_is_refused_naming_the_field_and_the_known_ones() {
    let msg = refusal(&GOOD.replace("\"plan\"]", "\"plans\"]"));
    assert!(msg.contains("gateway.import[1]"), "{msg}");
    assert!(msg.contains("unknown service \"plans\""), "{msg}");
    assert!(msg.contains("robot/state"), "{msg}");
}

#[test]
fn a_bad_address_is_refused_naming_the_field() {
    for bad in [
        "tcp/10.77.0:7447",
        "udp/10.77.0.1:7447",
        "tcp/10.77.0.1",
        "tcp/10.77.0.1:0",
    ] {
        let msg = refusal(&GOOD.replace("tcp/10.77.0.1:7447", bad));
        assert!(msg.contains("gateway.listen[0]"), "{msg}");
        assert!(
            msg.contains("expected a zenoh endpoint tcp/IP:PORT"),
            "{msg}"
        );
    }
    let msg = refusal(&GOOD.replace(
        "listen = [\"tcp/10.77.0.1:7447\"]",
        "listen = []\nconnect = [\"tcp/10.77.0.2:7447\", \"10.77.0.3:7447\"]",
    ));
    assert!(msg.contains("gateway.connect[1]"), "{msg}");
}

#[test]
fn other_bad_values_are_refused_naming_the_field() {
    let cases: [(&str, &str, &str); 7] = [
        ("host = \"rt\"", "host = \"rt box\"", "gateway.host"),
        ("peer = \"workstation\"", "peer = \"rt\"", "gateway.peer"),
        (
            "listen = [\"tcp/10.77.0.1:7447\"]",
            "listen = []",
            "gateway.listen",
        ),
        (
            "import = [\"estimate/deformable\", \"plan\"]",
            "import = [\"plan\", \"robot/state\"]",
            "gateway.import[1]",
        ),
        (
            "export = [\"robot/state\", \"camera/points\"]",
            "export = [\"robot/state\", \"robot/state\"]",
            "gateway.export[1]",
        ),
        (
            "import = [\"estimate/deformable\", \"plan\"]",
            "import = [\"plan\"]\nlink_timeout = -1.0",
            "gateway.link_timeout",
        ),
        (
            "import = [\"estimate/deformable\", \"plan\"]",
            "import = [\"plan\"]\nclock_probe_period = 0.5\nlink_timeout = 0.2",
            "gateway.link_timeout",
        ),
    ];
    for (from, to, field) in cases {
        let text = GOOD.replace(from, to);
        assert_ne!(text, GOOD, "{from}");
        let msg = refusal(&text);
        assert!(msg.contains(field), "{to}: {msg}");
        assert!(
            msg.contains("expected") || msg.contains("twice") || msg.contains("also exported"),
            "{msg}"
        );
    }
}

#[test]
fn syntax_and_unknown_keys_name_the_line() {
    let e = parse(
        &GOOD.replace("host = \"rt\"", "host = \"rt\"\nhsot = \"x\""),
        Path::new("gw.toml"),
    )
    .unwrap_err();
    assert!(matches!(e, ConfigError::Syntax { line: 4, .. }), "{e}");
    assert!(e.to_string().contains("hsot"), "{e}");
    let e = load(Path::new("/nonexistent/gw.toml")).unwrap_err();
    assert!(e.to_string().starts_with("/nonexistent/gw.toml"), "{e}");
}
