//! The bridge's report at every tick.

use crate::__private::ZeroCopySend;
use crate::header::Header;
use crate::message;

/// `BridgeStatus::mode`.
pub mod bridge_mode {
    /// No plan received yet: holding the initial pose.
    pub const WAITING: u64 = 0;
    /// Following the plan.
    pub const ARMED: u64 = 1;
    /// Latched hold (see `hold_reason`).
    pub const HOLD: u64 = 2;
}

/// `BridgeStatus::hold_reason`.
pub mod hold_reason {
    /// Not holding.
    pub const NONE: u64 = 0;
    /// The newest plan is older than the staleness budget.
    pub const STALE_PLAN: u64 = 1;
    /// The planner's node is dead.
    pub const PLANNER_DEAD: u64 = 2;
    /// A plan contained NaN/inf or out-of-range values.
    pub const BAD_PLAN: u64 = 3;
    /// A robot state contained NaN/inf or out-of-range values.
    pub const BAD_STATE: u64 = 4;
    /// The target left the workspace box.
    pub const WORKSPACE: u64 = 5;
    /// The measured external force exceeded its threshold.
    pub const EXTERNAL_FORCE: u64 = 6;
    /// The robot reported an error.
    pub const ROBOT_ERROR: u64 = 7;
    /// Shutdown requested.
    pub const SHUTDOWN: u64 = 8;
}

message! {
    /// Per-tick report of the 1 kHz bridge loop.
    pub struct BridgeStatus as "knead_msgs/msg/BridgeStatus" {
        /// Common header (input 0: robot state, input 1: plan).
        pub header: Header,
        /// bridge_mode::* constant.
        pub mode: u64,
        /// hold_reason::* constant.
        pub hold_reason: u64,
        /// Robot state received → command published (ns).
        pub compute_ns: u64,
        /// Wake-up lateness of the loop against the state's publish stamp (ns).
        pub lateness_ns: i64,
        /// Ticks run.
        pub ticks: u64,
        /// Ticks on which the plan was stale.
        pub stale_plans: u64,
        /// Input samples rejected (NaN, out of range).
        pub rejected_samples: u64,
        /// Ticks on which a limit saturated the command.
        pub saturations: u64,
        /// Mode transitions so far.
        pub transitions: u64,
        /// Sequence number of the plan in use (0 = none).
        pub plan_seq: u64,
        /// Target position commanded this tick (m).
        pub target_position: [f64; 3],
        /// Position error target − measured (m).
        pub tracking_error: [f64; 3],
    }
}
