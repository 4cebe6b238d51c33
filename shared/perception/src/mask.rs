//! The end effector in the camera's view. The tool is a sphere at a pose the robot reports;
//! a depth camera sees its surface and not the dough behind it. The estimator removes the
//! sphere's own points by that pose, and flags the vertices the sphere hides rather than
//! estimating them from whatever is left beside it.
//!
//! ```
//! use knead_perception::{EeMask, Sphere};
//! use nalgebra::Vector3;
//!
//! // A 2 cm sphere 5 cm above the origin, seen from 50 cm above it.
//! let mask = EeMask {
//!     sphere: Sphere { centre: [0.0, 0.0, 0.05], radius: 0.02 },
//!     camera: [0.0, 0.0, 0.5],
//!     margin: 0.002,
//! };
//! assert!(mask.covers(&Vector3::new(0.0, 0.0, 0.071)));   // a point of the sphere
//! assert!(mask.hides(&Vector3::new(0.0, 0.0, 0.0)));      // straight below it
//! assert!(!mask.hides(&Vector3::new(0.05, 0.0, 0.0)));    // beside its shadow
//! ```

use nalgebra::Vector3;

/// A sphere: the EE tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre (m, world frame).
    pub centre: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

/// What the estimator knows of the EE in one frame: the sphere and the camera's optical
/// centre. Both tests use the sphere's radius plus `margin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeMask {
    /// The EE sphere at the frame's time.
    pub sphere: Sphere,
    /// The camera's optical centre (m, world frame): the cloud's camera pose.
    pub camera: [f64; 3],
    /// Added to the radius (m): the depth noise and the error of the reported pose.
    pub margin: f64,
}

impl EeMask {
    fn reach(&self) -> f64 {
        self.sphere.radius + self.margin
    }

    /// True when `p` lies within the sphere's radius plus the margin: a return of the tool,
    /// not of the dough.
    pub fn covers(&self, p: &Vector3<f64>) -> bool {
        (p - Vector3::from(self.sphere.centre)).norm_squared() <= self.reach().powi(2)
    }

    /// True when the camera cannot see `p`: the sphere (radius plus margin) meets the line of
    /// sight from the camera to `p` before it reaches `p`, or covers `p`.
    pub fn hides(&self, p: &Vector3<f64>) -> bool {
        self.hides_within(p, 0.0)
    }

    /// [`EeMask::hides`] with the sphere's radius grown by a further `extra` (m).
    pub fn hides_within(&self, p: &Vector3<f64>, extra: f64) -> bool {
        let reach = self.reach() + extra;
        let c = Vector3::from(self.sphere.centre);
        if (p - c).norm_squared() <= reach * reach {
            return true;
        }
        let o = Vector3::from(self.camera);
        let d = p - o;
        let len2 = d.norm_squared();
        if len2 == 0.0 {
            return false;
        }
        // The closest point of the sight line to the centre, kept on the segment: a sphere
        // behind `p` (or behind the camera) hides nothing.
        let t = ((c - o).dot(&d) / len2).clamp(0.0, 1.0);
        (o + d * t - c).norm_squared() <= reach * reach
    }

    /// Copies the points of `points` (interleaved x y z) that the sphere does not cover into
    /// `out`; returns how many (`out` must hold `points.len()`).
    pub fn retain_dough(&self, points: &[f64], out: &mut [f64]) -> usize {
        let mut n = 0;
        for p in points.chunks_exact(3) {
            if !self.covers(&Vector3::new(p[0], p[1], p[2])) {
                out[3 * n..3 * n + 3].copy_from_slice(p);
                n += 1;
            }
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask() -> EeMask {
        EeMask {
            sphere: Sphere {
                centre: [0.0, 0.0, 0.05],
                radius: 0.02,
            },
            camera: [0.3, 0.0, 0.5],
            margin: 0.001,
        }
    }

    #[test]
    fn covers_exactly_the_inflated_ball() {
        let m = mask();
        assert!(m.covers(&Vector3::new(0.0, 0.0, 0.05 + 0.0209)));
        assert!(!m.covers(&Vector3::new(0.0, 0.0, 0.05 + 0.0211)));
    }

    #[test]
    fn hides_what_lies_behind_it_from_the_camera_only() {
        let m = mask();
        let c = Vector3::new(0.0, 0.0, 0.05);
        let cam = Vector3::new(0.3, 0.0, 0.5);
        // Beyond the sphere on the line from the camera: hidden.
        let behind = c + (c - cam).normalize() * 0.05;
        assert!(m.hides(&behind));
        // Between the camera and the sphere: seen.
        let before = c + (cam - c).normalize() * 0.05;
        assert!(!m.hides(&before));
        // Behind the camera is nothing; far to the side, seen.
        assert!(!m.hides(&Vector3::new(0.0, 0.2, 0.0)));
        // The extra reach widens the shadow.
        // (0.025 m to the side of `behind` passes the centre ≈ 0.0229 m off the sight line.)
        let edge = behind + Vector3::new(0.0, 0.025, 0.0);
        assert!(!m.hides(&edge) && m.hides_within(&edge, 0.004));
    }

    #[test]
    fn retains_the_points_outside_in_order() {
        let m = mask();
        let pts = [0.0, 0.0, 0.06, 0.1, 0.0, 0.0, 0.0, 0.0, 0.04, 0.2, 0.0, 0.0];
        let mut out = [0.0; 12];
        assert_eq!(m.retain_dough(&pts, &mut out), 2);
        assert_eq!(&out[..6], &[0.1, 0.0, 0.0, 0.2, 0.0, 0.0]);
    }
}
