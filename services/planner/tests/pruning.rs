//! Pruning is exact while the pruned contacts are open: the LCS with only the kept contacts
//! predicts the same next state as the LCS with every contact, on the default scene's
//! network at rest and pressed, with the EE at several places and forces.

use std::path::PathBuf;

use knead_c3::Lcs;
use knead_model::{
    lcs::{linearize, pack},
    world::ContactSet,
};
use knead_planner::{PruneSettings, select_contacts};
use nalgebra::DVector;

fn scene() -> knead_model::Scene {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    knead_model::load_scene(&root.join("shared/scenes/flatten.toml")).unwrap()
}

fn next_state(
    world: &knead_model::World,
    state: &knead_model::State,
    set: &ContactSet,
    u: [f64; 3],
) -> DVector<f64> {
    let stage = linearize(world, state, set).unwrap();
    let lcs = Lcs::new(vec![stage], world.dt).unwrap();
    let (x, _) = lcs
        .simulate(0, &pack(state), &DVector::from_column_slice(&u))
        .expect("the step LCP solves");
    x
}

#[test]
fn the_pruned_lcs_predicts_the_full_one_while_pruned_contacts_are_open() {
    let scene = scene();
    let world = &scene.world;
    let prune = PruneSettings {
        enabled: true,
        ee_margin: scene.spec.planner.ee_contact_margin,
        table_margin: scene.spec.planner.table_contact_margin,
        horizon_s: scene.spec.planner.horizon as f64 * world.dt,
    };
    let n = world.vertices();
    let mut cases = 0;
    for ee in [
        [0.0, 0.0, 0.08],
        [0.03, 0.03, 0.058],
        [-0.03, 0.03, 0.055],
        [0.1, 0.0, 0.02],
    ] {
        for u in [[0.0, 0.0, 0.0], [0.0, 0.0, -3.0], [1.0, -0.5, -1.0]] {
            let mut state = world.rest_state(ee);
            // The top face pressed 3 mm (so springs and sliders are loaded).
            for i in 0..n {
                if state.q[3 * i + 2] > 0.03 {
                    state.q[3 * i + 2] -= 0.003;
                }
            }
            let kept = select_contacts(world, &state.q, &state.v, &prune);
            assert!(
                kept.len() < ContactSet::all(world).len(),
                "something is pruned"
            );
            let full = next_state(world, &state, &ContactSet::all(world), u);
            let pruned = next_state(world, &state, &kept, u);
            let diff = (&full - &pruned).amax();
            assert!(
                diff <= 1e-9 * (1.0 + full.amax()),
                "EE {ee:?}, u {u:?}: pruned and full next states differ by {diff:e} (kept {kept:?})"
            );
            cases += 1;
        }
    }
    assert_eq!(cases, 12);
}
