//! Realistic block contents for the recorder's load ramp: every kind's bytes as the running
//! stack produces them, recorded once from the simulator on the default scene while its
//! sphere presses the dough (60 frames, ≥ 1 of them in contact) — depth-camera clouds with the camera's noise, dropout and
//! flying pixels (so counts vary frame to frame), every particle for `sim/particles`, robot
//! states along the press, the truth, and estimates, commands, statuses and plans with
//! moving numbers. The ramp cycles through them: what the recorder compresses and writes is
//! what it would see in a run, not one pattern repeated (that compressed 34:1).

use std::any::Any;
use std::path::Path;

use knead_blocks::{
    Block, BlockKind, BridgeStatus, DeformableState, Plan, PointCloud, RobotCommand, RobotState,
    SimTruth, boxed_zeroed,
};
use knead_bus::{BusNode, Publisher};
use knead_mpm::ImpedanceTarget;

use super::ports::KindSender;

/// Robot ticks recorded: the 1 s descent into the press, then 0.2 s held 1.5 cm deep.
const TICKS: u64 = 1200;

/// Each kind's frames as raw block bytes, in `BlockKind::ALL` order.
pub struct RealisticFrames {
    per_kind: Vec<Vec<Vec<u8>>>,
    /// Points per depth cloud, smallest and largest.
    pub depth_points: (u64, u64),
    /// Frames recorded with the sphere in contact.
    pub pressed_frames: usize,
}

fn bytes_of<B: Block>(b: &B) -> Vec<u8> {
    knead_blocks::as_bytes(b).to_vec()
}

