//! `knead sim run SCENE --seconds T --out FILE.mcap`: the simulator alone, its end effector
//! following the scene's `[script]` under Cartesian impedance, every sample recorded — to check
//! the material model without the planner.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use knead_blocks::{
    Block, PointCloud, RobotCommand, RobotState, SimTruth, as_bytes, boxed_zeroed, kind::BlockKind,
    robot::command_kind,
};
use knead_bus::clock::{monotonic_ns, monotonic_to_unix_offset_ns};
use knead_log::{LogWriter, LogWriterOptions, RunMetadata};
use knead_mpm::ImpedanceTarget;
use knead_sim::{PERIOD_S, Preset, SimWorld};

use crate::CliError;

/// `knead sim …`.
#[derive(clap::Subcommand, Debug)]
pub enum SimCommand {
    /// Run the simulator alone on the scene's scripted EE path, recording to MCAP.
    Run {
        /// Scene file (TOML) with a [script] section.
        scene: PathBuf,
        /// Scene time to simulate (s); default: the script's duration + 0.5 s.
        #[arg(long)]
        seconds: Option<f64>,
        /// Output MCAP file.
        #[arg(long)]
        out: PathBuf,
        /// Resolution preset of the scene's [mpm] section: default, fine or realtime.
        #[arg(long, default_value = "default")]
        preset: String,
        /// MPM worker threads (default: mpm.threads).
        #[arg(long)]
        threads: Option<usize>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(command: SimCommand) -> Result<(), CliError> {
    match command {
        SimCommand::Run {
            scene,
            seconds,
            out,
            preset,
            threads,
            json,
        } => sim_run(&scene, seconds, &out, &preset, threads, json),
    }
}

fn sim_run(
    path: &Path,
    seconds: Option<f64>,
    out: &Path,
    preset: &str,
    threads: Option<usize>,
    json: bool,
) -> Result<(), CliError> {
    let scene = knead_model::load_scene(path).map_err(|e| CliError::input(e.to_string()))?;
    let script = scene.spec.script.clone().ok_or_else(|| {
        CliError::input(format!(
            "{}: script: a [script] section with waypoints is required by `knead sim run`",
            path.display()
        ))
    })?;
    let preset = match preset {
        "default" => Preset::Default,
        "fine" => Preset::Fine,
        "realtime" => Preset::Realtime,
        other => {
            return Err(CliError::input(format!(
                "--preset: expected `default`, `fine` or `realtime`, got `{other}`"
            )));
        }
    };
    let seconds = seconds.unwrap_or(script.duration() + 0.5);
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        return Err(CliError::input(format!(
            "--seconds: expected 0 … 3600 s, got {seconds}"
        )));
    }
    let mut world =
        SimWorld::new(&scene, preset, threads).map_err(|e| CliError::input(e.to_string()))?;
    let settle_start = Instant::now();
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let settle_s = settle_start.elapsed().as_secs_f64();

    let mut entries = BTreeMap::new();
    if let Ok(text) = std::fs::read_to_string(path) {
        entries.insert("scene".to_string(), text);
        entries.insert("scene_file".to_string(), path.display().to_string());
    }
    entries.insert("producer".into(), "knead sim run".into());
    let metadata = RunMetadata {
        monotonic_to_unix_ns: monotonic_to_unix_offset_ns(),
        entries,
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::input(format!("cannot create {}: {e}", dir.display())))?;
    }
    let mut writer = LogWriter::create(out, &metadata, &LogWriterOptions::default())
        .map_err(|e| CliError::input(e.to_string()))?;
    let write_err = |e: knead_log::WriteError| CliError::input(e.to_string());

