//! **A baseline, not the planner**: the scripted press sequence the planner used before it
//! chose contacts itself, kept only for `knead bench closed-loop` to compare against. It
//! decides where the EE goes (the goal a tracking C3+ cost pulls toward, or, for the
//! impedance-only baseline, the knots themselves); C3+ then only chooses the forces.
//!
//! **Flatten** (press the top face down: its centre once, then vertex by vertex):
//! 1. *approach*: first the top face's centre (`press_centre`, default on: no vertex sits
//!    there, so the estimate cannot tell its height, and it is pressed once), then pick the
//!    highest top vertex still above target + tolerance/2; the goal is
//!    over it (moved `r/4` toward the top face's centre, so the sphere sits on the dough),
//!    `clearance` above the top face;
//! 2. *act/press*: the goal descends to sphere centre = target + r − press depth; once the
//!    EE is within 2 mm of it, it dwells `dwell` seconds;
//! 3. *act/lift*: straight back up to `clearance` above the top face; then the next vertex (1.), or,
//!    when no top vertex is above target + tolerance/2, *retreat*. A vertex pressed again
//!    (it sprang back) is pressed 2 mm deeper each time, at most 4 extra mm;
//! 4. *retreat*: to the scene's EE start; *done* there (the plans then hold it).
//!
//! **Push** (slide the centroid along d = (target − centroid)/‖·‖, fixed at approach):
//! 1. *approach*: up to `clearance` above the top face, over to behind the block (the
//!    sphere `clearance` off its trailing face), down to the push height (mid-height, at
//!    least 2 mm above the table);
//! 2. *act*: the goal leads the EE along d by what the estimated centroid still has to go
//!    (+2 mm); done when the estimated centroid is within tolerance/2 of the target;
//! 3. *retreat*: back off along −d by `clearance`, then up; *done*.
//!
//! Every goal moves toward its waypoint at `goal_speed` from the previous goal (a carrot),
//! so C3+ never sees a step. Phase changes are returned as [`PhaseEvent`]s for the log.

use knead_blocks::capacity::MODE_WORDS;
use knead_blocks::plan::{plan_mode, plan_phase, plan_reason, plan_status};
use knead_model::Scene;
use knead_model::scene_task::{Task, TaskKind};
use knead_planner::PlanResult;

/// The baseline's parameters (the defaults the earlier planner shipped with).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptParams {
    /// How far below the target the sphere presses (m).
    pub press_depth: f64,
    /// Press the top face's centre once first.
    pub press_centre: bool,
    /// Clearance above the dough for moves between presses (m).
    pub clearance: f64,
    /// Dwell at the bottom of a press (s).
    pub dwell: f64,
    /// Speed of the goal along its path (m/s).
    pub goal_speed: f64,
    /// Weight of the tracking cost on the EE position (1/m²).
    pub ee_weight: f64,
}

/// What the earlier planner used.
pub const SCRIPT_PARAMS: ScriptParams = ScriptParams {
    press_depth: 0.0,
    press_centre: true,
    clearance: 0.015,
    dwell: 0.3,
    goal_speed: 0.1,
    ee_weight: 2000.0,
};

/// The baseline for one scene.
pub struct ScriptedPhases {
    phases: Phases,
}

impl ScriptedPhases {
    /// The phase machine of `scene`'s task (a scene without one gets a flatten to its
    /// network's top).
    pub fn for_scene(scene: &Scene) -> Self {
        let net = &scene.world.network;
        let zmax = net.vertices.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
        let top: Vec<usize> = (0..net.len())
            .filter(|&i| net.vertices[i][2] >= zmax - 1e-9)
            .collect();
        let task = scene.task.clone().unwrap_or(Task {
            kind: TaskKind::Flatten,
            target_height: zmax,
            target: [0.0; 2],
            tolerance: 0.003,
            spec: knead_model::scene_task::TaskSpec {
                kind: "flatten".into(),
                target_height: Some(zmax),
                target: None,
                tolerance: None,
                vertex_weight: 400.0,
                velocity_weight: 1.0,
                force_weight: 0.01,
                terminal_weight: 1.0,
            },
        });
        ScriptedPhases {
            phases: Phases::new(
                task,
                SCRIPT_PARAMS,
                scene.world.ee_radius,
                scene.world.table_height,
                scene.ee_start,
                top,
                net.len(),
            ),
        }
    }

