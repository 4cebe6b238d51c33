//! The planner's output: an EE trajectory with forces and predicted modes.

use crate::__private::ZeroCopySend;
use crate::capacity::{MAX_HORIZON, MODE_WORDS};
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
    }
}
