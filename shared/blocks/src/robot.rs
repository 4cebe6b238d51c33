//! What the robot (or the simulator standing in for it) reports, and what the bridge commands.

use crate::__private::ZeroCopySend;
use crate::capacity::ARM_JOINTS;
use crate::header::Header;
use crate::message;

/// Which backend produced a [`RobotState`] (`RobotState::backend`).
pub mod backend {
    /// `knead-sim`.
    pub const SIM: u64 = 1;
    /// A Franka over FCI.
    pub const FCI: u64 = 2;
}

/// `RobotState::mode`, after libfranka's robot modes.
pub mod robot_mode {
    /// No controller running.
    pub const IDLE: u64 = 0;
    /// A controller (the bridge) is commanding.
    pub const MOVE: u64 = 1;
    /// A reflex stopped the robot (see the error flags).
    pub const REFLEX: u64 = 2;
    /// The user stop is pressed.
    pub const USER_STOPPED: u64 = 3;
}

/// `RobotState::error_flags` bits.
pub mod robot_error {
    /// Commands stopped for more than the communication budget (20 ms / 20 packets).
    pub const COMMUNICATION: u64 = 1 << 0;
    /// A joint, Cartesian or torque limit was violated.
    pub const LIMIT: u64 = 1 << 1;
    /// A collision/contact threshold was exceeded.
    pub const COLLISION: u64 = 1 << 2;
    /// Any other error reported by the robot.
    pub const OTHER: u64 = 1 << 63;
}

/// `RobotCommand::kind`.
pub mod command_kind {
    /// Cartesian impedance about the target pose, with feed-forward wrench (sim backend).
    pub const CARTESIAN_IMPEDANCE: u64 = 0;
    /// Joint torques in `tau_joint` (FCI backend; recorded for the log).
    pub const JOINT_TORQUE: u64 = 1;
}

message! {
    /// End-effector state at 1 kHz: the clock of the whole stack.
    pub struct RobotState as "knead_msgs/msg/RobotState" {
        /// Common header.
        pub header: Header,
        /// EE position in the world frame (m).
        pub ee_position: [f64; 3],
        /// EE orientation, unit quaternion (x, y, z, w).
        pub ee_orientation: [f64; 4],
        /// EE linear velocity (m/s).
        pub ee_linear_velocity: [f64; 3],
        /// EE angular velocity (rad/s).
        pub ee_angular_velocity: [f64; 3],
        /// Measured external wrench on the EE (N, N·m), world frame.
        pub external_wrench: [f64; 6],
        /// Joint positions (rad), when `joints_valid` = 1.
        pub q: [f64; ARM_JOINTS],
        /// Joint velocities (rad/s), when `joints_valid` = 1.
        pub dq: [f64; ARM_JOINTS],
        /// Measured joint torques (N·m), when `joints_valid` = 1.
        pub tau: [f64; ARM_JOINTS],
        /// 1 when the backend reports joints (FCI), 0 otherwise (sim).
        pub joints_valid: u64,
        /// backend::* constant.
        pub backend: u64,
        /// robot_mode::* constant.
        pub mode: u64,
        /// robot_error::* bits.
        pub error_flags: u64,
    }
}

message! {
    /// The bridge's command for one robot tick.
    pub struct RobotCommand as "knead_msgs/msg/RobotCommand" {
        /// Common header (input 0: the robot state, input 1: the plan).
        pub header: Header,
        /// Target EE position (m).
        pub target_position: [f64; 3],
        /// Target EE orientation, unit quaternion (x, y, z, w).
        pub target_orientation: [f64; 4],
        /// Target EE linear velocity (m/s).
        pub target_linear_velocity: [f64; 3],
        /// Target EE angular velocity (rad/s).
        pub target_angular_velocity: [f64; 3],
        /// Cartesian stiffness: 3 translational (N/m), 3 rotational (N·m/rad).
        pub stiffness: [f64; 6],
        /// Cartesian damping: 3 translational (N·s/m), 3 rotational (N·m·s/rad).
        pub damping: [f64; 6],
        /// Feed-forward wrench (N, N·m): the planned EE force.
        pub feedforward_wrench: [f64; 6],
        /// Joint torques (N·m) for the FCI backend.
        pub tau_joint: [f64; ARM_JOINTS],
        /// command_kind::* constant.
        pub kind: u64,
        /// 1 while the bridge holds (HOLD), else 0.
        pub holding: u64,
    }
}
