//! Writes knead blocks to MCAP, profile `ros2`: schema encoding `ros2msg`, message encoding
//! `cdr`, payload = `00 01 00 00` + the block's raw bytes, topic `/knead/<service>`,
//! `log_time` = receive time and `publish_time` = header stamp, both as UNIX-epoch ns through
//! the monotonic-to-UNIX offset stored once in the `knead` metadata record, `sequence` = the
//! header seq (low 32 bits). zstd chunks; [`LogWriter::flush`] closes the open chunk so a
//! killed writer loses at most what came after the last flush.
//!
//! The writer ([`crate::stream_writer`]) writes straight to the file (no user-space buffer),
//! one write per finished chunk: every finished chunk is in the OS page cache the moment it is
//! finished, so it survives a `kill -9` of the recorder; and it keeps no state per chunk, so
//! the recorder's memory does not grow with the run.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use knead_blocks::BlockKind;

use crate::stream_writer::StreamWriter;

use crate::error::WriteError;
use crate::foxglove::{
    DOUGH_TOPIC, POINT_CLOUD_SCHEMA_NAME, SURFACE_SCHEMA_NAME, SURFACE_TOPIC, TF_SCHEMA_NAME,
    TF_TOPIC, frame_transforms_schema, point_cloud_schema, top_surface_schema,
};
use crate::scene::{SCENE_SCHEMA_NAME, SCENE_TOPIC, scene_update_schema};

/// The channels knead writes beside the blocks, for Foxglove.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewChannel {
    /// `/scene`: a `SceneUpdate` per estimate.
    Scene = 0,
    /// `/tf`: the frames, per camera frame.
    Tf = 1,
    /// `/dough`: the particles as a `PointCloud`, per camera frame.
    Dough = 2,
    /// `/judge/surface`: the flatten judge's figures, per camera frame.
    Surface = 3,
}
use crate::{CDR_HEADER, META_NAME, META_OFFSET_KEY};

/// Settings of a [`LogWriter`].
#[derive(Debug, Clone)]
pub struct LogWriterOptions {
    /// Target uncompressed chunk size in bytes (default 128 KiB; DESIGN: 64–256 KiB).
    pub chunk_size: u64,
    /// zstd level (default 1: the recorder must keep up with ~25 MB/s of point clouds on
    /// one core; level 1 still shrinks the zero tails of partly filled blocks ~100×).
    pub zstd_level: u32,
}

impl Default for LogWriterOptions {
    fn default() -> Self {
        LogWriterOptions {
            chunk_size: 128 * 1024,
            zstd_level: 1,
        }
    }
}

/// Run metadata stored in the `knead` metadata record.
#[derive(Debug, Clone, Default)]
pub struct RunMetadata {
    /// Offset added to CLOCK_MONOTONIC ns to get UNIX-epoch ns.
    pub monotonic_to_unix_ns: i128,
    /// Other key/value pairs (scene and launch file contents, git revision, machine).
    pub entries: BTreeMap<String, String>,
}

/// An MCAP log being written.
pub struct LogWriter {
    mcap: StreamWriter<File>,
    path: PathBuf,
    block_channels: [u16; BlockKind::ALL.len()],
    view_channels: [u16; 4],
    offset_ns: i128,
}

