//! The LCS linearisation (eq. 10) against the nonlinear step: identical at the linearisation
//! point, first-order accurate nearby, and exact for a 1-D chain of linear springs.

use knead_lcp::{LcpSettings, LcpSolver, LcpStatus};
use knead_model::lcs::{Lcs, StateLayout, linearize, linearize_in, pack, unpack};
use knead_model::{ContactSet, Element, Joint, Material, Network, State, Stepper, World, cube};
use nalgebra::DVector;

/// Next state predicted by the LCS: solve its complementarity at (x, u), then the dynamics.
fn lcs_step(lcs: &Lcs, x: &DVector<f64>, u: [f64; 3]) -> DVector<f64> {
    let u = DVector::from_column_slice(&u);
    let q = &lcs.e * x + &lcs.h * &u + &lcs.c;
    let n = lcs.nlambda();
    let lambda = if n == 0 {
        DVector::zeros(0)
    } else {
        let m: Vec<f64> = (0..n * n).map(|k| lcs.f[(k / n, k % n)]).collect();
        let mut solver = LcpSolver::new(n, LcpSettings::default()).unwrap();
        let report = solver.solve_raw(n, &m, q.as_slice(), None).unwrap();
        assert_eq!(report.status, LcpStatus::Solved);
        DVector::from_column_slice(solver.z())
    };
    &lcs.a * x + &lcs.b * &u + &lcs.d * &lambda + &lcs.d0
}

fn step(world: &World, state: &State, contacts: &ContactSet, u: [f64; 3]) -> DVector<f64> {
    let (next, _) = Stepper::new().step(world, state, contacts, u).unwrap();
    pack(&next)
}

fn dough_world() -> World {
    let material = Material {
        youngs_modulus: 8000.0,
        poisson_ratio: 0.3,
        yield_stress: 800.0,
        density: 1200.0,
        hardening_ratio: 0.2,
    };
    World {
        network: cube(
            [0.06, 0.06, 0.04],
            [-0.03, -0.03, 0.0],
            Element::Hardening,
            &material,
        )
        .unwrap(),
        ee_radius: 0.02,
        ee_mass: 1.0,
        table_height: 0.0,
        table_friction: 0.3,
        ee_friction: 0.2,
        friction_directions: 4,
        gravity: [0.0, 0.0, -9.81],
        dt: 0.01,
    }
}

/// A loaded, slightly deformed state with the EE pressing the top face.
fn pressed_state(world: &World) -> State {
    let contacts = ContactSet::all(world);
    let mut state = world.rest_state([0.005, -0.004, 0.0605]);
    let mut stepper = Stepper::new();
    for _ in 0..30 {
        state = stepper
            .step(world, &state, &contacts, [0.3, 0.0, -2.0])
            .unwrap()
            .0;
    }
    state
}

#[test]
fn the_lcs_reproduces_the_step_at_its_linearisation_point() {
    let world = dough_world();
    let contacts = ContactSet::all(&world);
    let state = pressed_state(&world);
    let lcs = linearize(&world, &state, &contacts).unwrap();
    let u = [0.3, 0.0, -2.0];
    let x = pack(&state);
    let exact = step(&world, &state, &contacts, u);
    let predicted = lcs_step(&lcs, &x, u);
    let err = (&predicted - &exact).amax();
    assert!(err <= 1e-9 * (1.0 + exact.amax()), "error {err:e}");
}

/// The LCS error of `lcs_step` against the nonlinear step at x₀ + ε·dx with input u₀ + ε·du,
/// and the part of the step's change that is not the identity pass-through (x' − x changes by
/// this much): the error is measured against what the linearisation has to predict.
fn nearby_error(
    world: &World,
    contacts: &ContactSet,
    lcs: &Lcs,
    x0: &DVector<f64>,
    u0: [f64; 3],
    (dx, du): (&DVector<f64>, [f64; 3]),
    eps: f64,
) -> (f64, f64) {
    let base = step(world, &unpack(world, x0), contacts, u0);
    let x = x0 + dx * eps;
    let u = [0, 1, 2].map(|k| u0[k] + eps * du[k]);
    let exact = step(world, &unpack(world, &x), contacts, u);
    let predicted = lcs_step(lcs, &x, u);
    let nontrivial = ((&exact - &base) - (&x - x0)).amax();
    ((&predicted - &exact).amax(), nontrivial)
}

