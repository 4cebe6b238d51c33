//! The planner's copy of the scene's network, **in the frame the estimator measures**, and
//! the model state of each estimate.
//!
//! The estimator's vertices are extreme particle *centres*, half a particle spacing inside
//! the dough's faces, and the dough has settled under its weight before the first frame. A
//! network at the nominal box would start compressed by 6–12 % per joint, carrying most of
//! its yield force, and predict a spring-back the dough never makes. So on the first valid
//! estimate (and again after a reset) the network is re-based: rest positions and rest
//! lengths are the estimated ones, slips zero; stiffnesses and yield forces stay those of
//! the scene (they follow from the material and the nominal geometry, which differ by a few
//! per cent). The settled dough then carries no internal force in the model
//! (`tests/network_model.rs` checks ≤ 5 % of yield). The table moves into the same frame:
//! the lowest estimated vertex sits on it (particle centres rest half a spacing above the
//! real table, and a model table at the real height would let the whole network drop by
//! that much in its first step).
//!
//! After that each estimate gives the model state: vertex positions and velocities from the
//! estimate, the EE from the robot, and the series joints' slips, which no camera sees, by
//! the [`PlasticState`] return map over the estimated elongations.

use knead_model::{Network, State, World};

use crate::planner::{PlanError, PlanInput};
use crate::plastic_state::PlasticState;

/// The re-based network and its plastic state.
#[derive(Debug, Clone)]
pub struct NetworkModel {
    scene: World,
    world: World,
    based: bool,
    plastic: PlasticState,
}

impl NetworkModel {
    /// The model of `world` (the scene's), not yet re-based.
    pub fn new(world: &World) -> Self {
        NetworkModel {
            scene: world.clone(),
            world: world.clone(),
            based: false,
            plastic: PlasticState::new(&world.network),
        }
    }

    /// The world the planner models: the scene's, re-based on the first estimate.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// True once re-based on an estimate.
    pub fn is_based(&self) -> bool {
        self.based
    }

    /// Forgets the re-basing and the plastic history (a scene-time reset).
    pub fn reset(&mut self) {
        self.world = self.scene.clone();
        self.based = false;
        self.plastic = PlasticState::new(&self.world.network);
    }

    /// Rest positions and lengths from `vertices` (3 per vertex).
    fn rebase(&mut self, vertices: &[f64]) {
        let net: &mut Network = &mut self.world.network;
        for (i, v) in net.vertices.iter_mut().enumerate() {
            *v = [vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]];
        }
        let pos = net.vertices.clone();
        for j in &mut net.joints {
            j.rest_length = knead_model::builders::distance(pos[j.a], pos[j.b]);
        }
        self.world.table_height = pos.iter().map(|v| v[2]).fold(f64::INFINITY, f64::min);
        self.plastic = PlasticState::new(net);
        self.based = true;
    }

    /// The model state of an input: validated, the network re-based on the first one, slips
    /// by the return map (which this advances).
    pub fn observe(&mut self, input: &PlanInput<'_>) -> Result<State, PlanError> {
        let n = self.world.vertices();
        if input.vertices.len() != 3 * n || input.vertex_velocities.len() != 3 * n {
            return Err(PlanError::VertexCount {
                got: input.vertices.len() / 3,
                expected: n,
            });
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(input.vertices) {
            return Err(PlanError::NonFinite("vertices"));
        }
        if !finite(input.vertex_velocities) {
            return Err(PlanError::NonFinite("vertex_velocities"));
        }
        if !finite(&input.ee) || !finite(&input.ee_velocity) || !input.time.is_finite() {
            return Err(PlanError::NonFinite("robot state"));
        }
        if !self.based {
            self.rebase(input.vertices);
        }
        self.plastic.update(&self.world.network, input.vertices);
        let mut q = input.vertices.to_vec();
        q.extend_from_slice(&input.ee);
        let mut v = input.vertex_velocities.to_vec();
        v.extend_from_slice(&input.ee_velocity);
        Ok(State {
            q,
            v,
            slip: self.plastic.slips().to_vec(),
        })
    }

    /// The axial force of every joint at vertex positions `q` with the current slips (N,
    /// tension positive): k(e − s) for series and hardening joints (plus k₂e), k e for
    /// springs, 0 for sliders and parallel elements (their sliders carry what the dynamics
    /// ask); e = |x_b − x_a| − l₀.
    pub fn joint_forces(&self, q: &[f64]) -> Vec<f64> {
        let net = &self.world.network;
        let slips = self.plastic.slips();
        let mut slot = 0;
        net.joints
            .iter()
            .map(|j| {
                let p = |i: usize| [q[3 * i], q[3 * i + 1], q[3 * i + 2]];
                let e = knead_model::builders::distance(p(j.a), p(j.b)) - j.rest_length;
                if j.element.has_slip() {
                    let s = slips[slot];
                    slot += 1;
                    j.k * (e - s) + j.k2 * e
                } else {
                    j.direct_stiffness() * e
                }
            })
            .collect()
    }
}
