//! `knead log check | recover | info`.

use std::path::Path;

use knead_log::{LogReport, StreamEnd};
use serde_json::json;

use crate::CliError;

fn end_text(end: &StreamEnd) -> String {
    end.to_string()
}

fn report_json(report: &LogReport) -> serde_json::Value {
    let topics: serde_json::Map<String, serde_json::Value> = report
        .topics
        .iter()
        .map(|(name, t)| {
            (
                name.clone(),
                json!({
                    "schema": t.schema,
                    "count": t.count,
                    "gaps": t.gaps,
                    "gap_events": t.gap_events,
                    "restarts": t.restarts,
                    "undecodable": t.undecodable,
                    "invalid": t.invalid,
                    "rate_hz": t.rate_hz(),
                    "first_log_ns": t.first_log_ns,
                    "last_log_ns": t.last_log_ns,
                }),
            )
        })
        .collect();
    json!({
        "topics": topics,
        "ok": report.ok(),
        "end": end_text(&report.end),
        "complete": report.end.is_complete(),
        "unknown_channel_messages": report.unknown_channel,
        "messages": report.messages(),
    })
}

fn print_table(report: &LogReport) {
    println!(
        "{:<28} {:>8} {:>10} {:>6} {:>8} {:>8} {:>10}",
        "topic", "count", "rate_hz", "gaps", "restarts", "invalid", "duration_s"
    );
    for (name, t) in &report.topics {
        let span = t.last_log_ns.saturating_sub(t.first_log_ns) as f64 * 1e-9;
        println!(
            "{:<28} {:>8} {:>10.2} {:>6} {:>8} {:>8} {:>10.3}",
            name,
            t.count,
            t.rate_hz(),
            t.gaps,
            t.restarts,
            t.invalid,
            span
        );
    }
    println!("file: {}", end_text(&report.end));
    if report.unknown_channel > 0 {
        println!(
            "messages on undeclared channels: {}",
            report.unknown_channel
        );
    }
    for t in report.topics.values().filter(|t| t.undecodable > 0) {
        println!("undecodable records in {}: {}", t.schema, t.undecodable);
    }
}

fn read(path: &Path) -> Result<LogReport, CliError> {
    let report = knead_log::check(path).map_err(|e| CliError::input(e.to_string()))?;
    if report.topics.is_empty() && !report.end.is_complete() {
        return Err(CliError::input(format!(
            "{}: not a readable MCAP file: {}",
            path.display(),
            end_text(&report.end)
        )));
    }
    Ok(report)
}

/// `knead log check FILE [--json]`: exit 1 on gaps, undecodable records or a damaged file.
pub fn check(path: &Path, as_json: bool) -> Result<bool, CliError> {
    let report = read(path)?;
    if as_json {
        println!("{}", report_json(&report));
    } else {
        print_table(&report);
        println!("{}", if report.ok() { "ok" } else { "NOT ok" });
    }
    Ok(report.ok())
}

/// `knead log info FILE [--json]`.
pub fn info(path: &Path, as_json: bool) -> Result<(), CliError> {
    let report = read(path)?;
    if as_json {
        let mut v = report_json(&report);
        v["metadata"] = json!(report.metadata);
        println!("{v}");
        return Ok(());
    }
    println!("{}", path.display());
    for (name, entries) in &report.metadata {
        println!("metadata `{name}`:");
        for (k, v) in entries {
            let first = v.lines().next().unwrap_or("");
            let more = if v.lines().count() > 1 {
                format!(" … ({} lines)", v.lines().count())
            } else {
                String::new()
            };
            println!("  {k} = {first}{more}");
        }
    }
    print_table(&report);
    Ok(())
}

