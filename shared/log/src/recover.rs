//! `knead log recover`: rewrites a file whose writer was killed. Every record of every
//! completed chunk is kept (a chunk is kept only if its CRC checks), the rest is reported.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use mcap::{Compression, WriteOptions, Writer};
use thiserror::Error;

use crate::check::{LogReport, Scanner};
use crate::error::ReadError;
use crate::reader::{StreamEnd, complete_prefix_len, stream_records};

/// Recovering a file failed.
#[derive(Debug, Error)]
pub enum RecoverError {
    /// The input could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The input has no readable MCAP content at all.
    #[error("{path} holds no readable MCAP records: {detail}")]
    NothingReadable {
        /// Input file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// The output could not be written.
    #[error("cannot write {path}: {detail}")]
    Write {
        /// Output file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
}

/// What recovery kept and lost.
#[derive(Debug, Clone)]
pub struct RecoverReport {
    /// The kept content, as `knead log check` sees it.
    pub kept: LogReport,
    /// Bytes of the input.
    pub input_bytes: u64,
    /// Bytes of the input after the last complete top-level record (the open chunk of a
    /// killed writer): lost.
    pub lost_bytes: u64,
}

/// Rewrites `input` to `output` with every readable record and a proper summary.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecoverError> {
    let input_bytes = std::fs::metadata(input)
        .map_err(|source| ReadError::Io {
            path: input.to_path_buf(),
            source,
        })?
        .len();
    let write_err = |detail: String| RecoverError::Write {
        path: output.to_path_buf(),
        detail,
    };
    let file = File::create(output).map_err(|e| write_err(e.to_string()))?;
    let mut writer: Writer<File> = WriteOptions::new()
        .profile("ros2")
        .library(concat!("knead-log recover ", env!("CARGO_PKG_VERSION")))
        .compression(Some(Compression::Zstd))
        .compression_level(1)
        .chunk_size(Some(128 * 1024))
        .compression_threads(0)
        .create(file)
        .map_err(|e| write_err(e.to_string()))?;

    let mut scanner = Scanner::default();
    let mut schema_map: BTreeMap<u16, u16> = BTreeMap::new();
    let mut channel_map: BTreeMap<u16, u16> = BTreeMap::new();
    let mut first_error: Option<String> = None;
    let mut records = 0u64;
    let end = stream_records(input, |record| {
        records += 1;
        scanner.record(&record);
        if first_error.is_some() {
            return;
        }
        let result = match &record {
            Record::Schema { header, data } => writer
                .add_schema(&header.name, &header.encoding, data)
                .map(|id| {
                    schema_map.insert(header.id, id);
                }),
            Record::Channel(ch) => {
                let schema = schema_map.get(&ch.schema_id).copied().unwrap_or(0);
                writer
                    .add_channel(schema, &ch.topic, &ch.message_encoding, &ch.metadata)
                    .map(|id| {
                        channel_map.insert(ch.id, id);
                    })
            }
            Record::Message { header, data } => match channel_map.get(&header.channel_id) {
                Some(&channel_id) => writer.write_to_known_channel(
                    &MessageHeader {
                        channel_id,
                        ..*header
                    },
                    data,
                ),
                None => Ok(()),
            },
            Record::Metadata(m) => writer.write_metadata(m),
            _ => Ok(()),
        };
        if let Err(e) = result {
            first_error = Some(e.to_string());
        }
    })?;
    if let Some(e) = first_error {
        return Err(write_err(e));
    }
    if records == 0 {
        let detail = match &end {
            StreamEnd::Complete => "empty file".to_string(),
            StreamEnd::Truncated { detail, .. } | StreamEnd::Corrupt { detail, .. } => {
                detail.clone()
            }
        };
        drop(writer);
        let _ = std::fs::remove_file(output);
        return Err(RecoverError::NothingReadable {
            path: input.to_path_buf(),
            detail,
        });
    }
    let consumed = match &end {
        StreamEnd::Complete => input_bytes,
        _ => complete_prefix_len(input)?,
    };
    let mut recovery = BTreeMap::new();
    recovery.insert("source".to_string(), input.display().to_string());
    recovery.insert("source_end".to_string(), format!("{end:?}"));
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "knead.recovery".to_string(),
            metadata: recovery,
        })
        .map_err(|e| write_err(e.to_string()))?;
    writer.finish().map_err(|e| write_err(e.to_string()))?;
    Ok(RecoverReport {
        kept: scanner.finish(end),
        input_bytes,
        lost_bytes: input_bytes.saturating_sub(consumed),
    })
}
