//! Lexicographic Lemke, revised: the basis inverse is kept in product form.
//!
//! Variables are numbered w₀…wₙ₋₁ (0..n), z₀…zₙ₋₁ (n..2n) and the artificial z₀ (2n); their
//! columns are those of A = [I | −M | −e]. Instead of updating the whole tableau B⁻¹A at
//! every pivot (n² entries, memory-bound), the workspace keeps B⁻¹ as a base factor (the
//! identity at the start, an LU after a refactorisation) followed by one eta column per
//! pivot, and computes only what a pivot needs: the entering column B⁻¹a (FTRAN: the base
//! solve, then one axpy per eta) and the right-hand side B⁻¹q (updated per pivot). A run of
//! k pivots costs O(n·k²/2) instead of O(n²·k) — the dough cube's step LCP (n = 150, ~90
//! pivots) takes a quarter of the tableau's time. After 2n etas (or every
//! [`Lemke::refactor_every`] pivots) the basis is refactored with an LU and the etas dropped,
//! so long pivot paths stay O(n²) per pivot and rounding does not accumulate.
//!
//! The ratio test breaks ties lexicographically on the rows of B⁻¹ (column k of B⁻¹ is the
//! FTRAN of e_k, computed only while ties remain), which rules out cycling, and lets the
//! artificial variable leave first when it is among the tied rows (the solution is then
//! reached one pivot earlier, and degenerate problems such as Siconos' CPS_5 need it). Pivot
//! tolerances scale with ‖M‖∞.
//!
//! The workspace is sized once ([`Lemke::with_capacity`]); a solve allocates nothing.

/// How a Lemke run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LemkeEnd {
    /// The artificial variable left the basis: the basis is complementary.
    Complementary,
    /// No entry of the entering column is positive: ray termination.
    Ray,
    /// The pivot cap was reached.
    Cap,
    /// Refactoring found the basis singular to working precision (rounding along the path);
    /// the run stops where it is.
    Singular,
}

/// Tableau workspace.
pub struct Lemke {
    capacity: usize,
    /// Variable basic in each row.
    basis: Vec<usize>,
    /// B⁻¹q.
    b: Vec<f64>,
    /// Mᵀ, row-major (column j of M is row j here), so columns of A read contiguously.
    mt: Vec<f64>,
    /// Whether the base factor is the LU in `lu` (of the basis at the last refactorisation)
    /// rather than the identity.
    base_lu: bool,
    lu: Vec<f64>,
    lu_piv: Vec<usize>,
    /// Eta columns (each the FTRAN'd entering column of one pivot), `capacity` apart.
    etas: Vec<f64>,
    eta_rows: Vec<usize>,
    eta_count: usize,
    /// The entering column B⁻¹a.
    d: Vec<f64>,
    /// Scratch column (lexicographic ties, refactorisation).
    column: Vec<f64>,
    ties: Vec<usize>,
    kernel: AxpyKernel,
    /// Refactor the basis with an LU every this many pivots (None: only when the eta file is
    /// full). Long pivot paths through degenerate problems stray when rounding accumulates;
    /// refactoring keeps them exact to working precision at O(n³) per refactorisation.
    pub refactor_every: Option<usize>,
    /// Pivots of the last run.
    pub pivots: usize,
}

impl Lemke {
    /// A workspace for problems up to `capacity`.
    pub fn with_capacity(capacity: usize) -> Self {
        let eta_cap = 2 * capacity.max(8);
        Lemke {
            capacity,
            basis: vec![0; capacity],
            b: vec![0.0; capacity],
            mt: vec![0.0; capacity * capacity],
            base_lu: false,
            lu: vec![0.0; capacity * capacity],
            lu_piv: vec![0; capacity],
            etas: vec![0.0; eta_cap * capacity],
            eta_rows: vec![0; eta_cap],
            eta_count: 0,
            d: vec![0.0; capacity],
            column: vec![0.0; capacity],
            ties: Vec::with_capacity(capacity),
            kernel: AxpyKernel::detect(),
            refactor_every: None,
            pivots: 0,
        }
    }

    /// Capacity in n.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Runs the pivots' vector updates on `kernel` (one this CPU runs: checked, it panics
    /// otherwise, since the kernel's target-feature code must never run without its feature).
    pub fn set_kernel(&mut self, kernel: AxpyKernel) {
        assert!(
            kernel.runs_here(),
            "this CPU cannot run the {kernel:?} kernel"
        );
        self.kernel = kernel;
    }

