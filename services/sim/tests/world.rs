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
        let mut truth = boxed_zeroed::<SimTruth>();
        w.fill_truth(&mut truth);
        let unloaded = truth.top_extreme_height;
        w.settle(s.spec.mpm.settle_seconds, s.spec.mpm.settle_damping);
        for _ in 0..20 {
            w.step();
        }
        assert!(w.camera_due());
        let mut state = boxed_zeroed::<RobotState>();
        let mut cloud = boxed_zeroed::<PointCloud>();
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
        // Every point lies on or in the dough, give or take the depth noise, or (depth) on
        // the EE sphere, which the camera sees too — but for the camera's flying pixels
        // (camera.outlier_fraction of the returns, pulled toward the camera): at most twice
        // that fraction may lie elsewhere.
        let tol = if depth { 0.006 } else { 1e-9 };
        let (ee, r) = (w.ee_position(), s.world.ee_radius);
        let mut on_ee = 0;
        let mut elsewhere = 0;
        for p in cloud.points[..3 * n].chunks_exact(3) {
            let d =
                ((p[0] - ee[0]).powi(2) + (p[1] - ee[1]).powi(2) + (p[2] - ee[2]).powi(2)).sqrt();
            if depth && (d - r).abs() <= tol {
                on_ee += 1;
                continue;
            }
            let inside = p[0].abs() <= 0.031 + tol
                && p[1].abs() <= 0.031 + tol
                && p[2] >= -tol
                && p[2] <= 0.04 + tol;
            if !inside {
                assert!(depth, "{p:?}: a particle outside the dough");
                elsewhere += 1;
            }
        }
        let allowed = 2.0 * s.spec.camera.outlier_fraction * n as f64;
        assert!(
            elsewhere as f64 <= allowed,
            "{elsewhere} of {n} points off the dough and the sphere (at most {allowed:.0})"
        );
        if depth {
            assert!(on_ee > 50, "{on_ee} returns from the EE sphere");
        }
        assert_eq!(truth.vertex_count as usize, s.world.network.len());
        assert_eq!(truth.particle_count, 2816);
        // The scene loader's particle bound is the cloud block's capacity.
        assert_eq!(
            knead_model::scene_sim::MAX_SCENE_PARTICLES,
            knead_blocks::capacity::MAX_POINTS
        );
        // Before gravity the top extreme points are the top layer of particle centres, half a
        // layer spacing below the block's 4 cm. Settled, the top sinks by the elastic
        // column's own-weight sag ρ g H² / (2E) (1.18 mm: the stress ρgH ≈ 470 Pa stays below
        // the 800 Pa yield), within the lateral constraint of the table's friction.
        let (h, m) = (0.04, &s.spec.material);
        // The seeding fits whole layers into the height: H / round(H / (dx / ppc)).
        let nominal = s.spec.mpm.dx / s.spec.mpm.particles_per_cell_axis as f64;
        let spacing = h / (h / nominal).round();
        assert!(
            (unloaded - (h - 0.5 * spacing)).abs() < 1e-9,
            "unloaded top {unloaded}"
        );
        let sag = unloaded - truth.top_extreme_height;
        let oracle = m.density * 9.81 * h * h / (2.0 * m.youngs_modulus);
        eprintln!(
            "settled sag {:.3} mm (ρgH²/2E = {:.3} mm)",
            sag * 1e3,
            oracle * 1e3
        );
        // Measured 1.091 mm (−7 %: the table's friction holds the base's spread).
        assert!(
            (0.85 * oracle..=1.15 * oracle).contains(&sag),
            "settled sag {sag} m against ρgH²/2E = {oracle} m"
        );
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
