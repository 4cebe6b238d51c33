//! `knead latency FILE.mcap [--json] [--plot OUT.png] [--deadline-us D] [--compare A B]`:
//! per-stage latency from the header stamps every block carries. For a block computed from
//! inputs: transport = input received − input published, compute = published − first input
//! received, end-to-end = published − origin (the sensor sample at the head of the chain).
//! For the 1 kHz streams: the period between consecutive publish stamps, and the periods over
//! the deadline. The recorder's own transport is its receive time − the publish stamp.
//! Percentiles are nearest-rank over all samples: the value at rank ⌈q·n⌉.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use knead_blocks::{BlockKind, HEADER_FLAG_FORWARDED, Header};
use serde_json::{Value, json};

use crate::CliError;

/// `knead latency` arguments.
#[derive(clap::Args, Debug)]
pub struct LatencyArgs {
    /// The MCAP file (a second one with --compare).
    files: Vec<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Draw latency CDFs per stage and the 1 kHz loop's period over time into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// A period above this is a deadline miss (µs).
    #[arg(long, default_value_t = 1500.0)]
    deadline_us: f64,
    /// Two runs side by side: `--compare A.mcap B.mcap`.
    #[arg(long)]
    compare: bool,
}

/// The stage a block's producer is.
fn stage(kind: BlockKind) -> &'static str {
    match kind {
        BlockKind::RobotState => "robot",
        BlockKind::RobotCommand => "bridge",
        BlockKind::PointCloud => "camera",
        BlockKind::DeformableState => "estimator",
        BlockKind::Plan => "planner",
        BlockKind::BridgeStatus => "bridge_status",
        BlockKind::SimTruth => "sim_truth",
        BlockKind::SimParticles => "sim_particles",
    }
}

/// The stage of the link a block crossed from another host to reach this log.
fn hop_stage(kind: BlockKind) -> &'static str {
    match kind {
        BlockKind::RobotState => "hop robot",
        BlockKind::RobotCommand => "hop bridge",
        BlockKind::PointCloud => "hop camera",
        BlockKind::DeformableState => "hop estimator",
        BlockKind::Plan => "hop planner",
        BlockKind::BridgeStatus => "hop bridge_status",
        BlockKind::SimTruth => "hop sim_truth",
        BlockKind::SimParticles => "hop sim_particles",
    }
}

/// The 1 kHz streams whose period is checked.
const LOOPS: [BlockKind; 3] = [
    BlockKind::RobotState,
    BlockKind::RobotCommand,
    BlockKind::BridgeStatus,
];

/// Latency samples (ns) of one stage.
#[derive(Default)]
struct Stage {
    transport: Vec<f64>,
    compute: Vec<f64>,
    end_to_end: Vec<f64>,
}

/// A 1 kHz stream's periods (ns) and its timeline (s, µs).
type Loop = (Vec<f64>, Vec<(f64, f64)>);

/// Everything measured in one file.
#[derive(Default)]
pub struct Latency {
    stages: BTreeMap<&'static str, Stage>,
    loops: BTreeMap<&'static str, Loop>,
}

/// Nearest-rank percentile of sorted `v` (ns) in µs.
fn pct(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1] * 1e-3
}

fn summary(v: &mut [f64]) -> Value {
    v.sort_by(f64::total_cmp);
    json!({
        "p50": pct(v, 0.5),
        "p90": pct(v, 0.9),
        "p99": pct(v, 0.99),
        "p999": pct(v, 0.999),
        "max": v.last().map_or(f64::NAN, |m| m * 1e-3),
        "count": v.len(),
    })
}

/// Reads the stamps of `path`.
pub fn measure(path: &Path) -> Result<Latency, String> {
    let mut out = Latency::default();
    let mut headers: Vec<(BlockKind, u64, Header)> = Vec::new();
    let scan = knead_log::read_blocks(path, |s| {
        if let Some(h) = Header::read_from(s.body) {
            headers.push((s.kind, s.log_time, h));
        }
    })
    .map_err(|e| e.to_string())?;
    if !scan.end.is_complete() && headers.is_empty() {
        return Err(format!(
            "{}: no block samples could be read ({:?})",
            path.display(),
            scan.end
        ));
    }
    let offset = scan.monotonic_to_unix_ns().unwrap_or(0);
    let mut last_stamp: BTreeMap<BlockKind, (u64, u64)> = BTreeMap::new();
    let first_stamp = headers.iter().map(|h| h.2.stamp_ns).min().unwrap_or(0);
    for (kind, log_time, h) in &headers {
        let st = out.stages.entry(stage(*kind)).or_default();
        for input in &h.inputs {
            if input.stamp_ns != 0 && input.recv_ns >= input.stamp_ns {
                st.transport.push((input.recv_ns - input.stamp_ns) as f64);
            }
        }
        // The producer's own publish: on another host for a forwarded block.
        let forwarded = h.flags & HEADER_FLAG_FORWARDED != 0 && h.original_stamp_ns != 0;
        let produced = if forwarded {
            h.original_stamp_ns
        } else {
            h.stamp_ns
        };
        let first = &h.inputs[0];
        if first.stamp_ns != 0 && produced >= first.recv_ns {
            st.compute.push((produced - first.recv_ns) as f64);
        }
        if h.origin_stamp_ns != 0 && produced >= h.origin_stamp_ns && first.stamp_ns != 0 {
            st.end_to_end.push((produced - h.origin_stamp_ns) as f64);
        }
        if forwarded && h.stamp_ns >= h.original_stamp_ns {
            out.stages
                .entry(hop_stage(*kind))
                .or_default()
                .transport
                .push((h.stamp_ns - h.original_stamp_ns) as f64);
        }
        let published_unix = h.stamp_ns as i128 + offset;
        if offset != 0 && (*log_time as i128) >= published_unix {
            out.stages
                .entry("recorder")
                .or_default()
                .transport
                .push((*log_time as i128 - published_unix) as f64);
        }
        if LOOPS.contains(kind) {
            if let Some((seq, stamp)) = last_stamp.get(kind)
                && h.seq == seq + 1
                && h.stamp_ns >= *stamp
            {
                let period = (h.stamp_ns - stamp) as f64;
                let l = out.loops.entry(stage(*kind)).or_default();
                l.0.push(period);
                l.1.push(((h.stamp_ns - first_stamp) as f64 * 1e-9, period * 1e-3));
            }
            last_stamp.insert(*kind, (h.seq, h.stamp_ns));
        }
    }
    Ok(out)
}

