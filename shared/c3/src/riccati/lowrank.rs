//! The backward pass through B̄'s rank ([`super::StageSolve::Auto`]).
//!
//! In the dough's network λ and u act on the state only through the velocities (the position
//! rows of B̄ = [D B] are Δt times the velocity rows), so B̄ = U B̃ with B̃ of r rows, r well
//! below the input size nv = m + k (27 against 75 at dough size). The dense recursion still
//! factors an nv-square T_vv = Q_vv + B̄ᵀ P B̄ per stage. Here, for a time-invariant LCS with
//! one G, the cross term is completed once per QP — v = ṽ − K₀ x − k₀ with
//! K₀ = Q_vv⁻¹ Q_vx, k₀ = Q_vv⁻¹ q_v — which leaves x' = Ã x + B̄ ṽ + d̃,
//! Ã = A − B̄ K₀, d̃ = d − B̄ k₀ and the state cost Q̃ = Q_xx − Q_vxᵀ K₀, q̃ = q_x − K₀ᵀ q_v.
//! With S = B̃ Q_vv⁻¹ B̃ᵀ = L Lᵀ (r-square, once per QP; L from a pivoted Cholesky, of S's rank
//! when B̃'s rows are dependent — the identities below hold for any such L, none inverts it)
//! the stage's input block enters only as
//!
//!   B̃ T_vv⁻¹ B̃ᵀ = L K⁻¹ Lᵀ,  K = I + Lᵀ P_rr L  (P_rr = Uᵀ P U; K ⪰ I, well conditioned),
//!
//! so each stage factors the r-square K: with Y = Uᵀ P Ã, l = Uᵀ (p + P d̃), W = Lᵀ [Y l] and
//! X = Wᵀ K⁻¹, the cost-to-go is P ← Q̃ + Ãᵀ P Ã − X_x W_x, p ← q̃ + Ãᵀ (p + P d̃) − X_x W_l.
//! The input at x is ṽ = −Q_vv⁻¹ B̃ᵀ (I + P_rr S)⁻¹ (Y x + l), and (I + P_rr S)⁻¹ y =
//! y − P_rr L K⁻¹ Lᵀ y = y − (P_rr L) Xᵀ [x; 1]. Per stage that is the n³ products with Ã
//! and r-sized work, against the dense recursion's nv-sized factorisation, solve and update:
//! about half the multiply-adds at dough size.
//!
//! Exact algebra on the same QP: the answer equals the dense recursion's to rounding, which
//! Q_vv's condition amplifies (it alone is inverted here; bounded by `MAX_INPUT_CONDITION`;
//! `tests/riccati_low_rank.rs`). When Q_vv or a stage's K does not factor (a singular
//! consensus weight), Q_vv's estimated condition exceeds the bound, S is not semidefinite or
//! the forward pass meets a non-finite state, the caller runs the dense recursion instead.

use nalgebra::{DMatrix, DVector};

use super::{LowRankReport, QpRef, RiccatiWorkspace, symmetrise};
use crate::dense::{Linalg, cholesky, mm, solve_right};
use crate::lcs::Lcs;
use crate::qp::QpSolution;

