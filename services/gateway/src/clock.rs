//! The clock offset to the peer host, from four-stamp probes (as NTP does).
//!
//! A probe leaves here at `t1`, arrives at the peer at `t2`, its reply leaves the peer at `t3`
//! and arrives here at `t4` (`t1`, `t4` on this host's CLOCK_MONOTONIC, `t2`, `t3` on the
//! peer's). Then `offset = ((t2 − t1) + (t3 − t4)) / 2` is the peer's clock minus ours, exact
//! when both directions take equally long, and wrong by at most half the round trip
//! `(t4 − t1) − (t3 − t2)` otherwise. Of the recent probes the one with the shortest round trip
//! is kept: queueing delay only ever adds, so it bounds the error best.

use std::collections::VecDeque;

/// One probe's stamps (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Probe {
    /// Sent here.
    pub t1: u64,
    /// Received at the peer.
    pub t2: u64,
    /// Reply sent by the peer.
    pub t3: u64,
    /// Reply received here.
    pub t4: u64,
}

impl Probe {
    /// The peer's clock minus ours (ns).
    pub fn offset_ns(&self) -> i64 {
        let a = self.t2 as i128 - self.t1 as i128;
        let b = self.t3 as i128 - self.t4 as i128;
        ((a + b) / 2) as i64
    }

    /// Round trip, less the time the peer held the probe (ns); `None` when the stamps are
    /// inconsistent (a reply before its probe, a peer that answered before it received).
    pub fn round_trip_ns(&self) -> Option<u64> {
        let here = self.t4.checked_sub(self.t1)?;
        let there = self.t3.checked_sub(self.t2)?;
        here.checked_sub(there)
    }
}

/// The current estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Offset {
    /// The peer's clock minus ours (ns).
    pub offset_ns: i64,
    /// The round trip of the probe it came from: the estimate is within half of it (ns).
    pub round_trip_ns: u64,
}

/// Minimum-round-trip filter over the last `window` probes.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    window: usize,
    probes: VecDeque<(Offset, u64)>,
    accepted: u64,
    rejected: u64,
}

impl OffsetEstimator {
    /// A filter over the last `window` (≥ 1) probes.
    pub fn new(window: usize) -> Self {
        OffsetEstimator {
            window: window.max(1),
            probes: VecDeque::with_capacity(window.max(1)),
            accepted: 0,
            rejected: 0,
        }
    }

    /// Adds a probe; inconsistent ones are counted and ignored.
    pub fn add(&mut self, probe: Probe) {
        let Some(rtt) = probe.round_trip_ns() else {
            self.rejected += 1;
            return;
        };
        if self.probes.len() == self.window {
            self.probes.pop_front();
        }
        self.probes.push_back((
            Offset {
                offset_ns: probe.offset_ns(),
                round_trip_ns: rtt,
            },
            probe.t4,
        ));
        self.accepted += 1;
    }

    /// The estimate from the probe with the shortest round trip in the window (the newest of
    /// equals); `None` before the first probe.
    pub fn estimate(&self) -> Option<Offset> {
        self.probes
            .iter()
            .rev()
            .min_by_key(|(o, _)| o.round_trip_ns)
            .map(|(o, _)| *o)
    }

    /// Probes used and probes refused as inconsistent.
    pub fn counts(&self) -> (u64, u64) {
        (self.accepted, self.rejected)
    }
}
