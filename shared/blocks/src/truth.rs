//! Ground truth from the simulator, for error measurement only: no stage may plan on it.

use crate::__private::ZeroCopySend;
use crate::capacity::MAX_VERTICES;
use crate::header::Header;
use crate::message;

message! {
    /// Ground-truth figures of the MPM dough at a camera frame.
    pub struct SimTruth as "knead_msgs/msg/SimTruth" {
        /// Common header.
        pub header: Header,
        /// Number of extreme points (vertices of the scene's network).
        pub vertex_count: u64,
        /// Extreme points of all particles (m), x y z interleaved.
        pub extreme_points: [f64; 3 * MAX_VERTICES],
        /// Particle centroid (m).
        pub centroid: [f64; 3],
        /// Mean height of the highest 10% of particles (m).
        pub top_surface_height: f64,
        /// Mean height of the top extreme points (m): what the 8-vertex model represents.
        pub top_extreme_height: f64,
        /// Number of particles.
        pub particle_count: u64,
        /// EE sphere position (m).
        pub ee_position: [f64; 3],
        /// Contact force of the dough on the EE sphere (N).
        pub ee_contact_force: [f64; 3],
        /// Real-time factor of the simulator since start (scene time / wall time).
        pub realtime_factor: f64,
        /// Scene seconds per wall second the sim is paced to (1: real time); 0 when it runs
        /// unpaced (free-running or lockstep), where `overruns` and `max_lag_ns` are 0.
        pub pace: f64,
        /// Robot periods since start whose state was published after the wall time it stands
        /// for (start + scene time / pace): the MPM (or the machine) could not keep up.
        pub overruns: u64,
        /// The largest such lateness so far (ns); 0 when none was late.
        pub max_lag_ns: i64,
        /// Robot periods since start whose own work (step, camera, publishing) took longer
        /// than their slot (period / pace); one such can make the next periods late too.
        pub slow_periods: u64,
        /// robot_error::* bits the simulated robot has raised.
        pub fault_flags: u64,
    }
}
