//! The task as a cost on the network's state, and the task's condition on an estimate.
//!
//! - **Flatten**: every top vertex's height toward the target (`vertex_weight`), nothing on
//!   the EE's position: where and when the sphere touches is C3+'s choice.
//! - **Push**: every vertex's x, y toward its place with the centroid at the target (the
//!   block's shape as it is now, moved).
//!
//! Both put `velocity_weight` on the velocities the state carries and R = `force_weight`·I
//! on the EE force; Q_N = `terminal_weight`·Q (no DARE: the free dough is not
//! stabilisable), since a plastic set outlasts the horizon.
//!
//! [`TaskCost::holds`] is the retreat condition on the *estimate*: flatten, every top
//! vertex at or below target + tolerance (the top vertices are the highest points of their
//! cells, so the judge's max then holds with room); push, the estimated centroid within
//! the tolerance. The judge decides success on the simulator's truth, never this.

use knead_c3::Cost;
use knead_model::lcs::StateLayout;
use knead_model::scene_task::{Task, TaskKind};
use knead_model::{State, World};
use nalgebra::{DMatrix, DVector};

/// The task's cost and condition for one network.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskCost {
    /// Which task.
    pub kind: TaskKind,
    /// The top layer's vertices (flatten's task coordinates).
    pub top: Vec<usize>,
    /// Flatten: target height (m).
    pub target_height: f64,
    /// Push: centroid target (m).
    pub target: [f64; 2],
    /// Tolerance (m).
    pub tolerance: f64,
    /// Weight on the task coordinates (1/m²).
    pub vertex_weight: f64,
    /// Weight on velocities (s²/m²).
    pub velocity_weight: f64,
    /// Weight on the EE force (1/N²).
    pub force_weight: f64,
    /// Q_N / Q.
    pub terminal_weight: f64,
}

impl TaskCost {
    /// The cost of `task` on `world`'s network (its top layer at rest).
    pub fn new(task: &Task, world: &World) -> Self {
        let net = &world.network;
        let zmax = net.vertices.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
        let zmin = net.vertices.iter().map(|v| v[2]).fold(f64::MAX, f64::min);
        let tol = 1e-3 * (zmax - zmin).max(1e-9);
        let top = (0..net.len())
            .filter(|&i| net.vertices[i][2] >= zmax - tol)
            .collect();
        TaskCost {
            kind: task.kind,
            top,
            target_height: task.target_height,
            target: task.target,
            tolerance: task.tolerance,
            vertex_weight: task.spec.vertex_weight,
            velocity_weight: task.spec.velocity_weight,
            force_weight: task.spec.force_weight,
            terminal_weight: task.spec.terminal_weight,
        }
    }

    /// Q (= Q_N), R and x_des in `layout`, around `state` (push places the vertices relative
    /// to their current centroid). `goal` adds an EE position term toward a point (the
    /// bench's scripted baseline, which tracks a hand-written carrot).
    pub fn cost(
        &self,
        layout: &StateLayout,
        world: &World,
        state: &State,
        goal: Option<([f64; 3], f64)>,
    ) -> Cost {
        let n = world.vertices();
        let nx = layout.len();
        let mut q = DVector::zeros(nx);
        let mut x_des = DVector::zeros(nx);
        match self.kind {
            TaskKind::Flatten => {
                for &i in &self.top {
                    q[3 * i + 2] = self.vertex_weight;
                    x_des[3 * i + 2] = self.target_height;
                }
            }
            TaskKind::Push => {
                let [cx, cy] = centroid(&state.q[..3 * n]);
                for i in 0..n {
                    q[3 * i] = self.vertex_weight;
                    q[3 * i + 1] = self.vertex_weight;
                    x_des[3 * i] = state.q[3 * i] + self.target[0] - cx;
                    x_des[3 * i + 1] = state.q[3 * i + 1] + self.target[1] - cy;
                }
            }
        }
        if let Some((g, w)) = goal {
            for k in 0..3 {
                q[3 * n + k] = w;
                x_des[3 * n + k] = g[k];
            }
        }
        for dof in 0..layout.nv {
            if let Some(i) = layout.velocity(dof) {
                q[i] = self.velocity_weight;
            }
        }
        let qm = DMatrix::from_diagonal(&q);
        Cost {
            qn: &qm * self.terminal_weight,
            q: qm,
            r: DMatrix::identity(3, 3) * self.force_weight,
            x_des,
        }
    }

    /// The task part of a knot's cost: (x − x_des)ᵀ Q (x − x_des) over the vertex
    /// coordinates only (no EE, velocity or force terms), with Q_N at the horizon's end, for
    /// comparing candidates.
    pub fn task_part(&self, cost: &Cost, x: &DVector<f64>, vertices: usize, terminal: bool) -> f64 {
        let q = if terminal { &cost.qn } else { &cost.q };
        (0..3 * vertices)
            .map(|i| q[(i, i)] * (x[i] - cost.x_des[i]).powi(2))
            .sum()
    }

    /// The task error on vertex positions (3 per vertex): flatten, the root mean square of
    /// the top vertices' heights above the target (below counts zero); push, the
    /// centroid's distance to the target (m).
    pub fn error(&self, vertices: &[f64]) -> f64 {
        match self.kind {
            TaskKind::Flatten => {
                let sq: f64 = self
                    .top
                    .iter()
                    .map(|&i| (vertices[3 * i + 2] - self.target_height).max(0.0).powi(2))
                    .sum();
                (sq / self.top.len().max(1) as f64).sqrt()
            }
            TaskKind::Push => {
                let [cx, cy] = centroid(vertices);
                ((cx - self.target[0]).powi(2) + (cy - self.target[1]).powi(2)).sqrt()
            }
        }
    }

    /// The task holds on the estimate (see the module's documentation).
    pub fn holds(&self, vertices: &[f64]) -> bool {
        match self.kind {
            TaskKind::Flatten => self
                .top
                .iter()
                .all(|&i| vertices[3 * i + 2] <= self.target_height + self.tolerance),
            TaskKind::Push => self.error(vertices) <= self.tolerance,
        }
    }
}

/// The x, y centroid of vertex positions (3 per vertex).
pub fn centroid(vertices: &[f64]) -> [f64; 2] {
    let n = (vertices.len() / 3).max(1) as f64;
    let (mut x, mut y) = (0.0, 0.0);
    for p in vertices.chunks_exact(3) {
        x += p[0] / n;
        y += p[1] / n;
    }
    [x, y]
}
