//! What the recorder saw per topic: samples written and samples missed (header sequence gaps).

use knead_blocks::BlockKind;
use serde::Serialize;

/// Per-topic counters.
#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct TopicStats {
    /// Samples received and queued for writing.
    pub received: u64,
    /// Samples missed: gaps in the producer's sequence numbers (overwritten in a full buffer,
    /// or published while the recorder was not connected).
    pub missed: u64,
    /// Times the producer's sequence restarted (a restarted producer).
    pub restarts: u64,
    #[serde(skip)]
    last_seq: Option<u64>,
}

impl TopicStats {
    /// Accounts for a sample with sequence number `seq`.
    pub fn saw(&mut self, seq: u64) {
        self.received += 1;
        match self.last_seq {
            Some(last) if seq > last + 1 => self.missed += seq - last - 1,
            Some(last) if seq <= last => self.restarts += 1,
            _ => {}
        }
        self.last_seq = Some(seq);
    }
}

/// Counters of every block topic, indexed by `BlockKind as usize`.
#[derive(Debug, Default, Clone)]
pub struct RecorderStats {
    /// Per block kind.
    pub topics: [TopicStats; BlockKind::ALL.len()],
    /// `/scene` messages written.
    pub scene_messages: u64,
    /// Wall time recorded (s).
    pub seconds: f64,
}

impl RecorderStats {
    /// Total samples missed.
    pub fn missed(&self) -> u64 {
        self.topics.iter().map(|t| t.missed).sum()
    }

    /// Total samples received.
    pub fn received(&self) -> u64 {
        self.topics.iter().map(|t| t.received).sum()
    }

    /// JSON object: topic → counters, plus totals.
    pub fn to_json(&self) -> serde_json::Value {
        let mut topics = serde_json::Map::new();
        for kind in BlockKind::ALL {
            topics.insert(
                kind.topic(),
                serde_json::to_value(self.topics[kind as usize]).expect("plain struct"),
            );
        }
        serde_json::json!({
            "topics": topics,
            "received": self.received(),
            "missed": self.missed(),
            "scene_messages": self.scene_messages,
            "seconds": self.seconds,
        })
    }
}
