//! The ADMM QP by a Riccati recursion: η = E x + F λ + H u + c is eliminated, so the QP is an
//! LQ problem in the state x_k with stage input v_k = [λ_k; u_k] and dynamics
//! x_{k+1} = A x_k + [D B] v_k + d. The consensus penalty on η becomes quadratic and cross
//! terms in (x, λ, u); the backward pass solves one (m + k)-square system per stage with a
//! Cholesky factorisation, regularised (and reported) when G leaves it singular.
//!
//! Box bounds are not taken here: with bounds the controller uses the clarabel path.

use nalgebra::{DMatrix, DVector};

use crate::lcs::Lcs;
use crate::qp::{Cost, QpError, QpSolution};

/// What the recursion had to do beyond the plain factorisation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RiccatiReport {
    /// Stages whose (m + k)-square block needed a diagonal shift to factor.
    pub regularised_stages: usize,
}

/// The quadratic terms of one stage's cost, ½ [x; v]ᵀ W [x; v] with v = [λ; u], and
/// B̄ = [D B].
struct StageQuad {
    qxx: DMatrix<f64>,
    qvv: DMatrix<f64>,
    qvx: DMatrix<f64>,
    bbar: DMatrix<f64>,
}

/// Rows of `a` scaled by `w` (diag(w)·a without forming diag(w)).
fn scale_rows(a: &DMatrix<f64>, w: &nalgebra::DVectorView<'_, f64>) -> DMatrix<f64> {
    let mut out = a.clone();
    for (j, mut row) in out.row_iter_mut().enumerate() {
        row *= w[j];
    }
    out
}

impl StageQuad {
    fn new(
        st: &crate::lcs::Stage,
        gk: &DVector<f64>,
        cost: &Cost,
        n: usize,
        m: usize,
        p: usize,
    ) -> Self {
        let nv = m + p;
        let ge = gk.rows(n + m + p, m);
        let ge_e = scale_rows(&st.e, &ge);
        let ge_f = scale_rows(&st.f, &ge);
        let ge_h = scale_rows(&st.h, &ge);
        let mut qxx = (&cost.q + st.e.transpose() * &ge_e) * 2.0;
        for i in 0..n {
            qxx[(i, i)] += 2.0 * gk[i];
        }
        let mut qvv = DMatrix::<f64>::zeros(nv, nv);
        let mut ll = st.f.transpose() * &ge_f;
        for j in 0..m {
            ll[(j, j)] += gk[n + j];
        }
        qvv.view_mut((0, 0), (m, m)).copy_from(&(ll * 2.0));
        let mut uu = &cost.r + st.h.transpose() * &ge_h;
        for j in 0..p {
            uu[(j, j)] += gk[n + m + j];
        }
        qvv.view_mut((m, m), (p, p)).copy_from(&(uu * 2.0));
        let lu = st.f.transpose() * &ge_h * 2.0;
        qvv.view_mut((0, m), (m, p)).copy_from(&lu);
        qvv.view_mut((m, 0), (p, m)).copy_from(&lu.transpose());
        let mut qvx = DMatrix::<f64>::zeros(nv, n);
        qvx.view_mut((0, 0), (m, n))
            .copy_from(&(st.f.transpose() * &ge_e * 2.0));
        qvx.view_mut((m, 0), (p, n))
            .copy_from(&(st.h.transpose() * &ge_e * 2.0));
        let mut bbar = DMatrix::<f64>::zeros(n, nv);
        bbar.view_mut((0, 0), (n, m)).copy_from(&st.d);
        bbar.view_mut((0, m), (n, p)).copy_from(&st.b);
        StageQuad {
            qxx,
            qvv,
            qvx,
            bbar,
        }
    }
}

