//! `knead bench closed-loop`: the in-process closed loop ([`crate::closed_loop`]) over the
//! ablations, on one scene: (i) sampling-based C3+ (the planner as configured), (ii) C3+
//! without sampling, (iii) the earlier scripted press sequence with C3+ tracking its carrot,
//! (iv) that carrot under impedance with no C3+, (v) open-loop rasters (grid presses and
//! sweeps; a straight push). Per case the judge's verdict and metrics on the MPM truth,
//! time to reach, peak contact force, planning cycle time p50 / p99 and the model's
//! one-horizon prediction error.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::{Value, json};

use crate::CliError;
use crate::closed_loop::{LoopOptions, LoopReport, Strategy};

/// Options.
pub struct Options {
    pub scene: Option<PathBuf>,
    pub seconds: f64,
    pub strategies: Vec<String>,
    pub progress: f64,
    pub png: Option<PathBuf>,
    pub judge_png: Option<PathBuf>,
    pub json: bool,
}

/// Percentile of unsorted samples (NaN when there are none).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    crate::stats::percentile(&s, p)
}

/// The judge's verdict and the run's figures as JSON.
pub fn summarise(r: &LoopReport) -> Value {
    let v = &r.verdict;
    let metrics = match (v.end.flatten, v.end.push) {
        (Some(f), _) => json!({
            "p50_mm": f.p50 * 1e3,
            "p90_mm": f.p90 * 1e3,
            "max_mm": f.max * 1e3,
            "footprint_cm2": f.footprint * 1e4,
            "particles": f.particles,
        }),
        (_, Some(p)) => json!({
            "centroid_error_mm": p.error * 1e3,
            "yaw_deg": p.yaw.to_degrees(),
            "yaw_change_deg": v.start.push.map(|s| (p.yaw - s.yaw).to_degrees()),
            "particles": p.particles,
        }),
        _ => Value::Null,
    };
    json!({
        "task": v.task,
        "reached": v.reached,
        "reached_at_s": v.reached_at_s,
        "first_held_s": v.first_held_s,
        "lost_particles": v.lost_particles,
        "metrics": metrics,
        "peak_force_n": r.peak_force,
        "solve_p50_us": percentile(&r.solve_us, 0.5),
        "solve_p99_us": percentile(&r.solve_us, 0.99),
        "plans": r.solve_us.len(),
        "failed_plans": r.failed,
        "over_budget": r.over_budget,
        "prediction_error_mm": percentile(&r.prediction_error, 0.5) * 1e3,
        "start_error_mm": start_errors(&r.start_error),
        "ee_start_error_mm": start_errors(&r.ee_start_error),
        "nx": r.nx,
        "m": r.m,
        "done_at_s": r.done_at,
        "modes": {"c3": r.modes[0], "reposition": r.modes[1], "retreat": r.modes[2], "done": r.modes[3]},
        "wall_s": r.wall_s,
    })
}

/// p50 and p99 (mm) of the start state C3+ used (latency-compensated) and of the measured
/// state it came from, each against the truth at the first knot's time.
fn start_errors(pairs: &[(f64, f64)]) -> Value {
    let predicted: Vec<f64> = pairs.iter().map(|p| p.0 * 1e3).collect();
    let measured: Vec<f64> = pairs.iter().map(|p| p.1 * 1e3).collect();
    json!({
        "plans": pairs.len(),
        "predicted_p50": percentile(&predicted, 0.5),
        "predicted_p99": percentile(&predicted, 0.99),
        "measured_p50": percentile(&measured, 0.5),
        "measured_p99": percentile(&measured, 0.99),
    })
}

/// The strategies for `scene`, by name.
pub fn strategies(scene: &knead_model::Scene) -> Vec<(String, Strategy)> {
    let mut v = vec![
        ("sampling_c3plus".to_string(), Strategy::Sampling),
        ("c3plus_no_sampling".to_string(), Strategy::NoSampling),
        ("scripted_presses".to_string(), Strategy::Scripted),
        ("impedance_only".to_string(), Strategy::Impedance),
    ];
    for (name, path) in super::raster::baselines(scene) {
        v.push((name.to_string(), Strategy::Raster(path)));
    }
    v
}

