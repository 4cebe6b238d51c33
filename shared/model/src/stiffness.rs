//! Spring constants from Young's modulus: per tetrahedron, the spring stiffnesses of its six
//! edges that best reproduce (least squares, Frobenius norm) the linear-FEM stiffness matrix
//! of the constant-strain tetrahedron (Lloyd, Székely & Harders 2007). For a regular
//! tetrahedron of edge l at ν = 1/4 this gives k = (2√2/25)·E·l. A network edge shared by
//! several tetrahedra gets the sum. Yield forces follow paper eq. (8): f_y = k·l·σ_y / E.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The six edges of a tetrahedron as local vertex pairs.
pub const TET_EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Volume of a tetrahedron (unsigned).
pub fn tet_volume(x: &[[f64; 3]; 4]) -> f64 {
    let d = edge_matrix(x);
    d.determinant().abs() / 6.0
}

fn edge_matrix(x: &[[f64; 3]; 4]) -> Matrix3<f64> {
    let p = |i: usize| Vector3::from(x[i]);
    Matrix3::from_columns(&[p(1) - p(0), p(2) - p(0), p(3) - p(0)])
}

/// Least-squares spring constants of the six edges (order [`TET_EDGES`]), clamped at zero.
/// `None` for a degenerate (zero-volume) tetrahedron.
pub fn tet_spring_constants(x: &[[f64; 3]; 4], youngs: f64, poisson: f64) -> Option<[f64; 6]> {
    let d = edge_matrix(x);
    let volume = d.determinant().abs() / 6.0;
    let scale = (0..6)
        .map(|e| {
            let (a, b) = TET_EDGES[e];
            (Vector3::from(x[b]) - Vector3::from(x[a])).norm()
        })
        .fold(0.0f64, f64::max);
    if volume.is_nan() || volume <= 1e-12 * scale.powi(3) {
        return None;
    }
    let dinv = d.try_inverse()?;
    // Gradients of the barycentric shape functions.
    let mut grad = [Vector3::zeros(); 4];
    for k in 0..3 {
        grad[k + 1] = dinv.row(k).transpose();
    }
    grad[0] = -(grad[1] + grad[2] + grad[3]);
    let mut bmat = SMatrix::<f64, 6, 12>::zeros();
    for (i, g) in grad.iter().enumerate() {
        let c = 3 * i;
        bmat[(0, c)] = g.x;
        bmat[(1, c + 1)] = g.y;
        bmat[(2, c + 2)] = g.z;
        bmat[(3, c + 1)] = g.z;
        bmat[(3, c + 2)] = g.y;
        bmat[(4, c)] = g.z;
        bmat[(4, c + 2)] = g.x;
        bmat[(5, c)] = g.y;
        bmat[(5, c + 1)] = g.x;
    }
    let lambda = youngs * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
    let mu = youngs / (2.0 * (1.0 + poisson));
    let mut c = SMatrix::<f64, 6, 6>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            c[(i, j)] = lambda;
        }
        c[(i, i)] = lambda + 2.0 * mu;
        c[(i + 3, i + 3)] = mu;
    }
    let k_fem = bmat.transpose() * c * bmat * volume;
    let mut g = [SVector::<f64, 12>::zeros(); 6];
    for (e, &(a, b)) in TET_EDGES.iter().enumerate() {
        let n = (Vector3::from(x[b]) - Vector3::from(x[a])).normalize();
        for k in 0..3 {
            g[e][3 * a + k] = -n[k];
            g[e][3 * b + k] = n[k];
        }
    }
    let mut normal = SMatrix::<f64, 6, 6>::zeros();
    let mut rhs = SVector::<f64, 6>::zeros();
    for e in 0..6 {
        for f in 0..6 {
            normal[(e, f)] = g[e].dot(&g[f]).powi(2);
        }
        rhs[e] = (g[e].transpose() * k_fem * g[e])[(0, 0)];
    }
    let k = normal.lu().solve(&rhs)?;
    let mut out = [0.0; 6];
    for e in 0..6 {
        out[e] = k[e].max(0.0);
    }
    Some(out)
}

/// Paper eq. (8): the yield force of a spring k of length l in a material of Young's modulus
/// E and yield stress σ_y.
pub fn yield_force(k: f64, length: f64, yield_stress: f64, youngs: f64) -> f64 {
    k * length * yield_stress / youngs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_tetrahedron_at_quarter_poisson_matches_lloyd() {
        let l = 0.03;
        let s = l / 2f64.sqrt();
        // Alternate corners of a cube of side s: a regular tetrahedron of edge l.
        let x = [[0.0, 0.0, 0.0], [s, s, 0.0], [s, 0.0, s], [0.0, s, s]];
        let e = 8000.0;
        let k = tet_spring_constants(&x, e, 0.25).unwrap();
        let expected = 2.0 * 2f64.sqrt() / 25.0 * e * l;
        for ke in k {
            assert!(
                (ke - expected).abs() <= 1e-9 * expected,
                "{ke} vs {expected}"
            );
        }
    }

    #[test]
    fn degenerate_tetrahedra_are_rejected() {
        let flat = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ];
        assert!(tet_spring_constants(&flat, 1.0, 0.25).is_none());
    }

    #[test]
    fn yield_force_is_eq_8() {
        assert!((yield_force(100.0, 0.02, 800.0, 8000.0) - 0.2).abs() < 1e-15);
    }
}
