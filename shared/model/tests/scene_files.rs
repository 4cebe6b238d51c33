//! Scene files: the shipped default loads; every bad file gives one clear error naming the
//! file and the field, never a panic.

use std::path::PathBuf;

use knead_model::load_scene;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_default_scenes_model_what_they_need() {
    let mass = 1200.0 * 0.06 * 0.06 * 0.04;
    // Flatten: a 3 × 3 × 2 lattice, 9 vertices on top to express a flat top.
    let flatten = load_scene(&root().join("shared/scenes/flatten.toml")).unwrap();
    let net = &flatten.world.network;
    assert_eq!(net.len(), 18);
    let top = net
        .vertices
        .iter()
        .filter(|v| (v[2] - 0.04).abs() < 1e-12)
        .count();
    assert_eq!(top, 9);
    assert!((net.total_mass() - mass).abs() < 1e-12);
    // Push: the paper's cube, 8 vertices and 18 joints.
    let push = load_scene(&root().join("shared/scenes/push.toml")).unwrap();
    assert_eq!(push.world.network.len(), 8);
    assert_eq!(push.world.network.joints.len(), 18);
    assert!((push.world.network.total_mass() - mass).abs() < 1e-12);
}

/// Every scene of the task set (`knead bench tasks`) loads, with a task, and the set covers
/// both tasks.
#[test]
fn the_scene_set_loads() {
    let dir = root().join("shared/scenes/set");
    let mut kinds = std::collections::BTreeSet::new();
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|x| x == "toml") {
            let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
            let task = scene
                .task
                .as_ref()
                .unwrap_or_else(|| panic!("{}: no task", path.display()));
            kinds.insert(format!("{:?}", task.kind));
            count += 1;
        }
    }
    assert!(count >= 6, "{count} scenes");
    assert_eq!(kinds.len(), 2, "{kinds:?}");
}

#[test]
fn bad_scene_files_name_file_and_field() {
    let expect = [
        ("scene_unknown_key.toml", "colour"),
        ("scene_wrong_type.toml", "youngs_modulus"),
        ("scene_nan.toml", "material.yield_stress"),
        ("scene_negative_mass.toml", "end_effector.mass"),
        ("scene_negative_stiffness.toml", "material.youngs_modulus"),
        ("scene_absurd_size.toml", "network.vertices_per_axis"),
        ("scene_size_in_metres.toml", "network.size"),
        ("scene_huge_grid.toml", "mpm.dx"),
        ("scene_truncated.toml", "scene_truncated.toml"),
        ("scene_zero_volume_tet.toml", "zero volume"),
        (
            "scene_duplicate_vertex_in_tet.toml",
            "network.tetrahedra[0]",
        ),
        ("scene_unknown_element.toml", "network.element"),
        (
            "scene_odd_friction_directions.toml",
            "contact.friction_directions",
        ),
        ("scene_missing_section.toml", "table"),
        ("scene_duplicate_joints.toml", "network.joints[1]"),
        ("scene_negative_joint_stiffness.toml", "network.joints[0].k"),
        ("scene_joint_vertex_out_of_range.toml", "network.joints[0]"),
        ("scene_mpm_negative_dx.toml", "mpm.dx"),
        ("scene_camera_mode.toml", "camera.mode"),
        ("scene_camera_period.toml", "camera.period"),
        ("scene_script_times.toml", "script.waypoints[2]"),
        ("scene_mpm_unknown_key.toml", "substep"),
        ("scene_mpm_wrong_type.toml", "mpm.threads"),
        (
            "scene_task_below_table.toml",
            "task.target_height: unreachable",
        ),
        ("scene_task_unknown_kind.toml", "task.kind"),
        ("scene_planner_horizon.toml", "planner.horizon"),
        ("scene_planner_sample_jitter.toml", "planner.sample_jitter"),
        (
            "scene_task_push_off_table.toml",
            "task.target[0]: unreachable",
        ),
    ];
    for (file, needle) in expect {
        let path = root().join("tests/data/bad").join(file);
        let err = load_scene(&path).expect_err(file).to_string();
        assert!(
            err.contains(file),
            "{file}: error does not name the file: {err}"
        );
        assert!(
            err.contains(needle),
            "{file}: error does not name `{needle}`: {err}"
        );
    }
}
