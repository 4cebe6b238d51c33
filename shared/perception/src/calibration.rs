//! Camera-to-robot calibration without a marker: the EE sphere is the target. At each of N
//! known EE positions (world frame, from the robot's kinematics) the camera sees a cap of the
//! sphere; a fit with the sphere's known radius gives its centre in the camera frame, and the
//! camera pose is the rigid transform that best maps those centres onto the EE positions
//! (least squares on SE(3), Kabsch), with the positions whose residual stands out rejected.
//!
//! ```
//! use knead_perception::{CameraPose, solve_camera_pose, CalibrationSettings};
//! use nalgebra::{Rotation3, Vector3};
//!
//! // A camera 40 cm up, looking down; eight EE positions; what the camera would see.
//! let truth = CameraPose {
//!     rotation: *Rotation3::from_euler_angles(3.1, 0.05, 0.2).matrix(),
//!     translation: Vector3::new(0.1, -0.2, 0.4),
//! };
//! let world: Vec<Vector3<f64>> = (0..8)
//!     .map(|i| Vector3::new(0.05 * (i % 2) as f64, 0.05 * ((i / 2) % 2) as f64, 0.05 + 0.04 * (i / 4) as f64))
//!     .collect();
//! let camera: Vec<Vector3<f64>> = world.iter().map(|p| truth.to_camera(p)).collect();
//! let fit = solve_camera_pose(&camera, &world, &CalibrationSettings::default()).unwrap();
//! assert!(fit.pose.translation_error_m(&truth) < 1e-9);
//! assert!(fit.pose.rotation_error_deg(&truth) < 1e-6);
//! ```

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// A camera pose in the world: `p_world = rotation · p_camera + translation`; the camera
/// frame is the optical one (x right, y down, z forward), as [`DepthCamera`](crate::DepthCamera)
/// and librealsense use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// World-from-camera rotation.
    pub rotation: Matrix3<f64>,
    /// The optical centre in the world (m).
    pub translation: Vector3<f64>,
}

impl CameraPose {
    /// From a block's `camera_pose` (x y z qx qy qz qw).
    pub fn from_xyz_quat(pose: &[f64; 7]) -> Self {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            pose[6], pose[3], pose[4], pose[5],
        ));
        Self {
            rotation: *q.to_rotation_matrix().matrix(),
            translation: Vector3::new(pose[0], pose[1], pose[2]),
        }
    }

    /// As a block's `camera_pose` (x y z qx qy qz qw).
    pub fn to_xyz_quat(&self) -> [f64; 7] {
        let q = UnitQuaternion::from_matrix(&self.rotation);
        let t = self.translation;
        [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (p - self.translation)
    }

    /// A camera-frame point in the world.
    pub fn to_world(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Distance between the optical centres (m).
    pub fn translation_error_m(&self, other: &CameraPose) -> f64 {
        (self.translation - other.translation).norm()
    }

    /// Angle of the relative rotation (degrees).
    pub fn rotation_error_deg(&self, other: &CameraPose) -> f64 {
        let r = self.rotation.transpose() * other.rotation;
        (((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0))
            .acos()
            .to_degrees()
    }
}

/// Settings of the sphere fit and the pose solve, with their defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
    /// Points a sphere fit needs (default 30): fewer cannot average the depth noise down.
    pub min_points: usize,
    /// Positions the pose solve needs after rejection (default 8: every pose stands on at
    /// least 8 pairs, whatever was rejected).
    pub min_positions: usize,
    /// The depth noise σ (m, default 1 mm): sphere points whose residual exceeds 3σ are
    /// dropped (flying pixels, the dough beside the tool).
    pub noise_sigma: f64,
    /// A position is rejected when its residual exceeds this many robust σ of all residuals
    /// (default 3) and `min_reject` (default 2 mm).
    pub reject_sigmas: f64,
    /// Residuals below this (m) are never rejected, however tight the rest are.
    pub min_reject: f64,
    /// The positions' spread across their line, as an RMS distance (m, default 10 mm):
    /// positions nearer to collinear leave the rotation about that line undetermined.
    pub min_spread: f64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            min_points: 30,
            min_positions: 8,
            noise_sigma: 0.001,
            reject_sigmas: 3.0,
            min_reject: 0.002,
            min_spread: 0.01,
        }
    }
}

