//! One planning cycle: the newest estimate and robot state → the model state ([`NetworkModel`])
//! → the candidate EE states ([`crate::candidates`]) → C3+ from each, in parallel
//! ([`SolverPool`], [`crate::local`]) → the mode machine's choice ([`ModeMachine`]) → the
//! plan: C3+'s knots from the current state, or a repositioning move, with the mode, its
//! reason and every candidate's compared cost. No I/O: the bus loop (`src/main.rs`),
//! `knead replay` and `knead bench closed-loop` drive it.
//!
//! Safety envelope (the only logic besides the mode machine): knot positions are kept inside
//! the bridge's workspace box, planned forces within `force_limit` per axis (clipped and
//! flagged).

use std::sync::Arc;
use std::time::{Duration, Instant};

use knead_blocks::{
    Plan,
    capacity::{MAX_CANDIDATES, MAX_HORIZON, MODE_WORDS},
    plan::{plan_mode, plan_phase, plan_reason, plan_status},
};
use knead_model::{
    Scene,
    scene_task::{LatencyCompensation, Task},
    world::ContactSet,
};

use crate::candidates::{Candidate, CandidateKind, SampleSpace, draw_samples};
use crate::latency::StartPredictor;
use crate::local::{LocalPlan, LocalSettings};
use crate::modes::{Mode, ModeMachine, ModeSettings, Observation};
use crate::network_model::NetworkModel;
use crate::pool::{Cycle, SolverPool};
use crate::prune::{PruneSettings, kept_mask};
use crate::task_cost::TaskCost;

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
    /// A candidate other than the first was not planned: what it would take (linearisation
    /// and rollouts, as the solver last measured them) no longer fit before the deadline.
    #[error("skipped: it would not finish before the cycle's deadline")]
    Skipped,
}

/// How long a solve may run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// `admm_iter` iterations, whatever they take (lockstep: deterministic).
    Iterations,
    /// A wall-clock budget for the whole cycle; over it the best iterates are used, flagged.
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
    /// The latency the plan's first knot will be stamped with (s): knot 0 is at
    /// `time + latency` (moves are placed on that clock).
    pub latency: f64,
}

/// One plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanResult {
    /// Knot positions of the EE (N + 1), `dt` apart.
    pub positions: Vec<[f64; 3]>,
    /// Knot velocities.
    pub velocities: Vec<[f64; 3]>,
    /// Knot forces (the last repeats u_{N−1}); zero for moves.
    pub forces: Vec<[f64; 3]>,
    /// Knot spacing (s).
    pub dt: f64,
    /// Per knot k < N: contact j touches (λ_n > 0), bit j in the kept set's order.
    pub contact_modes: Vec<[u64; MODE_WORDS]>,
    /// Per knot k < N: plastic joint j slides (γ > 0).
    pub plastic_modes: Vec<[u64; MODE_WORDS]>,
    /// The contacts modelled (candidate 0's).
    pub contacts: ContactSet,
    /// Plastic joints modelled.
    pub plastic_count: usize,
    /// The plan's cost (the rollout's, for C3 plans).
    pub cost: f64,
    /// max_j |min(λ_j, η_j)| at the first knot of C3+'s plan (candidate 0).
    pub complementarity_violation: f64,
    /// ADMM iterations run (candidate 0).
    pub iterations: usize,
    /// plan_status::SOLVED or OVER_BUDGET.
    pub status: u64,
    /// plan_phase code.
    pub phase: u64,
    /// plan_mode code.
    pub mode: u64,
    /// plan_reason code.
    pub mode_reason: u64,
    /// The candidates' EE positions.
    pub candidates: Vec<[f64; 3]>,
    /// Their compared costs (idle cost − score: lower is better; NaN where the plan failed).
    pub candidate_costs: Vec<f64>,
    /// The candidate acted from or moved to.
    pub chosen: usize,
    /// The repositioning target (the EE position otherwise).
    pub target: [f64; 3],
    /// A planned force was clipped to `force_limit`.
    pub clipped: bool,
    /// Measured time of the whole cycle.
    pub solve_time: Duration,
    /// The state C3+ started from (vertex positions, then the EE): the measured one, or its
    /// prediction at the first knot's time (see [`crate::latency`]).
    pub start: Vec<f64>,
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
    /// Of which cut short by the deadline (ADMM stopped early, or candidates skipped).
    pub over_budget: u64,
    /// Of which with a clipped force.
    pub clipped: u64,
    /// Plans refused: QP failures.
    pub qp_failures: u64,
    /// Plans refused: bad model state.
    pub model_failures: u64,
    /// Candidates whose plan failed (the cycle went on without them).
    pub failed_candidates: u64,
    /// Candidates not planned because they would not finish before the deadline (a slow
    /// cycle plans fewer candidates rather than publishing late); not in `failed_candidates`.
    pub skipped_candidates: u64,
    /// Cycles per mode (C3, reposition, retreat, done).
    pub modes: [u64; 4],
    /// Cycles whose latency prediction failed (they started from the measured state).
    pub prediction_failures: u64,
}

