//! The view channels a log or a live viewer shows beside the blocks, encoded from the block
//! samples as they come: `/scene` (a `SceneUpdate` per estimate), and per `sim/particles`
//! frame `/tf`, `/dough` and `/judge/surface`. The recorder writes them into the MCAP;
//! `knead view` serves the same bytes over the Foxglove WebSocket protocol.

use knead_blocks::{BlockKind, DeformableState, Plan, PointCloud, RobotState, from_bytes};

use crate::writer::ViewChannel;
use crate::{SceneFrame, encode_scene_update};

/// The encoders of every view channel, fed block samples in order.
pub struct Views {
    scene: SceneState,
    frames: FrameState,
}

impl Views {
    /// `ee_radius` (m) and `joints` (vertex index pairs) draw `/scene`; `table_height` (m)
    /// places the `table` frame; `offset_ns` maps CLOCK_MONOTONIC stamps to UNIX time.
    pub fn new(
        ee_radius: f64,
        joints: Vec<(usize, usize)>,
        table_height: f64,
        offset_ns: i128,
    ) -> Self {
        Self {
            scene: SceneState::new(ee_radius, joints, offset_ns),
            frames: FrameState::new(table_height, offset_ns),
        }
    }

    /// `/tf` with what is known now (the fixed frames at least), stamped `stamp_ns`
    /// (CLOCK_MONOTONIC): a log or a viewer starts with it, so the root is known before
    /// anything is placed in it.
    pub fn tf_now(&mut self, stamp_ns: u64) -> &[u8] {
        self.frames.encode_tf(stamp_ns);
        &self.frames.tf
    }

    /// `/scene` updates encoded so far.
    pub fn scene_updates(&self) -> u32 {
        self.scene.seq
    }

    /// Feeds one block sample; `emit(channel, cdr, seq, stamp_ns)` gets each view message it
    /// makes (stamp in CLOCK_MONOTONIC), in order; the first error stops and is returned.
    pub fn observe<E>(
        &mut self,
        kind: BlockKind,
        bytes: &[u8],
        mut emit: impl FnMut(ViewChannel, &[u8], u32, u64) -> Result<(), E>,
    ) -> Result<(), E> {
        if let Some((stamp, seq)) = self.scene.observe(kind, bytes) {
            emit(ViewChannel::Scene, &self.scene.buf, seq, stamp)?;
        }
        if let Some((stamp, seq)) = self.frames.observe(kind, bytes) {
            let f = &self.frames;
            emit(ViewChannel::Tf, &f.tf, seq, stamp)?;
            emit(ViewChannel::Dough, &f.dough, seq, stamp)?;
            if !f.surface.is_empty() {
                emit(ViewChannel::Surface, &f.surface, seq, stamp)?;
            }
        }
        Ok(())
    }
}

/// The frames of `/tf`, the particles of `/dough` and the judge's `/judge/surface`, one of
/// each per `sim/particles` frame:
/// the EE at its latest reported position, the camera at the pose its latest depth cloud
/// carries (absent until one came), the table at its height, the network at the world's
/// origin (its vertices are world coordinates).
struct FrameState {
    table_height: f64,
    offset_ns: i128,
    ee: Option<[f64; 3]>,
    camera: Option<[f64; 7]>,
    points: Vec<f64>,
    heights: knead_judge::HeightMap,
    tf: Vec<u8>,
    dough: Vec<u8>,
    surface: Vec<u8>,
    seq: u32,
}

impl FrameState {
    fn new(table_height: f64, offset_ns: i128) -> Self {
        Self {
            table_height,
            offset_ns,
            ee: None,
            camera: None,
            points: Vec::new(),
            heights: knead_judge::HeightMap::default(),
            tf: Vec::new(),
            dough: Vec::new(),
            surface: Vec::new(),
            seq: 0,
        }
    }

