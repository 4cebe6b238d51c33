//! The bridge's tick, free of I/O: validates its inputs, keeps the safety state machine,
//! interpolates the plan and limits the commanded target. Nothing here allocates or locks.
//!
//! Modes: WAITING (no plan yet: hold the first measured pose) → ARMED (following a plan) →
//! HOLD (latched; blend within `hold_ramp` from the last target to the measured pose at the
//! moment of the fault, feed-forward ramped to zero, zero target velocity). HOLD is entered
//! when the plan is older than the budget, the planner's node is gone, a plan or state fails
//! validation, the target leaves the workspace, the measured external force exceeds its
//! threshold, or the robot reports an error. With `rearm = auto` a plan with a new sequence
//! number that is within budget re-arms once no fault remains; with `never` HOLD lasts until
//! the bridge restarts. A scene-time reset (the sim restarted) returns it to WAITING.

use knead_blocks::{
    Block, BridgeStatus, Plan, RobotCommand, RobotState, boxed_zeroed,
    robot::{command_kind, robot_mode},
    status::{bridge_mode, hold_reason},
};
use knead_model::scene_sim::BridgeSpec;

use knead_blocks::plan_sample::sample;

/// The bridge's gains, limits and safety settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeSettings {
    /// Cartesian stiffness: 3 translational (N/m), 3 rotational (N·m/rad).
    pub stiffness: [f64; 6],
    /// Cartesian damping.
    pub damping: [f64; 6],
    /// Plan age beyond which the bridge holds (ns of scene time).
    pub stale_budget_ns: i64,
    /// Speed limit of the commanded target (m/s).
    pub max_velocity: f64,
    /// Acceleration limit of the commanded target (m/s²).
    pub max_acceleration: f64,
    /// Measured external force threshold (N).
    pub max_external_force: f64,
    /// Workspace box (m).
    pub workspace_min: [f64; 3],
    /// See `workspace_min`.
    pub workspace_max: [f64; 3],
    /// Blend into HOLD (s).
    pub hold_ramp_s: f64,
    /// A fresh plan re-arms after HOLD.
    pub rearm_auto: bool,
    /// The robot period (s).
    pub period_s: f64,
    /// The EE's effective mass (kg): the sim backend's inertia feed-forward m·a_d.
    pub ee_mass: f64,
}

impl BridgeSettings {
    /// From a scene's `[bridge]` section.
    pub fn from_spec(b: &BridgeSpec) -> Self {
        let k = b.stiffness;
        let kr = b.rotational_stiffness;
        let d = b.damping.unwrap_or(2.0 * k.sqrt());
        let dr = 2.0 * kr.sqrt();
        Self {
            stiffness: [k, k, k, kr, kr, kr],
            damping: [d, d, d, dr, dr, dr],
            stale_budget_ns: (b.stale_budget * 1e9) as i64,
            max_velocity: b.max_velocity,
            max_acceleration: b.max_acceleration,
            max_external_force: b.max_external_force,
            workspace_min: b.workspace_min,
            workspace_max: b.workspace_max,
            hold_ramp_s: b.hold_ramp,
            rearm_auto: b.rearm == "auto",
            period_s: 1e-3,
            ee_mass: 1.0,
        }
    }
}

impl Default for BridgeSettings {
    fn default() -> Self {
        Self::from_spec(&BridgeSpec::default())
    }
}

/// What one tick commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// p_d (m).
    pub position: [f64; 3],
    /// v_d (m/s).
    pub velocity: [f64; 3],
    /// u_d (N).
    pub feedforward: [f64; 3],
    /// a_d (m/s²), limited to the acceleration limit: the backends add the inertia term.
    pub acceleration: [f64; 3],
    /// Orientation held (x y z w).
    pub orientation: [f64; 4],
    /// Stiffness in use.
    pub stiffness: [f64; 6],
    /// Damping in use.
    pub damping: [f64; 6],
    /// HOLD (or WAITING): not following a plan.
    pub holding: bool,
}

#[derive(Debug, Clone, Copy)]
struct HoldEntry {
    from: [f64; 3],
    to: [f64; 3],
    feedforward: [f64; 3],
    t0_ns: i64,
}

