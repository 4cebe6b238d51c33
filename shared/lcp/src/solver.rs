//! The solver: lexicographic Lemke, then a documented fallback chain, returning only
//! solutions it has verified.
//!
//! Order of attempts (each verified by the residual on the original problem before it counts):
//! 1. warm start: the caller's guess of the basis, solved exactly (0 pivots);
//! 2. q ≥ 0: z = 0;
//! 3. lexicographic Lemke with covering vector e = 1; the basis it ends on is solved exactly
//!    ("polish": an LU of M restricted to it, with a few principal-pivot refinements when
//!    rounding left it a hair infeasible);
//! 4. the same on the diagonally scaled problem D M D z̃ + D q (before 3 when M's diagonal
//!    spans more than 10³);
//! 5. on ray termination: clarabel decides whether {z ≥ 0, Mz + q ≥ 0} is empty; a checked
//!    Farkas certificate ends the solve as [`LcpStatus::Infeasible`];
//! 6. Lemke refactoring its tableau from the basis every 8 pivots (long paths through
//!    degenerate problems stray when rounding accumulates);
//! 7. Lemke with another covering vector (a different pivot path);
//! 8. a regularisation sweep: Lemke on M + αI for α = 10⁻¹²…1 (× ‖M‖∞), its final basis
//!    polished with the *unregularised* M;
//! 9. for n ≤ `enumeration_max_n`, enumeration of all 2ⁿ complementary bases.
//!
//! If none verifies: [`LcpStatus::CapReached`] when the first Lemke run hit the pivot cap,
//! otherwise [`LcpStatus::NotProcessable`] (a solution may exist; these methods cannot reach
//! it). An infeasible problem is never reported solved, since "solved" means verified.

use std::fmt;
use std::time::{Duration, Instant};

use crate::error::ProblemError;
use crate::feasibility::{Feasibility, feasibility};
use crate::lemke::{AxpyKernel, Lemke, LemkeEnd};
use crate::lu;
use crate::problem::{Lcp, residual, w_of};

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LcpSettings {
    /// Pivot cap per Lemke run; `None` = [`default_pivot_cap`]`(n)`.
    pub max_pivots: Option<usize>,
    /// Largest residual ‖z − max(0, z − w)‖∞ / (1 + ‖q‖∞) accepted as solved (default 1e-10).
    pub tolerance: f64,
    /// Run the fallback chain (default true).
    pub fallbacks: bool,
    /// On failure, decide feasibility with an LP (default true; allocates, failure path only).
    pub certify: bool,
    /// Enumerate all bases up to this n (default 12).
    pub enumeration_max_n: usize,
    /// Also run Lemke on the symmetrically scaled problem D M D z̃ + D q (D_ii = 1/√M_ii where
    /// M_ii > 0), verifying z = D z̃ on the original (default true): pivot tolerances relative
    /// to ‖M‖ then fit rows of very different scale, e.g. stiff series compliance next to
    /// contacts at Δt = 10⁻⁴. Tried first where the diagonal spans more than 10³, second
    /// otherwise, before the rest of the fallback chain.
    pub scale: bool,
    /// Lemke's vector kernel (default `None`: the widest this CPU runs).
    pub kernel: Option<AxpyKernel>,
}

impl Default for LcpSettings {
    fn default() -> Self {
        LcpSettings {
            max_pivots: None,
            tolerance: 1e-10,
            fallbacks: true,
            certify: true,
            enumeration_max_n: 12,
            scale: true,
            kernel: None,
        }
    }
}

/// The pivot cap when none is set: max(1000, 20 n). Murty's matrix needs 2ⁿ pivots, so from
/// n = 10 on it reaches this cap.
pub fn default_pivot_cap(n: usize) -> usize {
    1000.max(20 * n)
}

/// Invalid settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// `tolerance` must be positive and finite.
    #[error("tolerance must be a positive finite number, got {0}")]
    Tolerance(f64),
    /// `max_pivots` must be at least 1.
    #[error("max_pivots must be at least 1")]
    MaxPivots,
    /// `enumeration_max_n` above 24 would take hours.
    #[error("enumeration_max_n must be at most 24, got {0}")]
    Enumeration(usize),
    /// `kernel` names an instruction set this CPU lacks.
    #[error("kernel {0:?}: this CPU lacks its instruction set")]
    Kernel(AxpyKernel),
}

