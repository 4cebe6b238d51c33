//! `knead launch FILE.toml [--scene S] [--calibration F] [--duration 20s|wall:20s]
//! [--require-rt] [--check] [--print-systemd]`: the process set of a launch file, supervised.

mod check;
pub mod file;
mod report;
mod run;
mod systemd;

use std::collections::BTreeMap;
use std::path::PathBuf;

use file::{LaunchFile, load};
use run::{RunLength, RunSummary, parse_length};

use crate::CliError;

/// `knead launch` arguments.
#[derive(clap::Args, Debug)]
pub struct LaunchArgs {
    /// The launch file (shared/launch/sim.toml, shared/launch/franka.toml).
    file: PathBuf,
    /// Scene for `{scene}` (default: the launch file's).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Camera extrinsics for `{calibration}` (default: the launch file's).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Stop after this span of scene time (`20s`, `500ms`) or wall time (`wall:20s`).
    #[arg(long)]
    duration: Option<String>,
    /// Refuse to start when a real-time setting cannot take effect.
    #[arg(long)]
    require_rt: bool,
    /// Print the equivalent systemd units instead of running.
    #[arg(long, conflicts_with = "check")]
    print_systemd: bool,
    /// A dry run: check binaries, input files, calibration, the run folder and the real-time
    /// limits, start nothing; exit 1 when anything is unmet.
    #[arg(long)]
    check: bool,
    /// Also write the run summary as JSON into the run folder (summary.json).
    #[arg(long)]
    json: bool,
}

