//! C3+ (consensus complementarity control): ADMM between a QP over the LCS dynamics with
//! η = E x + F λ + H u + c as an equality, and a per-pair closed-form projection onto the
//! complementarity set, weighted by U; the penalty G on λ and η grows by rho_scale each
//! iteration; one final QP gives the plan.
//!
//! As the reference (DAIRLab/c3, `c3.cc`, `c3_plus.cc`) does:
//! - the **final QP targets δ** itself, not δ − w: it pulls the returned plan onto the
//!   projected, complementarity-feasible point instead of the ADMM's running average;
//! - **λ is scaled** (`scale_lcs`, on by default): the controller works on the system in
//!   λ̃ = λ/s with s = ‖A‖_F/‖D‖_F (D ← sD, E, H, c ← ·/s, so η̃ = η/s as well; see
//!   [`Lcs::scale_lambda`]). The pair (λ, η) then has the magnitude of the state it moves,
//!   whatever its units (impulses in N·s, gap rates in m/s), so one G and one U serve
//!   every problem; the plan is returned in the problem's own units;
//! - **each solve starts with w = 0** and the penalty G reset: a w carried over from the
//!   previous solve was divided by rho_scale once per iteration to match a G grown by
//!   rho_scaleᴷ, and would pull the first QP of the reset G by a stale, rescaled amount.
//!   Warm starting keeps δ only (the previous solve's, shifted by one stage, or one given
//!   by [`C3Plus::warm_start_from`]).

use std::time::{Duration, Instant};

use nalgebra::DVector;

use crate::dense::Linalg;
use crate::lcs::Lcs;
use crate::miqp::{MiqpError, project_miqp};
use crate::problem::{Projection, QpPath};
use crate::qp::{Bounds, Cost, QpError, QpSolution, solve_qp};
use crate::riccati::{RiccatiWorkspace, StageSolve};

/// Settings.
#[derive(Debug, Clone, PartialEq)]
pub struct C3Settings {
    /// ADMM iterations before the final QP (reference default 3).
    pub admm_iter: usize,
    /// Growth of G per iteration (reference default 10).
    pub rho_scale: f64,
    /// Shift the previous solution by one stage as the next solve's start.
    pub warm_start: bool,
    /// QP path (default Riccati; problems with box bounds always use clarabel, which takes
    /// them).
    pub qp: QpPath,
    /// Projection: C3+'s closed form (default) or original C3's exact MIQP (m ≤ 16).
    pub projection: Projection,
    /// Work on the system in λ/s, s = ‖A‖_F/‖D‖_F (the reference's default: on).
    pub scale_lcs: bool,
    /// The Riccati path's dense kernels (default [`Linalg::Auto`]: the faster on this CPU).
    pub linalg: Linalg,
    /// The Riccati path's stage solve (default [`StageSolve::Auto`]: through B̄'s rank where
    /// that pays).
    pub stage_solve: StageSolve,
}

impl Default for C3Settings {
    fn default() -> Self {
        C3Settings {
            admm_iter: 3,
            rho_scale: 10.0,
            warm_start: true,
            qp: QpPath::Riccati,
            projection: Projection::C3Plus,
            scale_lcs: true,
            linalg: Linalg::Auto,
            stage_solve: StageSolve::Auto,
        }
    }
}

/// Statistics of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct C3Stats {
    /// Per ADMM iteration: primal residual ‖z − δ‖∞.
    pub primal: Vec<f64>,
    /// Per ADMM iteration: dual residual ‖δ − δ_prev‖∞.
    pub dual: Vec<f64>,
    /// Time in QPs.
    pub qp_time: Duration,
    /// Time in projections.
    pub projection_time: Duration,
    /// Total.
    pub total: Duration,
    /// QPs whose Riccati input block needed regularising.
    pub regularised_qps: usize,
    /// QPs the Riccati path solved through B̄'s rank ([`StageSolve::Auto`]'s low-rank
    /// recursion).
    pub low_rank_qps: usize,
    /// The QP path used.
    pub qp: Option<QpPath>,
    /// The returned input was clipped to its bounds.
    pub clipped: bool,
    /// ADMM iterations run (fewer than `admm_iter` when a deadline stopped them).
    pub iterations: usize,
    /// A deadline stopped the ADMM loop early: the plan is the best iterate so far.
    pub over_budget: bool,
    /// Per ADMM iteration: max over stages of |min(λ, E x + F λ + H u + c)| of the QP's z.
    pub violation_z: Vec<f64>,
    /// The same of the projection δ (its λ against the η its x, λ, u imply).
    pub violation_delta: Vec<f64>,
    /// How the solve ended.
    pub status: C3Status,
}