/// What the linearisation freezes decides its order of accuracy (module doc of `lcs`): Ĥ, the
/// contact normals and friction directions and the joint axes are taken at x₀, so
/// - along velocities, slips and the input (the columns of A on v and s, and of B and H) the
///   step is linear with the same active set and the LCS is exact: error at round-off;
/// - along positions the frozen geometry moves with q: the error is first order in ε, a fixed
///   small fraction of the step's own (non-identity) change, and its order is measured as
///   log(err(10ε)/err(ε)) / log 10 ≈ 1.
#[test]
fn the_lcs_is_exact_along_velocity_slip_and_input_and_first_order_along_positions() {
    let world = dough_world();
    let contacts = ContactSet::all(&world);
    let state = pressed_state(&world);
    let lcs = linearize(&world, &state, &contacts).unwrap();
    let u0 = [0.3, 0.0, -2.0];
    let x0 = pack(&state);
    let nv = state.q.len();
    let pattern = |i: usize| ((i * 7919 % 13) as f64 - 6.0) / 6.0;
    let only = |range: std::ops::Range<usize>| {
        DVector::from_fn(
            x0.len(),
            |i, _| if range.contains(&i) { pattern(i) } else { 0.0 },
        )
    };
    let none = DVector::zeros(x0.len());
    let exact_cases = [
        ("velocities", only(nv..2 * nv), [0.0; 3]),
        ("slips", only(2 * nv..x0.len()), [0.0; 3]),
        ("input (B and H)", none.clone(), [0.4, -0.3, 1.0]),
    ];
    assert!(!state.slip.is_empty() && state.slip.iter().any(|s| s.abs() > 0.0));
    for (name, dx, du) in &exact_cases {
        for eps in [1e-4, 1e-6] {
            let (err, change) = nearby_error(&world, &contacts, &lcs, &x0, u0, (dx, *du), eps);
            eprintln!("{name}, eps {eps:e}: non-identity change {change:e}, LCS error {err:e}");
            assert!(change > 0.0, "{name}: the perturbation changes the step");
            // Round-off: the state's entries are ≲ 0.1, its steps' ≲ 10.
            assert!(
                err <= 1e-7 * change + 1e-13,
                "{name}, ε {eps:e}: LCS error {err:e} against a change of {change:e}"
            );
        }
    }
    let positions = only(0..nv);
    let errs: Vec<(f64, f64)> = [1e-4, 1e-5, 1e-6]
        .iter()
        .map(|&eps| {
            nearby_error(
                &world,
                &contacts,
                &lcs,
                &x0,
                u0,
                (&positions, [0.0; 3]),
                eps,
            )
        })
        .collect();
    for (k, (err, change)) in errs.iter().enumerate() {
        eprintln!(
            "positions, eps 1e-{}: non-identity change {change:e}, LCS error {err:e}",
            k + 4
        );
        assert!(
            *err <= 0.05 * change,
            "positions: LCS error {err:e} against {change:e}"
        );
    }
    for w in errs.windows(2) {
        let order = (w[0].0 / w[1].0).log10();
        eprintln!("positions: observed order {order:.3}");
        assert!(
            (0.9..=1.1).contains(&order),
            "positions: order {order} (first order expected from the frozen geometry)"
        );
    }
}

