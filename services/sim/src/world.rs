//! The simulated world of one scene: MPM dough, the EE sphere driven like a Franka under
//! Cartesian impedance, the camera, the ground truth, and the robot's communication reflex.
//! No I/O: the bus loop ([`crate::service`]) and `knead sim run` both drive it.

use knead_blocks::{
    PointCloud, RobotCommand, RobotState, SimTruth,
    capacity::{MAX_POINTS, MAX_VERTICES},
    perception::cloud_mode,
    robot::{backend, robot_error, robot_mode},
};
use knead_model::Scene;
use knead_mpm::{
    ImpedanceTarget, MpmMaterial, MpmSettings, MpmSolver, Particles, Sphere, SphereDrive,
    TickReport,
};
use knead_perception::{CameraSettings, DepthCamera, VertexLayout, extreme_points};
use nalgebra::Vector3;

/// The robot period: one MPM advance and one `robot/state` per millisecond of scene time.
pub const PERIOD_S: f64 = 1e-3;
const PERIOD_NS: i64 = 1_000_000;

/// Which resolution of the scene's `[mpm]` section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// `mpm.dx`.
    #[default]
    Default,
    /// `mpm.fine_dx`, for validation.
    Fine,
    /// `mpm.realtime_dx` (or `mpm.dx` without one), for the real-time launch.
    Realtime,
}

/// A scene the simulator cannot build.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The MPM settings or material derived from the scene are invalid.
    #[error("{path}: mpm: {source}")]
    Mpm {
        /// The scene file.
        path: String,
        /// What the solver refused.
        source: knead_mpm::SettingsError,
    },
    /// The camera section is invalid.
    #[error("{path}: camera.{message}")]
    Camera {
        /// The scene file.
        path: String,
        /// What the camera refused.
        message: String,
    },
    /// The network has no extreme-point layout.
    #[error("{path}: network: {message}")]
    Layout {
        /// The scene file.
        path: String,
        /// Why.
        message: String,
    },
    /// The block has more particles than a point cloud carries (`sim/particles` sends them
    /// all, in every camera mode).
    #[error(
        "{path}: mpm: {particles} particles exceed a point cloud's {MAX_POINTS} (sim/particles carries every particle); use a coarser mpm.dx"
    )]
    TooManyParticles {
        /// The scene file.
        path: String,
        /// Particles sampled.
        particles: usize,
    },
}

/// The simulated robot's command watchdog.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdog {
    /// Ticks without a command before the reflex.
    pub timeout_ticks: u64,
    /// Tick of the newest command.
    pub last_command_tick: Option<u64>,
    /// In reflex (target frozen) until commands return.
    pub tripped: bool,
    /// Reflexes so far.
    pub trips: u64,
}

/// The paced loop's timing, as `sim/truth` reports it (all zero when unpaced).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pacing {
    /// Scene seconds per wall second (1: real time); 0: unpaced.
    pub pace: f64,
    /// Robot periods published after the wall time they stand for.
    pub overruns: u64,
    /// Robot periods whose own work took longer than their slot.
    pub slow_periods: u64,
    /// The largest lateness (ns).
    pub max_lag_ns: i64,
}

/// The world.
pub struct SimWorld {
    solver: MpmSolver,
    camera: Option<DepthCamera>,
    layout: VertexLayout,
    camera_every: u64,
    tick: u64,
    hold_stiffness: f64,
    watchdog: Watchdog,
    target: ImpedanceTarget,
    last_tick: TickReport,
    commands: u64,
    extremes: Vec<Vector3<f64>>,
    flat: Vec<f64>,
    cells: Vec<u16>,
    heights: Vec<f64>,
    realtime_factor: f64,
    pacing: Pacing,
}

fn damping_for(k: f64, mass: f64) -> f64 {
    2.0 * (k * mass).sqrt()
}