/// The bridge's state between ticks.
pub struct BridgeCore {
    settings: BridgeSettings,
    mode: u64,
    reason: u64,
    plan: Box<Plan>,
    /// The plan before `plan`: followed until `plan`'s first knot, so a plan that arrives
    /// before its first knot's time (as in lockstep, where the sim waits for it) does not
    /// hold the robot at its start meanwhile.
    previous: Box<Plan>,
    has_previous: bool,
    plan_seq: u64,
    /// Publish stamp of the plan in use (with `plan_seq`, tells a restarted planner's plans
    /// from old ones: its sequence numbers start again at 1).
    plan_stamp: u64,
    /// A new plan arrived since HOLD was entered.
    fresh_since_hold: bool,
    hold: Option<HoldEntry>,
    measured: [f64; 3],
    orientation: [f64; 4],
    last: TickOutput,
    initialised: bool,
    last_scene_time: Option<i64>,
    ticks: u64,
    stale_plans: u64,
    rejected: u64,
    saturations: u64,
    transitions: u64,
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Scales `v` down to norm ≤ `max`; true when it had to.
fn clamp_norm(v: &mut [f64; 3], max: f64) -> bool {
    let n = norm(v);
    if n > max {
        for x in v.iter_mut() {
            *x *= max / n;
        }
        true
    } else {
        false
    }
}

impl BridgeCore {
    /// A bridge that has seen nothing yet.
    pub fn new(settings: BridgeSettings) -> Self {
        Self {
            settings,
            mode: bridge_mode::WAITING,
            reason: hold_reason::NONE,
            plan: boxed_zeroed::<Plan>(),
            previous: boxed_zeroed::<Plan>(),
            has_previous: false,
            plan_seq: 0,
            plan_stamp: 0,
            fresh_since_hold: false,
            hold: None,
            measured: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            last: TickOutput {
                position: [0.0; 3],
                velocity: [0.0; 3],
                feedforward: [0.0; 3],
                acceleration: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                stiffness: settings.stiffness,
                damping: settings.damping,
                holding: true,
            },
            initialised: false,
            last_scene_time: None,
            ticks: 0,
            stale_plans: 0,
            rejected: 0,
            saturations: 0,
            transitions: 0,
        }
    }

    /// bridge_mode::* of the last tick.
    pub fn mode(&self) -> u64 {
        self.mode
    }

    /// hold_reason::* of the current HOLD (NONE otherwise).
    pub fn hold_reason(&self) -> u64 {
        self.reason
    }

    /// The settings.
    pub fn settings(&self) -> &BridgeSettings {
        &self.settings
    }

    /// Holds for `reason` from scene time `t_ns` (latched: a later cause keeps the first).
    pub fn enter_hold(&mut self, reason: u64, t_ns: i64) {
        if self.mode == bridge_mode::HOLD {
            return;
        }
        self.mode = bridge_mode::HOLD;
        self.reason = reason;
        self.transitions += 1;
        self.fresh_since_hold = false;
        self.hold = Some(HoldEntry {
            from: self.last.position,
            to: self.measured,
            feedforward: self.last.feedforward,
            t0_ns: t_ns,
        });
    }

