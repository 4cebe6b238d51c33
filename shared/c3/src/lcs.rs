//! Linear complementarity systems (paper eq. 10), possibly time varying:
//! x_{k+1} = A_k x_k + B_k u_k + D_k λ_k + d_k, 0 ≤ λ_k ⊥ E_k x_k + F_k λ_k + H_k u_k + c_k ≥ 0.

use knead_lcp::{LcpSettings, LcpSolver, LcpStatus};
use nalgebra::{DMatrix, DVector};

/// One stage's matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    /// n × n.
    pub a: DMatrix<f64>,
    /// n × k.
    pub b: DMatrix<f64>,
    /// n × m.
    pub d: DMatrix<f64>,
    /// n.
    pub d0: DVector<f64>,
    /// m × n.
    pub e: DMatrix<f64>,
    /// m × m.
    pub f: DMatrix<f64>,
    /// m × k.
    pub h: DMatrix<f64>,
    /// m.
    pub c: DVector<f64>,
}

impl Stage {
    /// State dimension.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }

    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }

    /// Complementarity dimension.
    pub fn nlambda(&self) -> usize {
        self.d.ncols()
    }
}

/// A shape or value problem of an LCS.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LcsError {
    /// A matrix has the wrong shape.
    #[error("stage {stage}: {name} is {rows}×{cols}, expected {er}×{ec}")]
    Shape {
        /// Stage.
        stage: usize,
        /// Matrix name.
        name: &'static str,
        /// Actual rows.
        rows: usize,
        /// Actual columns.
        cols: usize,
        /// Expected rows.
        er: usize,
        /// Expected columns.
        ec: usize,
    },
    /// A NaN or infinite entry.
    #[error("stage {stage}: {name} has a non-finite entry")]
    NonFinite {
        /// Stage.
        stage: usize,
        /// Matrix name.
        name: &'static str,
    },
    /// No stages.
    #[error("an LCS needs at least one stage")]
    Empty,
}

/// A time-varying LCS over N stages (a time-invariant one repeats one stage).
#[derive(Debug, Clone, PartialEq)]
pub struct Lcs {
    /// Stages 0..N.
    pub stages: Vec<Stage>,
    /// Time step (s).
    pub dt: f64,
}

