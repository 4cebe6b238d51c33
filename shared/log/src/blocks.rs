//! Block samples out of a knead MCAP, in file order: what `knead replay` and `knead latency`
//! read. Messages of other channels (the `/scene`, foreign topics) and bodies of the wrong
//! size are skipped and counted.

use std::collections::BTreeMap;
use std::path::Path;

use knead_blocks::BlockKind;
use mcap::records::Record;

use crate::CDR_HEADER;
use crate::error::ReadError;
use crate::reader::{StreamEnd, stream_records};

/// One recorded block sample.
#[derive(Debug, Clone, Copy)]
pub struct BlockSample<'a> {
    /// Its block type.
    pub kind: BlockKind,
    /// When the recorder received it (UNIX ns).
    pub log_time: u64,
    /// The block's raw bytes (CDR body).
    pub body: &'a [u8],
}

/// What [`read_blocks`] saw besides the samples.
#[derive(Debug, Clone)]
pub struct BlockScan {
    /// How the file ended.
    pub end: StreamEnd,
    /// Messages skipped: not a block channel, or a body of the wrong size.
    pub skipped: u64,
    /// The `knead` metadata record (monotonic → UNIX offset, layout hashes, scene, …).
    pub metadata: BTreeMap<String, String>,
}

impl BlockScan {
    /// The recording's CLOCK_MONOTONIC → UNIX offset (ns), if stored.
    pub fn monotonic_to_unix_ns(&self) -> Option<i128> {
        self.metadata.get(crate::META_OFFSET_KEY)?.parse().ok()
    }
}

/// Calls `on_sample` for every block sample of `path`, in file order.
pub fn read_blocks(
    path: &Path,
    on_sample: impl FnMut(BlockSample<'_>),
) -> Result<BlockScan, ReadError> {
    read_blocks_with_metadata(path, |_| {}, on_sample)
}

/// [`read_blocks`], calling `on_metadata` with the `knead` metadata record when it comes (a
/// knead recorder writes it before the first sample, so a reader that needs the scene can
/// interpret every sample as it streams by).
pub fn read_blocks_with_metadata(
    path: &Path,
    mut on_metadata: impl FnMut(&BTreeMap<String, String>),
    mut on_sample: impl FnMut(BlockSample<'_>),
) -> Result<BlockScan, ReadError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, Option<BlockKind>> = BTreeMap::new();
    let mut skipped = 0;
    let mut metadata = BTreeMap::new();
    let end = stream_records(path, |record| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
        }
        Record::Channel(ch) => {
            let schema = schemas.get(&ch.schema_id).cloned().unwrap_or_default();
            let kind =
                BlockKind::from_topic(&ch.topic).filter(|k| k.info().schema_name() == schema);
            channels.insert(ch.id, kind);
        }
        Record::Message { header, data } => {
            let kind = channels.get(&header.channel_id).copied().flatten();
            let body = data.strip_prefix(&CDR_HEADER[..]);
            match (kind, body) {
                (Some(kind), Some(body)) if body.len() == kind.size() => on_sample(BlockSample {
                    kind,
                    log_time: header.log_time,
                    body,
                }),
                _ => skipped += 1,
            }
        }
        Record::Metadata(m) if m.name == crate::META_NAME => {
            on_metadata(&m.metadata);
            metadata = m.metadata.clone();
        }
        _ => {}
    })?;
    Ok(BlockScan {
        end,
        skipped,
        metadata,
    })
}
