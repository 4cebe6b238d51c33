//! One time step, paper eqs. (3)–(6): external contacts (EE sphere–vertex, vertex–table with
//! Stewart–Trinkle friction) stacked with the internal plastic joints in one LCP, solved
//! with knead-lcp; springs linearly implicit so the step is stable for any Δt.
//!
//! v' = v* + Ĥ⁻¹ G λ with v* = Ĥ⁻¹ (M v + Δt (f(q) + P u)), q' = q + Δt v', and for every
//! series/hardening joint the slip s' = s + Δt r with r its slider's sliding rate.

use knead_lcp::{LcpReport, LcpSettings, LcpSolver, LcpStatus};
use nalgebra::DVector;

use crate::assembly::{Assembly, AssemblyError};
use crate::world::{ContactSet, State, World};

/// A step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The model could not be assembled.
    #[error(transparent)]
    Assembly(#[from] AssemblyError),
    /// The step's LCP has no verified solution.
    #[error("the step LCP (n = {n}) ended {status} after {pivots} pivots")]
    Lcp {
        /// LCP size.
        n: usize,
        /// Its status.
        status: LcpStatus,
        /// Pivots spent.
        pivots: usize,
    },
    /// An input is NaN or infinite.
    #[error("the EE input force is not finite")]
    NonFiniteInput,
}

/// What a step computed besides the new state.
#[derive(Debug, Clone)]
pub struct StepReport {
    /// The LCP solve.
    pub lcp: LcpReport,
    /// LCP size.
    pub lcp_size: usize,
    /// Impulse per Jacobian column (tangents, normals, plastic joints: σ₊ − σ₋, push > 0).
    pub impulses: Vec<f64>,
    /// Gap of each modelled contact at the start of the step (m).
    pub gaps: Vec<f64>,
    /// The LCP solution z (paper order: λ_t, λ_n, ζ, σ, γ).
    pub z: Vec<f64>,
    /// When the exact LCP could not be processed: the compliance α of the M + αI the step was
    /// solved with instead.
    pub regularisation: Option<f64>,
}

/// Steps a world; keeps the LCP solver and the last basis for warm starts.
pub struct Stepper {
    solver: LcpSolver,
    m: Vec<f64>,
    q: Vec<f64>,
    last_basis: Vec<bool>,
}

impl Default for Stepper {
    fn default() -> Self {
        Stepper::new()
    }
}

impl Stepper {
    /// A stepper with default LCP settings.
    pub fn new() -> Stepper {
        Stepper {
            solver: LcpSolver::new(0, LcpSettings::default()).expect("default settings"),
            m: Vec::new(),
            q: Vec::new(),
            last_basis: Vec::new(),
        }
    }

    /// One step from `state` with EE input force `u` (N) and the modelled `contacts`.
    pub fn step(
        &mut self,
        world: &World,
        state: &State,
        contacts: &ContactSet,
        u: [f64; 3],
    ) -> Result<(State, StepReport), StepError> {
        if u.iter().any(|x| !x.is_finite()) {
            return Err(StepError::NonFiniteInput);
        }
        let asm = Assembly::new(world, state, contacts)?;
        self.step_assembled(world, state, &asm, u)
    }