pub fn run(args: LaunchArgs) -> Result<bool, CliError> {
    let file = load(&args.file, run::resolve_binary).map_err(|e| CliError::input(e.to_string()))?;
    let length = match &args.duration {
        Some(d) => parse_length(d).map_err(CliError::input)?,
        None => RunLength::Open,
    };
    let stamp = run::utc_stamp();
    let run_dir = PathBuf::from(file.launch.run_dir.replace("{stamp}", &stamp));
    let scene = args.scene.clone().or(file.launch.scene.clone());
    let mut vars: BTreeMap<&str, String> = BTreeMap::new();
    vars.insert("stamp", stamp.clone());
    vars.insert("run_dir", run_dir.display().to_string());
    if let Some(s) = &scene {
        vars.insert("scene", s.display().to_string());
    }
    if let Some(c) = args
        .calibration
        .as_ref()
        .or(file.launch.calibration.as_ref())
    {
        vars.insert("calibration", c.display().to_string());
    }
    let mut resolved = Vec::new();
    for (i, p) in file.process.iter().enumerate() {
        let program = run::resolve_binary(&p.binary).expect("checked by load");
        let argv: Vec<String> = p.args.iter().map(|a| run::expand(a, &vars)).collect();
        if let Some(a) = argv.iter().find(|a| a.contains("{scene}")) {
            return Err(CliError::input(format!(
                "{}: process[{i}].args: `{a}` needs a scene: give --scene or launch.scene",
                args.file.display()
            )));
        }
        if let Some(a) = argv.iter().find(|a| a.contains("{calibration}")) {
            return Err(CliError::input(format!(
                "{}: process[{i}].args: `{a}` needs camera extrinsics: give --calibration or launch.calibration",
                args.file.display()
            )));
        }
        resolved.push((program, argv));
    }
    if args.print_systemd {
        let cwd = std::env::current_dir()
            .map_err(|e| CliError::input(format!("the working directory: {e}")))?;
        // Under systemd the run folder is made at each start (systemd::run_dir_unit); the
        // processes find it through the `latest` link beside it.
        let mut v = vars.clone();
        v.insert("run_dir", systemd::current_run_dir(&file.launch.run_dir));
        v.insert("stamp", systemd::LATEST.to_string());
        let resolved: Vec<(PathBuf, Vec<String>)> = file
            .process
            .iter()
            .zip(&resolved)
            .map(|(p, (program, _))| {
                (
                    program.clone(),
                    p.args.iter().map(|a| run::expand(a, &v)).collect(),
                )
            })
            .collect();
        let units = systemd::units(&file, &resolved, &cwd);
        print!("{units}");
        for (p, (_, argv)) in file.process.iter().zip(&resolved) {
            for (flag, value) in argv.iter().zip(argv.iter().skip(1)) {
                if check::INPUT_FILE_OPTIONS.contains(&flag.as_str()) && !cwd.join(value).is_file()
                {
                    eprintln!(
                        "knead launch --print-systemd: warning: {}: {flag} {value} does not exist in the units' working directory {}: export them from the directory the launch file's paths are relative to",
                        p.name,
                        cwd.display()
                    );
                }
            }
        }
        return Ok(true);
    }
    if args.check {
        let findings = check::check(&file, &resolved, &run_dir, run::rt_preconditions(&file));
        let unmet = findings.iter().filter(|f| !f.ok).count();
        for f in &findings {
            println!("{} {}", if f.ok { "ok  " } else { "FAIL" }, f.text);
        }
        if unmet == 0 {
            println!(
                "knead launch --check: {}: ready to start ({} checks)",
                args.file.display(),
                findings.len()
            );
        } else {
            println!(
                "knead launch --check: {}: {unmet} of {} checks unmet",
                args.file.display(),
                findings.len()
            );
        }
        return Ok(unmet == 0);
    }
    let (facts, problems) = run::rt_preconditions(&file);
    for f in &facts {
        eprintln!("knead launch: real-time: {f}");
    }
    for p in &problems {
        eprintln!("knead launch: real-time: CANNOT APPLY: {p}");
    }
    if args.require_rt && !problems.is_empty() {
        return Err(CliError::input(format!(
            "--require-rt: {} real-time setting(s) cannot take effect: {}",
            problems.len(),
            problems.join("; ")
        )));
    }
    run::ensure_dir(&run_dir).map_err(CliError::input)?;
    let latest = run_dir.parent().map(|p| p.join("latest"));
    let summary = run::run(&file, resolved, run_dir.clone(), length).map_err(CliError::input)?;
    if let Some(latest) = latest {
        let _ = std::fs::remove_file(&latest);
        let _ = std::os::unix::fs::symlink(&stamp, &latest);
    }
    print_summary(&summary);
    let gap = recording_gaps(&run_dir);
    if let Some((files, total, per_topic)) = &gap {
        let list: Vec<String> = per_topic.iter().map(|(t, n)| format!("{t} {n}")).collect();
        println!(
            "recorder restarted: {files} files; {total} samples fell in the gaps between them ({})",
            if list.is_empty() {
                "none".to_string()
            } else {
                list.join(", ")
            }
        );
    }
    let mcap = run_dir.join("run.mcap");
    let mut log_ok = true;
    let mut log_json = serde_json::Value::Null;
    if mcap.exists() {
        println!("\nlog: {}", mcap.display());
        match crate::log_cmd::check(&mcap, false) {
            Ok(ok) => log_ok = ok,
            Err(e) => {
                println!("knead log check: {e}");
                log_ok = false;
            }
        }
        log_json = serde_json::json!({ "path": mcap.display().to_string(), "complete": log_ok });
    }
    let scene_model = match &scene {
        Some(s) => Some(knead_model::load_scene(s).map_err(|e| CliError::input(e.to_string()))?),
        None => None,
    };
    let mut run_report = serde_json::Value::Null;
    if mcap.exists() {
        // A planner in lockstep has no deadline: its plans cannot be over budget, and the
        // report says so instead of counting zero.
        let planner_deadline = !file.process.iter().any(|p| {
            p.binary.contains("knead-planner") && p.args.iter().any(|a| a == "--lockstep")
        });
        match report::report(
            &mcap,
            scene_model.as_ref(),
            planner_deadline,
            sim_pace(&file),
        ) {
            Ok(mut r) => {
                let shares: serde_json::Map<String, serde_json::Value> = summary
                    .processes
                    .iter()
                    .map(|p| (p.name.clone(), serde_json::json!(p.cpu_share)))
                    .collect();
                r["realtime"]["cpu_share"] = serde_json::Value::Object(shares);
                report::print(&r);
                run_report = r;
            }
            Err(e) => println!("run report: {e}"),
        }
    }
    if args.json {
        let mut json = serde_json::json!({
            "launch": summary,
            "log": log_json,
            "recorder_gap_samples": gap.as_ref().map(|g| g.1),
        });
        if let serde_json::Value::Object(r) = run_report {
            for (k, v) in r {
                if k == "log" {
                    for (lk, lv) in v.as_object().into_iter().flatten() {
                        json["log"][lk] = lv.clone();
                    }
                } else {
                    json[k] = v;
                }
            }
        }
        let path = run_dir.join("summary.json");
        std::fs::write(&path, serde_json::to_string_pretty(&json).expect("JSON"))
            .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
    }
    let clean = summary.ended_by.starts_with("SIGINT") || summary.ended_by.contains("duration");
    Ok(clean && log_ok)
}