    /// Runs Lemke on `m` (row-major n × n), `q`, covering vector `cover` (> 0), at most
    /// `max_pivots` pivots. On [`LemkeEnd::Complementary`], [`Lemke::z_basic`] gives the basis.
    pub fn run(
        &mut self,
        n: usize,
        m: &[f64],
        q: &[f64],
        cover: &[f64],
        max_pivots: usize,
    ) -> LemkeEnd {
        assert!(n <= self.capacity, "Lemke workspace too small");
        self.pivots = 0;
        let art = 2 * n;
        let m_norm = (0..n)
            .map(|i| m[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>())
            .fold(1.0f64, f64::max);
        let piv_tol = (n as f64 * 10.0 * f64::EPSILON * m_norm).max(1e-300);
        let q_norm = q[..n].iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let b_tol = n as f64 * 10.0 * f64::EPSILON * q_norm;
        // Basis w (B = I), rhs q.
        self.base_lu = false;
        self.eta_count = 0;
        for i in 0..n {
            self.basis[i] = i;
        }
        self.b[..n].copy_from_slice(&q[..n]);
        // q ≥ 0: z = 0 solves it. Otherwise the artificial variable enters and the row with
        // the most negative q_i/e_i leaves; ties go to the largest index, as the
        // lexicographic perturbation q + (ε, ε², …, εⁿ) decides.
        let mut r = match (0..n).filter(|&i| q[i] < 0.0).max_by(|&a, &b| {
            (-q[a] / cover[a])
                .total_cmp(&(-q[b] / cover[b]))
                .then(a.cmp(&b))
        }) {
            None => return LemkeEnd::Complementary,
            Some(r) => r,
        };
        for j in 0..n {
            for i in 0..n {
                self.mt[j * n + i] = m[i * n + j];
            }
        }
        let mut entering = art;
        self.ftran_column(n, entering, cover);
        loop {
            let leaving = self.basis[r];
            self.pivot(n, r, entering);
            self.pivots += 1;
            if leaving == art {
                return LemkeEnd::Complementary;
            }
            entering = if leaving < n {
                leaving + n
            } else {
                leaving - n
            };
            if self.pivots >= max_pivots {
                return LemkeEnd::Cap;
            }
            let scheduled = self
                .refactor_every
                .is_some_and(|k| self.pivots.is_multiple_of(k));
            if (scheduled || self.eta_count == self.eta_rows.len()) && !self.refactor(n, q, cover) {
                return LemkeEnd::Singular;
            }
            self.ftran_column(n, entering, cover);
            match self.ratio_test(n, piv_tol, b_tol) {
                Some(row) => r = row,
                None => return LemkeEnd::Ray,
            }
        }
    }

    /// Writes column `var` of A = [I | −M | −e] into `out`.
    fn a_column(&self, n: usize, var: usize, cover: &[f64], out: &mut [f64]) {
        if var < n {
            out[..n].fill(0.0);
            out[var] = 1.0;
        } else if var < 2 * n {
            let j = var - n;
            for (o, v) in out[..n].iter_mut().zip(&self.mt[j * n..(j + 1) * n]) {
                *o = -v;
            }
        } else {
            for (o, c) in out[..n].iter_mut().zip(cover) {
                *o = -c;
            }
        }
    }

    /// d = B⁻¹ a_var.
    fn ftran_column(&mut self, n: usize, var: usize, cover: &[f64]) {
        let mut d = std::mem::take(&mut self.d);
        self.a_column(n, var, cover, &mut d);
        self.ftran(n, &mut d[..n]);
        self.d = d;
    }

    /// x ← B⁻¹ x: the base factor, then every eta in order.
    fn ftran(&self, n: usize, x: &mut [f64]) {
        if self.base_lu {
            crate::lu::solve(&self.lu[..n * n], n, &self.lu_piv[..n], x);
        }
        for k in 0..self.eta_count {
            let eta = &self.etas[k * self.capacity..k * self.capacity + n];
            apply_eta(self.kernel, eta, self.eta_rows[k], x);
        }
    }

    /// Pivots `entering` (its column B⁻¹a in `d`) into row `r`.
    fn pivot(&mut self, n: usize, r: usize, entering: usize) {
        let k = self.eta_count;
        let cap = self.capacity;
        self.etas[k * cap..k * cap + n].copy_from_slice(&self.d[..n]);
        self.eta_rows[k] = r;
        self.eta_count += 1;
        apply_eta(
            self.kernel,
            &self.etas[k * cap..k * cap + n],
            r,
            &mut self.b[..n],
        );
        self.basis[r] = entering;
    }

    /// LU of the current basis as the new base factor, the etas dropped, b = B⁻¹q afresh.
    /// False if the basis is singular to working precision.
    fn refactor(&mut self, n: usize, q: &[f64], cover: &[f64]) -> bool {
        let mut column = std::mem::take(&mut self.column);
        for r in 0..n {
            self.a_column(n, self.basis[r], cover, &mut column);
            for (row, v) in column[..n].iter().enumerate() {
                self.lu[row * n + r] = *v;
            }
        }
        self.column = column;
        if crate::lu::factor(&mut self.lu[..n * n], n, &mut self.lu_piv[..n]).is_err() {
            return false;
        }
        self.base_lu = true;
        self.eta_count = 0;
        self.b[..n].copy_from_slice(&q[..n]);
        crate::lu::solve(&self.lu[..n * n], n, &self.lu_piv[..n], &mut self.b[..n]);
        true
    }

    /// Leaving row for the entering column in `d`, or None on ray termination.
    fn ratio_test(&mut self, n: usize, piv_tol: f64, b_tol: f64) -> Option<usize> {
        let art = 2 * n;
        let d = &self.d[..n];
        let mut theta = f64::INFINITY;
        for (di, bi) in d.iter().zip(&self.b[..n]) {
            if *di > piv_tol {
                theta = theta.min(bi.max(0.0) / di);
            }
        }
        if !theta.is_finite() {
            if std::env::var_os("KNEAD_LEMKE_DEBUG").is_some() {
                let dmax = d.iter().copied().fold(f64::MIN, f64::max);
                eprintln!("ray: max d {dmax:e}, tol {piv_tol:e}");
            }
            return None;
        }
        // Rows whose ratio equals θ up to rounding of b (b_i − θ d_i within b_tol) tie.
        self.ties.clear();
        for (i, (di, bi)) in d.iter().zip(&self.b[..n]).enumerate() {
            if *di > piv_tol && bi.max(0.0) - theta * di <= b_tol {
                self.ties.push(i);
            }
        }
        if let Some(&i) = self.ties.iter().find(|&&i| self.basis[i] == art) {
            return Some(i);
        }
        // Lexicographic minimum of (B⁻¹ row i) / d_i over the tied rows, column by column.
        let mut ties = std::mem::take(&mut self.ties);
        let mut column = std::mem::take(&mut self.column);
        let mut k = 0;
        while ties.len() > 1 && k < n {
            column[..n].fill(0.0);
            column[k] = 1.0;
            self.ftran(n, &mut column[..n]);
            let value = |i: usize| column[i] / self.d[i];
            let best = ties.iter().map(|&i| value(i)).fold(f64::INFINITY, f64::min);
            let scale = 1e-12 * best.abs().max(1e-12);
            ties.retain(|&i| value(i) <= best + scale);
            k += 1;
        }
        let chosen = ties.first().copied();
        self.ties = ties;
        self.column = column;
        chosen
    }

    /// After [`LemkeEnd::Complementary`]: marks which z are basic, and their values in `z`.
    pub fn z_basic(&self, n: usize, basic: &mut [bool], z: &mut [f64]) {
        basic[..n].fill(false);
        z[..n].fill(0.0);
        for r in 0..n {
            let v = self.basis[r];
            if (n..2 * n).contains(&v) {
                basic[v - n] = true;
                z[v - n] = self.b[r].max(0.0);
            }
        }
    }
}

/// x ← E x for the eta of a pivot on row r with entering column `eta` (= B⁻¹a before the
/// pivot): x_r ← x_r / eta_r, then x_i ← x_i − eta_i · x_r for i ≠ r.
#[inline]
fn apply_eta(kernel: AxpyKernel, eta: &[f64], r: usize, x: &mut [f64]) {
    let t = x[r] / eta[r];
    if t != 0.0 {
        kernel.subtract_scaled(x, t, eta);
    }
    x[r] = t;
}

/// `x −= t · y`, compiled for the widest vector unit found (checked once per workspace), or a
/// given one ([`Lemke::set_kernel`], to time AVX2 on an AVX-512 machine). Multiplies and
/// subtracts separately (no fused multiply-add), so every kernel gives the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxpyKernel {
    /// 8 lanes of AVX-512.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// 4 lanes of AVX2.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Whatever the compiler vectorises for the build's baseline.
    Portable,
}

