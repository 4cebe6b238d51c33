//! Original C3's projection by branch and bound: equal to the best of all 2^m modes on small
//! random stages, and refusing m > 16.

use knead_c3::Stage;
use knead_c3::miqp::{MiqpError, project_miqp};
use knead_lcp::generate::Rng;
use nalgebra::{DMatrix, DVector};

fn stage(n: usize, m: usize, k: usize, rng: &mut Rng) -> Stage {
    let rm =
        |r: usize, c: usize, rng: &mut Rng| DMatrix::from_fn(r, c, |_, _| rng.range(-1.0, 1.0));
    Stage {
        a: DMatrix::identity(n, n),
        b: rm(n, k, rng),
        d: rm(n, m, rng),
        d0: DVector::zeros(n),
        e: rm(m, n, rng),
        f: DMatrix::identity(m, m) * 2.0 + rm(m, m, rng) * 0.3,
        h: rm(m, k, rng),
        c: DVector::from_fn(m, |_, _| rng.range(-1.0, 1.0)),
    }
}

/// Best cost over all modes, independently of the branch and bound: every pair is either
/// λ_j = 0 or s_j = 0, and in each such mode each remaining sign constraint (s_j ≥ 0 or
/// λ_j ≥ 0) is either active or not; every combination is an equality-constrained least
/// squares solved by its KKT system, and the feasible ones compete.
fn brute_force(st: &Stage, v: &DVector<f64>, u: &DVector<f64>) -> f64 {
    let (n, m, k) = (st.nx(), st.nlambda(), st.nu());
    let nd = n + m + k;
    let mut best = f64::INFINITY;
    // Each pair: λ_j = 0 (s_j ≥ 0 free or active) or s_j = 0 (λ_j ≥ 0 free or active).
    for mode in 0..(1u32 << m) {
        for active in 0..(1u32 << m) {
            // Equalities: rows of C δ = e.
            let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
            let srow = |j: usize| {
                let mut r = DVector::zeros(nd);
                for c in 0..n {
                    r[c] = st.e[(j, c)];
                }
                for c in 0..m {
                    r[n + c] = st.f[(j, c)];
                }
                for c in 0..k {
                    r[n + m + c] = st.h[(j, c)];
                }
                (r, -st.c[j])
            };
            for j in 0..m {
                let lam_zero = mode & (1 << j) != 0;
                let both = active & (1 << j) != 0;
                if lam_zero || both {
                    let mut r = DVector::zeros(nd);
                    r[n + j] = 1.0;
                    rows.push((r, 0.0));
                }
                if !lam_zero || both {
                    rows.push(srow(j));
                }
            }
            let r = rows.len();
            let mut kkt = DMatrix::zeros(nd + r, nd + r);
            let mut rhs = DVector::zeros(nd + r);
            for i in 0..nd {
                kkt[(i, i)] = 2.0 * u[i];
                rhs[i] = 2.0 * u[i] * v[i];
            }
            for (a, (row, e)) in rows.iter().enumerate() {
                for i in 0..nd {
                    kkt[(nd + a, i)] = row[i];
                    kkt[(i, nd + a)] = row[i];
                }
                rhs[nd + a] = *e;
            }
            let Some(sol) = kkt.clone().lu().solve(&rhs) else {
                continue;
            };
            let d = sol.rows(0, nd).clone_owned();
            let s = &st.e * d.rows(0, n) + &st.f * d.rows(n, m) + &st.h * d.rows(n + m, k) + &st.c;
            let ok = (0..m)
                .all(|j| d[n + j] >= -1e-9 && s[j] >= -1e-9 && (d[n + j] * s[j]).abs() <= 1e-9);
            if ok && (&kkt * &sol - &rhs).amax() < 1e-8 {
                let cost: f64 = (0..nd).map(|i| u[i] * (d[i] - v[i]).powi(2)).sum();
                best = best.min(cost);
            }
        }
    }
    best
}

#[test]
fn branch_and_bound_finds_the_best_mode() {
    let mut rng = Rng::new(5);
    for trial in 0..60 {
        let (n, m, k) = (2, 1 + trial % 4, 1);
        let st = stage(n, m, k, &mut rng);
        let nd = n + m + k;
        let v = DVector::from_fn(nd, |_, _| rng.range(-1.0, 1.0));
        let u = DVector::from_fn(nd, |_, _| rng.range(0.1, 10.0));
        let d = project_miqp(&st, &v, &u).unwrap();
        let got: f64 = (0..nd).map(|i| u[i] * (d[i] - v[i]).powi(2)).sum();
        let best = brute_force(&st, &v, &u);
        assert!(
            (got - best).abs() <= 1e-6 * (1.0 + best),
            "trial {trial} (m {m}): {got} vs {best}"
        );
    }
}

#[test]
fn more_than_sixteen_pairs_are_refused() {
    let mut rng = Rng::new(6);
    let st = stage(2, 17, 1, &mut rng);
    let v = DVector::zeros(2 + 17 + 1);
    assert_eq!(
        project_miqp(&st, &v, &DVector::from_element(20, 1.0)),
        Err(MiqpError::TooLarge(17))
    );
}
