//! The 1 kHz bridge (`knead-bridge`): one tick per robot state — newest plan, cubic Hermite
//! interpolation in scene time ([`interp`]), Cartesian impedance with the planned force as
//! feed-forward, limits, and the safety state machine it owns ([`core`]) — to `knead-sim` over
//! shared memory, or to a Franka over FCI ([`fci`]).

pub mod core;
pub mod fci;
pub mod interp;
pub mod kinematics;
pub mod scenario;

pub use core::{BridgeCore, BridgeSettings, TickOutput};
pub use interp::{PlanSample, sample};