/// Overwrites Z (r × nv, column-major) with Z (L Lᵀ)⁻¹, L the lower Cholesky factor (only
/// its lower triangle is read): forward then backward substitution over the columns of Z.
fn cholesky_solve_right(l: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    // Blocked: the update of a block of columns by all finished columns is one GEMM; only the
    // small triangle inside a block is substituted column by column.
    const BLOCK: usize = 16;
    let nv = l.nrows();
    let r = z.nrows();
    // W Lᵀ = Z: W[:, i] = (Z[:, i] − Σ_{j<i} L[i, j] W[:, j]) / L[i, i].
    let mut i0 = 0;
    while i0 < nv {
        let i1 = (i0 + BLOCK).min(nv);
        if i0 > 0 {
            let lt = l.view((i0, 0), (i1 - i0, i0)).transpose();
            let (done, mut blk) = z.columns_range_pair_mut(0..i0, i0..i1);
            blk.gemm(-1.0, &done, &lt, 1.0);
        }
        let data = z.as_mut_slice();
        for i in i0..i1 {
            let (head, rest) = data.split_at_mut(i * r);
            let col = &mut rest[..r];
            for j in i0..i {
                let lij = l[(i, j)];
                for (c, w) in col.iter_mut().zip(&head[j * r..(j + 1) * r]) {
                    *c -= lij * w;
                }
            }
            let d = 1.0 / l[(i, i)];
            col.iter_mut().for_each(|c| *c *= d);
        }
        i0 = i1;
    }
    // X L = W: X[:, i] = (W[:, i] − Σ_{j>i} L[j, i] X[:, j]) / L[i, i].
    let mut i1 = nv;
    while i1 > 0 {
        let i0 = i1.saturating_sub(BLOCK);
        if i1 < nv {
            let lb = l.view((i1, i0), (nv - i1, i1 - i0)).clone_owned();
            let (mut blk, later) = z.columns_range_pair_mut(i0..i1, i1..nv);
            blk.gemm(-1.0, &later, &lb, 1.0);
        }
        let data = z.as_mut_slice();
        for i in (i0..i1).rev() {
            let (head, later) = data.split_at_mut((i + 1) * r);
            let col = &mut head[i * r..];
            for j in i + 1..i1 {
                let lji = l[(j, i)];
                let k = j - i - 1;
                for (c, x) in col.iter_mut().zip(&later[k * r..(k + 1) * r]) {
                    *c -= lji * x;
                }
            }
            let d = 1.0 / l[(i, i)];
            col.iter_mut().for_each(|c| *c *= d);
        }
        i1 = i0;
    }
}

