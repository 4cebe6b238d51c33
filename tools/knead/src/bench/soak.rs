//! `knead bench soak --minutes M`: the simulated set (`shared/launch/sim.toml`) under
//! `knead launch` for M minutes of wall time, watched from outside: resident memory and open
//! file descriptors of every process every 5 s, the bridge's tick compute time per window
//! (from `bridge/status`), and at the end the recording's lost samples (sequence gaps).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use knead_blocks::BridgeStatus;
use knead_bus::BusNode;
use serde_json::{Value, json};

fn rss_kb(pid: i32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn fds(pid: i32) -> Option<usize> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count())
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

pub fn run(minutes: f64) -> Result<Value, String> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let prefix = format!("kbsoak{}_", std::process::id());
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    // The shipped launch file, its run folder moved into the scratch folder.
    let text = std::fs::read_to_string(workspace.join("shared/launch/sim.toml"))
        .map_err(|e| e.to_string())?;
    let text = text
        .replace(
            "run_dir = \"runs/{stamp}\"",
            &format!("run_dir = \"{}\"", dir.path().join("run").display()),
        )
        .replace(
            "scene = \"shared/scenes/flatten.toml\"",
            &format!(
                "scene = \"{}\"",
                workspace.join("shared/scenes/flatten.toml").display()
            ),
        );
    let file = dir.path().join("soak.toml");
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    let node = BusNode::create_on("knead-soak", &prefix).map_err(|e| e.to_string())?;
    let statuses = node
        .subscriber::<BridgeStatus>()
        .every_sample()
        .create()
        .map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut launcher = Command::new(exe)
        .arg("launch")
        .arg(&file)
        .arg("--duration")
        .arg(format!("wall:{}s", (minutes * 60.0).round() as u64))
        .env(knead_bus::PREFIX_ENV, &prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let (tx, rx) = mpsc::channel();
    let err = launcher.stderr.take().expect("piped");
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let start = Instant::now();
    let total = Duration::from_secs_f64(minutes * 60.0);
    let window = Duration::from_secs_f64((minutes * 60.0 / 6.0).max(5.0));
    let mut pids: Vec<(String, i32)> = Vec::new();
    let mut samples: Vec<(f64, Vec<(u64, usize)>)> = Vec::new();
    let mut windows: Vec<Vec<f64>> = vec![Vec::new()];
    let mut next_sample = Instant::now();
    let mut window_start = Instant::now();
    while launcher.try_wait().map_err(|e| e.to_string())?.is_none() {
        for line in rx.try_iter() {
            if let Some(rest) = line.strip_prefix("knead launch: started ")
                && let Some((name, pid)) = rest.split_once(" (pid ")
                && let Ok(pid) = pid.trim_end_matches(')').parse::<i32>()
            {
                pids.retain(|(n, _)| n != name);
                pids.push((name.to_string(), pid));
            }
        }
        while let Ok(Some(s)) = statuses.receive() {
            windows
                .last_mut()
                .expect("a window")
                .push(s.compute_ns as f64 * 1e-3);
        }
        if Instant::now() >= next_sample && !pids.is_empty() {
            next_sample += Duration::from_secs(5);
            let row = pids
                .iter()
                .map(|(_, p)| (rss_kb(*p).unwrap_or(0), fds(*p).unwrap_or(0)))
                .collect();
            samples.push((start.elapsed().as_secs_f64(), row));
        }
        if window_start.elapsed() >= window && start.elapsed() < total {
            window_start = Instant::now();
            windows.push(Vec::new());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    knead_bus::remove_bus_resources(&prefix);
    let warm = samples
        .iter()
        .position(|(t, _)| *t >= (60.0f64).min(minutes * 60.0 * 0.2))
        .unwrap_or(0);
    let mut processes = serde_json::Map::new();
    if let (Some((_, first)), Some((_, last))) = (samples.get(warm), samples.last()) {
        for (i, (name, _)) in pids.iter().enumerate() {
            let (r0, f0) = first.get(i).copied().unwrap_or((0, 0));
            let (r1, f1) = last.get(i).copied().unwrap_or((0, 0));
            processes.insert(
                name.clone(),
                json!({
                    "rss_kb_after_warmup": r0,
                    "rss_kb_end": r1,
                    "rss_growth_pct": if r0 > 0 { (r1 as f64 - r0 as f64) * 100.0 / r0 as f64 } else { f64::NAN },
                    "fds_after_warmup": f0,
                    "fds_end": f1,
                }),
            );
        }
    }
    let bridge: Vec<Value> = windows
        .iter_mut()
        .filter(|w| !w.is_empty())
        .map(|w| json!({ "ticks": w.len(), "p50_us": pct(w, 0.5), "p99_us": pct(w, 0.99) }))
        .collect();
    let mcap = dir.path().join("run/run.mcap");
    let (lost, complete) = match knead_log::check(&mcap) {
        Ok(r) => (
            r.topics.values().map(|t| t.gaps).sum::<u64>(),
            r.end.is_complete(),
        ),
        Err(_) => (u64::MAX, false),
    };
    Ok(json!({
        "minutes": minutes,
        "processes": processes,
        "bridge_compute_per_window": bridge,
        "lost_samples": lost,
        "log_complete": complete,
        "samples": samples.len(),
    }))
}

/// A table for people.
pub fn print(r: &Value) {
    println!(
        "{:<12} {:>12} {:>10} {:>9} {:>6} {:>6}",
        "process", "RSS kB warm", "RSS kB end", "growth %", "fds", "fds end"
    );
    if let Some(p) = r["processes"].as_object() {
        for (name, v) in p {
            println!(
                "{:<12} {:>12} {:>10} {:>9.2} {:>6} {:>6}",
                name,
                v["rss_kb_after_warmup"],
                v["rss_kb_end"],
                v["rss_growth_pct"].as_f64().unwrap_or(f64::NAN),
                v["fds_after_warmup"],
                v["fds_end"]
            );
        }
    }
    if let Some(w) = r["bridge_compute_per_window"].as_array() {
        let line: Vec<String> = w
            .iter()
            .map(|x| {
                format!(
                    "{:.1}/{:.1}",
                    x["p50_us"].as_f64().unwrap_or(0.0),
                    x["p99_us"].as_f64().unwrap_or(0.0)
                )
            })
            .collect();
        println!("bridge compute p50/p99 µs per window: {}", line.join("  "));
    }
    println!(
        "lost samples {}; log complete {}",
        r["lost_samples"], r["log_complete"]
    );
}