/// Why a calibration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few points on the sphere at one position.
    #[error("position {position}: {points} points on the sphere, a fit needs {needed}")]
    TooFewPoints {
        /// The position's index.
        position: usize,
        /// Points found.
        points: usize,
        /// [`CalibrationSettings::min_points`].
        needed: usize,
    },
    /// The sphere fit did not converge to a centre the points lie around.
    #[error("position {position}: the sphere fit failed ({reason})")]
    SphereFit {
        /// The position's index.
        position: usize,
        /// What went wrong.
        reason: String,
    },
    /// The camera and world lists differ in length, or are too short.
    #[error("{got} positions, the pose solve needs {needed}")]
    TooFewPositions {
        /// Positions given (or kept after rejection).
        got: usize,
        /// Needed.
        needed: usize,
    },
    /// The positions are (nearly) collinear: the rotation about their line is undetermined.
    #[error(
        "degenerate positions: they spread {spread_mm:.1} mm across their best line, \
         at least {needed_mm:.1} mm is needed (spread them in two directions)"
    )]
    Degenerate {
        /// RMS distance from the best line (mm).
        spread_mm: f64,
        /// [`CalibrationSettings::min_spread`] (mm).
        needed_mm: f64,
    },
    /// A non-finite input.
    #[error("position {position}: a non-finite coordinate")]
    NotFinite {
        /// The position's index.
        position: usize,
    },
}

/// A sphere fitted with its radius known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereFit {
    /// Centre (same frame as the points).
    pub centre: Vector3<f64>,
    /// RMS of the kept points' radial residuals (m).
    pub rms: f64,
    /// Points kept (within 3σ of the sphere).
    pub inliers: usize,
}

/// Fits a sphere of known `radius` to `points` seen from the origin (camera-frame points):
/// Gauss-Newton on Σ(‖p − c‖ − r)², started behind the points' centroid, then refitted on the
/// points within 3σ (`noise_sigma`) of it, three times. A camera sees one cap of the sphere,
/// too little to fit the radius as well: it is the tool's, known.
pub fn fit_sphere(
    points: &[Vector3<f64>],
    radius: f64,
    settings: &CalibrationSettings,
    position: usize,
) -> Result<SphereFit, CalibrationError> {
    if points.len() < settings.min_points {
        return Err(CalibrationError::TooFewPoints {
            position,
            points: points.len(),
            needed: settings.min_points,
        });
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(CalibrationError::NotFinite { position });
    }
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let norm = mean.norm();
    if norm < radius {
        return Err(CalibrationError::SphereFit {
            position,
            reason: "the points surround the camera".into(),
        });
    }
    // The visible cap's centroid lies in front of the centre by about half the radius.
    let mut centre = mean + mean / norm * (0.5 * radius);
    let mut kept: Vec<bool> = vec![true; points.len()];
    // Generous at first (the start is off by up to r/2), then 3σ around the fit.
    let mut band = radius;
    for _round in 0..4 {
        for _ in 0..30 {
            let mut jtj = Matrix3::zeros();
            let mut jtr = Vector3::zeros();
            for (p, _) in points.iter().zip(&kept).filter(|(_, k)| **k) {
                let d = p - centre;
                let dist = d.norm().max(1e-12);
                let res = dist - radius;
                let j = -d / dist;
                jtj += j * j.transpose();
                jtr += j * res;
            }
            let Some(step) = jtj.lu().solve(&(-jtr)) else {
                return Err(CalibrationError::SphereFit {
                    position,
                    reason: "singular normal equations".into(),
                });
            };
            centre += step;
            if step.norm() < 1e-9 {
                break;
            }
        }
        band = (3.0 * settings.noise_sigma).max(1e-6).max(band * 0.25);
        for (p, k) in points.iter().zip(kept.iter_mut()) {
            *k = ((p - centre).norm() - radius).abs() <= band;
        }
        let n = kept.iter().filter(|k| **k).count();
        if n < settings.min_points {
            return Err(CalibrationError::TooFewPoints {
                position,
                points: n,
                needed: settings.min_points,
            });
        }
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for (p, _) in points.iter().zip(&kept).filter(|(_, k)| **k) {
        let r = (p - centre).norm() - radius;
        sum += r * r;
        n += 1;
    }
    if !centre.iter().all(|v| v.is_finite()) || centre.norm() <= radius {
        return Err(CalibrationError::SphereFit {
            position,
            reason: "the centre is not in front of the camera".into(),
        });
    }
    Ok(SphereFit {
        centre,
        rms: (sum / n as f64).sqrt(),
        inliers: n,
    })
}

/// The solved camera pose and each position's residual.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseFit {
    /// World-from-camera.
    pub pose: CameraPose,
    /// Per position: ‖pose · camera_i − world_i‖ (m), for kept and rejected ones alike.
    pub residuals: Vec<f64>,
    /// Per position: used in the final solve.
    pub kept: Vec<bool>,
}

