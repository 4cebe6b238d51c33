//! The estimator (`knead-estimator`): turns each `camera/points` frame into the vertices of the
//! scene's nodal network (`estimate/deformable`) with `knead-perception`'s rules — exact
//! extremes on particle clouds, robust table-bounded extremes on depth clouds — and velocities
//! by a filtered difference. A cloud that is invalid (NaN, out of range) is rejected and
//! counted; one with too few points yields an estimate flagged `TOO_FEW_POINTS` holding the
//! last good vertices, never garbage. A scene-time reset (sim restart) resets the filter.
//!
//! A depth camera sees the EE sphere too. The estimator removes its points by the pose the
//! robot reports (`robot/state`, the sample nearest the frame's scene time) and flags the
//! vertices the sphere hides (`DeformableState::occluded`, `OCCLUDED`): they keep their last
//! seen positions.

use knead_blocks::{
    DeformableState, PointCloud,
    capacity::MAX_VERTICES,
    perception::{cloud_mode, deformable_flags},
};
use knead_model::Scene;
use knead_perception::{EeMask, EstimatorSettings, Sphere, VertexEstimator, VertexLayout};

/// Estimator settings for `scene`: the table bounds the occluded bottom; the lowest particle
/// layer and the camera's splats sit half a particle spacing from the surfaces they stand for.
pub fn settings_for(scene: &Scene) -> EstimatorSettings {
    let m = &scene.spec.mpm;
    let half_spacing = 0.5 * m.dx / m.particles_per_cell_axis as f64;
    EstimatorSettings {
        table_height: scene.spec.table.height,
        bottom_offset: half_spacing,
        splat_radius: half_spacing,
        ..EstimatorSettings::default()
    }
}

/// The estimator of a scene.
pub fn estimator_for(scene: &Scene) -> Result<VertexEstimator, String> {
    let m = &scene.spec.mpm;
    let layout = VertexLayout::new(&scene.world.network.vertices, MAX_VERTICES)
        .map_err(|e| format!("{}: network: {e}", scene.path.display()))?
        .with_tie(0.5 * m.dx / m.particles_per_cell_axis as f64);
    Ok(VertexEstimator::new(layout, settings_for(scene)))
}

/// How far beyond the EE's radius its points are masked and its shadow reaches (m): three
/// depth-noise σ (a return of the sphere's surface lies within them), the splat radius (the
/// dough's surface stands that far out of its particles) and 1 mm for the reported pose
/// (the EE moves ≤ 1 mm between the state and the frame at ≤ 1 m/s and a 1 ms state period).
pub fn mask_margin(noise_sigma: f64, splat_radius: f64) -> f64 {
    3.0 * noise_sigma + splat_radius + 1e-3
}

/// The EE in a depth frame: the sphere at `ee_position` seen from the cloud's camera; `None`
/// for particle clouds (no camera) or without a reported pose.
pub fn ee_mask(
    cloud: &PointCloud,
    ee_position: Option<[f64; 3]>,
    ee_radius: f64,
    splat_radius: f64,
) -> Option<EeMask> {
    let centre = ee_position?;
    (cloud.mode == cloud_mode::DEPTH).then(|| EeMask {
        sphere: Sphere {
            centre,
            radius: ee_radius,
        },
        camera: [
            cloud.camera_pose[0],
            cloud.camera_pose[1],
            cloud.camera_pose[2],
        ],
        margin: mask_margin(cloud.noise_sigma, splat_radius),
    })
}

/// The EE positions of the latest `robot/state` samples, by scene time: the frame's mask
/// uses the one nearest the frame (a fixed ring; nothing allocates per sample).
#[derive(Debug, Clone)]
pub struct EePoses {
    ring: [(i64, [f64; 3]); EE_POSES],
    len: usize,
    next: usize,
}

/// States kept: 64 ms at 1 kHz, more than a camera frame's age when it arrives (the
/// service's `robot/state` subscriber buffers as many).
pub const EE_POSES: usize = 64;

/// How far from the frame's scene time the pose it is masked by may be: two robot periods
/// (the EE moves ≤ 2 mm in them at 1 m/s, inside [`mask_margin`]'s allowance with the
/// splat radius).
pub const POSE_WITHIN_NS: u64 = 2_000_000;

impl Default for EePoses {
    fn default() -> Self {
        Self {
            ring: [(0, [0.0; 3]); EE_POSES],
            len: 0,
            next: 0,
        }
    }
}

