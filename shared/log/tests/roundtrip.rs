//! Write → read back → check → truncate → recover, on real files.

use std::collections::BTreeMap;
use std::path::Path;

use knead_blocks::{Block, BlockKind, Plan, RobotState, as_bytes, boxed_zeroed, with_block};
use knead_log::{LogWriter, LogWriterOptions, RunMetadata, StreamEnd, check, recover};

fn write_run(path: &Path, per_kind: u64, finish: bool) {
    let meta = RunMetadata {
        monotonic_to_unix_ns: 1_700_000_000_000_000_000,
        entries: BTreeMap::from([("machine".to_string(), "test".to_string())]),
    };
    let mut w = LogWriter::create(path, &meta, &LogWriterOptions::default()).unwrap();
    for i in 1..=per_kind {
        for kind in BlockKind::ALL {
            with_block!(kind, B => {
                let mut b = boxed_zeroed::<B>();
                b.header_mut().seq = i;
                b.header_mut().stamp_ns = i * 1_000_000;
                w.write_block(kind, as_bytes(b.as_ref()), i * 1_000_000 + 10).unwrap();
            });
        }
        if i % 50 == 0 {
            w.flush().unwrap();
        }
    }
    if finish {
        w.finish().unwrap();
    } else {
        w.flush().unwrap();
        std::mem::forget(w); // like a killed writer: no summary, no footer
    }
}

#[test]
fn a_complete_log_checks_clean() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 200, true);
    let report = check(&path).unwrap();
    assert!(report.ok(), "{report:?}");
    for kind in BlockKind::ALL {
        let t = &report.topics[&kind.topic()];
        assert_eq!(t.count, 200, "{}", kind.topic());
        assert_eq!(t.gaps, 0);
        assert_eq!(t.schema, kind.info().schema_name());
        assert!((t.rate_hz() - 1000.0).abs() < 1e-6, "{}", t.rate_hz());
    }
    let meta = &report.metadata["knead"];
    assert_eq!(meta["monotonic_to_unix_offset_ns"], "1700000000000000000");
    assert_eq!(meta["machine"], "test");
    assert!(meta.contains_key("layout_hash.RobotState"));
}

#[test]
fn sequence_gaps_are_counted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gaps.mcap");
    let mut w =
        LogWriter::create(&path, &RunMetadata::default(), &LogWriterOptions::default()).unwrap();
    for seq in [1u64, 2, 3, 7, 8, 10] {
        let mut s = boxed_zeroed::<RobotState>();
        s.header.seq = seq;
        w.write_block(BlockKind::RobotState, as_bytes(s.as_ref()), seq)
            .unwrap();
    }
    w.finish().unwrap();
    let report = check(&path).unwrap();
    let t = &report.topics["/knead/robot/state"];
    assert_eq!((t.count, t.gaps, t.gap_events), (6, 4, 2));
    assert!(!report.ok());
}

#[test]
fn invalid_blocks_are_counted_not_hidden() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nan.mcap");
    let mut w =
        LogWriter::create(&path, &RunMetadata::default(), &LogWriterOptions::default()).unwrap();
    let mut p = boxed_zeroed::<Plan>();
    p.header.seq = 1;
    p.knot_count = 1;
    p.knot_dt_ns = 1;
    p.ee_position[0] = f64::NAN;
    w.write_block(BlockKind::Plan, as_bytes(p.as_ref()), 1)
        .unwrap();
    w.finish().unwrap();
    assert_eq!(check(&path).unwrap().topics["/knead/plan"].invalid, 1);
}

#[test]
fn a_killed_writer_recovers_every_completed_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let killed = dir.path().join("killed.mcap");
    write_run(&killed, 300, false);
    // Cut into the last bytes as a kill mid-write would.
    let len = std::fs::metadata(&killed).unwrap().len();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&killed)
        .unwrap();
    f.set_len(len - 7).unwrap();

    let before = check(&killed).unwrap();
    assert!(
        matches!(before.end, StreamEnd::Truncated { .. }),
        "{:?}",
        before.end
    );
    let out = dir.path().join("recovered.mcap");
    let report = recover(&killed, &out).unwrap();
    let after = check(&out).unwrap();
    assert!(after.ok(), "{after:?}");
    // Flushed every 50 samples: everything up to the last complete flush survives.
    for kind in BlockKind::ALL {
        let n = after.topics[&kind.topic()].count;
        assert!(n >= 250, "{}: {n}", kind.topic());
        assert_eq!(n, report.kept.topics[&kind.topic()].count);
    }
    assert!(report.lost_bytes > 0);
}

#[test]
fn garbage_and_truncated_headers_are_reported_not_panicked() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [
        ("empty.mcap", Vec::new()),
        ("garbage.mcap", b"this is not an mcap file at all".to_vec()),
        ("magic-only.mcap", b"\x89MCAP0\r\n".to_vec()),
        (
            "random.mcap",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let report = check(&path).unwrap();
        assert!(!report.ok(), "{name}");
        assert!(!report.end.is_complete(), "{name}");
        assert!(
            recover(&path, &dir.path().join("out.mcap")).is_err(),
            "{name}"
        );
    }
}
