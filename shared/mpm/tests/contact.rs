//! Plasticity and sphere contact: a permanent dent beyond yield, spring-back below it, and the
//! contact force of a resting ball.

mod common;

use common::*;
use knead_mpm::{MpmMaterial, MpmSolver, SphereDrive};

/// Presses the sphere `depth` into the settled block at 5 cm/s, holds 0.1 s, lifts it clear and
/// lets the dough come to rest; returns (height before, height after) under the sphere and the
/// largest accumulated plastic strain.
fn press(material: MpmMaterial, depth: f64) -> (f64, f64, f64) {
    let speed = 0.05;
    let start = [0.0, 0.0, HEIGHT + 0.02 + 0.002];
    let mut sim = solver(
        material,
        Some(ball(
            start,
            1.0,
            SphereDrive::Kinematic { velocity: [0.0; 3] },
        )),
    );
    sim.settle(0.4, 100.0, PERIOD);
    let before = centre_height(sim.particles(), 0.004);
    let go = |sim: &mut MpmSolver, vz: f64, seconds: f64| {
        sim.sphere_mut().unwrap().drive = SphereDrive::Kinematic {
            velocity: [0.0, 0.0, vz],
        };
        run(sim, seconds);
    };
    let travel = 0.002 + depth;
    go(&mut sim, -speed, travel / speed);
    go(&mut sim, 0.0, 0.1);
    eprintln!(
        "pressed: surface under the sphere {:.2} mm below its start",
        (before - centre_height(sim.particles(), 0.004)) * 1e3
    );
    go(&mut sim, speed, (travel + 0.01) / speed);
    go(&mut sim, 0.0, 0.05);
    sim.set_damping(50.0);
    run(&mut sim, 0.3);
    assert!(all_finite(&sim));
    let yielded = sim.particles().alpha.iter().copied().fold(0.0, f64::max);
    (before, centre_height(sim.particles(), 0.004), yielded)
}

#[test]
fn beyond_yield_the_dent_stays() {
    let (before, after, yielded) = press(dough(), 0.012);
    let dent = before - after;
    eprintln!("12 mm press: permanent dent {:.2} mm", dent * 1e3);
    assert!(yielded > 0.0);
    assert!(dent > 0.003, "dent {dent}");
}

#[test]
fn below_yield_the_block_springs_back() {
    // A 4 mm press on a dough whose yield stress the press stays below (checked: no particle
    // accumulates plastic strain). At Δx = 7.5 mm a 12 mm elastic press leaves ≈ 1.6 mm of
    // numerical set under the sphere: large strains on a coarse grid are not reversible.
    let strong = MpmMaterial {
        yield_stress: 20_000.0,
        ..dough()
    };
    let (before, after, yielded) = press(strong, 0.004);
    assert_eq!(yielded, 0.0, "the press must stay below yield");
    let set = (before - after).abs();
    eprintln!(
        "4 mm press below yield: residual {:.3} mm ({:.2}% of the height)",
        set * 1e3,
        100.0 * set / HEIGHT
    );
    assert!(set <= 0.02 * HEIGHT, "residual {set}");
}

#[test]
fn a_resting_ball_is_carried_with_its_weight() {
    let mass = 0.01;
    let mut b = ball([0.0, 0.0, HEIGHT + 0.02 + 0.0005], mass, SphereDrive::Free);
    b.gravity_compensated = false;
    let mut sim = solver(dough(), Some(b));
    sim.settle(0.3, 100.0, PERIOD);
    sim.set_damping(30.0);
    run(&mut sim, 0.5);
    sim.set_damping(0.0);
    let mut fz = 0.0;
    let ticks = 300;
    for _ in 0..ticks {
        fz += sim.advance(PERIOD).contact_force[2];
    }
    fz /= ticks as f64;
    let weight = mass * 9.81;
    eprintln!(
        "resting ball: contact force {:.5} N, weight {:.5} N ({:+.2}%)",
        fz,
        weight,
        100.0 * (fz - weight) / weight
    );
    assert!((fz - weight).abs() <= 0.02 * weight, "{fz} vs {weight}");
}