/// Solves the QP of [`crate::qp::solve_qp`] (without bounds) by the Riccati recursion.
pub fn solve_qp_riccati(
    lcs: &Lcs,
    cost: &Cost,
    x_init: &DVector<f64>,
    g: &[DVector<f64>],
    target: &[DVector<f64>],
) -> Result<(QpSolution, RiccatiReport), QpError> {
    let (n, m, p) = (lcs.nx(), lcs.nlambda(), lcs.nu());
    let big_n = lcs.horizon();
    let nv = m + p;
    let mut report = RiccatiReport::default();
    // Backward pass. The quadratic terms of a stage depend on its matrices and G only: for a
    // time-invariant LCS with the same G at every stage (the planner's case) they are formed
    // once per QP.
    let mut pm = &cost.qn * 2.0;
    let mut pv = -(&cost.qn * &cost.x_des) * 2.0;
    let mut gains: Vec<(DMatrix<f64>, DVector<f64>)> = Vec::with_capacity(big_n);
    let invariant = lcs.is_time_invariant() && g.iter().all(|gk| gk == &g[0]);
    let mut quad: Option<StageQuad> = None;
    for k in (0..big_n).rev() {
        let st = lcs.stage(k);
        let gk = &g[k];
        let tk = &target[k];
        if quad.is_none() || !invariant {
            quad = Some(StageQuad::new(st, gk, cost, n, m, p));
        }
        let StageQuad {
            qxx,
            qvv,
            qvx,
            bbar,
        } = quad.as_ref().expect("set above");
        let (tx, tl, tu, te) = (
            tk.rows(0, n),
            tk.rows(n, m),
            tk.rows(n + m, p),
            tk.rows(n + m + p, m),
        );
        // Linear terms: ge ∘ (c − t_η) through Eᵀ, Fᵀ, Hᵀ.
        let ge = gk.rows(n + m + p, m);
        let gce = (&st.c - te).component_mul(&ge);
        let qx = -(&cost.q * &cost.x_des) * 2.0 - gk.rows(0, n).component_mul(&tx) * 2.0
            + st.e.tr_mul(&gce) * 2.0;
        let mut qv = DVector::<f64>::zeros(nv);
        qv.rows_mut(0, m)
            .copy_from(&(-gk.rows(n, m).component_mul(&tl) * 2.0 + st.f.tr_mul(&gce) * 2.0));
        qv.rows_mut(m, p)
            .copy_from(&(-gk.rows(n + m, p).component_mul(&tu) * 2.0 + st.h.tr_mul(&gce) * 2.0));
        // Add the cost-to-go through the dynamics x' = A x + B̄ v + d.
        let pa = &pm * &st.a;
        let pb = &pm * bbar;
        let lin = &pm * &st.d0 + &pv;
        let txx = qxx + st.a.transpose() * &pa;
        let tvv = qvv + bbar.transpose() * &pb;
        let tvx = qvx + bbar.transpose() * &pa;
        let tx_lin = qx + st.a.tr_mul(&lin);
        let tv_lin = qv + bbar.tr_mul(&lin);
        let tvv = (&tvv + tvv.transpose()) * 0.5;
        let chol = match tvv.clone().cholesky() {
            Some(c) => c,
            None => {
                report.regularised_stages += 1;
                let shift = 1e-12 * tvv.diagonal().amax().max(1e-300);
                let mut shifted = tvv.clone();
                let mut found = None;
                for scale in [1.0, 1e2, 1e4, 1e6] {
                    for i in 0..nv {
                        shifted[(i, i)] = tvv[(i, i)] + shift * scale;
                    }
                    if let Some(c) = shifted.clone().cholesky() {
                        found = Some(c);
                        break;
                    }
                }
                found.ok_or_else(|| QpError {
                    status: format!("stage {k}: the input block is not positive definite"),
                })?
            }
        };
        // [gain offset] = −T_vv⁻¹ [T_vx t_v], solved on the transpose so that every
        // substitution step is a contiguous column update.
        let mut zt = DMatrix::<f64>::zeros(n + 1, nv);
        zt.view_mut((0, 0), (n, nv)).copy_from(&tvx.transpose());
        zt.row_mut(n).copy_from(&tv_lin.transpose());
        cholesky_solve_right(chol.l_dirty(), &mut zt);
        let gain = -zt.view((0, 0), (n, nv)).transpose();
        let offset = -zt.row(n).transpose();
        pm = &txx + tvx.transpose() * &gain;
        pm = (&pm + pm.transpose()) * 0.5;
        pv = &tx_lin + tvx.transpose() * &offset;
        gains.push((gain, offset));
    }
    gains.reverse();
    // Forward pass.
    let mut x = x_init.clone();
    let mut stages = Vec::with_capacity(big_n);
    for (k, (gain, offset)) in gains.iter().enumerate() {
        let st = lcs.stage(k);
        let v = gain * &x + offset;
        let lam = v.rows(0, m).clone_owned();
        let u = v.rows(m, p).clone_owned();
        let eta = &st.e * &x + &st.f * &lam + &st.h * &u + &st.c;
        let mut z = DVector::<f64>::zeros(n + 2 * m + p);
        z.rows_mut(0, n).copy_from(&x);
        z.rows_mut(n, m).copy_from(&lam);
        z.rows_mut(n + m, p).copy_from(&u);
        z.rows_mut(n + m + p, m).copy_from(&eta);
        x = &st.a * &x + &st.b * &u + &st.d * &lam + &st.d0;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(QpError {
                status: format!("stage {k}: non-finite state in the forward pass"),
            });
        }
        stages.push(z);
    }
    Ok((
        QpSolution {
            stages,
            x_terminal: x,
        },
        report,
    ))
}