impl LcpSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(SettingsError::Tolerance(self.tolerance));
        }
        if self.max_pivots == Some(0) {
            return Err(SettingsError::MaxPivots);
        }
        if self.enumeration_max_n > 24 {
            return Err(SettingsError::Enumeration(self.enumeration_max_n));
        }
        if let Some(k) = self.kernel
            && !k.runs_here()
        {
            return Err(SettingsError::Kernel(k));
        }
        Ok(())
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LcpStatus {
    /// z is a verified solution.
    Solved,
    /// No solution exists (certified: {z ≥ 0, Mz + q ≥ 0} is empty).
    Infeasible,
    /// A solution may exist but no method here reached one.
    NotProcessable,
    /// The pivot cap was reached and no fallback verified a solution.
    CapReached,
}

impl fmt::Display for LcpStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LcpStatus::Solved => "solved",
            LcpStatus::Infeasible => "infeasible",
            LcpStatus::NotProcessable => "not_processable",
            LcpStatus::CapReached => "cap_reached",
        })
    }
}

/// Which attempt produced the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// The warm-start basis.
    WarmStart,
    /// q ≥ 0, z = 0.
    Trivial,
    /// Lemke, covering vector e = 1.
    Lemke,
    /// Lemke refactoring its tableau every few pivots.
    Refactored,
    /// Lemke with the alternative covering vector.
    AlternateCover,
    /// Lemke on M + αI, polished with M.
    Regularised {
        /// α used.
        alpha: f64,
    },
    /// Enumeration of bases.
    Enumeration,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Method::WarmStart => f.write_str("warm_start"),
            Method::Trivial => f.write_str("trivial"),
            Method::Lemke => f.write_str("lemke"),
            Method::Refactored => f.write_str("lemke_refactored"),
            Method::AlternateCover => f.write_str("lemke_alternate_cover"),
            Method::Regularised { alpha } => write!(f, "regularised(alpha={alpha:e})"),
            Method::Enumeration => f.write_str("enumeration"),
        }
    }
}

/// What a solve reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LcpReport {
    /// Status.
    pub status: LcpStatus,
    /// The attempt that verified the solution (None unless solved).
    pub method: Option<Method>,
    /// Pivots over all Lemke runs.
    pub pivots: usize,
    /// Residual of the returned z.
    pub residual: f64,
    /// Wall time of the solve.
    pub time: Duration,
}

/// A reusable LCP solver: buffers are sized once for problems up to its capacity and no solve
/// allocates (except the LP certificate on the failure path).
///
/// ```
/// use knead_lcp::{Lcp, LcpSolver, LcpSettings, LcpStatus};
/// // w = 2z − 1: z = 1/2.
/// let lcp = Lcp::new(1, vec![2.0], vec![-1.0]).unwrap();
/// let mut solver = LcpSolver::new(4, LcpSettings::default()).unwrap();
/// let report = solver.solve(&lcp).unwrap();
/// assert_eq!(report.status, LcpStatus::Solved);
/// assert!((solver.z()[0] - 0.5).abs() < 1e-15);
/// ```
pub struct LcpSolver {
    settings: LcpSettings,
    capacity: usize,
    lemke: Lemke,
    n: usize,
    z: Vec<f64>,
    w: Vec<f64>,
    basic: Vec<bool>,
    trial_z: Vec<f64>,
    trial_w: Vec<f64>,
    trial_basic: Vec<bool>,
    lu_a: Vec<f64>,
    lu_piv: Vec<usize>,
    lu_rhs: Vec<f64>,
    index: Vec<usize>,
    ones: Vec<f64>,
    cover: Vec<f64>,
    m_reg: Vec<f64>,
    m_scaled: Vec<f64>,
    q_scaled: Vec<f64>,
    d: Vec<f64>,
    check_z: Vec<f64>,
    check_w: Vec<f64>,
    raw_z: Vec<f64>,
}

/// Diagonal spread (max/min positive M_ii) above which the problem is scaled.
const SCALE_SPREAD: f64 = 1e3;

/// Principal-pivot refinements of a basis before it is given up.
const POLISH_ROUNDS: usize = 6;

/// Most steps of iterative refinement in a basis solve.
const REFINE_STEPS: usize = 3;

