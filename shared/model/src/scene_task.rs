//! The scene's `[task]` and `[planner]` sections: what the planner is asked to do, how it is
//! scored, and how it plans (period, horizon, ADMM, sampling, model reduction, budget).
//!
//! ```toml
//! [task]
//! kind = "flatten"            # or "push"
//! target_height = 0.025       # flatten: height of the top surface (m above the table)
//! # target = [0.04, 0.0]      # push: the centroid's target on the table (m)
//! tolerance = 0.003           # flatten: p90 ≤ target + tol, max ≤ target + 2·tol (m)
//!
//! [planner]
//! period = 0.05               # s of scene time between plans
//! horizon = 3                 # knots of the model's dt (dynamics.dt)
//! admm_iter = 3
//! samples = 4                 # EE positions tried besides the current one, each cycle
//! ```
//!
//! Defaults are documented on each field. A target the stack cannot reach (below the table,
//! off the table's reach of the EE) is refused here, at load, with the field named.

use serde::Deserialize;

use crate::scene::{Check, SceneError, SceneSpec};

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskKind {
    /// Bring the top surface down to a height; the set must stay after the EE retreats.
    Flatten,
    /// Slide the block's centroid to a point on the table.
    Push,
}

impl TaskKind {
    /// The name used in scene files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Flatten => "flatten",
            TaskKind::Push => "push",
        }
    }
}

/// `[task]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// "flatten" or "push".
    pub kind: String,
    /// Flatten: target height of the top surface (m above the table's frame origin).
    #[serde(default)]
    pub target_height: Option<f64>,
    /// Push: target of the centroid on the table, [x, y] (m).
    #[serde(default)]
    pub target: Option<[f64; 2]>,
    /// Success tolerance (m); default 3 mm for flatten, 5 mm for push. The judge's flatten
    /// condition: column p90 ≤ target + tolerance and max ≤ target + 2·tolerance; push:
    /// centroid within tolerance of the target.
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// Cost weight on the task coordinates of the vertices (1/m²): flatten, every top
    /// vertex's height toward the target; push, every vertex's x, y toward its place with
    /// the centroid at the target. Default 400.
    #[serde(default = "d_vertex_weight")]
    pub vertex_weight: f64,
    /// Cost weight on velocities (s²/m²); default 1.
    #[serde(default = "d_velocity_weight")]
    pub velocity_weight: f64,
    /// Cost weight R on the EE force (1/N²); default 0.01.
    #[serde(default = "d_force_weight")]
    pub force_weight: f64,
    /// Q_N = this × Q: the state at the horizon's end weighs as much as that many knots.
    /// A plastic set outlasts the horizon, so where the dough ends up counts more than how
    /// it gets there; default 10.
    #[serde(default = "d_terminal_weight")]
    pub terminal_weight: f64,
}

fn d_vertex_weight() -> f64 {
    400.0
}
fn d_velocity_weight() -> f64 {
    1.0
}
fn d_force_weight() -> f64 {
    0.01
}
fn d_terminal_weight() -> f64 {
    10.0
}

/// A validated task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Which.
    pub kind: TaskKind,
    /// Flatten: target height (m); push: 0.
    pub target_height: f64,
    /// Push: centroid target [x, y] (m); flatten: unused.
    pub target: [f64; 2],
    /// Success tolerance (m).
    pub tolerance: f64,
    /// The raw section, weights and phase parameters included.
    pub spec: TaskSpec,
}

