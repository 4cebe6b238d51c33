//! CPU MLS-MPM for elastoplastic dough (paper §VI-A's validation simulator, on two cores).
//!
//! * [`MpmSolver`]: the step — quadratic B-splines, APIC transfers, fixed-corotated elasticity
//!   with a von Mises return map in Hencky strain ([`MpmMaterial`]), a table plane and an
//!   end-effector [`Sphere`] with Coulomb friction, two-way coupled through the grid's momentum
//!   exchange; CFL-limited substeps that divide the caller's period exactly.
//! * [`Particles`]: structure of arrays, sampled on a lattice ([`Particles::block`]).
//! * Work splits over a fixed number of threads ([`MpmSettings::threads`]) into fixed particle
//!   and node ranges whose partial grids are summed in a fixed order: a run is deterministic for
//!   a given thread count. The threads are a small persistent team of std threads (not
//!   `std::thread::scope`, which spawns per call, nor rayon, whose injector allocates every 63
//!   calls from outside its pool): a substep is ≈ 1 ms in three phases, workers spin ≤ 200 µs
//!   for the next phase before parking, and handing out a phase allocates nothing.
//! * Nothing allocates per substep: the grid grows its buffers only when the dough's bounding
//!   box outgrows every earlier one.

mod grid;
mod material;
mod math;
mod particles;
mod pool;
mod settings;
mod solver;
mod sphere;

pub use material::MpmMaterial;
pub use math::{Svd3, svd3, svd3_from};
pub use particles::Particles;
pub use settings::{MAX_THREADS, MpmSettings, SettingsError, validate_material};
pub use solver::{MpmSolver, TickReport};
pub use sphere::{ImpedanceTarget, Sphere, SphereDrive};