/// The planner of one scene.
pub struct Planner {
    scene: Scene,
    model: NetworkModel,
    cost: TaskCost,
    local: LocalSettings,
    space: SampleSpace,
    joints: Vec<(usize, usize)>,
    samples: usize,
    seed: u64,
    cycle: u64,
    pool: SolverPool,
    modes: ModeMachine,
    acted: bool,
    counters: PlannerCounters,
    prediction: Vec<f64>,
    last_plans: Vec<Result<LocalPlan, PlanError>>,
    last_candidates: Vec<Candidate>,
    predictor: StartPredictor,
    compensation: LatencyCompensation,
}

impl Planner {
    /// The planner of `scene` (which must have a `[task]`).
    pub fn new(scene: &Scene) -> Result<Self, PlanError> {
        let task: Task = scene
            .task
            .clone()
            .ok_or_else(|| PlanError::NoTask(scene.path.display().to_string()))?;
        let world = &scene.world;
        let p = &scene.spec.planner;
        let cost = TaskCost::new(&task, world);
        let zmin = world
            .network
            .vertices
            .iter()
            .map(|v| v[2])
            .fold(f64::MAX, f64::min);
        let bottom = world
            .network
            .vertices
            .iter()
            .filter(|v| v[2] <= zmin + 1e-9)
            .count();
        let b = &scene.spec.bridge;
        let r = world.ee_radius;
        Ok(Planner {
            model: NetworkModel::new(world),
            local: LocalSettings {
                horizon: p.horizon,
                admm_iter: p.admm_iter,
                rho_scale: p.rho_scale,
                admm_weight: p.admm_weight,
                projection_weight: p.projection_weight,
                prune: PruneSettings {
                    ee_contacts: p.ee_contacts,
                    table_contacts: p.table_contacts.unwrap_or(bottom),
                    plastic_joints: p.plastic_joints,
                },
                dough_inertia: p.dough_inertia,
            },
            space: SampleSpace {
                radius: r,
                gap: p.sample_gap,
                jitter: p.sample_jitter,
                table: world.table_height,
                workspace_min: std::array::from_fn(|k| b.workspace_min[k] + 0.001),
                workspace_max: std::array::from_fn(|k| b.workspace_max[k] - 0.001),
            },
            joints: world.network.joints.iter().map(|j| (j.a, j.b)).collect(),
            samples: p.samples,
            seed: p.seed,
            cycle: 0,
            pool: SolverPool::new(p.threads),
            modes: ModeMachine::new(ModeSettings::of_scene(scene)),
            acted: false,
            counters: PlannerCounters::default(),
            prediction: Vec::new(),
            last_plans: Vec::new(),
            last_candidates: Vec::new(),
            predictor: StartPredictor::new(),
            compensation: p.latency_compensation,
            cost,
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

    /// The mode machine (its events are the mode log).
    pub fn modes(&self) -> &ModeMachine {
        &self.modes
    }

    /// The network model (re-based on the first estimate).
    pub fn model(&self) -> &NetworkModel {
        &self.model
    }

    /// The task's cost and condition.
    pub fn task_cost(&self) -> &TaskCost {
        &self.cost
    }

    /// The last cycle's candidates and their plans.
    pub fn last_cycle(&self) -> (&[Candidate], &[Result<LocalPlan, PlanError>]) {
        (&self.last_candidates, &self.last_plans)
    }

    /// The last C3 plan's predicted vertex positions at the end of its horizon, for scoring
    /// the model against the truth (None while moving: the knots then are not C3+'s).
    pub fn last_prediction(&self) -> Option<&[f64]> {
        (!self.prediction.is_empty()).then_some(&self.prediction[..])
    }

    /// Overrides the number of samples (benchmarks compare with and without).
    pub fn set_samples(&mut self, samples: usize) {
        self.samples = samples.min(MAX_CANDIDATES - 2);
    }

    /// Forgets everything carried between plans (a scene-time reset).
    pub fn reset(&mut self) {
        self.model.reset();
        self.modes.reset();
        self.acted = false;
        self.cycle = 0;
        self.prediction.clear();
        self.predictor.reset();
    }

    /// Sets what is predicted over the latency (the scene's `planner.latency_compensation`;
    /// the closed-loop bench compares them).
    pub fn set_latency_compensation(&mut self, mode: LatencyCompensation) {
        self.compensation = mode;
    }

    /// What each candidate's LCS models (from the scene's `[planner]`).
    pub fn prune_settings(&self) -> &PruneSettings {
        &self.local.prune
    }

    /// Where the last plan commands the EE at scene time `t_ns`, as the bridge samples it.
    pub fn commanded(&self, t_ns: i64) -> Option<([f64; 3], [f64; 3])> {
        self.predictor.commanded(t_ns)
    }

    /// The candidates of this cycle.
    /// The candidates of this cycle: what the mode machine can choose from. Acting (and
    /// before the first cycle, and when done): the EE where it is, then the samples. Moving:
    /// the move's target first (where the EE is matters only as the start of a move, and its
    /// plan would not be followed), then the samples. Retreating: the EE alone.
    fn candidates(&self, input: &PlanInput<'_>) -> Vec<Candidate> {
        let current = Candidate {
            position: input.ee,
            velocity: input.ee_velocity,
            kind: CandidateKind::Current,
        };
        let mut out = match (self.modes.mode(), self.modes.target()) {
            (Some(Mode::Retreat { .. }), _) => return vec![current],
            (_, Some(t)) => vec![Candidate {
                position: t,
                velocity: [0.0; 3],
                kind: CandidateKind::Target,
            }],
            _ => vec![current],
        };
        if self.samples > 0 {
            out.extend(draw_samples(
                &self.cost,
                &self.joints,
                &self.model.world().network.surface,
                input.vertices,
                &self.space,
                self.samples,
                self.seed,
                self.cycle,
            ));
        } else if self.modes.mode().is_none() {
            // No sampling: the first approach goes just above the top of the dough's centre.
            let top = &self.cost.top;
            let c = crate::task_cost::centroid(input.vertices);
            let z = top
                .iter()
                .map(|&i| input.vertices[3 * i + 2])
                .fold(f64::MIN, f64::max);
            out.push(Candidate {
                position: [c[0], c[1], z + self.space.radius + self.space.gap],
                velocity: [0.0; 3],
                kind: CandidateKind::Sample,
            });
        }
        out.truncate(MAX_CANDIDATES);
        out
    }

    /// C3+ from each candidate of the model state `state`, on the pool.
    fn solve_candidates(
        &mut self,
        state: &knead_model::State,
        candidates: &[Candidate],
        deadline: Option<Instant>,
        goal: Option<([f64; 3], f64)>,
    ) -> Vec<Result<LocalPlan, PlanError>> {
        let n = self.model.world().vertices();
        let states = candidates
            .iter()
            .map(|c| {
                let mut s = state.clone();
                s.q[3 * n..3 * n + 3].copy_from_slice(&c.position);
                s.v[3 * n..3 * n + 3].copy_from_slice(&c.velocity);
                s
            })
            .collect();
        self.pool.solve_all(Arc::new(Cycle {
            world: self.model.world().clone(),
            states,
            cost: self.cost.clone(),
            settings: self.local.clone(),
            deadline,
            goal,
        }))
    }

    /// Plans from given candidates without acting on them (no mode change): what a cycle
    /// would compare, for inspection and tests. The estimate still re-bases the network and
    /// advances the slips, as a cycle's does.
    pub fn evaluate(
        &mut self,
        input: &PlanInput<'_>,
        candidates: &[Candidate],
    ) -> Result<Vec<Result<LocalPlan, PlanError>>, PlanError> {
        let state = self.model.observe(input)?;
        Ok(self.solve_candidates(&state, candidates, None, None))
    }

    /// Makes one plan.
    pub fn plan(&mut self, input: &PlanInput<'_>, budget: Budget) -> Result<PlanResult, PlanError> {
        self.plan_inner(input, budget, None)
    }

    /// C3+ from the current state only, its cost pulled toward an EE `goal` with `weight`
    /// (1/m²), the mode machine bypassed: the bench's scripted baseline, which tracks a
    /// hand-written carrot. Never used by the planner itself.
    pub fn track(
        &mut self,
        input: &PlanInput<'_>,
        budget: Budget,
        goal: [f64; 3],
        weight: f64,
    ) -> Result<PlanResult, PlanError> {
        self.plan_inner(input, budget, Some((goal, weight)))
    }

    fn plan_inner(
        &mut self,
        input: &PlanInput<'_>,
        budget: Budget,
        goal: Option<([f64; 3], f64)>,
    ) -> Result<PlanResult, PlanError> {
        let start = Instant::now();
        let measured = self.model.observe(input).inspect_err(|_| {
            self.counters.model_failures += 1;
        })?;
        let time_ns = (input.time * 1e9).round() as i64;
        let latency_ns = (input.latency * 1e9).round() as i64;
        let state = if self.compensation != LatencyCompensation::Off {
            let world = self.model.world();
            let network = self.compensation == LatencyCompensation::Full;
            self.predictor
                .predict(
                    world,
                    &self.local.prune,
                    &measured,
                    time_ns,
                    input.latency,
                    network,
                )
                .unwrap_or_else(|_| {
                    self.counters.prediction_failures += 1;
                    measured.clone()
                })
        } else {
            measured
        };
        // From here on the cycle sees the start state: the prediction at the first knot.
        let n = self.model.world().vertices();
        let predicted = PlanInput {
            time: input.time,
            vertices: &state.q[..3 * n],
            vertex_velocities: &state.v[..3 * n],
            ee: std::array::from_fn(|k| state.q[3 * n + k]),
            ee_velocity: std::array::from_fn(|k| state.v[3 * n + k]),
            latency: input.latency,
        };
        let input = &predicted;
        let candidates = if goal.is_some() {
            vec![Candidate {
                position: input.ee,
                velocity: input.ee_velocity,
                kind: CandidateKind::Current,
            }]
        } else {
            self.candidates(input)
        };
        let deadline = match budget {
            Budget::Iterations => None,
            Budget::Wall(d) => Some(start + d),
        };
        let plans = self.solve_candidates(&state, &candidates, deadline, goal);
        self.cycle += 1;
        let skipped = plans
            .iter()
            .filter(|p| matches!(p, Err(PlanError::Skipped)))
            .count();
        let failed = plans.iter().filter(|p| p.is_err()).count();
        self.counters.failed_candidates += (failed - skipped) as u64;
        self.counters.skipped_candidates += skipped as u64;
        if failed == plans.len() {
            let e = plans
                .into_iter()
                .next()
                .expect("one candidate")
                .unwrap_err();
            match e {
                PlanError::Model(_) | PlanError::Lcs(_) => self.counters.model_failures += 1,
                _ => self.counters.qp_failures += 1,
            }
            return Err(e);
        }
        let gains: Vec<Option<f64>> = plans
            .iter()
            .map(|p| p.as_ref().ok().map(LocalPlan::gain))
            .collect();
        let idle = plans
            .iter()
            .find_map(|p| p.as_ref().ok().map(|p| p.idle_cost))
            .unwrap_or(0.0);
        let first_knot = input.time + input.latency;
        let decision = if goal.is_some() {
            crate::modes::Decision {
                mode: plan_mode::C3,
                reason: plan_reason::KEPT,
                chosen: 0,
                score_of_chosen: gains[0].unwrap_or(f64::NAN),
            }
        } else {
            self.modes.decide(&Observation {
                time: input.time,
                first_knot,
                ee: input.ee,
                vertices: input.vertices,
                task_error: self.cost.error(input.vertices),
                task_holds: self.cost.holds(input.vertices),
                candidates: &candidates,
                gains: &gains,
                idle_cost: idle,
            })
        };
        let p = &self.scene.spec.planner;
        let dt = self.model.world().dt;
        let horizon = self.local.horizon;
        let base = plans[0].as_ref().ok();
        let (mut positions, velocities, mut forces, contact_modes, plastic_modes, cost) =
            if decision.mode == plan_mode::C3 {
                let Some(lp) = base else {
                    self.counters.qp_failures += 1;
                    return Err(plans[0].clone().unwrap_err());
                };
                (
                    lp.positions.clone(),
                    lp.velocities.clone(),
                    lp.forces.clone(),
                    lp.contact_modes.clone(),
                    lp.plastic_modes.clone(),
                    lp.cost,
                )
            } else {
                let hold = |_t: f64| (self.scene.ee_start, [0.0; 3]);
                let (mut ps, mut vs) = (Vec::new(), Vec::new());
                for k in 0..=horizon {
                    let t = first_knot + k as f64 * dt;
                    let (pk, vk) = match self.modes.mode() {
                        Some(Mode::Reposition { path }) | Some(Mode::Retreat { path }) => {
                            path.at(t)
                        }
                        _ => hold(t),
                    };
                    ps.push(pk);
                    vs.push(vk);
                }
                (
                    ps,
                    vs,
                    vec![[0.0; 3]; horizon + 1],
                    vec![[0u64; MODE_WORDS]; horizon],
                    vec![[0u64; MODE_WORDS]; horizon],
                    base.map_or(0.0, |b| b.cost),
                )
            };
        // The safety envelope.
        let (lo, hi) = (self.space.workspace_min, self.space.workspace_max);
        for pk in &mut positions {
            for k in 0..3 {
                pk[k] = pk[k].clamp(lo[k], hi[k]);
            }
        }
        let mut clipped = false;
        for f in &mut forces {
            for fi in f.iter_mut() {
                if fi.abs() > p.force_limit {
                    *fi = fi.clamp(-p.force_limit, p.force_limit);
                    clipped = true;
                }
            }
        }
        if decision.mode == plan_mode::C3 {
            self.acted = true;
            self.prediction = base.map(|b| b.terminal.clone()).unwrap_or_default();
        } else {
            self.prediction.clear();
        }
        let phase = match decision.mode {
            plan_mode::REPOSITION if !self.acted => plan_phase::APPROACH,
            plan_mode::RETREAT => plan_phase::RETREAT,
            plan_mode::DONE => plan_phase::DONE,
            _ => plan_phase::ACT,
        };
        // Cut short by the deadline: fewer ADMM iterations, or fewer candidates.
        let over = skipped > 0
            || plans
                .iter()
                .any(|p| p.as_ref().is_ok_and(|p| p.over_budget));
        self.counters.plans += 1;
        self.counters.over_budget += u64::from(over);
        self.counters.clipped += u64::from(clipped);
        self.counters.modes[decision.mode as usize] += 1;
        let target = self.modes.target().unwrap_or(input.ee);
        let scores = self.modes.scores();
        let candidate_costs = (0..candidates.len())
            .map(|i| match scores.get(i) {
                Some(s) if s.is_finite() => idle - s,
                _ if goal.is_some() => plans[i].as_ref().map_or(f64::NAN, |p| p.rollout_cost),
                _ => f64::NAN,
            })
            .collect();
        let result = PlanResult {
            positions,
            velocities,
            forces,
            dt,
            contact_modes,
            plastic_modes,
            contacts: base
                .map(|b| b.selection.contacts.clone())
                .unwrap_or_default(),
            plastic_count: base.map_or(0, |b| b.plastic_joints.len()),
            cost,
            complementarity_violation: base.map_or(0.0, |b| b.violation),
            iterations: base.map_or(0, |b| b.iterations),
            status: if over {
                plan_status::OVER_BUDGET
            } else {
                plan_status::SOLVED
            },
            phase,
            mode: decision.mode,
            mode_reason: decision.reason,
            candidates: candidates.iter().map(|c| c.position).collect(),
            candidate_costs,
            chosen: decision.chosen,
            target,
            clipped,
            solve_time: start.elapsed(),
            start: state.q.clone(),
            nx: base.map_or(0, |b| b.nx),
            m: base.map_or(0, |b| b.m),
        };
        self.predictor.published(&result, time_ns + latency_ns);
        self.last_candidates = candidates;
        self.last_plans = plans;
        Ok(result)
    }
}

/// Writes a plan's knots, modes, candidates and statistics into a block (the header, the
/// first knot's time and `solve_ns` are the caller's).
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
    p.mode = r.mode;
    p.mode_reason = r.mode_reason;
    // Candidates whose plan failed are left out (their cost is unknown).
    let mut c = 0;
    let mut chosen = 0;
    for (i, (pos, cost)) in r.candidates.iter().zip(&r.candidate_costs).enumerate() {
        if c == MAX_CANDIDATES || !cost.is_finite() {
            continue;
        }
        if i == r.chosen {
            chosen = c;
        }
        p.candidate_positions[3 * c..3 * c + 3].copy_from_slice(pos);
        p.candidate_costs[c] = *cost;
        c += 1;
    }
    p.candidate_count = c as u64;
    p.chosen_candidate = chosen as u64;
    p.target_position = r.target;
}
