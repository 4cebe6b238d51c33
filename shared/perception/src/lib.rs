//! Vertex extraction for the dough's nodal network (paper §VI, Fig. 3).
//!
//! * [`VertexLayout`]: which points belong to which vertex, and the direction of its extreme —
//!   the paper's rule for the 8-vertex body and its documented generalisation for lattices.
//! * [`extreme_points`]: exact extremes of a particle set (the simulator's ground truth).
//! * [`DepthCamera`]: a synthetic depth camera — pinhole, z-buffer of particle splats and the
//!   EE sphere, visible surface only, Gaussian depth noise, dropout and flying-pixel outliers.
//! * [`VertexEstimator`]: the estimator's core — from particles (exact) or a depth cloud
//!   (robust extremes, the occluded bottom bounded by the table), velocities by a filtered
//!   difference, a quality figure, and a refusal when too few points are seen.
//! * [`EeMask`]: the EE sphere in the camera's view — its points removed, the vertices it
//!   hides flagged.
//! * [`fit_sphere`], [`solve_camera_pose`]: camera-to-robot calibration on the EE sphere, no
//!   marker; [`Extrinsics`]: the file it writes and the camera service reads.

mod calibration;
mod camera;
mod estimator;
mod extreme;
mod extrinsics;
mod layout;
mod mask;
mod rng;

/// Most vertices a layout may have (the blocks' `MAX_VERTICES`).
pub const MAX_LAYOUT_VERTICES: usize = 64;

pub use calibration::{
    CalibrationError, CalibrationSettings, CameraPose, PoseFit, SphereFit, fit_sphere,
    solve_camera_pose,
};
pub use camera::{CameraSettings, DepthCamera};
pub use estimator::{Estimate, EstimatorSettings, VertexEstimator};
pub use extreme::{RobustExtractor, RobustSettings, assign, bounds_of, extreme_points, point};
pub use extrinsics::{Extrinsics, ExtrinsicsError, FitSummary, ORTHONORMAL_TOLERANCE};
pub use layout::{Assignment, LayoutError, VertexLayout, bounds};
pub use mask::{EeMask, Sphere};
pub use rng::NoiseRng;
