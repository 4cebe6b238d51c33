//! The simulated world without the bus: its blocks validate, particle and depth clouds, the
//! truth, and the impedance law against the dough.

use std::path::Path;

use knead_blocks::{
    Block, PointCloud, RobotState, SimTruth, boxed_zeroed, perception::cloud_mode,
    robot::robot_mode,
};
use knead_mpm::ImpedanceTarget;
use knead_sim::{Preset, SimWorld};

fn scene(depth: bool) -> knead_model::Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/flatten.toml");
    let mut s = knead_model::load_scene(&path).unwrap();
    if depth {
        s.spec.camera.mode = "depth".into();
    }
    s
}

#[test]
fn blocks_validate_and_clouds_hold_the_dough() {
    for depth in [false, true] {
        let s = scene(depth);
        let mut w = SimWorld::new(&s, Preset::Default, Some(1)).unwrap();
        w.settle(0.2, 100.0);
        for _ in 0..20 {
            w.step();
        }
        assert!(w.camera_due());
        let mut state = boxed_zeroed::<RobotState>();
        let mut cloud = boxed_zeroed::<PointCloud>();
        let mut truth = boxed_zeroed::<SimTruth>();
        w.fill_state(&mut state, 1);
        w.fill_cloud(&mut cloud, 1);
        w.fill_truth(&mut truth);
        state.validate().unwrap();
        cloud.validate().unwrap();
        truth.validate().unwrap();
        assert_eq!(state.mode, robot_mode::IDLE, "no command yet");
        assert_eq!(state.header.scene_time_ns, 20_000_000);
        let n = cloud.count as usize;
        if depth {
            assert_eq!(cloud.mode, cloud_mode::DEPTH);
            assert!(n > 1000 && n < 2816 * 20, "{n} surface points");
        } else {
            assert_eq!(cloud.mode, cloud_mode::PARTICLES);
            assert_eq!(n, 2816);
        }
        // Every point lies on or in the dough, give or take the depth noise.
        let tol = if depth { 0.006 } else { 1e-9 };
        for p in cloud.points[..3 * n].chunks_exact(3) {
            assert!(
                p[0].abs() <= 0.031 + tol && p[1].abs() <= 0.031 + tol,
                "{p:?}"
            );
            assert!(p[2] >= -tol && p[2] <= 0.04 + tol, "{p:?}");
        }
        assert_eq!(truth.vertex_count as usize, s.world.network.len());
        assert_eq!(truth.particle_count, 2816);
        assert!((truth.top_extreme_height - 0.037).abs() < 0.002);
    }
}

#[test]
fn the_impedance_law_presses_the_sphere_into_the_dough() {
    let s = scene(false);
    let mut w = SimWorld::new(&s, Preset::Default, Some(2)).unwrap();
    w.settle(0.3, 100.0);
    // Target 1 cm below the top surface at 300 N/m: the dough pushes back.
    let target = ImpedanceTarget {
        position: [0.0, 0.0, 0.047],
        velocity: [0.0; 3],
        stiffness: [300.0; 3],
        damping: [2.0 * 300f64.sqrt(); 3],
        feedforward: [0.0; 3],
    };
    let mut force = 0.0;
    for tick in 0..800 {
        w.set_target(target);
        let r = w.step();
        if tick >= 700 {
            force += r.contact_force[2] / 100.0;
        }
    }
    let z = w.solver().sphere().unwrap().position[2];
    // At rest the impedance force balances the dough's: K (z_d − z) + f_contact = 0.
    let spring = 300.0 * (0.047 - z);
    assert!(force > 0.05, "the dough pushes up: {force} N");
    assert!(
        (force + spring).abs() < 0.05 * force.abs() + 0.01,
        "contact {force} N against impedance {spring} N"
    );
}
