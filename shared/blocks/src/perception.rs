//! Sensor data and the estimator's output.

use crate::__private::ZeroCopySend;
use crate::capacity::{MAX_POINTS, MAX_VERTICES};
use crate::header::Header;
use crate::message;

/// `PointCloud::mode`.
pub mod cloud_mode {
    /// All MPM particles.
    pub const PARTICLES: u64 = 0;
    /// A synthetic depth camera: visible surface points only, with noise and dropout.
    pub const DEPTH: u64 = 1;
}

/// `DeformableState::flags` bits.
pub mod deformable_flags {
    /// Too few points to estimate the vertices: positions are the last good ones and must not
    /// be planned on.
    pub const TOO_FEW_POINTS: u64 = 1 << 0;
    /// Velocities are not yet valid (first frame after a (re)start).
    pub const NO_VELOCITY: u64 = 1 << 1;
    /// The EE hid some vertices from the camera (`DeformableState::occluded` says which):
    /// their positions are the last ones seen.
    pub const OCCLUDED: u64 = 1 << 2;
    /// A depth frame with no EE pose within 2 ms of it to mask the sphere by: the EE's own
    /// returns may be in the estimate, which must not be planned on.
    pub const UNMASKED: u64 = 1 << 3;
    /// No camera frame for longer than the estimator's stale-input budget (the camera
    /// stopped or vanished): the last estimate, republished so consumers and the log see the
    /// silence; it must not be planned on.
    pub const STALE_INPUT: u64 = 1 << 4;
}

message! {
    /// A point cloud, world frame: `points[3 i .. 3 i + 3]` is point i, for i < `count`.
    pub struct PointCloud as "knead_msgs/msg/PointCloud" {
        /// Common header.
        pub header: Header,
        /// Number of valid points.
        pub count: u64,
        /// cloud_mode::* constant.
        pub mode: u64,
        /// Camera pose in the world (x, y, z, qx, qy, qz, qw); zero for particle clouds.
        pub camera_pose: [f64; 7],
        /// Depth noise σ (m) the cloud was generated with (0 for particles).
        pub noise_sigma: f64,
        /// Point coordinates (m), x y z interleaved.
        pub points: [f64; 3 * MAX_POINTS],
    }
}

message! {
    /// The estimator's view of the dough: vertex positions and velocities of the nodal network.
    pub struct DeformableState as "knead_msgs/msg/DeformableState" {
        /// Common header (input 0: the point cloud).
        pub header: Header,
        /// Number of vertices.
        pub vertex_count: u64,
        /// Points the estimate was computed from.
        pub point_count: u64,
        /// deformable_flags::* bits.
        pub flags: u64,
        /// Bit i set: the EE hid vertex i from the camera in this frame; its position is the
        /// last one seen, not a measurement.
        pub occluded: u64,
        /// Quality figure: RMS distance (m) of the points to the estimated hull's faces.
        pub quality: f64,
        /// Vertex positions (m), x y z interleaved.
        pub positions: [f64; 3 * MAX_VERTICES],
        /// Vertex velocities (m/s), x y z interleaved.
        pub velocities: [f64; 3 * MAX_VERTICES],
    }
}
