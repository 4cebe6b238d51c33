//! No step of random scenes creates energy (10⁴ steps): the change in kinetic, gravitational
//! and elastic energy never exceeds the work of the EE input plus the work of the
//! penetration correction φ/Δt (normal impulses pushing penetrating vertices out).

use knead_lcp::generate::Rng;
use knead_model::{ContactSet, Element, Material, State, Stepper, World, cube};

fn energy(world: &World, s: &State) -> f64 {
    let net = &world.network;
    let mut e = 0.0;
    for i in 0..world.dofs() {
        e += 0.5 * world.mass_of(i) * s.v[i] * s.v[i];
    }
    for i in 0..net.len() {
        for k in 0..3 {
            e -= net.masses[i] * world.gravity[k] * s.q[3 * i + k];
        }
    }
    let mut slip = 0;
    for j in &net.joints {
        let d: f64 = (0..3)
            .map(|k| (s.q[3 * j.b + k] - s.q[3 * j.a + k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let stretch = d - j.rest_length;
        e += 0.5 * j.direct_stiffness() * stretch * stretch;
        if j.element.has_slip() {
            e += 0.5 * j.k * (stretch - s.slip[slip]).powi(2);
            slip += 1;
        }
    }
    e
}

#[test]
fn no_step_creates_energy() {
    let mut rng = Rng::new(11);
    let elements = [
        Element::Spring,
        Element::Slider,
        Element::Parallel,
        Element::Series,
        Element::Hardening,
    ];
    let mut worst: f64 = f64::NEG_INFINITY;
    let mut steps = 0;
    let mut regularised = 0;
    for scene in 0..10 {
        let material = Material {
            youngs_modulus: rng.range(2e3, 2e4),
            poisson_ratio: 0.3,
            yield_stress: rng.range(100.0, 1500.0),
            density: 1200.0,
            hardening_ratio: 0.3,
        };
        let element = elements[scene % elements.len()];
        let world = World {
            network: cube([0.06, 0.06, 0.04], [-0.03, -0.03, 0.0], element, &material).unwrap(),
            ee_radius: 0.02,
            ee_mass: rng.range(0.2, 2.0),
            table_height: 0.0,
            table_friction: rng.range(0.0, 0.6),
            ee_friction: rng.range(0.0, 0.5),
            friction_directions: 4,
            gravity: [0.0, 0.0, -9.81],
            dt: rng.range(2e-3, 2e-2),
        };
        let contacts = ContactSet::all(&world);
        let mut state = world.rest_state([rng.range(-0.02, 0.02), rng.range(-0.02, 0.02), 0.065]);
        let mut stepper = Stepper::new();
        for _ in 0..1000 {
            let u = [
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-6.0, 1.0),
            ];
            let (next, report) = stepper.step(&world, &state, &contacts, u).unwrap();
            regularised += usize::from(report.regularisation.is_some());
            let n = world.vertices();
            let work_u: f64 = (0..3)
                .map(|k| u[k] * (next.q[3 * n + k] - state.q[3 * n + k]))
                .sum();
            let nc = report.gaps.len();
            let normals = &report.impulses
                [nc * world.friction_directions..nc * world.friction_directions + nc];
            let work_c: f64 = normals
                .iter()
                .zip(&report.gaps)
                .map(|(l, phi)| l * (-phi).max(0.0) / world.dt)
                .sum();
            let created = energy(&world, &next) - energy(&world, &state) - work_u - work_c;
            worst = worst.max(created);
            assert!(
                created <= 1e-9,
                "scene {scene} ({element:?}, dt {:.4}): step created {created:e} J",
                world.dt
            );
            state = next;
            steps += 1;
        }
    }
    eprintln!(
        "{steps} steps ({regularised} solved with compliant constraints); largest energy change beyond the accounted work: {worst:e} J"
    );
}
