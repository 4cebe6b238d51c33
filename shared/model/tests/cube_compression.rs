//! The 8-vertex cube of the push scene (`shared/scenes/push.toml`: 6 × 6 × 4 cm, E 8 kPa,
//! ν 0.3, σ_y 800 Pa, series elements) under uniaxial compression of its top face between
//! frictionless platens (force control, gravity off, quasi-static). Two oracles: the network's
//! own linear statics (K u = f, solved here independently of the stepper), which the
//! quasi-static stepper must equal to 0.5 % in slope and within one load increment at first
//! yield; and the continuum's E·A/L and σ_y·A, against which the discretisation's gap is stated
//! and bounded. Then the plastic limit load and a permanent set after unloading.

use std::path::Path;

use knead_model::{ContactSet, Network, State, Stepper, World, load_scene};
use nalgebra::{DMatrix, DVector};

const L: f64 = 0.04;
const A: f64 = 0.06 * 0.06;

fn world() -> World {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/push.toml");
    let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let network = scene.world.network;
    assert_eq!(
        network.len(),
        8,
        "the push scene's network is the 8-vertex cube"
    );
    World {
        network,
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

/// The network's small-strain statics under 1 N on the top face (¼ N down on each top vertex),
/// the bottom vertices held vertically (frictionless table): the compression (m per N) and
/// each joint's axial force (N per N of load). Minimum-norm solution: the load has no net
/// horizontal force or moment, so the free rigid motions carry none of it.
fn linear_statics(net: &Network, top: &[usize], bottom: &[usize]) -> (f64, Vec<f64>) {
    let n = net.len();
    let mut k = DMatrix::<f64>::zeros(3 * n, 3 * n);
    let axis = |j: &knead_model::Joint| {
        let (a, b) = (net.vertices[j.a], net.vertices[j.b]);
        let d = DVector::from_column_slice(&[b[0] - a[0], b[1] - a[1], b[2] - a[2]]);
        &d / d.norm()
    };
    for j in &net.joints {
        let e = axis(j);
        // The series spring carries the load while the slider sticks.
        let kj = j.k + j.k2;
        for (p, sp) in [(j.a, 1.0), (j.b, -1.0)] {
            for (q, sq) in [(j.a, 1.0), (j.b, -1.0)] {
                for r in 0..3 {
                    for c in 0..3 {
                        k[(3 * p + r, 3 * q + c)] += sp * sq * kj * e[r] * e[c];
                    }
                }
            }
        }
    }
    let free: Vec<usize> = (0..3 * n)
        .filter(|d| !(d % 3 == 2 && bottom.contains(&(d / 3))))
        .collect();
    let kf = DMatrix::from_fn(free.len(), free.len(), |r, c| k[(free[r], free[c])]);
    let mut f = DVector::zeros(free.len());
    for (r, &d) in free.iter().enumerate() {
        if d % 3 == 2 && top.contains(&(d / 3)) {
            f[r] = -0.25;
        }
    }
    let uf = kf.pseudo_inverse(1e-12).expect("SVD") * f;
    let mut u = DVector::zeros(3 * n);
    for (r, &d) in free.iter().enumerate() {
        u[d] = uf[r];
    }
    let compression = -top.iter().map(|&i| u[3 * i + 2]).sum::<f64>() / top.len() as f64;
    let forces = net
        .joints
        .iter()
        .map(|j| {
            let e = axis(j);
            let du = DVector::from_fn(3, |r, _| u[3 * j.b + r] - u[3 * j.a + r]);
            (j.k + j.k2) * e.dot(&du)
        })
        .collect();
    (compression, forces)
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
    let continuum = 8000.0 * A / L;
    let (per_newton, joint_forces) = linear_statics(&world.network, &[4, 5, 6, 7], &[0, 1, 2, 3]);
    let oracle_slope = 1.0 / per_newton;
    // The load at which the most loaded slider reaches its yield force.
    let oracle_yield = world
        .network
        .joints
        .iter()
        .zip(&joint_forces)
        .filter(|(j, _)| j.element.is_plastic())
        .map(|(j, f)| j.yield_force / f.abs())
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "cube: elastic slope {slope:.1} N/m (network statics {oracle_slope:.1}, E·A/L = {continuum:.1}); first yield {first_yield:?} N (network statics {oracle_yield:.3}, σ_y·A = {yield_load:.3} N), limit load {limit:?} N"
    );
    assert!(
        (slope - oracle_slope).abs() <= 5e-3 * oracle_slope,
        "slope {slope} vs the network's statics {oracle_slope}"
    );
    let first_yield = first_yield.expect("a slider yields before the collapse");
    // Detected at the first increment at or past the oracle.
    assert!(
        first_yield >= oracle_yield * (1.0 - 1e-6) && first_yield <= oracle_yield + increment,
        "first yield {first_yield} vs the network's statics {oracle_yield} (increment {increment})"
    );
    // The discretisation's gap to the continuum, stated: a 5-tetrahedron cube with the
    // Lloyd et al. spring fit is softer than E·A/L and yields below σ_y·A.
    assert!(
        (oracle_slope / continuum - 1.0).abs() <= 0.10,
        "network slope {oracle_slope} vs E·A/L {continuum}"
    );
    assert!(
        (oracle_yield / yield_load - 1.0).abs() <= 0.20,
        "network first yield {oracle_yield} vs σ_y·A {yield_load}"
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