/// `knead log recover IN OUT [--json]`.
pub fn recover(input: &Path, output: &Path, as_json: bool) -> Result<(), CliError> {
    let report = knead_log::recover(input, output).map_err(|e| CliError::input(e.to_string()))?;
    let kept: serde_json::Map<String, serde_json::Value> = report
        .kept
        .topics
        .iter()
        .map(|(k, t)| (k.clone(), json!(t.count)))
        .collect();
    if as_json {
        println!(
            "{}",
            json!({
                "input_end": end_text(&report.kept.end),
                "kept": kept,
                "kept_messages": report.kept.messages(),
                "input_bytes": report.input_bytes,
                "lost_bytes": report.lost_bytes,
                "output": output.display().to_string(),
            })
        );
    } else {
        println!("{}: {}", input.display(), end_text(&report.kept.end));
        for (topic, t) in &report.kept.topics {
            println!("  kept {:>8} on {topic}", t.count);
        }
        println!(
            "kept {} messages; lost the last {} of {} bytes (the chunk open when the writer stopped); wrote {}",
            report.kept.messages(),
            report.lost_bytes,
            report.input_bytes,
            output.display()
        );
    }
    Ok(())
}

/// `knead log plot`: a 2 × 2 grid of the run as recorded — the EE path (the sim's truth), the
/// contact force on the sphere, the task judge's surface p90 (flatten; the centroid error
/// for a push) on the particles, and the planner's solve time per plan.
pub fn plot(path: &Path, png: &Path) -> Result<(), CliError> {
    use knead_blocks::{BlockKind, Plan, SimTruth, from_bytes};
    let mut ee_z = Vec::new();
    let mut ee_x = Vec::new();
    let mut force = Vec::new();
    let mut solve = Vec::new();
    knead_log::read_blocks(path, |s| match s.kind {
        BlockKind::SimTruth => {
            if let Some(t) = from_bytes::<SimTruth>(s.body) {
                let time = t.header.scene_time_ns as f64 * 1e-9;
                ee_z.push((time, t.ee_position[2] * 1e3));
                ee_x.push((time, t.ee_position[0] * 1e3));
                let f = t.ee_contact_force;
                force.push((time, (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()));
            }
        }
        BlockKind::Plan => {
            if let Some(p) = from_bytes::<Plan>(s.body) {
                solve.push((
                    p.header.scene_time_ns as f64 * 1e-9,
                    p.solve_ns as f64 * 1e-6,
                ));
            }
        }
        _ => {}
    })
    .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
    if ee_z.is_empty() {
        return Err(CliError::input(format!(
            "{}: no sim/truth samples to plot",
            path.display()
        )));
    }
    // The judge on the particles, when the log carries them and its scene has a task.
    let judged = crate::judge_cmd::judge_log(path, None).ok();
    let (judge_title, judge_series): (String, Vec<(f64, f64)>) = match &judged {
        Some(j) => {
            let frames = j.judge.frames();
            if frames.iter().any(|f| f.flatten.is_some()) {
                (
                    "the judge: surface p90 on the particles (lower is better)".into(),
                    frames
                        .iter()
                        .filter_map(|f| f.flatten.map(|m| (f.time, m.p90 * 1e3)))
                        .collect(),
                )
            } else {
                (
                    "the judge: centroid error on the particles (lower is better)".into(),
                    frames
                        .iter()
                        .filter_map(|f| f.push.map(|m| (f.time, m.error * 1e3)))
                        .collect(),
                )
            }
        }
        None => (
            "the judge: no particles or no task in this log".into(),
            Vec::new(),
        ),
    };
    let panels = [
        crate::plot::Panel::linear(
            "EE sphere centre (truth)",
            "scene time (s)",
            "mm",
            vec![
                crate::plot::Series {
                    label: "z",
                    points: &ee_z,
                },
                crate::plot::Series {
                    label: "x",
                    points: &ee_x,
                },
            ],
        ),
        crate::plot::Panel::linear(
            "contact force on the sphere (truth)",
            "scene time (s)",
            "|F| (N)",
            vec![crate::plot::Series {
                label: "|F|",
                points: &force,
            }],
        ),
        crate::plot::Panel::linear(
            judge_title,
            "scene time (s)",
            "mm",
            vec![crate::plot::Series {
                label: "judge",
                points: &judge_series,
            }],
        ),
        crate::plot::Panel::linear(
            "planner solve time per plan (lower is better)",
            "scene time (s)",
            "ms",
            vec![crate::plot::Series {
                label: "solve",
                points: &solve,
            }],
        ),
    ];
    crate::plot::grid(png, &format!("{}", path.display()), 2, &panels).map_err(CliError::input)
}
