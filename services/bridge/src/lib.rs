//! The 1 kHz bridge (`knead-bridge`): one tick per robot state — newest plan, cubic Hermite
//! interpolation in scene time ([`knead_blocks::plan_sample`]), Cartesian impedance with the planned force as
//! feed-forward, limits, and the safety state machine it owns ([`core`]) — to `knead-sim` over
//! shared memory, or to a Franka over FCI ([`fci`]).

pub mod core;
pub mod fci;
pub mod kinematics;
pub mod scenario;

pub use core::{BridgeCore, BridgeSettings, TickOutput};
pub use knead_blocks::plan_sample::{PlanSample, sample};
