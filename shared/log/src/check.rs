//! `knead log check` / `info`: per topic count, rate, sequence gaps and time range, and
//! whether every record decodes.

use std::collections::BTreeMap;
use std::path::Path;

use knead_blocks::BlockKind;
use mcap::records::Record;

use crate::CDR_HEADER;
use crate::error::ReadError;
use crate::reader::{StreamEnd, stream_records};

/// Figures of one topic.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TopicReport {
    /// Schema name.
    pub schema: String,
    /// Messages read.
    pub count: u64,
    /// Samples missing according to the header sequence numbers.
    pub gaps: u64,
    /// Places where at least one sample is missing.
    pub gap_events: u64,
    /// Times the sequence restarted (a producer restarted).
    pub restarts: u64,
    /// Messages whose bytes do not decode as the topic's schema.
    pub undecodable: u64,
    /// Messages that decode but fail the block's validity check (NaN, out of range).
    pub invalid: u64,
    /// First log time (UNIX ns).
    pub first_log_ns: u64,
    /// Last log time (UNIX ns).
    pub last_log_ns: u64,
    last_seq: Option<u64>,
}

impl TopicReport {
    /// Mean rate over the topic's time range (Hz); 0 with fewer than two messages.
    pub fn rate_hz(&self) -> f64 {
        if self.count < 2 || self.last_log_ns <= self.first_log_ns {
            return 0.0;
        }
        (self.count - 1) as f64 / ((self.last_log_ns - self.first_log_ns) as f64 * 1e-9)
    }

    fn add(&mut self, log_time: u64, seq: Option<u64>) {
        if self.count == 0 {
            self.first_log_ns = log_time;
        }
        self.count += 1;
        self.first_log_ns = self.first_log_ns.min(log_time);
        self.last_log_ns = self.last_log_ns.max(log_time);
        if let Some(seq) = seq {
            match self.last_seq {
                Some(last) if seq == last + 1 => {}
                Some(last) if seq > last + 1 => {
                    self.gaps += seq - last - 1;
                    self.gap_events += 1;
                }
                Some(_) => self.restarts += 1,
                // A producer that started before the recorder: its first samples are not
                // the recorder's to miss.
                None => {}
            }
            self.last_seq = Some(seq);
        }
    }
}

/// Everything `knead log check` reports.
#[derive(Debug, Clone)]
pub struct LogReport {
    /// Per topic.
    pub topics: BTreeMap<String, TopicReport>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Messages on a channel that was never declared.
    pub unknown_channel: u64,
    /// How the file ended.
    pub end: StreamEnd,
}

impl LogReport {
    /// True when the file is complete, every record decodes and no topic has a gap.
    pub fn ok(&self) -> bool {
        self.end.is_complete()
            && self.unknown_channel == 0
            && self
                .topics
                .values()
                .all(|t| t.gaps == 0 && t.undecodable == 0)
    }

    /// Messages in all topics.
    pub fn messages(&self) -> u64 {
        self.topics.values().map(|t| t.count).sum()
    }
}

/// Accumulates a [`LogReport`] from a record stream (shared by check and recover).
#[derive(Default)]
pub(crate) struct Scanner {
    schemas: BTreeMap<u16, String>,
    channels: BTreeMap<u16, (String, Option<BlockKind>)>,
    pub(crate) topics: BTreeMap<String, TopicReport>,
    pub(crate) metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub(crate) unknown_channel: u64,
}

impl Scanner {
    pub(crate) fn record(&mut self, record: &Record<'_>) {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(ch) => {
                let schema = self.schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                let kind =
                    BlockKind::from_topic(&ch.topic).filter(|k| k.info().schema_name() == schema);
                self.topics
                    .entry(ch.topic.clone())
                    .or_insert_with(|| TopicReport {
                        schema,
                        ..TopicReport::default()
                    });
                self.channels.insert(ch.id, (ch.topic.clone(), kind));
            }
            Record::Message { header, data } => {
                let Some((topic, kind)) = self.channels.get(&header.channel_id) else {
                    self.unknown_channel += 1;
                    return;
                };
                let report = self
                    .topics
                    .get_mut(topic)
                    .expect("declared with its channel");
                match kind {
                    Some(kind) => {
                        let body = data.strip_prefix(&CDR_HEADER[..]);
                        match body.filter(|b| b.len() == kind.size()) {
                            Some(body) => {
                                let seq = u64::from_le_bytes(body[0..8].try_into().expect("8"));
                                report.add(header.log_time, Some(seq));
                                if kind.validate_bytes(body).is_err() {
                                    report.invalid += 1;
                                }
                            }
                            None => {
                                report.add(header.log_time, None);
                                report.undecodable += 1;
                            }
                        }
                    }
                    None => {
                        report.add(header.log_time, None);
                        if !data.starts_with(&CDR_HEADER[..2]) {
                            report.undecodable += 1;
                        }
                    }
                }
            }
            Record::Metadata(m) => {
                self.metadata.insert(m.name.clone(), m.metadata.clone());
            }
            _ => {}
        }
    }

    pub(crate) fn finish(self, end: StreamEnd) -> LogReport {
        LogReport {
            topics: self.topics,
            metadata: self.metadata,
            unknown_channel: self.unknown_channel,
            end,
        }
    }
}

/// Reads `path` and reports on every topic.
pub fn check(path: &Path) -> Result<LogReport, ReadError> {
    let mut scanner = Scanner::default();
    let end = stream_records(path, |r| scanner.record(&r))?;
    Ok(scanner.finish(end))
}