/// The low-rank recursion's buffers. Those of size r are sized at the first solve of a rank
/// (the only allocation, repeated only if the LCS's row structure changes).
#[derive(Debug, Clone)]
pub(super) struct LowRank {
    /// The r the r-sized buffers hold.
    r: usize,
    /// Q_vv's Cholesky factor and its transpose (nv × nv).
    lv: DMatrix<f64>,
    lvt: DMatrix<f64>,
    /// K₀ᵀ = Q_vxᵀ Q_vv⁻¹ (n × nv), Q̃ (n × n), Ã and Ãᵀ (n × n).
    k0t: DMatrix<f64>,
    q_tilde: DMatrix<f64>,
    a_tilde: DMatrix<f64>,
    a_tilde_t: DMatrix<f64>,
    /// Per stage: q_x (the columns of n × N) and q_v, then k₀ = Q_vv⁻¹ q_v (the rows of
    /// N × nv); k₀ as vectors; d̃ and B̃ k₀ of the stage being formed.
    qx_stages: DMatrix<f64>,
    k0_rows: DMatrix<f64>,
    k0: Vec<DVector<f64>>,
    /// The condition estimate's inverse-power-step vector (nv).
    cond_w: DVector<f64>,
    d_tilde: DVector<f64>,
    bk0: DVector<f64>,
    // r-sized.
    /// B̃ Q_vv⁻¹ (r × nv); S (r × r, overwritten by its factorisation), its factor L, Lᵀ and
    /// the rows pivoted; Ĝ = B̃ K₀ (r × n).
    bq: DMatrix<f64>,
    s: DMatrix<f64>,
    s_scale: DVector<f64>,
    pivoted: Vec<bool>,
    /// S's rank (L's nonzero columns) at the last setup.
    rank: usize,
    ls: DMatrix<f64>,
    lst: DMatrix<f64>,
    g_hat: DMatrix<f64>,
    /// The stage's K, its factor's transpose, W = Lᵀ [Y l] (r × (n + 1)).
    kk: DMatrix<f64>,
    kkt: DMatrix<f64>,
    w: DMatrix<f64>,
    /// Per stage: [Y l] (r × (n + 1)), X ((n + 1) × r), P_rr L (r × r).
    yl: Vec<DMatrix<f64>>,
    xs: Vec<DMatrix<f64>>,
    pl: Vec<DMatrix<f64>>,
    /// Forward pass: y, Xᵀ [x; 1], (I + P_rr S)⁻¹ y.
    y: DVector<f64>,
    c: DVector<f64>,
    om: DVector<f64>,
}

impl LowRank {
    /// The rank-independent buffers for n_x `n`, input size `nv`, horizon `big_n`.
    pub(super) fn new(n: usize, nv: usize, big_n: usize) -> Self {
        let z = |r: usize, c: usize| DMatrix::zeros(r, c);
        LowRank {
            r: 0,
            lv: z(nv, nv),
            lvt: z(nv, nv),
            k0t: z(n, nv),
            q_tilde: z(n, n),
            a_tilde: z(n, n),
            a_tilde_t: z(n, n),
            qx_stages: z(n, big_n),
            k0_rows: z(big_n, nv),
            k0: vec![DVector::zeros(nv); big_n],
            cond_w: DVector::zeros(nv),
            d_tilde: DVector::zeros(n),
            bk0: DVector::zeros(0),
            bq: z(0, nv),
            s: z(0, 0),
            s_scale: DVector::zeros(0),
            pivoted: Vec::new(),
            rank: 0,
            ls: z(0, 0),
            lst: z(0, 0),
            g_hat: z(0, n),
            kk: z(0, 0),
            kkt: z(0, 0),
            w: z(0, n + 1),
            yl: vec![z(0, n + 1); big_n],
            xs: vec![z(n + 1, 0); big_n],
            pl: vec![z(0, 0); big_n],
            y: DVector::zeros(0),
            c: DVector::zeros(0),
            om: DVector::zeros(0),
        }
    }

    /// Sizes the r-sized buffers for rank `r` (allocates only when r changes).
    fn fit_rank(&mut self, r: usize) {
        if self.r == r {
            return;
        }
        let (n, nv) = (self.k0t.nrows(), self.k0t.ncols());
        let z = |a: usize, b: usize| DMatrix::zeros(a, b);
        self.r = r;
        self.bk0 = DVector::zeros(r);
        self.bq = z(r, nv);
        self.s = z(r, r);
        self.s_scale = DVector::zeros(r);
        self.pivoted = vec![false; r];
        self.ls = z(r, r);
        self.lst = z(r, r);
        self.g_hat = z(r, n);
        self.kk = z(r, r);
        self.kkt = z(r, r);
        self.w = z(r, n + 1);
        self.yl.iter_mut().for_each(|m| *m = z(r, n + 1));
        self.xs.iter_mut().for_each(|m| *m = z(n + 1, r));
        self.pl.iter_mut().for_each(|m| *m = z(r, r));
        self.y = DVector::zeros(r);
        self.c = DVector::zeros(r);
        self.om = DVector::zeros(r);
    }
}

