//! The four-stamp clock offset on hand-checkable probes.

use knead_gateway::clock::{OffsetEstimator, Probe};

#[test]
fn a_symmetric_path_gives_the_exact_offset() {
    // The peer is 1 000 000 ns ahead; 50 µs each way; the peer holds the probe 10 µs.
    let p = Probe {
        t1: 10_000,
        t2: 1_060_000,
        t3: 1_070_000,
        t4: 120_000,
    };
    assert_eq!(p.offset_ns(), 1_000_000);
    assert_eq!(p.round_trip_ns(), Some(100_000));
    // A peer behind us gives a negative offset.
    let q = Probe {
        t1: 2_000_000,
        t2: 1_000_050,
        t3: 1_000_060,
        t4: 2_000_110,
    };
    assert_eq!(q.offset_ns(), -1_000_000);
}

#[test]
fn an_asymmetric_path_errs_by_at_most_half_the_round_trip() {
    // True offset 0; 10 µs out, 90 µs back: the estimate is off by 40 µs ≤ 100 / 2.
    let p = Probe {
        t1: 0,
        t2: 10_000,
        t3: 10_000,
        t4: 100_000,
    };
    assert_eq!(p.offset_ns(), -40_000);
    assert!(p.offset_ns().unsigned_abs() <= p.round_trip_ns().unwrap() / 2);
}

#[test]
fn the_filter_keeps_the_shortest_round_trip_and_forgets_old_probes() {
    let mut f = OffsetEstimator::new(3);
    assert!(f.estimate().is_none());
    let probe = |t1: u64, out: u64, back: u64, offset: i64| Probe {
        t1,
        t2: (t1 as i64 + out as i64 + offset) as u64,
        t3: (t1 as i64 + out as i64 + offset) as u64,
        t4: t1 + out + back,
    };
    f.add(probe(1_000_000, 500_000, 50_000, 7_000)); // queued on the way out: rtt 550 µs
    f.add(probe(2_000_000, 20_000, 20_000, 5_000)); // clean: rtt 40 µs
    f.add(probe(3_000_000, 30_000, 300_000, 5_000)); // queued on the way back
    let e = f.estimate().unwrap();
    assert_eq!((e.offset_ns, e.round_trip_ns), (5_000, 40_000));
    // Three newer probes push the clean one out of the window.
    for i in 0..3 {
        f.add(probe(4_000_000 + i * 1_000_000, 60_000, 60_000, 9_000));
    }
    let e = f.estimate().unwrap();
    assert_eq!((e.offset_ns, e.round_trip_ns), (9_000, 120_000));
    // A reply stamped before its probe left is refused and counted.
    f.add(Probe {
        t1: 10,
        t2: 5,
        t3: 4,
        t4: 20,
    });
    assert_eq!(f.counts(), (6, 1));
}
