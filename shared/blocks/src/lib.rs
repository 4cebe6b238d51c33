//! The fixed-size blocks knead's processes exchange over iceoryx2 shared memory.
//!
//! Every block is `#[repr(C)]`, `ZeroCopySend` with an explicit type name, and holds only
//! 8-byte fields, so its bytes are exactly the body of its ROS 2 CDR encoding. Each block:
//! - starts with the common [`Header`] (sequence, stamps, two input slots, origin stamp);
//! - has fixed capacities from [`capacity`] with explicit counts;
//! - names its service and [`Qos`] once, in its [`Block`] impl;
//! - derives its ros2msg schema text (`knead_msgs/msg/<Type>`), a layout hash and a Python
//!   ctypes mirror from one descriptor ([`schema`]).
//!
//! ```
//! use knead_blocks::{Block, RobotState, boxed_zeroed, schema::Message};
//! let mut state = boxed_zeroed::<RobotState>();
//! state.ee_orientation = [0.0, 0.0, 0.0, 1.0];
//! assert!(state.validate().is_ok());
//! state.ee_position[2] = f64::NAN;
//! assert_eq!(state.validate().unwrap_err().field, "ee_position");
//! assert!(RobotState::info().ros2msg().contains("float64[3] ee_position"));
//! ```

pub mod block;
pub mod capacity;
pub mod header;
pub mod kind;
pub mod perception;
pub mod plan;
pub mod plan_sample;
pub mod python;
pub mod robot;
pub mod schema;
pub mod status;
pub mod testing;
pub mod truth;

pub use block::{Block, Qos, RejectReason, Rejection, as_bytes, boxed_zeroed, from_bytes};
pub use capacity::*;
pub use header::{HEADER_FLAG_FORWARDED, HEADER_FLAG_REPLAYED, Header, InputSlot};
pub use kind::{BlockKind, SIM_PARTICLES_SERVICE};
pub use perception::{DeformableState, PointCloud, cloud_mode, deformable_flags};
pub use plan::{Plan, plan_phase, plan_status};
pub use robot::{RobotCommand, RobotState, backend, command_kind, robot_error, robot_mode};
pub use schema::{Message, MessageInfo};
pub use status::{BridgeStatus, bridge_mode, hold_reason};
pub use truth::SimTruth;

#[doc(hidden)]
pub mod __private {
    pub use iceoryx2_bb_derive_macros::ZeroCopySend;
    pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
}
