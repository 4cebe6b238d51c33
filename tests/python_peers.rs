//! A Python iceoryx2 subscriber (PyPI `iceoryx2`, with the ctypes mirrors shipped in
//! tools/python/knead_blocks.py) receives every block type from a Rust process, field for
//! field.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use knead_bus::PREFIX_ENV;
use knead_tests::{Guarded, TestBus, venv_python, workspace_root};

const PEER: &str = env!("CARGO_BIN_EXE_knead-test-peer");

#[test]
fn a_python_iceoryx2_subscriber_receives_every_block_from_rust() {
    let bus = TestBus::new("py");
    let prefix = bus.prefix.clone();
    const N: u32 = 5;
    // The Rust publisher creates the services and waits for one subscriber on each.
    let mut rust = Guarded::spawn(
        Command::new(PEER)
            .args(["publish-pattern", &N.to_string(), "1", "2000"])
            .env(PREFIX_ENV, &prefix)
            .stdout(Stdio::null()),
    );
    let mut python = Guarded::spawn(
        Command::new(venv_python())
            .arg(workspace_root().join("tests/python/iox2_subscriber.py"))
            .arg(&prefix)
            .arg(N.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    let mut out = BufReader::new(python.0.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready", "python subscriber did not start");
    assert!(
        rust.wait_timeout(Duration::from_secs(30))
            .expect("rust peer")
            .success()
    );
    let status = python
        .wait_timeout(Duration::from_secs(30))
        .expect("python exits");
    let mut result = String::new();
    out.read_line(&mut result).unwrap();
    let mut err = String::new();
    let _ = std::io::Read::read_to_string(&mut python.0.stderr.take().unwrap(), &mut err);
    assert!(status.success(), "python: {result} {err}");
    let counts: serde_json::Value = serde_json::from_str(&result).unwrap();
    for kind in knead_blocks::BlockKind::ALL {
        assert_eq!(counts[kind.service()], N, "{result}");
    }
}