/// How a solve ended (a failed QP is an error, never a status with a stale plan).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum C3Status {
    /// Every ADMM iteration and the final QP ran.
    #[default]
    Solved,
    /// A deadline stopped the iterations: the plan is the best iterate so far.
    OverBudget,
}

impl C3Status {
    /// The name used in JSON output.
    pub fn name(self) -> &'static str {
        match self {
            C3Status::Solved => "solved",
            C3Status::OverBudget => "over_budget",
        }
    }
}

/// A C3+ controller for one problem.
pub struct C3Plus {
    /// The system, in the problem's units.
    pub lcs: Lcs,
    /// The system the iterations run on: `lcs` in λ/s (the same as `lcs` without scaling).
    scaled: Lcs,
    /// s (1 without scaling).
    scale: f64,
    /// The cost.
    pub cost: Cost,
    /// Bounds.
    pub bounds: Bounds,
    /// G diagonal over one stage's z = [x; λ; u; η].
    pub g: DVector<f64>,
    /// U diagonal over the same.
    pub u_weight: DVector<f64>,
    /// Settings.
    pub settings: C3Settings,
    delta: Vec<DVector<f64>>,
    w: Vec<DVector<f64>>,
    /// The Riccati path's buffers, kept between QPs and solves.
    riccati: Option<RiccatiWorkspace>,
    /// The last QP's solution (either path writes it).
    last_qp: QpSolution,
    /// δ − w per stage, the QP's consensus target.
    target: Vec<DVector<f64>>,
}

/// The plan of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct C3Plan {
    /// Stage vectors z_k = [x_k; λ_k; u_k; η_k] of the final QP.
    pub z: Vec<DVector<f64>>,
    /// x_N.
    pub x_terminal: DVector<f64>,
    /// The input to apply (within bounds).
    pub u0: DVector<f64>,
    /// Statistics.
    pub stats: C3Stats,
}

impl C3Plus {
    /// A controller; `g` and `u_weight` are diagonals over [x; λ; u; η].
    pub fn new(
        lcs: Lcs,
        cost: Cost,
        bounds: Bounds,
        g: DVector<f64>,
        u_weight: DVector<f64>,
        settings: C3Settings,
    ) -> Self {
        let nz = lcs.nx() + 2 * lcs.nlambda() + lcs.nu();
        let big_n = lcs.horizon();
        let (scaled, scale) = scaled(&lcs, settings.scale_lcs);
        C3Plus {
            scaled,
            scale,
            lcs,
            cost,
            bounds,
            g,
            u_weight,
            settings,
            delta: vec![DVector::zeros(nz); big_n],
            w: vec![DVector::zeros(nz); big_n],
            riccati: None,
            last_qp: QpSolution {
                stages: Vec::new(),
                x_terminal: DVector::zeros(0),
            },
            target: vec![DVector::zeros(nz); big_n],
        }
    }

    fn layout(&self) -> (usize, usize, usize) {
        (self.lcs.nx(), self.lcs.nlambda(), self.lcs.nu())
    }

    /// The projection of stage `k`'s vector v = z + w, by the configured method.
    pub fn project_stage(&self, k: usize, v: &DVector<f64>) -> Result<DVector<f64>, MiqpError> {
        match self.settings.projection {
            Projection::C3Plus => Ok(self.project(v)),
            Projection::Miqp => {
                let (n, m, p) = self.layout();
                let head = v.rows(0, n + m + p).clone_owned();
                let weights = self.u_weight.rows(0, n + m + p).clone_owned();
                let st = self.scaled.stage(k);
                let d = project_miqp(st, &head, &weights)?;
                let eta =
                    &st.e * d.rows(0, n) + &st.f * d.rows(n, m) + &st.h * d.rows(n + m, p) + &st.c;
                let mut out = v.clone();
                out.rows_mut(0, n + m + p).copy_from(&d);
                out.rows_mut(n + m + p, m).copy_from(&eta);
                Ok(out)
            }
        }
    }

