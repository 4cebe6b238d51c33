//! `knead calibrate camera --scene FILE --out FILE`: camera-to-robot calibration with the EE
//! sphere as the target, no marker. Through the bridge (it publishes plans, as the planner
//! would) it moves the EE slowly to N ≥ 8 positions above the dough inside the scene's
//! workspace box; at each, once the arm has settled, it takes the camera's points near the
//! sphere back into the camera frame (through the pose each `camera/points` block carries),
//! fits the sphere with its known radius, and pairs the centre with the EE position the robot
//! reports. The camera pose is the least-squares rigid transform of those pairs, with outlying
//! positions rejected ([`knead_perception::solve_camera_pose`]). It prints the residual per
//! position and writes the extrinsics file `knead-camera` reads.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use knead_blocks::{
    Plan, PointCloud, RobotState,
    perception::cloud_mode,
    plan::{plan_phase, plan_status},
};
use knead_bus::{BusNode, Subscriber};
use knead_perception::{
    CalibrationSettings, CameraPose, Extrinsics, FitSummary, fit_sphere, solve_camera_pose,
};
use nalgebra::Vector3;

use crate::CliError;

/// `knead calibrate` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum CalibrateCommand {
    /// The depth camera's pose in the world, from the EE sphere at N known positions.
    Camera(CameraArgs),
}

/// `knead calibrate camera` arguments.
#[derive(clap::Args, Debug)]
pub struct CameraArgs {
    /// The scene (EE radius, table, workspace box, bridge stiffness, camera noise).
    #[arg(long)]
    scene: PathBuf,
    /// The extrinsics file to write.
    #[arg(long)]
    out: PathBuf,
    /// Positions to visit (at least 8), on two levels above the dough.
    #[arg(long, default_value_t = 10)]
    positions: usize,
    /// EE speed between positions (m/s).
    #[arg(long, default_value_t = 0.08)]
    speed: f64,
    /// Wait after arriving before capturing (s of scene time).
    #[arg(long, default_value_t = 0.6)]
    settle: f64,
    /// Camera frames captured per position.
    #[arg(long, default_value_t = 5)]
    frames: usize,
    /// Points farther than this from the EE position (m, in the camera's current world
    /// frame) are not the sphere's: it must exceed the current calibration's error.
    #[arg(long, default_value_t = 0.04)]
    search_radius: f64,
    /// The camera's serial, written into the file ("" = any).
    #[arg(long, default_value = "")]
    serial: String,
    /// Give up after this many wall seconds.
    #[arg(long, default_value_t = 180.0)]
    timeout: f64,
}

/// Knots per plan and their spacing (the planner's cadence).
const KNOTS: usize = 12;
const KNOT_DT_NS: i64 = 50_000_000;
/// Plans are republished this often (well inside the bridge's stale-plan budget).
const REPLAN: Duration = Duration::from_millis(20);

/// One straight, constant-speed segment of the EE path in scene time.
#[derive(Debug, Clone, Copy)]
struct Segment {
    from: Vector3<f64>,
    to: Vector3<f64>,
    start_ns: i64,
    end_ns: i64,
}

impl Segment {
    fn at(&self, t_ns: i64) -> (Vector3<f64>, Vector3<f64>) {
        if t_ns >= self.end_ns || self.end_ns <= self.start_ns {
            return (self.to, Vector3::zeros());
        }
        let t = t_ns.max(self.start_ns);
        let span = (self.end_ns - self.start_ns) as f64;
        let s = (t - self.start_ns) as f64 / span;
        (
            self.from + (self.to - self.from) * s,
            (self.to - self.from) / (span * 1e-9),
        )
    }
}

/// The default positions: two levels (`low`, `high`) of a square of half-width `half` about
/// the dough's centre plus that centre, `n` in all; each inside the workspace box.
fn default_positions(
    n: usize,
    centre: [f64; 2],
    half: f64,
    low: f64,
    high: f64,
) -> Vec<Vector3<f64>> {
    let ring = [
        (-1.0, -1.0),
        (1.0, -1.0),
        (1.0, 1.0),
        (-1.0, 1.0),
        (0.0, 0.0),
        (0.0, -1.0),
        (1.0, 0.0),
        (0.0, 1.0),
        (-1.0, 0.0),
    ];
    let per_level = n.div_ceil(2);
    let mut out = Vec::with_capacity(n);
    for (level, z) in [low, high].into_iter().enumerate() {
        for (k, (sx, sy)) in ring.iter().cycle().take(per_level).enumerate() {
            if out.len() == n {
                break;
            }
            // The upper level is shifted so no two positions share a vertical line, and a
            // repeated pattern point is shrunk.
            let shrink = 1.0 - 0.3 * (k / ring.len()) as f64;
            out.push(Vector3::new(
                centre[0] + sx * half * shrink + 0.012 * level as f64,
                centre[1] + sy * half * shrink - 0.008 * level as f64,
                z,
            ));
        }
    }
    out
}

