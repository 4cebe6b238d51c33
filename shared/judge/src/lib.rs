//! Task results judged on the simulator's truth — every MPM particle, every camera frame
//! (`sim/particles`) — by measures a user would accept, never by what the controller
//! estimates or stops on.
//!
//! - **Flatten** ([`flatten_metrics`]): the top surface as a height map of 5 mm columns over
//!   the footprint, each column's height that of its highest particle centre above the table.
//!   Column p50 / p90 / max, footprint area, particle count. *Holds* when p90 ≤ target +
//!   tolerance and max ≤ target + 2·tolerance.
//! - **Push** ([`push_metrics`]): the particles' centroid against the target (its error) and
//!   the yaw of the footprint's principal axis. *Holds* when the centroid error ≤ tolerance.
//!
//! A task is **reached** when it holds on every frame of the last second of the log or
//! longer, up to the end; `reached_at_s` is the start of that final run ([`Judge`]). A run
//! that met the condition earlier and lost it again is not reached (its first 1 s hold is
//! reported as `first_held_s`). A frame with fewer particles than the first means the
//! simulator lost dough: the judge counts it and the task is not reached.
//!
//! ```
//! use knead_judge::{flatten_metrics, HeightMap};
//! // Four particles in two 5 mm columns: heights 10 and 20 mm.
//! let points = [0.001, 0.001, 0.010, 0.002, 0.001, 0.004, 0.006, 0.001, 0.020, 0.007, 0.002, 0.001];
//! let mut map = HeightMap::default();
//! let m = flatten_metrics(&points, 0.0, &mut map);
//! assert_eq!(m.columns, 2);
//! assert!((m.max - 0.020).abs() < 1e-12);
//! ```

mod judge;
mod metrics;

pub use judge::{Frame, Judge, JudgeTask, Verdict};
pub use metrics::{
    COLUMN, FlattenMetrics, HeightMap, PushMetrics, flatten_metrics, percentile, push_metrics,
};
