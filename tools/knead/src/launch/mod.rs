//! `knead launch FILE.toml [--scene S] [--duration 20s|wall:20s] [--require-rt]
//! [--print-systemd]`: the process set of a launch file, supervised.

pub mod file;
mod run;
mod systemd;

use std::collections::BTreeMap;
use std::path::PathBuf;

use file::load;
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
    /// Stop after this span of scene time (`20s`, `500ms`) or wall time (`wall:20s`).
    #[arg(long)]
    duration: Option<String>,
    /// Refuse to start when a real-time setting cannot take effect.
    #[arg(long)]
    require_rt: bool,
    /// Print the equivalent systemd units instead of running.
    #[arg(long)]
    print_systemd: bool,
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
        resolved.push((program, argv));
    }
    if args.print_systemd {
        print!("{}", systemd::units(&file, &resolved));
        return Ok(true);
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
    if args.json {
        let json = serde_json::json!({ "launch": summary, "log": log_json });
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
        "{:<12} {:<12} {:>8} {:>9}",
        "process", "exit", "restarts", "CPU s"
    );
    for p in &s.processes {
        println!(
            "{:<12} {:<12} {:>8} {:>9.2}",
            p.name, p.exit, p.restarts, p.cpu_s
        );
    }
    for r in &s.rt {
        println!("real-time: {r}");
    }
}
