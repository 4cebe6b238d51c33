//! A synthetic depth camera: each particle is a sphere splat of radius `splat_radius`; a
//! z-buffer keeps the nearest hit per pixel, so only the visible surface is seen. Each hit's
//! range gets Gaussian noise along its ray, some pixels drop out, and a fraction of "flying
//! pixels" land between the surface and the camera. The table is segmented away, as a real
//! pipeline does first; the end-effector sphere, when given, is drawn into the same z-buffer:
//! it hides the dough behind it and its own surface returns points, as a real camera's would,
//! so the estimator has to mask it (see [`EeMask`](crate::EeMask)).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::mask::Sphere;
use crate::rng::NoiseRng;

/// The camera's pose, intrinsics and noise.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSettings {
    /// Optical centre in the world (m).
    pub position: [f64; 3],
    /// A point on the optical axis (m).
    pub look_at: [f64; 3],
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Vertical field of view (degrees).
    pub fov_y_deg: f64,
    /// Depth noise σ along each ray (m).
    pub noise_sigma: f64,
    /// Probability that a pixel returns nothing.
    pub dropout: f64,
    /// Flying pixels, as a fraction of the valid pixels.
    pub outlier_fraction: f64,
    /// Radius of each particle's splat (m): half the particle spacing closes the surface.
    pub splat_radius: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// Camera settings that cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A value out of range; names the field.
    #[error("{field}: {message}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}

fn check(field: &'static str, ok: bool, message: String) -> Result<(), CameraError> {
    if ok {
        Ok(())
    } else {
        Err(CameraError::OutOfRange { field, message })
    }
}

/// The renderer, with its buffers.
#[derive(Debug, Clone)]
pub struct DepthCamera {
    settings: CameraSettings,
    /// Camera-to-world rotation (columns: right, down, forward), as the camera believes it:
    /// its points are reported in the world through this pose.
    rotation: Matrix3<f64>,
    /// Where the camera really is (rotation, optical centre): what it renders from. Equal
    /// to the believed pose unless [`DepthCamera::with_pose_error`] miscalibrated it.
    actual: (Matrix3<f64>, Vector3<f64>),
    focal: f64,
    /// Unit ray of each pixel in the camera frame.
    rays: Vec<Vector3<f64>>,
    /// Nearest hit range per pixel (m).
    depth: Vec<f64>,
    rng: NoiseRng,
}

const NEAR: f64 = 0.01;

impl DepthCamera {
    /// A camera; fails on a degenerate pose or out-of-range settings.
    pub fn new(settings: CameraSettings) -> Result<Self, CameraError> {
        let pos = Vector3::from(settings.position);
        let forward = Vector3::from(settings.look_at) - pos;
        check(
            "position/look_at",
            forward.iter().all(|v| v.is_finite()) && forward.norm() > 1e-6,
            "expected two different finite points".into(),
        )?;
        check(
            "width/height",
            (8..=4096).contains(&settings.width) && (8..=4096).contains(&settings.height),
            format!(
                "expected 8 ..= 4096 pixels a side, got {}×{}",
                settings.width, settings.height
            ),
        )?;
        check(
            "fov_y_deg",
            settings.fov_y_deg > 1.0 && settings.fov_y_deg < 170.0,
            format!("expected 1 … 170 degrees, got {}", settings.fov_y_deg),
        )?;
        check(
            "noise_sigma",
            settings.noise_sigma.is_finite() && settings.noise_sigma >= 0.0,
            format!("expected σ ≥ 0, got {}", settings.noise_sigma),
        )?;
        check(
            "dropout",
            (0.0..1.0).contains(&settings.dropout),
            format!("expected a probability in [0, 1), got {}", settings.dropout),
        )?;
        check(
            "outlier_fraction",
            (0.0..=0.5).contains(&settings.outlier_fraction),
            format!("expected 0 … 0.5, got {}", settings.outlier_fraction),
        )?;
        check(
            "splat_radius",
            settings.splat_radius.is_finite() && settings.splat_radius > 0.0,
            format!("expected a radius > 0, got {}", settings.splat_radius),
        )?;
        let forward = forward.normalize();
        let up = if forward.cross(&Vector3::z()).norm() > 1e-6 {
            Vector3::z()
        } else {
            Vector3::y()
        };
        let right = forward.cross(&up).normalize();
        let down = forward.cross(&right);
        let rotation = Matrix3::from_columns(&[right, down, forward]);
        let focal = 0.5 * settings.height as f64 / (0.5 * settings.fov_y_deg.to_radians()).tan();
        let (cx, cy) = (0.5 * settings.width as f64, 0.5 * settings.height as f64);
        let mut rays = Vec::with_capacity(settings.width * settings.height);
        for v in 0..settings.height {
            for u in 0..settings.width {
                rays.push(
                    Vector3::new(
                        (u as f64 + 0.5 - cx) / focal,
                        (v as f64 + 0.5 - cy) / focal,
                        1.0,
                    )
                    .normalize(),
                );
            }
        }
        Ok(Self {
            actual: (rotation, pos),
            depth: vec![f64::INFINITY; rays.len()],
            rng: NoiseRng::new(settings.seed),
            settings,
            rotation,
            focal,
            rays,
        })
    }