impl LcpSolver {
    /// A solver for problems up to `capacity` unknowns.
    pub fn new(capacity: usize, settings: LcpSettings) -> Result<LcpSolver, SettingsError> {
        settings.validate()?;
        let mut lemke = Lemke::with_capacity(capacity);
        if let Some(k) = settings.kernel {
            lemke.set_kernel(k);
        }
        Ok(LcpSolver {
            settings,
            capacity,
            lemke,
            n: 0,
            z: vec![0.0; capacity],
            w: vec![0.0; capacity],
            basic: vec![false; capacity],
            trial_z: vec![0.0; capacity],
            trial_w: vec![0.0; capacity],
            trial_basic: vec![false; capacity],
            lu_a: vec![0.0; capacity * capacity],
            lu_piv: vec![0; capacity],
            lu_rhs: vec![0.0; capacity],
            index: vec![0; capacity],
            ones: vec![1.0; capacity],
            cover: vec![1.0; capacity],
            m_reg: vec![0.0; capacity * capacity],
            m_scaled: vec![0.0; capacity * capacity],
            q_scaled: vec![0.0; capacity],
            d: vec![1.0; capacity],
            check_z: vec![0.0; capacity],
            check_w: vec![0.0; capacity],
            raw_z: vec![0.0; capacity],
        })
    }

    /// Largest n this solver takes.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The settings.
    pub fn settings(&self) -> &LcpSettings {
        &self.settings
    }

    /// Replaces the settings.
    pub fn update_settings(&mut self, settings: LcpSettings) -> Result<(), SettingsError> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// z of the last solve.
    pub fn z(&self) -> &[f64] {
        &self.z[..self.n]
    }

    /// w = Mz + q of the last solve.
    pub fn w(&self) -> &[f64] {
        &self.w[..self.n]
    }

    /// Which z were basic in the last solution (pass to [`solve_warm`](Self::solve_warm)).
    pub fn basis(&self) -> &[bool] {
        &self.basic[..self.n]
    }

    /// Solves from scratch.
    pub fn solve(&mut self, lcp: &Lcp) -> Result<LcpReport, ProblemError> {
        lcp.validate()?;
        self.solve_raw(lcp.n, &lcp.m, &lcp.q, None)
    }

    /// Solves, trying the basis `warm` (e.g. the previous step's [`basis`](Self::basis)) first.
    pub fn solve_warm(&mut self, lcp: &Lcp, warm: &[bool]) -> Result<LcpReport, ProblemError> {
        lcp.validate()?;
        self.solve_raw(lcp.n, &lcp.m, &lcp.q, Some(warm))
    }