/// Whether the low-rank recursion takes fewer multiply-adds than the dense one for n_x `n`,
/// input size `nv`, B̄'s rank `r` and horizon `big_n`: its setup (Q_vv's factor, B̃ Q_vv⁻¹, S,
/// K₀, Q̃, Ĝ) once per QP and its r-sized stages against the dense stages (T_vv through B̄'s
/// rows when 4r < 3n, its factor, the solve for the gains, the update of P). Both share the
/// 4n³ of the products with A (or Ã). Counts in flops, the leading terms only. The low-rank
/// recursion makes more and smaller kernel calls, so its count must come under `factor` of
/// the dense one's: [`LOW_RANK_FACTOR_KNEAD`] on knead's kernels, [`LOW_RANK_FACTOR_FAER`] on
/// faer, whose calls cost more (`knead bench c3`, time in QPs, low-rank over dense: at dough
/// size the count says 0.49 and knead's kernels take 0.61–0.69, faer 0.75–0.77; on the
/// flatten scene's quasi-static LCS the count says 0.68 and knead's AVX-512 / AVX2 kernels
/// take 0.95–0.98 / 0.88–0.91, faer 1.14–1.16).
pub(super) fn low_rank_pays(n: usize, nv: usize, r: usize, big_n: usize, factor: f64) -> bool {
    let (n, nv, r, big_n) = (n as f64, nv as f64, r as f64, big_n as f64);
    let through_rows = if 4.0 * r < 3.0 * n {
        2.0 * r * r * nv + 2.0 * nv * nv * r + 2.0 * nv * r * n
    } else {
        2.0 * n * n * nv + 2.0 * nv * nv * n + 2.0 * nv * n * n
    };
    let dense_stage =
        through_rows + nv.powi(3) / 3.0 + 2.0 * (n + 1.0) * nv * nv + 2.0 * n * n * nv;
    let low_stage = 4.0 * r.powi(3) + r.powi(3) / 3.0 + 4.0 * r * r * (n + 1.0) + 2.0 * n * n * r;
    let setup = nv.powi(3) / 3.0
        + 2.0 * r * nv * nv
        + 2.0 * r * r * nv
        + 2.0 * n * nv * nv
        + 2.0 * n * n * nv
        + 2.0 * r * nv * n;
    let shared = 4.0 * n.powi(3);
    setup + big_n * (low_stage + shared) < factor * big_n * (dense_stage + shared)
}

/// [`low_rank_pays`]'s factor on knead's kernels.
pub(super) const LOW_RANK_FACTOR_KNEAD: f64 = 0.7;

/// [`low_rank_pays`]'s factor on faer.
pub(super) const LOW_RANK_FACTOR_FAER: f64 = 0.6;

/// Inverse power steps of [`input_condition`].
const CONDITION_STEPS: usize = 3;

/// Q_vv's condition, estimated from below (`lr.lv` its Cholesky factor): λ_max ≥ its largest
/// diagonal entry, and ‖Q_vv⁻¹‖ ≥ ‖Q_vv⁻¹ w‖ from a few inverse power steps from a fixed start
/// w; the larger of that and the factor's diagonal ratio squared. Once per QP, ≈ 3 nv² flops
/// a step (a few µs at nv 105).
fn input_condition(qvv: &DMatrix<f64>, lr: &mut LowRank) -> f64 {
    let nv = qvv.nrows();
    let (mut lo, mut hi, mut diag) = (f64::INFINITY, 0.0f64, 0.0f64);
    for i in 0..nv {
        (lo, hi) = (lo.min(lr.lv[(i, i)]), hi.max(lr.lv[(i, i)]));
        diag = diag.max(qvv[(i, i)]);
    }
    let from_factor = (hi / lo).powi(2);
    let w = &mut lr.cond_w;
    w.iter_mut()
        .enumerate()
        .for_each(|(i, x)| *x = 1.0 + 0.5 * ((i * 7919) % 13) as f64 / 13.0);
    w.normalize_mut();
    let mut inverse = 0.0;
    for _ in 0..CONDITION_STEPS {
        solve_factored(&lr.lv, w);
        inverse = w.norm();
        w.unscale_mut(inverse);
    }
    let from_steps = diag * inverse;
    if from_steps.is_finite() && from_factor.is_finite() {
        from_steps.max(from_factor)
    } else {
        f64::INFINITY
    }
}