#[test]
fn exact_for_a_one_dimensional_chain_of_linear_springs() {
    // Four masses on the x axis joined by springs, some stretched and some compressed,
    // moving along x: the step is linear and the LCS reproduces it for any perturbation.
    let vertices = vec![
        [0.0, 0.0, 1.0],
        [0.1, 0.0, 1.0],
        [0.2, 0.0, 1.0],
        [0.3, 0.0, 1.0],
    ];
    let joints = (0..3)
        .map(|i| Joint {
            a: i,
            b: i + 1,
            element: Element::Spring,
            k: 50.0 + 20.0 * i as f64,
            k2: 0.0,
            yield_force: 0.0,
            rest_length: 0.1,
        })
        .collect();
    let world = World {
        network: Network {
            vertices,
            masses: vec![0.1, 0.2, 0.15, 0.1],
            joints,
            surface: Vec::new(),
        },
        ee_radius: 0.02,
        ee_mass: 1.0,
        table_height: 0.0,
        table_friction: 0.3,
        ee_friction: 0.0,
        friction_directions: 4,
        gravity: [0.0; 3],
        dt: 0.01,
    };
    let none = ContactSet::default();
    let mut state = world.rest_state([5.0, 5.0, 5.0]);
    state.q[3] += 0.01; // vertex 1 moved: joint 0 stretched, joint 1 compressed
    state.v[6] = -0.2;
    let lcs = linearize(&world, &state, &none).unwrap();
    let x0 = pack(&state);
    for (k, scale) in [0.0, 0.01, 0.03].iter().enumerate() {
        let mut x = x0.clone();
        for i in 0..4 {
            x[3 * i] += scale * ((i + k) as f64 - 1.5);
            x[world.dofs() + 3 * i] += scale * (i as f64 - 2.0);
        }
        let u = [0.5, 0.0, 0.0];
        let exact = step(&world, &unpack(&world, &x), &none, u);
        let predicted = lcs_step(&lcs, &x, u);
        let err = (&predicted - &exact).amax();
        assert!(err <= 1e-12, "perturbation {scale}: error {err:e}");
    }
}

#[test]
fn the_quasi_static_lcs_is_the_full_one_with_the_dough_at_rest() {
    let world = dough_world();
    let contacts = ContactSet::all(&world);
    let state = pressed_state(&world);
    let slips = state.slip.len();
    let full = linearize(&world, &state, &contacts).unwrap();
    let layout = StateLayout::quasi_static(&world, slips);
    let reduced = linearize_in(&world, &state, &contacts, &layout).unwrap();
    let nv = world.dofs();
    assert_eq!(layout.len(), nv + 3 + slips);
    assert_eq!(reduced.a.nrows(), layout.len());
    // The full state with the dough's velocities zeroed, and the same state in the layout.
    let mut rest = state.clone();
    for v in &mut rest.v[..nv - 3] {
        *v = 0.0;
    }
    let x_full = pack(&rest);
    let x = layout.pack(&rest);
    let u = [0.3, 0.0, -2.0];
    let next_full = lcs_step(&full, &x_full, u);
    let next = lcs_step(&reduced, &x, u);
    let kept = layout.kept();
    for (r, &i) in kept.iter().enumerate() {
        assert!(
            (next[r] - next_full[i]).abs() <= 1e-12 * (1.0 + next_full[i].abs()),
            "state {i}: {} against {}",
            next[r],
            next_full[i]
        );
    }
    // The dough's velocities are ignored: changing them changes nothing.
    let mut moving = rest.clone();
    moving.v[0] = 0.3;
    assert_eq!(layout.pack(&moving), x);
    assert_eq!(layout.velocity(0), None);
    assert_eq!(layout.velocity(nv - 1), Some(nv + 2));
    assert_eq!(layout.slip(0), nv + 3);
}

#[test]
fn a_frozen_series_joint_carries_its_elastic_force_as_a_spring() {
    // Series joints inside their yield force, frozen with their slips: one step of the
    // frozen network equals one step of the original (the sliders stick; the springs carry
    // the same force, implicitly), with a pressing EE and the table.
    let mut world = dough_world();
    for j in &mut world.network.joints {
        j.element = Element::Series;
        j.k2 = 0.0;
    }
    let contacts = ContactSet::all(&world);
    let mut state = world.rest_state([0.0, 0.0, 0.0605]);
    // A small set on every joint, and a squeeze of the top face: all in compression.
    for (i, s) in state.slip.iter_mut().enumerate() {
        *s = 0.0004 + 0.00002 * i as f64;
    }
    for i in 4..8 {
        state.q[3 * i + 2] -= 0.001;
    }
    let (frozen, kept) = world.network.freeze_joints(|j| j % 3 == 0, &state.slip);
    assert_eq!(kept.len(), world.network.joints.len().div_ceil(3));
    let frozen_world = World {
        network: frozen,
        ..world.clone()
    };
    let frozen_state = State {
        slip: kept,
        ..state.clone()
    };
    let u = [0.0, 0.0, -0.5];
    let a = step(&world, &state, &contacts, u);
    let b = step(&frozen_world, &frozen_state, &contacts, u);
    let nv = world.dofs();
    let err = (a.rows(0, 2 * nv) - b.rows(0, 2 * nv)).amax();
    assert!(err <= 1e-9, "positions and velocities differ by {err:e}");
}
