//! Sampling picks the better of two hand-made candidates: over a dough whose top layer has
//! one vertex raised, C3+ from above the raised vertex predicts the larger gain, and the
//! mode machine's first approach goes there, not over a low vertex.

mod common;

use knead_planner::modes::{Mode, ModeMachine, ModeSettings, Observation};
use knead_planner::{Candidate, CandidateKind, PlanInput, Planner};

/// The network's rest vertices with top vertex `raised` 6 mm higher.
fn raised_dough(scene: &knead_model::Scene, raised: usize) -> Vec<f64> {
    let mut v = common::rest_vertices(scene);
    v[3 * raised + 2] += 0.006;
    v
}

#[test]
fn the_sample_over_the_raised_vertex_wins() {
    let scene = common::scene("flatten.toml");
    let net = &scene.world.network;
    let zmax = net.vertices.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
    let top: Vec<usize> = (0..net.len())
        .filter(|&i| net.vertices[i][2] >= zmax - 1e-9)
        .collect();
    let (high, low) = (top[0], top[top.len() - 1]);
    // The raised dough is the first estimate, so the network is based on the flat one: a
    // settled, flat first estimate, then the raised one.
    let flat: Vec<f64> = net.vertices.iter().flatten().copied().collect();
    let dough = raised_dough(&scene, high);
    let zero = vec![0.0; flat.len()];
    let r = scene.world.ee_radius;
    let mut planner = Planner::new(&scene).unwrap();
    let at = |v: &[f64], i: usize, z: f64| Candidate {
        position: [v[3 * i], v[3 * i + 1], v[3 * i + 2] + r + z],
        velocity: [0.0; 3],
        kind: CandidateKind::Sample,
    };
    let input = |v: &'static [f64], zero: &'static [f64]| PlanInput {
        time: 0.02,
        vertices: v,
        vertex_velocities: zero,
        ee: scene.ee_start,
        ee_velocity: [0.0; 3],
        latency: 0.05,
    };
    let flat: &'static [f64] = Box::leak(flat.into_boxed_slice());
    let dough: &'static [f64] = Box::leak(dough.into_boxed_slice());
    let zero: &'static [f64] = Box::leak(zero.into_boxed_slice());
    planner.evaluate(&input(flat, zero), &[]).unwrap();
    let candidates = [at(dough, low, 0.002), at(dough, high, 0.002)];
    let plans = planner.evaluate(&input(dough, zero), &candidates).unwrap();
    let gains: Vec<f64> = plans.iter().map(|p| p.as_ref().unwrap().gain()).collect();
    eprintln!(
        "gains: over a low vertex {:.4}, over the raised one {:.4}",
        gains[0], gains[1]
    );
    assert!(gains[1] > gains[0], "{gains:?}");
    for p in plans.iter().flatten() {
        // The process tests' bound on a plan's complementarity (knead_tests::PLAN_VIOLATION_BOUND).
        assert!(
            p.violation <= 0.5,
            "complementarity violation {:e}",
            p.violation
        );
    }
    // The mode machine, given these, goes to the raised vertex first.
    let mut modes = ModeMachine::new(ModeSettings::of_scene(&scene));
    let all = [
        Candidate {
            position: scene.ee_start,
            velocity: [0.0; 3],
            kind: CandidateKind::Current,
        },
        candidates[0],
        candidates[1],
    ];
    let decision = modes.decide(&Observation {
        time: 0.02,
        first_knot: 0.07,
        ee: scene.ee_start,
        vertices: dough,
        task_error: 0.01,
        task_holds: false,
        candidates: &all,
        gains: &[Some(0.0), Some(gains[0]), Some(gains[1])],
        idle_cost: 1.0,
    });
    assert_eq!(decision.chosen, 2);
    match modes.mode() {
        Some(Mode::Reposition { path }) => {
            assert_eq!(path.end(), candidates[1].position);
            // The move clears the dough: up first, across above it, then down.
            let (mid, _) = path.at(0.07 + 0.5 * (path.end_time() - 0.07));
            assert!(mid[2] > dough.chunks_exact(3).map(|v| v[2]).fold(f64::MIN, f64::max) + r);
        }
        other => panic!("expected a move, got {other:?}"),
    }
}