/// a · b with four independent sums (a single running sum is one long chain of dependent
/// additions).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ac.zip(bc) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// x ← (L Lᵀ)⁻¹ x for the lower triangle L of `l` (column-major, its columns contiguous).
fn solve_factored(l: &DMatrix<f64>, x: &mut DVector<f64>) {
    let n = l.nrows();
    let (data, x) = (l.as_slice(), x.as_mut_slice());
    // L y = x, by columns.
    for j in 0..n {
        let col = &data[j * n..(j + 1) * n];
        x[j] /= col[j];
        let xj = x[j];
        for (xi, lij) in x[j + 1..].iter_mut().zip(&col[j + 1..]) {
            *xi -= lij * xj;
        }
    }
    // Lᵀ z = y, by dot products down the columns.
    for j in (0..n).rev() {
        let col = &data[j * n..(j + 1) * n];
        x[j] = (x[j] - dot(&x[j + 1..], &col[j + 1..])) / col[j];
    }
}

/// Relative size below which a pivot of [`semidefinite_factor`] counts as zero (S scaled to a
/// unit diagonal): S's dependent directions come out at rounding, ~10⁻¹⁶.
const RANK_TOLERANCE: f64 = 1e-13;

/// The largest condition of Q_vv (estimated from below by [`input_condition`]) the low-rank
/// recursion inverts; beyond it the dense recursion runs. The low-rank answer's difference
/// from the dense one grows with it: on the dough-size QP with its λ weight thinned, 4·10⁻¹⁰
/// of 1 + the solution's size at an estimate of 10⁵, 4·10⁻⁸ at 10⁷, 4·10⁻⁴ at 10¹¹; the
/// planner's QPs estimate 10⁴–10⁵ at dough size and 2.3·10⁶ on the flatten scene's LCS, whose
/// plans differ by 1.9·10⁻¹¹.
const MAX_INPUT_CONDITION: f64 = 1e7;

/// A factor L (r × r, its columns from the rank on zero) with L Lᵀ = S for the symmetric
/// positive semidefinite `s` (overwritten), by Cholesky with diagonal pivoting on S scaled to
/// a unit diagonal, stopped where the largest remaining pivot is below [`RANK_TOLERANCE`]: S is
/// singular wherever B̃'s rows are dependent (in the flatten scene's quasi-static network 55
/// rows of rank 47). L's rows are in S's order, so L is lower triangular only up to a
/// permutation; nothing here inverts it, so small pivots are harmless. The rank, or `None`
/// when a pivot is negative beyond the tolerance (S not semidefinite).
fn semidefinite_factor(
    s: &mut DMatrix<f64>,
    l: &mut DMatrix<f64>,
    scale: &mut DVector<f64>,
    pivoted: &mut [bool],
) -> Option<usize> {
    let r = s.nrows();
    l.fill(0.0);
    pivoted.fill(false);
    // D S D with D = diag(S)^(−1/2): the tolerance is then relative to each row's own size.
    for i in 0..r {
        let d = s[(i, i)];
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        scale[i] = d.sqrt().recip();
    }
    for j in 0..r {
        for i in 0..r {
            s[(i, j)] *= scale[i] * scale[j];
        }
    }
    let tol = RANK_TOLERANCE;
    let mut rank = 0;
    while rank < r {
        let (mut p, mut d) = (usize::MAX, f64::NEG_INFINITY);
        for i in (0..r).filter(|&i| !pivoted[i]) {
            if s[(i, i)] > d {
                (p, d) = (i, s[(i, i)]);
            }
        }
        if !d.is_finite() || d < -tol {
            return None;
        }
        if d <= tol {
            break;
        }
        pivoted[p] = true;
        let root = d.sqrt();
        for i in 0..r {
            l[(i, rank)] = if pivoted[i] && i != p {
                0.0
            } else {
                s[(i, p)] / root
            };
        }
        // S ← S − l lᵀ, by columns.
        for j in 0..r {
            let lj = l[(j, rank)];
            if lj != 0.0 {
                for i in 0..r {
                    s[(i, j)] -= l[(i, rank)] * lj;
                }
            }
        }
        rank += 1;
    }
    // L = D⁻¹ L' for D S D = L' L'ᵀ.
    for j in 0..rank {
        for i in 0..r {
            l[(i, j)] /= scale[i];
        }
    }
    Some(rank)
}

