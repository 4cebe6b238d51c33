//! The recorder as a real process: every sample of every block lands in the MCAP, read back
//! by the Python `mcap` + `mcap-ros2-support` readers field by field; a `kill -9` mid-run
//! loses only the open chunk and `knead log recover` keeps every completed one; damaged
//! files give clear errors, never a panic.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use knead_bus::PREFIX_ENV;
use knead_tests::{
    Guarded, TestBus, output_ok, shallowest_buffer, venv_python, wait_until, workspace_bin,
    workspace_root,
};
use serde_json::Value;

const PEER: &str = env!("CARGO_BIN_EXE_knead-test-peer");

fn start_recorder(prefix: &str, out: &Path, flush_ms: u32) -> Guarded {
    start_recorder_with(prefix, out, flush_ms, &[])
}

fn start_recorder_with(prefix: &str, out: &Path, flush_ms: u32, extra: &[&str]) -> Guarded {
    let mut recorder = Guarded::spawn(
        Command::new(workspace_bin("knead-recorder"))
            .arg("--out")
            .arg(out)
            .args(["--flush-ms", &flush_ms.to_string()])
            .args(extra)
            .env(PREFIX_ENV, prefix)
            .stderr(Stdio::piped()),
    );
    let mut err = BufReader::new(recorder.0.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.contains("ready"), "recorder did not start: {line}");
    std::thread::spawn(move || for _ in err.lines() {});
    recorder
}

