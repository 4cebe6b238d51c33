//! The service's frame step on the simulator's depth camera while the EE presses the default
//! scene's dough: the sphere's returns are masked by its reported pose, the vertices it hides
//! are flagged (`OCCLUDED`, one bit each), and a frame without a pose is flagged `UNMASKED`.

use std::path::PathBuf;

use knead_blocks::{
    Block, DeformableState, PointCloud, boxed_zeroed, perception::deformable_flags,
};
use knead_estimator::{
    EePoses, EstimatorStats, POSE_WITHIN_NS, ee_mask, estimate_frame, estimator_for,
};
use knead_mpm::ImpedanceTarget;
use knead_sim::{Preset, SimWorld};

fn depth_scene() -> knead_model::Scene {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut s = knead_model::load_scene(&root.join("shared/scenes/flatten.toml")).unwrap();
    s.spec.camera.mode = "depth".into();
    s
}

#[test]
fn a_pressing_sphere_is_masked_and_the_vertices_it_hides_are_flagged() {
    let scene = depth_scene();
    let mut world = SimWorld::new(&scene, Preset::Default, Some(1)).unwrap();
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let top = world
        .truth_extremes()
        .iter()
        .map(|v| v.z)
        .fold(f64::MIN, f64::max);
    // Down onto the middle of the top, 1 cm into it, until the dough pushes back (0.1 N).
    let r = scene.world.ee_radius;
    let k = 300.0;
    let target = ImpedanceTarget {
        position: [0.0, 0.0, top + r - 0.01],
        velocity: [0.0; 3],
        stiffness: [k; 3],
        damping: [2.0 * (k * scene.spec.end_effector.mass).sqrt(); 3],
        feedforward: [0.0; 3],
    };
    // A frame before the press: the vertices as last seen.
    let mut estimator = estimator_for(&scene).unwrap();
    let splat = estimator.settings().splat_radius;
    let (mut stats, mut last) = (EstimatorStats::default(), None);
    let mut out = boxed_zeroed::<DeformableState>();
    let mut cloud = boxed_zeroed::<PointCloud>();
    while !world.camera_due() {
        world.set_target(target);
        world.step();
    }
    world.fill_cloud(&mut cloud, 0);
    let before_mask = ee_mask(&cloud, Some(world.ee_position()), r, splat).unwrap();
    estimate_frame(
        &mut estimator,
        &cloud,
        Some(&before_mask),
        &mut last,
        &mut stats,
        &mut out,
    );
    let before = out.positions;
    let mut pressed = false;
    for _ in 0..3000 {
        // Every tick, as the bridge commands (the sim's watchdog holds a silent robot).
        world.set_target(target);
        world.step();
        let f = world.last_tick().contact_force;
        if world.camera_due() && f.iter().map(|v| v * v).sum::<f64>() > 0.01 {
            pressed = true;
            break;
        }
    }
    assert!(
        pressed,
        "the sphere never pressed the dough: EE at {:?}, top {top}, force {:?}",
        world.ee_position(),
        world.last_tick().contact_force
    );
    world.fill_cloud(&mut cloud, 0);

    let mut poses = EePoses::default();
    let t = cloud.header.scene_time_ns;
    poses.push(t - 5_000_000, [9.0; 3]);
    poses.push(t, world.ee_position());
    poses.push(t + 7_000_000, [9.0; 3]);
    let mask = ee_mask(&cloud, poses.nearest(t, POSE_WITHIN_NS), r, splat)
        .expect("a depth frame with a pose");
    assert_eq!(mask.sphere.centre, world.ee_position());

    stats = EstimatorStats::default();
    estimate_frame(
        &mut estimator,
        &cloud,
        Some(&mask),
        &mut last,
        &mut stats,
        &mut out,
    );
    out.validate().unwrap();
    let n = out.vertex_count as u32;
    assert!(out.flags & deformable_flags::TOO_FEW_POINTS == 0);
    assert!(
        out.flags & deformable_flags::OCCLUDED != 0,
        "nothing flagged"
    );
    assert!(out.occluded != 0 && (n >= 64 || out.occluded >> n == 0));
    assert_eq!(stats.occluded_frames, 1);
    assert!(
        out.point_count + 50 < cloud.count,
        "{} of {} points kept: the sphere's returns were not masked",
        out.point_count,
        cloud.count
    );
    // A vertex the sphere hides where it was last seen is flagged; a flagged one keeps that
    // position, bit for bit.
    for v in 0..n as usize {
        let (was, now) = (&before[3 * v..3 * v + 3], &out.positions[3 * v..3 * v + 3]);
        let flagged = out.occluded >> v & 1 == 1;
        if mask.hides(&nalgebra::Vector3::new(was[0], was[1], was[2])) {
            assert!(flagged, "vertex {v} is hidden but not flagged");
        }
        if flagged {
            assert_eq!(was, now, "vertex {v} flagged but moved");
        }
    }

    // The same frame with no pose to mask by: estimated as before, counted as unmasked.
    let mut blind = estimator_for(&scene).unwrap();
    let (mut stats, mut last) = (EstimatorStats::default(), None);
    estimate_frame(&mut blind, &cloud, None, &mut last, &mut stats, &mut out);
    assert_eq!((stats.unmasked_frames, out.occluded), (1, 0));
    assert!(
        out.flags & deformable_flags::UNMASKED != 0,
        "an unmasked frame must say so"
    );
    assert_eq!(out.point_count, cloud.count);
}

#[test]
fn the_pose_nearest_the_frame_is_used_and_bad_ones_are_ignored() {
    let mut poses = EePoses::default();
    assert_eq!(poses.nearest(0, u64::MAX), None);
    for i in 0..100i64 {
        poses.push(i * 1_000_000, [i as f64, 0.0, 0.0]);
    }
    // The ring keeps the latest 64: 36 … 99 ms.
    assert_eq!(
        poses.nearest(50_400_000, POSE_WITHIN_NS),
        Some([50.0, 0.0, 0.0])
    );
    assert_eq!(poses.nearest(0, u64::MAX), Some([36.0, 0.0, 0.0]));
    // Too far from every state: no pose (a stale one would mask the wrong place).
    assert_eq!(poses.nearest(0, POSE_WITHIN_NS), None);
    assert_eq!(poses.nearest(110_000_000, POSE_WITHIN_NS), None);
    poses.push(200_000_000, [f64::NAN, 0.0, 0.0]);
    assert_eq!(poses.nearest(200_000_000, u64::MAX), Some([99.0, 0.0, 0.0]));
    poses.clear();
    assert_eq!(poses.nearest(0, u64::MAX), None);
}