/// `[planner]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    /// Scene time between plans (s); default 0.05 (20 Hz).
    #[serde(default = "d_period")]
    pub period: f64,
    /// Knots of the horizon, each `dynamics.dt` apart; default 3 (with dt 0.1 s: 0.3 s,
    /// long enough to plan a descent into contact and a press).
    #[serde(default = "d_horizon")]
    pub horizon: usize,
    /// ADMM iterations per solve; default 3.
    #[serde(default = "d_admm")]
    pub admm_iter: usize,
    /// Growth of the ADMM penalty per iteration; default 3.
    #[serde(default = "d_rho")]
    pub rho_scale: f64,
    /// ADMM penalty G on λ and η; default 1.
    #[serde(default = "d_one")]
    pub admm_weight: f64,
    /// Projection weight U on η relative to λ; default 1.
    #[serde(default = "d_one")]
    pub projection_weight: f64,
    /// Wall-clock budget of one planning cycle (s); over it the best iterates are
    /// published, flagged. Under `--lockstep` the budget is `admm_iter` and this is the
    /// latency charged to the first knot instead of the measured one (so runs are
    /// deterministic). Default 0.05.
    #[serde(default = "d_budget")]
    pub budget: f64,
    /// EE positions sampled each cycle besides the current one (and, while repositioning,
    /// the current target), each solved by C3+; 0 plans from the current position only.
    /// Default 4.
    #[serde(default = "d_samples")]
    pub samples: usize,
    /// Threads solving the candidates (the planner's own included); default 2.
    #[serde(default = "d_threads")]
    pub threads: usize,
    /// Seed of the sample draw (each cycle's draw depends only on it and the cycle count,
    /// so a replay draws the same samples); default 1.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Carry the dough's velocities as states (else the dough starts every model step at
    /// rest: a quasi-static network, half the state); default false.
    #[serde(default)]
    pub dough_inertia: bool,
    /// EE–vertex contacts modelled: the vertices nearest the sphere; default 4.
    #[serde(default = "d_ee_contacts")]
    pub ee_contacts: usize,
    /// Vertex–table contacts modelled: the lowest vertices; default: the network's bottom
    /// layer at rest.
    #[serde(default)]
    pub table_contacts: Option<usize>,
    /// Plastic (series) joints modelled with their slip: those nearest the sphere; the
    /// others are frozen as springs at their slip. Default 16.
    #[serde(default = "d_plastic_joints")]
    pub plastic_joints: usize,
    /// Gap between the sphere and the dough at a sampled EE position (m); default 2 mm.
    #[serde(default = "d_sample_gap")]
    pub sample_gap: f64,
    /// Flatten: each sample is moved off its site by up to this distance (m), uniformly
    /// over a disc, so that over the cycles the samples cover the top surface between the
    /// sites — where the dough's rims and ridges stand, which the network's vertices only
    /// bound (each top vertex is its cell's highest point, not where that point is).
    /// Default 0 (samples on the sites).
    #[serde(default)]
    pub sample_jitter: f64,
    /// Speed of a repositioning move (m/s); default 0.15.
    #[serde(default = "d_reposition_speed")]
    pub reposition_speed: f64,
    /// Clearance above the dough's highest vertex for repositioning moves (m); default 15 mm.
    #[serde(default = "d_clearance")]
    pub clearance: f64,
    /// Hysteresis: a candidate replaces the current plan only when its predicted gain beats
    /// the current one's by this fraction; default 0.5.
    #[serde(default = "d_hysteresis")]
    pub hysteresis: f64,
    /// Cost of travel to a sample, per metre of the repositioning path, in the units of the
    /// predicted gain; default 0.05 (a 6 cm move costs about a tenth of what pressing one
    /// vertex of the default scene 12 mm down gains over the horizon).
    #[serde(default = "d_travel_cost")]
    pub travel_cost: f64,
    /// Stall detector: acting for this long (s) without the estimated task error falling by
    /// `stall_progress` (a fraction) forces a reposition; defaults 1.5 s and 0.05.
    #[serde(default = "d_stall_window")]
    pub stall_window: f64,
    /// See `stall_window`.
    #[serde(default = "d_stall_progress")]
    pub stall_progress: f64,
    /// The estimate must say the task holds for this long (s) before the EE retreats;
    /// default 0.5.
    #[serde(default = "d_hold_time")]
    pub hold_time: f64,
    /// Largest planned EE force per axis (N); larger values are clipped and flagged.
    #[serde(default = "d_force_limit")]
    pub force_limit: f64,
    /// An estimate older than this (s of scene time) against the newest robot state gets no
    /// plan; default 0.1.
    #[serde(default = "d_stale")]
    pub stale_estimate: f64,
    /// What of the start state C3+ plans from is predicted at the first knot's time, along
    /// the previous plan, rather than taken as measured; default `"ee"`.
    #[serde(default)]
    pub latency_compensation: LatencyCompensation,
}

/// `planner.latency_compensation`: what is predicted over the latency.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LatencyCompensation {
    /// Nothing: C3+ starts from the measured state.
    Off,
    /// The EE, moved by what the previous plan commands over the latency; the network as
    /// measured. The default: on the flatten scene it halves the EE's start error, while the
    /// network's own prediction over 15 ms is worse than the measurement.
    #[default]
    Ee,
    /// The EE, and the network moved by the model's response to that motion.
    Full,
}