pub fn run(o: &Options) -> Result<ExitCode, CliError> {
    if !(o.seconds.is_finite() && o.seconds > 0.0 && o.seconds <= 3600.0) {
        return Err(CliError::input(format!(
            "--seconds: expected seconds in (0, 3600], got {}",
            o.seconds
        )));
    }
    let path = o.scene.clone().unwrap_or_else(super::mpm::default_scene);
    let scene = knead_model::load_scene(&path).map_err(|e| CliError::input(e.to_string()))?;
    let all = strategies(&scene);
    let chosen: Vec<(String, Strategy)> = if o.strategies.is_empty() {
        all
    } else {
        let mut v = Vec::new();
        for name in &o.strategies {
            let s = all.iter().find(|(n, _)| n == name).ok_or_else(|| {
                CliError::input(format!(
                    "--strategy: expected one of {}, got `{name}`",
                    all.iter()
                        .map(|(n, _)| n.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
            v.push(s.clone());
        }
        v
    };
    // The output places are checked before the first case runs, not after minutes of them.
    if let Some(dir) = &o.judge_png {
        std::fs::create_dir_all(dir).map_err(|e| {
            CliError::input(format!(
                "--judge-png: cannot create the folder {}: {e}",
                dir.display()
            ))
        })?;
    }
    if let Some(png) = &o.png {
        let parent = png.parent().filter(|p| !p.as_os_str().is_empty());
        if parent.is_some_and(|p| !p.is_dir()) {
            return Err(CliError::input(format!(
                "--png {}: its folder does not exist",
                png.display()
            )));
        }
    }
    let mut out = serde_json::Map::new();
    let mut points = Vec::new();
    if !o.json {
        println!(
            "{:<20} {:>7} {:>9} {:>8} {:>8} {:>8} {:>8} {:>10} {:>10} {:>8}",
            "case",
            "reached",
            "at s",
            "p50 mm",
            "p90 mm",
            "max mm",
            "peak N",
            "cycle p50",
            "cycle p99",
            "pred mm"
        );
    }
    for (name, strategy) in chosen {
        let r = crate::closed_loop::run(
            &scene,
            &LoopOptions {
                seconds: o.seconds,
                threads: None,
                strategy,
                progress: o.progress,
            },
        )
        .map_err(CliError::input)?;
        let v = summarise(&r);
        if !o.json {
            let m = &v["metrics"];
            let f = |k: &str| m[k].as_f64().unwrap_or(f64::NAN);
            let (a, b, c) = if m.get("p90_mm").is_some() {
                (f("p50_mm"), f("p90_mm"), f("max_mm"))
            } else {
                (f64::NAN, f("centroid_error_mm"), f("yaw_deg"))
            };
            println!(
                "{:<20} {:>7} {:>9} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>10.0} {:>10.0} {:>8.2}",
                name,
                if r.verdict.reached { "yes" } else { "no" },
                r.verdict
                    .reached_at_s
                    .map_or("—".to_string(), |t| format!("{t:.2}")),
                a,
                b,
                c,
                r.peak_force,
                v["solve_p50_us"].as_f64().unwrap_or(f64::NAN),
                v["solve_p99_us"].as_f64().unwrap_or(f64::NAN),
                v["prediction_error_mm"].as_f64().unwrap_or(f64::NAN),
            );
        }
        if let Some(dir) = &o.judge_png {
            let png = dir.join(format!("{name}.png"));
            crate::judge_plot::draw(&png, &format!("{} — {name}", path.display()), &r.judge)
                .map_err(|e| CliError::input(format!("--judge-png {}: {e}", png.display())))?;
        }
        let end = r.verdict.end;
        let figure = end
            .flatten
            .map_or_else(|| end.push.map_or(f64::NAN, |p| p.error), |f| f.p90);
        points.push((
            name.clone(),
            r.verdict
                .reached_at_s
                .or(r.verdict.first_held_s)
                .unwrap_or(o.seconds),
            figure * 1e3,
        ));
        out.insert(name, v);
    }
    if let Some(png) = &o.png {
        draw(png, &points, o.seconds).map_err(CliError::input)?;
    }
    if o.json {
        let v = json!({ "scene": path.display().to_string(), "seconds": o.seconds, "cases": out });
        println!(
            "{}",
            serde_json::to_string_pretty(&super::machine::stamped(v)).expect("JSON")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The ablation picture: each case's time to reach (the run's length if it never did)
/// against its final p90 (flatten) or centroid error (push), judged on the MPM truth.
fn draw(png: &std::path::Path, points: &[(String, f64, f64)], seconds: f64) -> Result<(), String> {
    let labelled: Vec<(String, f64, f64)> = points
        .iter()
        .map(|(name, t, err)| {
            let when = if *t < seconds - 1e-9 {
                format!("reached at {t:.1} s")
            } else {
                format!("not reached in {seconds:.0} s")
            };
            (format!("{name}: {when}, {err:.1} mm"), *t, *err)
        })
        .collect();
    crate::plot::labelled_points(
        png,
        "closed loop: time to reach against the final error, on the MPM truth (lower left is better)",
        "time to reach, or the run's length if never (s)",
        "final surface p90 or centroid error (mm)",
        &labelled,
    )
}

/// `--replot FILE --png OUT`: the picture again from a saved `--json` report, nothing run.
pub fn replot(from: &std::path::Path, png: &std::path::Path) -> Result<ExitCode, CliError> {
    let text = std::fs::read_to_string(from)
        .map_err(|e| CliError::input(format!("{}: {e}", from.display())))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| {
        CliError::input(format!("{}: not a closed-loop report: {e}", from.display()))
    })?;
    let seconds = v["seconds"].as_f64().ok_or_else(|| {
        CliError::input(format!("{}: seconds: expected a number", from.display()))
    })?;
    let cases = v["cases"]
        .as_object()
        .ok_or_else(|| CliError::input(format!("{}: cases: expected an object", from.display())))?;
    let points: Vec<(String, f64, f64)> = cases
        .iter()
        .map(|(name, c)| {
            let t = c["reached_at_s"]
                .as_f64()
                .or(c["first_held_s"].as_f64())
                .unwrap_or(seconds);
            let m = &c["metrics"];
            let err = m["p90_mm"]
                .as_f64()
                .or(m["centroid_error_mm"].as_f64())
                .unwrap_or(f64::NAN);
            (name.clone(), t, err)
        })
        .collect();
    draw(png, &points, seconds).map_err(CliError::input)?;
    Ok(ExitCode::SUCCESS)
}
