//! The ADMM QP by a Riccati recursion: η = E x + F λ + H u + c is eliminated, so the QP is an
//! LQ problem in the state x_k with stage input v_k = [λ_k; u_k] and dynamics
//! x_{k+1} = A x_k + [D B] v_k + d. The consensus penalty on η becomes quadratic and cross
//! terms in (x, λ, u); the backward pass solves one (m + k)-square system per stage with a
//! Cholesky factorisation, regularised (and reported) when G leaves it singular.
//!
//! [`RiccatiWorkspace`] holds every buffer of the recursion, sized once per problem size. Its
//! matrix products, Cholesky factorisations and triangular solves go to [`crate::dense`]:
//! knead's allocation-free GEMM ([`crate::gemm`], as fast as nalgebra's matrixmultiply here or
//! faster, which allocates packing buffers per call) by default, or faer
//! ([`RiccatiWorkspace::with_linalg`]); either way a solve into a preallocated [`QpSolution`]
//! allocates nothing (`tests/riccati_no_alloc.rs` proves it with a counting allocator) —
//! except that the low-rank recursion ([`StageSolve`]) sizes its r-sized buffers at the first
//! solve of an LCS whose B̄ has r distinct rows, and again only if r changes (a new row
//! structure, as when a contact's row of B̄ becomes zero).
//!
//! For a time-invariant LCS with the same G at every stage (the planner's case) the stage's
//! quadratic terms are formed once per QP, and where it pays the input is eliminated through
//! B̄'s rank (`riccati/lowrank.rs`); products with transposes use transposed copies kept in
//! the workspace, so every matrix product is a GEMM; the Cholesky solve runs on the
//! transpose, blocked, so its bulk is GEMM too.
//!
//! Box bounds are not taken here: with bounds the controller uses the clarabel path.
//!
//! ```
//! use knead_c3::riccati::RiccatiWorkspace;
//! // n_x 4, m 2, n_u 1, N 5: every buffer of the recursion, once.
//! let ws = RiccatiWorkspace::new(4, 2, 1, 5);
//! assert!(ws.fits(4, 2, 1, 5));
//! ```

use nalgebra::{DMatrix, DVector};

use crate::dense::{DenseScratch, Linalg, cholesky, mm, solve_right};
use crate::lcs::{Lcs, Stage};
use crate::qp::{Cost, QpError, QpSolution};

mod lowrank;

use lowrank::LowRank;

/// What the recursion had to do beyond the plain factorisation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RiccatiReport {
    /// Stages whose (m + k)-square block needed a diagonal shift to factor.
    pub regularised_stages: usize,
    /// What the low-rank recursion ([`StageSolve::Auto`] where it pays) eliminated the input
    /// through, or `None` when every stage factored its full (m + k) block.
    pub low_rank: Option<LowRankReport>,
}

/// B̄ = [D B]'s structure as the low-rank recursion used it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LowRankReport {
    /// B̄'s distinct rows up to scale (r: the size of each stage's block).
    pub rows: usize,
    /// The rank of S = B̃ Q_vv⁻¹ B̃ᵀ, i.e. of those rows (below `rows` when they are dependent,
    /// as in a quasi-static network).
    pub rank: usize,
}

/// How each stage of the backward pass solves for its input v = [λ; u].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum StageSolve {
    /// Through B̄'s rank where that pays (the default): for a time-invariant LCS with the same
    /// G at every stage whose B̄ has r distinct rows up to scale, r below the input size m + k
    /// (the model's λ act on the state through its velocities, or its positions when the
    /// dough is quasi-static), the stage cost's input block Q_vv is factored once per QP and
    /// each stage factors an r-square block instead of its (m + k)-square one
    /// (`riccati/lowrank.rs`; taken when its count of multiply-adds is under 0.7 of the
    /// dense recursion's on knead's kernels, 0.6 on faer). It runs [`StageSolve::Dense`]
    /// instead — the same QP — when Q_vv does not factor or its estimated condition exceeds
    /// 10⁷, S is not semidefinite, a stage's K does not factor, or its forward pass meets a
    /// non-finite state. Its answer differs from the dense one's by rounding amplified by
    /// Q_vv's condition: 10⁻¹⁴ of the solution's size at dough size, 2·10⁻¹¹ on the flatten
    /// scene's LCS (condition ≈ 2·10⁶), up to ~4·10⁻⁸ at the bound.
    #[default]
    Auto,
    /// Through B̄'s rank wherever it applies (time-invariant, one G, the factorisations
    /// succeed), whatever the count says: for tests of small problems.
    LowRank,
    /// Every stage factors its (m + k)-square block T_vv (the recursion before the low-rank
    /// one; the reference in tests and the baseline in `knead bench c3`).
    Dense,
}

