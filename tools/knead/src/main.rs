//! `knead`: the user's command line.

mod bench;
mod c3_cmd;
mod calibrate_cmd;
mod closed_loop;
mod fig2_cmd;
mod identify_cmd;
mod judge_cmd;
mod judge_plot;
mod judge_task;
mod latency_cmd;
mod launch;
mod lcp_cmd;
mod log_cmd;
mod plot;
mod replay_cmd;
mod scene_text;
mod script_plans;
mod sim_cmd;
mod stats;
mod view_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// A user-facing error: printed as one line, exit status 2.
#[derive(Debug)]
pub struct CliError(String);

impl CliError {
    /// An error in what the user gave (file, argument).
    pub fn input(msg: impl Into<String>) -> Self {
        CliError(msg.into())
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "knead",
    version,
    about = "knead: contact-implicit MPC for dough, its logs and benchmarks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inspect, check and recover MCAP logs.
    Log {
        #[command(subcommand)]
        command: LogCommand,
    },
    /// Measure: `knead bench bus`.
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
    /// Linear complementarity problems.
    Lcp {
        #[command(subcommand)]
        command: LcpCommand,
    },
    /// Consensus complementarity control (C3+) on LCS problem files.
    C3 {
        #[command(subcommand)]
        command: C3Command,
    },
    /// Paper Fig. 2: force–displacement loops of the joint topologies (CSV, PNG).
    Fig2(fig2_cmd::Fig2Args),
    /// Calibration: `knead calibrate camera` finds the depth camera's pose from the EE sphere.
    Calibrate {
        #[command(subcommand)]
        command: calibrate_cmd::CalibrateCommand,
    },
    /// Start, supervise and stop a process set from a launch file.
    Launch(launch::LaunchArgs),
    /// A scripted stand-in for the planner: plans from the scene's [script], one per estimate.
    ScriptPlans(script_plans::ScriptPlansArgs),
    /// Republish a recording onto the bus (spacing, speed, window, topics, lockstep).
    Replay(replay_cmd::ReplayArgs),
    /// Per-stage latency of a recorded run: transport, compute, end-to-end, 1 kHz periods.
    Latency(latency_cmd::LatencyArgs),
    /// The simulator alone: `knead sim run SCENE --seconds T --out FILE.mcap`.
    Sim {
        #[command(subcommand)]
        command: sim_cmd::SimCommand,
    },
    /// The scene's network model: `knead model identify` fits its parameters to MPM.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Tasks: `knead task judge RUN.mcap` judges a recorded run on the simulator's truth.
    Task {
        #[command(subcommand)]
        command: judge_cmd::TaskCommand,
    },
    /// The live view: every service over the Foxglove WebSocket protocol (127.0.0.1:8765).
    View(view_cmd::ViewArgs),
    /// Block schemas and generated bindings.
    Blocks {
        #[command(subcommand)]
        command: BlocksCommand,
    },
}

#[derive(Subcommand, Debug)]
enum ModelCommand {
    /// Fit network.stiffness_scale and network.yield_scale to an MPM compression curve.
    Identify(identify_cmd::IdentifyArgs),
}

#[derive(Subcommand, Debug)]
enum LogCommand {
    /// Per topic: count, rate, sequence gaps, time range. Exit 1 on gaps or damage.
    Check {
        /// The MCAP file.
        file: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Rewrite a file whose writer was killed, keeping every completed chunk.
    Recover {
        /// The damaged file.
        input: PathBuf,
        /// The file to write.
        output: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Plot a run: the truth's top-extreme and top-surface heights, its extreme points'
    /// heights and the EE's path over scene time.
    Plot {
        /// The MCAP file.
        file: PathBuf,
        /// The PNG to write.
        #[arg(long)]
        png: PathBuf,
    },
    /// Metadata, topics and time range.
    Info {
        /// The MCAP file.
        file: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
enum LcpCommand {
    /// Solve the LCP in a Siconos .dat file.
    Solve {
        /// The .dat file.
        file: PathBuf,
        /// Pivot cap per Lemke run (default max(1000, 20 n)).
        #[arg(long)]
        max_pivots: Option<usize>,
        /// Print one JSON object: status, z, w, residual, pivots, time_us.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
enum C3Command {
    /// Run K closed-loop steps on an LCS problem file.
    Solve {
        /// The problem (JSON).
        file: PathBuf,
        /// Closed-loop steps.
        #[arg(long, default_value_t = 1000)]
        steps: usize,
        /// Print one JSON object: status, x, u, solve_us, complementarity_violation, cost.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
enum BlocksCommand {
    /// Print the Python ctypes module (tools/python/knead_blocks.py).
    Python,
    /// Print every block's ros2msg schema and layout hash.
    Schemas,
}

fn main() -> ExitCode {
    // Output piped into `head` ends with SIGPIPE like any Unix tool, not a panic.
    // SAFETY: restoring the default disposition of a signal before any thread exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Log { command } => match command {
            LogCommand::Check { file, json } => log_cmd::check(&file, json).map(|ok| {
                if ok {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            }),
            LogCommand::Recover {
                input,
                output,
                json,
            } => log_cmd::recover(&input, &output, json).map(|_| ExitCode::SUCCESS),
            LogCommand::Plot { file, png } => log_cmd::plot(&file, &png).map(|_| ExitCode::SUCCESS),
            LogCommand::Info { file, json } => {
                log_cmd::info(&file, json).map(|_| ExitCode::SUCCESS)
            }
        },
        Command::Bench { command } => bench::run(command),
        Command::C3 {
            command: C3Command::Solve { file, steps, json },
        } => c3_cmd::solve(&file, steps, json),
        Command::Calibrate { command } => calibrate_cmd::run(command).map(|_| ExitCode::SUCCESS),
        Command::Launch(args) => launch::run(args).map(|ok| {
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }),
        Command::View(args) => view_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::ScriptPlans(args) => script_plans::run(args).map(|_| ExitCode::SUCCESS),
        Command::Replay(args) => replay_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::Latency(args) => latency_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::Sim { command } => sim_cmd::run(command).map(|_| ExitCode::SUCCESS),
        Command::Model {
            command: ModelCommand::Identify(args),
        } => identify_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::Fig2(args) => fig2_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::Task { command } => judge_cmd::run(command),
        Command::Lcp {
            command:
                LcpCommand::Solve {
                    file,
                    max_pivots,
                    json,
                },
        } => lcp_cmd::solve(&file, max_pivots, json),
        Command::Blocks { command } => {
            match command {
                BlocksCommand::Python => print!("{}", knead_blocks::python::ctypes_module()),
                BlocksCommand::Schemas => {
                    for kind in knead_blocks::BlockKind::ALL {
                        let info = kind.info();
                        println!(
                            "# {} on {} ({} bytes, layout hash {:016x})\n{}",
                            info.schema_name(),
                            kind.topic(),
                            info.size,
                            info.layout_hash(),
                            info.ros2msg()
                        );
                    }
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("knead: {e}");
            ExitCode::from(2)
        }
    }
}