    /// A camera whose real pose differs from the one it reports (a miscalibrated one, for
    /// calibration tests): it renders from `offset` (m) and `rotation_deg` (roll, pitch, yaw
    /// about the world axes, degrees, applied about the optical centre) away from its
    /// settings' pose, and reports its points through the settings' pose.
    pub fn with_pose_error(mut self, offset: [f64; 3], rotation_deg: [f64; 3]) -> Self {
        let r = nalgebra::Rotation3::from_euler_angles(
            rotation_deg[0].to_radians(),
            rotation_deg[1].to_radians(),
            rotation_deg[2].to_radians(),
        );
        self.actual = (
            r.matrix() * self.rotation,
            Vector3::from(self.settings.position) + Vector3::from(offset),
        );
        self
    }

    /// The pose it really renders from (x y z qx qy qz qw): [`pose`](Self::pose) unless
    /// miscalibrated.
    pub fn actual_pose(&self) -> [f64; 7] {
        let q = UnitQuaternion::from_matrix(&self.actual.0);
        let p = self.actual.1;
        [p.x, p.y, p.z, q.i, q.j, q.k, q.w]
    }

    /// The settings.
    pub fn settings(&self) -> &CameraSettings {
        &self.settings
    }

    /// Pose as x y z qx qy qz qw (the camera frame: x right, y down, z forward).
    pub fn pose(&self) -> [f64; 7] {
        let q = UnitQuaternion::from_matrix(&self.rotation);
        let p = self.settings.position;
        [p[0], p[1], p[2], q.i, q.j, q.k, q.w]
    }

    /// Renders the active particles, and the end-effector sphere `ee` when given, into `out`
    /// (interleaved x y z, world frame); returns the number of points written (at most
    /// `out.len() / 3`; a denser image is subsampled evenly).
    pub fn render(
        &mut self,
        x: &[Vector3<f64>],
        active: &[bool],
        ee: Option<&Sphere>,
        out: &mut [f64],
    ) -> usize {
        let (rotation, pos) = self.actual;
        let to_camera = rotation.transpose();
        self.depth.fill(f64::INFINITY);
        let r = self.settings.splat_radius;
        for (p, _) in x.iter().zip(active).filter(|(_, a)| **a) {
            self.splat(to_camera * (p - pos), r);
        }
        if let Some(s) = ee {
            self.splat(to_camera * (Vector3::from(s.centre) - pos), s.radius);
        }
        self.sample(out)
    }

    /// Draws a sphere of radius `r` centred at `pc` (camera frame) into the z-buffer.
    fn splat(&mut self, pc: Vector3<f64>, r: f64) {
        let (w, h) = (self.settings.width, self.settings.height);
        let (cx, cy) = (0.5 * w as f64, 0.5 * h as f64);
        if pc.z <= NEAR + r {
            return;
        }
        let u0 = self.focal * pc.x / pc.z + cx;
        let v0 = self.focal * pc.y / pc.z + cy;
        // The silhouette's half-width, stretched off-axis by 1 + tan²θ (to first order in
        // the angular radius), plus a pixel: pixels outside it fail the ray test below.
        let off_axis = 1.0 + (pc.x * pc.x + pc.y * pc.y) / (pc.z * pc.z);
        let rpx = self.focal * r / (pc.z - r) * off_axis + 1.0;
        let (ul, uh) = (
            (u0 - rpx).floor().max(0.0),
            (u0 + rpx).ceil().min(w as f64 - 1.0),
        );
        let (vl, vh) = (
            (v0 - rpx).floor().max(0.0),
            (v0 + rpx).ceil().min(h as f64 - 1.0),
        );
        if ul > uh || vl > vh {
            return;
        }
        let c2 = pc.norm_squared() - r * r;
        for v in vl as usize..=vh as usize {
            for u in ul as usize..=uh as usize {
                let idx = v * w + u;
                let b = self.rays[idx].dot(&pc);
                let disc = b * b - c2;
                if disc >= 0.0 {
                    let t = b - disc.sqrt();
                    if t > NEAR && t < self.depth[idx] {
                        self.depth[idx] = t;
                    }
                }
            }
        }
    }

    /// Turns the z-buffer into noisy points in `out`; returns how many. Rays are measured in
    /// the camera frame and reported through the believed pose.
    fn sample(&mut self, out: &mut [f64]) -> usize {
        let pos = Vector3::from(self.settings.position);
        let hits = self.depth.iter().filter(|d| d.is_finite()).count();
        let capacity = out.len() / 3;
        let expected =
            hits as f64 * ((1.0 - self.settings.dropout) + self.settings.outlier_fraction) + 1.0;
        let stride = (expected / capacity.max(1) as f64).ceil().max(1.0) as usize;
        let mut n = 0;
        let mut seen = 0usize;
        for idx in 0..self.depth.len() {
            let t = self.depth[idx];
            if !t.is_finite() {
                continue;
            }
            seen += 1;
            if !seen.is_multiple_of(stride) || n == capacity {
                continue;
            }
            if self.rng.uniform() < self.settings.dropout {
                continue;
            }
            let range = if self.rng.uniform() < self.settings.outlier_fraction {
                t * (0.7 + 0.3 * self.rng.uniform())
            } else {
                t + self.settings.noise_sigma * self.rng.normal()
            };
            let p = pos + self.rotation * (self.rays[idx] * range);
            out[3 * n..3 * n + 3].copy_from_slice(p.as_slice());
            n += 1;
        }
        n
    }
}
