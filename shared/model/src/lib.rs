//! The paper's dynamics: elastoplastic nodal networks in one LCP with external contacts.
//!
//! - [`network`]: vertices and elastoplastic joints (`spring`, `slider`, `parallel`,
//!   `series`, `hardening`);
//! - [`builders`]: the 8-vertex / 18-joint cube and n³ lattices, spring constants from E by
//!   the per-tetrahedron least-squares fit ([`stiffness`]) and yield forces by eq. (8);
//! - [`world`]: the scene's physics and the state layout;
//! - [`assembly`] and [`step`]: one time step, eqs. (3)–(6);
//! - [`joint_law`]: a single joint under prescribed motion (paper Fig. 2).

pub mod assembly;
pub mod builders;
pub mod joint_law;
pub mod lcs;
pub mod network;
pub mod scene;
pub mod scene_sim;
pub mod scene_task;
pub mod step;
pub mod stiffness;
pub mod world;

pub use builders::{Material, cube, lattice};
pub use network::{Element, Joint, Network};
pub use scene::{Scene, SceneError, load_scene, parse_scene};
pub use step::{StepError, StepReport, Stepper, step_lcp};
pub use world::{ContactSet, State, World};
