//! Hard QPs — G scaled to 10¹², F = 0, Q singular, ‖A‖/‖D‖ = 10⁴: the Riccati and clarabel
//! solutions are both feasible (dynamics and η equalities, residual relative to the
//! solution's size) and reach the same objective, so each is optimal where the other is —
//! at condition 10¹² the minimisers themselves may differ. The Riccati forward pass meets the
//! equalities to 10⁻⁸; clarabel's interior point stops at 1.7·10⁻⁸ with G = 10¹², so it is
//! held to 10⁻⁷.

use knead_c3::Linalg;
use knead_c3::qp::{Bounds, Cost, solve_qp};
use knead_c3::riccati::{RiccatiWorkspace, solve_qp_riccati};
use knead_c3::{Lcs, Stage};
use knead_lcp::generate::Rng;
use nalgebra::{DMatrix, DVector};

struct Case {
    lcs: Lcs,
    cost: Cost,
    g: Vec<DVector<f64>>,
    target: Vec<DVector<f64>>,
    x0: DVector<f64>,
}

fn case(rng: &mut Rng, g_scale: f64, f_zero: bool, q_singular: bool, a_over_d: f64) -> Case {
    let (n, m, p, big_n) = (4, 3, 2, 4);
    let rm =
        |r: usize, c: usize, s: f64, rng: &mut Rng| DMatrix::from_fn(r, c, |_, _| rng.range(-s, s));
    let mut d = rm(n, m, 1.0, rng);
    let a = DMatrix::identity(n, n) + rm(n, n, 0.1, rng);
    d *= a.norm() / d.norm() / a_over_d;
    let stage = Stage {
        a,
        b: rm(n, p, 0.5, rng),
        d,
        d0: DVector::from_fn(n, |_, _| rng.range(-0.1, 0.1)),
        e: rm(m, n, 1.0, rng),
        f: if f_zero {
            DMatrix::zeros(m, m)
        } else {
            DMatrix::identity(m, m) + rm(m, m, 0.2, rng)
        },
        h: rm(m, p, 0.5, rng),
        c: DVector::from_fn(m, |_, _| rng.range(-1.0, 1.0)),
    };
    let lcs = Lcs::new(vec![stage; big_n], 0.01).unwrap();
    let mut qd = DVector::from_fn(n, |_, _| rng.range(0.5, 5.0));
    if q_singular {
        qd[0] = 0.0;
        qd[2] = 0.0;
    }
    let q = DMatrix::from_diagonal(&qd);
    let cost = Cost {
        q: q.clone(),
        r: DMatrix::identity(p, p),
        qn: q,
        x_des: DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0)),
    };
    let nz = n + 2 * m + p;
    let g = (0..big_n)
        .map(|_| {
            DVector::from_fn(nz, |i, _| {
                if i >= n && !(n + m..n + m + p).contains(&i) {
                    g_scale * rng.range(0.5, 2.0)
                } else {
                    0.0
                }
            })
        })
        .collect();
    let target = (0..big_n)
        .map(|_| DVector::from_fn(nz, |_, _| rng.range(-1.0, 1.0)))
        .collect();
    Case {
        lcs,
        cost,
        g,
        target,
        x0: DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0)),
    }
}

/// Objective and the equalities' residual of a solution, both from their definitions.
fn evaluate(c: &Case, z: &[DVector<f64>], xn: &DVector<f64>) -> (f64, f64) {
    let (n, m, p) = (c.lcs.nx(), c.lcs.nlambda(), c.lcs.nu());
    let mut j = 0.0;
    let mut feas: f64 = (z[0].rows(0, n) - &c.x0).amax();
    let mut scale: f64 = 1.0;
    for (k, zk) in z.iter().enumerate() {
        let st = c.lcs.stage(k);
        let x = zk.rows(0, n);
        let lam = zk.rows(n, m);
        let u = zk.rows(n + m, p);
        let eta = zk.rows(n + m + p, m);
        let dx = x - &c.cost.x_des;
        j += (dx.transpose() * &c.cost.q * &dx)[(0, 0)] + (u.transpose() * &c.cost.r * u)[(0, 0)];
        let e = zk - &c.target[k];
        j += (0..zk.len()).map(|i| c.g[k][i] * e[i] * e[i]).sum::<f64>();
        let next = if k + 1 < z.len() {
            z[k + 1].rows(0, n).clone_owned()
        } else {
            xn.clone()
        };
        let dyn_res = &next - (&st.a * x + &st.b * u + &st.d * lam + &st.d0);
        let eta_res = eta - (&st.e * x + &st.f * lam + &st.h * u + &st.c);
        feas = feas.max(dyn_res.amax()).max(eta_res.amax());
        scale = scale.max(zk.amax());
    }
    let dxn = xn - &c.cost.x_des;
    j += (dxn.transpose() * &c.cost.qn * &dxn)[(0, 0)];
    (j, feas / scale)
}

#[test]
fn both_qp_paths_are_feasible_and_equally_optimal_on_hard_cases() {
    let mut rng = Rng::new(77);
    for (name, g_scale, f_zero, q_singular, a_over_d) in [
        ("G 1e12", 1e12, false, false, 1.0),
        ("F = 0", 1.0, true, false, 1.0),
        ("Q singular", 1.0, false, true, 1.0),
        ("|A|/|D| = 1e4", 1.0, false, false, 1e4),
        ("all at once", 1e12, true, true, 1e4),
    ] {
        let c = case(&mut rng, g_scale, f_zero, q_singular, a_over_d);
        let clarabel =
            solve_qp(&c.lcs, &c.cost, &Bounds::default(), &c.x0, &c.g, &c.target).unwrap();
        let (jc, fc) = evaluate(&c, &clarabel.stages, &clarabel.x_terminal);
        let (reference, _) = solve_qp_riccati(&c.lcs, &c.cost, &c.x0, &c.g, &c.target).unwrap();
        // Every back end of the recursion's dense kernels (knead's own on each kernel this CPU
        // runs, faer), through the regularised factorisations too.
        for linalg in Linalg::available() {
            let (n, m, p, big_n) = (c.lcs.nx(), c.lcs.nlambda(), c.lcs.nu(), c.lcs.horizon());
            let mut ws = RiccatiWorkspace::new(n, m, p, big_n).with_linalg(linalg);
            let mut riccati = ws.solution();
            let report = ws
                .solve(&c.lcs, &c.cost, &c.x0, &c.g, &c.target, &mut riccati)
                .unwrap();
            let (jr, fr) = evaluate(&c, &riccati.stages, &riccati.x_terminal);
            let l = linalg.name();
            eprintln!(
                "{name}, {l}: objective riccati {jr:e} clarabel {jc:e}, feasibility {fr:e} / {fc:e}, regularised stages {}",
                report.regularised_stages
            );
            assert!(
                fr <= 1e-8 && fc <= 1e-7,
                "{name}, {l}: feasibility riccati {fr:e}, clarabel {fc:e}"
            );
            assert!(
                (jr - jc).abs() <= 1e-8 * (1.0 + jc.abs()),
                "{name}, {l}: objective {jr} vs {jc}"
            );
            let (jd, _) = evaluate(&c, &reference.stages, &reference.x_terminal);
            assert!(
                (jr - jd).abs() <= 1e-10 * (1.0 + jd.abs()),
                "{name}, {l}: objective {jr} vs the default path's {jd}"
            );
        }
    }
}