    /// The closed-form C3+ projection of one stage vector.
    pub fn project(&self, v: &DVector<f64>) -> DVector<f64> {
        let (n, m, p) = self.layout();
        let mut out = v.clone();
        for j in 0..m {
            let (li, ei) = (n + j, n + m + p + j);
            let (lam, eta) = (v[li], v[ei]);
            if eta * self.u_weight[ei].sqrt() > lam * self.u_weight[li].sqrt() {
                out[li] = 0.0;
                out[ei] = eta.max(0.0);
            } else {
                out[ei] = 0.0;
                out[li] = lam.max(0.0);
            }
        }
        clip(&mut out, n + m, p, &self.bounds.u_min, &self.bounds.u_max);
        clip(&mut out, 0, n, &self.bounds.x_min, &self.bounds.x_max);
        out
    }

    /// Replaces the system (a new linearisation), keeping the warm start when `keep_warm`
    /// and the sizes agree (the caller knows whether λ still means the same contacts).
    /// Buffers of an unchanged size are reused.
    pub fn replace_lcs(&mut self, lcs: Lcs, keep_warm: bool) {
        let same = lcs.nx() == self.lcs.nx()
            && lcs.nlambda() == self.lcs.nlambda()
            && lcs.nu() == self.lcs.nu()
            && lcs.horizon() == self.lcs.horizon();
        (self.scaled, self.scale) = scaled(&lcs, self.settings.scale_lcs);
        self.lcs = lcs;
        if !same {
            let nz = self.lcs.nx() + 2 * self.lcs.nlambda() + self.lcs.nu();
            let big_n = self.lcs.horizon();
            self.delta = vec![DVector::zeros(nz); big_n];
            self.w = vec![DVector::zeros(nz); big_n];
            self.target = vec![DVector::zeros(nz); big_n];
        } else if !keep_warm {
            self.delta.iter_mut().for_each(|d| d.fill(0.0));
        }
    }

    /// Sets δ, the consensus the next solve's first QP is drawn to (in the problem's units;
    /// one vector per stage over z = [x; λ; u; η]), as a warm start. Ignored unless
    /// `settings.warm_start`.
    pub fn warm_start_from(&mut self, delta: &[DVector<f64>]) {
        let (n, m, p) = self.layout();
        for (d, src) in self.delta.iter_mut().zip(delta) {
            d.copy_from(src);
            let inv = 1.0 / self.scale;
            d.rows_mut(n, m).scale_mut(inv);
            d.rows_mut(n + m + p, m).scale_mut(inv);
        }
    }

    /// δ of the last solve, shifted by one stage when warm starting (the next solve's start),
    /// in the problem's units.
    pub fn consensus(&self) -> Vec<DVector<f64>> {
        let (n, m, p) = self.layout();
        self.delta
            .iter()
            .map(|d| {
                let mut d = d.clone();
                d.rows_mut(n, m).scale_mut(self.scale);
                d.rows_mut(n + m + p, m).scale_mut(self.scale);
                d
            })
            .collect()
    }

    /// The λ scale s the iterations run with (1 without `scale_lcs`).
    pub fn lambda_scale(&self) -> f64 {
        self.scale
    }

    /// One solve from `x0`.
    pub fn solve(&mut self, x0: &DVector<f64>) -> Result<C3Plan, QpError> {
        self.solve_until(x0, None)
    }