impl RiccatiWorkspace {
    /// The QP by the low-rank recursion, for a time-invariant LCS with one G whose stage terms
    /// are assembled (`stage_terms` of the last stage): `Some` when it solved, `None` when it
    /// does not apply, a factorisation failed or the forward pass met a non-finite state (then
    /// `out` is to be overwritten by the dense recursion).
    pub(super) fn solve_low_rank(
        &mut self,
        qp: &QpRef<'_>,
        out: &mut QpSolution,
    ) -> Option<LowRankReport> {
        let QpRef {
            lcs,
            cost,
            x_init,
            g,
            target,
        } = *qp;
        let (n, m, p) = (self.n, self.m, self.p);
        let (nv, r, big_n) = (m + p, self.r, self.big_n);
        let forced = self.stage_solve == super::StageSolve::LowRank;
        let factor = match self.linalg.resolved() {
            Linalg::Faer => LOW_RANK_FACTOR_FAER,
            _ => LOW_RANK_FACTOR_KNEAD,
        };
        if r == 0 || !(forced || low_rank_pays(n, nv, r, big_n, factor)) {
            return None;
        }
        if !self.low_rank_setup(lcs) {
            return None;
        }
        let la = self.linalg;
        self.terminal_cost(cost);
        let st = lcs.stage(0);
        // Every stage's linear terms first (they do not depend on P), so that k₀ = Q_vv⁻¹ q_v
        // of all stages is one solve of N rows rather than N solves of one.
        for k in 0..big_n {
            self.linear_terms(st, &g[k], &target[k]);
            let lr = &mut self.low;
            lr.qx_stages.column_mut(k).copy_from(&self.qx);
            lr.k0_rows.row_mut(k).tr_copy_from(&self.qv);
        }
        {
            let lr = &mut self.low;
            solve_right(la, &lr.lv, &lr.lvt, &mut lr.k0_rows);
            for k in 0..big_n {
                lr.k0[k].tr_copy_from(&lr.k0_rows.row(k));
            }
        }
        for k in (0..big_n).rev() {
            let lr = &mut self.low;
            // q̃ = q_x − K₀ᵀ q_v = q_x − Q_vxᵀ k₀; d̃ = d − U (B̃ k₀).
            self.qx.copy_from(&lr.qx_stages.column(k));
            self.qx.gemv_tr(-1.0, &self.qvx, &lr.k0[k], 1.0);
            lr.bk0
                .gemv(1.0, &self.bc.view((0, 0), (r, nv)), &lr.k0[k], 0.0);
            lr.d_tilde.copy_from(&st.d0);
            for (i, b) in self.basis.iter().enumerate() {
                if let Some((a, alpha)) = b {
                    lr.d_tilde[i] -= alpha * lr.bk0[*a];
                }
            }
            // lin = p + P d̃; P Ã; T_xx = Q̃ + Ãᵀ P Ã.
            self.lin.copy_from(&self.pv);
            self.lin.gemv(1.0, &self.pm, &lr.d_tilde, 1.0);
            mm(la, &mut self.pa, 1.0, &self.pm, &lr.a_tilde, 0.0);
            self.txx.copy_from(&lr.q_tilde);
            mm(la, &mut self.txx, 1.0, &lr.a_tilde_t, &self.pa, 1.0);
            // P_rr, Y = Uᵀ P Ã, l = Uᵀ lin.
            self.rows_through_u();
            let lr = &mut self.low;
            let yl = &mut lr.yl[k];
            yl.view_mut((0, 0), (r, n))
                .copy_from(&self.pa_rows.view((0, 0), (r, n)));
            yl.column_mut(n).copy_from(&self.lin_rows.rows(0, r));
            // K = I + Lᵀ (P_rr L), factored.
            mm(
                la,
                &mut lr.pl[k],
                1.0,
                &self.prr.view((0, 0), (r, r)),
                &lr.ls,
                0.0,
            );
            lr.kk.fill_with_identity();
            mm(la, &mut lr.kk, 1.0, &lr.lst, &lr.pl[k], 1.0);
            symmetrise(&mut lr.kk);
            if !cholesky(la, &mut lr.kk, &mut self.scratch) {
                return None;
            }
            lr.kk.transpose_to(&mut lr.kkt);
            // W = Lᵀ [Y l], X = Wᵀ K⁻¹.
            mm(la, &mut lr.w, 1.0, &lr.lst, &lr.yl[k], 0.0);
            lr.w.transpose_to(&mut lr.xs[k]);
            solve_right(la, &lr.kk, &lr.kkt, &mut lr.xs[k]);
            // t_x = q̃ + Ãᵀ lin; P = T_xx − X_x W_x; p = t_x − X_x W_l.
            self.qx.gemv(1.0, &lr.a_tilde_t, &self.lin, 1.0);
            let xx = lr.xs[k].view((0, 0), (n, r));
            mm(
                la,
                &mut self.txx,
                -1.0,
                &xx,
                &lr.w.view((0, 0), (r, n)),
                1.0,
            );
            self.pm.copy_from(&self.txx);
            symmetrise(&mut self.pm);
            self.pv.copy_from(&self.qx);
            self.pv.gemv(-1.0, &xx, &lr.w.column(n), 1.0);
        }
        // Forward pass: ṽ = −(B̃ Q_vv⁻¹)ᵀ (y − (P_rr L) Xᵀ [x; 1]), y = Y x + l;
        // v = ṽ − K₀ x − k₀.
        self.x.copy_from(x_init);
        for k in 0..big_n {
            let lr = &mut self.low;
            let (yl, xs) = (&lr.yl[k], &lr.xs[k]);
            lr.y.copy_from(&yl.column(n));
            lr.y.gemv(1.0, &yl.view((0, 0), (r, n)), &self.x, 1.0);
            lr.c.tr_copy_from(&xs.row(n));
            lr.c.gemv_tr(1.0, &xs.view((0, 0), (n, r)), &self.x, 1.0);
            lr.om.copy_from(&lr.y);
            lr.om.gemv(-1.0, &lr.pl[k], &lr.c, 1.0);
            self.v.gemv_tr(-1.0, &lr.bq, &lr.om, 0.0);
            self.v.gemv_tr(-1.0, &lr.k0t, &self.x, 1.0);
            self.v -= &lr.k0[k];
            if self.store_and_step(lcs.stage(k), k, out).is_err() {
                // The dense recursion overwrites every stage and says what failed.
                return None;
            }
        }
        out.x_terminal.copy_from(&self.x);
        Some(LowRankReport {
            rows: r,
            rank: self.low.rank,
        })
    }

