//! One plan: the newest estimate and robot state → the scene's model state (vertex
//! positions/velocities from the estimate, the EE from the robot, slips by the
//! [`PlasticState`] return map) → pruned contacts → the LCS of the step linearised there
//! (the same stage at every knot) → C3+ → knots of EE position, velocity and force, the
//! predicted contact and plastic modes, cost and statistics. No I/O: the bus loop
//! ([`crate::service`]), `knead replay` and `knead bench closed-loop` drive it.
//!
//! Cost (terminal Q_N = Q: the free dough is not stabilisable, so no DARE): the task's
//! vertex coordinates (flatten: the top vertices' heights toward the target; push: every
//! vertex's x, y toward its place with the centroid at the target) with `vertex_weight`, the
//! EE toward the phase goal with `ee_weight`, all velocities toward 0 with
//! `velocity_weight`, the EE force with R = `force_weight`·I. ADMM penalty G and projection
//! weight U act on λ and η only.

use std::time::{Duration, Instant};

use knead_blocks::{
    Plan,
    capacity::{MAX_HORIZON, MODE_WORDS},
    plan::plan_status,
};
use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, Projection, QpPath};
use knead_model::{
    Scene,
    lcs::{linearize, pack},
    scene_task::TaskKind,
    world::{ContactSet, State},
};
use nalgebra::{DMatrix, DVector};

use crate::phase::{Phases, View};
use crate::plastic_state::PlasticState;
use crate::prune::{PruneSettings, kept_mask, select_contacts};

/// A plan that could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The scene has no `[task]`.
    #[error("{0}: task: the planner needs a [task] section (kind = \"flatten\" or \"push\")")]
    NoTask(String),
    /// The estimate has a different vertex count than the scene's network.
    #[error("estimate has {got} vertices, the scene's network {expected}")]
    VertexCount {
        /// In the estimate.
        got: usize,
        /// In the network.
        expected: usize,
    },
    /// An input is NaN or infinite.
    #[error("input `{0}` is not finite")]
    NonFinite(&'static str),
    /// The model cannot be assembled at the estimated state (e.g. a joint of zero length).
    #[error("model: {0}")]
    Model(String),
    /// The LCS is malformed (non-finite linearisation).
    #[error("LCS: {0}")]
    Lcs(String),
    /// A QP of C3+ failed: no plan (never a stale or zero one).
    #[error("QP: {0}")]
    Qp(String),
}

/// How long a solve may run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// `admm_iter` iterations, whatever they take (lockstep: deterministic).
    Iterations,
    /// A wall-clock budget; over it the best iterate is published, flagged.
    Wall(Duration),
}

/// The inputs of one plan.
#[derive(Debug, Clone, Copy)]
pub struct PlanInput<'a> {
    /// Scene time of the estimate (s).
    pub time: f64,
    /// Vertex positions (3 per vertex).
    pub vertices: &'a [f64],
    /// Vertex velocities (3 per vertex).
    pub vertex_velocities: &'a [f64],
    /// EE position.
    pub ee: [f64; 3],
    /// EE velocity.
    pub ee_velocity: [f64; 3],
}

/// One plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanResult {
    /// Knot positions of the EE (N + 1), `dt` apart, the first at the input's state.
    pub positions: Vec<[f64; 3]>,
    /// Knot velocities.
    pub velocities: Vec<[f64; 3]>,
    /// Knot forces (the last repeats u_{N−1}).
    pub forces: Vec<[f64; 3]>,
    /// Knot spacing (s).
    pub dt: f64,
    /// Per knot k < N: contact j touches (λ_n > 0), bit j in the kept set's order.
    pub contact_modes: Vec<[u64; MODE_WORDS]>,
    /// Per knot k < N: plastic joint j slides (γ > 0).
    pub plastic_modes: Vec<[u64; MODE_WORDS]>,
    /// The contacts modelled.
    pub contacts: ContactSet,
    /// Plastic joints modelled.
    pub plastic_count: usize,
    /// The plan's cost.
    pub cost: f64,
    /// max_j |min(λ_j, η_j)| at the first knot.
    pub complementarity_violation: f64,
    /// ADMM iterations run.
    pub iterations: usize,
    /// plan_status::SOLVED or OVER_BUDGET.
    pub status: u64,
    /// plan_phase code.
    pub phase: u64,
    /// The EE goal of the phase.
    pub goal: [f64; 3],
    /// A planned force was clipped to `force_limit`.
    pub clipped: bool,
    /// Measured solve time (LCS build + C3+).
    pub solve_time: Duration,
    /// LCS sizes: n_x, m.
    pub nx: usize,
    /// See `nx`.
    pub m: usize,
}