    /// The goal for this estimate.
    pub fn update(&mut self, time: f64, vertices: &[f64], ee: [f64; 3]) -> [f64; 3] {
        self.phases.update(&View { time, vertices, ee })
    }

    /// The tracking weight.
    pub fn ee_weight(&self) -> f64 {
        SCRIPT_PARAMS.ee_weight
    }

    /// The plan block's phase code.
    pub fn phase_code(&self) -> u64 {
        self.phases.step().code()
    }

    /// Impedance only: knots that hold the goal, no force, no C3+.
    pub fn carrot_plan(&self, goal: [f64; 3], dt: f64, horizon: usize) -> PlanResult {
        PlanResult {
            positions: vec![goal; horizon + 1],
            velocities: vec![[0.0; 3]; horizon + 1],
            forces: vec![[0.0; 3]; horizon + 1],
            dt,
            contact_modes: vec![[0; MODE_WORDS]; horizon],
            plastic_modes: vec![[0; MODE_WORDS]; horizon],
            contacts: Default::default(),
            plastic_count: 0,
            cost: 0.0,
            complementarity_violation: 0.0,
            iterations: 0,
            status: plan_status::SOLVED,
            phase: self.phase_code(),
            mode: plan_mode::C3,
            mode_reason: plan_reason::KEPT,
            candidates: Vec::new(),
            candidate_costs: Vec::new(),
            chosen: 0,
            target: goal,
            clipped: false,
            solve_time: std::time::Duration::ZERO,
            start: Vec::new(),
            nx: 0,
            m: 0,
        }
    }
}

/// The phase machine's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Flatten 1 / push 1 (push: `leg` 0 up, 1 over, 2 down).
    Approach {
        /// Flatten: the vertex to press.
        vertex: usize,
        /// Push: which leg of the approach.
        leg: u8,
    },
    /// Flatten 2.
    Press {
        /// The vertex being pressed.
        vertex: usize,
        /// When the EE reached the bottom (s).
        bottom_since: Option<f64>,
    },
    /// Flatten 3.
    Lift {
        /// The vertex just pressed.
        vertex: usize,
    },
    /// Push 2.
    Push,
    /// Leave (push: `leg` 0 back, 1 up).
    Retreat {
        /// Which leg.
        leg: u8,
    },
    /// At the retreat point.
    Done,
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let target = |v: usize| {
            if v == CENTRE {
                "the top face's centre".to_string()
            } else {
                format!("vertex {v}")
            }
        };
        match *self {
            Step::Approach { vertex, .. } if vertex == usize::MAX => f.write_str("approach"),
            Step::Approach { vertex, leg } => {
                write!(f, "approach {} (leg {leg})", target(vertex))
            }
            Step::Press { vertex, .. } => write!(f, "press {}", target(vertex)),
            Step::Lift { vertex } => write!(f, "lift from {}", target(vertex)),
            Step::Push => f.write_str("push"),
            Step::Retreat { leg } => write!(f, "retreat (leg {leg})"),
            Step::Done => f.write_str("done"),
        }
    }
}

impl Step {
    /// The plan block's phase code.
    pub fn code(self) -> u64 {
        match self {
            Step::Approach { .. } => plan_phase::APPROACH,
            Step::Press { .. } | Step::Lift { .. } | Step::Push => plan_phase::ACT,
            Step::Retreat { .. } => plan_phase::RETREAT,
            Step::Done => plan_phase::DONE,
        }
    }
}