    /// One solve from `x0` that stops iterating when the next ADMM iteration and the final QP
    /// would end after `deadline` (at least one iteration always runs); the plan is then the
    /// best iterate so far and `stats.over_budget` says so.
    pub fn solve_until(
        &mut self,
        x0: &DVector<f64>,
        deadline: Option<Instant>,
    ) -> Result<C3Plan, QpError> {
        let start = Instant::now();
        let big_n = self.lcs.horizon();
        for k in 0..big_n {
            if !self.settings.warm_start {
                self.delta[k].fill(0.0);
            }
            self.w[k].fill(0.0);
        }
        let mut g: Vec<DVector<f64>> = vec![self.g.clone(); big_n];
        let mut stats = C3Stats {
            primal: Vec::new(),
            dual: Vec::new(),
            qp_time: Duration::ZERO,
            projection_time: Duration::ZERO,
            total: Duration::ZERO,
            clipped: false,
            regularised_qps: 0,
            low_rank_qps: 0,
            qp: None,
            iterations: 0,
            over_budget: false,
            violation_z: Vec::new(),
            violation_delta: Vec::new(),
            status: C3Status::Solved,
        };
        let bounded = self.bounds != Bounds::default();
        let path = if bounded {
            QpPath::Clarabel
        } else {
            self.settings.qp
        };
        stats.qp = Some(path);
        let invariant = path == QpPath::Riccati && self.lcs.is_time_invariant();
        let mut slowest = Duration::ZERO;
        for i in 0..self.settings.admm_iter {
            let iteration_start = Instant::now();
            if i > 0
                && let Some(deadline) = deadline
                && iteration_start + slowest * 2 > deadline
            {
                stats.over_budget = true;
                stats.status = C3Status::OverBudget;
                break;
            }
            self.fill_target();
            let t = Instant::now();
            self.qp(path, invariant, x0, &g, &mut stats)?;
            stats.qp_time += t.elapsed();
            let t = Instant::now();
            let (mut primal, mut dual): (f64, f64) = (0.0, 0.0);
            let (mut vz, mut vd): (f64, f64) = (0.0, 0.0);
            for k in 0..big_n {
                let zk = &self.last_qp.stages[k];
                vz = vz.max(self.scaled_violation(k, zk));
                let new_delta = self
                    .project_stage(k, &(zk + &self.w[k]))
                    .map_err(|e| QpError {
                        status: e.to_string(),
                    })?;
                dual = dual.max((&new_delta - &self.delta[k]).amax());
                vd = vd.max(self.scaled_violation(k, &new_delta));
                self.delta[k] = new_delta;
                let r = zk - &self.delta[k];
                primal = primal.max(r.amax());
                self.w[k] = (&self.w[k] + r) / self.settings.rho_scale;
            }
            for gk in &mut g {
                *gk *= self.settings.rho_scale;
            }
            stats.projection_time += t.elapsed();
            stats.primal.push(primal);
            stats.dual.push(dual);
            stats.violation_z.push(vz);
            stats.violation_delta.push(vd);
            stats.iterations += 1;
            slowest = slowest.max(iteration_start.elapsed());
        }
        // The final QP is drawn to δ itself (the reference's final solve), not δ − w.
        for (t, d) in self.target.iter_mut().zip(&self.delta) {
            t.copy_from(d);
        }
        let t = Instant::now();
        self.qp(path, invariant, x0, &g, &mut stats)?;
        stats.qp_time += t.elapsed();
        let mut z = self.last_qp.stages.clone();
        {
            let (n, m, p) = self.layout();
            for zk in &mut z {
                zk.rows_mut(n, m).scale_mut(self.scale);
                zk.rows_mut(n + m + p, m).scale_mut(self.scale);
            }
        }
        for v in stats
            .violation_z
            .iter_mut()
            .chain(&mut stats.violation_delta)
        {
            *v *= self.scale;
        }
        let x_terminal = self.last_qp.x_terminal.clone();
        let (n, m, p) = self.layout();
        let mut u0 = z[0].rows(n + m, p).clone_owned();
        let before = u0.clone();
        clip(&mut u0, 0, p, &self.bounds.u_min, &self.bounds.u_max);
        stats.clipped = u0 != before;
        if self.settings.warm_start {
            // Shift by one stage for the next solve (the last stage repeats).
            self.delta.rotate_left(1);
            self.w.rotate_left(1);
            if big_n > 1 {
                self.delta[big_n - 1] = self.delta[big_n - 2].clone();
                self.w[big_n - 1] = self.w[big_n - 2].clone();
            }
        }
        stats.total = start.elapsed();
        Ok(C3Plan {
            z,
            x_terminal,
            u0,
            stats,
        })
    }