/// The JSON of the output contract.
pub fn to_json(l: &mut Latency, deadline_us: f64) -> Value {
    let mut stages = serde_json::Map::new();
    for (name, st) in l.stages.iter_mut() {
        stages.insert(
            name.to_string(),
            json!({
                "transport_us": summary(&mut st.transport),
                "compute_us": summary(&mut st.compute),
                "end_to_end_us": summary(&mut st.end_to_end),
            }),
        );
    }
    let mut loops = serde_json::Map::new();
    for (name, (periods, _)) in l.loops.iter_mut() {
        let misses = periods.iter().filter(|p| **p * 1e-3 > deadline_us).count();
        loops.insert(
            name.to_string(),
            json!({
                "period_us": summary(periods),
                "deadline_misses": misses,
                "ticks": periods.len() + 1,
                "deadline_us": deadline_us,
            }),
        );
    }
    json!({ "stages": stages, "loops": loops })
}

fn print_table(title: &str, r: &Value) {
    println!("{title}");
    println!(
        "{:<18} {:<10} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "stage", "µs", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    let f = |v: &Value| v.as_f64().map_or("—".to_string(), |x| format!("{x:.1}"));
    if let Some(stages) = r["stages"].as_object() {
        for (name, s) in stages {
            for metric in ["transport_us", "compute_us", "end_to_end_us"] {
                let m = &s[metric];
                if m["count"].as_u64().unwrap_or(0) == 0 {
                    continue;
                }
                println!(
                    "{:<18} {:<10} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
                    name,
                    metric.trim_end_matches("_us"),
                    m["count"],
                    f(&m["p50"]),
                    f(&m["p90"]),
                    f(&m["p99"]),
                    f(&m["p999"]),
                    f(&m["max"])
                );
            }
        }
    }
    if let Some(loops) = r["loops"].as_object() {
        for (name, l) in loops {
            let p = &l["period_us"];
            println!(
                "{:<14} {:<10} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}   {} over {} µs",
                name,
                "period",
                p["count"],
                f(&p["p50"]),
                f(&p["p90"]),
                f(&p["p99"]),
                f(&p["p999"]),
                f(&p["max"]),
                l["deadline_misses"],
                l["deadline_us"]
            );
        }
    }
}

/// The latency picture: one panel per measure (compute, transport, end to end), each the CDF
/// of every stage on a log µs axis, and the first loop's period over time.
fn plot(l: &Latency, path: &Path) -> Result<(), String> {
    let cdf = |v: &[f64]| -> Vec<(f64, f64)> {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len() as f64;
        s.iter()
            .enumerate()
            .map(|(i, x)| (x * 1e-3, (i + 1) as f64 / n))
            .collect()
    };
    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut owners: Vec<usize> = Vec::new();
    let picks: [fn(&Stage) -> &Vec<f64>; 3] =
        [|st| &st.compute, |st| &st.transport, |st| &st.end_to_end];
    for (m, pick) in picks.iter().enumerate() {
        for (name, st) in &l.stages {
            let v = pick(st);
            if !v.is_empty() {
                curves.push((name.to_string(), cdf(v)));
                owners.push(m);
            }
        }
    }
    let titles = [
        "compute per stage: CDF (left is better)",
        "transport per stage: CDF (left is better)",
        "end to end per stage: CDF (left is better)",
    ];
    let mut panels: Vec<crate::plot::Panel<'_>> = (0..3)
        .map(|m| crate::plot::Panel {
            title: titles[m].to_string(),
            x_label: "latency",
            y_label: "fraction of samples",
            log_x: true,
            log_y: false,
            x_format: Some(crate::plot::duration_us),
            series: curves
                .iter()
                .zip(&owners)
                .filter(|(_, o)| **o == m)
                .map(|((label, points), _)| crate::plot::Series { label, points })
                .collect(),
        })
        .filter(|p| !p.series.is_empty())
        .collect();
    // The loop's period over the run: the longest period in each of ≤ 800 time bins (a run
    // has ~10⁵ ticks; the worst ones are what a person looks for), in ms.
    let worst: Vec<(f64, f64)>;
    if let Some((name, (_, timeline))) = l.loops.iter().next() {
        let (t0, t1) = (
            timeline.first().map_or(0.0, |p| p.0),
            timeline.last().map_or(1.0, |p| p.0),
        );
        let bins = 800usize;
        let width = ((t1 - t0) / bins as f64).max(1e-9);
        let mut max = vec![f64::NAN; bins];
        for &(t, us) in timeline {
            let b = (((t - t0) / width) as usize).min(bins - 1);
            max[b] = if max[b].is_nan() { us } else { max[b].max(us) };
        }
        worst = max
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(b, v)| (t0 + (b as f64 + 0.5) * width, v * 1e-3))
            .collect();
        panels.push(crate::plot::Panel {
            title: format!("{name} loop: longest period per bin (flat at 1 ms is better)"),
            x_label: "time (s)",
            y_label: "period (ms)",
            log_x: false,
            log_y: false,
            x_format: None,
            series: vec![crate::plot::Series {
                label: name,
                points: &worst,
            }],
        });
    }
    crate::plot::grid(path, "knead latency", 2, &panels)
}