/// A phase change, for the log and the summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseEvent {
    /// Scene time (s).
    pub time: f64,
    /// The new step.
    pub step: Step,
}

/// What the planner needs from the geometry, each plan.
pub struct View<'a> {
    /// Scene time (s).
    pub time: f64,
    /// Estimated vertex positions, 3 per vertex.
    pub vertices: &'a [f64],
    /// EE position.
    pub ee: [f64; 3],
}

/// The phase machine of one task.
#[derive(Debug, Clone)]
pub struct Phases {
    task: Task,
    params: ScriptParams,
    radius: f64,
    table: f64,
    home: [f64; 3],
    top: Vec<usize>,
    step: Step,
    goal: Option<[f64; 3]>,
    last_time: Option<f64>,
    presses: Vec<u32>,
    direction: [f64; 2],
    anchor: Option<[f64; 3]>,
    centre_pressed: bool,
    events: Vec<PhaseEvent>,
}

const REACHED: f64 = 0.002;

/// The press point at the top face's centre (no vertex of the network sits there).
pub const CENTRE: usize = usize::MAX - 1;

impl Phases {
    /// The machine for `task`; `top` are the network's top vertices, `home` the EE start.
    pub fn new(
        task: Task,
        params: ScriptParams,
        radius: f64,
        table: f64,
        home: [f64; 3],
        top: Vec<usize>,
        n: usize,
    ) -> Self {
        Phases {
            task,
            params,
            radius,
            table,
            home,
            top,
            step: Step::Approach {
                vertex: usize::MAX,
                leg: 0,
            },
            goal: None,
            last_time: None,
            presses: vec![0; n],
            direction: [1.0, 0.0],
            anchor: None,
            centre_pressed: false,
            events: Vec::new(),
        }
    }

    /// The current step.
    pub fn step(&self) -> Step {
        self.step
    }

    fn set(&mut self, time: f64, step: Step) {
        if step != self.step {
            self.step = step;
            self.anchor = None;
            self.events.push(PhaseEvent { time, step });
        }
    }

    /// Advances the machine on one view and returns the EE goal for this plan.
    pub fn update(&mut self, view: &View<'_>) -> [f64; 3] {
        let waypoint = match self.task.kind {
            TaskKind::Flatten => self.flatten(view),
            TaskKind::Push => self.push(view),
        };
        let dt = match self.last_time {
            Some(t) => (view.time - t).max(0.0),
            None => 0.0,
        };
        self.last_time = Some(view.time);
        let from = self.goal.unwrap_or(view.ee);
        let step = self.params.goal_speed * dt.max(1e-3);
        let d: [f64; 3] = std::array::from_fn(|k| waypoint[k] - from[k]);
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let goal = if len <= step {
            waypoint
        } else {
            std::array::from_fn(|k| from[k] + d[k] * step / len)
        };
        let goal = [
            goal[0],
            goal[1],
            goal[2].max(self.table + self.radius + 0.001),
        ];
        self.goal = Some(goal);
        goal
    }

    fn v(view: &View<'_>, i: usize) -> [f64; 3] {
        [
            view.vertices[3 * i],
            view.vertices[3 * i + 1],
            view.vertices[3 * i + 2],
        ]
    }

    fn top_height(&self, view: &View<'_>) -> f64 {
        self.top
            .iter()
            .map(|&i| view.vertices[3 * i + 2])
            .fold(f64::MIN, f64::max)
    }

    fn press_xy(&self, view: &View<'_>, vertex: usize) -> [f64; 2] {
        let n = self.top.len().max(1) as f64;
        let (cx, cy) = self.top.iter().fold((0.0, 0.0), |(x, y), &i| {
            (
                x + view.vertices[3 * i] / n,
                y + view.vertices[3 * i + 1] / n,
            )
        });
        if vertex == CENTRE {
            return [cx, cy];
        }
        let p = Self::v(view, vertex);
        let (dx, dy) = (cx - p[0], cy - p[1]);
        let l = (dx * dx + dy * dy).sqrt().max(1e-9);
        let inset = (self.radius * 0.25).min(l);
        [p[0] + dx / l * inset, p[1] + dy / l * inset]
    }

