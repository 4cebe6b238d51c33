//! Elasticity, conservation and rest: the block under gravity against linear elasticity,
//! momentum without external forces, and drift after the pre-settle.

mod common;

use common::*;
use knead_mpm::{MpmMaterial, MpmSettings, MpmSolver};
use nalgebra::{Matrix3, Vector3};

#[test]
fn settled_compression_matches_linear_elasticity() {
    let material = MpmMaterial {
        yield_stress: f64::INFINITY,
        ..dough()
    };
    let mut sim = solver(material, None);
    let before = top_height(sim.particles());
    sim.settle(0.4, 100.0, PERIOD);
    let compression = before - top_height(sim.particles());
    // A column under its own weight: u(H) = ρ g H² / (2E) ≈ 1.18 mm.
    let linear = 1200.0 * 9.81 * HEIGHT * HEIGHT / (2.0 * 8000.0);
    eprintln!(
        "settled compression {:.3} mm, linear elastic {:.3} mm",
        compression * 1e3,
        linear * 1e3
    );
    assert!(
        (compression - linear).abs() <= 0.1 * linear,
        "{compression} vs {linear}"
    );
}

#[test]
fn momentum_is_conserved_without_gravity_and_colliders() {
    let settings = MpmSettings {
        gravity: [0.0; 3],
        table_height: None,
        domain_min: [-0.5; 3],
        domain_max: [0.5; 3],
        ..MpmSettings::default()
    };
    let mut particles = block(&settings, [0.06, 0.06, 0.04]);
    // Translation, spin and a squeeze, so elastic and plastic forces both act.
    for (x, v) in particles.x.iter().zip(particles.v.iter_mut()) {
        *v = Vector3::new(0.1, -0.05, 0.02) + Vector3::new(0.0, 0.0, 3.0).cross(x);
    }
    for f in &mut particles.f {
        *f = Matrix3::from_diagonal(&Vector3::new(1.15, 0.9, 1.0));
    }
    let mut sim = MpmSolver::new(settings, dough(), particles, None).unwrap();
    let p0 = sim.particles().momentum();
    let scale: f64 = sim.particles().v.iter().map(|v| v.norm()).sum::<f64>() * sim.particles().mass;
    run(&mut sim, 0.2);
    let drift = (sim.particles().momentum() - p0).norm() / scale;
    eprintln!("relative momentum change over 200 substeps: {drift:.2e}");
    assert!(drift < 1e-9, "{drift}");
    assert_eq!(sim.lost_particles(), 0);
}

#[test]
fn a_settled_block_stays_put() {
    let mut sim = solver(dough(), None);
    sim.settle(0.4, 100.0, PERIOD);
    let c0 = sim.particles().centroid();
    let top0 = top_height(sim.particles());
    run(&mut sim, 1.0);
    let drift = (sim.particles().centroid() - c0).norm();
    let top_drift = (top_height(sim.particles()) - top0).abs();
    eprintln!(
        "drift over 1 s: centroid {:.4} mm, top surface {:.4} mm",
        drift * 1e3,
        top_drift * 1e3
    );
    assert!(drift < 1e-4 && top_drift < 1e-4);
}

#[test]
fn runs_are_deterministic_for_a_thread_count() {
    let make = |threads| {
        let settings = MpmSettings {
            threads,
            ..MpmSettings::default()
        };
        let particles = block(&settings, [0.06, 0.06, HEIGHT]);
        let mut sim = MpmSolver::new(settings, dough(), particles, None).unwrap();
        run(&mut sim, 0.05);
        sim.particles().x.clone()
    };
    let a = make(2);
    let b = make(2);
    assert_eq!(a, b, "two runs with 2 threads must agree bit for bit");
    let c = make(1);
    let gap = a
        .iter()
        .zip(&c)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    assert!(
        gap < 1e-9,
        "1 and 2 threads differ only by summation order: {gap}"
    );
}
