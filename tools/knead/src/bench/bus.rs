//! `knead bench bus`: every block at its nominal rate from this process to a subscriber in
//! another, event-driven and polling, over the knead wrapper, over bare iceoryx2 ports and
//! over a Unix-domain socket carrying the same bytes, all in one run; then the recorder's
//! highest sustained load with zero loss.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use knead_blocks::BlockKind;
use knead_bus::{BusNode, PREFIX_ENV, bus_config_with_prefix};
use serde_json::{Value, json};

use super::load::{drive, nominal_rates};
use super::ports::{KindSender, UdsSender, bare_senders, wrapped_senders};

/// Options of `knead bench bus`.
pub struct BusBenchOptions {
    /// Seconds per transport phase.
    pub seconds: f64,
    /// Record the event-driven phase to this file with `knead-recorder`.
    pub record: Option<PathBuf>,
    /// Seconds per recorder load level.
    pub level_seconds: f64,
}

struct Peer {
    child: Child,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    fn spawn(role: &str, prefix: &str, uds: Option<&Path>) -> Result<Peer, String> {
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut cmd = Command::new(exe);
        cmd.args(["bench", "bus-peer", "--role", role, "--prefix", prefix]);
        if let Some(p) = uds {
            cmd.arg("--uds").arg(p);
        }
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start the benchmark peer: {e}"))?;
        let stdout = BufReader::new(child.stdout.take().expect("piped"));
        Ok(Peer { child, stdout })
    }

    fn wait_ready(&mut self) -> Result<(), String> {
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .map_err(|e| e.to_string())?;
        if line.trim() == "ready" {
            Ok(())
        } else {
            Err(format!("benchmark peer did not start: {line:?}"))
        }
    }

    fn finish(mut self) -> Result<Value, String> {
        drop(self.child.stdin.take());
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .map_err(|e| e.to_string())?;
        let status = self.child.wait().map_err(|e| e.to_string())?;
        if !status.success() {
            return Err(format!("benchmark peer failed ({status})"));
        }
        serde_json::from_str(&line).map_err(|e| format!("bad peer output {line:?}: {e}"))
    }
}

fn send_all(senders: &mut [Box<dyn KindSender>], duration: Duration) -> Result<u64, String> {
    drive(duration, 1, |kind| senders[kind as usize].send())
}

fn recorder_exe() -> Result<PathBuf, String> {
    super::sibling_exe("knead-recorder")
}

struct RecorderProcess {
    child: Child,
    stats: PathBuf,
}

impl RecorderProcess {
    fn start(prefix: &str, out: &Path, stats: &Path) -> Result<Self, String> {
        let mut child = Command::new(recorder_exe()?)
            .arg("--out")
            .arg(out)
            .arg("--stats-json")
            .arg(stats)
            .arg("--flush-ms")
            .arg("250")
            .env(PREFIX_ENV, prefix)
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start knead-recorder: {e}"))?;
        let mut err = BufReader::new(child.stderr.take().expect("piped"));
        let mut line = String::new();
        err.read_line(&mut line).map_err(|e| e.to_string())?;
        if !line.contains("ready") {
            let _ = child.kill();
            return Err(format!("knead-recorder did not start: {line}"));
        }
        // Keep draining its stderr so it never blocks on a full pipe.
        std::thread::spawn(move || for _ in err.lines() {});
        Ok(RecorderProcess {
            child,
            stats: stats.to_path_buf(),
        })
    }

    fn cpu_seconds(&self) -> f64 {
        cpu_seconds(self.child.id())
    }

    fn stop(mut self) -> Result<Value, String> {
        // SAFETY: plain signal to our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let status = self.child.wait().map_err(|e| e.to_string())?;
        if !status.success() {
            return Err(format!("knead-recorder exited with {status}"));
        }
        let text = std::fs::read_to_string(&self.stats).map_err(|e| e.to_string())?;
        serde_json::from_str(&text).map_err(|e| e.to_string())
    }
}

/// utime + stime of a process (s), from /proc.
pub fn cpu_seconds(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    let after = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields after the command: state is index 0, utime 11, stime 12.
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    (ticks(11) + ticks(12)) / hz
}

