//! The QP of one ADMM iteration, solved with clarabel (the reference path):
//!
//! min Σ_{k<N} (x_k − x_d)ᵀQ(x_k − x_d) + u_kᵀRu_k + (z_k − t_k)ᵀG(z_k − t_k) + (x_N − x_d)ᵀQ_N(x_N − x_d)
//! s.t. x₀ = x_init, x_{k+1} = A x_k + B u_k + D λ_k + d, η_k = E x_k + F λ_k + H u_k + c,
//! and box bounds on u and x when given. Stage variables z_k = [x_k; λ_k; u_k; η_k].

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::lcs::Lcs;

/// Box bounds (any may be absent).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bounds {
    /// Lower input bound.
    pub u_min: Option<DVector<f64>>,
    /// Upper input bound.
    pub u_max: Option<DVector<f64>>,
    /// Lower state bound.
    pub x_min: Option<DVector<f64>>,
    /// Upper state bound.
    pub x_max: Option<DVector<f64>>,
}

/// The cost of the control problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Cost {
    /// Stage state weight.
    pub q: DMatrix<f64>,
    /// Input weight.
    pub r: DMatrix<f64>,
    /// Terminal weight.
    pub qn: DMatrix<f64>,
    /// Target state.
    pub x_des: DVector<f64>,
}

/// A QP solution: the stage vectors z_k = [x_k; λ_k; u_k; η_k] and x_N.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// z_0 … z_{N−1}.
    pub stages: Vec<DVector<f64>>,
    /// x_N.
    pub x_terminal: DVector<f64>,
}

/// The QP failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the QP ended {status}")]
pub struct QpError {
    /// clarabel's status.
    pub status: String,
}