impl EePoses {
    /// Adds a state's scene time (ns) and EE position; non-finite positions are ignored.
    pub fn push(&mut self, scene_time_ns: i64, position: [f64; 3]) {
        if !position.iter().all(|v| v.is_finite()) {
            return;
        }
        self.ring[self.next] = (scene_time_ns, position);
        self.next = (self.next + 1) % EE_POSES;
        self.len = (self.len + 1).min(EE_POSES);
    }

    /// The position whose scene time is nearest `scene_time_ns`, if one lies within
    /// `within_ns` of it; `None` otherwise (no state yet, or none recent: a stale pose would
    /// mask the wrong place).
    pub fn nearest(&self, scene_time_ns: i64, within_ns: u64) -> Option<[f64; 3]> {
        self.ring[..self.len]
            .iter()
            .min_by_key(|(t, _)| t.abs_diff(scene_time_ns))
            .filter(|(t, _)| t.abs_diff(scene_time_ns) <= within_ns)
            .map(|(_, p)| *p)
    }

    /// Forgets every pose (a scene-time reset).
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }
}

/// Counters of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimatorStats {
    /// Frames estimated.
    pub frames: u64,
    /// Frames with too few points (published flagged).
    pub too_few_points: u64,
    /// Clouds rejected by validation (not estimated).
    pub rejected: u64,
    /// Scene-time resets seen.
    pub resets: u64,
    /// Frames in which the EE hid at least one vertex.
    pub occluded_frames: u64,
    /// Depth frames with no EE pose to mask by (no `robot/state` yet).
    pub unmasked_frames: u64,
    /// Total estimation time (ns).
    pub busy_ns: u64,
}

/// [`estimate_frame`] with the EE at a known `ee_position`: the in-process loops (bench,
/// tests), which read the pose from the simulator where the service reads `robot/state`.
pub fn estimate_frame_with_ee(
    estimator: &mut VertexEstimator,
    cloud: &PointCloud,
    ee_position: [f64; 3],
    ee_radius: f64,
    last_scene_time: &mut Option<i64>,
    stats: &mut EstimatorStats,
    out: &mut DeformableState,
) {
    let splat = estimator.settings().splat_radius;
    let mask = ee_mask(cloud, Some(ee_position), ee_radius, splat);
    estimate_frame(estimator, cloud, mask.as_ref(), last_scene_time, stats, out);
}

/// One frame: estimates `cloud` into `out` (header inputs are the caller's), masking the EE
/// when `mask` is given.
pub fn estimate_frame(
    estimator: &mut VertexEstimator,
    cloud: &PointCloud,
    mask: Option<&EeMask>,
    last_scene_time: &mut Option<i64>,
    stats: &mut EstimatorStats,
    out: &mut DeformableState,
) {
    let t = cloud.header.scene_time_ns;
    if last_scene_time.is_some_and(|last| t < last) {
        estimator.reset();
        stats.resets += 1;
    }
    *last_scene_time = Some(t);
    let n = (cloud.count as usize).min(cloud.points.len() / 3);
    let (points, depth, time) = (
        &cloud.points[..3 * n],
        cloud.mode == cloud_mode::DEPTH,
        t as f64 * 1e-9,
    );
    let e = match mask {
        Some(m) => estimator.update_masked(points, depth, time, m),
        None => estimator.update(points, depth, time),
    };
    let unmasked = mask.is_none() && depth;
    stats.frames += 1;
    let mut flags = 0;
    if e.too_few_points {
        flags |= deformable_flags::TOO_FEW_POINTS;
        stats.too_few_points += 1;
    }
    if e.no_velocity {
        flags |= deformable_flags::NO_VELOCITY;
    }
    let occluded = estimator
        .occluded()
        .iter()
        .enumerate()
        .filter(|(_, o)| **o)
        .fold(0u64, |bits, (i, _)| bits | 1 << i);
    if occluded != 0 {
        flags |= deformable_flags::OCCLUDED;
        stats.occluded_frames += 1;
    }
    if unmasked {
        flags |= deformable_flags::UNMASKED;
        stats.unmasked_frames += 1;
    }
    out.occluded = occluded;
    out.header.scene_time_ns = t;
    out.header.origin_stamp_ns = cloud.header.origin_stamp_ns;
    out.vertex_count = estimator.positions().len() as u64;
    out.point_count = (n - e.masked_points) as u64;
    out.flags = flags;
    out.quality = if e.quality.is_finite() {
        e.quality
    } else {
        0.0
    };
    for (i, (p, v)) in estimator
        .positions()
        .iter()
        .zip(estimator.velocities())
        .enumerate()
    {
        out.positions[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        let v = if e.no_velocity {
            nalgebra::Vector3::zeros()
        } else {
            *v
        };
        out.velocities[3 * i..3 * i + 3].copy_from_slice(v.as_slice());
    }
}