/// One QP's data, as the recursions take it.
#[derive(Clone, Copy)]
struct QpRef<'a> {
    lcs: &'a Lcs,
    cost: &'a Cost,
    x_init: &'a DVector<f64>,
    g: &'a [DVector<f64>],
    target: &'a [DVector<f64>],
}

/// Every buffer of one problem size (n_x, m, n_u, N).
#[derive(Debug, Clone)]
pub struct RiccatiWorkspace {
    n: usize,
    m: usize,
    p: usize,
    big_n: usize,
    // Stage terms (formed once per QP when the LCS and G are stage-invariant).
    at: DMatrix<f64>,
    bbar: DMatrix<f64>,
    bbart: DMatrix<f64>,
    ge_e: DMatrix<f64>,
    ge_f: DMatrix<f64>,
    ge_h: DMatrix<f64>,
    et: DMatrix<f64>,
    ft: DMatrix<f64>,
    ht: DMatrix<f64>,
    qxx: DMatrix<f64>,
    qvv: DMatrix<f64>,
    qvx: DMatrix<f64>,
    /// The G-weighted products EᵀGE, FᵀGF, FᵀGH, HᵀGF, HᵀGH, FᵀGE, HᵀGE of `products_stage`
    /// with `products_g`: ADMM scales G by rho_scale between QPs, and these scale with it, so
    /// for an unchanged time-invariant LCS they are formed once per solve, not once per QP.
    p_ee: DMatrix<f64>,
    p_ff: DMatrix<f64>,
    p_fh: DMatrix<f64>,
    p_hf: DMatrix<f64>,
    p_hh: DMatrix<f64>,
    p_fe: DMatrix<f64>,
    p_he: DMatrix<f64>,
    products_g: DVector<f64>,
    products_stage: Option<Stage>,
    /// B̄ = [D B] = U B̃ with B̃ (r × nv) B̄'s distinct rows up to scale: row i of B̄ is
    /// `basis[i] = Some((a, α))` × B̃'s row a, or zero. In the model λ and u act only through
    /// the velocity rows (the position rows are Δt times them) and the slips, so r < n_x.
    basis: Vec<Option<(usize, f64)>>,
    /// Per distinct row of B̃: the column of its largest entry (the ratio test's pivot).
    pivot: Vec<usize>,
    r: usize,
    bc: DMatrix<f64>,
    bct: DMatrix<f64>,
    // Per stage.
    prr: DMatrix<f64>,
    pa_rows: DMatrix<f64>,
    m1: DMatrix<f64>,
    lin_rows: DVector<f64>,
    pm: DMatrix<f64>,
    pv: DVector<f64>,
    pa: DMatrix<f64>,
    pb: DMatrix<f64>,
    lin: DVector<f64>,
    txx: DMatrix<f64>,
    tvx: DMatrix<f64>,
    tvv: DMatrix<f64>,
    tvv_copy: DMatrix<f64>,
    ut: DMatrix<f64>,
    qx: DVector<f64>,
    qv: DVector<f64>,
    gce: DVector<f64>,
    qdes: DVector<f64>,
    /// Per stage: [T_vx t_v]ᵀ T_vv⁻¹, (n + 1) × nv — minus the gain and offset, transposed.
    zt: Vec<DMatrix<f64>>,
    // Forward pass.
    x: DVector<f64>,
    xn: DVector<f64>,
    v: DVector<f64>,
    /// The dense kernels' back end and the faer Cholesky's scratch (sized once).
    linalg: Linalg,
    scratch: DenseScratch,
    /// The stage solve, and the low-rank recursion's buffers.
    stage_solve: StageSolve,
    low: LowRank,
}