    /// Encodes `/tf` at `stamp_ns` (CLOCK_MONOTONIC) from what is known now.
    fn encode_tf(&mut self, stamp_ns: u64) {
        use crate::foxglove::frames;
        let unix_ns = (stamp_ns as i128 + self.offset_ns).max(0) as u64;
        let world = crate::scene::WORLD_FRAME;
        let identity = [0.0, 0.0, 0.0, 1.0];
        let mut transforms = [crate::Transform {
            parent: world,
            child: frames::TABLE,
            translation: [0.0, 0.0, self.table_height],
            rotation: identity,
        }; 4];
        transforms[1] = crate::Transform {
            child: frames::NETWORK,
            translation: [0.0; 3],
            ..transforms[0]
        };
        let mut len = 2;
        if let Some(ee) = self.ee {
            transforms[len] = crate::Transform {
                child: frames::EE,
                translation: ee,
                ..transforms[0]
            };
            len += 1;
        }
        if let Some(p) = self.camera {
            transforms[len] = crate::Transform {
                child: frames::CAMERA,
                translation: [p[0], p[1], p[2]],
                rotation: [p[3], p[4], p[5], p[6]],
                ..transforms[0]
            };
            len += 1;
        }
        crate::encode_frame_transforms(&mut self.tf, unix_ns, &transforms[..len]);
    }

    /// Updates from a sample; returns (stamp, seq) when `/tf` and `/dough` were encoded.
    fn observe(&mut self, kind: BlockKind, bytes: &[u8]) -> Option<(u64, u32)> {
        match kind {
            BlockKind::RobotState => {
                self.ee = ee_position(bytes).filter(|p| p.iter().all(|v| v.is_finite()));
                None
            }
            BlockKind::PointCloud => {
                // Read in place: a cloud is 768 kB, copied only where it must be.
                let mode = u64_at(bytes, core::mem::offset_of!(PointCloud, mode))?;
                let at = core::mem::offset_of!(PointCloud, camera_pose);
                let mut pose = [0.0; 7];
                for (i, v) in pose.iter_mut().enumerate() {
                    *v = f64_at(bytes, at + 8 * i)?;
                }
                if mode == knead_blocks::perception::cloud_mode::DEPTH
                    && pose.iter().all(|v| v.is_finite())
                {
                    self.camera = Some(pose);
                }
                None
            }
            BlockKind::SimParticles => {
                let stamp_ns = u64_at(
                    bytes,
                    core::mem::offset_of!(PointCloud, header)
                        + core::mem::offset_of!(knead_blocks::Header, stamp_ns),
                )?;
                let count = u64_at(bytes, core::mem::offset_of!(PointCloud, count))?;
                let n = (count as usize).min(knead_blocks::MAX_POINTS);
                let at = core::mem::offset_of!(PointCloud, points);
                let unix_ns = (stamp_ns as i128 + self.offset_ns).max(0) as u64;
                self.points.clear();
                for i in 0..3 * n {
                    self.points.push(f64_at(bytes, at + 8 * i)?);
                }
                crate::encode_point_cloud(
                    &mut self.dough,
                    unix_ns,
                    crate::scene::WORLD_FRAME,
                    &self.points,
                );
                self.encode_tf(stamp_ns);
                let m = knead_judge::flatten_metrics(
                    &self.points,
                    self.table_height,
                    &mut self.heights,
                );
                // A cloud that is no dough on a table (NaN measures) gets no surface message.
                self.surface.clear();
                if m.p90.is_finite() {
                    crate::encode_top_surface(
                        &mut self.surface,
                        unix_ns,
                        m.p50,
                        m.p90,
                        m.max,
                        m.footprint,
                    );
                }
                self.seq += 1;
                Some((stamp_ns, self.seq))
            }
            _ => None,
        }
    }
}

fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

fn f64_at(bytes: &[u8], at: usize) -> Option<f64> {
    u64_at(bytes, at).map(f64::from_bits)
}