impl SimWorld {
    /// Builds the world of `scene` (not yet settled).
    pub fn new(scene: &Scene, preset: Preset, threads: Option<usize>) -> Result<Self, SimError> {
        let path = scene.path.display().to_string();
        let spec = &scene.spec;
        let m = &spec.mpm;
        let dx = match preset {
            Preset::Default => m.dx,
            Preset::Fine => m.fine_dx,
            Preset::Realtime => m.realtime_dx.unwrap_or(m.dx),
        };
        let (lo, size) = block_box(scene);
        let margin = m.domain_margin;
        let table = spec.table.height;
        let settings = MpmSettings {
            dx,
            particles_per_cell_axis: m.particles_per_cell_axis,
            cfl: m.cfl,
            max_substeps: 1000,
            gravity: spec.dynamics.gravity,
            table_height: Some(table),
            table_friction: spec.table.friction,
            domain_min: [lo[0] - margin, lo[1] - margin, table - 4.0 * dx],
            domain_max: [
                lo[0] + size[0] + margin,
                lo[1] + size[1] + margin,
                lo[2] + size[2] + margin,
            ],
            threads: threads.unwrap_or(m.threads),
        };
        let material = MpmMaterial {
            youngs_modulus: spec.material.youngs_modulus,
            poisson_ratio: spec.material.poisson_ratio,
            yield_stress: if spec.material.yield_stress > 0.0 {
                spec.material.yield_stress
            } else {
                f64::INFINITY
            },
            hardening_modulus: m.hardening_modulus,
            density: spec.material.density,
        };
        let spacing = dx / m.particles_per_cell_axis as f64;
        let particles = Particles::block(lo, size, spacing, material.density);
        if particles.len() > MAX_POINTS {
            return Err(SimError::TooManyParticles {
                path,
                particles: particles.len(),
            });
        }
        let ee = &spec.end_effector;
        let hold = m_hold(scene);
        let target = ImpedanceTarget {
            position: ee.position,
            velocity: [0.0; 3],
            stiffness: [hold; 3],
            damping: [damping_for(hold, ee.mass); 3],
            feedforward: [0.0; 3],
        };
        let sphere = Sphere {
            radius: ee.radius,
            mass: ee.mass,
            position: ee.position,
            velocity: [0.0; 3],
            friction: spec.contact.end_effector_friction,
            drive: SphereDrive::Impedance(target),
            gravity_compensated: true,
        };
        let solver =
            MpmSolver::new(settings, material, particles, Some(sphere)).map_err(|source| {
                SimError::Mpm {
                    path: path.clone(),
                    source,
                }
            })?;
        let camera = if spec.camera.is_depth() {
            let c = &spec.camera;
            Some(
                DepthCamera::new(CameraSettings {
                    position: c.position,
                    look_at: c.look_at,
                    width: c.width,
                    height: c.height,
                    fov_y_deg: c.fov_y_deg,
                    noise_sigma: c.noise_sigma,
                    dropout: c.dropout,
                    outlier_fraction: c.outlier_fraction,
                    splat_radius: 0.5 * spacing,
                    seed: c.seed,
                })
                .map_err(|e| SimError::Camera {
                    path: path.clone(),
                    message: e.to_string(),
                })?,
            )
        } else {
            None
        };
        // The truth's extremes by the estimator's rule (ties within half a particle spacing).
        let layout = VertexLayout::new(&scene.world.network.vertices, MAX_VERTICES)
            .map_err(|e| SimError::Layout {
                path: path.clone(),
                message: e.to_string(),
            })?
            .with_tie(0.5 * spacing);
        let n = solver.particles().len();
        Ok(Self {
            camera_every: (spec.camera.period / PERIOD_S).round() as u64,
            hold_stiffness: hold,
            watchdog: Watchdog {
                timeout_ticks: (spec.robot.communication_timeout / PERIOD_S).round() as u64,
                last_command_tick: None,
                tripped: false,
                trips: 0,
            },
            target,
            extremes: vec![Vector3::zeros(); layout.len()],
            layout,
            solver,
            camera,
            tick: 0,
            last_tick: TickReport::default(),
            commands: 0,
            flat: Vec::with_capacity(3 * n),
            cells: Vec::with_capacity(n),
            heights: Vec::with_capacity(n),
            realtime_factor: 0.0,
            pacing: Pacing::default(),
        })
    }

    /// Lets the dough settle under gravity (before scene time 0).
    pub fn settle(&mut self, seconds: f64, damping: f64) {
        self.solver.settle(seconds, damping, PERIOD_S);
    }

    /// The solver.
    pub fn solver(&self) -> &MpmSolver {
        &self.solver
    }

    /// Ticks taken (scene time = ticks × 1 ms).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Scene time of the current state (ns).
    pub fn scene_time_ns(&self) -> i64 {
        self.tick as i64 * PERIOD_NS
    }

    /// The command watchdog.
    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    /// Commands applied so far.
    pub fn commands(&self) -> u64 {
        self.commands
    }

    /// The extreme-point layout of the scene's network.
    pub fn layout(&self) -> &VertexLayout {
        &self.layout
    }

    /// True when this tick ends a camera period.
    pub fn camera_due(&self) -> bool {
        self.camera_every > 0 && self.tick.is_multiple_of(self.camera_every)
    }

    /// Reported in `sim/truth`.
    pub fn set_realtime_factor(&mut self, rtf: f64) {
        self.realtime_factor = rtf;
    }

    /// How the loop is keeping to the wall clock; reported in `sim/truth`.
    pub fn set_pacing(&mut self, pacing: Pacing) {
        self.pacing = pacing;
    }