pub fn run(args: LatencyArgs) -> Result<(), CliError> {
    let want = if args.compare { 2 } else { 1 };
    if args.files.len() != want {
        return Err(CliError::input(format!(
            "expected {want} MCAP file(s){}, got {}",
            if args.compare { " with --compare" } else { "" },
            args.files.len()
        )));
    }
    if !(args.deadline_us.is_finite() && args.deadline_us > 0.0) {
        return Err(CliError::input(format!(
            "--deadline-us: expected a positive number, got {}",
            args.deadline_us
        )));
    }
    let mut reports = Vec::new();
    for f in &args.files {
        let mut l = measure(f).map_err(CliError::input)?;
        if let Some(p) = &args.plot {
            let target = if args.compare {
                p.with_file_name(format!(
                    "{}-{}.png",
                    p.file_stem().and_then(|s| s.to_str()).unwrap_or("latency"),
                    reports.len()
                ))
            } else {
                p.clone()
            };
            plot(&l, &target).map_err(CliError::input)?;
        }
        reports.push(to_json(&mut l, args.deadline_us));
    }
    if args.json {
        if args.compare {
            println!("{}", json!({ "a": reports[0], "b": reports[1] }));
        } else {
            println!("{}", reports[0]);
        }
    } else if args.compare {
        print_compare(&args.files[0], &reports[0], &args.files[1], &reports[1]);
    } else {
        print_table(&args.files[0].display().to_string(), &reports[0]);
    }
    Ok(())
}

/// Two runs side by side: p50 and p99 of each metric, and B's p99 over A's.
fn print_compare(fa: &Path, a: &Value, fb: &Path, b: &Value) {
    println!("A: {}\nB: {}", fa.display(), fb.display());
    println!(
        "{:<14} {:<10} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "stage", "µs", "A p50", "B p50", "A p99", "B p99", "B/A p99"
    );
    let f = |v: &Value| v.as_f64().map_or("—".to_string(), |x| format!("{x:.1}"));
    let mut rows: Vec<(String, String, Value, Value)> = Vec::new();
    let names: std::collections::BTreeSet<String> = [a, b]
        .iter()
        .filter_map(|r| r["stages"].as_object())
        .flat_map(|m| m.keys().cloned())
        .collect();
    for name in &names {
        for metric in ["transport_us", "compute_us", "end_to_end_us"] {
            let (x, y) = (&a["stages"][name][metric], &b["stages"][name][metric]);
            if x["count"].as_u64().unwrap_or(0) + y["count"].as_u64().unwrap_or(0) > 0 {
                rows.push((
                    name.clone(),
                    metric.trim_end_matches("_us").to_string(),
                    x.clone(),
                    y.clone(),
                ));
            }
        }
    }
    let loops: std::collections::BTreeSet<String> = [a, b]
        .iter()
        .filter_map(|r| r["loops"].as_object())
        .flat_map(|m| m.keys().cloned())
        .collect();
    for name in &loops {
        rows.push((
            name.clone(),
            "period".into(),
            a["loops"][name]["period_us"].clone(),
            b["loops"][name]["period_us"].clone(),
        ));
    }
    for (name, metric, x, y) in rows {
        let ratio = match (x["p99"].as_f64(), y["p99"].as_f64()) {
            (Some(p), Some(q)) if p > 0.0 => format!("{:.2}", q / p),
            _ => "—".into(),
        };
        println!(
            "{:<14} {:<10} {:>9} {:>9} {:>9} {:>9} {:>8}",
            name,
            metric,
            f(&x["p50"]),
            f(&y["p50"]),
            f(&x["p99"]),
            f(&y["p99"]),
            ratio
        );
    }
}
