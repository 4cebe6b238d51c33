//! The estimator (`knead-estimator`): turns each `camera/points` frame into the vertices of the
//! scene's nodal network (`estimate/deformable`) with `knead-perception`'s rules — exact
//! extremes on particle clouds, robust table-bounded extremes on depth clouds — and velocities
//! by a filtered difference. A cloud that is invalid (NaN, out of range) is rejected and
//! counted; one with too few points yields an estimate flagged `TOO_FEW_POINTS` holding the
//! last good vertices, never garbage. A scene-time reset (sim restart) resets the filter.

use knead_blocks::{
    DeformableState, PointCloud,
    capacity::MAX_VERTICES,
    perception::{cloud_mode, deformable_flags},
};
use knead_model::Scene;
use knead_perception::{EstimatorSettings, VertexEstimator, VertexLayout};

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
    /// Total estimation time (ns).
    pub busy_ns: u64,
}

/// One frame: estimates `cloud` into `out` (header inputs are the caller's).
pub fn estimate_frame(
    estimator: &mut VertexEstimator,
    cloud: &PointCloud,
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
    let e = estimator.update(
        &cloud.points[..3 * n],
        cloud.mode == cloud_mode::DEPTH,
        t as f64 * 1e-9,
    );
    stats.frames += 1;
    let mut flags = 0;
    if e.too_few_points {
        flags |= deformable_flags::TOO_FEW_POINTS;
        stats.too_few_points += 1;
    }
    if e.no_velocity {
        flags |= deformable_flags::NO_VELOCITY;
    }
    out.header.scene_time_ns = t;
    out.header.origin_stamp_ns = cloud.header.origin_stamp_ns;
    out.vertex_count = estimator.positions().len() as u64;
    out.point_count = n as u64;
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
