//! One candidate's plan: the network around the candidate's EE state → the modelled
//! contacts and plastic joints ([`crate::prune`]) → the step linearised there (the same
//! stage at every knot; quasi-static unless `dough_inertia`) → the task's cost → C3+ →
//! the plan's inputs rolled out on the LCS itself, each step's contacts from its LCP.
//!
//! The rollout is what the candidates are compared on: C3+'s own plan may still violate
//! complementarity a little (three ADMM iterations), its rollout cannot. Its task cost over
//! knots 1..N, against doing nothing (the rollout with no EE force from the EE at rest, which
//! carries what the dough does by itself, e.g. settle under its weight), is the candidate's
//! predicted **gain**. The knots are the rollout's too — positions and velocities the model
//! reaches under the planned forces, contacts included — so, if the model is right, the
//! bridge's impedance terms vanish and the robot applies exactly the planned force. Should
//! a rollout step's LCP find no solution, the knots fall back to C3+'s own and the plan
//! says so.
//!
//! A [`LocalSolver`] keeps its C3+ controller (and its Riccati workspace) between jobs: a
//! scene's candidates all have the same n_x and m, so the buffers are sized once. It never
//! warm-starts one job from another, so a result does not depend on which solver (or
//! thread) ran it — except under a wall-clock deadline, where the times a solver measured
//! on its earlier jobs decide how soon its ADMM stops and whether a job is skipped.

use std::time::{Duration, Instant};

use knead_blocks::capacity::MODE_WORDS;
use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, LcsStepper, Projection, QpPath};
use knead_model::lcs::{StateLayout, linearize_in};
use knead_model::{State, World};
use nalgebra::DVector;

use crate::planner::PlanError;
use crate::prune::{PruneSettings, Selection, select};
use crate::task_cost::TaskCost;

/// How every candidate is planned (from the scene's `[planner]`).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalSettings {
    /// Knots N.
    pub horizon: usize,
    /// ADMM iterations.
    pub admm_iter: usize,
    /// Growth of G per iteration.
    pub rho_scale: f64,
    /// G on λ and η.
    pub admm_weight: f64,
    /// U on η (λ: 1).
    pub projection_weight: f64,
    /// What the LCS models.
    pub prune: PruneSettings,
    /// Carry the dough's velocities.
    pub dough_inertia: bool,
}

/// One job: a model state whose EE is the candidate's.
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    /// The planner's (re-based) world.
    pub world: &'a World,
    /// The model state, EE set to the candidate.
    pub state: &'a State,
    /// The task's cost.
    pub cost: &'a TaskCost,
    /// Settings.
    pub settings: &'a LocalSettings,
    /// The cycle's deadline: ADMM stops early enough for the rollouts to end by it (the best
    /// iterate so far is planned).
    pub deadline: Option<Instant>,
    /// Whether the job may be skipped ([`PlanError::Skipped`]) when it would not finish
    /// before `deadline`: every candidate but the first (the EE where it is), which is
    /// always planned.
    pub skippable: bool,
    /// An EE goal and its weight (the bench's scripted baseline only).
    pub goal: Option<([f64; 3], f64)>,
}

/// One candidate's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalPlan {
    /// EE knot positions (N + 1), the first the candidate's.
    pub positions: Vec<[f64; 3]>,
    /// EE knot velocities.
    pub velocities: Vec<[f64; 3]>,
    /// EE forces per knot (the last repeats u_{N−1}).
    pub forces: Vec<[f64; 3]>,
    /// Per knot k < N: contact j touches (λ_n > 0), bit j in the selection's order.
    pub contact_modes: Vec<[u64; MODE_WORDS]>,
    /// Per knot k < N: plastic joint j slides (γ > 0), in `plastic_joints` order.
    pub plastic_modes: Vec<[u64; MODE_WORDS]>,
    /// What the LCS modelled.
    pub selection: Selection,
    /// The network's joints in the LCP's plastic order (kept series joints, sliders, …).
    pub plastic_joints: Vec<usize>,
    /// Task cost of the rollout over knots 1..N (Q_N at knot N).
    pub rollout_cost: f64,
    /// Task cost over knots 1..N of the rollout with no EE force: doing nothing.
    pub idle_cost: f64,
    /// The rollout's whole cost (task, velocities, forces).
    pub cost: f64,
    /// max_j |min(λ_j, η_j)| of C3+'s plan at knot 0.
    pub violation: f64,
    /// ADMM iterations run.
    pub iterations: usize,
    /// A deadline stopped the iterations.
    pub over_budget: bool,
    /// Every rollout step's LCP solved (else the knots are C3+'s).
    pub rollout_ok: bool,
    /// n_x.
    pub nx: usize,
    /// m.
    pub m: usize,
    /// The rollout's vertex positions at knot N (3 per vertex): the model's prediction.
    pub terminal: Vec<f64>,
}

