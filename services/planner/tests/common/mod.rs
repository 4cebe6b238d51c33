//! Shared by the planner's tests: the default scene, its MPM dough settled, and estimates.
#![allow(dead_code)] // each test file uses some of these

use std::path::PathBuf;

use knead_blocks::{DeformableState, PointCloud, boxed_zeroed};
use knead_estimator::{EstimatorStats, estimate_frame_with_ee, estimator_for};
use knead_sim::{Preset, SimWorld};

/// A shipped scene.
pub fn scene(name: &str) -> knead_model::Scene {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    knead_model::load_scene(&root.join("shared/scenes").join(name)).unwrap()
}

/// The network's rest vertices (x y z interleaved): a flat, settled estimate.
pub fn rest_vertices(scene: &knead_model::Scene) -> Vec<f64> {
    scene
        .world
        .network
        .vertices
        .iter()
        .flatten()
        .copied()
        .collect()
}

/// The scene's MPM dough, settled, and the estimator of its network.
pub struct Dough {
    pub world: SimWorld,
    estimator: knead_perception::VertexEstimator,
    last: Option<i64>,
    stats: EstimatorStats,
    ee_radius: f64,
}

impl Dough {
    pub fn settled(scene: &knead_model::Scene) -> Self {
        let mut world = SimWorld::new(scene, Preset::Default, Some(1)).unwrap();
        world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
        Dough {
            world,
            estimator: estimator_for(scene).unwrap(),
            last: None,
            stats: EstimatorStats::default(),
            ee_radius: scene.world.ee_radius,
        }
    }

    /// Advances `ticks` robot periods with the EE held where it is.
    pub fn wait(&mut self, ticks: usize) {
        for _ in 0..ticks {
            self.world.step();
        }
    }

    /// The estimate of the current frame (vertex positions, 3 per vertex).
    pub fn estimate(&mut self) -> Vec<f64> {
        let mut cloud: Box<PointCloud> = boxed_zeroed();
        let mut est: Box<DeformableState> = boxed_zeroed();
        self.world.fill_cloud(&mut cloud, 0);
        estimate_frame_with_ee(
            &mut self.estimator,
            &cloud,
            self.world.ee_position(),
            self.ee_radius,
            &mut self.last,
            &mut self.stats,
            &mut est,
        );
        est.positions[..3 * est.vertex_count as usize].to_vec()
    }
}