impl LogWriter {
    /// Creates `path`, registers every block's schema and channel and the scene channel, and
    /// writes the metadata record (with every block's layout hash added).
    pub fn create(
        path: &Path,
        metadata: &RunMetadata,
        options: &LogWriterOptions,
    ) -> Result<LogWriter, WriteError> {
        let file = File::create(path).map_err(|source| WriteError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let io_err = |source| WriteError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut mcap = StreamWriter::new(
            file,
            "ros2",
            concat!("knead-log ", env!("CARGO_PKG_VERSION")),
            options.chunk_size as usize,
            options.zstd_level as i32,
        )
        .map_err(io_err)?;
        let mut block_channels = [0u16; BlockKind::ALL.len()];
        for (i, kind) in BlockKind::ALL.into_iter().enumerate() {
            let info = kind.info();
            let schema = mcap
                .add_schema(&info.schema_name(), "ros2msg", info.ros2msg().as_bytes())
                .map_err(io_err)?;
            block_channels[i] = mcap
                .add_channel(schema, &kind.topic(), "cdr")
                .map_err(io_err)?;
        }
        let mut view_channels = [0u16; 4];
        for (i, (name, text, topic)) in [
            (SCENE_SCHEMA_NAME, scene_update_schema(), SCENE_TOPIC),
            (TF_SCHEMA_NAME, frame_transforms_schema(), TF_TOPIC),
            (POINT_CLOUD_SCHEMA_NAME, point_cloud_schema(), DOUGH_TOPIC),
            (SURFACE_SCHEMA_NAME, top_surface_schema(), SURFACE_TOPIC),
        ]
        .into_iter()
        .enumerate()
        {
            let schema = mcap
                .add_schema(name, "ros2msg", text.as_bytes())
                .map_err(io_err)?;
            view_channels[i] = mcap.add_channel(schema, topic, "cdr").map_err(io_err)?;
        }

        let mut entries = metadata.entries.clone();
        entries.insert(
            META_OFFSET_KEY.to_string(),
            metadata.monotonic_to_unix_ns.to_string(),
        );
        for kind in BlockKind::ALL {
            let info = kind.info();
            entries.insert(
                format!("layout_hash.{}", info.name),
                format!("{:016x}", info.layout_hash()),
            );
        }
        mcap.write_metadata(META_NAME, &entries).map_err(io_err)?;
        Ok(LogWriter {
            mcap,
            path: path.to_path_buf(),
            block_channels,
            view_channels,
            offset_ns: metadata.monotonic_to_unix_ns,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Converts a monotonic stamp to UNIX-epoch ns.
    pub fn to_unix_ns(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i128 + self.offset_ns).clamp(0, u64::MAX as i128) as u64
    }

    /// Writes one block sample (`bytes` = the block's raw bytes) received at `recv_ns`
    /// (CLOCK_MONOTONIC).
    pub fn write_block(
        &mut self,
        kind: BlockKind,
        bytes: &[u8],
        recv_ns: u64,
    ) -> Result<(), WriteError> {
        let expected = kind.size();
        if bytes.len() != expected {
            return Err(WriteError::BadLength {
                block: kind.info().name,
                got: bytes.len(),
                expected,
            });
        }
        let seq = u64::from_le_bytes(bytes[0..8].try_into().expect("8 bytes"));
        let stamp = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        let (log_time, publish_time) = (self.to_unix_ns(recv_ns), self.to_unix_ns(stamp));
        let channel = self.block_channels[kind as usize];
        self.mcap
            .write_message(
                channel,
                seq as u32,
                log_time,
                publish_time,
                &CDR_HEADER,
                bytes,
            )
            .map_err(|source| WriteError::Io {
                path: self.path.clone(),
                source,
            })
    }

    /// Writes one `/scene` message (an encoded `SceneUpdate`, header included).
    pub fn write_scene(
        &mut self,
        cdr: &[u8],
        seq: u32,
        stamp_ns: u64,
        recv_ns: u64,
    ) -> Result<(), WriteError> {
        self.write_view(ViewChannel::Scene, cdr, seq, stamp_ns, recv_ns)
    }

    /// Writes one message of a view channel (`/scene`, `/tf`, `/dough`, `/judge/surface`; CDR header included),
    /// its publish time `stamp_ns` and log time `recv_ns` (CLOCK_MONOTONIC) in UNIX time.
    pub fn write_view(
        &mut self,
        channel: ViewChannel,
        cdr: &[u8],
        seq: u32,
        stamp_ns: u64,
        recv_ns: u64,
    ) -> Result<(), WriteError> {
        let (log_time, publish_time) = (self.to_unix_ns(recv_ns), self.to_unix_ns(stamp_ns));
        self.mcap
            .write_message(
                self.view_channels[channel as usize],
                seq,
                log_time,
                publish_time,
                &[],
                cdr,
            )
            .map_err(|source| WriteError::Io {
                path: self.path.clone(),
                source,
            })
    }

    /// Adds a metadata record (closes the open chunk).
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        self.mcap
            .write_metadata(name, &entries)
            .map_err(|source| WriteError::Io {
                path: self.path.clone(),
                source,
            })
    }

    /// Closes the open chunk and hands it to the OS: the file is readable up to here even if
    /// the process is killed next.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.mcap.flush().map_err(|source| WriteError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Writes the summary and footer.
    pub fn finish(self) -> Result<(), WriteError> {
        self.mcap.finish().map_err(|source| WriteError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(())
    }
}