impl RiccatiWorkspace {
    /// Buffers for n_x = `n`, m = `m` complementarity pairs, n_u = `p`, horizon `big_n`.
    pub fn new(n: usize, m: usize, p: usize, big_n: usize) -> Self {
        let nv = m + p;
        let z = |r: usize, c: usize| DMatrix::zeros(r, c);
        RiccatiWorkspace {
            n,
            m,
            p,
            big_n,
            at: z(n, n),
            bbar: z(n, nv),
            bbart: z(nv, n),
            ge_e: z(m, n),
            ge_f: z(m, m),
            ge_h: z(m, p),
            et: z(n, m),
            ft: z(m, m),
            ht: z(p, m),
            qxx: z(n, n),
            qvv: z(nv, nv),
            qvx: z(nv, n),
            p_ee: z(n, n),
            p_ff: z(m, m),
            p_fh: z(m, p),
            p_hf: z(p, m),
            p_hh: z(p, p),
            p_fe: z(m, n),
            p_he: z(p, n),
            products_g: DVector::zeros(n + 2 * m + p),
            products_stage: None,
            basis: vec![None; n],
            pivot: vec![0; n],
            r: 0,
            bc: z(n, nv),
            bct: z(nv, n),
            prr: z(n, n),
            pa_rows: z(n, n),
            m1: z(n, nv),
            lin_rows: DVector::zeros(n),
            pm: z(n, n),
            pv: DVector::zeros(n),
            pa: z(n, n),
            pb: z(n, nv),
            lin: DVector::zeros(n),
            txx: z(n, n),
            tvx: z(nv, n),
            tvv: z(nv, nv),
            tvv_copy: z(nv, nv),
            ut: z(nv, nv),
            qx: DVector::zeros(n),
            qv: DVector::zeros(nv),
            gce: DVector::zeros(m),
            qdes: DVector::zeros(n),
            zt: vec![z(n + 1, nv); big_n],
            x: DVector::zeros(n),
            xn: DVector::zeros(n),
            v: DVector::zeros(nv),
            linalg: Linalg::default(),
            // The stage's nv-square T_vv, or the low-rank recursion's K (r ≤ n square).
            scratch: DenseScratch::new(nv.max(n)),
            stage_solve: StageSolve::default(),
            low: LowRank::new(n, nv, big_n),
        }
    }

    /// The same workspace on another back end of the dense kernels (one this CPU runs: see
    /// [`Linalg::runs_here`]; a kernel it lacks panics at the first solve).
    pub fn with_linalg(mut self, linalg: Linalg) -> Self {
        self.linalg = linalg;
        self
    }

    /// The back end of the dense kernels.
    pub fn linalg(&self) -> Linalg {
        self.linalg
    }

    /// The same workspace with another stage solve (default [`StageSolve::Auto`]).
    pub fn with_stage_solve(mut self, stage_solve: StageSolve) -> Self {
        self.stage_solve = stage_solve;
        self
    }

    /// The stage solve.
    pub fn stage_solve(&self) -> StageSolve {
        self.stage_solve
    }

    /// Whether this workspace is sized for the problem.
    pub fn fits(&self, n: usize, m: usize, p: usize, big_n: usize) -> bool {
        (self.n, self.m, self.p, self.big_n) == (n, m, p, big_n)
    }

    /// A solution buffer of this size.
    pub fn solution(&self) -> QpSolution {
        QpSolution {
            stages: vec![DVector::zeros(self.n + 2 * self.m + self.p); self.big_n],
            x_terminal: DVector::zeros(self.n),
        }
    }