fn print_summary(s: &RunSummary) {
    println!("knead launch: ended by {}", s.ended_by);
    println!(
        "start-up {:.2} s (to every service ready), shutdown {:.2} s",
        s.startup_s, s.shutdown_s
    );
    println!(
        "{:<12} {:<12} {:>8} {:>9} {:>10}",
        "process", "exit", "restarts", "CPU s", "CPU share"
    );
    for p in &s.processes {
        println!(
            "{:<12} {:<12} {:>8} {:>9.2} {:>9.0}%",
            p.name,
            p.exit,
            p.restarts,
            p.cpu_s,
            p.cpu_share * 100.0
        );
    }
    for r in &s.rt {
        println!("real-time: {r}");
    }
}

/// The sim's pace by its launch arguments: `--pace X` (1 without) when `--realtime` is given.
fn sim_pace(file: &LaunchFile) -> Option<f64> {
    let sim = file
        .process
        .iter()
        .find(|p| p.binary.contains("knead-sim"))?;
    if !sim.args.iter().any(|a| a == "--realtime") {
        return None;
    }
    let pace = sim
        .args
        .iter()
        .position(|a| a == "--pace")
        .and_then(|i| sim.args.get(i + 1)?.parse().ok())
        .unwrap_or(1.0);
    Some(pace)
}

/// When the recorder was restarted (files `run-0.mcap`, `run-1.mcap`, … in the run folder):
/// how many samples of each topic were published while none ran — the sequence numbers missing
/// between the last readable sample of one file and the first of the next.
fn recording_gaps(dir: &std::path::Path) -> Option<(usize, u64, BTreeMap<String, u64>)> {
    let mut files: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .ok()?
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            let k = name
                .strip_prefix("run-")?
                .strip_suffix(".mcap")?
                .parse()
                .ok()?;
            Some((k, e.path()))
        })
        .collect();
    if files.len() < 2 {
        return None;
    }
    files.sort();
    // Per file and topic: (first seq, last seq) of the readable samples.
    let spans: Vec<BTreeMap<String, (u64, u64)>> = files
        .iter()
        .map(|(_, p)| {
            let mut m: BTreeMap<String, (u64, u64)> = BTreeMap::new();
            let _ = knead_log::read_blocks(p, |s| {
                let seq = u64::from_le_bytes(s.body[0..8].try_into().expect("8 bytes"));
                let e = m.entry(s.kind.topic()).or_insert((seq, seq));
                e.1 = seq;
            });
            m
        })
        .collect();
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    for w in spans.windows(2) {
        for (topic, (_, last)) in &w[0] {
            if let Some((first, _)) = w[1].get(topic)
                && *first > last + 1
            {
                *per_topic.entry(topic.clone()).or_default() += first - last - 1;
            }
        }
    }
    let total = per_topic.values().sum();
    Some((files.len(), total, per_topic))
}