impl AxpyKernel {
    /// Whether this CPU has the kernel's instruction set.
    pub fn runs_here(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            AxpyKernel::Portable => true,
        }
    }

    /// Every kernel this CPU runs, widest first.
    pub fn available() -> Vec<AxpyKernel> {
        [
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx512,
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx2,
            AxpyKernel::Portable,
        ]
        .into_iter()
        .filter(|k| k.runs_here())
        .collect()
    }

    /// `avx512`, `avx2` or `portable`.
    pub fn name(self) -> &'static str {
        match self {
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx512 => "avx512",
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx2 => "avx2",
            AxpyKernel::Portable => "portable",
        }
    }

    /// The widest kernel this CPU runs.
    pub fn detect() -> AxpyKernel {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return AxpyKernel::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return AxpyKernel::Avx2;
            }
        }
        AxpyKernel::Portable
    }

    #[inline]
    fn subtract_scaled(self, x: &mut [f64], t: f64, y: &[f64]) {
        match self {
            // SAFETY: the variant exists only when `detect` found the feature.
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx512 => unsafe { subtract_scaled_avx512(x, t, y) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            AxpyKernel::Avx2 => unsafe { subtract_scaled_avx2(x, t, y) },
            AxpyKernel::Portable => subtract_scaled(x, t, y),
        }
    }
}

#[inline(always)]
fn subtract_scaled(x: &mut [f64], t: f64, y: &[f64]) {
    for (a, b) in x.iter_mut().zip(y) {
        *a -= t * b;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn subtract_scaled_avx512(x: &mut [f64], t: f64, y: &[f64]) {
    subtract_scaled(x, t, y)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn subtract_scaled_avx2(x: &mut [f64], t: f64, y: &[f64]) {
    subtract_scaled(x, t, y)
}
