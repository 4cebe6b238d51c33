//! Lexicographic Lemke on the tableau `B⁻¹ [I | −M | −e | q]`.
//!
//! Variables are numbered w₀…wₙ₋₁ (0..n), z₀…zₙ₋₁ (n..2n) and the artificial z₀ (2n). The
//! ratio test breaks ties lexicographically on the rows of B⁻¹ (the tableau's w columns),
//! which rules out cycling, and lets the artificial variable leave first when it is among
//! the tied rows (the solution is then reached one pivot earlier, and degenerate problems
//! such as Siconos' CPS_5 need it). Pivot tolerances scale with ‖M‖∞.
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
}

/// Tableau workspace.
pub struct Lemke {
    capacity: usize,
    t: Vec<f64>,
    b: Vec<f64>,
    basis: Vec<usize>,
    ties: Vec<usize>,
    prow: Vec<f64>,
    lu: Vec<f64>,
    lu_piv: Vec<usize>,
    column: Vec<f64>,
    /// Recompute the tableau from the basis with an LU every this many pivots (None: never).
    /// Explicit tableau updates accumulate rounding over long pivot paths; refactoring keeps
    /// the path exact to working precision at O(n³) per refactorisation.
    pub refactor_every: Option<usize>,
    /// Pivots of the last run.
    pub pivots: usize,
}

impl Lemke {
    /// A workspace for problems up to `capacity`.
    pub fn with_capacity(capacity: usize) -> Self {
        Lemke {
            capacity,
            t: vec![0.0; capacity * (2 * capacity + 1)],
            b: vec![0.0; capacity],
            basis: vec![0; capacity],
            ties: Vec::with_capacity(capacity),
            prow: vec![0.0; 2 * capacity + 1],
            lu: vec![0.0; capacity * capacity],
            lu_piv: vec![0; capacity],
            column: vec![0.0; capacity],
            refactor_every: None,
            pivots: 0,
        }
    }

    /// Capacity in n.
    pub fn capacity(&self) -> usize {
        self.capacity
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
        let width = 2 * n + 1;
        let art = 2 * n;
        let m_norm = (0..n)
            .map(|i| m[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>())
            .fold(1.0f64, f64::max);
        let piv_tol = (n as f64 * 10.0 * f64::EPSILON * m_norm).max(1e-300);
        let q_norm = q[..n].iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let b_tol = n as f64 * 10.0 * f64::EPSILON * q_norm;
        // Tableau [I | -M | -e], rhs q.
        for i in 0..n {
            let row = &mut self.t[i * width..(i + 1) * width];
            row.fill(0.0);
            row[i] = 1.0;
            for j in 0..n {
                row[n + j] = -m[i * n + j];
            }
            row[art] = -cover[i];
            self.b[i] = q[i];
            self.basis[i] = i;
        }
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
        let mut entering = art;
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
            if self
                .refactor_every
                .is_some_and(|k| self.pivots.is_multiple_of(k))
            {
                self.refactor(n, m, q, cover);
            }
            match self.ratio_test(n, entering, piv_tol, b_tol) {
                Some(row) => r = row,
                None => return LemkeEnd::Ray,
            }
        }
    }

    fn pivot(&mut self, n: usize, r: usize, col: usize) {
        let width = 2 * n + 1;
        let inv = 1.0 / self.t[r * width + col];
        for v in &mut self.t[r * width..(r + 1) * width] {
            *v *= inv;
        }
        self.b[r] *= inv;
        self.t[r * width + col] = 1.0;
        self.prow[..width].copy_from_slice(&self.t[r * width..(r + 1) * width]);
        let br = self.b[r];
        for i in (0..n).filter(|&i| i != r) {
            let row = &mut self.t[i * width..(i + 1) * width];
            let f = row[col];
            if f != 0.0 {
                for (x, y) in row.iter_mut().zip(&self.prow[..width]) {
                    *x -= f * y;
                }
                row[col] = 0.0;
                self.b[i] -= f * br;
            }
        }
        self.basis[r] = col;
    }

    /// Rebuilds T = B⁻¹[I | −M | −e] and b = B⁻¹q from the current basis (columns of
    /// [I | −M | −e]) with an LU of B. Keeps the old tableau if B is singular.
    fn refactor(&mut self, n: usize, m: &[f64], q: &[f64], cover: &[f64]) {
        let width = 2 * n + 1;
        let col_of = |var: usize, row: usize| -> f64 {
            if var < n {
                if row == var { 1.0 } else { 0.0 }
            } else if var < 2 * n {
                -m[row * n + (var - n)]
            } else {
                -cover[row]
            }
        };
        for row in 0..n {
            for r in 0..n {
                self.lu[row * n + r] = col_of(self.basis[r], row);
            }
        }
        if crate::lu::factor(&mut self.lu[..n * n], n, &mut self.lu_piv[..n]).is_err() {
            return;
        }
        for var in 0..width {
            for row in 0..n {
                self.column[row] = col_of(var, row);
            }
            crate::lu::solve(
                &self.lu[..n * n],
                n,
                &self.lu_piv[..n],
                &mut self.column[..n],
            );
            for row in 0..n {
                self.t[row * width + var] = self.column[row];
            }
        }
        self.column[..n].copy_from_slice(&q[..n]);
        crate::lu::solve(
            &self.lu[..n * n],
            n,
            &self.lu_piv[..n],
            &mut self.column[..n],
        );
        self.b[..n].copy_from_slice(&self.column[..n]);
    }

    /// Leaving row for `entering`, or None on ray termination.
    fn ratio_test(&mut self, n: usize, entering: usize, piv_tol: f64, b_tol: f64) -> Option<usize> {
        let width = 2 * n + 1;
        let art = 2 * n;
        let mut theta = f64::INFINITY;
        for i in 0..n {
            let d = self.t[i * width + entering];
            if d > piv_tol {
                theta = theta.min(self.b[i].max(0.0) / d);
            }
        }
        if !theta.is_finite() {
            if std::env::var_os("KNEAD_LEMKE_DEBUG").is_some() {
                let dmax = (0..n)
                    .map(|i| self.t[i * width + entering])
                    .fold(f64::MIN, f64::max);
                eprintln!("ray: entering {entering}, max d {dmax:e}, tol {piv_tol:e}");
            }
            return None;
        }
        // Rows whose ratio equals θ up to rounding of b (b_i − θ d_i within b_tol) tie.
        self.ties.clear();
        for i in 0..n {
            let d = self.t[i * width + entering];
            if d > piv_tol && self.b[i].max(0.0) - theta * d <= b_tol {
                self.ties.push(i);
            }
        }
        if let Some(&i) = self.ties.iter().find(|&&i| self.basis[i] == art) {
            return Some(i);
        }
        // Lexicographic minimum of (B⁻¹ row i) / d_i over the tied rows.
        let mut k = 0;
        while self.ties.len() > 1 && k < n {
            let value = |i: usize| self.t[i * width + k] / self.t[i * width + entering];
            let best = self
                .ties
                .iter()
                .map(|&i| value(i))
                .fold(f64::INFINITY, f64::min);
            let scale = 1e-12 * best.abs().max(1e-12);
            let t = &self.t;
            self.ties
                .retain(|&i| t[i * width + k] / t[i * width + entering] <= best + scale);
            k += 1;
        }
        self.ties.first().copied()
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
