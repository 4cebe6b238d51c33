//! Test problems shared by the Riccati tests.
#![allow(dead_code)] // each test file uses some of these

use knead_c3::{Cost, Lcs, Stage};
use nalgebra::{DMatrix, DVector};

/// A deterministic uniform number in [−1, 1).
pub fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// An LCS, its cost, G and the consensus target per stage, x₀.
pub type Qp = (
    Lcs,
    Cost,
    Vec<DVector<f64>>,
    Vec<DVector<f64>>,
    DVector<f64>,
);

/// The dough-size QP (n_x 54, m 72, n_u 3, N 10; λ acting through the velocity rows only),
/// the same LCS at every stage or a different one per stage.
pub fn dough_size_qp(time_varying: bool) -> Qp {
    let (q_dim, nu, m, big_n, dt) = (27, 3, 72, 10, 0.01);
    let nx = 2 * q_dim;
    let mut seed = 7;
    let mut stages = Vec::new();
    for k in 0..big_n {
        let mut a = DMatrix::<f64>::identity(nx, nx);
        for i in 0..q_dim {
            a[(i, q_dim + i)] = dt;
        }
        let mut b = DMatrix::<f64>::zeros(nx, nu);
        for j in 0..nu {
            b[(q_dim + 24 + j, j)] = dt;
            b[(24 + j, j)] = dt * dt;
        }
        let jac = DMatrix::from_fn(q_dim, m, |_, _| lcg(&mut seed));
        let mut d = DMatrix::<f64>::zeros(nx, m);
        d.view_mut((0, 0), (q_dim, m))
            .copy_from(&(&jac * (dt * dt / 0.018)));
        d.view_mut((q_dim, 0), (q_dim, m))
            .copy_from(&(&jac * (dt / 0.018)));
        let mut e = DMatrix::<f64>::zeros(m, nx);
        e.view_mut((0, 0), (m, q_dim))
            .copy_from(&(jac.transpose() / dt));
        e.view_mut((0, q_dim), (m, q_dim))
            .copy_from(&jac.transpose());
        let f = jac.transpose() * &jac * (dt / 0.018) + DMatrix::identity(m, m) * 1e-3;
        let h = DMatrix::from_fn(m, nu, |_, _| 0.01 * lcg(&mut seed));
        let c = DVector::from_fn(m, |_, _| lcg(&mut seed).abs());
        let stage = Stage {
            a,
            b,
            d,
            d0: DVector::zeros(nx),
            e,
            f,
            h,
            c,
        };
        if k == 0 || time_varying {
            stages.push(stage);
        } else {
            stages.push(stages[0].clone());
        }
    }
    let lcs = Lcs::new(stages, dt).unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_fn(
        nx,
        |i, _| if i < q_dim { 10.0 } else { 1.0 },
    ));
    let cost = Cost {
        q: q.clone(),
        r: DMatrix::identity(nu, nu) * 0.1,
        qn: q,
        x_des: DVector::zeros(nx),
    };
    let nz = nx + 2 * m + nu;
    let g1 = DVector::from_fn(nz, |i, _| {
        if (nx..nx + m).contains(&i) || i >= nx + m + nu {
            1.0
        } else {
            0.0
        }
    });
    let g = vec![g1; big_n];
    let target: Vec<DVector<f64>> = (0..big_n)
        .map(|_| DVector::from_fn(nz, |_, _| 0.01 * lcg(&mut seed)))
        .collect();
    let x0 = DVector::from_fn(nx, |_, _| 0.01 * lcg(&mut seed));
    (lcs, cost, g, target, x0)
}

/// A small random QP of the shapes `riccati_vs_clarabel` covers (trial 0 … 39).
pub fn random_qp(trial: usize, rng: &mut knead_lcp::generate::Rng) -> Qp {
    let random = |r: usize, c: usize, scale: f64, rng: &mut knead_lcp::generate::Rng| {
        DMatrix::from_fn(r, c, |_, _| rng.range(-scale, scale))
    };
    let (n, m, p, big_n) = (2 + trial % 9, 1 + trial % 8, 1 + trial % 3, 1 + trial % 5);
    let stages: Vec<Stage> = (0..big_n)
        .map(|_| Stage {
            a: DMatrix::identity(n, n) + random(n, n, 0.1, rng),
            b: random(n, p, 0.5, rng),
            d: random(n, m, 0.5, rng),
            d0: DVector::from_fn(n, |_, _| rng.range(-0.1, 0.1)),
            e: random(m, n, 1.0, rng),
            f: DMatrix::identity(m, m) + random(m, m, 0.2, rng),
            h: random(m, p, 0.5, rng),
            c: DVector::from_fn(m, |_, _| rng.range(-1.0, 1.0)),
        })
        .collect();
    let lcs = Lcs::new(stages, 0.01).unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_fn(n, |_, _| rng.range(0.0, 10.0)));
    let cost = Cost {
        q: q.clone(),
        r: DMatrix::from_diagonal(&DVector::from_fn(p, |_, _| rng.range(0.1, 2.0))),
        qn: q,
        x_des: DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0)),
    };
    let nz = n + 2 * m + p;
    let g: Vec<DVector<f64>> = (0..big_n)
        .map(|_| {
            DVector::from_fn(nz, |i, _| {
                if i >= n && !(n + m..n + m + p).contains(&i) {
                    rng.range(0.5, 50.0)
                } else {
                    0.0
                }
            })
        })
        .collect();
    let target: Vec<DVector<f64>> = (0..big_n)
        .map(|_| DVector::from_fn(nz, |_, _| rng.range(-1.0, 1.0)))
        .collect();
    let x0 = DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0));
    (lcs, cost, g, target, x0)
}
