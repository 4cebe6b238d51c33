//! The judge on hand-built particle sets whose heights, footprint and centroid are known.

use knead_judge::{COLUMN, HeightMap, Judge, JudgeTask, flatten_metrics, percentile, push_metrics};

/// A block of particles on a regular grid: `nx × ny` columns of `COLUMN` (one particle column
/// in the middle of each), each `per_column` particles high up to `height(i, j)`.
fn block(nx: usize, ny: usize, height: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let mut p = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let h = height(i, j);
            for k in 0..5 {
                p.extend_from_slice(&[
                    (i as f64 + 0.5) * COLUMN,
                    (j as f64 + 0.5) * COLUMN,
                    h * k as f64 / 4.0,
                ]);
            }
        }
    }
    p
}

#[test]
fn a_flat_block_has_its_height_everywhere() {
    let p = block(12, 12, |_, _| 0.025);
    let mut map = HeightMap::default();
    let m = flatten_metrics(&p, 0.0, &mut map);
    assert_eq!(m.columns, 144);
    assert_eq!(m.particles, 720);
    assert!((m.footprint - 144.0 * COLUMN * COLUMN).abs() < 1e-15);
    for v in [m.p50, m.p90, m.max] {
        assert!((v - 0.025).abs() < 1e-15, "{v}");
    }
    assert_eq!((map.nx, map.ny), (12, 12));
}

#[test]
fn percentiles_of_a_known_ramp() {
    // 10 columns of heights 1..=10 mm in a row: p50 = 5 mm, p90 = 9 mm, max = 10 mm.
    let p = block(10, 1, |i, _| 0.001 * (i + 1) as f64);
    let mut map = HeightMap::default();
    let m = flatten_metrics(&p, 0.0, &mut map);
    assert_eq!(m.columns, 10);
    assert!((m.p50 - 0.005).abs() < 1e-15);
    assert!((m.p90 - 0.009).abs() < 1e-15);
    assert!((m.max - 0.010).abs() < 1e-15);
    assert!(percentile(&[], 0.5).is_nan());
}

#[test]
fn heights_are_above_the_table_and_a_column_is_its_highest_particle() {
    // One spike of 40 mm among 99 columns of 20 mm, on a table at z = 0.1 m: max sees the
    // spike, p90 and p50 do not.
    let mut p = block(10, 10, |i, j| if (i, j) == (3, 7) { 0.040 } else { 0.020 });
    for v in p.chunks_exact_mut(3) {
        v[2] += 0.1;
    }
    let mut map = HeightMap::default();
    let m = flatten_metrics(&p, 0.1, &mut map);
    assert!((m.max - 0.040).abs() < 1e-12);
    assert!((m.p90 - 0.020).abs() < 1e-12);
    assert!((m.p50 - 0.020).abs() < 1e-12);
    assert!((map.get(3, 7) - 0.040).abs() < 1e-12);
    // Columns are aligned to the world grid: a shifted block keeps its map.
    assert_eq!(map.origin, [0, 0]);
}

#[test]
fn flatten_holds_only_when_p90_and_max_are_within_tolerance() {
    let task = JudgeTask::Flatten {
        target: 0.025,
        tolerance: 0.003,
        table: 0.0,
    };
    let mut judge = Judge::new(task);
    // p90 27 mm, max 30 mm: holds.
    let good = block(10, 10, |i, j| if (i, j) == (0, 0) { 0.030 } else { 0.027 });
    assert!(judge.push_frame(0.0, &good).holds);
    // max 31.5 mm > 25 + 2·3: does not hold, though p90 does.
    let spike = block(10, 10, |i, j| if (i, j) == (0, 0) { 0.0315 } else { 0.027 });
    assert!(!judge.push_frame(0.02, &spike).holds);
    // p90 28.5 mm: does not hold.
    let high = block(10, 10, |i, _| if i < 2 { 0.0285 } else { 0.020 });
    assert!(!judge.push_frame(0.04, &high).holds);
}

