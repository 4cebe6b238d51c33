//! Streaming reads of an MCAP file, front to back, without the summary section: works on a
//! file whose writer was killed. Chunks are CRC-checked before any of their records are
//! handed out, so a half-written chunk yields nothing rather than garbage.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::ReadError;

/// How a stream ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StreamEnd {
    /// Footer and end magic read: the file is complete.
    Complete,
    /// The file ends early (a killed writer): every record before `at_byte` was read.
    Truncated {
        /// Bytes of the file that were consumed.
        at_byte: u64,
        /// What the reader expected next.
        detail: String,
    },
    /// Bytes that are not valid MCAP (wrong magic, bad CRC, malformed record).
    Corrupt {
        /// Approximate byte offset of the failure.
        at_byte: u64,
        /// What was wrong.
        detail: String,
    },
}

/// As a person reads it: `complete`, `truncated after byte N (…)`, `corrupt near byte N: …`.
impl std::fmt::Display for StreamEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StreamEnd::Complete => f.write_str("complete"),
            StreamEnd::Truncated { at_byte, detail } => {
                write!(f, "truncated after byte {at_byte} ({detail})")
            }
            StreamEnd::Corrupt { at_byte, detail } => {
                write!(f, "corrupt near byte {at_byte}: {detail}")
            }
        }
    }
}

impl StreamEnd {
    /// True for a complete file.
    pub fn is_complete(&self) -> bool {
        matches!(self, StreamEnd::Complete)
    }
}

/// Reads `path` front to back, calling `on_record` for every record outside and inside
/// chunks (chunks themselves are not reported). I/O errors opening or reading the file are
/// errors; everything wrong inside it is reported in the returned [`StreamEnd`].
pub fn stream_records(
    path: &Path,
    mut on_record: impl FnMut(Record<'_>),
) -> Result<StreamEnd, ReadError> {
    stream(path, false, |opcode, data| {
        match mcap::parse_record(opcode, data) {
            Ok(record) => {
                on_record(record);
                Ok(())
            }
            Err(e) => Err(format!("malformed record (opcode 0x{opcode:02x}): {e}")),
        }
    })
}

/// Bytes at the start of `path` made of whole top-level records (chunks counted whole,
/// not decompressed): what a recovery can keep at most. The rest of the file is lost.
pub fn complete_prefix_len(path: &Path) -> Result<u64, ReadError> {
    let mut len = MAGIC_LEN;
    stream(path, true, |_, data| {
        len += RECORD_OVERHEAD + data.len() as u64;
        Ok(())
    })?;
    Ok(len)
}

/// Opcode (1 byte) and length (8 bytes) before every record's body.
const RECORD_OVERHEAD: u64 = 9;
/// The leading magic.
const MAGIC_LEN: u64 = 8;

fn stream(
    path: &Path,
    emit_chunks: bool,
    mut on_record: impl FnMut(u8, &[u8]) -> Result<(), String>,
) -> Result<StreamEnd, ReadError> {
    let io_err = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io_err)?;
    let file_len = file.metadata().map_err(io_err)?.len();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(!emit_chunks)
            .with_emit_chunks(emit_chunks)
            .with_record_length_limit(1 << 30),
    );
    let mut consumed: u64 = 0;
    let mut at_eof = false;
    loop {
        let want = match reader.next_event() {
            None => return Ok(StreamEnd::Complete),
            Some(Ok(LinearReadEvent::ReadRequest(n))) => n,
            Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                if let Err(detail) = on_record(opcode, data) {
                    return Ok(StreamEnd::Corrupt {
                        at_byte: consumed,
                        detail,
                    });
                }
                continue;
            }
            Some(Err(e)) => {
                let detail = e.to_string();
                return Ok(if at_eof || consumed >= file_len {
                    StreamEnd::Truncated {
                        at_byte: consumed,
                        detail,
                    }
                } else {
                    StreamEnd::Corrupt {
                        at_byte: consumed,
                        detail,
                    }
                });
            }
        };
        if at_eof {
            return Ok(StreamEnd::Truncated {
                at_byte: consumed,
                detail: format!("file ends after {consumed} bytes, {want} more expected"),
            });
        }
        let buf = reader.insert(want.clamp(1, 4 << 20));
        let n = file.read(buf).map_err(io_err)?;
        reader.notify_read(n);
        consumed += n as u64;
        if n == 0 {
            at_eof = true;
        }
    }
}
