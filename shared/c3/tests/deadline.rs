//! Deadline-aware solves: a deadline that has passed stops the ADMM loop after its first
//! iteration and the plan says so (`over_budget`); without one every iteration runs. Either
//! way the plan is a full, finite one (the best iterate, never nothing).

use std::time::Instant;

use knead_c3::{Bounds, C3Plus, C3Settings, load_problem};
use std::path::PathBuf;

fn controller() -> (C3Plus, nalgebra::DVector<f64>) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("problems/cartpole_softwalls.json");
    let p = load_problem(&path).unwrap();
    let c3 = C3Plus::new(
        p.lcs,
        p.cost,
        Bounds::default(),
        p.g,
        p.u_weight,
        C3Settings {
            admm_iter: 10,
            warm_start: false,
            ..C3Settings::default()
        },
    );
    (c3, p.x0)
}

#[test]
fn a_passed_deadline_gives_the_best_iterate_flagged() {
    let (mut c3, x0) = controller();
    let full = c3.solve_until(&x0, None).unwrap();
    assert_eq!(full.stats.iterations, 10);
    assert!(!full.stats.over_budget);
    let cut = c3.solve_until(&x0, Some(Instant::now())).unwrap();
    assert_eq!(cut.stats.iterations, 1, "one iteration always runs");
    assert!(cut.stats.over_budget);
    assert_eq!(cut.stats.status, knead_c3::C3Status::OverBudget);
    assert_eq!(full.stats.status, knead_c3::C3Status::Solved);
    assert_eq!(full.stats.violation_z.len(), 10);
    assert_eq!(full.stats.violation_delta.len(), 10);
    assert_eq!(cut.z.len(), full.z.len());
    assert!(cut.u0.iter().all(|u| u.is_finite()));
    assert!(cut.z.iter().all(|z| z.iter().all(|v| v.is_finite())));
}
