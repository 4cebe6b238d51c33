//! The projection of original C3, exact, without Gurobi: per stage, the U-weighted nearest
//! point δ = [x; λ; u] to v that satisfies the stage's complementarity
//! 0 ≤ λ ⊥ E x + F λ + H u + c ≥ 0 — a mixed-integer QP over the 2^m modes, solved by branch
//! and bound with convex QP relaxations (clarabel). Exact for m ≤ [`MAX_MIQP_PAIRS`].

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use nalgebra::DVector;

use crate::lcs::Stage;

/// Largest m the exact projection takes.
pub const MAX_MIQP_PAIRS: usize = 16;

/// The projection failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MiqpError {
    /// Too many complementarity pairs for exact branch and bound.
    #[error("the MIQP projection is exact only for m ≤ {MAX_MIQP_PAIRS}, this LCS has m = {0}")]
    TooLarge(usize),
    /// No mode is feasible.
    #[error("no complementarity mode is feasible for this stage")]
    Infeasible,
}

/// How one pair is fixed in a branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fix {
    Free,
    LambdaZero,
    SlackZero,
}

/// Solves the relaxation with `fixes`; returns (cost, δ) or None if infeasible.
fn relaxation(
    stage: &Stage,
    v: &DVector<f64>,
    u: &DVector<f64>,
    fixes: &[Fix],
) -> Option<(f64, DVector<f64>)> {
    let (n, m, k) = (stage.nx(), stage.nlambda(), stage.nu());
    let nd = n + m + k;
    // ½ δᵀ P δ + qᵀ δ with P = 2U, q = −2Uv; the constant vᵀUv is added back.
    let p = CscMatrix::new_from_triplets(
        nd,
        nd,
        (0..nd).collect(),
        (0..nd).collect(),
        (0..nd).map(|i| 2.0 * u[i]).collect(),
    );
    let q: Vec<f64> = (0..nd).map(|i| -2.0 * u[i] * v[i]).collect();
    let constant: f64 = (0..nd).map(|i| u[i] * v[i] * v[i]).sum();
    // Rows: the fixed pairs' equalities first, then λ ≥ 0 and s ≥ 0 as −λ ≤ 0, −(Ex+Fλ+Hu) ≤ c.
    let (mut rows, mut cols, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    let slack_row = |row: usize,
                     j: usize,
                     sign: f64,
                     rows: &mut Vec<usize>,
                     cols: &mut Vec<usize>,
                     vals: &mut Vec<f64>| {
        for c in 0..n {
            if stage.e[(j, c)] != 0.0 {
                rows.push(row);
                cols.push(c);
                vals.push(sign * stage.e[(j, c)]);
            }
        }
        for c in 0..m {
            if stage.f[(j, c)] != 0.0 {
                rows.push(row);
                cols.push(n + c);
                vals.push(sign * stage.f[(j, c)]);
            }
        }
        for c in 0..k {
            if stage.h[(j, c)] != 0.0 {
                rows.push(row);
                cols.push(n + m + c);
                vals.push(sign * stage.h[(j, c)]);
            }
        }
    };
    for (j, fix) in fixes.iter().enumerate() {
        match fix {
            Fix::Free => {}
            Fix::LambdaZero => {
                rows.push(row);
                cols.push(n + j);
                vals.push(1.0);
                b.push(0.0);
                row += 1;
            }
            Fix::SlackZero => {
                slack_row(row, j, 1.0, &mut rows, &mut cols, &mut vals);
                b.push(-stage.c[j]);
                row += 1;
            }
        }
    }
    let equalities = row;
    for j in 0..m {
        rows.push(row);
        cols.push(n + j);
        vals.push(-1.0);
        b.push(0.0);
        row += 1;
        slack_row(row, j, -1.0, &mut rows, &mut cols, &mut vals);
        b.push(stage.c[j]);
        row += 1;
    }
    let mut trip: Vec<(usize, usize, f64)> = rows
        .into_iter()
        .zip(cols)
        .zip(vals)
        .map(|((r, c), v)| (r, c, v))
        .collect();
    trip.sort_by_key(|&(r, c, _)| (c, r));
    let a = CscMatrix::new_from_triplets(
        row,
        nd,
        trip.iter().map(|t| t.0).collect(),
        trip.iter().map(|t| t.1).collect(),
        trip.iter().map(|t| t.2).collect(),
    );
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if equalities > 0 {
        cones.push(ZeroConeT(equalities));
    }
    cones.push(NonnegativeConeT(row - equalities));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = DVector::from_column_slice(&solver.solution.x);
            Some((solver.solution.obj_val + constant, x))
        }
        // Infeasible (or, at extreme scales, not solved): this branch yields no candidate.
        _ => None,
    }
}

/// The most violated pair of δ (index, λ_j·s_j), or None if δ is complementary.
fn violated(stage: &Stage, d: &DVector<f64>) -> Option<usize> {
    let (n, m, k) = (stage.nx(), stage.nlambda(), stage.nu());
    let s =
        &stage.e * d.rows(0, n) + &stage.f * d.rows(n, m) + &stage.h * d.rows(n + m, k) + &stage.c;
    let scale = 1.0 + d.amax() + s.amax();
    (0..m)
        .map(|j| (j, d[n + j].max(0.0) * s[j].max(0.0)))
        .filter(|(_, p)| *p > 1e-9 * scale * scale)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
}

/// Exact projection of `v` (over [x; λ; u]) with weights `u` (same layout).
pub fn project_miqp(
    stage: &Stage,
    v: &DVector<f64>,
    u: &DVector<f64>,
) -> Result<DVector<f64>, MiqpError> {
    let m = stage.nlambda();
    if m > MAX_MIQP_PAIRS {
        return Err(MiqpError::TooLarge(m));
    }
    let mut best: Option<(f64, DVector<f64>)> = None;
    let mut stack = vec![vec![Fix::Free; m]];
    while let Some(fixes) = stack.pop() {
        let Some((cost, d)) = relaxation(stage, v, u, &fixes) else {
            continue;
        };
        if best
            .as_ref()
            .is_some_and(|(b, _)| cost >= *b - 1e-12 * (1.0 + b.abs()))
        {
            continue;
        }
        match violated(stage, &d) {
            None => best = Some((cost, d)),
            Some(j) => {
                for fix in [Fix::SlackZero, Fix::LambdaZero] {
                    let mut child = fixes.clone();
                    child[j] = fix;
                    stack.push(child);
                }
            }
        }
    }
    best.map(|(_, d)| d).ok_or(MiqpError::Infeasible)
}
