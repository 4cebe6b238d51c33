//! The Riccati QP and the clarabel QP give the same solution on random LCSs.

use knead_c3::qp::{Bounds, Cost, solve_qp};
use knead_c3::riccati::solve_qp_riccati;
use knead_c3::{Lcs, Stage};
use knead_lcp::generate::Rng;
use nalgebra::{DMatrix, DVector};

fn random_matrix(r: usize, c: usize, scale: f64, rng: &mut Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.range(-scale, scale))
}

#[test]
fn same_solution_on_random_problems() {
    let mut rng = Rng::new(9);
    for trial in 0..40 {
        let (n, m, p, big_n) = (2 + trial % 9, 1 + trial % 8, 1 + trial % 3, 1 + trial % 5);
        let stages: Vec<Stage> = (0..big_n)
            .map(|_| Stage {
                a: DMatrix::identity(n, n) + random_matrix(n, n, 0.1, &mut rng),
                b: random_matrix(n, p, 0.5, &mut rng),
                d: random_matrix(n, m, 0.5, &mut rng),
                d0: DVector::from_fn(n, |_, _| rng.range(-0.1, 0.1)),
                e: random_matrix(m, n, 1.0, &mut rng),
                f: DMatrix::identity(m, m) + random_matrix(m, m, 0.2, &mut rng),
                h: random_matrix(m, p, 0.5, &mut rng),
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
        let clarabel = solve_qp(&lcs, &cost, &Bounds::default(), &x0, &g, &target).unwrap();
        let (riccati, report) = solve_qp_riccati(&lcs, &cost, &x0, &g, &target).unwrap();
        let (zc, xc) = (clarabel.stages, clarabel.x_terminal);
        let (zr, xr) = (riccati.stages, riccati.x_terminal);
        assert_eq!(report.regularised_stages, 0);
        let scale = 1.0 + zc.iter().map(|z| z.amax()).fold(0.0, f64::max);
        for (a, b) in zc.iter().zip(&zr) {
            let err = (a - b).amax();
            assert!(
                err <= 1e-6 * scale,
                "trial {trial} (n {n} m {m} k {p} N {big_n}): {err:e}"
            );
        }
        assert!(
            (&xc - &xr).amax() <= 1e-6 * scale,
            "trial {trial}: terminal state"
        );
    }
}