    /// The LCS-dependent pieces of stage `st` (transposes, B̄'s row factorisation) and its
    /// G-weighted products with penalty `gk`.
    fn form_products(&mut self, st: &Stage, gk: &DVector<f64>) {
        let (n, m, p) = (self.n, self.m, self.p);
        let la = self.linalg;
        st.a.transpose_to(&mut self.at);
        self.bbar.view_mut((0, 0), (n, m)).copy_from(&st.d);
        self.bbar.view_mut((0, m), (n, p)).copy_from(&st.b);
        self.bbar.transpose_to(&mut self.bbart);
        // B̄'s rows up to scale (exact proportionality, to 1e-13 of the row's size).
        self.r = 0;
        let nv = m + p;
        for i in 0..n {
            let row = self.bbar.row(i);
            let size = row.amax();
            self.basis[i] = None;
            if size == 0.0 {
                continue;
            }
            for a in 0..self.r {
                let b = self.bc.row(a);
                let jmax = self.pivot[a];
                let alpha = row[jmax] / b[jmax];
                if (0..nv).all(|j| (row[j] - alpha * b[j]).abs() <= 1e-13 * size) {
                    self.basis[i] = Some((a, alpha));
                    break;
                }
            }
            if self.basis[i].is_none() {
                let a = self.r;
                let mut jmax = 0;
                for j in 0..nv {
                    self.bc[(a, j)] = row[j];
                    self.bct[(j, a)] = row[j];
                    if row[j].abs() > row[jmax].abs() {
                        jmax = j;
                    }
                }
                self.pivot[a] = jmax;
                self.basis[i] = Some((a, 1.0));
                self.r += 1;
            }
        }
        st.e.transpose_to(&mut self.et);
        st.f.transpose_to(&mut self.ft);
        st.h.transpose_to(&mut self.ht);
        // diag(g_η)·E, ·F, ·H.
        self.ge_e.copy_from(&st.e);
        self.ge_f.copy_from(&st.f);
        self.ge_h.copy_from(&st.h);
        for j in 0..m {
            let w = gk[n + m + p + j];
            self.ge_e.row_mut(j).scale_mut(w);
            self.ge_f.row_mut(j).scale_mut(w);
            self.ge_h.row_mut(j).scale_mut(w);
        }
        mm(la, &mut self.p_ee, 1.0, &self.et, &self.ge_e, 0.0);
        mm(la, &mut self.p_ff, 1.0, &self.ft, &self.ge_f, 0.0);
        mm(la, &mut self.p_fh, 1.0, &self.ft, &self.ge_h, 0.0);
        mm(la, &mut self.p_hf, 1.0, &self.ht, &self.ge_f, 0.0);
        mm(la, &mut self.p_hh, 1.0, &self.ht, &self.ge_h, 0.0);
        mm(la, &mut self.p_fe, 1.0, &self.ft, &self.ge_e, 0.0);
        mm(la, &mut self.p_he, 1.0, &self.ht, &self.ge_e, 0.0);
        self.products_g.copy_from(gk);
        match &mut self.products_stage {
            Some(kept) if kept.a.shape() == st.a.shape() => {
                kept.a.copy_from(&st.a);
                kept.b.copy_from(&st.b);
                kept.d.copy_from(&st.d);
                kept.d0.copy_from(&st.d0);
                kept.e.copy_from(&st.e);
                kept.f.copy_from(&st.f);
                kept.h.copy_from(&st.h);
                kept.c.copy_from(&st.c);
            }
            _ => self.products_stage = Some(st.clone()),
        }
    }

    /// s with g_η = s · products_g's η part, if the stage is the one the products were
    /// formed of (G's other entries enter the assembly directly).
    fn product_scale(&self, st: &Stage, gk: &DVector<f64>) -> Option<f64> {
        if self.products_stage.as_ref() != Some(st) {
            return None;
        }
        let (n, m, p) = (self.n, self.m, self.p);
        let eta = n + m + p;
        let mut scale = None;
        for j in eta..eta + m {
            let (now, then) = (gk[j], self.products_g[j]);
            if then == 0.0 {
                if now != 0.0 {
                    return None;
                }
                continue;
            }
            let s = now / then;
            match scale {
                None => scale = Some(s),
                Some(s0) if ((s - s0) / s0).abs() > 1e-12 => return None,
                Some(_) => {}
            }
        }
        Some(scale.unwrap_or(1.0))
    }

