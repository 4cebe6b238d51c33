//! `knead bench tasks [--set DIR] [--seconds S] [--json]`: sampling C3+ (the planner as each
//! scene configures it) in the in-process closed loop ([`crate::closed_loop`]) on every scene
//! of a set (default `shared/scenes/set/`), each judged on the MPM truth by the task judge;
//! the success rate over the set and each scene's metrics.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde_json::{Value, json};

use crate::CliError;
use crate::closed_loop::{LoopOptions, Strategy};

/// Options.
pub struct Options {
    pub set: Option<PathBuf>,
    pub seconds: f64,
    pub json: bool,
}

/// The default scene set.
pub fn default_set() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/set")
}

/// The scene files of `dir`, by name.
fn scene_files(dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| CliError::input(format!("{}: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(CliError::input(format!(
            "{}: no scene files (*.toml)",
            dir.display()
        )));
    }
    Ok(files)
}

pub fn run(o: &Options) -> Result<ExitCode, CliError> {
    if !(o.seconds.is_finite() && o.seconds > 0.0 && o.seconds <= 3600.0) {
        return Err(CliError::input(format!(
            "--seconds: expected seconds in (0, 3600], got {}",
            o.seconds
        )));
    }
    let dir = o.set.clone().unwrap_or_else(default_set);
    let files = scene_files(&dir)?;
    // Every scene is loaded (and so validated) before the first run.
    let scenes = files
        .iter()
        .map(|p| knead_model::load_scene(p).map_err(|e| CliError::input(e.to_string())))
        .collect::<Result<Vec<_>, _>>()?;
    if !o.json {
        println!(
            "{:<32} {:>7} {:>8} {:>10} {:>10} {:>10} {:>10}",
            "scene", "task", "reached", "at s", "figure", "cycle p50", "cycle p99"
        );
    }
    let mut cases = Vec::new();
    let mut reached = 0usize;
    for (path, scene) in files.iter().zip(&scenes) {
        let r = crate::closed_loop::run(
            scene,
            &LoopOptions {
                seconds: o.seconds,
                threads: None,
                strategy: Strategy::Sampling,
                progress: 0.0,
            },
        )
        .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
        let mut v = super::closed_loop::summarise(&r);
        let name = path
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
        v["scene"] = json!(name);
        reached += usize::from(r.verdict.reached);
        if !o.json {
            let m = &v["metrics"];
            let (label, figure) = match m.get("p90_mm") {
                Some(p) => ("p90", p.as_f64().unwrap_or(f64::NAN)),
                None => (
                    "centroid",
                    m["centroid_error_mm"].as_f64().unwrap_or(f64::NAN),
                ),
            };
            println!(
                "{:<32} {:>7} {:>8} {:>10} {:>5} {:>4.1} {:>10.0} {:>10.0}",
                name,
                v["task"].as_str().unwrap_or("?"),
                if r.verdict.reached { "yes" } else { "no" },
                r.verdict
                    .reached_at_s
                    .map_or("—".to_string(), |t| format!("{t:.2}")),
                label,
                figure,
                v["solve_p50_us"].as_f64().unwrap_or(f64::NAN),
                v["solve_p99_us"].as_f64().unwrap_or(f64::NAN),
            );
        }
        cases.push(v);
    }
    let rate = reached as f64 / files.len() as f64;
    if o.json {
        let v: Value = json!({
            "set": dir.display().to_string(),
            "seconds": o.seconds,
            "scenes": files.len(),
            "reached": reached,
            "success_rate": rate,
            "cases": cases,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&super::machine::stamped(v)).expect("JSON")
        );
    } else {
        println!(
            "success: {reached} of {} ({:.0} %)",
            files.len(),
            rate * 100.0
        );
    }
    Ok(ExitCode::SUCCESS)
}