fn d_period() -> f64 {
    0.05
}
fn d_horizon() -> usize {
    3
}
fn d_admm() -> usize {
    3
}
fn d_rho() -> f64 {
    3.0
}
fn d_one() -> f64 {
    1.0
}
fn d_budget() -> f64 {
    0.05
}
fn d_samples() -> usize {
    4
}
fn d_threads() -> usize {
    2
}
fn d_seed() -> u64 {
    1
}
fn d_ee_contacts() -> usize {
    4
}
fn d_plastic_joints() -> usize {
    16
}
fn d_sample_gap() -> f64 {
    0.002
}
fn d_reposition_speed() -> f64 {
    0.15
}
fn d_clearance() -> f64 {
    0.015
}
fn d_hysteresis() -> f64 {
    0.5
}
fn d_travel_cost() -> f64 {
    0.05
}
fn d_stall_window() -> f64 {
    1.5
}
fn d_stall_progress() -> f64 {
    0.05
}
fn d_hold_time() -> f64 {
    0.5
}
fn d_force_limit() -> f64 {
    20.0
}
fn d_stale() -> f64 {
    0.1
}

impl Default for PlannerSpec {
    fn default() -> Self {
        PlannerSpec {
            period: d_period(),
            horizon: d_horizon(),
            admm_iter: d_admm(),
            rho_scale: d_rho(),
            admm_weight: d_one(),
            projection_weight: d_one(),
            budget: d_budget(),
            samples: d_samples(),
            threads: d_threads(),
            seed: d_seed(),
            dough_inertia: false,
            ee_contacts: d_ee_contacts(),
            table_contacts: None,
            plastic_joints: d_plastic_joints(),
            sample_gap: d_sample_gap(),
            sample_jitter: 0.0,
            reposition_speed: d_reposition_speed(),
            clearance: d_clearance(),
            hysteresis: d_hysteresis(),
            travel_cost: d_travel_cost(),
            stall_window: d_stall_window(),
            stall_progress: d_stall_progress(),
            hold_time: d_hold_time(),
            force_limit: d_force_limit(),
            latency_compensation: LatencyCompensation::default(),
            stale_estimate: d_stale(),
        }
    }
}

/// Most candidates a plan block reports (the current position, the reposition target and
/// the samples).
pub const MAX_PLAN_CANDIDATES: usize = 16;

/// Most planner threads.
pub const MAX_PLANNER_THREADS: usize = 16;

/// Largest horizon a plan block carries.
pub const MAX_PLAN_HORIZON: usize = 31;