/// A `robot/state` sample's EE position, read in place.
fn ee_position(bytes: &[u8]) -> Option<[f64; 3]> {
    let at = core::mem::offset_of!(RobotState, ee_position);
    Some([
        f64_at(bytes, at)?,
        f64_at(bytes, at + 8)?,
        f64_at(bytes, at + 16)?,
    ])
}

/// Latest EE position and plan path; a `/scene` update per estimate.
struct SceneState {
    ee_radius: f64,
    offset_ns: i128,
    joints: Vec<(usize, usize)>,
    ee: Option<[f64; 3]>,
    plan_path: Vec<[f64; 3]>,
    candidates: Vec<([f64; 3], f64)>,
    chosen: Option<usize>,
    /// The planner's mode and the reason it entered it (a plan says KEPT while it stays).
    mode: String,
    reason: u64,
    vertices: Vec<[f64; 3]>,
    buf: Vec<u8>,
    seq: u32,
}

impl SceneState {
    fn new(ee_radius: f64, joints: Vec<(usize, usize)>, offset_ns: i128) -> Self {
        SceneState {
            ee_radius,
            offset_ns,
            joints,
            ee: None,
            plan_path: Vec::new(),
            candidates: Vec::new(),
            chosen: None,
            mode: String::new(),
            reason: knead_blocks::plan::plan_reason::KEPT,
            vertices: Vec::new(),
            buf: Vec::new(),
            seq: 0,
        }
    }

    /// Updates from a sample; returns (stamp, seq) when a scene update was encoded.
    fn observe(&mut self, kind: BlockKind, bytes: &[u8]) -> Option<(u64, u32)> {
        match kind {
            BlockKind::RobotState => {
                self.ee = ee_position(bytes);
                None
            }
            BlockKind::Plan => {
                let plan = from_bytes::<Plan>(bytes)?;
                let n = (plan.knot_count as usize).min(knead_blocks::MAX_HORIZON);
                self.plan_path.clear();
                self.plan_path.extend(
                    plan.ee_position[..3 * n]
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]]),
                );
                let c = (plan.candidate_count as usize).min(knead_blocks::capacity::MAX_CANDIDATES);
                self.candidates.clear();
                self.candidates.extend((0..c).map(|i| {
                    let p = &plan.candidate_positions[3 * i..3 * i + 3];
                    ([p[0], p[1], p[2]], plan.candidate_costs[i])
                }));
                self.chosen = (c > 0).then_some(plan.chosen_candidate as usize);
                if plan.mode_reason != knead_blocks::plan::plan_reason::KEPT {
                    self.reason = plan.mode_reason;
                }
                self.mode.clear();
                let modes = ["c3", "reposition", "retreat", "done"];
                self.mode.push_str(modes[(plan.mode as usize).min(3)]);
                self.mode.push_str(" (");
                self.mode
                    .push_str(knead_blocks::plan::plan_reason::name(self.reason));
                self.mode.push(')');
                None
            }
            BlockKind::DeformableState => {
                let est = from_bytes::<DeformableState>(bytes)?;
                let n = (est.vertex_count as usize).min(knead_blocks::MAX_VERTICES);
                self.vertices.clear();
                self.vertices.extend(
                    est.positions[..3 * n]
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]]),
                );
                self.seq += 1;
                let frame = SceneFrame {
                    vertices: &self.vertices,
                    joints: &self.joints,
                    ee: self.ee,
                    ee_radius: self.ee_radius,
                    plan_path: &self.plan_path,
                    candidates: &self.candidates,
                    chosen: self.chosen,
                    mode: &self.mode,
                };
                let unix_ns = (est.header.stamp_ns as i128 + self.offset_ns).max(0) as u64;
                encode_scene_update(&mut self.buf, unix_ns, &frame);
                Some((est.header.stamp_ns, self.seq))
            }
            _ => None,
        }
    }
}