/// The recorder's highest zero-loss load: every block at a multiple of its nominal rate,
/// filled by `fill` (the synthetic pattern) or cycling through `realistic` frames.
fn recorder_ramp(
    prefix: &str,
    dir: &Path,
    level: Duration,
    realistic: Option<&super::realistic::RealisticFrames>,
) -> Result<Value, String> {
    let (nominal_hz, nominal_bytes) = nominal_rates();
    let node = BusNode::create_on("knead-bench-load", prefix).map_err(|e| e.to_string())?;
    let mut levels = Vec::new();
    let mut best: Option<(f64, f64, u32)> = None;
    let mut cpu_at_nominal = None;
    let mut lost_at_nominal = None;
    for multiplier in [1u32, 2, 5, 10, 20, 40, 80, 160] {
        let out = dir.join(format!("ramp-{multiplier}.mcap"));
        let stats = dir.join(format!("ramp-{multiplier}.json"));
        let recorder = RecorderProcess::start(prefix, &out, &stats)?;
        let mut senders = match realistic {
            Some(frames) => frames.senders(&node)?,
            None => wrapped_senders(&node, true)?,
        };
        let cpu0 = recorder.cpu_seconds();
        let t0 = Instant::now();
        let sent = drive(level, multiplier, |k| senders[k as usize].send())?;
        let elapsed = t0.elapsed().as_secs_f64();
        std::thread::sleep(Duration::from_millis(300));
        let cpu = recorder.cpu_seconds() - cpu0;
        drop(senders);
        let result = recorder.stop()?;
        let file_bytes = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
        let _ = std::fs::remove_file(&out);
        let missed = result["missed"].as_u64().unwrap_or(u64::MAX);
        let received = result["received"].as_u64().unwrap_or(0);
        let rate = sent as f64 / elapsed;
        let mb_s = rate * (nominal_bytes / nominal_hz) / 1e6;
        let keeps_schedule = elapsed < level.as_secs_f64() * 1.25;
        levels.push(json!({
            "multiple": multiplier,
            "sent": sent,
            "received": received,
            "lost": sent.saturating_sub(received),
            "seq_gaps": missed,
            "rate_hz": rate,
            "mb_s": mb_s,
            "file_mb_s": file_bytes as f64 / elapsed / 1e6,
            "recorder_cpu_percent": 100.0 * cpu / elapsed,
            "publisher_kept_schedule": keeps_schedule,
        }));
        let lost = sent.saturating_sub(received);
        if multiplier == 1 {
            cpu_at_nominal = Some(100.0 * cpu / elapsed);
            lost_at_nominal = Some(lost);
        }
        // A level counts only when nothing was lost (received = sent, no sequence gap) and
        // the publisher kept its schedule: otherwise the load it claims was not offered.
        if lost > 0 || missed > 0 || !keeps_schedule {
            break;
        }
        best = Some((rate, mb_s, multiplier));
    }
    let (max_rate_hz, max_mb_s, max_multiple) = best.unwrap_or((0.0, 0.0, 0));
    Ok(json!({
        "max_rate_hz": max_rate_hz,
        "max_mb_s": max_mb_s,
        "max_multiple_of_nominal": max_multiple,
        // The rate actually offered at that level, over the nominal.
        "achieved_multiple_of_nominal": max_rate_hz / nominal_hz,
        "lost": lost_at_nominal.unwrap_or(0),
        "nominal_rate_hz": nominal_hz,
        "nominal_mb_s": nominal_bytes / 1e6,
        "cpu_percent_at_nominal": cpu_at_nominal,
        "level_seconds": level.as_secs_f64(),
        "levels": levels,
    }))
}

fn p50(v: &Value) -> Option<f64> {
    v["p50_us"].as_f64()
}

/// Runs the benchmark and returns its JSON report.
pub fn run(options: &BusBenchOptions) -> Result<Value, String> {
    let prefix = format!("knead_bench_{}_", std::process::id());
    let duration = Duration::from_secs_f64(options.seconds);
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let node = BusNode::create_on("knead-bench", &prefix).map_err(|e| e.to_string())?;
    let mut transport: serde_json::Map<String, Value> = BlockKind::ALL
        .iter()
        .map(|k| (k.info().name.to_string(), json!({})))
        .collect();
    let mut record = None;

    for (mode, role) in [("event", "event"), ("poll", "poll"), ("bare_poll", "bare")] {
        let mut peer = Peer::spawn(role, &prefix, None)?;
        peer.wait_ready()?;
        let recorder = match (&options.record, mode) {
            (Some(path), "event") => Some(RecorderProcess::start(
                &prefix,
                path,
                &dir.path().join("record-stats.json"),
            )?),
            _ => None,
        };
        let sent = if role == "bare" {
            let raw = NodeBuilder::new()
                .config(&bus_config_with_prefix(&prefix))
                .create::<ipc::Service>()
                .map_err(|e| format!("{e:?}"))?;
            let mut senders = bare_senders(&raw)?;
            send_all(&mut senders, duration)?
        } else {
            let mut senders = wrapped_senders(&node, mode == "event")?;
            send_all(&mut senders, duration)?
        };
        std::thread::sleep(Duration::from_millis(200));
        let result = peer.finish()?;
        if let Some(r) = recorder {
            let stats = r.stop()?;
            let path = options.record.as_ref().expect("set");
            let check = knead_log::check(path).map_err(|e| e.to_string())?;
            record = Some(json!({
                "file": path.display().to_string(),
                "sent": sent,
                "recorded": stats["received"],
                "lost": stats["missed"],
                "check_ok": check.ok(),
            }));
        }
        for kind in BlockKind::ALL {
            let name = kind.info().name;
            transport[name][mode] = result[name].clone();
        }
    }

    let sock = dir.path().join("bench.sock");
    let listener = UnixListener::bind(&sock).map_err(|e| e.to_string())?;
    let mut peer = Peer::spawn("uds", &prefix, Some(&sock))?;
    let (stream, _) = listener.accept().map_err(|e| e.to_string())?;
    peer.wait_ready()?;
    let mut uds = UdsSender::new(stream);
    drive(duration, 1, |k| uds.send(k))?;
    drop(uds);
    let uds_baseline = peer.finish()?;

    let level = Duration::from_secs_f64(options.level_seconds);
    let recorder = recorder_ramp(&prefix, dir.path(), level, None)?;
    let frames = super::realistic::RealisticFrames::record(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/flatten.toml"),
    )?;
    let mut recorder_realistic = recorder_ramp(&prefix, dir.path(), level, Some(&frames))?;
    recorder_realistic["depth_points_per_cloud"] =
        json!({"min": frames.depth_points.0, "max": frames.depth_points.1});
    recorder_realistic["frames_in_contact"] = json!(frames.pressed_frames);

    let mut ratios = serde_json::Map::new();
    for name in ["RobotState", "PointCloud"] {
        let t = &transport[name];
        ratios.insert(
            name.to_string(),
            json!({
                "poll_p50_over_uds_p50": p50(&t["poll"]).zip(p50(&uds_baseline[name])).map(|(a, b)| a / b),
                "event_p50_over_uds_p50": p50(&t["event"]).zip(p50(&uds_baseline[name])).map(|(a, b)| a / b),
                "wrapper_poll_p50_over_bare_poll_p50": p50(&t["poll"]).zip(p50(&t["bare_poll"])).map(|(a, b)| a / b),
            }),
        );
    }
    drop(node);
    knead_bus::remove_bus_resources(&prefix);
    let mut report = json!({
        "seconds": options.seconds,
        "transport": transport,
        "uds_baseline": uds_baseline,
        "recorder": recorder,
        "recorder_realistic": recorder_realistic,
        "ratios": ratios,
    });
    if let Some(r) = record {
        report["record"] = r;
    }
    Ok(report)
}

