//! MCAP logs of knead runs.
//!
//! One file per run, profile `ros2`: every block sample on `/knead/<service>` with its
//! ros2msg schema and CDR payload (`00 01 00 00` + the block's raw bytes), for Foxglove a
//! `/scene` channel of `foxglove_msgs/msg/SceneUpdate`, `/tf` (`FrameTransforms`), `/dough`
//! (`PointCloud`) and `/judge/surface` (the flatten judge's figures), and metadata records (`knead`: clock
//! offset, layout hashes, scene/launch files, git revision, machine). The files read with
//! any MCAP reader (Python `mcap` + `mcap-ros2-support`, `@mcap/core`, Foxglove).
//!
//! I/O stays at the edges: [`LogWriter`] writes, [`stream_records`] reads front to back
//! (working on truncated files), [`check`] and [`recover`] build on the stream.

pub mod blocks;
mod cdr;
pub mod check;
mod error;
pub mod foxglove;
pub mod reader;
pub mod recover;
pub mod scene;
pub mod stream_writer;
pub mod views;
pub mod writer;

pub use blocks::{BlockSample, BlockScan, read_blocks, read_blocks_with_metadata};
pub use cdr::CdrWriter;
pub use check::{LogReport, TopicReport, check};
pub use error::{ReadError, WriteError};
pub use foxglove::{Transform, encode_frame_transforms, encode_point_cloud, encode_top_surface};
pub use reader::{StreamEnd, stream_records};
pub use recover::{RecoverError, RecoverReport, recover};
pub use scene::{SceneFrame, encode_scene_update};
pub use views::Views;
pub use writer::{LogWriter, LogWriterOptions, RunMetadata, ViewChannel};

/// ROS 2 CDR encapsulation header: CDR, little endian, no options.
pub const CDR_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Name of the run metadata record.
pub const META_NAME: &str = "knead";

/// Key of the monotonic-to-UNIX offset (ns, decimal) in the `knead` metadata record.
pub const META_OFFSET_KEY: &str = "monotonic_to_unix_offset_ns";
