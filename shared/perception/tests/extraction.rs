//! Extreme points on sets with known extremes, and vertices from depth clouds of a known box.

use knead_perception::{
    CameraSettings, DepthCamera, EstimatorSettings, NoiseRng, VertexEstimator, VertexLayout,
    extreme_points,
};
use nalgebra::Vector3;

fn box_vertices(n: usize, lo: [f64; 3], size: [f64; 3]) -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    let s = (n - 1) as f64;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                v.push([
                    lo[0] + size[0] * i as f64 / s,
                    lo[1] + size[1] * j as f64 / s,
                    lo[2] + size[2] * k as f64 / s,
                ]);
            }
        }
    }
    v
}

/// Particles on a lattice of spacing `h` filling the box, as the simulator samples them.
fn particles(lo: [f64; 3], size: [f64; 3], h: f64) -> Vec<Vector3<f64>> {
    let counts: [usize; 3] = std::array::from_fn(|i| (size[i] / h).round() as usize);
    let mut out = Vec::new();
    for i in 0..counts[0] {
        for j in 0..counts[1] {
            for k in 0..counts[2] {
                out.push(Vector3::new(
                    lo[0] + (i as f64 + 0.5) * size[0] / counts[0] as f64,
                    lo[1] + (j as f64 + 0.5) * size[1] / counts[1] as f64,
                    lo[2] + (k as f64 + 0.5) * size[2] / counts[2] as f64,
                ));
            }
        }
    }
    out
}

