//! `Planner::plan` on hand-built views (an estimate and an EE pose written here, no bus, no
//! sim): what one cycle must decide from them, checked on the plan it returns.
//! - a flat block far below the EE: the first approach, a move with no force that ends just
//!   above the dough's top;
//! - a block already within the target: the estimate says the task holds, so it retreats;
//! - the EE resting on a block too tall: C3+ from where it is presses down, its plan's
//!   complementarity violation within the bound the process tests use;
//! - the same view twice to fresh planners: the same plan (iteration budget);
//! - a NaN or a wrong vertex count: an error, no plan.

mod common;

use knead_blocks::plan::{plan_mode, plan_reason};
use knead_planner::{Budget, Candidate, CandidateKind, PlanError, PlanInput, Planner};

fn scene(rel: &str) -> knead_model::Scene {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    knead_model::load_scene(&root.join(rel)).unwrap_or_else(|e| panic!("{e}"))
}

fn top_height(v: &[f64]) -> f64 {
    v.chunks_exact(3).map(|p| p[2]).fold(f64::MIN, f64::max)
}

fn input<'a>(v: &'a [f64], zero: &'a [f64], ee: [f64; 3], time: f64) -> PlanInput<'a> {
    PlanInput {
        time,
        vertices: v,
        vertex_velocities: zero,
        ee,
        ee_velocity: [0.0; 3],
        latency: 0.05,
    }
}

/// The first plan of a fresh planner on the settled block, the EE at the scene's start.
fn first_plan(scene: &knead_model::Scene) -> knead_planner::PlanResult {
    let v = common::rest_vertices(scene);
    let zero = vec![0.0; v.len()];
    Planner::new(scene)
        .unwrap()
        .plan(&input(&v, &zero, scene.ee_start, 0.02), Budget::Iterations)
        .unwrap()
}

#[test]
fn a_flat_block_far_below_is_approached_without_force() {
    let scene = scene("shared/scenes/flatten.toml");
    let v = common::rest_vertices(&scene);
    let r = first_plan(&scene);
    assert_eq!(r.mode, plan_mode::REPOSITION, "{r:?}");
    assert_eq!(r.mode_reason, plan_reason::FIRST_APPROACH);
    assert!(
        r.forces.iter().flatten().all(|f| *f == 0.0),
        "a move has no force"
    );
    assert!(r.positions.iter().flatten().all(|p| p.is_finite()));
    // It starts at the EE and goes down toward the top, never into it.
    let radius = scene.world.ee_radius;
    let top = top_height(&v);
    let first = r.positions[0];
    assert!(
        (0..3).all(|k| (first[k] - scene.ee_start[k]).abs() < 0.01),
        "first knot {first:?} vs the EE at {:?}",
        scene.ee_start
    );
    assert!(
        r.target[2] >= top + radius,
        "target {:?} inside the dough",
        r.target
    );
    assert!(
        r.target[2] < scene.ee_start[2],
        "the approach goes down: {:?}",
        r.target
    );
    for p in &r.positions {
        assert!(p[2] >= top + radius - 1e-9, "knot {p:?} inside the dough");
    }
}

#[test]
fn a_block_already_at_the_target_is_left_alone() {
    let scene = scene("tests/data/scenes/already_flat.toml");
    let r = first_plan(&scene);
    assert!(
        r.mode == plan_mode::RETREAT || r.mode == plan_mode::DONE,
        "mode {} ({r:?})",
        r.mode
    );
    assert_eq!(r.mode_reason, plan_reason::TASK_HOLDS);
    assert!(r.forces.iter().flatten().all(|f| *f == 0.0));
}

/// The EE resting on the middle of a block 15 mm above the target, the mode machine told to
/// act from there: C3+'s plan pushes down and is complementary within the process tests'
/// bound.
#[test]
fn resting_on_a_tall_block_it_presses_down() {
    let scene = scene("shared/scenes/flatten.toml");
    let v = common::rest_vertices(&scene);
    let zero = vec![0.0; v.len()];
    let radius = scene.world.ee_radius;
    let ee = [0.0, 0.0, top_height(&v) + radius - 0.001];
    let mut planner = Planner::new(&scene).unwrap();
    let plans = planner
        .evaluate(
            &input(&v, &zero, ee, 0.02),
            &[Candidate {
                position: ee,
                velocity: [0.0; 3],
                kind: CandidateKind::Current,
            }],
        )
        .unwrap();
    let p = plans[0].as_ref().unwrap();
    eprintln!(
        "forces {:?}, gain {:.4}, violation {:e}",
        p.forces,
        p.gain(),
        p.violation
    );
    assert!(p.rollout_ok, "the LCS rollout of the plan");
    assert!(
        p.forces[0][2] < 0.0,
        "the first force presses down: {:?}",
        p.forces[0]
    );
    assert!(
        p.gain() > 0.0,
        "pressing lowers the task cost: gain {}",
        p.gain()
    );
    assert!(
        p.violation <= 0.5,
        "complementarity violation {:e} over the process tests' bound",
        p.violation
    );
    // The last knot is lower than the first: the sphere goes into the dough.
    assert!(p.positions.last().unwrap()[2] < p.positions[0][2]);
}

#[test]
fn the_same_view_gives_the_same_plan() {
    let scene = scene("shared/scenes/flatten.toml");
    let mut v = common::rest_vertices(&scene);
    v[3 * 13 + 2] += 0.004; // one top vertex raised: not a symmetric view
    let zero = vec![0.0; v.len()];
    let plan = || {
        let mut planner = Planner::new(&scene).unwrap();
        let mut r = planner
            .plan(&input(&v, &zero, scene.ee_start, 0.02), Budget::Iterations)
            .unwrap();
        r.solve_time = Default::default();
        r
    };
    assert_eq!(plan(), plan());
}

#[test]
fn a_nan_or_a_wrong_vertex_count_is_an_error_not_a_plan() {
    let scene = scene("shared/scenes/flatten.toml");
    let v = common::rest_vertices(&scene);
    let zero = vec![0.0; v.len()];
    let mut planner = Planner::new(&scene).unwrap();
    let mut bad = v.clone();
    bad[7] = f64::NAN;
    let e = planner
        .plan(
            &input(&bad, &zero, scene.ee_start, 0.02),
            Budget::Iterations,
        )
        .unwrap_err();
    assert!(matches!(e, PlanError::NonFinite(_)), "{e}");
    let e = planner
        .plan(
            &input(
                &v[..v.len() - 3],
                &zero[..v.len() - 3],
                scene.ee_start,
                0.02,
            ),
            Budget::Iterations,
        )
        .unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::VertexCount {
                got: 17,
                expected: 18
            }
        ),
        "{e}"
    );
    let mut ee = scene.ee_start;
    ee[1] = f64::INFINITY;
    assert!(matches!(
        planner.plan(&input(&v, &zero, ee, 0.02), Budget::Iterations),
        Err(PlanError::NonFinite(_))
    ));
}