/// Checks `[planner]` and builds the [`Task`] of `[task]` (None without one).
pub(crate) fn validate(spec: &SceneSpec, check: &Check<'_>) -> Result<Option<Task>, SceneError> {
    let p = &spec.planner;
    check.positive("planner.period", p.period)?;
    if !(1..=MAX_PLAN_HORIZON).contains(&p.horizon) {
        return Err(check.field(
            "planner.horizon",
            format!("expected 1 ..= {MAX_PLAN_HORIZON} knots, got {}", p.horizon),
        ));
    }
    if !(1..=100).contains(&p.admm_iter) {
        return Err(check.field(
            "planner.admm_iter",
            format!("expected 1 ..= 100, got {}", p.admm_iter),
        ));
    }
    if !(p.rho_scale.is_finite() && p.rho_scale >= 1.0) {
        return Err(check.field(
            "planner.rho_scale",
            format!("expected a number ≥ 1, got {}", p.rho_scale),
        ));
    }
    check.positive("planner.admm_weight", p.admm_weight)?;
    check.positive("planner.projection_weight", p.projection_weight)?;
    check.positive("planner.budget", p.budget)?;
    if p.samples + 2 > MAX_PLAN_CANDIDATES {
        return Err(check.field(
            "planner.samples",
            format!(
                "expected at most {} samples (a plan carries {MAX_PLAN_CANDIDATES} candidates: the current position, the reposition target and the samples), got {}",
                MAX_PLAN_CANDIDATES - 2,
                p.samples
            ),
        ));
    }
    if !(1..=MAX_PLANNER_THREADS).contains(&p.threads) {
        return Err(check.field(
            "planner.threads",
            format!("expected 1 ..= {MAX_PLANNER_THREADS}, got {}", p.threads),
        ));
    }
    let n = spec_vertices(spec);
    if !(1..=n.max(1)).contains(&p.ee_contacts) {
        return Err(check.field(
            "planner.ee_contacts",
            format!(
                "expected 1 ..= {n} (the network's vertices), got {}",
                p.ee_contacts
            ),
        ));
    }
    if let Some(t) = p.table_contacts
        && t > n
    {
        return Err(check.field(
            "planner.table_contacts",
            format!("expected 0 ..= {n} (the network's vertices), got {t}"),
        ));
    }
    if p.plastic_joints > 512 {
        return Err(check.field(
            "planner.plastic_joints",
            format!(
                "expected at most 512 (a plan's mode bits), got {}",
                p.plastic_joints
            ),
        ));
    }
    check.non_negative("planner.sample_gap", p.sample_gap)?;
    check.non_negative("planner.sample_jitter", p.sample_jitter)?;
    check.positive("planner.reposition_speed", p.reposition_speed)?;
    check.non_negative("planner.clearance", p.clearance)?;
    check.non_negative("planner.hysteresis", p.hysteresis)?;
    check.non_negative("planner.travel_cost", p.travel_cost)?;
    check.positive("planner.stall_window", p.stall_window)?;
    if !(p.stall_progress.is_finite() && (0.0..1.0).contains(&p.stall_progress)) {
        return Err(check.field(
            "planner.stall_progress",
            format!("expected a fraction in [0, 1), got {}", p.stall_progress),
        ));
    }
    check.non_negative("planner.hold_time", p.hold_time)?;
    check.positive("planner.force_limit", p.force_limit)?;
    check.positive("planner.stale_estimate", p.stale_estimate)?;
    let Some(t) = &spec.task else {
        return Ok(None);
    };
    for (name, v) in [
        ("task.vertex_weight", t.vertex_weight),
        ("task.velocity_weight", t.velocity_weight),
        ("task.terminal_weight", t.terminal_weight),
    ] {
        check.non_negative(name, v)?;
    }
    check.positive("task.force_weight", t.force_weight)?;
    let table = spec.table.height;
    let radius = spec.end_effector.radius;
    let ws_min = spec.bridge.workspace_min;
    let ws_max = spec.bridge.workspace_max;
    match t.kind.as_str() {
        "flatten" => {
            let h = t.target_height.ok_or_else(|| {
                check.field(
                    "task.target_height",
                    "required for kind = \"flatten\" (m)".into(),
                )
            })?;
            if !h.is_finite() || h <= table {
                return Err(check.field(
                    "task.target_height",
                    format!(
                        "unreachable: {h} m is not above the table (height {table} m); the top face cannot go below it"
                    ),
                ));
            }
            let press_centre = h + radius;
            if press_centre < ws_min[2] || press_centre > ws_max[2] {
                return Err(check.field(
                    "task.target_height",
                    format!(
                        "unreachable: pressing to {h} m puts the sphere's centre at {press_centre:.4} m, outside the bridge's workspace z {} … {} m",
                        ws_min[2], ws_max[2]
                    ),
                ));
            }
            if t.target.is_some() {
                return Err(check.field(
                    "task.target",
                    "only for kind = \"push\"; flatten takes target_height".into(),
                ));
            }
            let tol = t.tolerance.unwrap_or(0.003);
            check.positive("task.tolerance", tol)?;
            Ok(Some(Task {
                kind: TaskKind::Flatten,
                target_height: h,
                target: [0.0; 2],
                tolerance: tol,
                spec: t.clone(),
            }))
        }
        "push" => {
            let g = t.target.ok_or_else(|| {
                check.field(
                    "task.target",
                    "required for kind = \"push\": [x, y] (m)".into(),
                )
            })?;
            for (i, v) in g.iter().enumerate() {
                if !v.is_finite() || *v <= ws_min[i] + radius || *v >= ws_max[i] - radius {
                    return Err(check.field(
                        &format!("task.target[{i}]"),
                        format!(
                            "unreachable: {v} m is outside the bridge's workspace {} … {} m less the sphere's radius",
                            ws_min[i], ws_max[i]
                        ),
                    ));
                }
            }
            if t.target_height.is_some() {
                return Err(check.field(
                    "task.target_height",
                    "only for kind = \"flatten\"; push takes target = [x, y]".into(),
                ));
            }
            let tol = t.tolerance.unwrap_or(0.005);
            check.positive("task.tolerance", tol)?;
            Ok(Some(Task {
                kind: TaskKind::Push,
                target_height: 0.0,
                target: g,
                tolerance: tol,
                spec: t.clone(),
            }))
        }
        other => Err(check.field(
            "task.kind",
            format!("expected \"flatten\" or \"push\", got `{other}`"),
        )),
    }
}

/// Vertices of the scene's network as its `[network]` section asks (0 when it cannot tell;
/// the network builder reports that).
fn spec_vertices(spec: &SceneSpec) -> usize {
    let net = &spec.network;
    match net.shape.as_str() {
        "lattice" => net
            .vertices_per_axis
            .map(|c| c.counts().iter().product())
            .unwrap_or(0),
        _ => net.vertices.as_ref().map_or(0, Vec::len),
    }
}
