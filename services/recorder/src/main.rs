//! `knead-recorder --out FILE.mcap [--scene FILE] [--launch FILE] [--duration-s S]`

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use knead_bus::BusNode;
use knead_bus::clock::monotonic_to_unix_offset_ns;
use knead_recorder::{RecorderConfig, open_taps, record};

/// Records every sample of every knead service to one MCAP file.
#[derive(Parser, Debug)]
#[command(name = "knead-recorder", version)]
struct Args {
    /// Output file (default runs/<UTC stamp>/run.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Scene file whose contents go into the metadata.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Launch file whose contents go into the metadata.
    #[arg(long)]
    launch: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Close the open chunk this often (ms): bounds what a `kill -9` loses.
    #[arg(long, default_value_t = 500)]
    flush_ms: u64,
    /// Write the per-topic counters as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// EE sphere radius drawn in /scene (m).
    #[arg(long, default_value_t = 0.02)]
    ee_radius: f64,
    /// Network joints drawn in /scene as vertex index pairs, e.g. `0-1,1-3,2-3` (default: the
    /// joints of --scene's network).
    #[arg(long, value_parser = parse_joints)]
    joints: Option<Joints>,
    /// Print a line when ready (all services open).
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("knead-recorder: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<ExitCode, String> {
    knead_rt::apply_from_env("knead-recorder", "recorder");
    let out = args.out.unwrap_or_else(default_out);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let mut config = RecorderConfig::new(out.clone());
    config.flush_every = Duration::from_millis(args.flush_ms.max(1));
    config.ee_radius = args.ee_radius;
    // The network's joints for /scene: given, or read from the scene file.
    let scene = match &args.scene {
        Some(path) => Some(knead_model::load_scene(path).map_err(|e| e.to_string())?),
        None => None,
    };
    config.joints = match (args.joints, &scene) {
        (Some(j), _) => j.0,
        (None, Some(scene)) => scene
            .world
            .network
            .joints
            .iter()
            .map(|j| (j.a, j.b))
            .collect(),
        (None, None) => Vec::new(),
    };
    if let Some(scene) = &scene {
        config.table_height = scene.spec.table.height;
    }
    if let Some(s) = args.duration_s {
        if !(s.is_finite() && s > 0.0) {
            return Err(format!(
                "--duration-s must be a positive number of seconds, got {s}"
            ));
        }
        config.duration = Some(Duration::from_secs_f64(s));
    }
    config.metadata.monotonic_to_unix_ns = monotonic_to_unix_offset_ns();
    let entries = &mut config.metadata.entries;
    for (key, path) in [("scene", &args.scene), ("launch", &args.launch)] {
        if let Some(path) = path {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read --{key} {}: {e}", path.display()))?;
            entries.insert(format!("{key}_file"), path.display().to_string());
            entries.insert(key.to_string(), text);
        }
    }
    entries.insert("git_revision".into(), git_revision());
    entries.insert("machine".into(), machine());
    entries.insert("recorder_version".into(), env!("CARGO_PKG_VERSION").into());

    let node = BusNode::create("knead-recorder").map_err(|e| e.to_string())?;
    let cleanup = node.cleanup_dead_nodes();
    if cleanup.removed > 0 {
        eprintln!(
            "knead-recorder: removed stale resources of {} dead node(s)",
            cleanup.removed
        );
    }
    let taps = open_taps(&node).map_err(|e| e.to_string())?;
    if !args.quiet {
        eprintln!("knead-recorder: ready, writing {}", out.display());
    }
    let stats = record(&node, taps, config).map_err(|e| e.to_string())?;
    let json = stats.to_json();
    if let Some(path) = &args.stats_json {
        std::fs::write(path, serde_json::to_string_pretty(&json).expect("json"))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    eprintln!(
        "knead-recorder: {} samples in {:.1} s, {} missed -> {}",
        stats.received(),
        stats.seconds,
        stats.missed(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `--joints` pairs.
#[derive(Debug, Clone)]
struct Joints(Vec<(usize, usize)>);

fn parse_joints(text: &str) -> Result<Joints, String> {
    let mut out = Vec::new();
    for (i, pair) in text
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .enumerate()
    {
        let parsed = pair
            .split_once('-')
            .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)));
        match parsed {
            Some((a, b)) if a != b => out.push((a, b)),
            _ => {
                return Err(format!(
                    "joint {} `{pair}`: expected two different vertex indices `A-B`",
                    i + 1
                ));
            }
        }
    }
    Ok(Joints(out))
}

fn default_out() -> PathBuf {
    PathBuf::from("runs").join(utc_stamp()).join("run.mcap")
}

/// `YYYYMMDD-HHMMSS` in UTC.
fn utc_stamp() -> String {
    let secs = knead_bus::clock::realtime_ns() / 1_000_000_000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn git_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string())
}

fn machine() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    format!("{} linux {} {cores} cores", host.trim(), kernel.trim())
}
