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
    // Backward pass.
    let mut pm = &cost.qn * 2.0;
    let mut pv = -(&cost.qn * &cost.x_des) * 2.0;
    let mut gains: Vec<(DMatrix<f64>, DVector<f64>)> = Vec::with_capacity(big_n);
    for k in (0..big_n).rev() {
        let st = lcs.stage(k);
        let gk = &g[k];
        let tk = &target[k];
        let gx = DMatrix::from_diagonal(&gk.rows(0, n).clone_owned());
        let gl = DMatrix::from_diagonal(&gk.rows(n, m).clone_owned());
        let gu = DMatrix::from_diagonal(&gk.rows(n + m, p).clone_owned());
        let ge = DMatrix::from_diagonal(&gk.rows(n + m + p, m).clone_owned());
        let (tx, tl, tu, te) = (
            tk.rows(0, n),
            tk.rows(n, m),
            tk.rows(n + m, p),
            tk.rows(n + m + p, m),
        );
        // Stage cost ½ [x; v]ᵀ W [x; v] + wᵀ [x; v], v = [λ; u].
        let ege = st.e.transpose() * &ge;
        let fge = st.f.transpose() * &ge;
        let hge = st.h.transpose() * &ge;
        let qxx = (&cost.q + &gx + &ege * &st.e) * 2.0;
        let mut qvv = DMatrix::<f64>::zeros(nv, nv);
        qvv.view_mut((0, 0), (m, m))
            .copy_from(&((&gl + &fge * &st.f) * 2.0));
        qvv.view_mut((m, m), (p, p))
            .copy_from(&((&cost.r + &gu + &hge * &st.h) * 2.0));
        let lu = &fge * &st.h * 2.0;
        qvv.view_mut((0, m), (m, p)).copy_from(&lu);
        qvv.view_mut((m, 0), (p, m)).copy_from(&lu.transpose());
        let mut qvx = DMatrix::<f64>::zeros(nv, n);
        qvx.view_mut((0, 0), (m, n))
            .copy_from(&((&fge * &st.e) * 2.0));
        qvx.view_mut((m, 0), (p, n))
            .copy_from(&((&hge * &st.e) * 2.0));
        let ce = &st.c - te;
        let qx = -(&cost.q * &cost.x_des) * 2.0 - (&gx * tx) * 2.0 + (&ege * &ce) * 2.0;
        let mut qv = DVector::<f64>::zeros(nv);
        qv.rows_mut(0, m)
            .copy_from(&(-(&gl * tl) * 2.0 + (&fge * &ce) * 2.0));
        qv.rows_mut(m, p)
            .copy_from(&(-(&gu * tu) * 2.0 + (&hge * &ce) * 2.0));
        // Add the cost-to-go through the dynamics x' = A x + B̄ v + d.
        let mut bbar = DMatrix::<f64>::zeros(n, nv);
        bbar.view_mut((0, 0), (n, m)).copy_from(&st.d);
        bbar.view_mut((0, m), (n, p)).copy_from(&st.b);
        let pa = &pm * &st.a;
        let pb = &pm * &bbar;
        let lin = &pm * &st.d0 + &pv;
        let txx = qxx + st.a.transpose() * &pa;
        let tvv = qvv + bbar.transpose() * &pb;
        let tvx = qvx + bbar.transpose() * &pa;
        let tx_lin = qx + st.a.transpose() * &lin;
        let tv_lin = qv + bbar.transpose() * &lin;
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
        let gain = -chol.solve(&tvx);
        let offset = -chol.solve(&tv_lin);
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