impl RealisticFrames {
    /// Records the frames from `scene` (the default scene) with its camera in depth mode,
    /// 1 % flying pixels, while the sphere presses 1.5 cm into the dough: every camera frame
    /// of the 1.2 s (60 at the shipped scenes' 50 Hz). Fails if the sphere never touched.
    pub fn record(scene: &Path) -> Result<Self, String> {
        let mut scene = knead_model::load_scene(scene).map_err(|e| e.to_string())?;
        scene.spec.camera.mode = "depth".into();
        scene.spec.camera.outlier_fraction = scene.spec.camera.outlier_fraction.max(0.01);
        let mut world = knead_sim::SimWorld::new(&scene, knead_sim::Preset::Default, None)
            .map_err(|e| e.to_string())?;
        world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
        let start = scene.ee_start;
        let top = scene
            .world
            .network
            .vertices
            .iter()
            .map(|v| v[2])
            .fold(f64::MIN, f64::max);
        let mut per_kind: Vec<Vec<Vec<u8>>> = vec![Vec::new(); BlockKind::ALL.len()];
        let (mut lo, mut hi) = (u64::MAX, 0);
        let mut k = 0u64;
        let mut pressed_frames = 0;
        while world.tick() < TICKS {
            // Down from the start to 1.5 cm into the dough over the second.
            let s = (world.tick() as f64 / 1000.0).min(1.0);
            let z = start[2] + s * (top + scene.world.ee_radius - 0.015 - start[2]);
            world.set_target(ImpedanceTarget {
                position: [start[0] + 0.004 * s, start[1], z],
                velocity: [0.0; 3],
                stiffness: [300.0; 3],
                damping: [2.0 * 300f64.sqrt(); 3],
                feedforward: [0.0; 3],
            });
            world.step();
            if !world.camera_due() {
                continue;
            }
            k += 1;
            pressed_frames +=
                usize::from(world.last_tick().contact_force.iter().any(|f| *f != 0.0));
            let mut push = |kind: BlockKind, bytes: Vec<u8>| per_kind[kind as usize].push(bytes);
            let mut cloud = boxed_zeroed::<PointCloud>();
            world.fill_cloud(&mut cloud, k);
            lo = lo.min(cloud.count);
            hi = hi.max(cloud.count);
            push(BlockKind::PointCloud, bytes_of(&*cloud));
            let mut particles = boxed_zeroed::<PointCloud>();
            world.fill_particles(&mut particles, k);
            push(BlockKind::SimParticles, bytes_of(&*particles));
            let mut state = boxed_zeroed::<RobotState>();
            world.fill_state(&mut state, k);
            push(BlockKind::RobotState, bytes_of(&*state));
            let mut truth = boxed_zeroed::<SimTruth>();
            world.fill_truth(&mut truth);
            push(BlockKind::SimTruth, bytes_of(&*truth));
            // The estimate: the truth's extreme points, as the estimator publishes them.
            let mut est = boxed_zeroed::<DeformableState>();
            est.header = truth.header;
            est.vertex_count = truth.vertex_count;
            let n = 3 * truth.vertex_count as usize;
            est.positions[..n].copy_from_slice(&truth.extreme_points[..n]);
            est.quality = 1.0;
            push(BlockKind::DeformableState, bytes_of(&*est));
            let mut cmd = boxed_zeroed::<RobotCommand>();
            cmd.header = state.header;
            cmd.target_position = [start[0] + 0.004 * s, start[1], z];
            cmd.target_orientation = [1.0, 0.0, 0.0, 0.0];
            cmd.stiffness = [300.0, 300.0, 300.0, 30.0, 30.0, 30.0];
            cmd.damping = [34.6, 34.6, 34.6, 3.0, 3.0, 3.0];
            push(BlockKind::RobotCommand, bytes_of(&*cmd));
            let mut status = boxed_zeroed::<BridgeStatus>();
            status.header = state.header;
            status.mode = knead_blocks::status::bridge_mode::ARMED;
            push(BlockKind::BridgeStatus, bytes_of(&*status));
            let mut plan = boxed_zeroed::<Plan>();
            plan.header = state.header;
            plan.knot_count = 4;
            plan.knot_dt_ns = 100_000_000;
            plan.first_knot_time_ns = state.header.scene_time_ns + 50_000_000;
            for j in 0..4 {
                let p = state.ee_position;
                plan.ee_position[3 * j..3 * j + 3].copy_from_slice(&[
                    p[0],
                    p[1],
                    p[2] - 0.002 * j as f64,
                ]);
                plan.ee_force[3 * j + 2] = -1.5 - 0.1 * j as f64;
            }
            plan.complementarity_violation = 1e-3 * k as f64;
            plan.cost = 0.1 / k as f64;
            plan.candidate_count = 5;
            for c in 0..15 {
                plan.candidate_positions[c] = 0.01 * (c as f64 * 0.37 + s).sin();
            }
            push(BlockKind::Plan, bytes_of(&*plan));
        }
        if pressed_frames == 0 {
            return Err("the realistic frames never pressed the dough (no contact force)".into());
        }
        Ok(Self {
            pressed_frames,
            per_kind,
            depth_points: (lo, hi),
        })
    }

    /// Publishers of every kind (in `BlockKind::ALL` order) cycling through the frames.
    pub fn senders(&self, node: &BusNode) -> Result<Vec<Box<dyn KindSender + '_>>, String> {
        let mut out: Vec<Box<dyn KindSender + '_>> = Vec::new();
        for kind in BlockKind::ALL {
            knead_blocks::with_block!(kind, B => {
                let p = node.publisher::<B>().on_service(kind.service()).notify(true).create().map_err(|e| e.to_string())?;
                out.push(Box::new(Cycling { port: p, frames: &self.per_kind[kind as usize], next: 0 }));
            });
        }
        Ok(out)
    }
}

struct Cycling<'a, B: Block> {
    port: Publisher<B>,
    frames: &'a [Vec<u8>],
    next: usize,
}

impl<B: Block + Any> KindSender for Cycling<'_, B> {
    fn send(&mut self) -> Result<(), String> {
        let frame = &self.frames[self.next % self.frames.len()];
        self.next += 1;
        self.port
            .publish(|b| {
                // SAFETY: the slice covers exactly this block, which has no padding; `frame`
                // holds a valid block of the same type.
                let raw = unsafe {
                    core::slice::from_raw_parts_mut(b as *mut B as *mut u8, size_of::<B>())
                };
                raw.copy_from_slice(frame);
            })
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}