struct Capture {
    world: Vector3<f64>,
    points: Vec<Vector3<f64>>,
}

pub fn run(command: CalibrateCommand) -> Result<(), CliError> {
    let CalibrateCommand::Camera(args) = command;
    camera(args)
}

fn camera(args: CameraArgs) -> Result<(), CliError> {
    if args.positions < 8 {
        return Err(CliError::input(format!(
            "--positions: expected at least 8, got {}",
            args.positions
        )));
    }
    for (name, v, lo, hi) in [
        ("--speed", args.speed, 0.005, 0.25),
        ("--settle", args.settle, 0.0, 10.0),
        ("--search-radius", args.search_radius, 0.021, 0.2),
        ("--timeout", args.timeout, 1.0, 3600.0),
    ] {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(CliError::input(format!(
                "{name}: expected {lo} … {hi}, got {v}"
            )));
        }
    }
    if args.frames == 0 || args.frames > 100 {
        return Err(CliError::input(format!(
            "--frames: expected 1 … 100, got {}",
            args.frames
        )));
    }
    let scene = knead_model::load_scene(&args.scene).map_err(|e| CliError::input(e.to_string()))?;
    let spec = &scene.spec;
    let radius = spec.end_effector.radius;
    let (lo, hi) = (spec.bridge.workspace_min, spec.bridge.workspace_max);
    // The dough at rest: its network's vertices.
    let vertices = &scene.world.network.vertices;
    let (mut vmin, mut vmax) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in vertices {
        for k in 0..3 {
            vmin[k] = vmin[k].min(v[k]);
            vmax[k] = vmax[k].max(v[k]);
        }
    }
    let top = vmax[2].max(spec.table.height);
    let centre = [0.5 * (vmin[0] + vmax[0]), 0.5 * (vmin[1] + vmax[1])];
    // Clear of the dough by more than the search radius, so its points are not taken for
    // the sphere's.
    let low = top + args.search_radius + 0.015;
    let high = low + 0.06;
    let positions = default_positions(args.positions, centre, 0.07, low, high);
    for (i, p) in positions.iter().enumerate() {
        for k in 0..3 {
            if p[k] - radius < lo[k] || p[k] + radius > hi[k] {
                return Err(CliError::input(format!(
                    "{}: bridge.workspace_min/max: calibration position {i} ({:.3}, {:.3}, {:.3}) with the sphere does not fit the workspace box",
                    args.scene.display(),
                    p.x,
                    p.y,
                    p.z
                )));
            }
        }
    }
    let e = |e: knead_bus::OpenError| CliError::input(e.to_string());
    let node = BusNode::create("knead-calibrate").map_err(|e| CliError::input(e.to_string()))?;
    node.cleanup_dead_nodes();
    let states = node.subscriber::<RobotState>().create().map_err(e)?;
    let clouds = node
        .subscriber::<PointCloud>()
        .buffer(8)
        .create()
        .map_err(e)?;
    let mut plans = node.publisher::<Plan>().create().map_err(e)?;
    // The calibration moves the arm itself: a planner publishing beside it would interleave
    // its plans with these.
    let others = node.subscriber::<Plan>().create().map_err(e)?;
    if others.publisher_count() > 1 {
        return Err(CliError::input(
            "knead calibrate camera: another process publishes plans (the planner?): stop it first, the calibration moves the arm itself",
        ));
    }
    let stiffness = spec.bridge.stiffness;
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(args.timeout);
    let timed_out = |what: &str| {
        CliError::input(format!(
            "knead calibrate camera: gave up after {:.0} s {what}",
            args.timeout
        ))
    };

    // The robot's first state: where the path starts.
    let mut state = loop {
        if let Ok(Some(s)) = states.latest() {
            break *s;
        }
        if Instant::now() > deadline || node.termination_requested() {
            return Err(timed_out(
                "waiting for robot/state (is the bridge or the sim running?)",
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    eprintln!(
        "knead calibrate camera: {} positions at z {:.3} and {:.3} m, {:.2} m/s, {} frames each",
        positions.len(),
        low,
        high,
        args.speed,
        args.frames
    );
    let mut captures: Vec<Capture> = Vec::with_capacity(positions.len());
    let mut reported_pose: Option<CameraPose> = None;
    let mut here = Vector3::from(state.ee_position);
    // Every segment stays in the box only if it starts there: the lift goes straight up.
    if (0..3).any(|k| here[k] < lo[k] || here[k] > hi[k]) {
        return Err(CliError::input(format!(
            "knead calibrate camera: the EE is at ({:.3}, {:.3}, {:.3}) m, outside the workspace box ({:.3}, {:.3}, {:.3}) … ({:.3}, {:.3}, {:.3}) of {}: move it inside first (nothing was moved)",
            here.x,
            here.y,
            here.z,
            lo[0],
            lo[1],
            lo[2],
            hi[0],
            hi[1],
            hi[2],
            args.scene.display()
        )));
    }
    // First up, clear of the dough, if the EE starts lower.
    let mut waypoints: Vec<(Vector3<f64>, bool)> = Vec::new();
    if here.z < low {
        waypoints.push((Vector3::new(here.x, here.y, low), false));
    }
    waypoints.extend(positions.iter().map(|p| (*p, true)));
    for (target, capture) in waypoints {
        let t0 = state.header.scene_time_ns;
        let span = ((target - here).norm() / args.speed * 1e9) as i64;
        let segment = Segment {
            from: here,
            to: target,
            start_ns: t0,
            end_ns: t0 + span,
        };
        let settle_ns = (args.settle * 1e9) as i64;
        let mut frames: Vec<Vector3<f64>> = Vec::new();
        let mut ee_sum = Vector3::zeros();
        let mut got = 0usize;
        let mut last_plan: Option<Instant> = None;
        loop {
            if Instant::now() > deadline || node.termination_requested() {
                return Err(timed_out(&format!(
                    "moving to ({:.3}, {:.3}, {:.3})",
                    target.x, target.y, target.z
                )));
            }
            if let Ok(Some(s)) = states.latest() {
                state = *s;
            }
            let t = state.header.scene_time_ns;
            if last_plan.is_none_or(|p| p.elapsed() >= REPLAN) {
                publish_plan(&mut plans, &state, &segment, stiffness)?;
                last_plan = Some(Instant::now());
            }
            let settled = t >= segment.end_ns + settle_ns;
            if settled && !capture {
                drain(&clouds);
                break;
            }
            if settled {
                let cloud = match clouds.receive() {
                    Ok(Some(c)) => c,
                    Ok(None) => {
                        std::thread::sleep(Duration::from_millis(2));
                        continue;
                    }
                    Err(e) => return Err(CliError::input(e.to_string())),
                };
                if cloud.mode != cloud_mode::DEPTH {
                    return Err(CliError::input(
                        "knead calibrate camera: camera/points carries particles, not depth: calibrate a depth camera (knead-sim --camera depth, or knead-camera)",
                    ));
                }
                if cloud.header.scene_time_ns < segment.end_ns + settle_ns {
                    continue;
                }
                let ee = Vector3::from(state.ee_position);
                let pose = CameraPose::from_xyz_quat(&cloud.camera_pose);
                reported_pose = Some(pose);
                for i in 0..(cloud.count as usize).min(knead_blocks::MAX_POINTS) {
                    let p = Vector3::new(
                        cloud.points[3 * i],
                        cloud.points[3 * i + 1],
                        cloud.points[3 * i + 2],
                    );
                    if (p - ee).norm() <= args.search_radius {
                        frames.push(pose.to_camera(&p));
                    }
                }
                ee_sum += ee;
                got += 1;
                if got == args.frames {
                    captures.push(Capture {
                        world: ee_sum / got as f64,
                        points: std::mem::take(&mut frames),
                    });
                    break;
                }
            } else {
                drain(&clouds);
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        here = target;
    }
    let settings = CalibrationSettings {
        noise_sigma: spec.camera.noise_sigma.max(1e-4),
        ..CalibrationSettings::default()
    };
    let mut centres = Vec::with_capacity(captures.len());
    let mut world = Vec::with_capacity(captures.len());
    for (i, c) in captures.iter().enumerate() {
        let fit = fit_sphere(&c.points, radius, &settings, i).map_err(|e| {
            let hint = if matches!(e, knead_perception::CalibrationError::TooFewPoints { .. }) {
                format!(
                    " (the camera's points within --search-radius {} m of the EE: a knead-camera that removes the EE sphere needs --keep-ee; a camera pose off by more than the radius needs a larger one)",
                    args.search_radius
                )
            } else {
                String::new()
            };
            CliError::input(format!("knead calibrate camera: refused: {e}{hint}"))
        })?;
        eprintln!(
            "position {i}: {} points, sphere fit rms {:.2} mm",
            fit.inliers,
            fit.rms * 1e3
        );
        centres.push(fit.centre);
        world.push(c.world);
    }
    let fit = solve_camera_pose(&centres, &world, &settings)
        .map_err(|e| CliError::input(format!("knead calibrate camera: refused: {e}")))?;
    println!("position   EE x, y, z (m)              residual   used");
    for (i, (w, r)) in world.iter().zip(&fit.residuals).enumerate() {
        println!(
            "{i:>8}   ({:>7.4}, {:>7.4}, {:>7.4})   {:>6.3} mm   {}",
            w.x,
            w.y,
            w.z,
            r * 1e3,
            if fit.kept[i] { "yes" } else { "REJECTED" }
        );
    }
    let kept = fit.kept.iter().filter(|k| **k).count();
    println!(
        "camera pose: {kept} of {} positions, rms {:.3} mm, max {:.3} mm",
        fit.kept.len(),
        fit.rms() * 1e3,
        fit.max() * 1e3
    );
    if let Some(before) = reported_pose {
        println!(
            "change from the pose the camera reported: {:.2} mm, {:.3}°",
            before.translation_error_m(&fit.pose) * 1e3,
            before.rotation_error_deg(&fit.pose)
        );
    }
    let t = fit.pose.translation;
    let q = fit.pose.to_xyz_quat();
    println!(
        "camera → world: translation ({:.5}, {:.5}, {:.5}) m, quaternion (x y z w) ({:.6}, {:.6}, {:.6}, {:.6})",
        t.x, t.y, t.z, q[3], q[4], q[5], q[6]
    );
    let extrinsics = Extrinsics {
        serial: args.serial.clone(),
        pose: fit.pose,
        fit: Some(FitSummary {
            positions: kept,
            rms_mm: fit.rms() * 1e3,
            max_mm: fit.max() * 1e3,
        }),
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::input(format!("{}: {e}", dir.display())))?;
    }
    std::fs::write(&args.out, extrinsics.to_toml())
        .map_err(|e| CliError::input(format!("{}: {e}", args.out.display())))?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn publish_plan(
    plans: &mut knead_bus::Publisher<Plan>,
    state: &RobotState,
    segment: &Segment,
    stiffness: f64,
) -> Result<(), CliError> {
    let t = state.header.scene_time_ns;
    plans
        .publish(|p| {
            p.header.scene_time_ns = t;
            p.header.origin_stamp_ns = state.header.stamp_ns;
            p.header.set_input(1, &state.header, 0);
            p.first_knot_time_ns = t;
            p.knot_dt_ns = KNOT_DT_NS;
            p.knot_count = KNOTS as u64;
            for j in 0..KNOTS {
                let (pos, vel) = segment.at(t + j as i64 * KNOT_DT_NS);
                p.ee_position[3 * j..3 * j + 3].copy_from_slice(pos.as_slice());
                p.ee_velocity[3 * j..3 * j + 3].copy_from_slice(vel.as_slice());
            }
            p.stiffness = [stiffness, stiffness, stiffness, 0.0, 0.0, 0.0];
            p.status = plan_status::SOLVED;
            p.phase = plan_phase::ACT;
        })
        .map(|_| ())
        .map_err(|e| CliError::input(e.to_string()))
}

fn drain(clouds: &Subscriber<PointCloud>) {
    while let Ok(Some(_)) = clouds.receive() {}
}