    /// One step with an assembly of `state` already built.
    pub fn step_assembled(
        &mut self,
        world: &World,
        state: &State,
        asm: &Assembly,
        u: [f64; 3],
    ) -> Result<(State, StepReport), StepError> {
        let dt = world.dt;
        let nv = asm.nv;
        let n_vert = world.vertices();
        let mut rhs = asm.force.clone();
        for k in 0..3 {
            rhs[3 * n_vert + k] += u[k];
        }
        rhs *= dt;
        for i in 0..nv {
            rhs[i] += world.mass_of(i) * state.v[i];
        }
        let vstar = asm.chol.solve(&rhs);
        asm.lcp_matrix(&mut self.m);
        asm.lcp_vector(world, &vstar, &state.slip, &mut self.q);
        let n = asm.lcp_size();
        if self.solver.capacity() < n {
            self.solver = LcpSolver::new(n.next_power_of_two(), self.solver.settings().clone())
                .expect("settings were valid");
        }
        let warm = (self.last_basis.len() == n).then_some(&self.last_basis[..]);
        let mut lcp = self
            .solver
            .solve_raw(n, &self.m, &self.q, warm)
            .expect("capacity checked");
        let mut regularisation = None;
        if lcp.status != LcpStatus::Solved {
            // Lemke cannot process every Stewart–Trinkle LCP (copositive, not copositive-plus).
            // Then the step is solved with slightly compliant constraints, M + αI — a contact
            // and joint compliance of α per unit impulse — and says so in its report.
            let scale = (0..n)
                .map(|i| self.m[i * n + i].abs())
                .fold(1e-12f64, f64::max);
            for rel in [1e-10, 1e-8, 1e-6, 1e-4] {
                let alpha = rel * scale;
                let mut reg = self.m.clone();
                for i in 0..n {
                    reg[i * n + i] += alpha;
                }
                let attempt = self
                    .solver
                    .solve_raw(n, &reg, &self.q, None)
                    .expect("capacity checked");
                if attempt.status == LcpStatus::Solved {
                    lcp = LcpReport {
                        pivots: lcp.pivots + attempt.pivots,
                        ..attempt
                    };
                    regularisation = Some(alpha);
                    break;
                }
            }
        }
        if lcp.status != LcpStatus::Solved {
            // For diagnosis: KNEAD_DUMP_FAILED_LCP=DIR writes the problem as a .dat file.
            if let Some(dir) = std::env::var_os("KNEAD_DUMP_FAILED_LCP") {
                let path =
                    std::path::Path::new(&dir).join(format!("step-lcp-{n}-{}.dat", lcp.pivots));
                let _ =
                    knead_lcp::write_dat(&path, n, &self.m, &self.q, &format!("{}", lcp.status));
            }
            return Err(StepError::Lcp {
                n,
                status: lcp.status,
                pivots: lcp.pivots,
            });
        }
        self.last_basis.clear();
        self.last_basis.extend_from_slice(self.solver.basis());
        let z = self.solver.z().to_vec();
        let impulses = asm.column_impulses(&z);
        let vnext: DVector<f64> = &vstar + &asm.wg * &impulses;
        let mut next = state.clone();
        for i in 0..nv {
            next.v[i] = vnext[i];
            next.q[i] = state.q[i] + dt * vnext[i];
        }
        let gv = asm.g.transpose() * &vnext;
        let (nc, nf) = (asm.nc(), asm.nf);
        for p in 0..asm.np() {
            if let Some(k) = asm.slip_index[p] {
                let col = nc * nf + nc + p;
                let rate = gv[col]
                    + asm.compliance[p] * impulses[col]
                    + (asm.elongation[p] - state.slip[k]) / dt;
                next.slip[k] = state.slip[k] + dt * rate;
            }
        }
        Ok((
            next,
            StepReport {
                lcp,
                lcp_size: n,
                impulses: impulses.iter().copied().collect(),
                gaps: asm.phi.clone(),
                z,
                regularisation,
            },
        ))
    }
}

/// The LCP of one step from `state` (row-major M, q), as [`Stepper::step`] would solve it:
/// for benchmarks, diagnostics and comparisons with other LCP solvers.
pub fn step_lcp(
    world: &World,
    state: &State,
    contacts: &ContactSet,
    u: [f64; 3],
) -> Result<(usize, Vec<f64>, Vec<f64>), StepError> {
    let asm = Assembly::new(world, state, contacts)?;
    let n_vert = world.vertices();
    let mut rhs = asm.force.clone();
    for k in 0..3 {
        rhs[3 * n_vert + k] += u[k];
    }
    rhs *= world.dt;
    for i in 0..asm.nv {
        rhs[i] += world.mass_of(i) * state.v[i];
    }
    let vstar = asm.chol.solve(&rhs);
    let (mut m, mut q) = (Vec::new(), Vec::new());
    asm.lcp_matrix(&mut m);
    asm.lcp_vector(world, &vstar, &state.slip, &mut q);
    Ok((asm.lcp_size(), m, q))
}