    /// One tick: the robot's `state`, the newest `plan` received (if any) and whether the
    /// planner's node is alive.
    pub fn tick(
        &mut self,
        state: &RobotState,
        plan: Option<&Plan>,
        planner_alive: bool,
    ) -> TickOutput {
        self.ticks += 1;
        let t = state.header.scene_time_ns;
        // Scene time went back: the sim restarted. Start over (WAITING on the new pose) rather
        // than interpolating a plan of the old run.
        if self.last_scene_time.is_some_and(|last| t < last) {
            self.mode = bridge_mode::WAITING;
            self.reason = hold_reason::NONE;
            self.hold = None;
            self.plan_seq = 0;
            self.plan_stamp = 0;
            self.has_previous = false;
            self.fresh_since_hold = false;
            self.initialised = false;
            self.transitions += 1;
        }
        self.last_scene_time = Some(t);
        // The plan first: a hold entered below then counts it as already seen, so only a
        // later plan re-arms.
        let mut fresh = false;
        if let Some(p) = plan
            && (p.header.seq != self.plan_seq || p.header.stamp_ns != self.plan_stamp)
        {
            if p.validate().is_ok() {
                self.has_previous = self.plan_seq != 0;
                std::mem::swap(&mut self.previous, &mut self.plan);
                *self.plan = *p;
                self.plan_seq = p.header.seq;
                self.plan_stamp = p.header.stamp_ns;
                if self.mode == bridge_mode::HOLD {
                    self.fresh_since_hold = true;
                }
                fresh = true;
            } else {
                self.rejected += 1;
                self.enter_hold(hold_reason::BAD_PLAN, t);
            }
        }
        let state_ok = state.validate().is_ok();
        if state_ok {
            self.measured = state.ee_position;
            if !self.initialised {
                self.initialised = true;
                self.orientation = state.ee_orientation;
                self.last.position = state.ee_position;
                self.last.orientation = state.ee_orientation;
            }
        } else {
            self.rejected += 1;
            self.enter_hold(hold_reason::BAD_STATE, t);
        }
        let robot_error = state_ok && (state.error_flags != 0 || state.mode == robot_mode::REFLEX);
        if robot_error {
            self.enter_hold(hold_reason::ROBOT_ERROR, t);
        }
        let force = [
            state.external_wrench[0],
            state.external_wrench[1],
            state.external_wrench[2],
        ];
        let force_high = state_ok && norm(&force) > self.settings.max_external_force;
        if force_high {
            self.enter_hold(hold_reason::EXTERNAL_FORCE, t);
        }
        let has_plan = self.plan_seq != 0;
        let stale = has_plan && t - self.plan.header.scene_time_ns > self.settings.stale_budget_ns;
        if has_plan && !planner_alive {
            self.enter_hold(hold_reason::PLANNER_DEAD, t);
        }
        let faults = !state_ok || robot_error || force_high || (has_plan && !planner_alive);
        match self.mode {
            bridge_mode::WAITING if fresh && !stale && !faults => {
                self.mode = bridge_mode::ARMED;
                self.transitions += 1;
            }
            bridge_mode::ARMED if stale => {
                self.enter_hold(hold_reason::STALE_PLAN, t);
            }
            bridge_mode::HOLD
                if self.settings.rearm_auto && self.fresh_since_hold && !stale && !faults =>
            {
                self.mode = bridge_mode::ARMED;
                self.reason = hold_reason::NONE;
                self.hold = None;
                self.transitions += 1;
            }
            _ => {}
        }
        if stale {
            self.stale_plans += 1;
        }
        let mut out = self.target(t);
        if self.mode == bridge_mode::ARMED {
            let inside = (0..3).all(|i| {
                out.position[i] >= self.settings.workspace_min[i]
                    && out.position[i] <= self.settings.workspace_max[i]
            });
            if !inside {
                self.enter_hold(hold_reason::WORKSPACE, t);
                out = self.target(t);
            } else if self.limit(&mut out) {
                self.saturations += 1;
            }
        }
        let finite = finite3(&out.position)
            && finite3(&out.velocity)
            && finite3(&out.acceleration)
            && finite3(&out.feedforward)
            && out
                .stiffness
                .iter()
                .chain(&out.damping)
                .all(|x| x.is_finite() && *x >= 0.0);
        if !finite {
            // Unreachable with validated inputs; kept so that no NaN can ever leave.
            self.enter_hold(hold_reason::BAD_PLAN, t);
            out = TickOutput {
                position: self.measured,
                velocity: [0.0; 3],
                feedforward: [0.0; 3],
                acceleration: [0.0; 3],
                orientation: self.orientation,
                stiffness: self.settings.stiffness,
                damping: self.settings.damping,
                holding: true,
            };
        }
        self.last = out;
        out
    }

