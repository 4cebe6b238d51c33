//! The low-rank recursion (`StageSolve::Auto` where it pays, `LowRank` wherever it applies:
//! B̄'s rank r in place of the input size) solves
//! the same QP as the dense one (`StageSolve::Dense`, every stage's (m + k)-square block
//! factored): on the dough-size QP (r 27 of nv 75), on random networks whose λ act through the
//! velocities (the position rows Δt times the velocity rows), against clarabel too, on every
//! back end, with B̄'s rows dependent (S singular, as in the flatten scene's quasi-static
//! network) or not; and it stands aside — the dense recursion answering — where it does not apply.

mod common;

use common::{Qp, dough_size_qp, lcg};
use knead_c3::qp::{Bounds, solve_qp};
use knead_c3::riccati::{LowRankReport, RiccatiReport, RiccatiWorkspace, StageSolve};
use knead_c3::{Cost, Lcs, Linalg, QpSolution, Stage};
use nalgebra::{DMatrix, DVector};

fn solve(qp: &Qp, linalg: Linalg, stage_solve: StageSolve) -> (QpSolution, RiccatiReport) {
    let (lcs, cost, g, target, x0) = qp;
    let mut ws = RiccatiWorkspace::new(lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon())
        .with_linalg(linalg)
        .with_stage_solve(stage_solve);
    let mut out = ws.solution();
    let report = ws.solve(lcs, cost, x0, g, target, &mut out).unwrap();
    (out, report)
}

/// max |a − b| over the stages and the terminal state, over 1 + the solution's size.
fn relative_difference(a: &QpSolution, b: &QpSolution) -> f64 {
    let mut diff = (&a.x_terminal - &b.x_terminal).amax();
    let mut size = a.x_terminal.amax();
    for (za, zb) in a.stages.iter().zip(&b.stages) {
        diff = diff.max((za - zb).amax());
        size = size.max(za.amax());
    }
    diff / (1.0 + size)
}

/// A network of `q_dim` velocities with `m` contacts and `nu` inputs on the last three
/// velocities, its positions integrated by Δt: B̄'s position rows are Δt times its velocity
/// rows, so r = q_dim. Then `extra` slip-like states driven by random combinations of the
/// velocity rows: B̄ has r = q_dim + extra distinct rows but still rank q_dim, so S is
/// singular. Random masses, Jacobian, G and targets.
fn network_qp(q_dim: usize, m: usize, extra: usize, big_n: usize, seed: &mut u64) -> Qp {
    let (nu, dt) = (3, 0.01);
    let nx = 2 * q_dim + extra;
    let mut a = DMatrix::<f64>::identity(nx, nx);
    for i in 0..q_dim {
        a[(i, q_dim + i)] = dt;
    }
    let minv = DVector::from_fn(q_dim, |_, _| 1.0 / (0.01 + 0.02 * lcg(seed).abs()));
    let mut b = DMatrix::<f64>::zeros(nx, nu);
    for j in 0..nu {
        let row = q_dim - nu + j;
        b[(q_dim + row, j)] = dt * minv[row];
        b[(row, j)] = dt * dt * minv[row];
    }
    let jac = DMatrix::from_fn(q_dim, m, |_, _| lcg(seed));
    let mut d = DMatrix::<f64>::zeros(nx, m);
    for i in 0..q_dim {
        for j in 0..m {
            d[(i, j)] = dt * dt * minv[i] * jac[(i, j)];
            d[(q_dim + i, j)] = dt * minv[i] * jac[(i, j)];
        }
    }
    for s in 0..extra {
        let mix = DVector::from_fn(q_dim, |_, _| lcg(seed));
        for i in 0..q_dim {
            for j in 0..m {
                d[(2 * q_dim + s, j)] += mix[i] * d[(q_dim + i, j)];
            }
            for j in 0..nu {
                b[(2 * q_dim + s, j)] += mix[i] * b[(q_dim + i, j)];
            }
        }
    }
    let mut e = DMatrix::<f64>::zeros(m, nx);
    e.view_mut((0, 0), (m, q_dim))
        .copy_from(&(jac.transpose() / dt));
    e.view_mut((0, q_dim), (m, q_dim))
        .copy_from(&jac.transpose());
    for s in 0..extra {
        for j in 0..m {
            e[(j, 2 * q_dim + s)] = 0.1 * lcg(seed);
        }
    }
    let f = jac.transpose() * DMatrix::from_diagonal(&minv) * &jac * dt
        + DMatrix::identity(m, m) * 1e-3;
    let h = DMatrix::from_fn(m, nu, |_, _| 0.01 * lcg(seed));
    let c = DVector::from_fn(m, |_, _| lcg(seed).abs());
    let stage = Stage {
        a,
        b,
        d,
        d0: DVector::from_fn(nx, |_, _| 1e-3 * lcg(seed)),
        e,
        f,
        h,
        c,
    };
    let lcs = Lcs::new(vec![stage; big_n], dt).unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_fn(nx, |_, _| 1.0 + 10.0 * lcg(seed).abs()));
    let cost = Cost {
        q: q.clone(),
        r: DMatrix::identity(nu, nu) * 0.1,
        qn: q * 3.0,
        x_des: DVector::from_fn(nx, |_, _| 0.01 * lcg(seed)),
    };
    let nz = nx + 2 * m + nu;
    let g1 = DVector::from_fn(nz, |i, _| {
        if i < nx {
            0.1 * lcg(seed).abs()
        } else if (nx + m..nx + m + nu).contains(&i) {
            0.0
        } else {
            0.5 + 50.0 * lcg(seed).abs()
        }
    });
    let target = (0..big_n)
        .map(|_| DVector::from_fn(nz, |_, _| 0.01 * lcg(seed)))
        .collect();
    let x0 = DVector::from_fn(nx, |_, _| 0.01 * lcg(seed));
    (lcs, cost, vec![g1; big_n], target, x0)
}

