//! A forwarded header on the receiving host's clock, and the sequence bookkeeping.

use knead_blocks::{HEADER_FLAG_FORWARDED, Header, InputSlot};
use knead_gateway::forward::to_local_clock;
use knead_gateway::stats::{ImportStats, SeqStep};

#[test]
fn stamps_move_by_the_offset_and_differences_keep_their_value() {
    let mut h = Header::ZERO;
    h.seq = 41;
    h.stamp_ns = 5_000_900;
    h.scene_time_ns = 1_250_000_000;
    h.origin_stamp_ns = 5_000_100;
    h.inputs[0] = InputSlot {
        stamp_ns: 5_000_200,
        seq: 7,
        recv_ns: 5_000_300,
    };
    // The peer's clock is 2 000 000 ns ahead of ours.
    to_local_clock(&mut h, 2_000_000);
    assert_eq!(h.original_stamp_ns, 3_000_900);
    assert_eq!(h.origin_stamp_ns, 3_000_100);
    assert_eq!(
        (h.inputs[0].stamp_ns, h.inputs[0].recv_ns, h.inputs[0].seq),
        (3_000_200, 3_000_300, 7)
    );
    // Unused slots, sequence and scene time are not touched.
    let unused = &h.inputs[1];
    assert_eq!((unused.stamp_ns, unused.seq, unused.recv_ns), (0, 0, 0));
    assert_eq!((h.seq, h.scene_time_ns), (41, 1_250_000_000));
    assert_eq!(h.flags & HEADER_FLAG_FORWARDED, HEADER_FLAG_FORWARDED);
    // Compute (publish − first input received) is what it was on the peer.
    assert_eq!(h.original_stamp_ns - h.inputs[0].recv_ns, 600);
}

#[test]
fn gaps_and_restarts_are_counted() {
    let mut s = ImportStats::default();
    assert_eq!(s.step(10), SeqStep::Next);
    assert_eq!(s.step(11), SeqStep::Next);
    assert_eq!(s.step(15), SeqStep::Gap { missing: 3 });
    assert_eq!(s.step(16), SeqStep::Next);
    assert_eq!(s.step(20), SeqStep::Gap { missing: 3 });
    assert_eq!((s.gaps, s.missing), (2, 6));
    assert_eq!(s.step(1), SeqStep::Restart);
    assert_eq!(s.restarts, 1);
    // A hostile peer's extremes are booked without overflow.
    assert_eq!(
        s.step(u64::MAX),
        SeqStep::Gap {
            missing: u64::MAX - 2
        }
    );
    assert_eq!(s.step(u64::MAX), SeqStep::Restart);
    assert_eq!(s.step(1), SeqStep::Restart);
    assert_eq!(
        s.step(u64::MAX),
        SeqStep::Gap {
            missing: u64::MAX - 2
        }
    );
    assert_eq!(s.missing, u64::MAX);
}
