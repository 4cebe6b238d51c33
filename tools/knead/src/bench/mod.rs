//! `knead bench …`: measurements that print figures (never assertions).

mod bus;
mod c3;
mod latency;
mod lcp;
mod load;
mod peer;
mod ports;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

use crate::CliError;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Transport latency (event, poll, bare iceoryx2, Unix socket) and recorder capacity.
    Bus {
        /// Seconds per transport mode.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Also record the event-driven phase to this MCAP file with knead-recorder.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Seconds per recorder load level.
        #[arg(long, default_value_t = 2.0)]
        level_seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// LCP solve time, pivots and residual on step LCPs and random Stewart–Trinkle problems.
    Lcp {
        /// Cold solves per case.
        #[arg(long, default_value_t = 100)]
        repeats: usize,
        /// Also time Drake's MobyLcpSolver on the same problems (`drake`: the Python of a
        /// venv with PyPI drake; or give its path).
        #[arg(long)]
        vs: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// C3+ solve time at the dough scene's size, Riccati against clarabel.
    C3 {
        /// Warm-started solves per configuration.
        #[arg(long, default_value_t = 30)]
        solves: usize,
        /// Also sweep admm_iter and rho_scale: solve time against cost and complementarity
        /// violation (cart-pole closed loop and dough size).
        #[arg(long)]
        sweep: bool,
        /// With --sweep: draw time against cost, one curve per rho_scale, into this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// (internal) the receiving process of `bench bus`.
    #[command(hide = true)]
    BusPeer {
        #[arg(long)]
        role: String,
        #[arg(long)]
        prefix: String,
        #[arg(long)]
        uds: Option<PathBuf>,
    },
}

pub fn run(command: BenchCommand) -> Result<ExitCode, CliError> {
    match command {
        BenchCommand::Bus {
            seconds,
            record,
            level_seconds,
            json,
        } => {
            for (name, v) in [("--seconds", seconds), ("--level-seconds", level_seconds)] {
                if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                    return Err(CliError::input(format!(
                        "{name} must be a number of seconds in (0, 3600], got {v}"
                    )));
                }
            }
            let report = bus::run(&bus::BusBenchOptions {
                seconds,
                record,
                level_seconds,
            })
            .map_err(CliError::input)?;
            if json {
                println!("{report}");
            } else {
                bus::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Lcp { repeats, vs, json } => {
            if repeats == 0 || repeats > 100_000 {
                return Err(CliError::input(format!(
                    "--repeats must be in 1..=100000, got {repeats}"
                )));
            }
            let python = match vs.as_deref() {
                None => None,
                Some("drake") => Some(PathBuf::from(
                    std::env::var("KNEAD_DRAKE_PYTHON")
                        .unwrap_or_else(|_| "target/drake-venv/bin/python".into()),
                )),
                Some(other) if other.contains('/') => Some(PathBuf::from(other)),
                Some(other) => {
                    return Err(CliError::input(format!(
                        "--vs `{other}`: expected `drake` or the path of a Python with pydrake"
                    )));
                }
            };
            let report = lcp::run(repeats, python.as_deref()).map_err(CliError::input)?;
            if json {
                println!("{report}");
            } else {
                lcp::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::C3 {
            solves,
            sweep,
            png,
            json,
        } => {
            if solves == 0 || solves > 100_000 {
                return Err(CliError::input(format!(
                    "--solves must be in 1..=100000, got {solves}"
                )));
            }
            let mut report = c3::run(solves).map_err(CliError::input)?;
            if sweep {
                let points = c3::sweep(solves.min(5)).map_err(CliError::input)?;
                if let Some(png) = &png {
                    draw_sweep(png, &points).map_err(CliError::input)?;
                }
                if !json {
                    println!(
                        "{:<11} {:>5} {:>5} {:>11} {:>14} {:>12}",
                        "problem", "admm", "rho", "median_us", "cost", "violation"
                    );
                    for p in &points {
                        println!(
                            "{:<11} {:>5} {:>5} {:>11.1} {:>14.4e} {:>12.3e}",
                            p.problem, p.admm_iter, p.rho_scale, p.median_us, p.cost, p.violation
                        );
                    }
                }
                report["sweep"] = c3::sweep_json(&points);
            }
            if json {
                println!("{report}");
            } else if let Some(cases) = report["cases"].as_object() {
                println!("{:<32} {:>11} {:>11}", "case", "median_us", "p99_us");
                for (name, c) in cases {
                    println!(
                        "{:<32} {:>11.1} {:>11.1}",
                        name,
                        c["median_us"].as_f64().unwrap_or(f64::NAN),
                        c["p99_us"].as_f64().unwrap_or(f64::NAN)
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::BusPeer { role, prefix, uds } => {
            peer::run(&role, &prefix, uds.as_deref()).map_err(CliError::input)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Solve time against cost for the sweep: one panel per problem, one curve per rho_scale.
fn draw_sweep(path: &std::path::Path, points: &[c3::SweepPoint]) -> Result<(), String> {
    let mut series = Vec::new();
    let mut labels = Vec::new();
    for problem in ["cartpole", "dough_size"] {
        for rho in [1.2, 2.0, 3.0, 10.0] {
            let pts: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.problem == problem && p.rho_scale == rho && p.cost.is_finite())
                .map(|p| (p.median_us / 1e3, p.cost))
                .collect();
            labels.push(format!("{problem}, rho {rho}"));
            series.push(pts);
        }
    }
    let panels: Vec<crate::plot::Series<'_>> = labels
        .iter()
        .zip(&series)
        .map(|(l, s)| crate::plot::Series {
            label: l,
            points: s,
        })
        .collect();
    crate::plot::panels(
        path,
        "C3+: cost against median solve time (admm_iter 1…20)",
        "solve (ms)",
        "cost",
        &panels,
    )
}
