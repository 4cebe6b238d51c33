//! `cargo xtask demo | test | bench`: the two commands of the README (and the benchmarks).
//!
//! Each installs what a fresh machine lacks (see [`prereq`]), then builds and runs.

mod prereq;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

/// A failure with the message to print.
pub struct Fail(pub String);

/// The workspace root (tools/xtask/../..).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("workspace root")
        .to_path_buf()
}

/// Runs a command, inheriting stdio; fails on a non-zero exit.
pub fn run(cmd: &mut Command) -> Result<(), Fail> {
    let status = cmd
        .current_dir(workspace_root())
        .status()
        .map_err(|e| Fail(format!("cannot run {cmd:?}: {e}")))?;
    if status.success() {
        Ok(())
    } else {
        Err(Fail(format!("{cmd:?} failed ({status})")))
    }
}

fn cargo() -> Command {
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.env("KNEAD_VENV_PYTHON", prereq::venv_python());
    // The suite is built once, from clean, on CI's shared disk: incremental caches would add
    // gigabytes and save nothing there. A caller who wants them sets CARGO_INCREMENTAL itself.
    if std::env::var_os("CARGO_INCREMENTAL").is_none() {
        cmd.env("CARGO_INCREMENTAL", "0");
    }
    cmd.env(
        "KNEAD_FR3_MJCF",
        prereq::target_dir().join("franka-sim/fr3.xml"),
    );
    cmd
}

fn prerequisites() -> Result<(), Fail> {
    prereq::ensure_libclang()?;
    prereq::ensure_system_packages()?;
    prereq::ensure_venv()?;
    prereq::ensure_fr3_mjcf().map(|_| ())
}

/// `cargo xtask test`: the whole test suite.
fn test() -> Result<(), Fail> {
    let start = Instant::now();
    prerequisites()?;
    // The integration tests start the workspace's binaries as real processes.
    run(cargo().args(["build", "--workspace", "--bins", "--locked"]))?;
    if prereq::has_nextest() {
        run(cargo().args([
            "nextest",
            "run",
            "--workspace",
            "--locked",
            "--no-fail-fast",
        ]))?;
        run(cargo().args(["test", "--workspace", "--doc", "--locked"]))?;
    } else {
        run(cargo().args(["test", "--workspace", "--locked", "--no-fail-fast"]))?;
    }
    eprintln!(
        "xtask: test suite passed in {:.0} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn release_bin(name: &str) -> PathBuf {
    workspace_root().join("target/release").join(name)
}

/// `cargo xtask demo`: build, run the main job on the default scene, print the summary.
fn demo() -> Result<(), Fail> {
    prerequisites()?;
    run(cargo().args(["build", "--release", "--workspace", "--bins", "--locked"]))?;
    println!(
        "knead demo: the process set of shared/launch/sim.toml on the default flatten scene, in\n\
         real time (scene time = wall time) — knead-sim (MPM dough paced to the wall clock, its\n\
         overruns counted; the synthetic depth camera, σ 1 mm, the EE sphere in view),\n\
         knead-estimator (masks the sphere), knead-planner (sampling C3+ on the 18-vertex\n\
         network against its deadline: it chooses where and when the sphere touches),\n\
         knead-bridge and knead-recorder — flattening the 4 cm block toward 2.5 cm over 60 s,\n\
         recorded to MCAP, checked, judged on the simulator's particles in the log\n\
         (`knead task judge`); then per-stage latency. (Deterministic lockstep:\n\
         shared/launch/sim-lockstep.toml.)\n"
    );
    run(Command::new(release_bin("knead"))
        .args([
            "launch",
            "shared/launch/sim.toml",
            "--scene",
            "shared/scenes/flatten.toml",
            "--duration",
            "60s",
            "--json",
        ])
        .current_dir(workspace_root()))?;
    println!();
    run(Command::new(release_bin("knead"))
        .args(["latency", "runs/latest/run.mcap"])
        .current_dir(workspace_root()))?;
    println!("\nrecorded run: runs/latest/run.mcap (summary: runs/latest/summary.json)");
    Ok(())
}

/// `cargo xtask bench`: the benchmarks, as JSON (LCP against Drake, MPM against taichi, each
/// peer installed into a venv under target/ on first use; the bridge against franka-sim from
/// the test venv).
fn bench() -> Result<(), Fail> {
    prerequisites()?;
    let drake = prereq::ensure_drake_venv()?;
    let taichi = prereq::ensure_taichi_venv()?;
    run(cargo().args(["build", "--release", "--workspace", "--bins", "--locked"]))?;
    run(Command::new(release_bin("knead")).args(["bench", "bus", "--json"]))?;
    run(Command::new(release_bin("knead"))
        .args(["bench", "lcp", "--json", "--vs"])
        .arg(drake))?;
    run(Command::new(release_bin("knead"))
        .args(["bench", "mpm", "--json", "--vs"])
        .arg(taichi))?;
    run(Command::new(release_bin("knead")).args(["bench", "estimator", "--json"]))?;
    run(Command::new(release_bin("knead")).args(["bench", "bridge", "--json"]))
}

fn main() -> ExitCode {
    let task = std::env::args().nth(1);
    let result = match task.as_deref() {
        Some("test") => test(),
        Some("demo") => demo(),
        Some("bench") => bench(),
        _ => {
            eprintln!("usage: cargo xtask demo | test | bench");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail(msg)) => {
            eprintln!("xtask: {msg}");
            ExitCode::FAILURE
        }
    }
}