impl LocalPlan {
    /// The predicted gain over doing nothing.
    pub fn gain(&self) -> f64 {
        self.idle_cost - self.rollout_cost
    }
}

/// A C3+ controller kept between jobs.
#[derive(Default)]
pub struct LocalSolver {
    c3: Option<C3Plus>,
    /// The rollouts' LCP solver, kept between steps and jobs (re-made when m changes).
    stepper: Option<LcsStepper>,
    /// How long a job's work outside ADMM took (linearisation, rollouts), and its rollouts
    /// alone: peaks held, decaying by a tenth a job. Only a wall-clock deadline reads them
    /// (a lockstep plan never depends on them).
    fixed_time: StageTime,
    rollout_time: StageTime,
    /// One ADMM iteration (with its QP): the least a job that runs does inside ADMM.
    iteration_time: StageTime,
}

const MODE_THRESHOLD: f64 = 1e-9;

/// A stage's duration as a deadline should plan for it: a new peak at once; a shorter time
/// moves it a tenth of the way down (one fast job does not make the next look cheap).
#[derive(Debug, Default, Clone, Copy)]
struct StageTime(Duration);

impl StageTime {
    fn record(&mut self, took: Duration) {
        self.0 = if took >= self.0 {
            took
        } else {
            self.0 - (self.0 - took) / 10
        };
    }

    /// A tenth of the way down to zero: a job that did not run, so measured nothing.
    fn relax(&mut self) {
        self.0 -= self.0 / 10;
    }

    fn get(self) -> Duration {
        self.0
    }
}

impl LocalSolver {
    /// A solver (its controller is built on the first job).
    pub fn new() -> Self {
        LocalSolver {
            c3: None,
            stepper: None,
            fixed_time: StageTime::default(),
            rollout_time: StageTime::default(),
            iteration_time: StageTime::default(),
        }
    }