    /// target_k = δ_k − w_k, in place.
    fn fill_target(&mut self) {
        for ((t, d), w) in self.target.iter_mut().zip(&self.delta).zip(&self.w) {
            t.copy_from(d);
            *t -= w;
        }
    }

    /// One QP into `last_qp` (target: `self.target`).
    fn qp(
        &mut self,
        path: QpPath,
        invariant: bool,
        x0: &DVector<f64>,
        g: &[DVector<f64>],
        stats: &mut C3Stats,
    ) -> Result<(), QpError> {
        match path {
            QpPath::Clarabel => {
                self.last_qp =
                    solve_qp(&self.scaled, &self.cost, &self.bounds, x0, g, &self.target)?;
            }
            QpPath::Riccati => {
                let (n, m, p, big_n) = (
                    self.lcs.nx(),
                    self.lcs.nlambda(),
                    self.lcs.nu(),
                    self.lcs.horizon(),
                );
                let (linalg, stage_solve) = (self.settings.linalg, self.settings.stage_solve);
                if !self.riccati.as_ref().is_some_and(|ws| {
                    ws.fits(n, m, p, big_n)
                        && ws.linalg() == linalg
                        && ws.stage_solve() == stage_solve
                }) {
                    let ws = RiccatiWorkspace::new(n, m, p, big_n)
                        .with_linalg(linalg)
                        .with_stage_solve(stage_solve);
                    self.last_qp = ws.solution();
                    self.riccati = Some(ws);
                }
                if self.last_qp.stages.len() != big_n
                    || self.last_qp.x_terminal.len() != n
                    || self.last_qp.stages[0].len() != n + 2 * m + p
                {
                    self.last_qp = self.riccati.as_ref().expect("set above").solution();
                }
                let ws = self.riccati.as_mut().expect("set above");
                let report = ws.solve_known(
                    &self.scaled,
                    invariant,
                    &self.cost,
                    x0,
                    g,
                    &self.target,
                    &mut self.last_qp,
                )?;
                stats.regularised_qps += usize::from(report.regularised_stages > 0);
                stats.low_rank_qps += usize::from(report.low_rank.is_some());
            }
        }
        Ok(())
    }

    /// max_j |min(λ_j, (E x + F λ + H u + c)_j)| of a stage vector (stage `k`, the
    /// problem's units, as a returned plan is).
    pub fn complementarity_violation(&self, k: usize, z: &DVector<f64>) -> f64 {
        violation(self.lcs.stage(k), self.layout(), z)
    }

    /// The same of a vector of the scaled system (the iterations' own).
    fn scaled_violation(&self, k: usize, z: &DVector<f64>) -> f64 {
        violation(self.scaled.stage(k), self.layout(), z)
    }
}

/// The system the iterations run on and its λ scale.
fn scaled(lcs: &Lcs, on: bool) -> (Lcs, f64) {
    let mut s = lcs.clone();
    let scale = if on { s.scale_lambda() } else { 1.0 };
    (s, scale)
}

/// max_j |min(λ_j, (E x + F λ + H u + c)_j)| of stage vector `z` of `st`.
fn violation(st: &crate::lcs::Stage, (n, m, p): (usize, usize, usize), z: &DVector<f64>) -> f64 {
    {
        let x = z.rows(0, n);
        let lam = z.rows(n, m);
        let u = z.rows(n + m, p);
        let w = &st.e * x + &st.f * lam + &st.h * u + &st.c;
        (0..m).map(|j| lam[j].min(w[j]).abs()).fold(0.0, f64::max)
    }
}

fn clip(
    v: &mut DVector<f64>,
    offset: usize,
    len: usize,
    lo: &Option<DVector<f64>>,
    hi: &Option<DVector<f64>>,
) {
    for i in 0..len {
        if let Some(lo) = lo {
            v[offset + i] = v[offset + i].max(lo[i]);
        }
        if let Some(hi) = hi {
            v[offset + i] = v[offset + i].min(hi[i]);
        }
    }
}
