//! The C3+ closed-form projection equals a brute-force projection over all 2^m modes on
//! small random problems: the U-weighted nearest point with λ_j = 0 ≤ η_j or η_j = 0 ≤ λ_j.

use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, Stage};
use knead_lcp::generate::Rng;
use nalgebra::{DMatrix, DVector};

fn controller(n: usize, m: usize, k: usize, u: DVector<f64>) -> C3Plus {
    let stage = Stage {
        a: DMatrix::identity(n, n),
        b: DMatrix::zeros(n, k),
        d: DMatrix::zeros(n, m),
        d0: DVector::zeros(n),
        e: DMatrix::zeros(m, n),
        f: DMatrix::identity(m, m),
        h: DMatrix::zeros(m, k),
        c: DVector::zeros(m),
    };
    let cost = Cost {
        q: DMatrix::identity(n, n),
        r: DMatrix::identity(k, k),
        qn: DMatrix::identity(n, n),
        x_des: DVector::zeros(n),
    };
    let nz = n + 2 * m + k;
    C3Plus::new(
        Lcs::new(vec![stage], 0.1).unwrap(),
        cost,
        Bounds::default(),
        DVector::from_element(nz, 1.0),
        u,
        C3Settings::default(),
    )
}

#[test]
fn closed_form_projection_is_the_brute_force_minimum() {
    let mut rng = Rng::new(42);
    for trial in 0..500 {
        let (n, m, k) = (2, 1 + trial % 6, 1);
        let nz = n + 2 * m + k;
        let u = DVector::from_fn(nz, |_, _| rng.range(0.01, 100.0));
        let c3 = controller(n, m, k, u.clone());
        let v = DVector::from_fn(nz, |_, _| rng.range(-1.0, 1.0));
        let got = c3.project(&v);
        let mut best = f64::INFINITY;
        for mode in 0..(1u32 << m) {
            let mut cost = 0.0;
            for j in 0..m {
                let (li, ei) = (n + j, n + m + k + j);
                let (lam, eta) = (v[li], v[ei]);
                cost += if mode & (1 << j) != 0 {
                    u[li] * lam * lam + u[ei] * eta.min(0.0).powi(2) // λ = 0, η ≥ 0
                } else {
                    u[ei] * eta * eta + u[li] * lam.min(0.0).powi(2) // η = 0, λ ≥ 0
                };
            }
            best = best.min(cost);
        }
        let got_cost: f64 = (0..nz).map(|i| u[i] * (got[i] - v[i]).powi(2)).sum();
        assert!(
            (got_cost - best).abs() <= 1e-12 * (1.0 + best),
            "trial {trial}: {got_cost} vs {best}"
        );
        for j in 0..m {
            let (lam, eta) = (got[n + j], got[n + m + k + j]);
            assert!(
                lam >= 0.0 && eta >= 0.0 && lam * eta == 0.0,
                "trial {trial}: complementary"
            );
        }
    }
}