/// Prints the report as tables.
pub fn print(report: &Value) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "transport latency (µs), {} s per mode, nominal rates",
        report["seconds"]
    );
    let _ = writeln!(
        out,
        "{:<16} {:<10} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "block", "mode", "p50", "p99", "p99.9", "max", "samples"
    );
    for kind in BlockKind::ALL {
        let name = kind.info().name;
        let rows = [
            ("event", &report["transport"][name]["event"]),
            ("poll", &report["transport"][name]["poll"]),
            ("bare_poll", &report["transport"][name]["bare_poll"]),
            ("uds", &report["uds_baseline"][name]),
        ];
        for (mode, v) in rows {
            let f = |k: &str| {
                v[k].as_f64()
                    .map(|x| format!("{x:.1}"))
                    .unwrap_or("-".into())
            };
            let _ = writeln!(
                out,
                "{:<16} {:<10} {:>9} {:>9} {:>9} {:>9} {:>8}",
                name,
                mode,
                f("p50_us"),
                f("p99_us"),
                f("p999_us"),
                f("max_us"),
                v["samples"]
            );
        }
    }
    for (key, what) in [
        ("recorder", "synthetic pattern (3 456 points per cloud)"),
        (
            "recorder_realistic",
            "realistic frames (depth clouds, particles, a press)",
        ),
    ] {
        let r = &report[key];
        let _ = writeln!(
            out,
            "recorder, {what}: max {:.0} samples/s, {:.1} MB/s of block bytes with zero loss ({}× nominal {:.0}/s, {:.1} MB/s); lost at nominal {}; CPU at nominal {:.1}%",
            r["max_rate_hz"].as_f64().unwrap_or(0.0),
            r["max_mb_s"].as_f64().unwrap_or(0.0),
            r["max_multiple_of_nominal"],
            r["nominal_rate_hz"].as_f64().unwrap_or(0.0),
            r["nominal_mb_s"].as_f64().unwrap_or(0.0),
            r["lost"],
            r["cpu_percent_at_nominal"].as_f64().unwrap_or(0.0)
        );
        if let Some(levels) = r["levels"].as_array() {
            let _ = writeln!(
                out,
                "  {:>6} {:>9} {:>8} {:>6} {:>10} {:>10} {:>8}",
                "×", "rate/s", "lost", "gaps", "MB/s in", "file MB/s", "CPU %"
            );
            for l in levels {
                let _ = writeln!(
                    out,
                    "  {:>6} {:>9.0} {:>8} {:>6} {:>10.1} {:>10.2} {:>8.1}",
                    l["multiple"],
                    l["rate_hz"].as_f64().unwrap_or(0.0),
                    l["lost"],
                    l["seq_gaps"],
                    l["mb_s"].as_f64().unwrap_or(0.0),
                    l["file_mb_s"].as_f64().unwrap_or(0.0),
                    l["recorder_cpu_percent"].as_f64().unwrap_or(0.0)
                );
            }
        }
    }
    let _ = writeln!(out, "ratios: {}", report["ratios"]);
    if !report["record"].is_null() {
        let _ = writeln!(out, "recording: {}", report["record"]);
    }
}
