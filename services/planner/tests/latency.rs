//! Latency compensation on hand-built views of the flatten scene's rest block: C3+ starts
//! from the state predicted at the first knot's time, not from the measured one.
//! - no latency, compensation `off`, or no plan yet (the robot holds): the measured state,
//!   bit for bit;
//! - `ee` (the default), after a plan: the EE moved by exactly what that plan commands over
//!   the latency, as the bridge samples it; the network as measured;
//! - `full`, with the EE pressing the block: the network moved by the model's response, one
//!   `Stepper` step of length `latency` with the EE moving minus the same step with it held,
//!   computed here from the same observed state.

mod common;

use knead_model::scene_task::LatencyCompensation;
use knead_model::{State, Stepper};
use knead_planner::{Budget, PlanInput, Planner};

const LATENCY: f64 = 0.015;

fn input<'a>(
    v: &'a [f64],
    zero: &'a [f64],
    ee: [f64; 3],
    time: f64,
    latency: f64,
) -> PlanInput<'a> {
    PlanInput {
        time,
        vertices: v,
        vertex_velocities: zero,
        ee,
        ee_velocity: [0.0; 3],
        latency,
    }
}

fn measured(v: &[f64], ee: [f64; 3]) -> Vec<f64> {
    v.iter().copied().chain(ee).collect()
}

fn ns(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

#[test]
fn with_no_latency_compensation_off_or_no_plan_yet_the_start_is_the_measured_state() {
    let scene = common::scene("flatten.toml");
    let v = common::rest_vertices(&scene);
    let zero = vec![0.0; v.len()];
    let ee = scene.ee_start;
    for mode in [LatencyCompensation::Ee, LatencyCompensation::Full] {
        let mut p = Planner::new(&scene).unwrap();
        p.set_latency_compensation(mode);
        // No plan yet: the robot holds.
        let r = p
            .plan(&input(&v, &zero, ee, 0.02, LATENCY), Budget::Iterations)
            .unwrap();
        assert_eq!(r.start, measured(&v, ee), "{mode:?}, first plan");
        let r = p
            .plan(&input(&v, &zero, ee, 0.06, 0.0), Budget::Iterations)
            .unwrap();
        assert_eq!(r.start, measured(&v, ee), "{mode:?}, no latency");
    }
    let mut off = Planner::new(&scene).unwrap();
    off.set_latency_compensation(LatencyCompensation::Off);
    for t in [0.02, 0.06] {
        let r = off
            .plan(&input(&v, &zero, ee, t, LATENCY), Budget::Iterations)
            .unwrap();
        assert_eq!(r.start, measured(&v, ee), "off, t {t}");
    }
}

#[test]
fn after_a_plan_the_ee_moves_by_what_that_plan_commands() {
    let scene = common::scene("flatten.toml");
    let v = common::rest_vertices(&scene);
    let zero = vec![0.0; v.len()];
    let ee = scene.ee_start;
    let mut p = Planner::new(&scene).unwrap();
    assert_eq!(
        scene.spec.planner.latency_compensation,
        LatencyCompensation::Ee,
        "the default"
    );
    p.plan(&input(&v, &zero, ee, 0.02, LATENCY), Budget::Iterations)
        .unwrap();
    let t2: f64 = 0.06;
    let (from, _) = p.commanded(ns(t2)).unwrap();
    let (to, velocity) = p.commanded(ns(t2) + ns(LATENCY)).unwrap();
    let r = p
        .plan(&input(&v, &zero, ee, t2, LATENCY), Budget::Iterations)
        .unwrap();
    let n = v.len() / 3;
    let expected: Vec<f64> = (0..3).map(|k| ee[k] + to[k] - from[k]).collect();
    assert_eq!(&r.start[3 * n..], &expected[..]);
    assert_eq!(&r.start[..3 * n], &v[..], "the network as measured");
    let moved: f64 = (0..3)
        .map(|k| (expected[k] - ee[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    eprintln!(
        "EE predicted {:.2} mm from the measured one, velocity {velocity:?}",
        moved * 1e3
    );
    assert!(
        moved > 1e-3,
        "the first plan's approach should move the EE over 15 ms"
    );
}

#[test]
fn full_compensation_moves_the_network_by_the_models_response() {
    let scene = common::scene("flatten.toml");
    let v = common::rest_vertices(&scene);
    let zero = vec![0.0; v.len()];
    let n = v.len() / 3;
    let top = v.chunks_exact(3).map(|p| p[2]).fold(f64::MIN, f64::max);
    // The EE pressing 1 mm into the middle of the top.
    let ee = [0.0, 0.0, top + scene.world.ee_radius - 0.001];
    let mut p = Planner::new(&scene).unwrap();
    p.set_latency_compensation(LatencyCompensation::Full);
    p.plan(&input(&v, &zero, ee, 0.02, LATENCY), Budget::Iterations)
        .unwrap();
    let t2: f64 = 0.06;
    let (from, _) = p.commanded(ns(t2)).unwrap();
    let (to, _) = p.commanded(ns(t2) + ns(LATENCY)).unwrap();

    // The model's response, from the state the planner will observe.
    let view = input(&v, &zero, ee, t2, LATENCY);
    let mut model = p.model().clone();
    let state: State = model.observe(&view).unwrap();
    let mut world = model.world().clone();
    world.dt = LATENCY;
    let contacts =
        knead_planner::prune::select(model.world(), &state.q, p.prune_settings()).contacts;
    let m = world.ee_mass;
    let drive = |goal: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|k| m * ((goal[k] - ee[k]) / LATENCY) / LATENCY)
    };
    let goal: [f64; 3] = std::array::from_fn(|k| ee[k] + to[k] - from[k]);
    let mut stepper = Stepper::new();
    let (moved, _) = stepper
        .step(&world, &state, &contacts, drive(goal))
        .unwrap();
    let (held, _) = stepper.step(&world, &state, &contacts, drive(ee)).unwrap();

    let r = p.plan(&view, Budget::Iterations).unwrap();
    let (mut worst, mut response) = (0.0f64, 0.0f64);
    for (i, vi) in v.iter().enumerate() {
        let change = moved.q[i] - held.q[i];
        worst = worst.max((r.start[i] - (vi + change)).abs());
        response = response.max(change.abs());
    }
    eprintln!(
        "EE commanded {:.2} mm; the network's response up to {:.3} mm; start vs the model {worst:e} m",
        (0..3)
            .map(|k| (goal[k] - ee[k]).powi(2))
            .sum::<f64>()
            .sqrt()
            * 1e3,
        response * 1e3
    );
    assert!(
        worst <= 1e-12,
        "start differs from the model's response by {worst:e} m"
    );
    assert!(
        response > 1e-6,
        "the EE's motion should move the pressed network"
    );
    assert_eq!(&r.start[3 * n..], &goal[..]);
}