fn knead(args: &[&str]) -> Output {
    Command::new(workspace_bin("knead"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs the test peer publishing `count` samples of every block `period_us` apart once one
/// subscriber (the recorder) is on every service; waits for it to finish.
fn publish_pattern(prefix: &str, count: u32, period_us: u32) {
    let mut peer = Guarded::spawn(
        Command::new(PEER)
            .args([
                "publish-pattern",
                &count.to_string(),
                "1",
                &period_us.to_string(),
            ])
            .env(PREFIX_ENV, prefix)
            .stdout(Stdio::null()),
    );
    assert!(
        peer.wait_timeout(Duration::from_secs(30))
            .unwrap()
            .success()
    );
}

/// `knead log check FILE --json`, which must pass; its report.
fn check_passes(file: &Path) -> Value {
    let check = knead(&["log", "check", file.to_str().unwrap(), "--json"]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
    let report = json_of(&check);
    assert_eq!(report["ok"], true);
    report
}

/// `knead log check FILE --json` on a file that must be complete, with every message
/// decodable (gaps allowed; the test pattern is not meant to pass block validation); its
/// report.
fn check_intact(file: &Path) -> Value {
    let check = knead(&["log", "check", file.to_str().unwrap(), "--json"]);
    let report = json_of(&check);
    assert_eq!(report["complete"], true, "{report}");
    assert_eq!(report["unknown_channel_messages"], 0, "{report}");
    for (topic, t) in report["topics"].as_object().unwrap() {
        assert_eq!(t["undecodable"], 0, "{topic}");
        if t["gaps"] != 0 {
            eprintln!("{topic}: {} samples not drained in time", t["gaps"]);
        }
    }
    report
}

fn json_of(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn every_field_of_every_block_reads_back_with_the_python_mcap_reader() {
    let bus = TestBus::new("rec");
    let prefix = bus.prefix.clone();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run.mcap");
    // The 12 edges of a cube's vertices 0..8 drawn as joints in /scene.
    let joints = "0-1,2-3,4-5,6-7,0-2,1-3,4-6,5-7,0-4,1-5,2-6,3-7";
    let mut recorder = start_recorder_with(&prefix, &file, 500, &["--joints", joints]);
    // No more samples than the shallowest service buffer holds: however late a loaded machine
    // schedules the recorder, nothing is overwritten before it drains.
    let n = shallowest_buffer() as u32;
    publish_pattern(&prefix, n, 2000);
    std::thread::sleep(Duration::from_millis(200));
    recorder.signal(libc::SIGINT);
    let status = recorder
        .wait_timeout(Duration::from_secs(20))
        .expect("recorder exits");
    assert!(status.success(), "{status}");

    let report = check_passes(&file);
    for kind in knead_blocks::BlockKind::ALL {
        let t = &report["topics"][kind.topic()];
        assert_eq!(t["count"], n, "{}", kind.topic());
        assert_eq!(t["gaps"], 0);
    }

    let read = Command::new(venv_python())
        .arg(workspace_root().join("tests/python/read_mcap.py"))
        .arg(&file)
        .arg(n.to_string())
        .arg("12")
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "python reader: {}\n{}",
        String::from_utf8_lossy(&read.stdout),
        String::from_utf8_lossy(&read.stderr)
    );
}

#[test]
fn a_killed_recorder_loses_only_the_open_chunk_and_recovers() {
    let bus = TestBus::new("kill");
    let prefix = bus.prefix.clone();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("killed.mcap");
    let mut recorder = start_recorder(&prefix, &file, 100);
    let mut peer = Guarded::spawn(
        Command::new(PEER)
            .args(["publish-until-killed", "1000"])
            .env(PREFIX_ENV, &prefix)
            .stdout(Stdio::piped()),
    );
    assert_eq!(peer.stdout_line(), "ready");
    // Kill only once several chunks are on disk (the recorder flushes every 100 ms).
    let flushed = wait_until(Duration::from_secs(30), || {
        std::fs::metadata(&file)
            .map(|m| m.len() > 256 * 1024)
            .unwrap_or(false)
    });
    assert!(flushed, "the recorder wrote nothing");
    recorder.signal(libc::SIGKILL);
    recorder
        .wait_timeout(Duration::from_secs(5))
        .expect("killed");
    drop(peer);

    // The damaged file is reported as such.
    let check = knead(&["log", "check", file.to_str().unwrap(), "--json"]);
    assert_eq!(check.status.code(), Some(1), "a truncated file is not ok");
    assert_eq!(json_of(&check)["complete"], false);

    // An independent streaming reader: how many messages do the completed chunks hold?
    let stream = |f: &Path| -> Value {
        let out = output_ok(
            Command::new(venv_python())
                .arg(workspace_root().join("tests/python/stream_count.py"))
                .arg(f),
        );
        serde_json::from_slice(&out).unwrap()
    };
    let readable = stream(&file)["messages"].as_u64().unwrap();
    assert!(readable > 0, "completed chunks are readable");

    let recovered = dir.path().join("recovered.mcap");
    let out = knead(&[
        "log",
        "recover",
        file.to_str().unwrap(),
        recovered.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = json_of(&out);
    assert_eq!(
        report["kept_messages"], readable,
        "every message of every completed chunk"
    );

    // Samples the live recorder could not drain in time on a loaded machine show as gaps
    // (a capacity figure, measured by `knead bench bus`); recovery must keep the rest.
    let checked = check_intact(&recovered);
    assert_eq!(checked["messages"], readable);
    let after = stream(&recovered);
    assert_eq!(after["complete"], true);
    assert_eq!(after["messages"], readable);
}

#[test]
fn damaged_mcap_files_give_one_clear_error_and_no_panic() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    record_small_log(&good);
    let good_bytes = std::fs::read(&good).unwrap();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.mcap", Vec::new()),
        ("garbage.mcap", b"PK\x03\x04 definitely not mcap".to_vec()),
        ("magic-only.mcap", good_bytes[..8].to_vec()),
        ("half.mcap", good_bytes[..good_bytes.len() / 2].to_vec()),
        ("flipped.mcap", {
            let mut b = good_bytes.clone();
            let mid = b.len() / 3;
            b[mid] ^= 0xff;
            b[mid + 1] ^= 0xff;
            b
        }),
    ];
    for (name, bytes) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        for args in [vec!["log", "check"], vec!["log", "info"]] {
            let mut a = args.clone();
            a.push(path.to_str().unwrap());
            let out = knead(&a);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(!stderr.contains("panicked"), "{name} {args:?}: {stderr}");
            if args[1] == "check" {
                assert_ne!(out.status.code(), Some(0), "{name}: must not pass");
            }
        }
    }
    let missing = knead(&["log", "check", "/nonexistent/run.mcap"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/run.mcap"));

    let out_path = dir.path().join("out.mcap");
    let garbage = dir.path().join("garbage.mcap");
    let out = knead(&[
        "log",
        "recover",
        garbage.to_str().unwrap(),
        out_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("garbage.mcap"));
    assert!(!out_path.exists(), "no partial output");
}

/// Records a small, complete log through the real recorder, stopped with SIGTERM.
fn record_small_log(path: &Path) {
    let bus = TestBus::new("small");
    let prefix = bus.prefix.clone();
    let mut recorder = start_recorder(&prefix, path, 50);
    publish_pattern(&prefix, shallowest_buffer() as u32, 500);
    recorder.signal(libc::SIGTERM); // SIGTERM finishes the file like SIGINT
    assert!(
        recorder
            .wait_timeout(Duration::from_secs(20))
            .unwrap()
            .success()
    );
    check_passes(path);
}