    /// The unlimited target of the current mode at scene time `t_ns`.
    fn target(&self, t_ns: i64) -> TickOutput {
        let gains = |plan_k: &[f64; 6], plan_d: &[f64; 6]| {
            let mut k = self.settings.stiffness;
            let mut d = self.settings.damping;
            for i in 0..6 {
                if plan_k[i] > 0.0 {
                    k[i] = plan_k[i];
                    d[i] = if plan_d[i] > 0.0 {
                        plan_d[i]
                    } else {
                        2.0 * k[i].sqrt()
                    };
                }
            }
            (k, d)
        };
        match self.mode {
            bridge_mode::ARMED => {
                let plan = if self.has_previous && t_ns < self.plan.first_knot_time_ns {
                    &self.previous
                } else {
                    &self.plan
                };
                let s = sample(plan, t_ns);
                let (k, d) = gains(&plan.stiffness, &plan.damping);
                TickOutput {
                    position: s.position,
                    velocity: s.velocity,
                    feedforward: s.force,
                    acceleration: s.acceleration,
                    orientation: self.orientation,
                    stiffness: k,
                    damping: d,
                    holding: false,
                }
            }
            bridge_mode::HOLD => {
                let h = self.hold.unwrap_or(HoldEntry {
                    from: self.measured,
                    to: self.measured,
                    feedforward: [0.0; 3],
                    t0_ns: t_ns,
                });
                let r = if self.settings.hold_ramp_s > 0.0 {
                    ((t_ns - h.t0_ns) as f64 * 1e-9 / self.settings.hold_ramp_s).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                TickOutput {
                    position: std::array::from_fn(|i| h.from[i] + r * (h.to[i] - h.from[i])),
                    velocity: [0.0; 3],
                    feedforward: std::array::from_fn(|i| (1.0 - r) * h.feedforward[i]),
                    acceleration: [0.0; 3],
                    orientation: self.orientation,
                    stiffness: self.last.stiffness,
                    damping: self.last.damping,
                    holding: true,
                }
            }
            _ => TickOutput {
                position: self.last.position,
                velocity: [0.0; 3],
                feedforward: [0.0; 3],
                acceleration: [0.0; 3],
                orientation: self.orientation,
                stiffness: self.settings.stiffness,
                damping: self.settings.damping,
                holding: true,
            },
        }
    }

    /// Applies the target's speed and acceleration limits; true when one saturated.
    fn limit(&self, out: &mut TickOutput) -> bool {
        let dt = self.settings.period_s;
        let vmax = self.settings.max_velocity;
        let mut saturated = clamp_norm(&mut out.velocity, vmax);
        saturated |= clamp_norm(&mut out.acceleration, self.settings.max_acceleration);
        let mut dv: [f64; 3] = std::array::from_fn(|i| out.velocity[i] - self.last.velocity[i]);
        if clamp_norm(&mut dv, self.settings.max_acceleration * dt) {
            out.velocity = std::array::from_fn(|i| self.last.velocity[i] + dv[i]);
            saturated = true;
        }
        let mut dp: [f64; 3] = std::array::from_fn(|i| out.position[i] - self.last.position[i]);
        if clamp_norm(&mut dp, vmax * dt) {
            out.position = std::array::from_fn(|i| self.last.position[i] + dp[i]);
            saturated = true;
        }
        saturated
    }

    /// Writes `out` as the sim backend's command (header inputs are the caller's).
    pub fn fill_command(&self, out: &TickOutput, state: &RobotState, c: &mut RobotCommand) {
        c.header.scene_time_ns = state.header.scene_time_ns;
        c.header.origin_stamp_ns = state.header.origin_stamp_ns;
        c.target_position = out.position;
        c.target_orientation = out.orientation;
        c.target_linear_velocity = out.velocity;
        c.target_angular_velocity = [0.0; 3];
        c.stiffness = out.stiffness;
        c.damping = out.damping;
        // The sim's EE is a point mass: its inertia feed-forward is m·a_d.
        let m = self.settings.ee_mass;
        c.feedforward_wrench = [
            out.feedforward[0] + m * out.acceleration[0],
            out.feedforward[1] + m * out.acceleration[1],
            out.feedforward[2] + m * out.acceleration[2],
            0.0,
            0.0,
            0.0,
        ];
        c.kind = command_kind::CARTESIAN_IMPEDANCE;
        c.holding = u64::from(out.holding);
    }

    /// Writes the status of the last tick (timing fields and header inputs are the caller's).
    pub fn fill_status(&self, state: &RobotState, s: &mut BridgeStatus) {
        s.header.scene_time_ns = state.header.scene_time_ns;
        s.header.origin_stamp_ns = state.header.origin_stamp_ns;
        s.mode = self.mode;
        s.hold_reason = self.reason;
        s.ticks = self.ticks;
        s.stale_plans = self.stale_plans;
        s.rejected_samples = self.rejected;
        s.saturations = self.saturations;
        s.transitions = self.transitions;
        s.plan_seq = self.plan_seq;
        s.target_position = self.last.position;
        s.tracking_error = std::array::from_fn(|i| self.last.position[i] - self.measured[i]);
    }
}
