//! The 8-vertex cube under uniaxial compression of its top face between frictionless platens
//! (force control, gravity off, quasi-static): elastic slope against E·A/L, first yield
//! against σ_y·A, the plastic limit load, and a permanent set after unloading.

use knead_model::{ContactSet, Element, Material, State, Stepper, World, cube};

const L: f64 = 0.04;
const A: f64 = 0.06 * 0.06;

fn world() -> World {
    let material = Material {
        youngs_modulus: 8000.0,
        poisson_ratio: 0.25,
        yield_stress: 800.0,
        density: 1200.0,
        hardening_ratio: 0.0,
    };
    World {
        network: cube(
            [0.06, 0.06, L],
            [-0.03, -0.03, 0.0],
            Element::Series,
            &material,
        )
        .unwrap(),
        ee_radius: 0.02,
        ee_mass: 1.0,
        table_height: 0.0,
        table_friction: 0.0,
        ee_friction: 0.0,
        friction_directions: 4,
        gravity: [0.0; 3],
        dt: 0.02,
    }
}

/// Holds total platen force `f` on the top face until the vertices stop moving relative to
/// each other (unloaded, the released block may drift off the frictionless table with gravity
/// off); returns the block's height (top face mean − bottom face mean), or None if it does not
/// come to rest (beyond the limit load).
fn settle(world: &World, stepper: &mut Stepper, state: &mut State, f: f64) -> Option<f64> {
    let contacts = ContactSet {
        ee_vertex: vec![],
        ee_face: vec![],
        table: vec![0, 1, 2, 3],
    };
    let top = [4usize, 5, 6, 7];
    let mut speed = 0.0;
    for _ in 0..4000 {
        // The platen: an equal downward force on each top vertex, applied as a velocity
        // kick so that it goes through the same step (frictionless: vertical only).
        for &i in &top {
            state.v[3 * i + 2] -= world.dt * f / 4.0 / world.network.masses[i];
        }
        let (next, _) = stepper.step(world, state, &contacts, [0.0; 3]).unwrap();
        *state = next;
        let n = world.network.len();
        let mean: Vec<f64> = (0..3)
            .map(|k| (0..n).map(|i| state.v[3 * i + k]).sum::<f64>() / n as f64)
            .collect();
        speed = (0..3 * n).fold(0.0f64, |a, i| a.max((state.v[i] - mean[i % 3]).abs()));
        if speed < 1e-7 {
            let z = |set: [usize; 4]| set.iter().map(|&i| state.q[3 * i + 2]).sum::<f64>() / 4.0;
            return Some(z(top) - z([0, 1, 2, 3]));
        }
    }
    eprintln!("not at rest under {f} N: max speed {speed:e}");
    None
}

#[test]
fn elastic_slope_first_yield_limit_load_and_permanent_set() {
    let world = world();
    let mut stepper = Stepper::new();
    let mut state = world.rest_state([0.0, 0.0, 1.0]);
    let yield_load = 800.0 * A; // σ_y A = 2.88 N
    let increment = 0.02 * yield_load;
    let mut curve = vec![(0.0, 0.0)];
    let (mut first_yield, mut limit) = (None, None);
    for step in 1..=200 {
        let f = increment * step as f64;
        let settled = settle(&world, &mut stepper, &mut state, f);
        if first_yield.is_none() && state.slip.iter().any(|s| s.abs() > 1e-9) {
            first_yield = Some(f);
        }
        match settled {
            // A jump of more than a quarter of the height at one increment is the collapse
            // of the plastic mechanism: the limit load.
            Some(h) if (L - h) - curve.last().unwrap().0 < 0.25 * L => curve.push((L - h, f)),
            _ => {
                limit = Some(f);
                break;
            }
        }
    }
    let slope = curve[1].1 / curve[1].0;
    let expected = 8000.0 * A / L;
    eprintln!(
        "cube: elastic slope {slope:.1} N/m (E·A/L = {expected:.1}); first yield {first_yield:?} N, limit load {limit:?} N (σ_y·A = {yield_load:.3} N)"
    );
    assert!(
        (slope - expected).abs() <= 0.25 * expected,
        "slope {slope} vs {expected}"
    );
    let first_yield = first_yield.expect("a slider yields before the collapse");
    assert!(
        (first_yield - yield_load).abs() <= 0.25 * yield_load,
        "first yield {first_yield} vs {yield_load}"
    );
    let limit = limit.expect("the cube collapses at its limit load");

    // Load to the last level below the limit, push at the limit load until 2 mm of plastic
    // flow, unload: a permanent set remains.
    let mut state = world.rest_state([0.0, 0.0, 1.0]);
    let mut stepper = Stepper::new();
    let mut f = 0.0;
    let mut elastic = 0.0;
    while f + increment < limit - 1e-12 {
        f += increment;
        elastic = L - settle(&world, &mut stepper, &mut state, f).expect("below the limit load");
    }
    let contacts = ContactSet {
        ee_vertex: vec![],
        ee_face: vec![],
        table: vec![0, 1, 2, 3],
    };
    let height = |s: &State| {
        let z = |set: [usize; 4]| set.iter().map(|&i| s.q[3 * i + 2]).sum::<f64>() / 4.0;
        z([4, 5, 6, 7]) - z([0, 1, 2, 3])
    };
    let mut steps = 0;
    while L - height(&state) < elastic + 0.002 {
        for i in 4..8 {
            state.v[3 * i + 2] -= world.dt * limit / 4.0 / world.network.masses[i];
        }
        state = stepper.step(&world, &state, &contacts, [0.0; 3]).unwrap().0;
        steps += 1;
        assert!(steps < 10_000, "no plastic flow at the limit load");
    }
    let loaded = L - height(&state);
    let rest = settle(&world, &mut stepper, &mut state, 0.0).expect("comes to rest unloaded");
    let set = L - rest;
    eprintln!(
        "cube: elastic compression {elastic:.5} m below the limit; {loaded:.5} m after flow; permanent set {set:.5} m after unloading"
    );
    assert!(
        set > 1e-3 && set < loaded,
        "permanent set {set} (loaded {loaded})"
    );
}