impl PoseFit {
    /// RMS residual of the kept positions (m).
    pub fn rms(&self) -> f64 {
        let kept: Vec<f64> = self
            .residuals
            .iter()
            .zip(&self.kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r * r)
            .collect();
        (kept.iter().sum::<f64>() / kept.len().max(1) as f64).sqrt()
    }

    /// Largest residual of the kept positions (m).
    pub fn max(&self) -> f64 {
        self.residuals
            .iter()
            .zip(&self.kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| *r)
            .fold(0.0, f64::max)
    }
}

/// The rigid transform mapping `camera[i]` onto `world[i]` in least squares (Kabsch, with the
/// reflection excluded), refitted without the worst position while its residual exceeds
/// `reject_sigmas` robust σ (1.4826 · median absolute residual) and `min_reject`.
pub fn solve_camera_pose(
    camera: &[Vector3<f64>],
    world: &[Vector3<f64>],
    settings: &CalibrationSettings,
) -> Result<PoseFit, CalibrationError> {
    let n = camera.len().min(world.len());
    if camera.len() != world.len() || n < settings.min_positions.max(3) {
        return Err(CalibrationError::TooFewPositions {
            got: n,
            needed: settings.min_positions.max(3),
        });
    }
    for (i, (c, w)) in camera.iter().zip(world).enumerate() {
        if !c.iter().chain(w.iter()).all(|v| v.is_finite()) {
            return Err(CalibrationError::NotFinite { position: i });
        }
    }
    let spread = line_spread(world);
    if spread < settings.min_spread {
        return Err(CalibrationError::Degenerate {
            spread_mm: spread * 1e3,
            needed_mm: settings.min_spread * 1e3,
        });
    }
    let mut kept = vec![true; n];
    loop {
        let pose = kabsch(camera, world, &kept);
        let residuals: Vec<f64> = camera
            .iter()
            .zip(world)
            .map(|(c, w)| (pose.to_world(c) - w).norm())
            .collect();
        let mut kept_res: Vec<f64> = residuals
            .iter()
            .zip(&kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| *r)
            .collect();
        kept_res.sort_by(f64::total_cmp);
        let median = kept_res[kept_res.len() / 2];
        let limit = (settings.reject_sigmas * 1.4826 * median).max(settings.min_reject);
        let worst = (0..n)
            .filter(|&i| kept[i])
            .max_by(|&a, &b| residuals[a].total_cmp(&residuals[b]))
            .expect("some kept");
        let count = kept.iter().filter(|k| **k).count();
        if residuals[worst] <= limit {
            return Ok(PoseFit {
                pose,
                residuals,
                kept,
            });
        }
        if count - 1 < settings.min_positions.max(3) {
            return Err(CalibrationError::TooFewPositions {
                got: count - 1,
                needed: settings.min_positions.max(3),
            });
        }
        kept[worst] = false;
        let kept_world: Vec<Vector3<f64>> = world
            .iter()
            .zip(&kept)
            .filter(|(_, k)| **k)
            .map(|(w, _)| *w)
            .collect();
        let spread = line_spread(&kept_world);
        if spread < settings.min_spread {
            return Err(CalibrationError::Degenerate {
                spread_mm: spread * 1e3,
                needed_mm: settings.min_spread * 1e3,
            });
        }
    }
}

/// RMS distance of the points from their best-fit line (m): the second singular value of the
/// centred points over √N.
fn line_spread(points: &[Vector3<f64>]) -> f64 {
    let n = points.len().max(1) as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let mut ev: Vec<f64> = cov.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ((ev[0].max(0.0) + ev[1].max(0.0)) / n).sqrt()
}

fn kabsch(camera: &[Vector3<f64>], world: &[Vector3<f64>], kept: &[bool]) -> CameraPose {
    let pairs: Vec<(&Vector3<f64>, &Vector3<f64>)> = camera
        .iter()
        .zip(world)
        .zip(kept)
        .filter(|(_, k)| **k)
        .map(|(p, _)| p)
        .collect();
    let m = pairs.len() as f64;
    let cc = pairs.iter().map(|(c, _)| **c).sum::<Vector3<f64>>() / m;
    let wc = pairs.iter().map(|(_, w)| **w).sum::<Vector3<f64>>() / m;
    let mut h = Matrix3::zeros();
    for (c, w) in &pairs {
        h += (*c - cc) * (*w - wc).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let rotation = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    CameraPose {
        rotation,
        translation: wc - rotation * cc,
    }
}
