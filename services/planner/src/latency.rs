//! Latency compensation: the state C3+ starts from.
//!
//! A plan reaches the robot `latency` after the estimate it was made from (the filtered cycle
//! time, or `planner.budget` in lockstep), and its first knot is stamped at that time.
//! Meanwhile the robot follows the previous plan. Starting from the measured state would
//! plan the first knot from where the dough and the EE *were*. So the start is predicted at
//! the first knot's time, as DAIRLab/c3's `C3Controller` rolls x0 forward over its filtered
//! solve time:
//! * the EE moves by what the previous plan commands over the latency, sampled exactly as the
//!   bridge samples it ([`knead_blocks::plan_sample`]): the measured EE plus the commanded
//!   displacement, so the impedance's tracking offset (the planned force, pressing into
//!   the dough) is kept, with the commanded velocity;
//! * the network moves by what the model says that EE motion does to it over one step of
//!   length `latency` (the scene's contacts pruned as the planner prunes them): the step with
//!   the EE moving, minus the same step with the EE held. The difference cancels what the
//!   model would do on its own — its re-based network carries no internal force, so one step
//!   lets unsupported vertices sag under gravity, which the settled dough does not.
//!
//! Before the first plan the robot holds: the EE is predicted where it was measured, and so
//! is the network.

use knead_blocks::{Plan, boxed_zeroed, plan_sample::sample};
use knead_model::assembly::Assembly;
use knead_model::{State, Stepper, World};

use crate::planner::{PlanError, PlanResult, write_plan};
use crate::prune::{PruneSettings, select};

/// Predicts the start state along the last plan; keeps its stepper and that plan.
pub struct StartPredictor {
    stepper: Stepper,
    /// The last plan as published (what the bridge follows), once there is one.
    last: Option<Box<Plan>>,
}

impl Default for StartPredictor {
    fn default() -> Self {
        StartPredictor::new()
    }
}

impl StartPredictor {
    /// A predictor with no plan yet.
    pub fn new() -> Self {
        StartPredictor {
            stepper: Stepper::new(),
            last: None,
        }
    }

    /// Forgets the last plan (a scene-time reset).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Remembers a plan as it is published, its first knot at `first_knot_ns` (scene time).
    pub fn published(&mut self, plan: &PlanResult, first_knot_ns: i64) {
        let block = self.last.get_or_insert_with(boxed_zeroed::<Plan>);
        write_plan(plan, block);
        block.first_knot_time_ns = first_knot_ns;
    }

    /// Where the last plan commands the EE at scene time `t_ns` (position, velocity); `None`
    /// before the first plan.
    pub fn commanded(&self, t_ns: i64) -> Option<([f64; 3], [f64; 3])> {
        self.last.as_ref().map(|p| {
            let s = sample(p, t_ns);
            (s.position, s.velocity)
        })
    }

    /// The model's state at `time_ns + latency` (scene time, ns and s) from the measured
    /// `state` at `time_ns`: the EE along the last plan, and with `network` the vertices by
    /// the model's response (else as measured). `latency ≤ 0` returns the state as it is.
    pub fn predict(
        &mut self,
        world: &World,
        prune: &PruneSettings,
        state: &State,
        time_ns: i64,
        latency: f64,
        network: bool,
    ) -> Result<State, PlanError> {
        if latency <= 0.0 || !latency.is_finite() {
            return Ok(state.clone());
        }
        let n = world.vertices();
        let at = time_ns + (latency * 1e9).round() as i64;
        let (Some((from, _)), Some((to, velocity))) = (self.commanded(time_ns), self.commanded(at))
        else {
            return Ok(state.clone());
        };
        let ee: [f64; 3] = std::array::from_fn(|k| state.q[3 * n + k]);
        let target: [f64; 3] = std::array::from_fn(|k| ee[k] + to[k] - from[k]);
        let mut next = state.clone();
        next.q[3 * n..3 * n + 3].copy_from_slice(&target);
        next.v[3 * n..3 * n + 3].copy_from_slice(&velocity);
        if !network {
            return Ok(next);
        }
        let mut step_world = world.clone();
        step_world.dt = latency;
        let contacts = select(world, &state.q, prune).contacts;
        let asm = Assembly::new(&step_world, state, &contacts)
            .map_err(|e| PlanError::Model(format!("latency prediction: {e}")))?;
        // The EE input that gives it, before contact, the velocity reaching `goal` in one
        // step against the explicit forces on it: v* = v + Δt/m (f + u) = (goal − ee)/Δt.
        let m = world.ee_mass;
        let input = |goal: &[f64; 3]| -> [f64; 3] {
            std::array::from_fn(|k| {
                let v_needed = (goal[k] - ee[k]) / latency;
                m * (v_needed - state.v[3 * n + k]) / latency - asm.force[3 * n + k]
            })
        };
        let model_error = |e| PlanError::Model(format!("latency prediction: {e}"));
        let (moved, _) = self
            .stepper
            .step_assembled(&step_world, state, &asm, input(&target))
            .map_err(model_error)?;
        let (held, _) = self
            .stepper
            .step_assembled(&step_world, state, &asm, input(&ee))
            .map_err(model_error)?;
        for i in 0..3 * n {
            next.q[i] += moved.q[i] - held.q[i];
            next.v[i] += moved.v[i] - held.v[i];
        }
        for (s, (a, b)) in next.slip.iter_mut().zip(moved.slip.iter().zip(&held.slip)) {
            *s += a - b;
        }
        if next.q.iter().chain(&next.v).any(|x| !x.is_finite()) {
            return Err(PlanError::NonFinite("latency prediction"));
        }
        Ok(next)
    }
}
