//! Every fixed capacity of every block, in one place.
//!
//! Changing one changes the layout hash of the blocks that use it, so binaries built with
//! different capacities refuse to talk to each other.

/// Points in one [`PointCloud`](crate::PointCloud): the fine MPM preset (Δx = 3.75 mm on the
/// 6 × 6 × 4 cm block, 2 particles per axis per cell, ≈ 22k particles) fits with room to spare.
pub const MAX_POINTS: usize = 32768;

/// Vertices of the nodal network in a [`DeformableState`](crate::DeformableState) or a
/// [`SimTruth`](crate::SimTruth): a 4 × 4 × 4 lattice is the largest network a scene may use.
pub const MAX_VERTICES: usize = 64;
// `DeformableState::occluded` holds one bit per vertex.
const _: () = assert!(MAX_VERTICES <= 64);

/// Knots of a [`Plan`](crate::Plan): C3+ horizons up to N = 32.
pub const MAX_HORIZON: usize = 32;

/// Capacity of one mode bit set: contacts (touching or not) or plastic joints (sliding or not)
/// at one knot. The 64-vertex lattice has ≈ 300 joints and 64 + 64 contacts.
pub const MAX_MODE_BITS: usize = 512;

/// `u64` words per mode bit set.
pub const MODE_WORDS: usize = MAX_MODE_BITS / 64;

/// Candidate EE positions a [`Plan`](crate::Plan) reports: the current one, the reposition
/// target and the samples of one planning cycle.
pub const MAX_CANDIDATES: usize = 16;

/// Joints of a 7-DoF arm (Franka FR3 / Panda).
pub const ARM_JOINTS: usize = 7;