    /// Applies a (validated) command: the EE follows its impedance law from the next tick on.
    pub fn apply_command(&mut self, c: &RobotCommand) {
        self.target = ImpedanceTarget {
            position: c.target_position,
            velocity: c.target_linear_velocity,
            stiffness: [c.stiffness[0], c.stiffness[1], c.stiffness[2]],
            damping: [c.damping[0], c.damping[1], c.damping[2]],
            feedforward: [
                c.feedforward_wrench[0],
                c.feedforward_wrench[1],
                c.feedforward_wrench[2],
            ],
        };
        self.watchdog.last_command_tick = Some(self.tick);
        self.watchdog.tripped = false;
        self.commands += 1;
    }

    /// Sets the target directly (scripted runs).
    pub fn set_target(&mut self, target: ImpedanceTarget) {
        self.target = target;
        self.watchdog.last_command_tick = Some(self.tick);
    }

    /// Advances one robot period: watchdog, impedance drive, MPM.
    pub fn step(&mut self) -> TickReport {
        if let Some(last) = self.watchdog.last_command_tick
            && !self.watchdog.tripped
            && self.tick - last > self.watchdog.timeout_ticks
        {
            // As a Franka does on communication_constraints_violation: stop where it is.
            let s = self.solver.sphere().expect("the sim has an EE");
            let k = self.target.stiffness.map(|k| k.max(self.hold_stiffness));
            self.target = ImpedanceTarget {
                position: s.position,
                velocity: [0.0; 3],
                stiffness: k,
                damping: std::array::from_fn(|i| damping_for(k[i], s.mass)),
                feedforward: [0.0; 3],
            };
            self.watchdog.tripped = true;
            self.watchdog.trips += 1;
        }
        if let Some(s) = self.solver.sphere_mut() {
            s.drive = SphereDrive::Impedance(self.target);
        }
        self.last_tick = self.solver.advance(PERIOD_S);
        self.tick += 1;
        self.last_tick
    }

    /// The EE sphere's centre (m), as `robot/state` reports it.
    pub fn ee_position(&self) -> [f64; 3] {
        self.solver.sphere().expect("the sim has an EE").position
    }

    /// Fills a `robot/state` for the current tick (header seq/stamp are the bus's).
    pub fn fill_state(&self, s: &mut RobotState, origin_ns: u64) {
        let sphere = self.solver.sphere().expect("the sim has an EE");
        s.header.scene_time_ns = self.scene_time_ns();
        s.header.origin_stamp_ns = origin_ns;
        s.ee_position = sphere.position;
        // The tool points down, as a Franka's flange does over a table: π about x.
        s.ee_orientation = [1.0, 0.0, 0.0, 0.0];
        s.ee_linear_velocity = sphere.velocity;
        s.ee_angular_velocity = [0.0; 3];
        let f = self.last_tick.contact_force;
        s.external_wrench = [f[0], f[1], f[2], 0.0, 0.0, 0.0];
        s.joints_valid = 0;
        s.backend = backend::SIM;
        s.mode = if self.watchdog.tripped {
            robot_mode::REFLEX
        } else if self.watchdog.last_command_tick.is_some() {
            robot_mode::MOVE
        } else {
            robot_mode::IDLE
        };
        s.error_flags = self.error_flags();
    }

    fn error_flags(&self) -> u64 {
        if self.watchdog.tripped {
            robot_error::COMMUNICATION
        } else {
            0
        }
    }

    /// Moves the depth camera `offset` (m) and `rotation_deg` away from where it reports
    /// itself ([`DepthCamera::with_pose_error`]); returns the pose it now renders from, or
    /// `None` without a depth camera.
    pub fn miscalibrate_camera(
        &mut self,
        offset: [f64; 3],
        rotation_deg: [f64; 3],
    ) -> Option<[f64; 7]> {
        let cam = self.camera.take()?;
        let cam = cam.with_pose_error(offset, rotation_deg);
        let pose = cam.actual_pose();
        self.camera = Some(cam);
        Some(pose)
    }

    /// Fills a `camera/points` frame. A depth camera sees the EE sphere as well as the dough:
    /// it hides what lies behind it, and its surface returns points.
    pub fn fill_cloud(&mut self, c: &mut PointCloud, origin_ns: u64) {
        self.fill_cloud_seeing(c, origin_ns, true);
    }