#[test]
fn reached_needs_a_final_second_of_holding_frames() {
    let task = JudgeTask::Flatten {
        target: 0.025,
        tolerance: 0.003,
        table: 0.0,
    };
    let tall = block(8, 8, |_, _| 0.037);
    let flat = block(8, 8, |_, _| 0.026);
    // Tall until 2 s, flat 2–2.98 s: not yet a full second.
    let mut judge = Judge::new(task);
    let mut t = 0.0;
    while t < 2.0 - 1e-9 {
        judge.push_frame(t, &tall);
        t += 0.02;
    }
    while t < 2.99 {
        judge.push_frame(t, &flat);
        t += 0.02;
    }
    let v = judge.verdict().unwrap();
    assert!(!v.reached);
    assert_eq!(v.reached_at_s, None);
    // Two more frames: 2.0 … 3.02 holds, reached at 2.0.
    judge.push_frame(3.0, &flat);
    judge.push_frame(3.02, &flat);
    let v = judge.verdict().unwrap();
    assert!(v.reached);
    assert!((v.reached_at_s.unwrap() - 2.0).abs() < 1e-9);
    assert!((v.first_held_s.unwrap() - 2.0).abs() < 1e-9);
    // Lost again at the end: not reached, though it held for a second once.
    judge.push_frame(3.04, &tall);
    let v = judge.verdict().unwrap();
    assert!(!v.reached);
    assert!((v.first_held_s.unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(v.frames, 153);
}

#[test]
fn a_lost_particle_is_counted_and_fails_the_task() {
    let task = JudgeTask::Flatten {
        target: 0.025,
        tolerance: 0.003,
        table: 0.0,
    };
    let flat = block(8, 8, |_, _| 0.025);
    let mut judge = Judge::new(task);
    judge.push_frame(0.0, &flat);
    let mut t = 0.02;
    while t < 1.5 {
        judge.push_frame(t, &flat[..flat.len() - 3]);
        t += 0.02;
    }
    let v = judge.verdict().unwrap();
    assert_eq!(v.lost_particles, 1);
    assert!(v.reached_at_s.is_some());
    assert!(!v.reached);
}

#[test]
fn push_measures_the_centroid_and_the_footprints_axis() {
    // A 60 × 20 mm strip centred at (40, 10) mm, yawed 30°.
    let yaw: f64 = 30f64.to_radians();
    let mut p = Vec::new();
    for i in 0..60 {
        for j in 0..20 {
            let (u, v) = (i as f64 * 0.001 - 0.0295, j as f64 * 0.001 - 0.0095);
            p.extend_from_slice(&[
                0.040 + u * yaw.cos() - v * yaw.sin(),
                0.010 + u * yaw.sin() + v * yaw.cos(),
                0.01,
            ]);
        }
    }
    let m = push_metrics(&p, [0.040, 0.0]);
    assert!((m.centroid[0] - 0.040).abs() < 1e-12);
    assert!((m.centroid[1] - 0.010).abs() < 1e-12);
    assert!((m.error - 0.010).abs() < 1e-12);
    assert!((m.yaw - yaw).abs() < 1e-9, "{}", m.yaw.to_degrees());
    assert!(m.anisotropy > 0.8);
    let mut judge = Judge::new(JudgeTask::Push {
        target: [0.040, 0.0],
        tolerance: 0.005,
    });
    assert!(!judge.push_frame(0.0, &p).holds);
    let mut judge = Judge::new(JudgeTask::Push {
        target: [0.040, 0.006],
        tolerance: 0.005,
    });
    assert!(judge.push_frame(0.0, &p).holds);
}

#[test]
fn a_cloud_spread_over_kilometres_gets_nan_measures_and_no_map() {
    // Two points 10 km apart would be a 2·10¹² column map: refused, nothing allocated.
    let points = [0.0, 0.0, 0.01, 10_000.0, 10_000.0, 0.02];
    let mut map = knead_judge::HeightMap::default();
    let m = knead_judge::flatten_metrics(&points, 0.0, &mut map);
    assert!(m.p50.is_nan() && m.p90.is_nan() && m.max.is_nan(), "{m:?}");
    assert_eq!(m.particles, 2);
    assert!(map.heights.is_empty() && map.nx == 0 && map.ny == 0);
    // The same two points 1 m apart are a map.
    let near = [0.0, 0.0, 0.01, 1.0, 1.0, 0.02];
    let m = knead_judge::flatten_metrics(&near, 0.0, &mut map);
    assert_eq!(m.columns, 2);
    assert!((m.max - 0.02).abs() < 1e-12);
}
