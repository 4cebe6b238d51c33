//! What the gateway counts: per service, samples across the link, sequence gaps and refusals;
//! the hop's latency; the clock offset; link losses. Written as JSON at exit.

use hdrhistogram::Histogram;
use knead_blocks::BlockKind;
use serde_json::{Value, json};

/// Counts of one service sent to the peer.
#[derive(Debug, Default, Clone)]
pub struct ExportStats {
    /// Samples handed to zenoh.
    pub sent: u64,
    /// Their bytes.
    pub bytes: u64,
    /// Samples zenoh's `put` returned an error for (never retried: the peer sees a sequence
    /// gap). zenoh's *drop* congestion control drops without an error: those, too, show only
    /// as the peer's gaps.
    pub send_errors: u64,
    /// Sequence gaps in what this gateway itself received from the local service (its
    /// subscriber's buffer overflowed): samples that never reached the link.
    pub local_missing: u64,
}

/// Counts of one peer service published here.
#[derive(Debug, Clone)]
pub struct ImportStats {
    /// Samples published on the local bus.
    pub published: u64,
    /// Sequence gaps seen (each a run of missing samples).
    pub gaps: u64,
    /// Samples missing in those gaps.
    pub missing: u64,
    /// Times the peer's sequence started again from below (a restarted producer).
    pub restarts: u64,
    /// Samples refused: another layout hash than this build's.
    pub refused_layout: u64,
    /// Samples refused: a payload or attachment of the wrong size.
    pub refused_size: u64,
    /// Samples refused: sequence number 0, or the attachment's and the header's differ.
    pub refused_header: u64,
    /// Samples the local publish failed on.
    pub publish_errors: u64,
    /// Samples that arrived before the first clock estimate: not published (their stamps
    /// could not be put on this host's clock), counted here.
    pub unsynced: u64,
    /// Samples lost because the gateway's inbound queue was full.
    pub queue_full: u64,
    /// Hop: local publish − peer publish (on this host's clock), µs.
    pub hop_us: Histogram<u64>,
    /// First and last sequence numbers booked (0 before the first).
    pub first_seq: u64,
    /// See `first_seq`.
    pub last_seq: u64,
}

impl Default for ImportStats {
    fn default() -> Self {
        ImportStats {
            published: 0,
            gaps: 0,
            missing: 0,
            restarts: 0,
            refused_layout: 0,
            refused_size: 0,
            refused_header: 0,
            publish_errors: 0,
            unsynced: 0,
            queue_full: 0,
            hop_us: Histogram::new_with_bounds(1, 60_000_000, 3).expect("valid bounds"),
            first_seq: 0,
            last_seq: 0,
        }
    }
}

/// What a sequence number says about the samples before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqStep {
    /// The next one (or the first).
    Next,
    /// `missing` samples never arrived before this one.
    Gap {
        /// How many.
        missing: u64,
    },
    /// Lower than or equal to the last: the producer started again.
    Restart,
}

impl ImportStats {
    /// Books sequence number `seq` (≥ 1) against the last one.
    pub fn step(&mut self, seq: u64) -> SeqStep {
        if self.first_seq == 0 {
            self.first_seq = seq;
        }
        let step = match self.last_seq.checked_add(1) {
            _ if self.last_seq == 0 => SeqStep::Next,
            Some(next) if seq == next => SeqStep::Next,
            Some(next) if seq > next => {
                let missing = seq - next;
                self.gaps += 1;
                self.missing = self.missing.saturating_add(missing);
                SeqStep::Gap { missing }
            }
            _ => {
                self.restarts += 1;
                SeqStep::Restart
            }
        };
        self.last_seq = seq;
        step
    }

    fn json(&self, kind: BlockKind) -> Value {
        let h = &self.hop_us;
        let q = |p: f64| {
            if h.is_empty() {
                Value::Null
            } else {
                json!(h.value_at_quantile(p))
            }
        };
        json!({
            "service": kind.service(),
            "published": self.published,
            "gaps": self.gaps,
            "missing": self.missing,
            "restarts": self.restarts,
            "first_seq": self.first_seq,
            "last_seq": self.last_seq,
            "refused_layout": self.refused_layout,
            "refused_size": self.refused_size,
            "refused_header": self.refused_header,
            "publish_errors": self.publish_errors,
            "unsynced": self.unsynced,
            "queue_full": self.queue_full,
            "hop_us": {"p50": q(0.5), "p99": q(0.99), "max": if h.is_empty() { Value::Null } else { json!(h.max()) }, "count": h.len()},
        })
    }
}

/// A lost link: when it was noticed and for how long no probe came back.
#[derive(Debug, Clone, Copy)]
pub struct LinkLoss {
    /// Seconds since the gateway started when the loss was noticed.
    pub at_s: f64,
    /// Milliseconds from the last reply before the loss to the first after it (0 while still
    /// down).
    pub silent_ms: f64,
    /// The peer closed its session (it ended) rather than falling silent.
    pub peer_closed: bool,
}

/// The clock estimate at exit.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClockStats {
    /// The peer's clock minus ours (ns), if estimated.
    pub offset_ns: Option<i64>,
    /// Round trip of the probe it came from (ns).
    pub round_trip_ns: Option<u64>,
    /// Probes answered and used.
    pub probes: u64,
    /// Probes whose stamps were inconsistent.
    pub rejected: u64,
    /// Probes without an answer in time.
    pub unanswered: u64,
}

/// Everything, for `--stats-json`.
pub fn to_json(
    host: &str,
    peer: &str,
    exports: &[(BlockKind, ExportStats)],
    imports: &[(BlockKind, ImportStats)],
    clock: &ClockStats,
    losses: &[LinkLoss],
) -> Value {
    json!({
        "host": host,
        "peer": peer,
        "clock": {
            "offset_ns": clock.offset_ns,
            "round_trip_ns": clock.round_trip_ns,
            "probes": clock.probes,
            "rejected": clock.rejected,
            "unanswered": clock.unanswered,
        },
        "link": {
            "losses": losses.iter().filter(|l| !l.peer_closed).count(),
            "events": losses.iter().map(|l| json!({
                "at_s": l.at_s,
                "silent_ms": l.silent_ms,
                "kind": if l.peer_closed { "peer_closed" } else { "lost" },
            })).collect::<Vec<_>>(),
        },
        "export": exports.iter().map(|(k, s)| json!({
            "service": k.service(), "sent": s.sent, "bytes": s.bytes, "send_errors": s.send_errors,
            "local_missing": s.local_missing,
        })).collect::<Vec<_>>(),
        "import": imports.iter().map(|(k, s)| s.json(*k)).collect::<Vec<_>>(),
    })
}
