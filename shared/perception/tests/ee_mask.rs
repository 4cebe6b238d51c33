//! The camera sees the EE sphere; the estimator masks it. A 6 × 6 × 4 cm particle box, its 8
//! corners as the network, a 2 cm sphere pressed 2 mm into its top near the +x +y corner, a
//! depth camera above the −y +x side (σ 1 mm, 5 % dropout).
//!
//! Seen from the camera the sphere hides the two corners on its far side (−x +y top, and
//! +x +y top that it also covers) and the −x +y bottom one: each hidden corner must be flagged
//! and keep its last estimate; every other corner is measured within 3σ of the truth.
//! Unmasked, the sphere's own returns pull the +x +y top corner onto the tool.

use knead_perception::{
    CameraSettings, DepthCamera, EeMask, EstimatorSettings, Sphere, VertexEstimator, VertexLayout,
    extreme_points,
};
use nalgebra::Vector3;

const SIGMA: f64 = 0.001;
const SPLAT: f64 = 0.001875;
const LO: [f64; 3] = [-0.03, -0.03, 0.0];
const SIZE: [f64; 3] = [0.06, 0.06, 0.04];
const SPHERE: Sphere = Sphere {
    centre: [0.015, 0.015, 0.058],
    radius: 0.02,
};
const CAMERA: [f64; 3] = [0.22, -0.18, 0.30];

fn corners() -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for k in 0..2 {
        for j in 0..2 {
            for i in 0..2 {
                v.push([
                    LO[0] + SIZE[0] * i as f64,
                    LO[1] + SIZE[1] * j as f64,
                    LO[2] + SIZE[2] * k as f64,
                ]);
            }
        }
    }
    v
}

/// Particles on a ≈ 3.75 mm lattice filling the box (16 × 16 × 11, as `extraction.rs`).
fn particles() -> Vec<Vector3<f64>> {
    let counts: [usize; 3] = std::array::from_fn(|i| (SIZE[i] / 0.00375).round() as usize);
    let spacing: [f64; 3] = std::array::from_fn(|i| SIZE[i] / counts[i] as f64);
    let mut out = Vec::new();
    for i in 0..counts[0] {
        for j in 0..counts[1] {
            for k in 0..counts[2] {
                out.push(Vector3::new(
                    LO[0] + (i as f64 + 0.5) * spacing[0],
                    LO[1] + (j as f64 + 0.5) * spacing[1],
                    LO[2] + (k as f64 + 0.5) * spacing[2],
                ));
            }
        }
    }
    out
}

fn camera(seed: u64) -> DepthCamera {
    DepthCamera::new(CameraSettings {
        position: CAMERA,
        look_at: [0.0, 0.0, 0.02],
        width: 320,
        height: 240,
        fov_y_deg: 45.0,
        noise_sigma: SIGMA,
        dropout: 0.05,
        outlier_fraction: 0.0,
        splat_radius: SPLAT,
        seed,
    })
    .unwrap()
}

fn estimator() -> VertexEstimator {
    let layout = VertexLayout::new(&corners(), 64).unwrap();
    VertexEstimator::new(
        layout,
        EstimatorSettings {
            bottom_offset: 0.04 / 11.0 / 2.0,
            splat_radius: SPLAT,
            ..EstimatorSettings::default()
        },
    )
}

/// The margin the estimator service uses (3σ + splat + 1 mm).
fn mask() -> EeMask {
    EeMask {
        sphere: SPHERE,
        camera: CAMERA,
        margin: 3.0 * SIGMA + SPLAT + 1e-3,
    }
}

struct Frames {
    truth: Vec<Vector3<f64>>,
    without_ee: Vec<f64>,
    with_ee: Vec<f64>,
}

fn frames(seed: u64) -> Frames {
    let pts = particles();
    let active = vec![true; pts.len()];
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let layout = VertexLayout::new(&corners(), 64).unwrap();
    let mut truth = vec![Vector3::zeros(); 8];
    extreme_points(&layout, &flat, &mut truth, &mut Vec::new());
    let mut cam = camera(seed);
    let mut buf = vec![0.0; 3 * 32768];
    let n = cam.render(&pts, &active, None, &mut buf);
    let without_ee = buf[..3 * n].to_vec();
    let n = cam.render(&pts, &active, Some(&SPHERE), &mut buf);
    let with_ee = buf[..3 * n].to_vec();
    Frames {
        truth,
        without_ee,
        with_ee,
    }
}

