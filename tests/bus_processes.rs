//! Two real processes on real iceoryx2 services: every block type crosses intact, and a binary
//! with another block layout is refused with both hashes named.

use std::io::Write;
use std::os::unix::fs::PermissionsExt;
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

/// The peer as another uid: as root, `setpriv` to nobody (65534); otherwise a user namespace
/// (`unshare --map-root-user --map-auto`: our uid is root inside, uid 1 inside is the first uid
/// of our /etc/subuid range) and `setpriv` to that second uid. Without either the test fails
/// and says why: the README's security claim rests on it, so it never passes by skipping.
fn as_another_uid(peer_args: &[&str]) -> Command {
    // SAFETY: geteuid has no preconditions.
    let mut c = if unsafe { libc::geteuid() } == 0 {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"]);
        c
    } else {
        let mut c = Command::new("unshare");
        c.args([
            "--map-root-user",
            "--map-auto",
            "setpriv",
            "--reuid=1",
            "--regid=1",
            "--clear-groups",
        ]);
        c
    };
    c.arg(PEER).args(peer_args);
    c
}

/// The files of the services on `prefix`: data segments and management files in /dev/shm,
/// static configs under iceoryx2's root, named after the prefix. (The global management files
/// iceoryx2 shares between all its users are not a service's and are left out.)
fn service_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut walk = vec![
        std::path::PathBuf::from("/dev/shm"),
        std::path::PathBuf::from("/tmp/iceoryx2"),
    ];
    while let Some(dir) = walk.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if path.is_dir() {
                walk.push(path);
            } else if name.starts_with(prefix) && !name.ends_with(".global_mgmt") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn another_user_can_neither_read_nor_publish_robot_commands() {
    let bus = TestBus::new("uid");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let _commands = node
        .publisher::<knead_blocks::RobotCommand>()
        .create()
        .unwrap();
    let out = as_another_uid(&["open-command"])
        .env(PREFIX_ENV, &bus.prefix)
        .output()
        .expect("setpriv / unshare (util-linux)");
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("another uid: {} {}", text.trim(), err.trim());
    assert!(
        !text.trim().is_empty(),
        "the peer did not run as another uid (needs root, or user namespaces with a \
         /etc/subuid range for this user): {err}"
    );
    assert!(
        text.starts_with("refused"),
        "another uid got in: {text} {err}"
    );
    // The files behind the service, not only the node directory: iceoryx2's static configs
    // and the data segments in /dev/shm carry the bus prefix in their names. Each is
    // owner-only, and another uid opens none of them for reading or writing.
    let files = service_files(&bus.prefix);
    assert!(
        files.iter().any(|f| f.starts_with("/dev/shm")),
        "no data segment of the prefix in /dev/shm: {files:?}"
    );
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    let args: Vec<String> = std::iter::once("open-files".to_string())
        .chain(files.iter().map(|f| f.display().to_string()))
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = as_another_uid(&args).output().expect("setpriv / unshare");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("another uid on {} files: {}", files.len(), text.trim());
    assert!(
        text.contains(&format!("tried {}", files.len())),
        "the file peer did not run: {text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!text.contains("opened"), "another uid opened: {text}");
}
