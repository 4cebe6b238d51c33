//! Numerically hard scenes step without NaN, with every LCP solved and its residual bounded:
//! stiffness/mass 10⁶, EE/vertex mass ratio 10⁴, Δt from 10⁻⁴ to 10⁻¹, zero yield force, the EE
//! sphere resting on four coplanar vertices (redundant contacts), vertices exactly on the
//! table (every rest state here).

use knead_model::{ContactSet, Element, Material, State, Stepper, World, cube};

fn material(e: f64, yield_stress: f64) -> Material {
    Material {
        youngs_modulus: e,
        poisson_ratio: 0.3,
        yield_stress,
        density: 1200.0,
        hardening_ratio: 0.2,
    }
}

fn world(e: f64, yield_stress: f64, element: Element, dt: f64, ee_mass: f64) -> World {
    World {
        network: cube(
            [0.06, 0.06, 0.04],
            [-0.03, -0.03, 0.0],
            element,
            &material(e, yield_stress),
        )
        .unwrap(),
        ee_radius: 0.02,
        ee_mass,
        table_height: 0.0,
        table_friction: 0.3,
        ee_friction: 0.2,
        friction_directions: 4,
        gravity: [0.0, 0.0, -9.81],
        dt,
    }
}

/// Steps `steps` times pressing the EE down with `push` N; checks every step.
fn run(name: &str, world: &World, mut state: State, push: f64, steps: usize) -> State {
    let contacts = ContactSet::all(world);
    let mut stepper = Stepper::new();
    for k in 0..steps {
        let (next, report) = stepper
            .step(world, &state, &contacts, [0.0, 0.0, -push])
            .unwrap_or_else(|e| panic!("{name}: step {k}: {e}"));
        assert!(
            report.lcp.residual <= 1e-9,
            "{name}: step {k}: residual {}",
            report.lcp.residual
        );
        assert!(
            next.q
                .iter()
                .chain(&next.v)
                .chain(&next.slip)
                .all(|x| x.is_finite()),
            "{name}: step {k}: non-finite state"
        );
        state = next;
    }
    state
}

/// The EE just touching the top face's centre.
fn on_top(world: &World) -> State {
    world.rest_state([0.0, 0.0, 0.04 + world.ee_radius])
}

#[test]
fn stiff_springs_on_light_vertices() {
    // k/m ≈ 10⁶ s⁻² and more: E = 8 MPa.
    let w = world(8e6, 8e5, Element::Series, 0.01, 1.0);
    let k = w.network.joints[0].k / w.network.masses[0];
    assert!(k > 1e6, "stiffness/mass {k}");
    run("stiff", &w, on_top(&w), 20.0, 200);
}

#[test]
fn heavy_end_effector() {
    let vertex = 1200.0 * 0.06 * 0.06 * 0.04 / 8.0;
    let w = world(8000.0, 800.0, Element::Series, 0.01, 1e4 * vertex);
    run("heavy EE", &w, on_top(&w), 5.0, 200);
}

#[test]
fn time_steps_from_1e_4_to_1e_1() {
    for dt in [1e-4, 1e-3, 1e-2, 1e-1] {
        let w = world(8000.0, 800.0, Element::Hardening, dt, 1.0);
        let steps = ((0.2 / dt) as usize).clamp(20, 500);
        run(&format!("dt {dt}"), &w, on_top(&w), 5.0, steps);
    }
}

#[test]
fn zero_yield_force_flows_without_nan() {
    for element in [
        Element::Slider,
        Element::Parallel,
        Element::Series,
        Element::Hardening,
    ] {
        let w = world(8000.0, 0.0, element, 0.01, 1.0);
        run(&format!("{element:?} fy 0"), &w, on_top(&w), 2.0, 100);
    }
}

#[test]
fn sphere_on_four_coplanar_vertices() {
    let mut w = world(8000.0, 800.0, Element::Series, 0.01, 1.0);
    w.ee_radius = 0.05;
    // Centre above the top face so the sphere touches all four top corners at once.
    let lift = (0.05f64.powi(2) - 2.0 * 0.03f64.powi(2)).sqrt();
    let state = w.rest_state([0.0, 0.0, 0.04 + lift]);
    let end = run("four contacts", &w, state, 3.0, 200);
    let ee_z = end.q[3 * 8 + 2];
    assert!(
        ee_z < 0.04 + lift + 1e-3,
        "the sphere stays on the face: {ee_z}"
    );
}
