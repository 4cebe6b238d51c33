//! 3×3 linear algebra for the particle update: a rotation-variant SVD (Jacobi on FᵀF started
//! from the particle's previous V, then Gram–Schmidt on FV, after McAdams et al. 2011) that is
//! exact to rounding near σ ≈ 1, where dough lives, and never fails on finite input.

use nalgebra::{Matrix3, Vector3};

/// F = U diag(σ) Vᵀ with U, V proper rotations (det = +1), σ₀ ≥ σ₁ ≥ |σ₂|; σ₂ < 0 when the
/// element is inverted (det F < 0).
#[derive(Debug, Clone, Copy)]
pub struct Svd3 {
    /// Left rotation.
    pub u: Matrix3<f64>,
    /// Singular values (the last may be negative).
    pub sigma: Vector3<f64>,
    /// Right rotation.
    pub v: Matrix3<f64>,
}

impl Svd3 {
    /// U diag(σ) Vᵀ.
    pub fn recompose(&self, sigma: &Vector3<f64>) -> Matrix3<f64> {
        self.u * Matrix3::from_diagonal(sigma) * self.v.transpose()
    }
}

/// Jacobi sweeps on FᵀF: 4 sweeps reduce the off-diagonal of a near-identity matrix below
/// 1e-16 relative; more never hurt, so the loop stops on convergence or after 8.
const MAX_SWEEPS: usize = 8;

/// The rotation-variant SVD of `f`.
pub fn svd3(f: &Matrix3<f64>) -> Svd3 {
    svd3_from(f, &Matrix3::identity())
}

/// The rotation-variant SVD of `f`, starting the Jacobi iteration from the rotation `v0` (a
/// particle's V of the previous substep): FᵀF is then nearly diagonal in that basis and one
/// sweep or none converges. Any rotation gives the same result to rounding.
pub fn svd3_from(f: &Matrix3<f64>, v0: &Matrix3<f64>) -> Svd3 {
    let mut v = *v0;
    let mut s = v.transpose() * (f.transpose() * f) * v;
    let scale = s.m11.abs() + s.m22.abs() + s.m33.abs();
    // An off-diagonal ε of FᵀF moves the reconstructed F by ≈ ε/2: below 1e-13 of the trace,
    // far under what a substep changes.
    let tiny = 1e-300 + scale * 1e-13;
    for _ in 0..MAX_SWEEPS {
        let off = s.m12.abs() + s.m13.abs() + s.m23.abs();
        if off <= tiny {
            break;
        }
        jacobi_rotate(&mut s, &mut v, 0, 1, tiny);
        jacobi_rotate(&mut s, &mut v, 0, 2, tiny);
        jacobi_rotate(&mut s, &mut v, 1, 2, tiny);
    }
    // Sort eigenvalues (σ²) descending; every swap negates a column to keep det V = +1.
    let mut eig = [s.m11, s.m22, s.m33];
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        if eig[a] < eig[b] {
            eig.swap(a, b);
            v.swap_columns(a, b);
            v.set_column(b, &(-v.column(b)));
        }
    }
    // U from Gram–Schmidt on the columns of B = F V (their norms are σ, descending): u₂ =
    // u₀ × u₁ keeps det U = +1 and leaves σ₂ its sign.
    let b = f * v;
    let b0 = b.column(0).into_owned();
    let b1 = b.column(1).into_owned();
    let b2 = b.column(2).into_owned();
    let s0 = b0.norm();
    let u0 = if s0 > 1e-150 {
        b0 / s0
    } else {
        any_unit(&Vector3::x(), &b1)
    };
    let r1 = b1 - u0 * u0.dot(&b1);
    let n1 = r1.norm();
    let u1 = if n1 > 1e-150 * (1.0 + s0) {
        r1 / n1
    } else {
        any_unit(&u0, &b2)
    };
    let u2 = u0.cross(&u1);
    let u = Matrix3::from_columns(&[u0, u1, u2]);
    Svd3 {
        u,
        sigma: Vector3::new(s0, u1.dot(&b1), u2.dot(&b2)),
        v,
    }
}

/// A unit vector orthogonal to unit `a`, preferring the direction of `hint`.
fn any_unit(a: &Vector3<f64>, hint: &Vector3<f64>) -> Vector3<f64> {
    for candidate in [*hint, Vector3::x(), Vector3::y(), Vector3::z()] {
        let r = candidate - a * a.dot(&candidate);
        let n = r.norm();
        if n > 1e-6 * (1.0 + candidate.norm()) {
            return r / n;
        }
    }
    Vector3::z()
}

/// One Jacobi rotation zeroing s[p][q] (Numerical Recipes' update, touching only the rows
/// and columns it changes): S ← JᵀSJ, V ← VJ.
#[inline(always)]
fn jacobi_rotate(s: &mut Matrix3<f64>, v: &mut Matrix3<f64>, p: usize, q: usize, tiny: f64) {
    let spq = s[(p, q)];
    if spq.abs() <= tiny {
        return;
    }
    let r = 3 - p - q;
    let tau = (s[(q, q)] - s[(p, p)]) / (2.0 * spq);
    let t = tau.signum() / (tau.abs() + (1.0 + tau * tau).sqrt());
    let c = 1.0 / (1.0 + t * t).sqrt();
    let sn = t * c;
    s[(p, p)] -= t * spq;
    s[(q, q)] += t * spq;
    s[(p, q)] = 0.0;
    s[(q, p)] = 0.0;
    let srp = s[(r, p)];
    let srq = s[(r, q)];
    let np = c * srp - sn * srq;
    let nq = sn * srp + c * srq;
    s[(r, p)] = np;
    s[(p, r)] = np;
    s[(r, q)] = nq;
    s[(q, r)] = nq;
    for k in 0..3 {
        let vp = v[(k, p)];
        let vq = v[(k, q)];
        v[(k, p)] = c * vp - sn * vq;
        v[(k, q)] = sn * vp + c * vq;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(f: Matrix3<f64>) {
        let d = svd3(&f);
        let back = d.recompose(&d.sigma);
        assert!(
            (back - f).norm() <= 1e-12 * (1.0 + f.norm()),
            "{f} vs {back}"
        );
        assert!((d.u.determinant() - 1.0).abs() < 1e-12);
        assert!((d.v.determinant() - 1.0).abs() < 1e-12);
        assert!((d.u.transpose() * d.u - Matrix3::identity()).norm() < 1e-12);
        assert!(d.sigma[0] >= d.sigma[1] - 1e-12 && d.sigma[1] >= d.sigma[2].abs() - 1e-12);
        assert!((d.sigma.product() - f.determinant()).abs() < 1e-10 * (1.0 + f.norm().powi(3)));
    }

    #[test]
    fn reconstructs_rotations_inversions_and_degenerate_matrices() {
        check(Matrix3::identity());
        check(Matrix3::zeros());
        check(Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)));
        check(Matrix3::from_diagonal(&Vector3::new(2.0, 2.0, 2.0)));
        check(Matrix3::new(1.0, 0.2, 0.0, 0.0, 0.9, 0.1, 0.05, 0.0, 1.1));
        check(Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)); // a reflection
        check(Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 1.0, 0.0, 1.0)); // rank 2
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let f = Matrix3::from_fn(|_, _| next());
            check(f);
            check(Matrix3::identity() + 0.05 * Matrix3::from_fn(|_, _| next()));
        }
    }
}
