//! `knead fig2`: paper Fig. 2, force–displacement loops of the five joint topologies.

use std::io::Write;
use std::path::PathBuf;

use knead_model::Element;
use knead_model::joint_law::{JointLaw, cycle_path, simulate_path};

use crate::CliError;
use crate::plot::{Series, panels};

/// Arguments of `knead fig2`.
#[derive(clap::Args, Debug)]
pub struct Fig2Args {
    /// elastic | plastic | parallel | series | hardening (all five when omitted).
    #[arg(long)]
    topology: Option<String>,
    /// Spring stiffness k (N/m).
    #[arg(long, default_value_t = 100.0)]
    k: f64,
    /// Hardening spring k₂ (N/m).
    #[arg(long, default_value_t = 20.0)]
    k2: f64,
    /// Yield force (N).
    #[arg(long, default_value_t = 5.0)]
    fy: f64,
    /// Displacement amplitude (m).
    #[arg(long, default_value_t = 0.2)]
    amplitude: f64,
    /// Full cycles after the first loading.
    #[arg(long, default_value_t = 1)]
    cycles: usize,
    /// Samples per quarter cycle (yield and reversal points are added exactly).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Output CSV (`topology,u,force` with all five, `u,force` with one).
    #[arg(long)]
    csv: PathBuf,
    /// Also draw the loops into this PNG.
    #[arg(long)]
    png: Option<PathBuf>,
}

const TOPOLOGIES: [(&str, Element); 5] = [
    ("elastic", Element::Spring),
    ("plastic", Element::Slider),
    ("parallel", Element::Parallel),
    ("series", Element::Series),
    ("hardening", Element::Hardening),
];

fn check(name: &str, v: f64, allow_zero: bool) -> Result<(), CliError> {
    if v.is_finite() && (v > 0.0 || (allow_zero && v == 0.0)) {
        Ok(())
    } else {
        Err(CliError::input(format!(
            "--{name} must be a {} number, got {v}",
            if allow_zero {
                "non-negative"
            } else {
                "positive"
            }
        )))
    }
}

/// Runs `knead fig2`.
pub fn run(args: Fig2Args) -> Result<(), CliError> {
    check("k", args.k, false)?;
    check("k2", args.k2, true)?;
    check("fy", args.fy, true)?;
    check("amplitude", args.amplitude, false)?;
    if args.steps == 0 || args.steps > 100_000 || args.cycles > 1000 {
        return Err(CliError::input(
            "--steps must be in 1..=100000 and --cycles at most 1000",
        ));
    }
    let chosen: Vec<(&str, Element)> = match &args.topology {
        None => TOPOLOGIES.to_vec(),
        Some(t) => vec![*TOPOLOGIES.iter().find(|(n, _)| n == t).ok_or_else(|| {
            CliError::input(format!(
                "--topology `{t}`: expected one of elastic, plastic, parallel, series, hardening"
            ))
        })?],
    };
    let mut curves = Vec::new();
    for (name, element) in &chosen {
        let law = JointLaw {
            element: *element,
            k: args.k,
            k2: if *element == Element::Hardening {
                args.k2
            } else {
                0.0
            },
            yield_force: args.fy,
        };
        let path = cycle_path(&law, args.amplitude, args.cycles, args.steps);
        let samples = simulate_path(law, &path).map_err(|e| CliError::input(e.to_string()))?;
        curves.push((*name, samples));
    }
    let mut text = String::new();
    if chosen.len() == 1 {
        text.push_str("u,force\n");
        for (u, f) in &curves[0].1 {
            text.push_str(&format!("{u},{f}\n"));
        }
    } else {
        text.push_str("topology,u,force\n");
        for (name, samples) in &curves {
            for (u, f) in samples {
                text.push_str(&format!("{name},{u},{f}\n"));
            }
        }
    }
    std::fs::File::create(&args.csv)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .map_err(|e| CliError::input(format!("cannot write {}: {e}", args.csv.display())))?;
    if let Some(png) = &args.png {
        let series: Vec<Series<'_>> = curves
            .iter()
            .map(|(name, s)| Series {
                label: name,
                points: s,
            })
            .collect();
        panels(
            png,
            &format!(
                "joint force vs displacement (k = {}, F_y = {})",
                args.k, args.fy
            ),
            "u (m)",
            "force (N)",
            &series,
        )
        .map_err(|e| CliError::input(format!("cannot draw {}: {e}", png.display())))?;
    }
    Ok(())
}
