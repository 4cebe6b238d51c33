//! `knead replay` and `knead latency` on logs whose contents the test constructs: a replay
//! delivers every sample in order with its payload intact; with the recorded spacing it takes
//! about as long as the log (loosely); latency percentiles equal the exact nearest-rank ones.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use knead_blocks::{
    BlockKind, HEADER_FLAG_REPLAYED, RobotCommand, RobotState, as_bytes, boxed_zeroed,
};
use knead_bus::{BusNode, PREFIX_ENV};
use knead_log::{LogWriter, LogWriterOptions, RunMetadata};
use knead_tests::{TestBus, knead_ok, wait_until, workspace_bin};

fn state(seq: u64, stamp: u64) -> Box<RobotState> {
    let mut s = boxed_zeroed::<RobotState>();
    s.header.seq = seq;
    s.header.stamp_ns = stamp;
    s.header.scene_time_ns = seq as i64 * 1_000_000;
    s.ee_position = [seq as f64 * 1e-3, -0.5, 0.25];
    s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
    s.q[3] = seq as f64;
    s
}

/// A log of `n` robot states `spacing_ns` apart (publish stamp = receive time).
fn state_log(path: &Path, n: u64, spacing_ns: u64) {
    let mut w =
        LogWriter::create(path, &RunMetadata::default(), &LogWriterOptions::default()).unwrap();
    for k in 1..=n {
        let t = 1_000_000_000 + k * spacing_ns;
        w.write_block(BlockKind::RobotState, as_bytes(&*state(k, t)), t)
            .unwrap();
    }
    w.finish().unwrap();
}

fn replay(bus: &TestBus, file: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(workspace_bin("knead"))
        .arg("replay")
        .arg(file)
        .args(extra)
        .env(PREFIX_ENV, &bus.prefix)
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn replay_delivers_every_sample_in_order_with_its_payload() {
    let bus = TestBus::new("replay");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("states.mcap");
    let n = 500;
    state_log(&file, n, 1_000_000);
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let sub = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let mut child = replay(&bus, &file, &["--no-sleep"]);
    let mut got = Vec::new();
    assert!(
        wait_until(Duration::from_secs(30), || {
            while let Some(s) = sub.receive().unwrap() {
                got.push(*s);
            }
            got.len() as u64 >= n
        }),
        "{} of {n} samples",
        got.len()
    );
    assert!(child.wait().unwrap().success());
    for (k, s) in got.iter().enumerate() {
        let want = state(k as u64 + 1, 1_000_000_000 + (k as u64 + 1) * 1_000_000);
        assert_eq!(s.header.seq, want.header.seq, "in order, sequence kept");
        assert_eq!(s.header.flags & HEADER_FLAG_REPLAYED, HEADER_FLAG_REPLAYED);
        assert_eq!(
            s.header.original_stamp_ns, want.header.stamp_ns,
            "recorded stamp kept aside"
        );
        assert_ne!(
            s.header.stamp_ns, want.header.stamp_ns,
            "the replay's own stamp"
        );
        // Everything after the header is byte-identical.
        let h = std::mem::size_of::<knead_blocks::Header>();
        assert_eq!(&as_bytes(s)[h..], &as_bytes(&*want)[h..]);
    }
}

#[test]
fn replay_keeps_the_recorded_spacing_loosely() {
    let bus = TestBus::new("replayt");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("states.mcap");
    state_log(&file, 41, 10_000_000); // 400 ms of log
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let sub = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let start = Instant::now();
    let mut child = replay(&bus, &file, &[]);
    let mut n = 0;
    assert!(wait_until(Duration::from_secs(30), || {
        n += std::iter::from_fn(|| sub.receive().unwrap()).count();
        n >= 41
    }));
    let took = start.elapsed();
    assert!(child.wait().unwrap().success());
    // Not a timing assertion on a loaded machine: only that it paced at all.
    assert!(
        took >= Duration::from_millis(350),
        "replayed 400 ms of log in {took:?}"
    );
}

/// Nearest-rank percentile in µs.
fn rank(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let r = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[r - 1] * 1e-3
}

#[test]
fn latency_percentiles_equal_the_exact_ones() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("stamps.mcap");
    let mut w =
        LogWriter::create(&file, &RunMetadata::default(), &LogWriterOptions::default()).unwrap();
    let (mut transport, mut compute, mut e2e, mut periods) = (vec![], vec![], vec![], vec![]);
    let mut stamp = 1_000_000_000u64;
    let mut last_state_stamp = 0;
    for k in 1..=1000u64 {
        // Robot states 1 ms apart, every 97th late by 0.8 ms.
        stamp += 1_000_000 + if k % 97 == 0 { 800_000 } else { 0 };
        let s = state(k, stamp);
        if k > 1 {
            periods.push((stamp - last_state_stamp) as f64);
        }
        last_state_stamp = stamp;
        w.write_block(BlockKind::RobotState, as_bytes(&*s), stamp)
            .unwrap();
        // The bridge's answer: received after a transport delay, published after compute.
        let t_ns = 3_000 + (k * 7919) % 20_000;
        let c_ns = 1_000 + (k * 104_729) % 50_000;
        let mut c = boxed_zeroed::<RobotCommand>();
        c.header.seq = k;
        c.header.set_input(0, &s.header, stamp + t_ns);
        c.header.stamp_ns = stamp + t_ns + c_ns;
        c.header.origin_stamp_ns = stamp - 2_000;
        c.target_orientation = [0.0, 0.0, 0.0, 1.0];
        transport.push(t_ns as f64);
        compute.push(c_ns as f64);
        e2e.push((t_ns + c_ns + 2_000) as f64);
        w.write_block(BlockKind::RobotCommand, as_bytes(&*c), c.header.stamp_ns)
            .unwrap();
    }
    w.finish().unwrap();
    let out = knead_ok(&[
        "latency".as_ref(),
        file.as_os_str(),
        "--json".as_ref(),
        "--deadline-us".as_ref(),
        "1500".as_ref(),
    ]);
    let r: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let bridge = &r["stages"]["bridge"];
    let mut want: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    want.insert("transport_us", transport);
    want.insert("compute_us", compute);
    want.insert("end_to_end_us", e2e);
    for (metric, v) in want.iter_mut() {
        for (key, q) in [("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("p999", 0.999)] {
            let got = bridge[*metric][key].as_f64().unwrap();
            assert!(
                (got - rank(v, q)).abs() < 1e-9,
                "{metric} {key}: {got} vs {}",
                rank(v, q)
            );
        }
        assert_eq!(bridge[*metric]["count"], 1000);
        let max = v.iter().copied().fold(0.0, f64::max) * 1e-3;
        assert!((bridge[*metric]["max"].as_f64().unwrap() - max).abs() < 1e-9);
    }
    let robot = &r["loops"]["robot"];
    assert_eq!(
        robot["deadline_misses"], 10,
        "states 97, 194, … 970 were late"
    );
    assert_eq!(robot["ticks"], 1000);
    let p99 = robot["period_us"]["p99"].as_f64().unwrap();
    assert!((p99 - rank(&mut periods, 0.99)).abs() < 1e-9);
}