    let mass = scene.spec.end_effector.mass;
    let k = script.stiffness;
    let d = 2.0 * (k * mass).sqrt();
    let mut state = boxed_zeroed::<RobotState>();
    let mut command = boxed_zeroed::<RobotCommand>();
    let mut cloud = boxed_zeroed::<PointCloud>();
    let mut particles = boxed_zeroed::<PointCloud>();
    let mut truth = boxed_zeroed::<SimTruth>();
    let mut seqs = [0u64; 5];
    let ticks = (seconds / PERIOD_S).round() as u64;
    let start_height = {
        world.fill_truth(&mut truth);
        truth.top_surface_height
    };
    let axis = script.target(0.0).0;
    let under_start = surface_under(&world, axis);
    let mut lowest_ee = f64::INFINITY;
    let mut peak_force: f64 = 0.0;
    let mut min_height = start_height;
    let mut substeps = 0u64;
    let start = Instant::now();
    let steps0 = world.solver().total_particle_steps();
    for tick in 0..ticks {
        let t = tick as f64 * PERIOD_S;
        let (position, velocity) = script.target(t);
        let target = ImpedanceTarget {
            position,
            velocity,
            stiffness: [k; 3],
            damping: [d; 3],
            feedforward: [0.0; 3],
        };
        world.set_target(target);
        let now = monotonic_ns();
        command.header.scene_time_ns = world.scene_time_ns();
        command.header.origin_stamp_ns = now;
        command.target_position = position;
        command.target_orientation = [1.0, 0.0, 0.0, 0.0];
        command.target_linear_velocity = velocity;
        command.stiffness = [k, k, k, 0.0, 0.0, 0.0];
        command.damping = [d, d, d, 0.0, 0.0, 0.0];
        command.kind = command_kind::CARTESIAN_IMPEDANCE;
        record(
            &mut writer,
            BlockKind::RobotCommand,
            &mut *command,
            &mut seqs[0],
            now,
        )
        .map_err(write_err)?;
        let report = world.step();
        substeps += report.substeps as u64;
        peak_force = peak_force.max(report.contact_force[2].abs());
        lowest_ee = lowest_ee.min(
            world
                .solver()
                .sphere()
                .map_or(f64::INFINITY, |s| s.position[2]),
        );
        let now = monotonic_ns();
        world.fill_state(&mut state, now);
        record(
            &mut writer,
            BlockKind::RobotState,
            &mut *state,
            &mut seqs[1],
            now,
        )
        .map_err(write_err)?;
        if world.camera_due() {
            world.fill_cloud(&mut cloud, now);
            record(
                &mut writer,
                BlockKind::PointCloud,
                &mut *cloud,
                &mut seqs[2],
                now,
            )
            .map_err(write_err)?;
            world.fill_particles(&mut particles, now);
            record(
                &mut writer,
                BlockKind::SimParticles,
                &mut *particles,
                &mut seqs[4],
                now,
            )
            .map_err(write_err)?;
            world.set_realtime_factor(t / start.elapsed().as_secs_f64().max(1e-9));
            world.fill_truth(&mut truth);
            truth.header.origin_stamp_ns = now;
            record(
                &mut writer,
                BlockKind::SimTruth,
                &mut *truth,
                &mut seqs[3],
                now,
            )
            .map_err(write_err)?;
            min_height = min_height.min(truth.top_surface_height);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let steps = world.solver().total_particle_steps() - steps0;
    world.fill_truth(&mut truth);
    let end_height = truth.top_surface_height;
    let under_end = surface_under(&world, axis);
    let radius = scene.spec.end_effector.radius;
    writer.finish().map_err(write_err)?;
    let summary = serde_json::json!({
        "scene": path.display().to_string(),
        "out": out.display().to_string(),
        "particles": world.solver().particles().len(),
        "dx_mm": world.solver().settings().dx * 1e3,
        "threads": world.solver().settings().threads,
        "scene_seconds": seconds,
        "wall_seconds": wall,
        "settle_wall_seconds": settle_s,
        "realtime_factor": seconds / wall.max(1e-9),
        "particle_steps_per_s": steps as f64 / wall.max(1e-9),
        "substeps_per_tick": substeps as f64 / ticks.max(1) as f64,
        "top_surface_start_mm": start_height * 1e3,
        "top_surface_min_mm": min_height * 1e3,
        "top_surface_end_mm": end_height * 1e3,
        "permanent_set_mm": (start_height - end_height) * 1e3,
        "peak_contact_force_n": peak_force,
        "surface_under_ee_start_mm": under_start * 1e3,
        "surface_under_ee_end_mm": under_end * 1e3,
        "dent_mm": (under_start - under_end) * 1e3,
        "deepest_sphere_bottom_mm": (lowest_ee - radius) * 1e3,
        "lost_particles": world.solver().lost_particles(),
        "frames": seqs[2],
    });
    if json {
        println!("{summary}");
    } else {
        println!(
            "knead sim run: {:.2} s of scene time in {:.2} s (real-time factor {:.2}), {} particles at Δx {:.2} mm, {:.2} substeps/ms",
            seconds,
            wall,
            seconds / wall.max(1e-9),
            world.solver().particles().len(),
            world.solver().settings().dx * 1e3,
            substeps as f64 / ticks.max(1) as f64
        );
        println!(
            "  top surface (highest 10%): {:.2} mm at start, {:.2} mm lowest, {:.2} mm at end: permanent set {:.2} mm; peak contact force {:.2} N",
            start_height * 1e3,
            min_height * 1e3,
            end_height * 1e3,
            (start_height - end_height) * 1e3,
            peak_force
        );
        println!(
            "  under the EE: surface {:.2} mm before, {:.2} mm after (dent {:.2} mm); sphere bottom reached {:.2} mm",
            under_start * 1e3,
            under_end * 1e3,
            (under_start - under_end) * 1e3,
            (lowest_ee - radius) * 1e3
        );
        println!("  recorded {} frames to {}", seqs[2], out.display());
    }
    Ok(())
}

/// Height of the highest active particle within 4 mm of the vertical line through `axis` (m).
fn surface_under(world: &SimWorld, axis: [f64; 3]) -> f64 {
    let p = world.solver().particles();
    p.x.iter()
        .zip(&p.active)
        .filter(|(x, a)| {
            **a && (x[0] - axis[0]).powi(2) + (x[1] - axis[1]).powi(2) <= 0.004f64.powi(2)
        })
        .map(|(x, _)| x[2])
        .fold(f64::NAN, f64::max)
}

/// Numbers `block` (next `seq`), stamps it `now` and writes it.
fn record<B: Block>(
    writer: &mut LogWriter,
    kind: BlockKind,
    block: &mut B,
    seq: &mut u64,
    now: u64,
) -> Result<(), knead_log::WriteError> {
    *seq += 1;
    block.header_mut().seq = *seq;
    block.header_mut().stamp_ns = now;
    writer.write_block(kind, as_bytes(&*block), now)
}
