//! Camera calibration on the EE sphere, with the synthetic depth camera miscalibrated by a
//! known pose error: the solve recovers the camera's real pose within 1 mm and 0.2°, rejects a
//! position the robot misreported, and refuses what cannot be fitted.

use std::path::Path;

use knead_perception::{
    CalibrationError, CalibrationSettings, CameraPose, CameraSettings, DepthCamera, Extrinsics,
    ExtrinsicsError, FitSummary, Sphere, fit_sphere, solve_camera_pose,
};
use nalgebra::Vector3;

const RADIUS: f64 = 0.02;

/// The default scene's camera (shared/scenes/flatten.toml), noise included.
fn camera() -> DepthCamera {
    DepthCamera::new(CameraSettings {
        position: [0.22, -0.18, 0.30],
        look_at: [0.0, 0.0, 0.02],
        width: 320,
        height: 240,
        fov_y_deg: 45.0,
        noise_sigma: 0.001,
        dropout: 0.05,
        outlier_fraction: 0.01,
        splat_radius: 0.005,
        seed: 7,
    })
    .unwrap()
    .with_pose_error([0.008, -0.005, 0.006], [0.8, -0.5, 1.2])
}

/// Ten EE positions on two levels above the table, spread in x and y.
fn positions() -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for (i, z) in [0.07, 0.13].into_iter().enumerate() {
        for (x, y) in [
            (-0.07, -0.06),
            (0.07, -0.06),
            (0.07, 0.06),
            (-0.07, 0.06),
            (0.0, 0.0),
        ] {
            out.push(Vector3::new(x + 0.01 * i as f64, y, z));
        }
    }
    out
}

/// What the camera reports of the sphere at `centre`, in its own frame: the block's world
/// points taken back through the pose the block carries (the believed one).
fn sphere_points(cam: &mut DepthCamera, centre: &Vector3<f64>) -> Vec<Vector3<f64>> {
    let mut out = vec![0.0; 3 * 20_000];
    let sphere = Sphere {
        centre: [centre.x, centre.y, centre.z],
        radius: RADIUS,
    };
    let n = cam.render(&[], &[], Some(&sphere), &mut out);
    let believed = CameraPose::from_xyz_quat(&cam.pose());
    (0..n)
        .map(|i| believed.to_camera(&Vector3::new(out[3 * i], out[3 * i + 1], out[3 * i + 2])))
        .collect()
}

fn camera_centres(cam: &mut DepthCamera, world: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let settings = CalibrationSettings::default();
    world
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let points = sphere_points(cam, c);
            fit_sphere(&points, RADIUS, &settings, i).unwrap().centre
        })
        .collect()
}

#[test]
fn recovers_a_miscalibrated_camera_within_1_mm_and_0_2_degrees() {
    let mut cam = camera();
    let actual = CameraPose::from_xyz_quat(&cam.actual_pose());
    let believed = CameraPose::from_xyz_quat(&cam.pose());
    // The error to recover is well above the target.
    assert!(believed.translation_error_m(&actual) > 0.009);
    assert!(believed.rotation_error_deg(&actual) > 1.0);
    let world = positions();
    let centres = camera_centres(&mut cam, &world);
    let fit = solve_camera_pose(&centres, &world, &CalibrationSettings::default()).unwrap();
    let dt = fit.pose.translation_error_m(&actual);
    let dr = fit.pose.rotation_error_deg(&actual);
    eprintln!(
        "calibration: {:.3} mm, {:.4}°, rms {:.3} mm, max {:.3} mm",
        dt * 1e3,
        dr,
        fit.rms() * 1e3,
        fit.max() * 1e3
    );
    assert!(dt <= 0.001, "translation off by {:.3} mm", dt * 1e3);
    assert!(dr <= 0.2, "rotation off by {dr:.4}°");
    assert!(fit.kept.iter().all(|k| *k), "{:?}", fit.residuals);
}