    /// q_xx, q_vv, q_vx from the products (scaled by `s`) and the diagonal penalty `gk`:
    /// q_xx = 2 (Q + diag(g_x) + Eᵀ G_η E), q_vv = 2 [[diag(g_λ) + Fᵀ G_η F, Fᵀ G_η H],
    /// [Hᵀ G_η F, R + diag(g_u) + Hᵀ G_η H]], q_vx = 2 [Fᵀ G_η E; Hᵀ G_η E].
    fn assemble(&mut self, cost: &Cost, gk: &DVector<f64>, s: f64) {
        let (n, m, p) = (self.n, self.m, self.p);
        self.qxx.copy_from(&cost.q);
        self.qxx.zip_apply(&self.p_ee, |q, pe| *q += s * pe);
        for i in 0..n {
            self.qxx[(i, i)] += gk[i];
        }
        self.qxx.scale_mut(2.0);
        self.qvv.view_mut((0, 0), (m, m)).copy_from(&self.p_ff);
        self.qvv.view_mut((0, m), (m, p)).copy_from(&self.p_fh);
        self.qvv.view_mut((m, 0), (p, m)).copy_from(&self.p_hf);
        self.qvv.view_mut((m, m), (p, p)).copy_from(&self.p_hh);
        self.qvv.scale_mut(s);
        {
            let mut uu = self.qvv.view_mut((m, m), (p, p));
            uu += &cost.r;
        }
        for j in 0..m + p {
            self.qvv[(j, j)] += gk[n + j];
        }
        self.qvv.scale_mut(2.0);
        self.qvx.view_mut((0, 0), (m, n)).copy_from(&self.p_fe);
        self.qvx.view_mut((m, 0), (p, n)).copy_from(&self.p_he);
        self.qvx.scale_mut(2.0 * s);
    }

    /// Solves the QP of [`crate::qp::solve_qp`] (without bounds) into `out` (sized by
    /// [`RiccatiWorkspace::solution`]); allocates nothing in allocation-free mode.
    pub fn solve(
        &mut self,
        lcs: &Lcs,
        cost: &Cost,
        x_init: &DVector<f64>,
        g: &[DVector<f64>],
        target: &[DVector<f64>],
        out: &mut QpSolution,
    ) -> Result<RiccatiReport, QpError> {
        let invariant = lcs.is_time_invariant();
        self.solve_known(lcs, invariant, cost, x_init, g, target, out)
    }

    /// [`RiccatiWorkspace::solve`] for a caller that knows whether `lcs` is time-invariant
    /// (C3+ checks once per solve, not once per ADMM iteration).
    #[allow(clippy::too_many_arguments)]
    pub fn solve_known(
        &mut self,
        lcs: &Lcs,
        lcs_invariant: bool,
        cost: &Cost,
        x_init: &DVector<f64>,
        g: &[DVector<f64>],
        target: &[DVector<f64>],
        out: &mut QpSolution,
    ) -> Result<RiccatiReport, QpError> {
        let (n, m, p) = (lcs.nx(), lcs.nlambda(), lcs.nu());
        let big_n = lcs.horizon();
        if !self.fits(n, m, p, big_n)
            || out.stages.len() != big_n
            || out.stages.iter().any(|z| z.len() != n + 2 * m + p)
            || out.x_terminal.len() != n
        {
            return Err(QpError {
                status: format!(
                    "the Riccati workspace is sized for n_x {}, m {}, n_u {}, N {}; the problem is {n}, {m}, {p}, {big_n}",
                    self.n, self.m, self.p, self.big_n
                ),
            });
        }
        let invariant = lcs_invariant && g.iter().all(|gk| gk == &g[0]);
        let qp = QpRef {
            lcs,
            cost,
            x_init,
            g,
            target,
        };
        let mut terms_ready = false;
        if invariant && self.stage_solve != StageSolve::Dense {
            self.stage_terms(lcs.stage(big_n - 1), cost, &g[big_n - 1], true);
            terms_ready = true;
            if let Some(low_rank) = self.solve_low_rank(&qp, out) {
                return Ok(RiccatiReport {
                    regularised_stages: 0,
                    low_rank: Some(low_rank),
                });
            }
        }
        self.solve_dense(&qp, invariant, terms_ready, out)
    }

