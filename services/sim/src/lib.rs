//! The world simulator (`knead-sim`): CPU MPM dough, the end-effector sphere driven by the
//! bridge's Cartesian impedance law, a camera, and ground truth — standing in for the robot and
//! the camera. [`SimWorld`] is the I/O-free world; [`service`] is its bus loop; `knead sim
//! run` drives the same world from a scripted path.

pub mod service;
pub mod world;

pub use service::{LoopOptions, LoopStats, Ports, run_loop};
pub use world::{PERIOD_S, Pacing, Preset, SimError, SimWorld, Watchdog, block_box};
