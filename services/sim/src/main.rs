//! `knead-sim --scene FILE [--seconds T] [--lockstep] [--realtime [--pace X]]
//! [--preset default|fine|realtime] [--camera particles|depth|external]
//! [--camera-pose-error DX,DY,DZ,RX,RY,RZ]`

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use knead_bus::BusNode;
use knead_sim::{LoopOptions, Ports, Preset, SimWorld, run_loop};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PresetArg {
    /// `mpm.dx`.
    Default,
    /// `mpm.fine_dx` (validation).
    Fine,
    /// `mpm.realtime_dx`, or `mpm.dx` when the scene has none.
    Realtime,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CameraArg {
    /// Every particle (perfect perception).
    Particles,
    /// The scene's synthetic depth camera (noise, dropout, the EE sphere drawn).
    Depth,
    /// None: an external camera service (knead-camera) publishes `camera/points`; the sim
    /// publishes only `sim/particles`, the truth, each camera period.
    External,
}

/// Simulates the scene's dough and end effector; publishes robot/state at 1 kHz of scene time,
/// camera/points and sim/truth each camera period; applies robot/command.
#[derive(Parser, Debug)]
#[command(name = "knead-sim", version)]
struct Args {
    /// Scene file (TOML).
    #[arg(long)]
    scene: PathBuf,
    /// Stop after this much scene time (s); default: until SIGINT/SIGTERM.
    #[arg(long)]
    seconds: Option<f64>,
    /// Wait for each tick's command and each frame's estimate and plan.
    #[arg(long)]
    lockstep: bool,
    /// Wall-clock budget of one lockstep wait (ms).
    #[arg(long, default_value_t = 1000)]
    lockstep_timeout_ms: u64,
    /// Pace scene time to the wall clock (default: as fast as it can). Periods the MPM
    /// cannot finish in time are counted as overruns, never skipped.
    #[arg(long, conflicts_with = "lockstep")]
    realtime: bool,
    /// With --realtime: scene seconds per wall second (1: real time).
    #[arg(long, default_value_t = 1.0, requires = "realtime")]
    pace: f64,
    /// Override the scene's camera.mode.
    #[arg(long, value_enum)]
    camera: Option<CameraArg>,
    /// Miscalibrate the depth camera (calibration tests): it renders from this far (mm) and
    /// this rotated (degrees about the world axes) from the scene's pose, which it still
    /// reports.
    #[arg(
        long,
        value_name = "DX,DY,DZ,RX,RY,RZ",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    camera_pose_error: Option<Vec<f64>>,
    /// Resolution preset of the scene's [mpm] section.
    #[arg(long, value_enum, default_value_t = PresetArg::Default)]
    preset: PresetArg,
    /// MPM worker threads (default: mpm.threads of the scene).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the run's statistics as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knead-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    if let Some(s) = args.seconds
        && !(s.is_finite() && s > 0.0)
    {
        return Err(format!("--seconds: expected a positive duration, got {s}"));
    }
    if !(args.pace.is_finite() && args.pace > 0.0 && args.pace <= 1000.0) {
        return Err(format!(
            "--pace: expected scene seconds per wall second in (0, 1000], got {}",
            args.pace
        ));
    }
    let mut scene = knead_model::load_scene(&args.scene).map_err(|e| e.to_string())?;
    let external_camera = matches!(args.camera, Some(CameraArg::External));
    if external_camera && args.lockstep {
        return Err(
            "--camera external: lockstep waits for the sim's own frames; run it paced (--realtime) or free"
                .into(),
        );
    }
    match args.camera {
        Some(CameraArg::Particles) | Some(CameraArg::External) => {
            scene.spec.camera.mode = "particles".into()
        }
        Some(CameraArg::Depth) => scene.spec.camera.mode = "depth".into(),
        None => {}
    }
    let pose_error = match &args.camera_pose_error {
        Some(e) if !scene.spec.camera.is_depth() => {
            return Err(format!(
                "--camera-pose-error {e:?}: needs the depth camera (--camera depth)"
            ));
        }
        Some(e) if e.len() != 6 || !e.iter().all(|v| v.is_finite()) => {
            return Err(format!(
                "--camera-pose-error: expected six finite numbers, got {e:?}"
            ));
        }
        Some(e) => Some(([e[0] * 1e-3, e[1] * 1e-3, e[2] * 1e-3], [e[3], e[4], e[5]])),
        None => None,
    };
    let preset = match args.preset {
        PresetArg::Default => Preset::Default,
        PresetArg::Fine => Preset::Fine,
        PresetArg::Realtime => Preset::Realtime,
    };
    // Before the MPM thread team starts, so its threads inherit the CPU affinity.
    knead_rt::apply_from_env("knead-sim", "sim-loop");
    let mut world = SimWorld::new(&scene, preset, args.threads).map_err(|e| e.to_string())?;
    if let Some((offset, rotation)) = pose_error {
        let actual = world.miscalibrate_camera(offset, rotation);
        eprintln!(
            "knead-sim: camera miscalibrated: it renders from {actual:?} (x y z qx qy qz qw) and reports the scene's pose"
        );
    }
    let m = &scene.spec.mpm;
    world.settle(m.settle_seconds, m.settle_damping);
    let node = BusNode::create("knead-sim").map_err(|e| e.to_string())?;
    node.cleanup_dead_nodes();
    let mut ports = Ports::open(&node, !external_camera)?;
    eprintln!(
        "knead-sim: ready: {} particles, Δx {:.2} mm, {} substep(s)/ms, {} thread(s), camera {}, {}",
        world.solver().particles().len(),
        world.solver().settings().dx * 1e3,
        world.solver().substeps_for(knead_sim::PERIOD_S),
        world.solver().settings().threads,
        if external_camera {
            "external"
        } else {
            &scene.spec.camera.mode
        },
        match (args.realtime, args.lockstep) {
            (true, _) => format!("paced ×{}", args.pace),
            (false, true) => "lockstep".to_string(),
            (false, false) => "free-running".to_string(),
        }
    );
    let options = LoopOptions {
        seconds: args.seconds,
        lockstep: args.lockstep,
        lockstep_timeout: Duration::from_millis(args.lockstep_timeout_ms),
        pace: args.realtime.then_some(args.pace),
        planner_period_ns: (scene.spec.planner.period * 1e9).round() as i64,
        half_frame_ns: (scene.spec.camera.period * 0.5e9).round() as i64,
    };
    knead_rt::SystemdNotifier::from_env().ready();
    let stats = run_loop(&node, &mut ports, &mut world, &options)?;
    eprintln!(
        "knead-sim: {:.3} s of scene time in {:.3} s (real-time factor {:.2}), {} frames, {} commands ({} rejected), {} reflexes{}",
        stats.ticks as f64 * knead_sim::PERIOD_S,
        stats.wall_s,
        stats.realtime_factor,
        stats.frames,
        stats.commands,
        stats.rejected_commands,
        stats.reflexes,
        if args.realtime {
            format!(
                "; {} overruns of {} periods ({} frames), max lag {:.1} ms, {} slow periods",
                stats.overruns,
                stats.ticks,
                stats.overrun_frames,
                stats.max_lag_s * 1e3,
                stats.slow_periods
            )
        } else {
            String::new()
        }
    );
    if let Some(path) = &args.stats_json {
        let text = serde_json::to_string_pretty(&stats.to_json()).expect("JSON");
        std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}
