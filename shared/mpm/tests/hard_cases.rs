//! Numerically hard cases: each must stay finite, bounded and within the domain (or retire the
//! particles that leave it, counted), never explode.

mod common;

use common::*;
use knead_mpm::{MpmMaterial, MpmSettings, MpmSolver, SphereDrive};
use nalgebra::Vector3;

fn max_speed(sim: &MpmSolver) -> f64 {
    sim.particles()
        .v
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max)
}

#[test]
fn sphere_at_one_metre_per_second_into_the_block() {
    let mut sim = solver(
        dough(),
        Some(ball(
            [0.0, 0.0, HEIGHT + 0.021],
            1.0,
            SphereDrive::Kinematic {
                velocity: [0.0, 0.0, -1.0],
            },
        )),
    );
    let mut substeps = 0;
    for _ in 0..25 {
        substeps = substeps.max(sim.advance(PERIOD).substeps);
    }
    sim.sphere_mut().unwrap().drive = SphereDrive::Kinematic { velocity: [0.0; 3] };
    run(&mut sim, 0.1);
    assert!(all_finite(&sim));
    assert_eq!(sim.lost_particles(), 0);
    assert!(substeps >= 2, "the CFL condition sees the sphere's speed");
    assert!(max_speed(&sim) < 5.0, "{}", max_speed(&sim));
}

#[test]
fn stiff_dough_takes_more_substeps_and_stays_finite() {
    let stiff = MpmMaterial {
        youngs_modulus: 1e6,
        yield_stress: 1e5,
        ..dough()
    };
    let mut sim = solver(stiff, None);
    let substeps = sim.substeps_for(PERIOD);
    assert_eq!(substeps, 9, "c ≈ 33 m/s at Δx 7.5 mm, CFL 0.5");
    let before = top_height(sim.particles());
    sim.settle(0.1, 400.0, PERIOD);
    assert!(all_finite(&sim));
    let compression = before - top_height(sim.particles());
    let linear = 1200.0 * 9.81 * HEIGHT * HEIGHT / (2.0 * 1e6);
    assert!(
        (compression - linear).abs() < 0.2 * linear,
        "{compression} vs {linear}"
    );
}

#[test]
fn a_five_millimetre_slab_under_the_sphere() {
    let settings = MpmSettings::default();
    let particles = block(&settings, [0.06, 0.06, 0.005]);
    let sphere = ball(
        [0.0, 0.0, 0.026],
        1.0,
        SphereDrive::Kinematic {
            velocity: [0.0, 0.0, -0.05],
        },
    );
    let mut sim = MpmSolver::new(settings, dough(), particles, Some(sphere)).unwrap();
    run(&mut sim, 0.06);
    assert!(all_finite(&sim));
    assert_eq!(sim.lost_particles(), 0);
    assert!(sim.particles().x.iter().all(|x| x[2] > -0.005));
}

#[test]
fn a_sphere_starting_inside_the_dough_is_resolved() {
    let inside = |sim: &MpmSolver| {
        let c = Vector3::from(sim.sphere().unwrap().position);
        let deep = 0.02 - sim.settings().dx;
        sim.particles()
            .x
            .iter()
            .filter(|x| (*x - c).norm() < deep)
            .count()
    };
    let mut sim = solver(
        dough(),
        Some(ball(
            [0.0, 0.0, 0.035],
            1.0,
            SphereDrive::Kinematic { velocity: [0.0; 3] },
        )),
    );
    let start = inside(&sim);
    run(&mut sim, 0.3);
    assert!(all_finite(&sim));
    let end = inside(&sim);
    eprintln!("particles deep inside the sphere: {start} at start, {end} after 0.3 s");
    assert!(start > 100 && end * 20 < start, "{start} → {end}");
    assert!(max_speed(&sim) < 2.0);
}

#[test]
fn a_particle_leaving_the_grid_is_retired_and_counted() {
    let settings = MpmSettings::default();
    let mut particles = block(&settings, [0.06, 0.06, HEIGHT]);
    // A splash: one particle well above the block, flying up at 30 m/s.
    let last = particles.len() - 1;
    particles.x[last] = Vector3::new(0.0, 0.0, 0.15);
    particles.v[last] = Vector3::new(0.0, 0.0, 30.0);
    let mut sim = MpmSolver::new(settings, dough(), particles, None).unwrap();
    run(&mut sim, 0.05);
    assert!(all_finite(&sim));
    assert_eq!(sim.lost_particles(), 1);
    assert!(!sim.particles().active[last]);
    assert_eq!(sim.active_particles(), sim.particles().len() - 1);
    run(&mut sim, 0.05);
    assert!(max_speed(&sim) < 1.0);
    assert!(
        sim.grid_nodes() < 10_000,
        "the grid follows the dough, not the lost particle"
    );
}

#[test]
fn invalid_settings_name_the_field() {
    let bad = MpmSettings {
        cfl: 2.0,
        ..MpmSettings::default()
    };
    let err = MpmSolver::new(bad.clone(), dough(), block(&bad, [0.06, 0.06, 0.04]), None)
        .err()
        .expect("rejected");
    assert!(err.to_string().starts_with("cfl:"), "{err}");
    let bad_material = MpmMaterial {
        density: -1.0,
        ..dough()
    };
    let s = MpmSettings::default();
    let err = MpmSolver::new(s.clone(), bad_material, block(&s, [0.06, 0.06, 0.04]), None)
        .err()
        .expect("rejected");
    assert!(err.to_string().starts_with("density:"), "{err}");
}