    fn next_vertex(&self, view: &View<'_>) -> Option<usize> {
        if self.params.press_centre && !self.centre_pressed {
            return Some(CENTRE);
        }
        let limit = self.task.target_height + 0.5 * self.task.tolerance;
        self.top
            .iter()
            .copied()
            .filter(|&i| view.vertices[3 * i + 2] > limit && self.presses[i] < 3)
            .max_by(|&a, &b| view.vertices[3 * a + 2].total_cmp(&view.vertices[3 * b + 2]))
    }

    fn near(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < tol)
    }

    fn flatten(&mut self, view: &View<'_>) -> [f64; 3] {
        let t = view.time;
        // The phase parameters, copied out (no clone of the spec per plan).
        let (clearance, press_depth, dwell) = (
            self.params.clearance,
            self.params.press_depth,
            self.params.dwell,
        );
        let high = self.task.target_height + self.radius + clearance;
        let above = self.top_height(view) + self.radius + clearance;
        loop {
            match self.step {
                Step::Approach { vertex, .. } => {
                    let vertex = if vertex == usize::MAX {
                        match self.next_vertex(view) {
                            Some(v) => {
                                self.set(t, Step::Approach { vertex: v, leg: 0 });
                                v
                            }
                            None => {
                                self.set(t, Step::Retreat { leg: 0 });
                                continue;
                            }
                        }
                    } else {
                        vertex
                    };
                    let xy = self.press_xy(view, vertex);
                    let wp = [xy[0], xy[1], above.max(high)];
                    let g = self.goal.unwrap_or(view.ee);
                    if Self::near(g, wp, 0.001) && Self::near(view.ee, wp, 0.004) {
                        self.set(
                            t,
                            Step::Press {
                                vertex,
                                bottom_since: None,
                            },
                        );
                        continue;
                    }
                    return wp;
                }
                Step::Press {
                    vertex,
                    bottom_since,
                } => {
                    let xy = self.press_xy(view, vertex);
                    let count = if vertex == CENTRE {
                        0
                    } else {
                        self.presses[vertex]
                    };
                    let extra = 0.002 * f64::from(count.min(2));
                    let z = self.task.target_height + self.radius - press_depth - extra;
                    let wp = [xy[0], xy[1], z];
                    let at_bottom = view.ee[2] <= z + REACHED;
                    match (bottom_since, at_bottom) {
                        (None, true) => {
                            self.step = Step::Press {
                                vertex,
                                bottom_since: Some(t),
                            };
                        }
                        (Some(since), _) if t - since >= dwell => {
                            if vertex == CENTRE {
                                self.centre_pressed = true;
                            } else {
                                self.presses[vertex] += 1;
                            }
                            self.set(t, Step::Lift { vertex });
                            continue;
                        }
                        _ => {}
                    }
                    return wp;
                }
                Step::Lift { vertex } => {
                    let xy = self.press_xy(view, vertex);
                    let top = above.max(high);
                    let wp = [xy[0], xy[1], top];
                    if view.ee[2] >= top - 0.003 {
                        match self.next_vertex(view) {
                            Some(v) => self.set(t, Step::Approach { vertex: v, leg: 0 }),
                            None => self.set(t, Step::Retreat { leg: 0 }),
                        }
                        continue;
                    }
                    return wp;
                }
                Step::Retreat { .. } => {
                    let g = self.goal.unwrap_or(view.ee);
                    if Self::near(g, self.home, 0.001) && Self::near(view.ee, self.home, 0.005) {
                        self.set(t, Step::Done);
                    }
                    return self.home;
                }
                Step::Done | Step::Push => return self.home,
            }
        }
    }

    fn centroid(view: &View<'_>) -> [f64; 3] {
        let n = (view.vertices.len() / 3).max(1) as f64;
        let mut c = [0.0; 3];
        for p in view.vertices.chunks_exact(3) {
            for k in 0..3 {
                c[k] += p[k] / n;
            }
        }
        c
    }

    /// Half the block's extent along the push direction, from the centroid.
    fn half_extent(view: &View<'_>, c: [f64; 3], d: [f64; 2]) -> f64 {
        view.vertices
            .chunks_exact(3)
            .map(|p| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1])
            .fold(0.0, f64::max)
    }

    fn push(&mut self, view: &View<'_>) -> [f64; 3] {
        let t = view.time;
        let clearance = self.params.clearance;
        let c = Self::centroid(view);
        let target = self.task.target;
        let above = self.top_height(view) + self.radius + clearance;
        let push_z = (0.5 * self.top_height(view)).max(self.table + self.radius + 0.002);
        loop {
            match self.step {
                Step::Approach { leg, .. } => {
                    if leg == 0 && self.events.is_empty() {
                        let (dx, dy) = (target[0] - c[0], target[1] - c[1]);
                        let l = (dx * dx + dy * dy).sqrt();
                        if l < 0.5 * self.task.tolerance {
                            self.set(t, Step::Retreat { leg: 1 });
                            continue;
                        }
                        self.direction = [dx / l, dy / l];
                        self.set(t, Step::Approach { vertex: 0, leg: 0 });
                    }
                    let d = self.direction;
                    let back = Self::half_extent(view, c, [-d[0], -d[1]]) + self.radius + clearance;
                    let behind = [c[0] - d[0] * back, c[1] - d[1] * back];
                    let wp = match leg {
                        0 => [view.ee[0], view.ee[1], above],
                        1 => [behind[0], behind[1], above],
                        _ => [behind[0], behind[1], push_z],
                    };
                    let g = self.goal.unwrap_or(view.ee);
                    if Self::near(g, wp, 0.001) && Self::near(view.ee, wp, 0.004) {
                        if leg < 2 {
                            self.set(
                                t,
                                Step::Approach {
                                    vertex: 0,
                                    leg: leg + 1,
                                },
                            );
                        } else {
                            self.set(t, Step::Push);
                        }
                        continue;
                    }
                    return wp;
                }
                Step::Push => {
                    let d = self.direction;
                    let err = [target[0] - c[0], target[1] - c[1]];
                    if (err[0] * err[0] + err[1] * err[1]).sqrt() < 0.5 * self.task.tolerance {
                        self.set(t, Step::Retreat { leg: 0 });
                        continue;
                    }
                    // The EE advances by what the centroid still has to go along d (the
                    // dough deforms under the sphere, so a fixed end point would fall short).
                    let along = err[0] * d[0] + err[1] * d[1];
                    return [
                        view.ee[0] + d[0] * (along + 0.002),
                        view.ee[1] + d[1] * (along + 0.002),
                        push_z,
                    ];
                }
                Step::Retreat { leg } => {
                    let d = self.direction;
                    let g = self.goal.unwrap_or(view.ee);
                    let wp = if leg == 0 {
                        let s = self.goal.unwrap_or(view.ee);
                        let b = *self.anchor.get_or_insert([
                            s[0] - d[0] * clearance,
                            s[1] - d[1] * clearance,
                            s[2],
                        ]);
                        if Self::near(view.ee, b, 0.004) && Self::near(g, b, 0.001) {
                            self.set(t, Step::Retreat { leg: 1 });
                            continue;
                        }
                        b
                    } else {
                        let up = [g[0], g[1], above.max(self.home[2])];
                        if Self::near(view.ee, up, 0.005) && Self::near(g, up, 0.001) {
                            self.set(t, Step::Done);
                        }
                        up
                    };
                    return wp;
                }
                Step::Done => {
                    return self.goal.unwrap_or(view.ee);
                }
                Step::Press { .. } | Step::Lift { .. } => {
                    self.set(t, Step::Push);
                }
            }
        }
    }
}