/// Solves the QP; `g` (diagonal over one stage's z) and `target` (one vector per stage) define
/// the consensus penalty. Returns the stage vectors z_0..z_{N−1} and x_N.
pub fn solve_qp(
    lcs: &Lcs,
    cost: &Cost,
    bounds: &Bounds,
    x_init: &DVector<f64>,
    g: &[DVector<f64>],
    target: &[DVector<f64>],
) -> Result<QpSolution, QpError> {
    let (n, m, p) = (lcs.nx(), lcs.nlambda(), lcs.nu());
    let big_n = lcs.horizon();
    let nz = n + 2 * m + p;
    let total = big_n * nz + n;
    let xi = |k: usize| k * nz;
    let li = |k: usize| k * nz + n;
    let ui = |k: usize| k * nz + n + m;
    let ei = |k: usize| k * nz + n + m + p;
    let xn = big_n * nz;
    // Objective ½ zᵀ P z + qᵀ z (upper triangle of P).
    let mut pt: Vec<(usize, usize, f64)> = Vec::new();
    let mut lin = vec![0.0; total];
    for k in 0..big_n {
        add_quad(&mut pt, &mut lin, xi(k), &cost.q, Some(&cost.x_des));
        add_quad(&mut pt, &mut lin, ui(k), &cost.r, None);
        let gk = &g[k];
        let tk = &target[k];
        for i in 0..nz {
            if gk[i] != 0.0 {
                pt.push((xi(k) + i, xi(k) + i, 2.0 * gk[i]));
                lin[xi(k) + i] -= 2.0 * gk[i] * tk[i];
            }
        }
    }
    add_quad(&mut pt, &mut lin, xn, &cost.qn, Some(&cost.x_des));
    let pt = merge(pt);
    let pmat = CscMatrix::new_from_triplets(
        total,
        total,
        pt.iter().map(|t| t.0).collect(),
        pt.iter().map(|t| t.1).collect(),
        pt.iter().map(|t| t.2).collect(),
    );
    // Equalities.
    let (mut ar, mut ac, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    for i in 0..n {
        ar.push(row);
        ac.push(xi(0) + i);
        av.push(1.0);
        b.push(x_init[i]);
        row += 1;
    }
    for k in 0..big_n {
        let st = lcs.stage(k);
        let next = if k + 1 < big_n { xi(k + 1) } else { xn };
        for i in 0..n {
            ar.push(row);
            ac.push(next + i);
            av.push(1.0);
            for j in 0..n {
                if st.a[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(xi(k) + j);
                    av.push(-st.a[(i, j)]);
                }
            }
            for j in 0..p {
                if st.b[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(ui(k) + j);
                    av.push(-st.b[(i, j)]);
                }
            }
            for j in 0..m {
                if st.d[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(li(k) + j);
                    av.push(-st.d[(i, j)]);
                }
            }
            b.push(st.d0[i]);
            row += 1;
        }
        for i in 0..m {
            ar.push(row);
            ac.push(ei(k) + i);
            av.push(1.0);
            for j in 0..n {
                if st.e[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(xi(k) + j);
                    av.push(-st.e[(i, j)]);
                }
            }
            for j in 0..m {
                if st.f[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(li(k) + j);
                    av.push(-st.f[(i, j)]);
                }
            }
            for j in 0..p {
                if st.h[(i, j)] != 0.0 {
                    ar.push(row);
                    ac.push(ui(k) + j);
                    av.push(-st.h[(i, j)]);
                }
            }
            b.push(st.c[i]);
            row += 1;
        }
    }
    let equalities = row;
    // Bounds as inequalities a z ≤ b.
    let mut bound = |var: usize, sign: f64, value: f64, row: &mut usize| {
        ar.push(*row);
        ac.push(var);
        av.push(sign);
        b.push(sign * value);
        *row += 1;
    };
    for k in 0..big_n {
        for j in 0..p {
            if let Some(hi) = &bounds.u_max {
                bound(ui(k) + j, 1.0, hi[j], &mut row);
            }
            if let Some(lo) = &bounds.u_min {
                bound(ui(k) + j, -1.0, lo[j], &mut row);
            }
        }
        for j in 0..n {
            if k > 0 {
                if let Some(hi) = &bounds.x_max {
                    bound(xi(k) + j, 1.0, hi[j], &mut row);
                }
                if let Some(lo) = &bounds.x_min {
                    bound(xi(k) + j, -1.0, lo[j], &mut row);
                }
            }
        }
    }
    let inequalities = row - equalities;
    let trip = merge(
        ar.into_iter()
            .zip(ac)
            .zip(av)
            .map(|((r, c), v)| (r, c, v))
            .collect(),
    );
    let amat = CscMatrix::new_from_triplets(
        row,
        total,
        trip.iter().map(|t| t.0).collect(),
        trip.iter().map(|t| t.1).collect(),
        trip.iter().map(|t| t.2).collect(),
    );
    let mut cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(equalities)];
    if inequalities > 0 {
        cones.push(NonnegativeConeT(inequalities));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .expect("valid settings");
    let mut solver =
        DefaultSolver::new(&pmat, &lin, &amat, &b, &cones, settings).map_err(|e| QpError {
            status: format!("{e:?}"),
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => {
            return Err(QpError {
                status: format!("{other:?}"),
            });
        }
    }
    let z = &solver.solution.x;
    let stages = (0..big_n)
        .map(|k| DVector::from_column_slice(&z[xi(k)..xi(k) + nz]))
        .collect();
    Ok(QpSolution {
        stages,
        x_terminal: DVector::from_column_slice(&z[xn..xn + n]),
    })
}

/// Adds (y − center)ᵀ W (y − center) for y at `off` to ½zᵀPz + qᵀz (upper triangle of P).
fn add_quad(
    pt: &mut Vec<(usize, usize, f64)>,
    lin: &mut [f64],
    off: usize,
    w: &DMatrix<f64>,
    center: Option<&DVector<f64>>,
) {
    for r in 0..w.nrows() {
        for c in r..w.ncols() {
            let v = if r == c {
                2.0 * w[(r, c)]
            } else {
                w[(r, c)] + w[(c, r)]
            };
            if v != 0.0 {
                pt.push((off + r, off + c, v));
            }
        }
        if let Some(x0) = center {
            let s: f64 = (0..w.ncols())
                .map(|c| (w[(r, c)] + w[(c, r)]) * x0[c])
                .sum();
            lin[off + r] -= s;
        }
    }
}

/// Sorts triplets column-major and sums duplicates.
fn merge(mut t: Vec<(usize, usize, f64)>) -> Vec<(usize, usize, f64)> {
    t.sort_by_key(|&(r, c, _)| (c, r));
    let mut out: Vec<(usize, usize, f64)> = Vec::with_capacity(t.len());
    for (r, c, v) in t {
        match out.last_mut() {
            Some(last) if last.0 == r && last.1 == c => last.2 += v,
            _ => out.push((r, c, v)),
        }
    }
    out
}