fn worst(est: &VertexEstimator, truth: &[Vector3<f64>], skip: &[bool]) -> f64 {
    est.positions()
        .iter()
        .zip(truth)
        .zip(skip)
        .filter(|(_, s)| !**s)
        .map(|((p, t), _)| (p - t).norm())
        .fold(0.0, f64::max)
}

#[test]
fn the_camera_draws_the_sphere_in_front_of_the_dough() {
    let f = frames(1);
    let c = Vector3::from(SPHERE.centre);
    let exact = EeMask {
        margin: 0.0,
        ..mask()
    };
    let points: Vec<Vector3<f64>> = f
        .with_ee
        .chunks_exact(3)
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect();
    let on_sphere = points
        .iter()
        .filter(|p| ((*p - c).norm() - SPHERE.radius).abs() < 4.0 * SIGMA)
        .count();
    assert!(on_sphere > 200, "{on_sphere} returns from the sphere");
    // A point whose line of sight passes through the sphere can only be the sphere's own
    // surface: the dough behind it is not seen.
    let behind: Vec<_> = points
        .iter()
        .filter(|p| exact.hides(p) && (*p - c).norm() > SPHERE.radius + 4.0 * SIGMA)
        .collect();
    assert!(
        behind.is_empty(),
        "{} dough points seen through the sphere",
        behind.len()
    );
    // And it did hide something: fewer dough points than without the sphere.
    let dough = points.iter().filter(|p| !mask().covers(p)).count();
    assert!(
        dough + 100 < f.without_ee.len() / 3,
        "{dough} vs {}",
        f.without_ee.len() / 3
    );
}

#[test]
fn hidden_corners_are_flagged_and_held_the_rest_measured_within_three_sigma() {
    for seed in 1..=3 {
        let f = frames(seed);
        let m = mask();
        // Frame 1: no EE in view, every corner measured.
        let mut est = estimator();
        let e = est.update_masked(&f.without_ee, true, 0.0, &m_far());
        assert!(!e.too_few_points && e.occluded == 0 && e.masked_points == 0);
        let before = est.positions().to_vec();
        let first = worst(&est, &f.truth, &[false; 8]);
        assert!(first <= 3.0 * SIGMA, "seed {seed}: first frame {first}");

        // Frame 2, unmasked: the sphere's returns pull a corner onto the tool.
        let mut blind = est.clone();
        blind.update(&f.with_ee, true, 0.033);
        let pulled = worst(&blind, &f.truth, &[false; 8]);
        assert!(pulled > 0.01, "seed {seed}: unmasked worst error {pulled}");

        // Frame 2, masked.
        let e = est.update_masked(&f.with_ee, true, 0.033, &m);
        assert!(!e.too_few_points, "seed {seed}");
        assert!(
            e.masked_points > 200,
            "seed {seed}: {} masked",
            e.masked_points
        );
        let occluded = est.occluded().to_vec();
        assert_eq!(e.occluded, occluded.iter().filter(|o| **o).count());
        for v in 0..8 {
            if m.hides(&f.truth[v]) {
                assert!(
                    occluded[v],
                    "seed {seed}: corner {v} is hidden but not flagged"
                );
            }
            if occluded[v] {
                assert_eq!(
                    est.positions()[v],
                    before[v],
                    "seed {seed}: corner {v} not held"
                );
            }
        }
        // The three hidden corners (index x + 2y + 4z): −x +y bottom, −x +y top, +x +y top.
        assert!(
            occluded[2] && occluded[6] && occluded[7],
            "seed {seed}: {occluded:?}"
        );
        let err = worst(&est, &f.truth, &occluded);
        eprintln!(
            "seed {seed}: {} occluded, {} masked points, worst seen corner {:.2} mm (unmasked {:.1} mm)",
            e.occluded,
            e.masked_points,
            err * 1e3,
            pulled * 1e3
        );
        assert!(err <= 3.0 * SIGMA, "seed {seed}: {err} > 3σ");
    }
}

/// A mask for the sphere parked far from the dough (the first frame has no EE in view).
fn m_far() -> EeMask {
    EeMask {
        sphere: Sphere {
            centre: [0.5, 0.5, 0.5],
            radius: 0.02,
        },
        ..mask()
    }
}