    /// [`SimWorld::fill_cloud`] with the EE drawn or not: without it, the idealised camera
    /// of earlier builds, which the estimator bench keeps as its baseline.
    pub fn fill_cloud_seeing(&mut self, c: &mut PointCloud, origin_ns: u64, ee_in_view: bool) {
        c.header.scene_time_ns = self.scene_time_ns();
        c.header.origin_stamp_ns = origin_ns;
        let p = self.solver.particles();
        let ee = self
            .solver
            .sphere()
            .filter(|_| ee_in_view)
            .map(|s| knead_perception::Sphere {
                centre: s.position,
                radius: s.radius,
            });
        match self.camera.as_mut() {
            Some(cam) => {
                c.mode = cloud_mode::DEPTH;
                c.camera_pose = cam.pose();
                c.noise_sigma = cam.settings().noise_sigma;
                c.count = cam.render(&p.x, &p.active, ee.as_ref(), &mut c.points) as u64;
            }
            None => self.fill_particles(c, origin_ns),
        }
    }

    /// Fills a cloud with every active MPM particle (particle mode): `camera/points` in the
    /// camera's particle mode, and `sim/particles` — the truth the task is judged on — in
    /// every mode. [`SimWorld::new`] refused blocks with more particles than a cloud holds.
    pub fn fill_particles(&self, c: &mut PointCloud, origin_ns: u64) {
        c.header.scene_time_ns = self.scene_time_ns();
        c.header.origin_stamp_ns = origin_ns;
        c.mode = cloud_mode::PARTICLES;
        c.camera_pose = [0.0; 7];
        c.noise_sigma = 0.0;
        let p = self.solver.particles();
        let mut n = 0;
        for (x, _) in
            p.x.iter()
                .zip(&p.active)
                .filter(|(_, a)| **a)
                .take(MAX_POINTS)
        {
            c.points[3 * n..3 * n + 3].copy_from_slice(x.as_slice());
            n += 1;
        }
        c.count = n as u64;
    }

    /// The extreme points of all active particles (the truth the estimator is scored on).
    pub fn truth_extremes(&mut self) -> &[Vector3<f64>] {
        let p = self.solver.particles();
        self.flat.clear();
        for (x, _) in p.x.iter().zip(&p.active).filter(|(_, a)| **a) {
            self.flat.extend_from_slice(x.as_slice());
        }
        extreme_points(
            &self.layout,
            &self.flat,
            &mut self.extremes,
            &mut self.cells,
        );
        &self.extremes
    }

    /// Fills a `sim/truth` frame.
    pub fn fill_truth(&mut self, t: &mut SimTruth) {
        t.header.scene_time_ns = self.scene_time_ns();
        let m = self.layout.len();
        self.truth_extremes();
        for (i, e) in self.extremes.iter().enumerate() {
            t.extreme_points[3 * i..3 * i + 3].copy_from_slice(e.as_slice());
        }
        t.vertex_count = m as u64;
        let top: Vec<usize> = (0..m)
            .filter(|&i| self.layout.directions[i].z > 1e-9)
            .collect();
        t.top_extreme_height =
            top.iter().map(|&i| self.extremes[i].z).sum::<f64>() / top.len().max(1) as f64;
        let p = self.solver.particles();
        t.centroid = p.centroid().into();
        t.top_surface_height = top_decile_height(&self.flat, &mut self.heights);
        t.particle_count = self.solver.active_particles() as u64;
        let s = self.solver.sphere().expect("the sim has an EE");
        t.ee_position = s.position;
        t.ee_contact_force = self.last_tick.contact_force;
        t.realtime_factor = self.realtime_factor;
        t.pace = self.pacing.pace;
        t.overruns = self.pacing.overruns;
        t.slow_periods = self.pacing.slow_periods;
        t.max_lag_ns = self.pacing.max_lag_ns;
        t.fault_flags = self.error_flags();
    }

    /// The last tick's report.
    pub fn last_tick(&self) -> &TickReport {
        &self.last_tick
    }
}

/// `robot.hold_stiffness`.
fn m_hold(scene: &Scene) -> f64 {
    scene.spec.robot.hold_stiffness
}

/// The dough block: the lattice's box, or the explicit vertices' bounding box.
pub fn block_box(scene: &Scene) -> ([f64; 3], [f64; 3]) {
    let v = &scene.world.network.vertices;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in v {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    (lo, std::array::from_fn(|i| hi[i] - lo[i]))
}

/// Mean height of the highest 10% of the points (interleaved x y z); `z` is scratch.
fn top_decile_height(flat: &[f64], z: &mut Vec<f64>) -> f64 {
    z.clear();
    z.extend(flat.chunks_exact(3).map(|p| p[2]));
    if z.is_empty() {
        return 0.0;
    }
    let k = (z.len() / 10).max(1);
    z.select_nth_unstable_by(k - 1, |a, b| b.total_cmp(a));
    z[..k].iter().sum::<f64>() / k as f64
}