#[test]
fn a_position_the_robot_misreported_is_rejected() {
    let mut cam = camera();
    let actual = CameraPose::from_xyz_quat(&cam.actual_pose());
    let world = positions();
    let centres = camera_centres(&mut cam, &world);
    let mut reported = world.clone();
    reported[3].x += 0.015;
    let fit = solve_camera_pose(&centres, &reported, &CalibrationSettings::default()).unwrap();
    assert!(!fit.kept[3], "{:?}", fit.residuals);
    assert_eq!(fit.kept.iter().filter(|k| !**k).count(), 1);
    assert!(fit.pose.translation_error_m(&actual) <= 0.001);
    assert!(fit.pose.rotation_error_deg(&actual) <= 0.2);
}

#[test]
fn collinear_positions_are_refused_as_degenerate() {
    let world: Vec<Vector3<f64>> = (0..8)
        .map(|i| Vector3::new(-0.07 + 0.02 * i as f64, 0.0, 0.1))
        .collect();
    let camera = world.clone();
    let err = solve_camera_pose(&camera, &world, &CalibrationSettings::default()).unwrap_err();
    assert!(matches!(err, CalibrationError::Degenerate { .. }), "{err}");
    assert!(err.to_string().contains("degenerate positions"), "{err}");
}

#[test]
fn too_few_positions_and_too_few_points_are_refused() {
    let world = positions();
    let err =
        solve_camera_pose(&world[..4], &world[..4], &CalibrationSettings::default()).unwrap_err();
    assert_eq!(err, CalibrationError::TooFewPositions { got: 4, needed: 8 });
    // The sphere outside the image: no points to fit.
    let mut cam = camera();
    let points = sphere_points(&mut cam, &Vector3::new(2.0, 2.0, 0.1));
    let err = fit_sphere(&points, RADIUS, &CalibrationSettings::default(), 5).unwrap_err();
    assert!(
        matches!(err, CalibrationError::TooFewPoints { position: 5, .. }),
        "{err}"
    );
}

#[test]
fn extrinsics_round_trip_and_name_the_file_and_field() {
    let cam = camera();
    let e = Extrinsics {
        serial: "123456789012".into(),
        pose: CameraPose::from_xyz_quat(&cam.actual_pose()),
        fit: Some(FitSummary {
            positions: 10,
            rms_mm: 0.21,
            max_mm: 0.4,
        }),
    };
    let path = Path::new("camera.toml");
    let back = Extrinsics::parse(&e.to_toml(), path).unwrap();
    assert_eq!(back.serial, e.serial);
    assert!(back.pose.translation_error_m(&e.pose) < 1e-9);
    assert!(back.pose.rotation_error_deg(&e.pose) < 1e-6);
    assert_eq!(back.fit, e.fit);

    for (text, want) in [
        (
            "[extrinsics]\ntranslation = [0, 0, 0]\n",
            "missing field `rotation`",
        ),
        (
            "[extrinsics]\ntranslation = [0.0, 0.0]\nrotation = [[1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]]\n",
            "camera.toml:2",
        ),
        (
            "[extrinsics]\ntranslation = [0.0, 0.0, 0.0]\nrotation = [[1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,0.0,-1.0]]\n",
            "extrinsics.rotation: expected a rotation",
        ),
        (
            "[extrinsics]\ntranslation = [0.0, 0.0, 0.0]\nrotation = [[1.0,0.1,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]]\n",
            "extrinsics.rotation: expected a rotation",
        ),
        ("[extrinsic]\n", "unknown field `extrinsic`"),
    ] {
        let err = Extrinsics::parse(text, path).unwrap_err().to_string();
        assert!(err.starts_with("camera.toml"), "{err}");
        assert!(err.contains(want), "{text}: {err}");
    }
    let err = Extrinsics::load(Path::new("/nonexistent/camera.toml")).unwrap_err();
    assert!(matches!(err, ExtrinsicsError::Io { .. }));
    assert!(
        err.to_string().starts_with("/nonexistent/camera.toml"),
        "{err}"
    );
}
