//! Two real processes on real iceoryx2 services: every block type crosses intact, and a binary
//! with another block layout is refused with both hashes named.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use knead_blocks::testing::pattern_mismatch;
use knead_blocks::{Block, BlockKind, Message, RobotState, as_bytes, with_block};
use knead_bus::{BusNode, OpenError, PREFIX_ENV, Subscriber};
use knead_tests::{Guarded, TestBus, shallowest_buffer};

const PEER: &str = env!("CARGO_BIN_EXE_knead-test-peer");

trait Check {
    /// (seq, mismatch) of every buffered sample.
    fn drain(&self, out: &mut Vec<(u64, Option<String>)>);
}

impl<B: Block> Check for (BlockKind, Subscriber<B>) {
    fn drain(&self, out: &mut Vec<(u64, Option<String>)>) {
        while let Some(s) = self.1.receive().unwrap() {
            out.push((s.header().seq, pattern_mismatch(self.0, as_bytes::<B>(&s))));
        }
    }
}

#[test]
fn every_block_type_crosses_processes_with_every_field_intact() {
    let bus = TestBus::new("xproc");
    let prefix = bus.prefix.clone();
    let node = BusNode::create_on("knead-test", &prefix).unwrap();
    let subs: Vec<Box<dyn Check>> = BlockKind::ALL
        .into_iter()
        .map(|kind| {
            with_block!(kind, B => {
                let s = node
                    .subscriber::<B>()
                    .on_service(kind.service())
                    .every_sample()
                    .create()
                    .unwrap();
                Box::new((kind, s)) as Box<dyn Check>
            })
        })
        .collect();
    // More samples than the shallowest buffer, sent in acknowledged batches that fit it: a
    // loaded machine may delay the drain, never overwrite a sample (flow control, not timing).
    const N: u64 = 20;
    let batch = shallowest_buffer() as u64;
    assert!(
        batch < N,
        "the test must overflow one buffer without flow control"
    );
    let mut peer = Guarded::spawn(
        Command::new(PEER)
            .args([
                "publish-pattern",
                &N.to_string(),
                "1",
                "0",
                &batch.to_string(),
            ])
            .env(PREFIX_ENV, &prefix)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped()),
    );
    let mut got: Vec<Vec<(u64, Option<String>)>> = vec![Vec::new(); subs.len()];
    loop {
        let line = peer.stdout_line();
        let sent = match line.strip_prefix("sent ") {
            Some(k) => k.parse::<u64>().expect("sent K"),
            None if line == "done" => N,
            None => panic!("peer said {line:?}"),
        };
        let start = Instant::now();
        while got.iter().any(|g| (g.len() as u64) < sent) {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "samples up to {sent} never all came: {:?}",
                got.iter().map(Vec::len).collect::<Vec<_>>()
            );
            for (i, s) in subs.iter().enumerate() {
                s.drain(&mut got[i]);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if sent == N {
            break;
        }
        peer.0
            .stdin
            .as_mut()
            .unwrap()
            .write_all(b"more\n")
            .expect("ack the batch");
    }
    assert!(
        peer.wait_timeout(Duration::from_secs(10))
            .expect("peer exits")
            .success()
    );
    for (kind, samples) in BlockKind::ALL.iter().zip(&got) {
        let seqs: Vec<u64> = samples.iter().map(|(s, _)| *s).collect();
        assert_eq!(
            seqs,
            (1..=N).collect::<Vec<_>>(),
            "{kind:?}: every sample, in order"
        );
        for (seq, mismatch) in samples {
            assert_eq!(mismatch, &None, "{kind:?} sample {seq}");
        }
    }
}

#[test]
fn a_binary_with_another_block_layout_is_refused_naming_both_hashes() {
    let bus = TestBus::new("layout");
    let prefix = bus.prefix.clone();
    let mut peer = Guarded::spawn(
        Command::new(PEER)
            .arg("fake-layout")
            .env(PREFIX_ENV, &prefix)
            .stdout(Stdio::piped()),
    );
    assert_eq!(peer.stdout_line(), "ready");
    let node = BusNode::create_on("knead-test", &prefix).unwrap();
    let err = match node.subscriber::<RobotState>().create() {
        Err(e) => e,
        Ok(_) => panic!("must refuse a service with another layout"),
    };
    let ours = format!("{:016x}", RobotState::info().layout_hash());
    assert!(matches!(err, OpenError::LayoutMismatch { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("0123456789abcdef"), "{text}");
    assert!(text.contains(&ours), "{text}");
    assert!(text.contains("knead/robot/state"), "{text}");
    drop(peer);
}

#[test]
fn another_user_can_neither_read_nor_publish_robot_commands() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: needs root to run a peer as another uid (nobody)");
        return;
    }
    let bus = TestBus::new("uid");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let _commands = node
        .publisher::<knead_blocks::RobotCommand>()
        .create()
        .unwrap();
    let out = Command::new("setpriv")
        .args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            PEER,
            "open-command",
        ])
        .env(PREFIX_ENV, &bus.prefix)
        .output()
        .expect("setpriv (util-linux)");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("uid 65534: {}", text.trim());
    assert!(
        text.starts_with("refused"),
        "uid 65534 got in: {text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
