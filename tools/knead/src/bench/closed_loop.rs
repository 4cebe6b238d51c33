//! `knead bench closed-loop`: the in-process closed loop ([`crate::closed_loop`]) over
//! configurations — speed (planner solve time) against error (task error on the MPM truth,
//! the LCS model's one-horizon prediction error of the vertices).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::CliError;
use crate::closed_loop::{LoopOptions, LoopReport};

/// Options.
pub struct Options {
    pub scene: Option<PathBuf>,
    pub seconds: f64,
    pub progress: f64,
    pub png: Option<PathBuf>,
    pub json: bool,
}

fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * p).round() as usize]
}

fn summarise(name: &str, r: &LoopReport) -> serde_json::Value {
    serde_json::json!({
        "name": name,
        "solve_median_us": percentile(&r.solve_us, 0.5),
        "solve_p99_us": percentile(&r.solve_us, 0.99),
        "task_error_mm": r.final_error * 1e3,
        "prediction_error_mm": percentile(&r.prediction_error, 0.5) * 1e3,
        "done": r.done,
        "done_at_s": r.done_at,
        "top_surface_mm": r.top_surface * 1e3,
        "nx": r.nx,
        "max_m": r.max_m,
        "plans": r.solve_us.len(),
        "failed": r.failed,
        "wall_s": r.wall_s,
    })
}

pub fn run(o: &Options) -> Result<ExitCode, CliError> {
    let Some(path) = &o.scene else {
        return Err(CliError::input("--scene is required for now"));
    };
    let _ = &o.png;
    let scene = knead_model::load_scene(path).map_err(|e| CliError::input(e.to_string()))?;
    let r = crate::closed_loop::run(
        &scene,
        &LoopOptions {
            seconds: o.seconds,
            threads: None,
            prune: None,
            progress: o.progress,
        },
    )
    .map_err(CliError::input)?;
    let v = summarise(&path.display().to_string(), &r);
    if o.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
    } else {
        println!("{v}");
    }
    Ok(ExitCode::SUCCESS)
}
