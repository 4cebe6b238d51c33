//! The planner's output: an EE trajectory with forces and predicted modes.

use crate::__private::ZeroCopySend;
use crate::capacity::{MAX_CANDIDATES, MAX_HORIZON, MODE_WORDS};
use crate::header::Header;
use crate::message;

/// `Plan::status`.
pub mod plan_status {
    /// C3+ ran its iterations and the final QP succeeded.
    pub const SOLVED: u64 = 0;
    /// The solve ran over its budget: this is the best iterate so far.
    pub const OVER_BUDGET: u64 = 1;
    /// The QP failed: the knots hold the robot where it is.
    pub const FAILED: u64 = 2;
}

/// `Plan::phase`: the task phase logic of the planner.
pub mod plan_phase {
    /// Moving to the dough.
    pub const APPROACH: u64 = 0;
    /// Acting on it (pressing, pushing).
    pub const ACT: u64 = 1;
    /// Moving away after success.
    pub const RETREAT: u64 = 2;
    /// Task done, holding clear of the dough.
    pub const DONE: u64 = 3;
}

/// `Plan::mode`: what the knots do, as the sampling planner chose.
pub mod plan_mode {
    /// Act from where the EE is: the knots are C3+'s plan from the current state.
    pub const C3: u64 = 0;
    /// Move to a better candidate, clear of the dough (up, across, down): no C3+ knots.
    pub const REPOSITION: u64 = 1;
    /// Leave the dough: the estimate says the task holds.
    pub const RETREAT: u64 = 2;
    /// Hold clear of the dough: done.
    pub const DONE: u64 = 3;
}

/// `Plan::mode_reason`: why the planner is in its mode.
pub mod plan_reason {
    /// Unchanged since the last plan.
    pub const KEPT: u64 = 0;
    /// The first approach from above.
    pub const FIRST_APPROACH: u64 = 1;
    /// A sample's predicted gain beat the current one's by the hysteresis.
    pub const BETTER_SAMPLE: u64 = 2;
    /// Acting made no progress on the estimate over the stall window.
    pub const STALL: u64 = 3;
    /// The repositioning move arrived.
    pub const ARRIVED: u64 = 4;
    /// The estimate says the task holds.
    pub const TASK_HOLDS: u64 = 5;
    /// Done, but the estimate says the task no longer holds.
    pub const TASK_LOST: u64 = 6;
    /// At the retreat point.
    pub const RETREATED: u64 = 7;
    /// The largest code.
    pub const MAX: u64 = 7;

    /// The code's name (JSON, logs, `/scene`).
    pub fn name(code: u64) -> &'static str {
        match code {
            KEPT => "kept",
            FIRST_APPROACH => "first_approach",
            BETTER_SAMPLE => "better_sample",
            STALL => "stall",
            ARRIVED => "arrived",
            TASK_HOLDS => "task_holds",
            TASK_LOST => "task_lost",
            RETREATED => "retreated",
            _ => "unknown",
        }
    }
}

message! {
    /// A plan: knot k is at scene time `first_knot_time_ns + k · knot_dt_ns`.
    pub struct Plan as "knead_msgs/msg/Plan" {
        /// Common header (input 0: the estimate, input 1: the robot state).
        pub header: Header,
        /// Number of valid knots.
        pub knot_count: u64,
        /// Scene time of knot 0 (ns): the input's scene time plus the measured solve time.
        pub first_knot_time_ns: i64,
        /// Time between knots (ns).
        pub knot_dt_ns: i64,
        /// EE position per knot (m), x y z interleaved.
        pub ee_position: [f64; 3 * MAX_HORIZON],
        /// EE velocity per knot (m/s).
        pub ee_velocity: [f64; 3 * MAX_HORIZON],
        /// Planned EE force per knot (N): the bridge's feed-forward.
        pub ee_force: [f64; 3 * MAX_HORIZON],
        /// Number of modelled contacts (bits used per knot in `contact_modes`).
        pub contact_count: u64,
        /// Number of plastic joints (bits used per knot in `plastic_modes`).
        pub plastic_count: u64,
        /// Per knot, bit j set = contact j predicted touching; words k·MODE_WORDS ...
        pub contact_modes: [u64; MODE_WORDS * MAX_HORIZON],
        /// Per knot, bit j set = plastic joint j predicted sliding.
        pub plastic_modes: [u64; MODE_WORDS * MAX_HORIZON],
        /// Bit j set = contact j of the full set kept after pruning.
        pub contacts_kept: [u64; MODE_WORDS],
        /// Translational and rotational stiffness to use (0 = the bridge's default).
        pub stiffness: [f64; 6],
        /// Damping to use (0 = 2√K).
        pub damping: [f64; 6],
        /// Cost of the returned plan.
        pub cost: f64,
        /// Complementarity violation at knot 0.
        pub complementarity_violation: f64,
        /// ADMM iterations run.
        pub iterations: u64,
        /// Measured solve time (ns).
        pub solve_ns: u64,
        /// plan_status::* constant.
        pub status: u64,
        /// plan_phase::* constant.
        pub phase: u64,
        /// plan_mode::* constant.
        pub mode: u64,
        /// plan_reason::* constant: why the planner entered `mode` (KEPT while it stays).
        pub mode_reason: u64,
        /// Candidates of this cycle (0: the current EE position, then the reposition target
        /// if any, then the samples).
        pub candidate_count: u64,
        /// Their EE positions (m), x y z interleaved.
        pub candidate_positions: [f64; 3 * MAX_CANDIDATES],
        /// Their compared costs: C3+'s predicted task cost from the candidate plus the
        /// travel to it (lower is better).
        pub candidate_costs: [f64; MAX_CANDIDATES],
        /// The candidate the plan acts from or moves to.
        pub chosen_candidate: u64,
        /// Where a repositioning move ends (m); the EE position otherwise.
        pub target_position: [f64; 3],
    }
}