/// The time-invariant dough-size QP with consensus weight `w` on every λ and none on η.
fn dough_size_with_lambda_weight(w: f64) -> Qp {
    let (lcs, cost, mut g, target, x0) = dough_size_qp(false);
    let (nx, m, nu) = (lcs.nx(), lcs.nlambda(), lcs.nu());
    for gk in &mut g {
        for i in nx..nx + m {
            gk[i] = w;
        }
        for i in nx + m + nu..gk.len() {
            gk[i] = 0.0;
        }
    }
    (lcs, cost, g, target, x0)
}

#[test]
fn the_dough_size_qp_goes_through_rank_27_to_the_dense_answer_on_every_back_end() {
    // G as given, and grown a thousandfold as late ADMM iterations grow it.
    for growth in [1.0, 1e3] {
        let (lcs, cost, mut g, target, x0) = dough_size_qp(false);
        g.iter_mut().for_each(|gk| *gk *= growth);
        let qp = (lcs, cost, g, target, x0);
        let (dense, _) = solve(&qp, Linalg::Knead, StageSolve::Dense);
        for linalg in Linalg::available() {
            let (low, report) = solve(&qp, linalg, StageSolve::Auto);
            let expected = LowRankReport { rows: 27, rank: 27 };
            assert_eq!(report.low_rank, Some(expected), "{}", linalg.name());
            assert_eq!(report.regularised_stages, 0);
            let diff = relative_difference(&low, &dense);
            eprintln!(
                "dough size, G × {growth}, {}: {diff:.2e} from the dense recursion",
                linalg.name()
            );
            assert!(diff <= 1e-11, "G × {growth}, {}: {diff:.3e}", linalg.name());
        }
    }
}

#[test]
fn random_networks_agree_with_the_dense_recursion_and_with_clarabel() {
    let mut seed = 31;
    let mut worst: f64 = 0.0;
    for trial in 0..12 {
        let q_dim = 4 + trial % 9;
        let (m, big_n, extra) = (2 * q_dim + 7 * (trial % 5), 1 + trial % 6, trial % 4);
        let qp = network_qp(q_dim, m, extra, big_n, &mut seed);
        let (dense, _) = solve(&qp, Linalg::Knead, StageSolve::Dense);
        for linalg in Linalg::available() {
            let (low, report) = solve(&qp, linalg, StageSolve::LowRank);
            let expected = LowRankReport {
                rows: q_dim + extra,
                rank: q_dim,
            };
            assert_eq!(
                report.low_rank,
                Some(expected),
                "trial {trial}, {}",
                linalg.name()
            );
            let diff = relative_difference(&low, &dense);
            assert!(
                diff <= 1e-11,
                "trial {trial} (q {q_dim}, m {m}, extra {extra}, N {big_n}), {}: {diff:.3e}",
                linalg.name()
            );
            worst = worst.max(diff);
        }
        let (lcs, cost, g, target, x0) = &qp;
        let clarabel = solve_qp(lcs, cost, &Bounds::default(), x0, g, target).unwrap();
        let (low, _) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
        let diff = relative_difference(&low, &clarabel);
        assert!(diff <= 1e-6, "trial {trial}: {diff:.3e} from clarabel");
    }
    eprintln!("random networks: worst {worst:.2e} from the dense recursion");
}

