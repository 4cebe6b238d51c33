//! `knead bench closed-loop`: the in-process closed loop ([`crate::closed_loop`]) over
//! configurations — speed (planner solve time) against error (the task error on the MPM
//! truth at the end, and the LCS model's one-horizon prediction error of the vertices
//! against the truth's extreme points). One factor at a time around the default (8
//! vertices, pruning on, admm_iter 3, N 10, parameters from the formulas); `--full` runs
//! every combination. The 27-vertex network plans at ~4 Hz on this machine, so its cases
//! run `--large-seconds` of scene time (its task error is then that of an unfinished run).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::CliError;
use crate::closed_loop::{LoopOptions, LoopReport};

/// Options.
pub struct Options {
    pub scene: Option<PathBuf>,
    pub seconds: f64,
    pub large_seconds: f64,
    pub full: bool,
    pub progress: f64,
    pub png: Option<PathBuf>,
    pub json: bool,
}

/// Percentile of unsorted samples (NaN when there are none: a case without plans).
fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    crate::stats::percentile(&s, p)
}

/// One configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Case {
    per_axis: usize,
    prune: bool,
    admm_iter: usize,
    horizon: usize,
    identified: bool,
}

impl Case {
    fn name(&self) -> String {
        format!(
            "v{}_{}_admm{}_N{}_{}",
            self.per_axis.pow(3),
            if self.prune { "pruned" } else { "full" },
            self.admm_iter,
            self.horizon,
            if self.identified {
                "identified"
            } else {
                "formula"
            }
        )
    }
}

const DEFAULT: Case = Case {
    per_axis: 2,
    prune: true,
    admm_iter: 3,
    horizon: 10,
    identified: false,
};

fn cases(full: bool) -> Vec<Case> {
    if full {
        let mut v = Vec::new();
        for per_axis in [2, 3] {
            for prune in [true, false] {
                for admm_iter in [3, 10] {
                    for horizon in [5, 10] {
                        for identified in [false, true] {
                            v.push(Case {
                                per_axis,
                                prune,
                                admm_iter,
                                horizon,
                                identified,
                            });
                        }
                    }
                }
            }
        }
        return v;
    }
    vec![
        DEFAULT,
        Case {
            prune: false,
            ..DEFAULT
        },
        Case {
            admm_iter: 10,
            ..DEFAULT
        },
        Case {
            horizon: 5,
            ..DEFAULT
        },
        Case {
            identified: true,
            ..DEFAULT
        },
        Case {
            per_axis: 3,
            ..DEFAULT
        },
    ]
}

fn summarise(r: &LoopReport) -> serde_json::Value {
    serde_json::json!({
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

fn run_one(
    scene: &knead_model::Scene,
    o: &Options,
    seconds: f64,
    prune: Option<bool>,
) -> Result<LoopReport, CliError> {
    crate::closed_loop::run(
        scene,
        &LoopOptions {
            seconds,
            threads: None,
            prune,
            progress: o.progress,
        },
    )
    .map_err(CliError::input)
}

pub fn run(o: &Options) -> Result<ExitCode, CliError> {
    for (name, v) in [
        ("--seconds", o.seconds),
        ("--large-seconds", o.large_seconds),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
            return Err(CliError::input(format!(
                "{name}: expected seconds in (0, 3600], got {v}"
            )));
        }
    }
    if let Some(path) = &o.scene {
        // One scene, as given.
        let scene = knead_model::load_scene(path).map_err(|e| CliError::input(e.to_string()))?;
        let r = run_one(&scene, o, o.seconds, None)?;
        if let Some(png) = &o.png {
            let fig: Vec<(f64, f64)> = r.trace.iter().map(|t| (t[0], t[1] * 1e3)).collect();
            let ee: Vec<(f64, f64)> = r.trace.iter().map(|t| (t[0], t[2] * 1e3)).collect();
            crate::plot::overlay(
                png,
                &path.display().to_string(),
                "scene time (s)",
                "mm",
                &[
                    crate::plot::Series {
                        label: "task figure (truth)",
                        points: &fig,
                    },
                    crate::plot::Series {
                        label: "EE z",
                        points: &ee,
                    },
                ],
            )
            .map_err(CliError::input)?;
        }
        let v = summarise(&r);
        if o.json {
            println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
        } else {
            println!("{v}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let base_path = super::mpm::default_scene();
    let base = std::fs::read_to_string(&base_path)
        .map_err(|e| CliError::input(format!("{}: {e}", base_path.display())))?;
    let all = cases(o.full);
    let identified = if all.iter().any(|c| c.identified) {
        let scene =
            knead_model::load_scene(&base_path).map_err(|e| CliError::input(e.to_string()))?;
        let (ks, ys, before, after, _, _) =
            crate::identify_cmd::identify(&scene, 0.01).map_err(CliError::input)?;
        eprintln!(
            "identified: stiffness_scale {ks:.3}, yield_scale {ys:.3} (loss {before:.3} -> {after:.3})"
        );
        Some((ks, ys))
    } else {
        None
    };
    let mut out = serde_json::Map::new();
    let mut points = Vec::new();
    if !o.json {
        println!(
            "{:<34} {:>5} {:>5} {:>12} {:>12} {:>14} {:>16} {:>6}",
            "case", "n_x", "m", "median µs", "p99 µs", "task err mm", "prediction mm", "done"
        );
    }
    for case in all {
        let mut text = crate::scene_text::set_key(
            &base,
            "network",
            "vertices_per_axis",
            &case.per_axis.to_string(),
        );
        text =
            crate::scene_text::set_key(&text, "planner", "admm_iter", &case.admm_iter.to_string());
        text = crate::scene_text::set_key(&text, "planner", "horizon", &case.horizon.to_string());
        if case.identified
            && let Some((ks, ys)) = identified
        {
            text = crate::scene_text::set_key(
                &text,
                "network",
                "stiffness_scale",
                &format!("{ks:.6}"),
            );
            text = crate::scene_text::set_key(&text, "network", "yield_scale", &format!("{ys:.6}"));
        }
        let scene = knead_model::parse_scene(&text, &base_path)
            .map_err(|e| CliError::input(e.to_string()))?;
        let seconds = if case.per_axis > 2 {
            o.large_seconds
        } else {
            o.seconds
        };
        let r = run_one(&scene, o, seconds, Some(case.prune))?;
        let v = summarise(&r);
        if !o.json {
            println!(
                "{:<34} {:>5} {:>5} {:>12.0} {:>12.0} {:>14.2} {:>16.2} {:>6}",
                case.name(),
                r.nx,
                r.max_m,
                v["solve_median_us"].as_f64().unwrap_or(f64::NAN),
                v["solve_p99_us"].as_f64().unwrap_or(f64::NAN),
                r.final_error * 1e3,
                v["prediction_error_mm"].as_f64().unwrap_or(f64::NAN),
                if r.done { "yes" } else { "no" }
            );
        }
        points.push((
            case.name(),
            v["solve_median_us"].as_f64().unwrap_or(f64::NAN) * 1e-3,
            (r.final_error * 1e3).abs(),
        ));
        out.insert(case.name(), v);
    }
    if let Some(png) = &o.png {
        crate::plot::labelled_points(
            png,
            "closed loop: planner solve time against task error (flatten, MPM truth)",
            "median solve (ms)",
            "|task error| (mm)",
            &points,
        )
        .map_err(CliError::input)?;
    }
    if o.json {
        let v = serde_json::json!({ "cases": out, "seconds": o.seconds, "large_seconds": o.large_seconds });
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
    }
    Ok(ExitCode::SUCCESS)
}
