//! The header every block starts with: sequence, stamps and provenance.
//!
//! From these fields the latency tool derives, per stage, transport (publish → receive),
//! compute (receive → publish) and end-to-end (origin → command) latency, without any clock
//! other than CLOCK_MONOTONIC on one machine.

use crate::__private::ZeroCopySend;
use crate::message;

/// Header flag: this sample was republished by `knead replay`; `original_stamp_ns` holds the
/// stamp it was recorded with and `stamp_ns` is the replay's own publish stamp.
pub const HEADER_FLAG_REPLAYED: u64 = 1 << 0;

/// Header flag: this sample was forwarded from another host by knead-gateway; its stamps are
/// on this host's clock, `original_stamp_ns` holds the producer's publish stamp and
/// `stamp_ns` the gateway's publish here (the hop is their difference). (The field's own doc
/// comment names replay only: it is part of the schema text, so of every layout hash. A
/// replayed forwarded sample keeps only the replay's meaning.)
pub const HEADER_FLAG_FORWARDED: u64 = 1 << 1;

message! {
    /// Provenance of one input a block was computed from.
    pub struct InputSlot as "knead_msgs/msg/InputSlot" {
        /// Publish stamp of the input sample (CLOCK_MONOTONIC ns); 0 = slot unused.
        pub stamp_ns: u64,
        /// Sequence number of the input sample.
        pub seq: u64,
        /// When this stage received it (CLOCK_MONOTONIC ns).
        pub recv_ns: u64,
    }
}

message! {
    /// Common header of every block.
    pub struct Header as "knead_msgs/msg/Header" {
        /// Per-publisher sequence number, starting at 1, +1 per published sample.
        pub seq: u64,
        /// Publish stamp (CLOCK_MONOTONIC ns), set by the bus when the sample is sent.
        pub stamp_ns: u64,
        /// Scene time of the content (ns since scene time 0; negative while settling).
        pub scene_time_ns: i64,
        /// Stamp of the sensor sample at the head of the chain (CLOCK_MONOTONIC ns).
        pub origin_stamp_ns: u64,
        /// The (at most two) inputs this block was computed from.
        pub inputs: [InputSlot; 2],
        /// HEADER_FLAG_* bits.
        pub flags: u64,
        /// Under replay: the publish stamp the sample was recorded with (else 0).
        pub original_stamp_ns: u64,
    }
}

impl InputSlot {
    /// An unused slot.
    pub const EMPTY: InputSlot = InputSlot {
        stamp_ns: 0,
        seq: 0,
        recv_ns: 0,
    };
}

impl Header {
    /// A header with every field zero.
    pub const ZERO: Header = Header {
        seq: 0,
        stamp_ns: 0,
        scene_time_ns: 0,
        origin_stamp_ns: 0,
        inputs: [InputSlot::EMPTY; 2],
        flags: 0,
        original_stamp_ns: 0,
    };

    /// The header at the start of a block's raw bytes (every block begins with it); `None` when
    /// there are too few bytes.
    pub fn read_from(bytes: &[u8]) -> Option<Header> {
        if bytes.len() < core::mem::size_of::<Header>() {
            return None;
        }
        // SAFETY: enough bytes; Header is #[repr(C)] of u64/i64 only, so any bit pattern is a
        // valid value, and read_unaligned needs no alignment.
        Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr() as *const Header) })
    }

    /// Records `input` (received at `recv_ns`) in slot `slot` (0 or 1).
    pub fn set_input(&mut self, slot: usize, input: &Header, recv_ns: u64) {
        self.inputs[slot] = InputSlot {
            stamp_ns: input.stamp_ns,
            seq: input.seq,
            recv_ns,
        };
    }
}