impl Lcs {
    /// Validates shapes (all stages alike) and finiteness.
    pub fn new(stages: Vec<Stage>, dt: f64) -> Result<Lcs, LcsError> {
        let first = stages.first().ok_or(LcsError::Empty)?;
        let (n, k, m) = (first.a.nrows(), first.b.ncols(), first.d.ncols());
        for (i, s) in stages.iter().enumerate() {
            let check = |name: &'static str, mat: &DMatrix<f64>, er: usize, ec: usize| {
                if mat.nrows() != er || mat.ncols() != ec {
                    return Err(LcsError::Shape {
                        stage: i,
                        name,
                        rows: mat.nrows(),
                        cols: mat.ncols(),
                        er,
                        ec,
                    });
                }
                if mat.iter().any(|v| !v.is_finite()) {
                    return Err(LcsError::NonFinite { stage: i, name });
                }
                Ok(())
            };
            check("A", &s.a, n, n)?;
            check("B", &s.b, n, k)?;
            check("D", &s.d, n, m)?;
            check("E", &s.e, m, n)?;
            check("F", &s.f, m, m)?;
            check("H", &s.h, m, k)?;
            let vcheck = |name: &'static str, v: &DVector<f64>, len: usize| {
                if v.len() != len {
                    return Err(LcsError::Shape {
                        stage: i,
                        name,
                        rows: v.len(),
                        cols: 1,
                        er: len,
                        ec: 1,
                    });
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(LcsError::NonFinite { stage: i, name });
                }
                Ok(())
            };
            vcheck("d", &s.d0, n)?;
            vcheck("c", &s.c, m)?;
        }
        Ok(Lcs { stages, dt })
    }

    /// State dimension.
    pub fn nx(&self) -> usize {
        self.stages[0].a.nrows()
    }

    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.stages[0].b.ncols()
    }

    /// Complementarity dimension.
    pub fn nlambda(&self) -> usize {
        self.stages[0].d.ncols()
    }

    /// The same matrices at every stage (compared entry by entry: cheap beside a QP).
    pub fn is_time_invariant(&self) -> bool {
        self.stages.windows(2).all(|w| w[0] == w[1])
    }

    /// Horizon.
    pub fn horizon(&self) -> usize {
        self.stages.len()
    }

    /// Stage k (the last stage repeats beyond the horizon).
    pub fn stage(&self, k: usize) -> &Stage {
        &self.stages[k.min(self.stages.len() - 1)]
    }

    /// Rescales λ for conditioning: with s = ‖A‖_F/‖D‖_F, D ← sD, E ← E/s, H ← H/s, c ← c/s
    /// (F unchanged), i.e. the system in λ̃ = λ/s. Returns s: multiply λ̃ by s to undo.
    pub fn scale_lambda(&mut self) -> f64 {
        let s0 = &self.stages[0];
        let (na, nd) = (s0.a.norm(), s0.d.norm());
        let s = if nd > 0.0 && na > 0.0 { na / nd } else { 1.0 };
        for st in &mut self.stages {
            st.d *= s;
            st.e /= s;
            st.h /= s;
            st.c /= s;
        }
        s
    }

    /// One step of stage `k` from (x, u) with λ from the LCP (Lemke); None if the LCP has no
    /// verified solution. Allocates a solver per call: repeated steps use [`LcsStepper`].
    pub fn simulate(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        LcsStepper::new(self.nlambda())?.step(self, k, x, u)
    }
}

/// [`Lcs::simulate`] with its LCP solver and buffers kept between steps, so a rollout
/// allocates nothing per step but the returned vectors (0.89–0.92× the time on the flatten scene's
/// LCS in `knead bench c3`, key `rollout`). Lemke starts from scratch at every step: a start
/// from C3+'s planned λ was tried and was 1.14–1.29× slower than none (its active set is a poor
/// guess after three ADMM iterations).
pub struct LcsStepper {
    m: usize,
    solver: LcpSolver,
    mm: Vec<f64>,
}

impl std::fmt::Debug for LcsStepper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LcsStepper").field("m", &self.m).finish()
    }
}

impl LcsStepper {
    /// A stepper for LCSs with `m` complementarity pairs (None if the solver cannot be made).
    pub fn new(m: usize) -> Option<LcsStepper> {
        Some(LcsStepper {
            m,
            solver: LcpSolver::new(m.max(1), LcpSettings::default()).ok()?,
            mm: vec![0.0; m * m],
        })
    }

    /// The number of complementarity pairs it is sized for.
    pub fn nlambda(&self) -> usize {
        self.m
    }

    /// One step of stage `k` of `lcs` (with the stepper's m pairs) from (x, u): the next state
    /// and λ. None if the LCP has no verified solution or `lcs` has another m.
    pub fn step(
        &mut self,
        lcs: &Lcs,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        let st = lcs.stage(k);
        let m = lcs.nlambda();
        if m != self.m {
            return None;
        }
        let lambda = if m == 0 {
            DVector::zeros(0)
        } else {
            let q = &st.e * x + &st.h * u + &st.c;
            for i in 0..m {
                for j in 0..m {
                    self.mm[i * m + j] = st.f[(i, j)];
                }
            }
            let report = self
                .solver
                .solve_raw(m, &self.mm, q.as_slice(), None)
                .ok()?;
            if report.status != LcpStatus::Solved {
                return None;
            }
            DVector::from_column_slice(self.solver.z())
        };
        let next = &st.a * x + &st.b * u + &st.d * &lambda + &st.d0;
        Some((next, lambda))
    }
}