    /// Solves w = Mz + q (M row-major n × n, finite: not re-checked here).
    pub fn solve_raw(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        warm: Option<&[bool]>,
    ) -> Result<LcpReport, ProblemError> {
        if n > self.capacity {
            return Err(ProblemError::TooLarge {
                n,
                capacity: self.capacity,
            });
        }
        let start = Instant::now();
        if !self.settings.scale {
            return self.solve_unscaled(n, m, q, warm, None);
        }
        // Lemke on the problem as given and on its diagonally scaled form (the scaled one first
        // where the diagonal spans orders of magnitude), then the full fallback chain.
        let (lo, hi) = (0..n)
            .map(|i| m[i * n + i])
            .filter(|d| *d > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), d| {
                (lo.min(d), hi.max(d))
            });
        let scaled_first = hi > SCALE_SPREAD * lo;
        if !self.settings.fallbacks {
            // No fallbacks asked for: one Lemke run, on the better-scaled form.
            return if scaled_first {
                self.solve_scaled(n, m, q, warm)
            } else {
                self.solve_unscaled(n, m, q, warm, None)
            };
        }
        let saved = self.settings.clone();
        self.settings.fallbacks = false;
        self.settings.certify = false;
        let mut pivots = 0;
        for scaled in [scaled_first, !scaled_first] {
            let report = if scaled {
                self.solve_scaled(n, m, q, warm)
            } else {
                self.solve_unscaled(n, m, q, warm, None)
            };
            let report = match report {
                Ok(r) => r,
                Err(e) => {
                    self.settings = saved;
                    return Err(e);
                }
            };
            pivots += report.pivots;
            if report.status == LcpStatus::Solved {
                self.settings = saved;
                return Ok(LcpReport {
                    pivots,
                    time: start.elapsed(),
                    ..report
                });
            }
        }
        self.settings = saved;
        let mut report = self.solve_unscaled(n, m, q, None, None)?;
        report.pivots += pivots;
        report.time = start.elapsed();
        Ok(report)
    }

    /// Lemke on D M D z̃ + D q (D_ii = 1/√M_ii where M_ii > 0); every candidate verified on the
    /// original problem.
    fn solve_scaled(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        warm: Option<&[bool]>,
    ) -> Result<LcpReport, ProblemError> {
        for i in 0..n {
            let diag = m[i * n + i];
            self.d[i] = if diag > 0.0 { 1.0 / diag.sqrt() } else { 1.0 };
        }
        let mut m_scaled = std::mem::take(&mut self.m_scaled);
        let mut q_scaled = std::mem::take(&mut self.q_scaled);
        for i in 0..n {
            for j in 0..n {
                m_scaled[i * n + j] = self.d[i] * m[i * n + j] * self.d[j];
            }
            q_scaled[i] = self.d[i] * q[i];
        }
        let report = self.solve_unscaled(n, &m_scaled[..n * n], &q_scaled[..n], warm, Some((m, q)));
        self.m_scaled = m_scaled;
        self.q_scaled = q_scaled;
        let mut report = report?;
        for i in 0..n {
            self.z[i] *= self.d[i];
        }
        w_of(n, m, q, &self.z[..n], &mut self.w[..n]);
        report.residual = residual(&self.z[..n], &self.w[..n], q);
        if report.status == LcpStatus::Solved && report.residual > self.settings.tolerance {
            report.status = LcpStatus::NotProcessable;
            report.method = None;
        }
        Ok(report)
    }

    /// The fallback chain on (m, q); with `original`, (m, q) is the scaled problem and every
    /// candidate is verified on the original after unscaling.
    fn solve_unscaled(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        warm: Option<&[bool]>,
        original: Option<(&[f64], &[f64])>,
    ) -> Result<LcpReport, ProblemError> {
        let start = Instant::now();
        self.n = n;
        let cap = self
            .settings
            .max_pivots
            .unwrap_or_else(|| default_pivot_cap(n));
        let mut pivots = 0;
        let done = |s: &mut Self, method, pivots| {
            Ok(LcpReport {
                status: LcpStatus::Solved,
                method: Some(method),
                pivots,
                residual: residual(&s.z[..n], &s.w[..n], q),
                time: start.elapsed(),
            })
        };

        if let Some(guess) = warm.filter(|g| g.len() == n) {
            self.trial_basic[..n].copy_from_slice(guess);
            if self.polish(n, m, q, original) {
                return done(self, Method::WarmStart, 0);
            }
        }
        if q.iter().all(|v| *v >= 0.0) {
            self.z[..n].fill(0.0);
            self.w[..n].copy_from_slice(q);
            self.basic[..n].fill(false);
            return done(self, Method::Trivial, 0);
        }

        let first = self.lemke.run(n, m, q, &self.ones[..n], cap);
        pivots += self.lemke.pivots;
        if first == LemkeEnd::Complementary && self.accept_lemke(n, m, q, original) {
            return done(self, Method::Lemke, pivots);
        }
        let mut checked_feasibility = false;
        if first == LemkeEnd::Ray && self.settings.certify {
            checked_feasibility = true;
            if let Feasibility::Infeasible { .. } = feasibility(n, m, q) {
                return Ok(self.failed((n, m, q), LcpStatus::Infeasible, pivots, start));
            }
        }
        if self.settings.fallbacks {
            // The same pivot rule, refactoring the tableau every 8 pivots: long paths through
            // degenerate or badly scaled problems stray when rounding accumulates.
            self.lemke.refactor_every = Some(8);
            let end = self.lemke.run(n, m, q, &self.ones[..n], cap);
            self.lemke.refactor_every = None;
            pivots += self.lemke.pivots;
            if end == LemkeEnd::Complementary && self.accept_lemke(n, m, q, original) {
                return done(self, Method::Refactored, pivots);
            }
            let qn = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (i, (c, qi)) in self.cover[..n].iter_mut().zip(q).enumerate() {
                *c = 1.0 + qi.abs() / (1.0 + qn) + 1e-3 * i as f64 / n as f64;
            }
            let end = self.lemke.run(n, m, q, &self.cover[..n], cap);
            pivots += self.lemke.pivots;
            if end == LemkeEnd::Complementary && self.accept_lemke(n, m, q, original) {
                return done(self, Method::AlternateCover, pivots);
            }
            let m_norm = (0..n)
                .map(|i| m[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>())
                .fold(1.0f64, f64::max);
            for rel in [1e-12, 1e-9, 1e-6, 1e-3, 1e-1, 1.0] {
                let alpha = rel * m_norm;
                self.m_reg[..n * n].copy_from_slice(&m[..n * n]);
                for i in 0..n {
                    self.m_reg[i * n + i] += alpha;
                }
                let m_reg = std::mem::take(&mut self.m_reg);
                let end = self.lemke.run(n, &m_reg, q, &self.ones[..n], cap);
                self.m_reg = m_reg;
                pivots += self.lemke.pivots;
                if end == LemkeEnd::Complementary {
                    self.lemke
                        .z_basic(n, &mut self.trial_basic, &mut self.trial_z);
                    if self.polish(n, m, q, original) {
                        return done(self, Method::Regularised { alpha }, pivots);
                    }
                }
            }
            if n <= self.settings.enumeration_max_n {
                for mask in 0u32..(1u32 << n) {
                    for i in 0..n {
                        self.trial_basic[i] = mask & (1 << i) != 0;
                    }
                    if self.polish(n, m, q, original) {
                        return done(self, Method::Enumeration, pivots);
                    }
                }
            }
        }
        if self.settings.certify
            && !checked_feasibility
            && let Feasibility::Infeasible { .. } = feasibility(n, m, q)
        {
            return Ok(self.failed((n, m, q), LcpStatus::Infeasible, pivots, start));
        }
        let status = if first == LemkeEnd::Cap {
            LcpStatus::CapReached
        } else {
            LcpStatus::NotProcessable
        };
        Ok(self.failed((n, m, q), status, pivots, start))
    }

    /// A failed solve: z is the last Lemke iterate (not a solution), reported with its residual.
    fn failed(
        &mut self,
        (n, m, q): (usize, &[f64], &[f64]),
        status: LcpStatus,
        pivots: usize,
        start: Instant,
    ) -> LcpReport {
        self.lemke.z_basic(n, &mut self.basic, &mut self.z);
        w_of(n, m, q, &self.z[..n], &mut self.w[..n]);
        LcpReport {
            status,
            method: None,
            pivots,
            residual: residual(&self.z[..n], &self.w[..n], q),
            time: start.elapsed(),
        }
    }

    /// Accepts a complementary Lemke basis: polished if the LU solve verifies, else the
    /// tableau's own values if they verify.
    fn accept_lemke(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        original: Option<(&[f64], &[f64])>,
    ) -> bool {
        self.lemke
            .z_basic(n, &mut self.trial_basic, &mut self.trial_z);
        if self.polish(n, m, q, original) {
            return true;
        }
        self.lemke
            .z_basic(n, &mut self.trial_basic, &mut self.trial_z);
        w_of(n, m, q, &self.trial_z[..n], &mut self.trial_w[..n]);
        if self.verifies(n, q, original) {
            self.commit(n);
            return true;
        }
        false
    }

    /// Solves the basis `trial_basic` exactly: M_JJ z_J = −q_J, z elsewhere 0. Commits and
    /// returns true if the result verifies. A basis that is feasible only to rounding (Lemke
    /// ending on a degenerate vertex with a basic z or a non-basic w a hair below zero) is
    /// refined by a few principal pivots: basic z < 0 leave J, non-basic w < 0 join it.
    fn polish(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        original: Option<(&[f64], &[f64])>,
    ) -> bool {
        for _ in 0..POLISH_ROUNDS {
            if self.solve_basis(n, m, q).is_none() {
                return false;
            }
            // Prefer z clipped at 0 (exactly feasible); a degenerate basic z a rounding error
            // below 0 is kept unclipped when clipping it would move w by more than the
            // tolerance (the residual counts it either way).
            if self.verifies(n, q, original) {
                self.commit(n);
                return true;
            }
            for i in 0..n {
                self.trial_z[i] = if self.trial_basic[i] {
                    self.raw_z[i]
                } else {
                    0.0
                };
            }
            w_of(n, m, q, &self.trial_z[..n], &mut self.trial_w[..n]);
            if self.verifies(n, q, original) {
                self.commit(n);
                return true;
            }
            let mut changed = false;
            for i in 0..n {
                if self.trial_basic[i] && self.lu_z_raw(i) < 0.0 {
                    self.trial_basic[i] = false;
                    changed = true;
                } else if !self.trial_basic[i] && self.trial_w[i] < 0.0 {
                    self.trial_basic[i] = true;
                    changed = true;
                }
            }
            if !changed {
                return false;
            }
        }
        false
    }

    /// The unclipped basic value of z_i from the last [`solve_basis`](Self::solve_basis).
    fn lu_z_raw(&self, i: usize) -> f64 {
        self.raw_z[i]
    }

    /// Solves M_JJ z_J = −q_J for J = `trial_basic` into `trial_z` (clipped at 0; the raw
    /// values in `raw_z`) and w into `trial_w`. None if M_JJ is singular.
    fn solve_basis(&mut self, n: usize, m: &[f64], q: &[f64]) -> Option<()> {
        let mut k = 0;
        for i in 0..n {
            if self.trial_basic[i] {
                self.index[k] = i;
                k += 1;
            }
        }
        for (a, &i) in self.index[..k].iter().enumerate() {
            for (b, &j) in self.index[..k].iter().enumerate() {
                self.lu_a[a * k + b] = m[i * n + j];
            }
            self.lu_rhs[a] = -q[i];
        }
        if k > 0 {
            if lu::factor(&mut self.lu_a[..k * k], k, &mut self.lu_piv[..k]).is_err() {
                return None;
            }
            lu::solve(
                &self.lu_a[..k * k],
                k,
                &self.lu_piv[..k],
                &mut self.lu_rhs[..k],
            );
            // Iterative refinement against the unfactored M_JJ while its residual shrinks (at
            // most REFINE_STEPS): the basis solve ends at the rounding floor of M_JJ z_J + q_J.
            let mut last = f64::INFINITY;
            for _ in 0..REFINE_STEPS {
                let mut size: f64 = 0.0;
                for (a, &i) in self.index[..k].iter().enumerate() {
                    let mut r = -q[i];
                    for (b, &j) in self.index[..k].iter().enumerate() {
                        r -= m[i * n + j] * self.lu_rhs[b];
                    }
                    self.check_w[a] = r;
                    size = size.max(r.abs());
                }
                if size == 0.0 || size >= last {
                    break;
                }
                last = size;
                lu::solve(
                    &self.lu_a[..k * k],
                    k,
                    &self.lu_piv[..k],
                    &mut self.check_w[..k],
                );
                for a in 0..k {
                    self.lu_rhs[a] += self.check_w[a];
                }
            }
        }
        self.trial_z[..n].fill(0.0);
        self.raw_z[..n].fill(0.0);
        for (a, &i) in self.index[..k].iter().enumerate() {
            // A basic variable may sit at zero (degenerate), never below it.
            self.raw_z[i] = self.lu_rhs[a];
            self.trial_z[i] = self.lu_rhs[a].max(0.0);
        }
        w_of(n, m, q, &self.trial_z[..n], &mut self.trial_w[..n]);
        Some(())
    }

    /// Whether the trial (z, w) of (·, q) passes the tolerance — on the original problem
    /// (after unscaling z by D) when `original` is given.
    fn verifies(&mut self, n: usize, q: &[f64], original: Option<(&[f64], &[f64])>) -> bool {
        match original {
            None => residual(&self.trial_z[..n], &self.trial_w[..n], q) <= self.settings.tolerance,
            Some((m0, q0)) => {
                for i in 0..n {
                    self.check_z[i] = self.trial_z[i] * self.d[i];
                }
                w_of(n, m0, q0, &self.check_z[..n], &mut self.check_w[..n]);
                residual(&self.check_z[..n], &self.check_w[..n], q0) <= self.settings.tolerance
            }
        }
    }

    /// Keeps the trial solution and the basis it was solved on (a non-singular basis, so
    /// it warm-starts exactly; degenerate basic variables at zero stay in it).
    fn commit(&mut self, n: usize) {
        self.z[..n].copy_from_slice(&self.trial_z[..n]);
        self.w[..n].copy_from_slice(&self.trial_w[..n]);
        self.basic[..n].copy_from_slice(&self.trial_basic[..n]);
    }
}
