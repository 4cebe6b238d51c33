//! `knead-recorder`: writes every sample of every knead service to one MCAP file per run.
//!
//! See [`recorder`] for how it keeps up without ever blocking a producer, and how it counts
//! what it could not keep.

pub mod recorder;
pub mod stats;

pub use recorder::{
    RecorderConfig, RecorderError, Taps, open_taps, open_taps_buffered, record, run,
};
pub use stats::{RecorderStats, TopicStats};
