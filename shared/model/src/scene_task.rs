//! The scene's `[task]` and `[planner]` sections: what the planner is asked to do, how it is
//! scored, and how it plans (period, horizon, ADMM, pruning, budget).
//!
//! ```toml
//! [task]
//! kind = "flatten"            # or "push"
//! target_height = 0.025       # flatten: mean height of the top extreme points (m)
//! # target = [0.04, 0.0]      # push: the centroid's target on the table (m)
//! tolerance = 0.003           # success: |error| ≤ tolerance on the MPM truth (m)
//!
//! [planner]
//! period = 0.02               # s of scene time between plans (one per camera frame)
//! horizon = 10                # knots of the model's dt
//! admm_iter = 3
//! ```
//!
//! Defaults are documented on each field. A target the stack cannot reach (below the table,
//! off the table's reach of the EE) is refused here, at load, with the field named.

use serde::Deserialize;

use crate::scene::{Check, SceneError, SceneSpec};

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskKind {
    /// Bring the top face down to a height; the set must stay after the EE retreats.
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
    /// Flatten: target height of the top face (m above the table's frame origin).
    #[serde(default)]
    pub target_height: Option<f64>,
    /// Push: target of the centroid on the table, [x, y] (m).
    #[serde(default)]
    pub target: Option<[f64; 2]>,
    /// Success tolerance on the task error (m); default 3 mm for flatten, 5 mm for push.
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// Cost weight on the task coordinates of the vertices (1/m²); default 400.
    #[serde(default = "d_vertex_weight")]
    pub vertex_weight: f64,
    /// Cost weight on the EE position against the phase's goal (1/m²); default 2000.
    #[serde(default = "d_ee_weight")]
    pub ee_weight: f64,
    /// Cost weight on velocities (s²/m²); default 1.
    #[serde(default = "d_velocity_weight")]
    pub velocity_weight: f64,
    /// Cost weight R on the EE force (1/N²); default 0.01.
    #[serde(default = "d_force_weight")]
    pub force_weight: f64,
    /// Flatten: how far below the target the sphere presses, for the elastic spring-back (m);
    /// default 0 (the dough at E 8 kPa springs back well under a millimetre).
    #[serde(default)]
    pub press_depth: f64,
    /// Flatten: press the top face's centre once before the vertices; default true.
    #[serde(default = "d_true")]
    pub press_centre: bool,
    /// Clearance above the dough for moves between presses (m); default 15 mm.
    #[serde(default = "d_clearance")]
    pub clearance: f64,
    /// Scene time the EE dwells at the bottom of a press before lifting (s); default 0.3.
    #[serde(default = "d_dwell")]
    pub dwell: f64,
    /// Speed of the phase goal along its path (m/s); default 0.1.
    #[serde(default = "d_goal_speed")]
    pub goal_speed: f64,
}

fn d_vertex_weight() -> f64 {
    400.0
}
fn d_ee_weight() -> f64 {
    2000.0
}
fn d_velocity_weight() -> f64 {
    1.0
}
fn d_force_weight() -> f64 {
    0.01
}
fn d_clearance() -> f64 {
    0.015
}
fn d_dwell() -> f64 {
    0.3
}
fn d_goal_speed() -> f64 {
    0.1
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
    /// Scene time between plans (s); default 0.02 (50 Hz).
    #[serde(default = "d_period")]
    pub period: f64,
    /// Knots of the horizon, each `dynamics.dt` apart; default 10.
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
    /// Wall-clock budget of one solve (s); over it the best iterate is published, flagged.
    /// Under `--lockstep` the budget is `admm_iter` and this is the latency charged to the
    /// first knot instead of the measured one (so runs are deterministic). Default 0.015.
    #[serde(default = "d_budget")]
    pub budget: f64,
    /// Prune contacts to those that can close within the horizon; default true.
    #[serde(default = "d_true")]
    pub prune: bool,
    /// An EE–vertex pair is kept when its gap is below this (m); default 10 mm.
    #[serde(default = "d_ee_margin")]
    pub ee_contact_margin: f64,
    /// A vertex–table pair is kept when the vertex is below table + this (m); default 8 mm.
    #[serde(default = "d_table_margin")]
    pub table_contact_margin: f64,
    /// Include the plastic slips of series/hardening joints as states; default true.
    /// Off, the joints' slips are frozen at the estimate's return-map value.
    #[serde(default = "d_true")]
    pub series_slips: bool,
    /// Largest planned EE force per axis (N); larger values are clipped and flagged.
    #[serde(default = "d_force_limit")]
    pub force_limit: f64,
    /// An estimate older than this (s of scene time) against the newest robot state gets no
    /// plan; default 0.1.
    #[serde(default = "d_stale")]
    pub stale_estimate: f64,
}

fn d_period() -> f64 {
    0.02
}
fn d_horizon() -> usize {
    10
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
    0.015
}
fn d_true() -> bool {
    true
}
fn d_ee_margin() -> f64 {
    0.01
}
fn d_table_margin() -> f64 {
    0.008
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
            prune: true,
            ee_contact_margin: d_ee_margin(),
            table_contact_margin: d_table_margin(),
            series_slips: true,
            force_limit: d_force_limit(),
            stale_estimate: d_stale(),
        }
    }
}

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
    check.non_negative("planner.ee_contact_margin", p.ee_contact_margin)?;
    check.non_negative("planner.table_contact_margin", p.table_contact_margin)?;
    check.positive("planner.force_limit", p.force_limit)?;
    check.positive("planner.stale_estimate", p.stale_estimate)?;
    let Some(t) = &spec.task else {
        return Ok(None);
    };
    for (name, v) in [
        ("task.vertex_weight", t.vertex_weight),
        ("task.ee_weight", t.ee_weight),
        ("task.velocity_weight", t.velocity_weight),
        ("task.press_depth", t.press_depth),
        ("task.clearance", t.clearance),
        ("task.dwell", t.dwell),
    ] {
        check.non_negative(name, v)?;
    }
    check.positive("task.force_weight", t.force_weight)?;
    check.positive("task.goal_speed", t.goal_speed)?;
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
            let press_centre = h + radius - t.press_depth;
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
