//! `knead bench …`: measurements that print figures (never assertions).

mod bridge;
mod bus;
mod c3;
mod camera;
pub mod closed_loop;
mod estimator;
mod fuzz;
mod latency;
mod lcp;
mod load;
pub mod machine;
mod mpm;
mod peer;
mod planner;
mod ports;
mod raster;
mod realistic;
pub mod scripted;
mod soak;
mod tasks;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

use crate::CliError;

/// A binary built beside this one (`knead-sim`, `knead-recorder`).
pub fn sibling_exe(name: &str) -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let path = exe.with_file_name(name);
    if path.exists() {
        Ok(path)
    } else {
        Err(format!(
            "{} not found: build it (`cargo build --release --workspace --bins`)",
            path.display()
        ))
    }
}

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
        /// Only the cases whose name contains this text (e.g. `dough_cube`).
        #[arg(long)]
        case: Option<String>,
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
    /// MPM particle·steps/s and real-time factor (1 and 2 threads, default and fine presets,
    /// the sim process alone and beside estimator and recorder).
    Mpm {
        /// Scene file (default: shared/scenes/flatten.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Scene seconds timed per case (the fine preset runs half).
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Also run taichi 1.7.4 on the same scene (`taichi`: target/taichi-venv or
        /// $KNEAD_TAICHI_PYTHON; or the path of a Python with taichi).
        #[arg(long)]
        vs: Option<String>,
        /// Also measure vertex error against resolution (Δx 15 … 3.75 mm).
        #[arg(long)]
        accuracy: bool,
        /// With --accuracy: plot speed against error into this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The bridge's tick compute time and wake-up lateness at 1 kHz against a clock_nanosleep
    /// baseline in the same run.
    Bridge {
        /// Scene file (default: shared/scenes/flatten.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Seconds at 1 kHz.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Mutation fuzzing of the scene, launch, LCS JSON, .dat and MCAP readers (not in CI).
    Fuzz {
        /// Seconds in all, shared by the targets.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Only this target: scene, launch, lcs, dat or mcap.
        #[arg(long)]
        target: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The simulated set for M minutes: memory, file descriptors, bridge timing, lost samples.
    Soak {
        /// Wall-clock minutes.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The camera service (knead-camera, Python): its pipeline per 640 × 480 frame against
    /// librealsense's deprojection, and the service end to end at 30 Hz.
    Camera {
        /// Frames timed in the pipeline part.
        #[arg(long, default_value_t = 300)]
        frames: usize,
        /// Seconds of the service at 30 Hz.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Estimator vertex error against the sim's truth and time per frame.
    Estimator {
        /// Scene file (default: shared/scenes/flatten.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Sampling C3+ in the in-process closed loop on every scene of a set, judged on the MPM
    /// truth: the success rate and each scene's metrics.
    Tasks {
        /// The folder of scene files (default: shared/scenes/set).
        #[arg(long)]
        set: Option<PathBuf>,
        /// Scene seconds per scene.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The closed loop in one process (sim, estimator, planner, bridge in scene time): planner
    /// solve time against task error and the model's prediction error, over network size,
    /// pruning, admm_iter, horizon and identified parameters.
    ClosedLoop {
        /// The scene (default: shared/scenes/flatten.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Scene seconds per case.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Run only these strategies (repeatable): sampling_c3plus, c3plus_no_sampling,
        /// scripted_presses, impedance_only, raster_grid, raster_sweeps (flatten) or
        /// raster_push (push).
        #[arg(long = "strategy")]
        strategies: Vec<String>,
        /// Print progress every this many scene seconds.
        #[arg(long, default_value_t = 0.0)]
        progress: f64,
        /// Draw time to reach against the final p90 into this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Run nothing: redraw --png from the JSON a previous `--json` run printed.
        #[arg(long, requires = "png")]
        replot: Option<PathBuf>,
        /// Draw each case's judge picture (height maps, p90 / max over time) into this
        /// folder as CASE.png.
        #[arg(long)]
        judge_png: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The planner's cycle alone on the scene's settled dough: cycle time over every
    /// candidate (p50, p99) and the LCS sizes.
    Planner {
        /// The scene (default: shared/scenes/flatten.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Cycles to time.
        #[arg(long, default_value_t = 40)]
        cycles: usize,
        /// Override the scene's planner.samples.
        #[arg(long)]
        samples: Option<usize>,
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
                println!("{}", machine::stamped(report));
            } else {
                bus::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Mpm {
            scene,
            seconds,
            vs,
            accuracy,
            png,
            json,
        } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 600.0) {
                return Err(CliError::input(format!(
                    "--seconds must be in (0, 600], got {seconds}"
                )));
            }
            let taichi = match vs.as_deref() {
                None => None,
                Some("taichi") => Some(PathBuf::from(
                    std::env::var("KNEAD_TAICHI_PYTHON")
                        .unwrap_or_else(|_| "target/taichi-venv/bin/python".into()),
                )),
                Some(other) if other.contains('/') => Some(PathBuf::from(other)),
                Some(other) => {
                    return Err(CliError::input(format!(
                        "--vs `{other}`: expected `taichi` or the path of a Python with taichi"
                    )));
                }
            };
            let report = mpm::run(&mpm::MpmBenchOptions {
                scene: scene.unwrap_or_else(mpm::default_scene),
                seconds,
                taichi,
                accuracy,
                png,
            })
            .map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                mpm::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Bridge {
            scene,
            seconds,
            json,
        } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                return Err(CliError::input(format!(
                    "--seconds must be in (0, 3600], got {seconds}"
                )));
            }
            let report = bridge::run(&scene.unwrap_or_else(mpm::default_scene), seconds)
                .map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                bridge::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Fuzz {
            seconds,
            target,
            json,
        } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0) {
                return Err(CliError::input(format!(
                    "--seconds must be in (0, 86400], got {seconds}"
                )));
            }
            let report = fuzz::run(seconds, target.as_deref()).map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                fuzz::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Tasks { set, seconds, json } => {
            tasks::run(&tasks::Options { set, seconds, json })
        }
        BenchCommand::ClosedLoop {
            png,
            replot: Some(from),
            ..
        } => match png {
            Some(png) => closed_loop::replot(&from, &png),
            None => Err(CliError::input("--replot: give --png OUT for the picture")),
        },
        BenchCommand::ClosedLoop {
            scene,
            seconds,
            strategies,
            progress,
            png,
            judge_png,
            json,
            replot: None,
        } => closed_loop::run(&closed_loop::Options {
            scene,
            seconds,
            strategies,
            progress,
            png,
            judge_png,
            json,
        }),
        BenchCommand::Planner {
            scene,
            cycles,
            samples,
        } => {
            if cycles == 0 || cycles > 100_000 {
                return Err(CliError::input(format!(
                    "--cycles must be in 1..=100000, got {cycles}"
                )));
            }
            let path = scene.unwrap_or_else(mpm::default_scene);
            let scene =
                knead_model::load_scene(&path).map_err(|e| CliError::input(e.to_string()))?;
            let report = planner::run(&scene, cycles, samples).map_err(CliError::input)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&machine::stamped(report)).expect("JSON")
            );
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Soak { minutes, json } => {
            if !(minutes.is_finite() && minutes > 0.0 && minutes <= 1440.0) {
                return Err(CliError::input(format!(
                    "--minutes must be in (0, 1440], got {minutes}"
                )));
            }
            let report = soak::run(minutes).map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                soak::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Camera {
            frames,
            seconds,
            json,
        } => {
            let valid = (10..=100_000).contains(&frames)
                && seconds.is_finite()
                && (1.0..=3600.0).contains(&seconds);
            if !valid {
                return Err(CliError::input(format!(
                    "--frames 10 … 100000 and --seconds 1 … 3600, got {frames} and {seconds}"
                )));
            }
            let report = camera::run(frames, seconds).map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                camera::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Estimator { scene, json } => {
            let report = estimator::run(&scene.unwrap_or_else(mpm::default_scene))
                .map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
            } else {
                estimator::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Lcp {
            repeats,
            case,
            vs,
            json,
        } => {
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
            let report =
                lcp::run(repeats, case.as_deref(), python.as_deref()).map_err(CliError::input)?;
            if json {
                println!("{}", machine::stamped(report));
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
                println!("{}", machine::stamped(report));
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
                if let Some(backends) = report["riccati_backends"].as_object() {
                    println!("Riccati back ends (median µs of a C3+ solve; faer / knead):");
                    for (case, b) in backends {
                        if let Some(auto) = b.as_str() {
                            println!("  {case:<20} {auto}");
                            continue;
                        }
                        let cols: Vec<String> = b
                            .as_object()
                            .into_iter()
                            .flatten()
                            .filter_map(|(k, v)| {
                                if let Some(m) = v["median_us"].as_f64() {
                                    Some(format!("{k} {m:.0}"))
                                } else {
                                    v.as_f64().map(|r| format!("{k} {r:.2}"))
                                }
                            })
                            .collect();
                        println!("  {case:<20} {}", cols.join(", "));
                    }
                }
                let v = &report["c3plus_vs_miqp"];
                println!(
                    "C3+ / MIQP projection on {} small problems: cost ratio median {:.3} (max {:.3}), time ratio median {:.4}",
                    v["problems"],
                    v["cost_ratio_median"].as_f64().unwrap_or(f64::NAN),
                    v["cost_ratio_max"].as_f64().unwrap_or(f64::NAN),
                    v["time_ratio_median"].as_f64().unwrap_or(f64::NAN)
                );
                if let Some(shapes) = report["gemm_vs_matrixmultiply"].as_object() {
                    for (shape, g) in shapes {
                        let kernels: Vec<String> = g["kernels"]
                            .as_object()
                            .map(|k| {
                                k.iter()
                                    .map(|(name, us)| {
                                        format!("{name} {:.2}", us.as_f64().unwrap_or(f64::NAN))
                                    })
                                    .collect()
                            })
                            .unwrap_or_default();
                        println!(
                            "GEMM {shape} ({}): knead {:.2} µs, matrixmultiply {:.2} µs, ratio {:.2}; kernels µs: {}",
                            g["kernel"].as_str().unwrap_or("?"),
                            g["knead_us"].as_f64().unwrap_or(f64::NAN),
                            g["matrixmultiply_us"].as_f64().unwrap_or(f64::NAN),
                            g["ratio"].as_f64().unwrap_or(f64::NAN),
                            kernels.join(", ")
                        );
                    }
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

/// Solve time against cost for the sweep: one panel per problem, one curve per rho_scale,
/// solve time on a log axis.
fn draw_sweep(path: &std::path::Path, points: &[c3::SweepPoint]) -> Result<(), String> {
    let problems = ["cartpole", "dough_size"];
    let rhos = [1.2, 2.0, 3.0, 10.0];
    let curves: Vec<Vec<(f64, f64)>> = problems
        .iter()
        .flat_map(|problem| {
            rhos.iter().map(move |rho| {
                points
                    .iter()
                    .filter(|p| p.problem == *problem && p.rho_scale == *rho && p.cost.is_finite())
                    .map(|p| (p.median_us / 1e3, p.cost))
                    .collect()
            })
        })
        .collect();
    let labels: Vec<String> = rhos.iter().map(|r| format!("rho_scale {r}")).collect();
    let panels: Vec<crate::plot::Panel<'_>> = problems
        .iter()
        .enumerate()
        .map(|(i, problem)| crate::plot::Panel {
            title: format!(
                "{problem}: cost against solve time, admm_iter 1…20 (lower left is better)"
            ),
            x_label: "median solve time",
            y_label: "cost",
            log_x: true,
            log_y: true,
            x_format: Some(crate::plot::duration_ms),
            series: labels
                .iter()
                .zip(&curves[i * rhos.len()..(i + 1) * rhos.len()])
                .map(|(label, points)| crate::plot::Series { label, points })
                .collect(),
        })
        .collect();
    crate::plot::grid(path, "C3+ sweep", 2, &panels)
}
