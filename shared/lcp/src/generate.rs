//! Problem generators for tests and benchmarks: Murty's matrix, random P-matrix, PSD and
//! Stewart–Trinkle contact LCPs. Deterministic for a seed (SplitMix64, no dependency).

use crate::problem::Lcp;

/// SplitMix64: small, fast, good enough for test data.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9e37_79b9_7f4a_7c15)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// Murty's matrix: 1 on the diagonal, 2 above; q_i = −Σ_{j≥i} 2^j. Lemke with e = 1 takes
/// 2ⁿ pivots on it (counting the one that brings in the artificial variable).
pub fn murty(n: usize) -> Lcp {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0;
        for j in i + 1..n {
            m[i * n + j] = 2.0;
        }
    }
    let q = (0..n)
        .map(|i| -(i..n).map(|j| 2f64.powi(j as i32)).sum::<f64>())
        .collect();
    Lcp { n, m, q }
}

/// A random non-symmetric positive definite (hence P-) matrix M = AAᵀ/n + I + (S − Sᵀ) and
/// q uniform in [−1, 1]: the LCP has exactly one solution.
pub fn random_p_matrix(n: usize, rng: &mut Rng) -> Lcp {
    let a: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let s: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let aat: f64 = (0..n).map(|k| a[i * n + k] * a[j * n + k]).sum();
            m[i * n + j] = aat / n as f64 + s[i * n + j] - s[j * n + i];
        }
        m[i * n + i] += 1.0;
    }
    let q = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    Lcp { n, m, q }
}

/// A random symmetric PSD matrix of rank `rank` < n, with q = w* − M z* built from a known
/// complementary pair (z*, w*), so a solution exists. Returns the LCP and w* (every solution
/// has w = w*: Mz is unique over the solution set of a convex QP).
pub fn random_psd(n: usize, rank: usize, rng: &mut Rng) -> (Lcp, Vec<f64>) {
    let b: Vec<f64> = (0..n * rank).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            m[i * n + j] = (0..rank).map(|k| b[i * rank + k] * b[j * rank + k]).sum();
        }
    }
    let mut z = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        if rng.uniform() < 0.5 {
            z[i] = rng.range(0.0, 1.0);
        } else {
            w[i] = rng.range(0.0, 1.0);
        }
    }
    let q = (0..n)
        .map(|i| w[i] - (0..n).map(|j| m[i * n + j] * z[j]).sum::<f64>())
        .collect();
    (Lcp { n, m, q }, w)
}

/// A Stewart–Trinkle contact LCP (paper eq. 4) with `contacts` contacts, `directions`
/// friction directions each (in ± pairs) on `dofs` generalised velocities, unknowns ordered
/// [λ_t; λ_n; ζ] (n = (directions + 2) · contacts). Random SPD mass matrix, Jacobians,
/// friction coefficients in [0.1, 1], gaps φ in [−1 mm, 5 mm], velocities in [−1, 1] m/s.
pub fn stewart_trinkle(contacts: usize, directions: usize, dofs: usize, rng: &mut Rng) -> Lcp {
    assert!(directions.is_multiple_of(2), "directions come in ± pairs");
    let (nc, nf, nv) = (contacts, directions, dofs);
    let dt = 1e-3;
    // Mass matrix M = LLᵀ + I (SPD); we need M⁻¹J, computed by Cholesky solves.
    let l: Vec<f64> = (0..nv * nv).map(|_| rng.range(-0.5, 0.5)).collect();
    let mut mass = vec![0.0; nv * nv];
    for i in 0..nv {
        for j in 0..nv {
            mass[i * nv + j] =
                (0..nv).map(|k| l[i * nv + k] * l[j * nv + k]).sum::<f64>() / nv as f64;
        }
        mass[i * nv + i] += rng.range(0.5, 2.0);
    }
    let chol = cholesky(&mass, nv);
    let jn: Vec<Vec<f64>> = (0..nc)
        .map(|_| (0..nv).map(|_| rng.range(-1.0, 1.0)).collect())
        .collect();
    let mut jt: Vec<Vec<f64>> = Vec::with_capacity(nc * nf);
    for _ in 0..nc {
        for _ in 0..nf / 2 {
            let d: Vec<f64> = (0..nv).map(|_| rng.range(-1.0, 1.0)).collect();
            jt.push(d.clone());
            jt.push(d.iter().map(|x| -x).collect());
        }
    }
    let minv = |col: &[f64]| chol_solve(&chol, nv, col);
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let v: Vec<f64> = (0..nv).map(|_| rng.range(-1.0, 1.0)).collect();
    let n = (nf + 2) * nc;
    let mut m = vec![0.0; n * n];
    let cols: Vec<&Vec<f64>> = jt.iter().chain(jn.iter()).collect();
    let minv_cols: Vec<Vec<f64>> = cols.iter().map(|c| minv(c)).collect();
    let k = nc * nf + nc;
    for i in 0..k {
        for j in 0..k {
            m[i * n + j] = dot(cols[i], &minv_cols[j]);
        }
    }
    for c in 0..nc {
        for d in 0..nf {
            let t = c * nf + d;
            m[t * n + (k + c)] = 1.0; // E
            m[(k + c) * n + t] = -1.0; // −Eᵀ
        }
        m[(k + c) * n + (nc * nf + c)] = rng.range(0.1, 1.0); // μ
    }
    let mut q = vec![0.0; n];
    for (i, col) in cols.iter().enumerate() {
        q[i] = dot(col, &v);
    }
    for c in 0..nc {
        q[nc * nf + c] += rng.range(-1e-3, 5e-3) / dt;
    }
    Lcp { n, m, q }
}

fn cholesky(a: &[f64], n: usize) -> Vec<f64> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            l[i * n + j] = if i == j {
                (a[i * n + i] - s).sqrt()
            } else {
                (a[i * n + j] - s) / l[j * n + j]
            };
        }
    }
    l
}

fn chol_solve(l: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    let mut y = b.to_vec();
    for i in 0..n {
        let s: f64 = (0..i).map(|k| l[i * n + k] * y[k]).sum();
        y[i] = (y[i] - s) / l[i * n + i];
    }
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|k| l[k * n + i] * y[k]).sum();
        y[i] = (y[i] - s) / l[i * n + i];
    }
    y
}
