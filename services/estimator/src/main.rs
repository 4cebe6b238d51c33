//! `knead-estimator --scene FILE`

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use knead_blocks::{Block, DeformableState, PointCloud, RobotState, perception::deformable_flags};
use knead_bus::{BusNode, Flow, WaitLoop, Wake, clock::monotonic_ns};
use knead_estimator::{EePoses, EstimatorStats, ee_mask, estimate_frame, estimator_for};

/// Estimates the scene's network vertices from each camera/points frame.
#[derive(Parser, Debug)]
#[command(name = "knead-estimator", version)]
struct Args {
    /// Scene file (TOML).
    #[arg(long)]
    scene: PathBuf,
    /// No camera frame for this long (ms of wall time; default three camera periods, at
    /// least 100 ms): the last estimate is republished flagged STALE_INPUT, once per period
    /// of silence, until frames come again.
    #[arg(long)]
    stale_after_ms: Option<u64>,
    /// Write the run's counters as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knead-estimator: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    let scene = knead_model::load_scene(&args.scene).map_err(|e| e.to_string())?;
    let mut estimator = estimator_for(&scene)?;
    knead_rt::apply_from_env("knead-estimator", "estimator");
    let node = BusNode::create("knead-estimator").map_err(|e| e.to_string())?;
    let mut notifier = knead_rt::SystemdNotifier::from_env();
    node.cleanup_dead_nodes();
    let clouds = node
        .subscriber::<PointCloud>()
        .create()
        .map_err(|e| e.to_string())?;
    // The EE's reported pose, to mask the sphere out of depth frames.
    let states = node
        .subscriber::<RobotState>()
        .buffer(knead_estimator::EE_POSES)
        .create()
        .map_err(|e| e.to_string())?;
    let ee_radius = scene.world.ee_radius;
    let splat_radius = estimator.settings().splat_radius;
    let mut poses = EePoses::default();
    let mut publisher = node
        .publisher::<DeformableState>()
        .create()
        .map_err(|e| e.to_string())?;
    eprintln!(
        "knead-estimator: ready: {} vertices ({:?})",
        estimator.layout().len(),
        estimator.layout().assignment
    );
    notifier.ready();
    let mut stats = EstimatorStats::default();
    let mut last_scene_time = None;
    let mut failure = None;
    let stale_after = std::time::Duration::from_millis(
        args.stale_after_ms
            .unwrap_or(((3.0 * scene.spec.camera.period * 1e3).round() as u64).max(100)),
    );
    // The last estimate, for republishing flagged while the camera is silent.
    let mut last = knead_blocks::boxed_zeroed::<DeformableState>();
    let mut have_last = false;
    let mut stale_published = 0u64;
    let mut silent = false;
    let mut robot_scene_ns = i64::MIN;
    // The interval keeps systemd's watchdog fed while no camera frames come.
    let mut wait = WaitLoop::new().interval(std::time::Duration::from_millis(500));
    let id = wait.attach_with_deadline(&clouds, stale_after);
    wait.run(|wake| {
        notifier.keep_alive();
        // Stale in scene time, not wall time: the robot's clock went on and the camera's did
        // not. A lockstep sim that pauses both (waiting for a plan) is not a silent camera.
        while let Ok(Some(state)) = states.receive() {
            if state.validate().is_ok() {
                poses.push(state.header.scene_time_ns, state.ee_position);
                robot_scene_ns = robot_scene_ns.max(state.header.scene_time_ns);
            }
        }
        let camera_behind = have_last
            && robot_scene_ns.saturating_sub(last.header.scene_time_ns)
                > stale_after.as_nanos() as i64;
        if wake == Wake::Deadline(id) && camera_behind {
            if !silent {
                eprintln!(
                    "knead-estimator: no camera/points for {} ms of scene time: republishing the last estimate flagged STALE_INPUT",
                    stale_after.as_millis()
                );
                silent = true;
            }
            let result = publisher.publish(|out| {
                *out = *last;
                out.flags |= deformable_flags::STALE_INPUT;
            });
            stale_published += 1;
            if let Err(e) = result {
                failure = Some(e.to_string());
                return Flow::Stop;
            }
            return Flow::Continue;
        }
        if wake != Wake::Data(id) {
            return Flow::Continue;
        }
        if silent {
            eprintln!("knead-estimator: camera/points is back");
            silent = false;
        }
        let cloud = match clouds.latest() {
            Ok(Some(c)) => c,
            Ok(None) => return Flow::Continue,
            Err(e) => {
                failure = Some(e.to_string());
                return Flow::Stop;
            }
        };
        if let Err(r) = cloud.validate() {
            stats.rejected += 1;
            eprintln!(
                "knead-estimator: rejected camera/points seq {}: {r}",
                cloud.header.seq
            );
            return Flow::Continue;
        }
        // A restarted sim: forget the old run's poses before taking the new ones.
        if last_scene_time.is_some_and(|last| cloud.header.scene_time_ns < last) {
            poses.clear();
        }
        let t = cloud.header.scene_time_ns;
        let pose = poses.nearest(t, knead_estimator::POSE_WITHIN_NS);
        let mask = ee_mask(&cloud, pose, ee_radius, splat_radius);
        let start = monotonic_ns();
        let result = publisher.publish(|out| {
            estimate_frame(
                &mut estimator,
                &cloud,
                mask.as_ref(),
                &mut last_scene_time,
                &mut stats,
                out,
            );
            out.header.set_input(0, &cloud.header, cloud.recv_ns);
            *last = *out;
        });
        have_last = true;
        stats.busy_ns += monotonic_ns() - start;
        if let Err(e) = result {
            failure = Some(e.to_string());
            return Flow::Stop;
        }
        Flow::Continue
    })
    .map_err(|e| e.to_string())?;
    eprintln!(
        "knead-estimator: {} frames ({} with too few points, {} with occluded vertices, {} depth frames unmasked), {} rejected, {} resets, {} stale-input republications, {:.1} µs per frame",
        stats.frames,
        stats.too_few_points,
        stats.occluded_frames,
        stats.unmasked_frames,
        stats.rejected,
        stats.resets,
        stale_published,
        stats.busy_ns as f64 * 1e-3 / stats.frames.max(1) as f64
    );
    if let Some(path) = &args.stats_json {
        let json = serde_json::json!({
            "frames": stats.frames,
            "too_few_points": stats.too_few_points,
            "occluded_frames": stats.occluded_frames,
            "unmasked_frames": stats.unmasked_frames,
            "rejected": stats.rejected,
            "resets": stats.resets,
            "stale_input": stale_published,
            "frame_us": stats.busy_ns as f64 * 1e-3 / stats.frames.max(1) as f64,
        });
        std::fs::write(path, serde_json::to_string_pretty(&json).expect("JSON"))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