fn flat(points: &[Vector3<f64>]) -> Vec<f64> {
    points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

#[test]
fn eight_vertex_extremes_are_the_planted_corners() {
    let layout = VertexLayout::new(&box_vertices(2, [0.0; 3], [1.0; 3]), 64).unwrap();
    assert_eq!(layout.assignment, knead_perception::Assignment::Corners);
    let mut rng = NoiseRng::new(7);
    let mut pts: Vec<Vector3<f64>> = (0..5000)
        .map(|_| {
            Vector3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 0.9 + Vector3::repeat(0.05)
        })
        .collect();
    // A slanted, squashed shape: the extremes along [±1, ±1, ±1] are these planted points.
    let planted: Vec<Vector3<f64>> = box_vertices(2, [0.0; 3], [1.0; 3])
        .iter()
        .map(|c| {
            Vector3::from(*c) * 1.2 - Vector3::new(0.1, 0.1, 0.1)
                + Vector3::new(0.05 * c[2], 0.0, 0.0)
        })
        .collect();
    pts.extend(&planted);
    let mut out = vec![Vector3::zeros(); 8];
    let empty = extreme_points(&layout, &flat(&pts), &mut out, &mut Vec::new());
    assert_eq!(empty, 0);
    for (o, p) in out.iter().zip(&planted) {
        assert_eq!(o, p);
    }
}

#[test]
fn lattice_vertices_are_their_cells_extremes_and_the_centre_is_a_mean() {
    let rest = box_vertices(3, [0.0; 3], [0.06, 0.06, 0.04]);
    let layout = VertexLayout::new(&rest, 64).unwrap();
    assert_eq!(
        layout.assignment,
        knead_perception::Assignment::Lattice([3; 3])
    );
    let pts = particles([0.0; 3], [0.06, 0.06, 0.04], 0.002);
    let mut out = vec![Vector3::zeros(); 27];
    assert_eq!(
        extreme_points(&layout, &flat(&pts), &mut out, &mut Vec::new()),
        0
    );
    // Corners: the corner particles. Centre vertex: the box centre (a symmetric cell's mean).
    let corner = &out[26];
    assert!(
        (corner - Vector3::new(0.059, 0.059, 0.039)).norm() < 1e-9,
        "{corner}"
    );
    assert!(
        (out[13] - Vector3::new(0.03, 0.03, 0.02)).norm() < 1e-9,
        "{}",
        out[13]
    );
    // Face-centre vertex +x (index 2 + 3·(1 + 3·1) = 14): on the +x face.
    assert!((out[14].x - 0.059).abs() < 1e-9);
    // An empty cell falls back to the rest site in the points' box and is counted.
    let few = flat(&pts[..10]);
    assert!(extreme_points(&layout, &few, &mut out, &mut Vec::new()) > 0);
}

fn camera(sigma: f64, outliers: f64, seed: u64) -> DepthCamera {
    DepthCamera::new(CameraSettings {
        position: [0.22, -0.18, 0.30],
        look_at: [0.0, 0.0, 0.02],
        width: 320,
        height: 240,
        fov_y_deg: 45.0,
        noise_sigma: sigma,
        dropout: 0.05,
        outlier_fraction: outliers,
        splat_radius: 0.001875,
        seed,
    })
    .unwrap()
}

/// Worst vertex error (m) of the depth estimate of a 6 × 6 × 4 cm particle box against the
/// particles' exact extremes.
fn depth_error(sigma: f64, outliers: f64, seed: u64) -> f64 {
    let lo = [-0.03, -0.03, 0.0];
    let size = [0.06, 0.06, 0.04];
    let pts = particles(lo, size, 0.00375);
    let layout = VertexLayout::new(&box_vertices(2, lo, size), 64).unwrap();
    let mut truth = vec![Vector3::zeros(); 8];
    extreme_points(&layout, &flat(&pts), &mut truth, &mut Vec::new());
    let mut cam = camera(sigma, outliers, seed);
    let mut cloud = vec![0.0; 3 * 32768];
    let n = cam.render(&pts, &vec![true; pts.len()], None, &mut cloud);
    assert!(n > 2000, "{n} points");
    let settings = EstimatorSettings {
        bottom_offset: 0.04 / 11.0 / 2.0,
        ..EstimatorSettings::default()
    };
    let mut est = VertexEstimator::new(layout, settings);
    let e = est.update(&cloud[..3 * n], true, 0.0);
    assert!(!e.too_few_points);
    est.positions()
        .iter()
        .zip(&truth)
        .map(|(p, t)| (p - t).norm())
        .fold(0.0, f64::max)
}

#[test]
fn depth_cloud_vertices_are_within_three_sigma_of_the_truth() {
    for (sigma, outliers) in [(0.001, 0.0), (0.001, 0.01), (0.002, 0.0)] {
        for seed in 1..=3 {
            let err = depth_error(sigma, outliers, seed);
            eprintln!(
                "σ {:.1} mm, outliers {outliers}: worst vertex error {:.2} mm",
                sigma * 1e3,
                err * 1e3
            );
            assert!(err <= 3.0 * sigma, "{err} > 3σ");
        }
    }
}

#[test]
fn a_thin_cloud_is_refused_and_velocities_follow_motion() {
    let lo = [-0.03, -0.03, 0.0];
    let size = [0.06, 0.06, 0.04];
    let layout = VertexLayout::new(&box_vertices(2, lo, size), 64).unwrap();
    let mut est = VertexEstimator::new(layout, EstimatorSettings::default());
    let few = vec![0.0; 3 * 10];
    assert!(est.update(&few, false, 0.0).too_few_points);
    let mut nan = flat(&particles(lo, size, 0.005));
    nan[7] = f64::NAN;
    assert!(
        est.update(&nan, false, 0.0).too_few_points,
        "NaN points are refused"
    );
    let base = particles(lo, size, 0.005);
    let v = Vector3::new(0.01, 0.0, -0.002);
    let mut last = None;
    for frame in 0..20 {
        let t = frame as f64 * 0.02;
        let moved: Vec<Vector3<f64>> = base.iter().map(|p| p + v * t).collect();
        let e = est.update(&flat(&moved), false, t);
        assert_eq!(e.no_velocity, frame == 0);
        assert!(e.quality < 1e-3, "particles fill the box: {}", e.quality);
        last = Some(est.velocities()[0]);
    }
    assert!((last.unwrap() - v).norm() < 1e-6);
}