    /// Plans one job.
    pub fn solve(&mut self, job: &Job<'_>) -> Result<LocalPlan, PlanError> {
        let started = Instant::now();
        if let Some(deadline) = job.deadline
            && job.skippable
            && started + self.fixed_time.get() + self.iteration_time.get() >= deadline
        {
            // A skip measures nothing: the estimates relax instead, so one long stall
            // cannot keep a solver skipping for ever (a worker thread gets no first
            // candidate, which always runs).
            self.fixed_time.relax();
            self.iteration_time.relax();
            return Err(PlanError::Skipped);
        }
        let s = job.settings;
        let CandidateLcs {
            world,
            state: _,
            layout,
            selection: sel,
            lcs,
            cost,
            x0,
        } = candidate_lcs(job)?;
        let (nx, m, nu) = (lcs.nx(), lcs.nlambda(), lcs.nu());
        let c3 = match &mut self.c3 {
            Some(c3)
                if c3.lcs.nx() == nx && c3.lcs.nlambda() == m && c3.lcs.horizon() == s.horizon =>
            {
                c3.replace_lcs(lcs.clone(), false);
                c3.cost = cost.clone();
                c3
            }
            slot => {
                let (g, u) = admm_weights(nx, m, nu, s.admm_weight, s.projection_weight);
                slot.insert(C3Plus::new(
                    lcs.clone(),
                    cost.clone(),
                    Bounds::default(),
                    g,
                    u,
                    C3Settings {
                        admm_iter: s.admm_iter,
                        rho_scale: s.rho_scale,
                        warm_start: false,
                        qp: QpPath::Riccati,
                        projection: Projection::C3Plus,
                        scale_lcs: true,
                        linalg: knead_c3::Linalg::default(),
                        stage_solve: knead_c3::StageSolve::default(),
                    },
                ))
            }
        };
        // ADMM ends early enough for this job's rollouts to finish by the deadline.
        let admm_deadline = job
            .deadline
            .map(|d| d - self.rollout_time.get().min(d - started));
        let admm_start = Instant::now();
        let plan = c3
            .solve_until(&x0, admm_deadline)
            .map_err(|e| PlanError::Qp(e.status))?;
        let admm_end = Instant::now();
        self.iteration_time
            .record((admm_end - admm_start) / plan.stats.iterations.max(1) as u32);
        let violation = c3.complementarity_violation(0, &plan.z[0]);
        if self.stepper.as_ref().is_none_or(|st| st.nlambda() != m) {
            self.stepper = LcsStepper::new(m);
        }
        let stepper = self
            .stepper
            .as_mut()
            .ok_or_else(|| PlanError::Qp(format!("no LCP solver for m = {m}")))?;
        // Roll the planned inputs out on the LCS.
        let n = world.vertices();
        let horizon = s.horizon;
        let mut xs = vec![x0.clone()];
        let mut lambdas = Vec::with_capacity(horizon);
        let mut rollout_ok = true;
        for k in 0..horizon {
            let u = plan.z[k].rows(nx + m, nu).clone_owned();
            match stepper.step(&lcs, k, &xs[k], &u) {
                Some((next, lambda)) => {
                    xs.push(next);
                    lambdas.push(lambda);
                }
                None => {
                    rollout_ok = false;
                    break;
                }
            }
        }
        if !rollout_ok {
            xs = (0..horizon)
                .map(|k| plan.z[k].rows(0, nx).clone_owned())
                .chain(std::iter::once(plan.x_terminal.clone()))
                .collect();
            lambdas = (0..horizon)
                .map(|k| plan.z[k].rows(nx, m).clone_owned())
                .collect();
        }
        let ee_v = |x: &DVector<f64>, k: usize| {
            layout
                .velocity(3 * n + k)
                .map(|i| x[i])
                .expect("the EE's velocity is always a state")
        };
        let mut positions = Vec::with_capacity(horizon + 1);
        let mut velocities = Vec::with_capacity(horizon + 1);
        let mut forces = Vec::with_capacity(horizon + 1);
        let mut total = 0.0;
        let mut rollout_cost = 0.0;
        for (k, x) in xs.iter().enumerate() {
            positions.push([x[3 * n], x[3 * n + 1], x[3 * n + 2]]);
            velocities.push([ee_v(x, 0), ee_v(x, 1), ee_v(x, 2)]);
            let u = plan.z[k.min(horizon - 1)].rows(nx + m, nu);
            forces.push([u[0], u[1], u[2]]);
            total += stage_cost(&cost, x, k == horizon);
            if k > 0 {
                rollout_cost += job.cost.task_part(&cost, x, n, k == horizon);
            }
            if k < horizon {
                total += (u.transpose() * &cost.r * u)[(0, 0)];
            }
        }
        // Doing nothing: the same LCS rolled out with u = 0 from the EE at rest where it is
        // (a coasting EE would "press" by its momentum and make every plan that brakes look
        // worse than nothing). With C3+'s own states where an LCP fails, as for the plan.
        let mut idle_cost = 0.0;
        let zero = DVector::zeros(nu);
        let mut x = x0.clone();
        for k in 0..3 {
            if let Some(i) = layout.velocity(3 * n + k) {
                x[i] = 0.0;
            }
        }
        for k in 0..horizon {
            x = match stepper.step(&lcs, k, &x, &zero) {
                Some((next, _)) => next,
                None => {
                    idle_cost = (0..horizon)
                        .map(|j| job.cost.task_part(&cost, &x0, n, j + 1 == horizon))
                        .sum();
                    break;
                }
            };
            idle_cost += job.cost.task_part(&cost, &x, n, k + 1 == horizon);
        }
        let done = Instant::now();
        self.rollout_time.record(done - admm_end);
        self.fixed_time
            .record((admm_start - started) + (done - admm_end));
        let nc = sel.contacts.len();
        let nf = world.friction_directions;
        let plastic_joints = world.network.plastic_joints();
        let np = plastic_joints.len();
        let gamma0 = nc * (nf + 2) + 2 * np;
        let mut contact_modes = Vec::with_capacity(horizon);
        let mut plastic_modes = Vec::with_capacity(horizon);
        for lambda in &lambdas {
            let mut cm = [0u64; MODE_WORDS];
            for c in 0..nc.min(64 * MODE_WORDS) {
                if lambda[nc * nf + c] > MODE_THRESHOLD {
                    cm[c / 64] |= 1 << (c % 64);
                }
            }
            let mut pm = [0u64; MODE_WORDS];
            for j in 0..np.min(64 * MODE_WORDS) {
                if lambda[gamma0 + j] > MODE_THRESHOLD {
                    pm[j / 64] |= 1 << (j % 64);
                }
            }
            contact_modes.push(cm);
            plastic_modes.push(pm);
        }
        let terminal = xs[horizon].rows(0, 3 * n).iter().copied().collect();
        let finite = positions
            .iter()
            .chain(&velocities)
            .chain(&forces)
            .all(|v| v.iter().all(|x| x.is_finite()));
        if !finite || !total.is_finite() || !rollout_cost.is_finite() {
            return Err(PlanError::Qp("the plan is not finite".into()));
        }
        Ok(LocalPlan {
            positions,
            velocities,
            forces,
            contact_modes,
            plastic_modes,
            selection: sel,
            plastic_joints,
            rollout_cost,
            idle_cost,
            cost: total,
            violation,
            iterations: plan.stats.iterations,
            over_budget: plan.stats.over_budget,
            rollout_ok,
            nx,
            m,
            terminal,
        })
    }
}

