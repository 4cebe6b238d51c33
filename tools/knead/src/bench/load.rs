//! The stack's nominal load: every block at its rate, for the bus benchmark.

use std::any::Any;
use std::time::{Duration, Instant};

use knead_blocks::{Block, BlockKind, PointCloud};

/// Points per cloud in the benchmark: the default scene's particle count (≈ 3.4k).
pub const BENCH_POINTS: usize = 3456;

/// Fills a block with representative, valid content (clouds carry `BENCH_POINTS` points,
/// plans 10 knots; every other block keeps its zeros apart from unit quaternions).
pub fn fill<B: Block + Any>(block: &mut B) {
    let any = block as &mut dyn Any;
    if let Some(cloud) = any.downcast_mut::<PointCloud>() {
        cloud.count = BENCH_POINTS as u64;
        for (i, v) in cloud.points[..3 * BENCH_POINTS].iter_mut().enumerate() {
            *v = 1e-4 * i as f64;
        }
    } else if let Some(s) = any.downcast_mut::<knead_blocks::RobotState>() {
        s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
    } else if let Some(c) = any.downcast_mut::<knead_blocks::RobotCommand>() {
        c.target_orientation = [0.0, 0.0, 0.0, 1.0];
    } else if let Some(p) = any.downcast_mut::<knead_blocks::Plan>() {
        p.knot_count = 10;
        p.knot_dt_ns = 20_000_000;
    }
}

/// How many samples of `kind` are due at 1 ms tick `t` when every block runs at
/// `multiplier` × its nominal rate (1 kHz state, command, status; 50 Hz plan; 30 Hz points,
/// estimate, truth). Samples are spread evenly over ticks, so a 300 Hz stream is not sent in
/// bursts of ten.
pub fn due(kind: BlockKind, t: u64, multiplier: u32) -> u64 {
    let per_s = (kind.qos().nominal_rate_hz.round() as u64) * u64::from(multiplier);
    (t + 1) * per_s / 1000 - t * per_s / 1000
}

/// Samples per second and bytes per second of the nominal load.
pub fn nominal_rates() -> (f64, f64) {
    let mut samples = 0.0;
    let mut bytes = 0.0;
    for kind in BlockKind::ALL {
        let r = kind.qos().nominal_rate_hz;
        samples += r;
        bytes += r * (kind.size() + 4) as f64;
    }
    (samples, bytes)
}

/// Runs `send` for every block due (see [`due`]) at 1 ms ticks on absolute deadlines for
/// `duration`. Returns the samples sent.
pub fn drive(
    duration: Duration,
    multiplier: u32,
    mut send: impl FnMut(BlockKind) -> Result<(), String>,
) -> Result<u64, String> {
    let start = Instant::now();
    let ticks = duration.as_millis() as u64;
    let mut sent = 0;
    for t in 0..ticks {
        let deadline = start + Duration::from_millis(t);
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        for kind in BlockKind::ALL {
            for _ in 0..due(kind, t, multiplier) {
                send(kind)?;
                sent += 1;
            }
        }
    }
    Ok(sent)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_second_carries_exactly_the_nominal_rates_times_the_multiplier() {
        for m in [1, 3, 10] {
            for kind in BlockKind::ALL {
                let n: u64 = (0..1000).map(|t| due(kind, t, m)).sum();
                assert_eq!(
                    n as f64,
                    kind.qos().nominal_rate_hz * m as f64,
                    "{kind:?} ×{m}"
                );
            }
        }
        // 30 Hz at ×10 is spread: never more than one cloud per tick.
        assert!((0..1000).all(|t| due(BlockKind::PointCloud, t, 10) <= 1));
    }
}
