//! An MCAP writer that keeps no state per chunk, so a recorder's memory stays flat however
//! long the run (the `mcap` crate's writer keeps every chunk's index until the file ends).
//!
//! What it writes (MCAP spec, `ros2` profile): magic, Header, the Schema and Channel records,
//! then zstd Chunks of Message records (a chunk closes when its uncompressed records reach
//! `chunk_size`, and on every [`StreamWriter::flush`]), Metadata records between chunks,
//! DataEnd, and a summary of the Schemas, Channels, Statistics and Metadata indexes, Footer,
//! magic. It writes no chunk or message indexes: readers fall back to a linear scan (the
//! Python `mcap` reader does so when a summary has no chunk indexes; knead's own readers are
//! linear anyway). Each chunk carries the CRC of its uncompressed records; the data-section
//! and summary CRCs are written as 0 ("not computed"), which the spec allows.
//!
//! The open chunk is the only data a killed writer loses: closed chunks are on the OS's side
//! after a flush, and `knead log recover` rewrites such a file with a summary.

use std::collections::BTreeMap;
use std::io::Write;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const DATA_END: u8 = 0x0F;
}

/// Little-endian record field encoding into a byte buffer.
struct Fields<'a>(&'a mut Vec<u8>);

impl Fields<'_> {
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn str(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn map(&mut self, m: &BTreeMap<String, String>) -> &mut Self {
        let len: usize = m.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
        self.u32(len as u32);
        for (k, v) in m {
            self.str(k).str(v);
        }
        self
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
}

/// One record: opcode, u64 length, content.
fn record(out: &mut Vec<u8>, opcode: u8, content: impl FnOnce(&mut Fields<'_>)) {
    out.push(opcode);
    let len_at = out.len();
    out.extend_from_slice(&[0; 8]);
    content(&mut Fields(out));
    let len = (out.len() - len_at - 8) as u64;
    out[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
}

struct SchemaEntry {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct ChannelEntry {
    id: u16,
    schema: u16,
    topic: String,
    encoding: String,
}

/// The streaming writer over any `Write` (the file itself in the recorder: one write per
/// finished chunk, so finished chunks reach the OS at once).
pub struct StreamWriter<W: Write> {
    out: W,
    position: u64,
    chunk_size: usize,
    compressor: zstd::bulk::Compressor<'static>,
    /// Uncompressed records of the open chunk, and its message time range.
    chunk: Vec<u8>,
    chunk_times: Option<(u64, u64)>,
    /// Compressed chunk and record scratch, reused.
    compressed: Vec<u8>,
    scratch: Vec<u8>,
    schemas: Vec<SchemaEntry>,
    channels: Vec<ChannelEntry>,
    metadata_index: Vec<(u64, u64, String)>,
    message_count: u64,
    channel_counts: BTreeMap<u16, u64>,
    chunk_count: u32,
    times: Option<(u64, u64)>,
}

impl<W: Write> StreamWriter<W> {
    /// Starts a file: magic and Header.
    pub fn new(
        out: W,
        profile: &str,
        library: &str,
        chunk_size: usize,
        zstd_level: i32,
    ) -> std::io::Result<Self> {
        let compressor = zstd::bulk::Compressor::new(zstd_level)?;
        let mut w = StreamWriter {
            out,
            position: 0,
            chunk_size,
            compressor,
            chunk: Vec::with_capacity(chunk_size + 1024 * 1024),
            chunk_times: None,
            compressed: Vec::new(),
            scratch: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            metadata_index: Vec::new(),
            message_count: 0,
            channel_counts: BTreeMap::new(),
            chunk_count: 0,
            times: None,
        };
        w.emit_raw(MAGIC)?;
        w.scratch.clear();
        record(&mut w.scratch, op::HEADER, |f| {
            f.str(profile).str(library);
        });
        w.emit_scratch()?;
        Ok(w)
    }

    fn emit_raw(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.out.write_all(bytes)?;
        self.position += bytes.len() as u64;
        Ok(())
    }

    fn emit_scratch(&mut self) -> std::io::Result<()> {
        self.out.write_all(&self.scratch)?;
        self.position += self.scratch.len() as u64;
        Ok(())
    }

    fn schema_record(out: &mut Vec<u8>, s: &SchemaEntry) {
        record(out, op::SCHEMA, |f| {
            f.u16(s.id).str(&s.name).str(&s.encoding);
            f.u32(s.data.len() as u32).bytes(&s.data);
        });
    }

    fn channel_record(out: &mut Vec<u8>, c: &ChannelEntry) {
        record(out, op::CHANNEL, |f| {
            f.u16(c.id).u16(c.schema).str(&c.topic).str(&c.encoding);
            f.map(&BTreeMap::new());
        });
    }

    /// Adds a schema (written at once, outside any chunk); its id (from 1).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> std::io::Result<u16> {
        self.finish_chunk()?;
        let s = SchemaEntry {
            id: self.schemas.len() as u16 + 1,
            name: name.to_string(),
            encoding: encoding.to_string(),
            data: data.to_vec(),
        };
        self.scratch.clear();
        Self::schema_record(&mut self.scratch, &s);
        self.emit_scratch()?;
        let id = s.id;
        self.schemas.push(s);
        Ok(id)
    }

    /// Adds a channel on `schema` (written at once); its id (from 0).
    pub fn add_channel(
        &mut self,
        schema: u16,
        topic: &str,
        encoding: &str,
    ) -> std::io::Result<u16> {
        self.finish_chunk()?;
        let c = ChannelEntry {
            id: self.channels.len() as u16,
            schema,
            topic: topic.to_string(),
            encoding: encoding.to_string(),
        };
        self.scratch.clear();
        Self::channel_record(&mut self.scratch, &c);
        self.emit_scratch()?;
        let id = c.id;
        self.channels.push(c);
        Ok(id)
    }

    /// Appends one message to the open chunk (closing it when full). `data` is the message
    /// body in two parts (e.g. a CDR header and the block's bytes), to avoid a copy.
    pub fn write_message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        head: &[u8],
        body: &[u8],
    ) -> std::io::Result<()> {
        record(&mut self.chunk, op::MESSAGE, |f| {
            f.u16(channel).u32(sequence).u64(log_time).u64(publish_time);
            f.bytes(head).bytes(body);
        });
        self.chunk_times = Some(match self.chunk_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.times = Some(match self.times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.message_count += 1;
        *self.channel_counts.entry(channel).or_insert(0) += 1;
        if self.chunk.len() >= self.chunk_size {
            self.finish_chunk()?;
        }
        Ok(())
    }

    /// Compresses and writes the open chunk, if any.
    fn finish_chunk(&mut self) -> std::io::Result<()> {
        let Some((start, end)) = self.chunk_times.take() else {
            return Ok(());
        };
        let bound = zstd::zstd_safe::compress_bound(self.chunk.len());
        self.compressed.clear();
        self.compressed.reserve(bound);
        self.compressor
            .compress_to_buffer(&self.chunk[..], &mut self.compressed)?;
        self.scratch.clear();
        let (uncompressed, compressed) = (self.chunk.len() as u64, &self.compressed);
        // The CRC of the uncompressed records: readers check it, so a damaged chunk is
        // reported rather than decoded into wrong messages.
        let crc = crc32fast::hash(&self.chunk);
        record(&mut self.scratch, op::CHUNK, |f| {
            f.u64(start).u64(end).u64(uncompressed).u32(crc).str("zstd");
            f.u64(compressed.len() as u64).bytes(compressed);
        });
        self.emit_scratch()?;
        self.chunk.clear();
        self.chunk_count += 1;
        Ok(())
    }

    /// Writes a metadata record (after closing the open chunk).
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> std::io::Result<()> {
        self.finish_chunk()?;
        self.scratch.clear();
        record(&mut self.scratch, op::METADATA, |f| {
            f.str(name).map(entries);
        });
        let (offset, len) = (self.position, self.scratch.len() as u64);
        self.emit_scratch()?;
        self.metadata_index.push((offset, len, name.to_string()));
        Ok(())
    }

    /// Closes the open chunk and flushes the output.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.finish_chunk()?;
        self.out.flush()
    }

    /// DataEnd, the summary, Footer and magic; returns the output.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.finish_chunk()?;
        self.scratch.clear();
        record(&mut self.scratch, op::DATA_END, |f| {
            f.u32(0);
        });
        self.emit_scratch()?;
        let summary_start = self.position;
        let mut summary = Vec::new();
        for s in &self.schemas {
            Self::schema_record(&mut summary, s);
        }
        for c in &self.channels {
            Self::channel_record(&mut summary, c);
        }
        let (t0, t1) = self.times.unwrap_or((0, 0));
        let counts = &self.channel_counts;
        record(&mut summary, op::STATISTICS, |f| {
            f.u64(self.message_count)
                .u16(self.schemas.len() as u16)
                .u32(self.channels.len() as u32)
                .u32(0)
                .u32(self.metadata_index.len() as u32)
                .u32(self.chunk_count)
                .u64(t0)
                .u64(t1);
            f.u32((counts.len() * 10) as u32);
            for (ch, n) in counts {
                f.u16(*ch).u64(*n);
            }
        });
        for (offset, len, name) in &self.metadata_index {
            record(&mut summary, op::METADATA_INDEX, |f| {
                f.u64(*offset).u64(*len).str(name);
            });
        }
        self.emit_raw(&summary)?;
        self.scratch.clear();
        record(&mut self.scratch, op::FOOTER, |f| {
            f.u64(summary_start).u64(0).u32(0);
        });
        self.emit_scratch()?;
        self.emit_raw(MAGIC)?;
        self.out.flush()?;
        Ok(self.out)
    }
}
