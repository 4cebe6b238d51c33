//! Particles as structure of arrays: each field one contiguous vector, so the particle loops
//! stream through memory and split into per-thread chunks without copying.

use nalgebra::{Matrix3, Vector3};

/// The dough's material points. All particles share one mass and one rest volume (they are
/// sampled on a regular lattice).
#[derive(Debug, Clone, Default)]
pub struct Particles {
    /// Positions (m).
    pub x: Vec<Vector3<f64>>,
    /// Velocities (m/s).
    pub v: Vec<Vector3<f64>>,
    /// APIC affine velocity field C (1/s).
    pub c: Vec<Matrix3<f64>>,
    /// Elastic deformation gradient F.
    pub f: Vec<Matrix3<f64>>,
    /// Kirchhoff stress τ of the current F (kept so each substep needs one SVD).
    pub tau: Vec<Matrix3<f64>>,
    /// Right rotation V of F's last SVD (starts the next one).
    pub rot: Vec<Matrix3<f64>>,
    /// Accumulated plastic strain (for hardening, and to see where the dough yielded).
    pub alpha: Vec<f64>,
    /// False once a particle has left the domain: it no longer takes part.
    pub active: Vec<bool>,
    /// Mass of each particle (kg).
    pub mass: f64,
    /// Rest volume of each particle (m³).
    pub volume: f64,
}

impl Particles {
    /// Samples the box `min … min + size` at `spacing`, one particle at the centre of each
    /// spacing³ sub-cell, at rest and undeformed.
    pub fn block(min: [f64; 3], size: [f64; 3], spacing: f64, density: f64) -> Self {
        let counts: [usize; 3] =
            std::array::from_fn(|i| ((size[i] / spacing).round() as usize).max(1));
        // Stretch the spacing per axis so the block's extent is exact.
        let h: [f64; 3] = std::array::from_fn(|i| size[i] / counts[i] as f64);
        let n = counts.iter().product();
        let mut x = Vec::with_capacity(n);
        for i in 0..counts[0] {
            for j in 0..counts[1] {
                for k in 0..counts[2] {
                    x.push(Vector3::new(
                        min[0] + (i as f64 + 0.5) * h[0],
                        min[1] + (j as f64 + 0.5) * h[1],
                        min[2] + (k as f64 + 0.5) * h[2],
                    ));
                }
            }
        }
        let volume = h[0] * h[1] * h[2];
        Self::at_rest(x, volume, density)
    }

    /// Particles at the given positions, at rest and undeformed.
    pub fn at_rest(x: Vec<Vector3<f64>>, volume: f64, density: f64) -> Self {
        let n = x.len();
        Self {
            v: vec![Vector3::zeros(); n],
            c: vec![Matrix3::zeros(); n],
            f: vec![Matrix3::identity(); n],
            tau: vec![Matrix3::zeros(); n],
            rot: vec![Matrix3::identity(); n],
            alpha: vec![0.0; n],
            active: vec![true; n],
            mass: density * volume,
            volume,
            x,
        }
    }

    /// Number of particles (active or not).
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Total linear momentum of the active particles (kg·m/s).
    pub fn momentum(&self) -> Vector3<f64> {
        self.x
            .iter()
            .zip(&self.v)
            .zip(&self.active)
            .filter(|(_, a)| **a)
            .fold(Vector3::zeros(), |p, ((_, v), _)| p + v * self.mass)
    }

    /// Centroid of the active particles (m).
    pub fn centroid(&self) -> Vector3<f64> {
        let (sum, n) = self
            .x
            .iter()
            .zip(&self.active)
            .filter(|(_, a)| **a)
            .fold((Vector3::zeros(), 0usize), |(s, n), (x, _)| (s + x, n + 1));
        sum / n.max(1) as f64
    }

    /// Mutable views of the particle range `range`.
    pub(crate) fn chunk(&mut self, range: std::ops::Range<usize>) -> ParticleChunk<'_> {
        ParticleChunk {
            x: &mut self.x[range.clone()],
            v: &mut self.v[range.clone()],
            c: &mut self.c[range.clone()],
            f: &mut self.f[range.clone()],
            tau: &mut self.tau[range.clone()],
            rot: &mut self.rot[range.clone()],
            alpha: &mut self.alpha[range.clone()],
            active: &mut self.active[range],
        }
    }
}

/// Mutable views of a contiguous range of particles: one worker's share.
pub(crate) struct ParticleChunk<'a> {
    pub x: &'a mut [Vector3<f64>],
    pub v: &'a mut [Vector3<f64>],
    pub c: &'a mut [Matrix3<f64>],
    pub f: &'a mut [Matrix3<f64>],
    pub tau: &'a mut [Matrix3<f64>],
    pub rot: &'a mut [Matrix3<f64>],
    pub alpha: &'a mut [f64],
    pub active: &'a mut [bool],
}

impl<'a> ParticleChunk<'a> {
    /// Splits at `mid` (relative to this chunk).
    pub fn split_at(self, mid: usize) -> (ParticleChunk<'a>, ParticleChunk<'a>) {
        let (x0, x1) = self.x.split_at_mut(mid);
        let (v0, v1) = self.v.split_at_mut(mid);
        let (c0, c1) = self.c.split_at_mut(mid);
        let (f0, f1) = self.f.split_at_mut(mid);
        let (t0, t1) = self.tau.split_at_mut(mid);
        let (r0, r1) = self.rot.split_at_mut(mid);
        let (a0, a1) = self.alpha.split_at_mut(mid);
        let (s0, s1) = self.active.split_at_mut(mid);
        (
            ParticleChunk {
                x: x0,
                v: v0,
                c: c0,
                f: f0,
                tau: t0,
                rot: r0,
                alpha: a0,
                active: s0,
            },
            ParticleChunk {
                x: x1,
                v: v1,
                c: c1,
                f: f1,
                tau: t1,
                rot: r1,
                alpha: a1,
                active: s1,
            },
        )
    }
}
