//! The network is built in the frame the estimator measures: re-based on the first settled
//! estimate, the dough at rest carries no spurious internal force in the model, where the
//! nominal box would compress its joints by a large part of their yield force.

mod common;

use knead_planner::{NetworkModel, PlanInput};

#[test]
fn the_settled_estimate_carries_no_spurious_internal_force() {
    let scene = common::scene("flatten.toml");
    let mut dough = common::Dough::settled(&scene);
    dough.wait(20);
    let first = dough.estimate();
    let n = scene.world.vertices();
    let zero = vec![0.0; 3 * n];
    fn input<'a>(v: &'a [f64], zero: &'a [f64], ee: [f64; 3]) -> PlanInput<'a> {
        PlanInput {
            time: 0.02,
            vertices: v,
            vertex_velocities: &zero[..v.len()],
            ee,
            ee_velocity: [0.0; 3],
            latency: 0.05,
        }
    }
    let mut model = NetworkModel::new(&scene.world);
    model
        .observe(&input(&first, &zero, scene.ee_start))
        .unwrap();
    assert!(model.is_based());
    // Half a second later, at rest: the re-based network's joints carry ≤ 5 % of yield.
    dough.wait(500);
    let later = dough.estimate();
    model
        .observe(&input(&later, &zero, scene.ee_start))
        .unwrap();
    let forces = model.joint_forces(&later);
    let net = &model.world().network;
    let worst = forces
        .iter()
        .zip(&net.joints)
        .map(|(f, j)| f.abs() / j.yield_force)
        .fold(0.0, f64::max);
    eprintln!(
        "re-based: largest joint force {:.1} % of its yield force",
        100.0 * worst
    );
    assert!(
        worst <= 0.05,
        "a joint carries {:.1} % of its yield force",
        100.0 * worst
    );
    // The nominal box (what the model was before): the same estimate compresses joints by
    // much of their yield force.
    let nominal = &scene.world.network;
    let worst_nominal = nominal
        .joints
        .iter()
        .map(|j| {
            let p = |i: usize| [later[3 * i], later[3 * i + 1], later[3 * i + 2]];
            let e = knead_model::builders::distance(p(j.a), p(j.b)) - j.rest_length;
            (j.k * e).abs() / j.yield_force
        })
        .fold(0.0, f64::max);
    eprintln!(
        "nominal box: largest joint force {:.0} % of its yield force",
        100.0 * worst_nominal
    );
    assert!(worst_nominal > 0.5);
    // The table moved into the estimator's frame too: the lowest vertex sits on it.
    let lowest = later.chunks_exact(3).map(|p| p[2]).fold(f64::MAX, f64::min);
    assert!((model.world().table_height - lowest).abs() < 0.001);
}