    /// The stage's quadratic terms q_xx, q_vv, q_vx: from the kept products, rescaled, when
    /// the LCS is time-invariant and they were formed of this stage; else formed afresh.
    fn stage_terms(&mut self, st: &Stage, cost: &Cost, gk: &DVector<f64>, invariant: bool) {
        let scale = if invariant {
            self.product_scale(st, gk)
        } else {
            None
        };
        match scale {
            Some(sc) => self.assemble(cost, gk, sc),
            None => {
                self.form_products(st, gk);
                self.assemble(cost, gk, 1.0);
            }
        }
    }

    /// The backward pass's start: P_N = 2 Q_N, p_N = −2 Q_N x_des (and Q x_des for the
    /// stages' linear terms).
    fn terminal_cost(&mut self, cost: &Cost) {
        self.pm.copy_from(&cost.qn);
        self.pm.scale_mut(2.0);
        self.pv.gemv(-2.0, &cost.qn, &cost.x_des, 0.0);
        self.qdes.gemv(1.0, &cost.q, &cost.x_des, 0.0);
    }

    /// The stage's linear terms q_x, q_v: the targets through G and g_η ∘ (c − t_η) through
    /// Eᵀ, Fᵀ, Hᵀ.
    fn linear_terms(&mut self, st: &Stage, gk: &DVector<f64>, tk: &DVector<f64>) {
        let (n, m, p) = (self.n, self.m, self.p);
        for j in 0..m {
            self.gce[j] = (st.c[j] - tk[n + m + p + j]) * gk[n + m + p + j];
        }
        for i in 0..n {
            self.qx[i] = -2.0 * self.qdes[i] - 2.0 * gk[i] * tk[i];
        }
        self.qx.gemv(2.0, &self.et, &self.gce, 1.0);
        for j in 0..m + p {
            self.qv[j] = -2.0 * gk[n + j] * tk[n + j];
        }
        {
            let mut ql = self.qv.rows_mut(0, m);
            ql.gemv(2.0, &self.ft, &self.gce, 1.0);
        }
        {
            let mut qu = self.qv.rows_mut(m, p);
            qu.gemv(2.0, &self.ht, &self.gce, 1.0);
        }
    }

    /// Uᵀ P U, Uᵀ (P A) and Uᵀ lin into `prr`, `pa_rows`, `lin_rows` (their first r rows):
    /// B̄ᵀ P B̄ = B̃ᵀ (Uᵀ P U) B̃ and B̄ᵀ P A = B̃ᵀ Uᵀ (P A) through B̄'s distinct rows.
    fn rows_through_u(&mut self) {
        let (n, r) = (self.n, self.r);
        self.prr.view_mut((0, 0), (r, r)).fill(0.0);
        self.pa_rows.view_mut((0, 0), (r, n)).fill(0.0);
        self.lin_rows.fill(0.0);
        for i in 0..n {
            let Some((a, ai)) = self.basis[i] else {
                continue;
            };
            for j in 0..n {
                if let Some((b, aj)) = self.basis[j] {
                    self.prr[(a, b)] += ai * aj * self.pm[(i, j)];
                }
            }
            for c in 0..n {
                self.pa_rows[(a, c)] += ai * self.pa[(i, c)];
            }
            self.lin_rows[a] += ai * self.lin[i];
        }
    }