#[test]
fn it_stands_aside_where_it_does_not_apply() {
    // Time-varying: every stage has its own B̄.
    let qp = dough_size_qp(true);
    let (out, report) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
    assert_eq!(report.low_rank, None);
    assert_eq!(out, solve(&qp, Linalg::Knead, StageSolve::Dense).0);
    // Too small to pay (one stage: the once-per-QP terms outweigh it) unless forced.
    let mut seed = 5;
    let qp = network_qp(4, 8, 0, 1, &mut seed);
    let (out, report) = solve(&qp, Linalg::Knead, StageSolve::Auto);
    assert_eq!(report.low_rank, None);
    assert_eq!(out, solve(&qp, Linalg::Knead, StageSolve::Dense).0);
    let forced = solve(&qp, Linalg::Knead, StageSolve::LowRank).1.low_rank;
    assert_eq!(forced, Some(LowRankReport { rows: 4, rank: 4 }));
    // One G per stage differing: the stage terms are not shared.
    let (lcs, cost, mut g, target, x0) = dough_size_qp(false);
    g[3] *= 2.0;
    let qp = (lcs, cost, g, target, x0);
    let (out, report) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
    assert_eq!(report.low_rank, None);
    assert_eq!(out, solve(&qp, Linalg::Knead, StageSolve::Dense).0);
    // Q_vv factorable but nearly singular (λ weight 10⁻¹², none on η: condition ≈ 10¹¹, where
    // the low-rank answer would be off by 4·10⁻⁴ of 1 + its size): not inverted alone.
    let qp = dough_size_with_lambda_weight(1e-12);
    let (out, report) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
    assert_eq!(report.low_rank, None);
    assert_eq!(out, solve(&qp, Linalg::Knead, StageSolve::Dense).0);
    // Q_vv singular (no consensus weight on λ or η): the dense recursion, regularised.
    let qp = dough_size_with_lambda_weight(0.0);
    let (out, report) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
    assert_eq!(report.low_rank, None);
    assert!(report.regularised_stages > 0);
    assert_eq!(out, solve(&qp, Linalg::Knead, StageSolve::Dense).0);
}

#[test]
fn a_thin_input_weight_within_the_bound_still_agrees() {
    // λ weight 10⁻⁶, none on η: Q_vv's condition ≈ 10⁵, inside the bound (10⁷) the low-rank
    // recursion accepts; the answer within 10⁻⁸ of the dense one.
    let qp = dough_size_with_lambda_weight(1e-6);
    let (low, report) = solve(&qp, Linalg::Knead, StageSolve::Auto);
    assert!(report.low_rank.is_some(), "{report:?}");
    let (dense, _) = solve(&qp, Linalg::Knead, StageSolve::Dense);
    let diff = relative_difference(&low, &dense);
    eprintln!("λ weight 10⁻⁶: {diff:.2e} from the dense recursion");
    assert!(diff <= 1e-8, "{diff:.3e}");
}

#[test]
fn dependent_rows_and_a_thin_weight_together_agree() {
    // As on the flatten scene: B̄'s rows dependent (S singular) and Q_vv's condition well
    // above 1, its λ weights thinned a hundredfold.
    let mut seed = 77;
    let (lcs, cost, mut g, target, x0) = network_qp(9, 30, 3, 5, &mut seed);
    let (nx, m) = (lcs.nx(), lcs.nlambda());
    for gk in &mut g {
        for i in nx..nx + m {
            gk[i] *= 1e-2;
        }
    }
    let qp = (lcs, cost, g, target, x0);
    let (low, report) = solve(&qp, Linalg::Knead, StageSolve::LowRank);
    assert_eq!(report.low_rank, Some(LowRankReport { rows: 12, rank: 9 }));
    let (dense, _) = solve(&qp, Linalg::Knead, StageSolve::Dense);
    let diff = relative_difference(&low, &dense);
    eprintln!("dependent rows, thin weight: {diff:.2e} from the dense recursion");
    assert!(diff <= 1e-10, "{diff:.3e}");
    let (lcs, cost, g, target, x0) = &qp;
    let clarabel = solve_qp(lcs, cost, &Bounds::default(), x0, g, target).unwrap();
    assert!(relative_difference(&low, &clarabel) <= 1e-6);
}