    /// The once-per-QP terms of the low-rank recursion from the assembled q_xx, q_vv, q_vx
    /// and B̄'s rows: false when Q_vv does not factor or S is not semidefinite.
    fn low_rank_setup(&mut self, lcs: &Lcs) -> bool {
        let (n, m, p) = (self.n, self.m, self.p);
        let (nv, r) = (m + p, self.r);
        let la = self.linalg;
        self.low.fit_rank(r);
        let lr = &mut self.low;
        lr.lv.copy_from(&self.qvv);
        if !cholesky(la, &mut lr.lv, &mut self.scratch) {
            return false;
        }
        // Q_vv alone is inverted here (the dense recursion only ever factors T_vv = Q_vv +
        // B̄ᵀ P B̄, better conditioned): a nearly singular Q_vv goes to the dense recursion.
        lr.lv.transpose_to(&mut lr.lvt);
        if input_condition(&self.qvv, lr) > MAX_INPUT_CONDITION {
            return false;
        }
        // B̃ Q_vv⁻¹ and S = (B̃ Q_vv⁻¹) B̃ᵀ = L Lᵀ.
        lr.bq.copy_from(&self.bc.view((0, 0), (r, nv)));
        solve_right(la, &lr.lv, &lr.lvt, &mut lr.bq);
        mm(
            la,
            &mut lr.s,
            1.0,
            &lr.bq,
            &self.bct.view((0, 0), (nv, r)),
            0.0,
        );
        symmetrise(&mut lr.s);
        match semidefinite_factor(&mut lr.s, &mut lr.ls, &mut lr.s_scale, &mut lr.pivoted) {
            Some(rank) => lr.rank = rank,
            None => return false,
        }
        lr.ls.transpose_to(&mut lr.lst);
        // K₀ᵀ = Q_vxᵀ Q_vv⁻¹, Q̃ = Q_xx − K₀ᵀ Q_vx, Ĝ = B̃ K₀, Ã = A − U Ĝ.
        self.qvx.transpose_to(&mut lr.k0t);
        solve_right(la, &lr.lv, &lr.lvt, &mut lr.k0t);
        lr.q_tilde.copy_from(&self.qxx);
        mm(la, &mut lr.q_tilde, -1.0, &lr.k0t, &self.qvx, 1.0);
        symmetrise(&mut lr.q_tilde);
        mm(la, &mut lr.g_hat, 1.0, &lr.bq, &self.qvx, 0.0);
        lr.a_tilde.copy_from(&lcs.stage(0).a);
        for (i, b) in self.basis.iter().enumerate() {
            if let Some((a, alpha)) = b {
                for c in 0..n {
                    lr.a_tilde[(i, c)] -= alpha * lr.g_hat[(*a, c)];
                }
            }
        }
        lr.a_tilde.transpose_to(&mut lr.a_tilde_t);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic uniform number in [−1, 1).
    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// S = W Wᵀ of a known rank, its rows scaled over twelve orders of magnitude (a row of
    /// size 10⁻⁶ is independent, not zero): the factor has that rank and L Lᵀ = S.
    #[test]
    fn the_pivoted_factor_finds_the_rank_of_rows_of_any_size() {
        let mut seed = 3;
        for (r, rank) in [(6, 6), (9, 5), (12, 1), (20, 13)] {
            let w = DMatrix::from_fn(r, rank, |i, _| {
                lcg(&mut seed) * 10f64.powi(-2 * (i % 4) as i32)
            });
            let s0 = &w * w.transpose();
            let (mut s, mut l) = (s0.clone(), DMatrix::zeros(r, r));
            let (mut scale, mut pivoted) = (DVector::zeros(r), vec![false; r]);
            let found = semidefinite_factor(&mut s, &mut l, &mut scale, &mut pivoted);
            assert_eq!(found, Some(rank), "r {r}");
            // Each entry against its row's and column's size (the rows differ by 10¹²).
            let back = &l * l.transpose();
            for i in 0..r {
                for j in 0..r {
                    let size = (s0[(i, i)] * s0[(j, j)]).sqrt();
                    let err = (back[(i, j)] - s0[(i, j)]).abs() / size;
                    assert!(err < 1e-12, "r {r}: ({i}, {j}) off by {err:e} of its size");
                }
            }
            assert!(l.columns(rank, r - rank).iter().all(|&x| x == 0.0));
        }
    }

    #[test]
    fn the_factored_solve_inverts_the_matrix() {
        let mut seed = 11;
        let a = DMatrix::from_fn(9, 9, |_, _| lcg(&mut seed));
        let q = &a * a.transpose() + DMatrix::identity(9, 9);
        let l = q.clone().cholesky().unwrap().l();
        let b = DVector::from_fn(9, |_, _| lcg(&mut seed));
        let mut x = b.clone();
        solve_factored(&l, &mut x);
        assert!((&q * &x - &b).amax() < 1e-12);
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let mut s = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut l = DMatrix::zeros(2, 2);
        let (mut scale, mut pivoted) = (DVector::zeros(2), vec![false; 2]);
        assert_eq!(
            semidefinite_factor(&mut s, &mut l, &mut scale, &mut pivoted),
            None
        );
    }
}