    /// The forward pass's stage k with its input in `self.v`: stores [x; λ; u; η] in `out`
    /// and steps x to x_{k+1} = A x + B u + D λ + d.
    fn store_and_step(
        &mut self,
        st: &Stage,
        k: usize,
        out: &mut QpSolution,
    ) -> Result<(), QpError> {
        let (n, m, p) = (self.n, self.m, self.p);
        let nv = m + p;
        let z = &mut out.stages[k];
        z.rows_mut(0, n).copy_from(&self.x);
        z.rows_mut(n, nv).copy_from(&self.v);
        {
            let lam = self.v.rows(0, m);
            let u = self.v.rows(m, p);
            let mut eta = z.rows_mut(n + nv, m);
            eta.copy_from(&st.c);
            eta.gemv(1.0, &st.e, &self.x, 1.0);
            eta.gemv(1.0, &st.f, &lam, 1.0);
            eta.gemv(1.0, &st.h, &u, 1.0);
            self.xn.copy_from(&st.d0);
            self.xn.gemv(1.0, &st.a, &self.x, 1.0);
            self.xn.gemv(1.0, &st.b, &u, 1.0);
            self.xn.gemv(1.0, &st.d, &lam, 1.0);
        }
        std::mem::swap(&mut self.x, &mut self.xn);
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(QpError {
                status: format!("stage {k}: non-finite state in the forward pass"),
            });
        }
        Ok(())
    }

    /// The recursion that factors every stage's (m + k)-square block T_vv (`terms_ready`: the
    /// last stage's quadratic terms are assembled already).
    fn solve_dense(
        &mut self,
        qp: &QpRef<'_>,
        invariant: bool,
        terms_ready: bool,
        out: &mut QpSolution,
    ) -> Result<RiccatiReport, QpError> {
        let QpRef {
            lcs,
            cost,
            x_init,
            g,
            target,
        } = *qp;
        let (n, m, p) = (self.n, self.m, self.p);
        let big_n = self.big_n;
        let nv = m + p;
        let la = self.linalg;
        let mut report = RiccatiReport::default();
        self.terminal_cost(cost);
        for k in (0..big_n).rev() {
            let st = lcs.stage(k);
            let gk = &g[k];
            if (k == big_n - 1 && !terms_ready) || !invariant {
                self.stage_terms(st, cost, gk, invariant);
            }
            self.linear_terms(st, gk, &target[k]);
            // The cost-to-go through the dynamics x' = A x + B̄ v + d.
            mm(la, &mut self.pa, 1.0, &self.pm, &st.a, 0.0);
            self.lin.copy_from(&self.pv);
            self.lin.gemv(1.0, &self.pm, &st.d0, 1.0);
            self.txx.copy_from(&self.qxx);
            mm(la, &mut self.txx, 1.0, &self.at, &self.pa, 1.0);
            // B̄ᵀ P B̄ and B̄ᵀ P A through B̄'s nonzero rows only: B̃ᵀ (P_rr B̃), B̃ᵀ (P A)_r.
            let r = self.r;
            let compressed = 4 * r < 3 * n;
            self.tvv.copy_from(&self.qvv);
            self.tvx.copy_from(&self.qvx);
            if compressed {
                self.rows_through_u();
                let bc = self.bc.view((0, 0), (r, nv));
                let bct = self.bct.view((0, 0), (nv, r));
                {
                    let mut m1 = self.m1.view_mut((0, 0), (r, nv));
                    mm(la, &mut m1, 1.0, &self.prr.view((0, 0), (r, r)), &bc, 0.0);
                }
                mm(
                    la,
                    &mut self.tvv,
                    1.0,
                    &bct,
                    &self.m1.view((0, 0), (r, nv)),
                    1.0,
                );
                mm(
                    la,
                    &mut self.tvx,
                    1.0,
                    &bct,
                    &self.pa_rows.view((0, 0), (r, n)),
                    1.0,
                );
            } else {
                mm(la, &mut self.pb, 1.0, &self.pm, &self.bbar, 0.0);
                mm(la, &mut self.tvv, 1.0, &self.bbart, &self.pb, 1.0);
                mm(la, &mut self.tvx, 1.0, &self.bbart, &self.pa, 1.0);
            }
            let zt = &mut self.zt[k];
            {
                let mut tvxt = zt.view_mut((0, 0), (n, nv));
                self.tvx.transpose_to(&mut tvxt);
            }
            // t_x = q_x + Aᵀ lin, t_v = q_v + B̄ᵀ lin.
            self.qx.gemv(1.0, &self.at, &self.lin, 1.0);
            if compressed {
                self.qv.gemv(
                    1.0,
                    &self.bct.view((0, 0), (nv, r)),
                    &self.lin_rows.rows(0, r),
                    1.0,
                );
            } else {
                self.qv.gemv(1.0, &self.bbart, &self.lin, 1.0);
            }
            for j in 0..nv {
                zt[(n, j)] = self.qv[j];
            }
            // Symmetrise T_vv and factor it (a shift, reported, when G leaves it singular).
            symmetrise(&mut self.tvv);
            self.tvv_copy.copy_from(&self.tvv);
            if !cholesky(la, &mut self.tvv, &mut self.scratch) {
                report.regularised_stages += 1;
                let shift = 1e-12 * self.tvv_copy.diagonal().amax().max(1e-300);
                let mut ok = false;
                for scale in [1.0, 1e2, 1e4, 1e6] {
                    self.tvv.copy_from(&self.tvv_copy);
                    for i in 0..nv {
                        self.tvv[(i, i)] += shift * scale;
                    }
                    if cholesky(la, &mut self.tvv, &mut self.scratch) {
                        ok = true;
                        break;
                    }
                }
                if !ok {
                    return Err(QpError {
                        status: format!("stage {k}: the input block is not positive definite"),
                    });
                }
            }
            self.tvv.transpose_to(&mut self.ut);
            solve_right(la, &self.tvv, &self.ut, zt);
            // With Z = [T_vx t_v]ᵀ T_vv⁻¹: P = T_xx − Z_x T_vx, p = t_x − Z_x t_v.
            let zx = zt.view((0, 0), (n, nv));
            mm(la, &mut self.txx, -1.0, &zx, &self.tvx, 1.0);
            self.pm.copy_from(&self.txx);
            symmetrise(&mut self.pm);
            self.pv.copy_from(&self.qx);
            self.pv.gemv(-1.0, &zx, &self.qv, 1.0);
        }
        // Forward pass: v_k = −Z_xᵀ x_k − z_n, x_{k+1} = A x + B u + D λ + d.
        self.x.copy_from(x_init);
        for k in 0..big_n {
            let zt = &self.zt[k];
            self.v
                .gemv_tr(-1.0, &zt.view((0, 0), (n, nv)), &self.x, 0.0);
            for j in 0..nv {
                self.v[j] -= zt[(n, j)];
            }
            self.store_and_step(lcs.stage(k), k, out)?;
        }
        out.x_terminal.copy_from(&self.x);
        Ok(report)
    }
}

fn symmetrise(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    for i in 0..n {
        for j in i + 1..n {
            let s = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = s;
            a[(j, i)] = s;
        }
    }
}

/// Solves the QP of [`crate::qp::solve_qp`] (without bounds) by the Riccati recursion, with a
/// workspace of its own (callers that solve repeatedly keep a [`RiccatiWorkspace`]).
pub fn solve_qp_riccati(
    lcs: &Lcs,
    cost: &Cost,
    x_init: &DVector<f64>,
    g: &[DVector<f64>],
    target: &[DVector<f64>],
) -> Result<(QpSolution, RiccatiReport), QpError> {
    let mut ws = RiccatiWorkspace::new(lcs.nx(), lcs.nlambda(), lcs.nu(), lcs.horizon());
    let mut out = ws.solution();
    let report = ws.solve(lcs, cost, x_init, g, target, &mut out)?;
    Ok((out, report))
}