/// The LCS one candidate is planned on, and what it was built from.
#[derive(Debug, Clone)]
pub struct CandidateLcs {
    /// The world with the unmodelled joints frozen.
    pub world: World,
    /// The state in that world (the kept joints' slips).
    pub state: State,
    /// The state layout.
    pub layout: StateLayout,
    /// What is modelled.
    pub selection: Selection,
    /// The LCS (one stage repeated over the horizon).
    pub lcs: Lcs,
    /// The cost.
    pub cost: Cost,
    /// The initial state in the layout.
    pub x0: DVector<f64>,
}

/// Builds a job's LCS: selection, frozen joints, layout, linearisation, cost.
pub fn candidate_lcs(job: &Job<'_>) -> Result<CandidateLcs, PlanError> {
    let s = job.settings;
    let selection = select(job.world, &job.state.q, &s.prune);
    let (network, slips) = job.world.network.freeze_joints(
        |j| selection.plastic.binary_search(&j).is_ok(),
        &job.state.slip,
    );
    let world = World {
        network,
        ..job.world.clone()
    };
    let state = State {
        q: job.state.q.clone(),
        v: job.state.v.clone(),
        slip: slips,
    };
    let layout = if s.dough_inertia {
        StateLayout::full(&world, state.slip.len())
    } else {
        StateLayout::quasi_static(&world, state.slip.len())
    };
    let stage = linearize_in(&world, &state, &selection.contacts, &layout)
        .map_err(|e| PlanError::Model(e.to_string()))?;
    let lcs =
        Lcs::new(vec![stage; s.horizon], world.dt).map_err(|e| PlanError::Lcs(e.to_string()))?;
    let cost = job.cost.cost(&layout, &world, &state, job.goal);
    let x0 = layout.pack(&state);
    Ok(CandidateLcs {
        world,
        state,
        layout,
        selection,
        lcs,
        cost,
        x0,
    })
}

fn stage_cost(cost: &Cost, x: &DVector<f64>, terminal: bool) -> f64 {
    let q = if terminal { &cost.qn } else { &cost.q };
    let e = x - &cost.x_des;
    (0..e.len()).map(|i| q[(i, i)] * e[i] * e[i]).sum()
}

/// The ADMM penalty G (on λ and η only) and projection weights U over one stage's
/// z = [x; λ; u; η].
pub fn admm_weights(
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
