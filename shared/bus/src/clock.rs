//! Clocks: every stamp in knead is CLOCK_MONOTONIC nanoseconds on the local machine.

/// CLOCK_MONOTONIC now, in ns.
#[inline]
pub fn monotonic_ns() -> u64 {
    read(libc::CLOCK_MONOTONIC)
}

/// CLOCK_REALTIME now, in ns since the UNIX epoch.
pub fn realtime_ns() -> u64 {
    read(libc::CLOCK_REALTIME)
}

/// Offset to add to a monotonic stamp to get UNIX-epoch ns, measured as the tightest of a few
/// bracketed readings. Stored once per log, so log and publish times line up with wall time.
pub fn monotonic_to_unix_offset_ns() -> i128 {
    let mut best: Option<(u64, i128)> = None;
    for _ in 0..16 {
        let a = monotonic_ns();
        let r = realtime_ns();
        let b = monotonic_ns();
        let width = b - a;
        let offset = r as i128 - (a / 2 + b / 2) as i128;
        if best.is_none_or(|(w, _)| width < w) {
            best = Some((width, offset));
        }
    }
    best.map(|(_, o)| o).unwrap_or(0)
}

#[inline]
fn read(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; both clocks exist on every Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_never_goes_back() {
        let mut last = monotonic_ns();
        for _ in 0..1000 {
            let now = monotonic_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn offset_maps_monotonic_to_wall_time() {
        let off = monotonic_to_unix_offset_ns();
        let wall = realtime_ns() as i128;
        let mapped = monotonic_ns() as i128 + off;
        assert!((wall - mapped).abs() < 50_000_000, "{wall} vs {mapped}");
    }
}