/// Counters of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlannerCounters {
    /// Plans made.
    pub plans: u64,
    /// Of which over budget.
    pub over_budget: u64,
    /// Of which with a clipped force.
    pub clipped: u64,
    /// Plans refused: QP failures.
    pub qp_failures: u64,
    /// Plans refused: bad model state.
    pub model_failures: u64,
    /// Warm starts kept.
    pub warm_starts: u64,
}

/// The planner of one scene.
pub struct Planner {
    scene: Scene,
    plastic: PlasticState,
    phases: Phases,
    c3: Option<C3Plus>,
    last_contacts: Option<ContactSet>,
    top: Vec<usize>,
    prune: PruneSettings,
    counters: PlannerCounters,
    prediction: Vec<f64>,
}

const MODE_THRESHOLD: f64 = 1e-9;

impl Planner {
    /// The planner of `scene` (which must have a `[task]`).
    pub fn new(scene: &Scene) -> Result<Self, PlanError> {
        let task = scene
            .task
            .clone()
            .ok_or_else(|| PlanError::NoTask(scene.path.display().to_string()))?;
        let net = &scene.world.network;
        let zmax = net.vertices.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
        let top: Vec<usize> = (0..net.len())
            .filter(|&i| net.vertices[i][2] >= zmax - 1e-9)
            .collect();
        let p = &scene.spec.planner;
        let phases = Phases::new(
            task,
            scene.world.ee_radius,
            scene.world.table_height,
            scene.ee_start,
            top.clone(),
            net.len(),
        );
        Ok(Planner {
            plastic: PlasticState::new(net),
            phases,
            c3: None,
            last_contacts: None,
            top,
            prune: PruneSettings {
                enabled: p.prune,
                ee_margin: p.ee_contact_margin,
                table_margin: p.table_contact_margin,
                horizon_s: p.horizon as f64 * scene.world.dt,
            },
            counters: PlannerCounters::default(),
            prediction: Vec::new(),
            scene: scene.clone(),
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Counters so far.
    pub fn counters(&self) -> &PlannerCounters {
        &self.counters
    }

    /// The phase machine (its events are the phase log).
    pub fn phases(&self) -> &Phases {
        &self.phases
    }

    /// The top vertices (flatten's task coordinates).
    pub fn top_vertices(&self) -> &[usize] {
        &self.top
    }

    /// The last plan's predicted vertex positions at the end of its horizon (x_N), for
    /// scoring the model against the truth.
    pub fn last_prediction(&self) -> Option<&[f64]> {
        (!self.prediction.is_empty()).then_some(&self.prediction[..])
    }

    /// Overrides pruning (benchmarks compare on/off).
    pub fn set_pruning(&mut self, enabled: bool) {
        self.prune.enabled = enabled;
    }

    /// Forgets everything carried between plans (a scene-time reset).
    pub fn reset(&mut self) {
        self.plastic.reset();
        self.phases.reset();
        self.c3 = None;
        self.last_contacts = None;
    }

    /// The model state of an input (slips by the return map, which this advances).
    pub fn model_state(&mut self, input: &PlanInput<'_>) -> Result<State, PlanError> {
        let n = self.scene.world.vertices();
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
        self.plastic
            .update(&self.scene.world.network, input.vertices);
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

    /// The cost around the phase goal.
    fn cost(&self, state: &State, goal: [f64; 3], nx: usize) -> Cost {
        let world = &self.scene.world;
        let task = self.scene.task.as_ref().expect("checked in new");
        let spec = &task.spec;
        let n = world.vertices();
        let nv = world.dofs();
        let mut q = DVector::zeros(nx);
        let mut x_des = DVector::zeros(nx);
        match task.kind {
            TaskKind::Flatten => {
                for &i in &self.top {
                    q[3 * i + 2] = spec.vertex_weight;
                    x_des[3 * i + 2] = task.target_height;
                }
            }
            TaskKind::Push => {
                let (mut cx, mut cy) = (0.0, 0.0);
                for i in 0..n {
                    cx += state.q[3 * i] / n as f64;
                    cy += state.q[3 * i + 1] / n as f64;
                }
                for i in 0..n {
                    q[3 * i] = spec.vertex_weight;
                    q[3 * i + 1] = spec.vertex_weight;
                    x_des[3 * i] = state.q[3 * i] + task.target[0] - cx;
                    x_des[3 * i + 1] = state.q[3 * i + 1] + task.target[1] - cy;
                }
            }
        }
        for k in 0..3 {
            q[3 * n + k] = spec.ee_weight;
            x_des[3 * n + k] = goal[k];
        }
        for i in nv..2 * nv {
            q[i] = spec.velocity_weight;
        }
        let qm = DMatrix::from_diagonal(&q);
        Cost {
            q: qm.clone(),
            r: DMatrix::identity(3, 3) * spec.force_weight,
            qn: qm,
            x_des,
        }
    }

    /// Makes one plan.
    pub fn plan(&mut self, input: &PlanInput<'_>, budget: Budget) -> Result<PlanResult, PlanError> {
        let start = Instant::now();
        let state = self.model_state(input)?;
        let goal = self.phases.update(&View {
            time: input.time,
            vertices: input.vertices,
            ee: input.ee,
        });
        let phase = self.phases.step().code();
        let world = &self.scene.world;
        let contacts = select_contacts(world, &state.q, &state.v, &self.prune);
        let stage = linearize(world, &state, &contacts).map_err(|e| {
            self.counters.model_failures += 1;
            PlanError::Model(e.to_string())
        })?;
        let p = &self.scene.spec.planner;
        let horizon = p.horizon;
        let lcs = Lcs::new(vec![stage; horizon], world.dt).map_err(|e| {
            self.counters.model_failures += 1;
            PlanError::Lcs(e.to_string())
        })?;
        let (nx, m, nu) = (lcs.nx(), lcs.nlambda(), lcs.nu());
        let cost = self.cost(&state, goal, nx);
        let keep_warm = self.last_contacts.as_ref() == Some(&contacts);
        match self.c3.as_mut() {
            Some(c3) => {
                if keep_warm && c3.lcs.nlambda() == m {
                    self.counters.warm_starts += 1;
                }
                c3.replace_lcs(lcs, keep_warm);
                c3.cost = cost;
            }
            None => {
                let (g, u) = admm_weights(nx, m, nu, p.admm_weight, p.projection_weight);
                self.c3 = Some(C3Plus::new(
                    lcs,
                    cost,
                    Bounds::default(),
                    g,
                    u,
                    C3Settings {
                        admm_iter: p.admm_iter,
                        rho_scale: p.rho_scale,
                        warm_start: true,
                        qp: QpPath::Riccati,
                        projection: Projection::C3Plus,
                        scale_lcs: true,
                    },
                ));
            }
        }
        let c3 = self.c3.as_mut().expect("set above");
        // G and U are sized by m: rebuild them when the contact count changes.
        let nz = nx + 2 * m + nu;
        if c3.g.len() != nz {
            (c3.g, c3.u_weight) = admm_weights(nx, m, nu, p.admm_weight, p.projection_weight);
        }
        self.last_contacts = Some(contacts.clone());
        let x0 = pack(&state);
        let deadline = match budget {
            Budget::Iterations => None,
            Budget::Wall(d) => Some(start + d),
        };
        let solution = c3.solve_until(&x0, deadline).map_err(|e| {
            self.counters.qp_failures += 1;
            PlanError::Qp(e.status)
        })?;
        let violation = c3.complementarity_violation(0, &solution.z[0]);
        let n = world.vertices();
        let nv = world.dofs();
        let limit = p.force_limit;
        let mut clipped = false;
        let mut positions = Vec::with_capacity(horizon + 1);
        let mut velocities = Vec::with_capacity(horizon + 1);
        let mut forces = Vec::with_capacity(horizon + 1);
        let mut contact_modes = Vec::with_capacity(horizon);
        let mut plastic_modes = Vec::with_capacity(horizon);
        let nc = contacts.len();
        let nf = world.friction_directions;
        let np = world.network.plastic_joints().len();
        let gamma0 = nc * (nf + 2) + 2 * np;
        let cost_of = |x: &DVector<f64>, w: &DMatrix<f64>| {
            let e = x - &c3.cost.x_des;
            (e.transpose() * w * &e)[(0, 0)]
        };
        let mut total_cost = 0.0;
        for k in 0..=horizon {
            let x = if k < horizon {
                solution.z[k].rows(0, nx).clone_owned()
            } else {
                solution.x_terminal.clone()
            };
            total_cost += cost_of(&x, if k < horizon { &c3.cost.q } else { &c3.cost.qn });
            positions.push([x[3 * n], x[3 * n + 1], x[3 * n + 2]]);
            velocities.push([x[nv + 3 * n], x[nv + 3 * n + 1], x[nv + 3 * n + 2]]);
            let uk = solution.z[k.min(horizon - 1)].rows(nx + m, nu);
            let mut f = [uk[0], uk[1], uk[2]];
            for fi in &mut f {
                if fi.abs() > limit {
                    *fi = fi.clamp(-limit, limit);
                    clipped = true;
                }
            }
            forces.push(f);
            if k < horizon {
                let z = &solution.z[k];
                total_cost += (uk.transpose() * &c3.cost.r * uk)[(0, 0)];
                let mut cm = [0u64; MODE_WORDS];
                for c in 0..nc {
                    if z[nx + nc * nf + c] > MODE_THRESHOLD {
                        cm[c / 64] |= 1 << (c % 64);
                    }
                }
                let mut pm = [0u64; MODE_WORDS];
                for j in 0..np {
                    if z[nx + gamma0 + j] > MODE_THRESHOLD {
                        pm[j / 64] |= 1 << (j % 64);
                    }
                }
                contact_modes.push(cm);
                plastic_modes.push(pm);
            }
        }
        let finite = positions
            .iter()
            .chain(&velocities)
            .chain(&forces)
            .all(|v| v.iter().all(|x| x.is_finite()));
        if !finite || !total_cost.is_finite() {
            self.counters.qp_failures += 1;
            return Err(PlanError::Qp("the plan is not finite".into()));
        }
        self.prediction.clear();
        self.prediction
            .extend(solution.x_terminal.rows(0, 3 * n).iter().copied());
        let over = solution.stats.over_budget;
        self.counters.plans += 1;
        self.counters.over_budget += u64::from(over);
        self.counters.clipped += u64::from(clipped);
        Ok(PlanResult {
            positions,
            velocities,
            forces,
            dt: world.dt,
            contact_modes,
            plastic_modes,
            contacts,
            plastic_count: np,
            cost: total_cost,
            complementarity_violation: violation,
            iterations: solution.stats.iterations,
            status: if over {
                plan_status::OVER_BUDGET
            } else {
                plan_status::SOLVED
            },
            phase,
            goal,
            clipped,
            solve_time: start.elapsed(),
            nx,
            m,
        })
    }
}

/// The ADMM penalty G (on λ and η only) and projection weights U over one stage's
/// z = [x; λ; u; η].
fn admm_weights(
    nx: usize,
    m: usize,
    nu: usize,
    admm_weight: f64,
    projection_weight: f64,
) -> (DVector<f64>, DVector<f64>) {
    let nz = nx + 2 * m + nu;
    let mut g = DVector::zeros(nz);
    let mut u = DVector::from_element(nz, 1.0);
    for j in 0..m {
        g[nx + j] = admm_weight;
        g[nx + m + nu + j] = admm_weight;
        u[nx + m + nu + j] = projection_weight;
    }
    (g, u)
}

/// Writes a plan's knots, modes and statistics into a block (the header, the first knot's
/// time and `solve_ns` are the caller's).
pub fn write_plan(r: &PlanResult, p: &mut Plan) {
    let knots = r.positions.len().min(MAX_HORIZON);
    p.knot_count = knots as u64;
    p.knot_dt_ns = (r.dt * 1e9).round() as i64;
    for k in 0..knots {
        p.ee_position[3 * k..3 * k + 3].copy_from_slice(&r.positions[k]);
        p.ee_velocity[3 * k..3 * k + 3].copy_from_slice(&r.velocities[k]);
        p.ee_force[3 * k..3 * k + 3].copy_from_slice(&r.forces[k]);
    }
    p.contact_count = r.contacts.len() as u64;
    p.plastic_count = r.plastic_count as u64;
    for (k, (cm, pm)) in r.contact_modes.iter().zip(&r.plastic_modes).enumerate() {
        if k >= MAX_HORIZON {
            break;
        }
        p.contact_modes[k * MODE_WORDS..(k + 1) * MODE_WORDS].copy_from_slice(cm);
        p.plastic_modes[k * MODE_WORDS..(k + 1) * MODE_WORDS].copy_from_slice(pm);
    }
    p.contacts_kept = kept_mask(&r.contacts);
    p.stiffness = [0.0; 6];
    p.damping = [0.0; 6];
    p.cost = r.cost;
    p.complementarity_violation = r.complementarity_violation;
    p.iterations = r.iterations as u64;
    p.status = r.status;
    p.phase = r.phase;
}
