//! The Riccati path allocates nothing per solve once its workspace is sized: a counting
//! global allocator watches repeated solves of a dough-size QP (n_x 54, m 72, n_u 3, N 10,
//! the same LCS at every stage, λ acting through the velocity rows only) and of a
//! time-varying one.

use knead_c3::riccati::RiccatiWorkspace;
use knead_c3::{Cost, Lcs, Stage};
use nalgebra::{DMatrix, DVector};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// An LCS, its cost, G and the consensus target per stage, x₀.
type Qp = (
    Lcs,
    Cost,
    Vec<DVector<f64>>,
    Vec<DVector<f64>>,
    DVector<f64>,
);

fn problem(time_varying: bool) -> Qp {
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

#[test]
fn riccati_solves_allocate_nothing_once_sized() {
    for time_varying in [false, true] {
        let (lcs, cost, g, target, x0) = problem(time_varying);
        let mut ws = RiccatiWorkspace::new(lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon());
        let mut out = ws.solution();
        ws.solve(&lcs, &cost, &x0, &g, &target, &mut out).unwrap();
        let first = out.clone();
        let (result, n) = knead_alloc_count::on_this_thread(|| {
            for _ in 0..5 {
                ws.solve(&lcs, &cost, &x0, &g, &target, &mut out)?;
            }
            Ok::<(), knead_c3::QpError>(())
        });
        result.unwrap();
        assert_eq!(
            n, 0,
            "time-varying {time_varying}: {n} allocations in 5 solves"
        );
        assert_eq!(out, first, "the same QP gives the same solution");
        assert!(out.x_terminal.iter().all(|v| v.is_finite()));
    }
}
