//! A cycle bounded by a wall-clock deadline plans the first candidate (the EE where it is)
//! whatever the time, and skips the others once they cannot finish before the deadline:
//! a slow cycle plans fewer candidates instead of publishing late. With the deadline
//! already past when the cycle starts, that is every candidate but the first, whatever
//! the machine's speed.

mod common;

use std::time::Duration;

use knead_blocks::plan::plan_status;
use knead_planner::{Budget, PlanInput, Planner};

#[test]
fn past_the_deadline_only_the_first_candidate_is_planned() {
    let scene = common::scene("flatten.toml");
    let v: &'static [f64] = Box::leak(common::rest_vertices(&scene).into_boxed_slice());
    let zero: &'static [f64] = Box::leak(vec![0.0; v.len()].into_boxed_slice());
    let input = |time: f64| PlanInput {
        time,
        vertices: v,
        vertex_velocities: zero,
        ee: scene.ee_start,
        ee_velocity: [0.0; 3],
        latency: 0.05,
    };
    let mut planner = Planner::new(&scene).unwrap();
    // A cycle with time for everything: every candidate is planned.
    let full = planner
        .plan(&input(0.02), Budget::Wall(Duration::from_secs(60)))
        .unwrap();
    let n = full.candidates.len();
    assert!(n > 1, "the cycle drew {n} candidates");
    assert_eq!(planner.counters().skipped_candidates, 0);
    assert_eq!(full.status, plan_status::SOLVED);
    // No time at all: a plan still comes, from the first candidate alone, flagged.
    let cut = planner
        .plan(&input(0.07), Budget::Wall(Duration::ZERO))
        .unwrap();
    let c = planner.counters();
    assert_eq!(
        c.skipped_candidates as usize,
        cut.candidates.len() - 1,
        "{c:?}"
    );
    assert_eq!(c.failed_candidates, 0, "{c:?}");
    assert_eq!(cut.status, plan_status::OVER_BUDGET);
    assert!(
        cut.positions.iter().flatten().all(|x| x.is_finite()),
        "{:?}",
        cut.positions
    );
}
