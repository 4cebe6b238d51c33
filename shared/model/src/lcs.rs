//! Linearisation of the step to a linear complementarity system (paper eq. 10):
//! x' = A x + B u + D λ + d, 0 ≤ λ ⊥ E x + F λ + H u + c ≥ 0.
//!
//! State x = [q; v; s] (see [`world`](crate::world)): positions (3N + 3), velocities
//! (3N + 3), then one slip per series/hardening joint; input u = the EE force (3); λ = the
//! step's LCP unknowns in paper order (λ_t, λ_n, ζ, σ, γ) for the chosen [`ContactSet`].
//!
//! Around x₀ the mass matrix Ĥ, the contact normals and friction directions and the joint
//! axes are frozen; the explicit forces (gravity, springs: f(q) ≈ f₀ + K₀(q − q₀)), the gaps
//! φ(q) ≈ φ₀ + J_nᵀ(q − q₀) and the joint elongations e(q) ≈ e₀ + J_pᵀ(q − q₀) are linearised
//! exactly. The planner prunes contacts by passing a smaller set.
//!
//! **Quasi-static dough** ([`StateLayout::quasi_static`]): the planner may drop the dough's
//! velocities from the state, x = [q; v_EE; s]. Each step then starts from the dough at rest
//! (its momentum M v is not carried; the EE's is), which is the step of the full LCS with the
//! dough's velocity rows removed and their columns zeroed ([`reduce`]). At the planner's
//! Δt of 50–100 ms this loses little: the linearly implicit step already damps the network's
//! ≈ 20 Hz modes (ω Δt ≫ 1), and the estimator's filtered vertex velocities are the noisiest
//! part of its output. It halves the dough's share of n_x, and the Riccati recursion's cost
//! grows with n_x³.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::assembly::{Assembly, AssemblyError};
use crate::world::{ContactSet, State, World};

/// The linearised step: one stage of a [`knead_c3::Lcs`], the type C3+ plans on.
pub use knead_c3::Stage as Lcs;

/// Which parts of [q; v; s] are the LCS's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLayout {
    /// Generalised coordinates (3N + 3).
    pub nv: usize,
    /// Slip states.
    pub slips: usize,
    /// The dough's velocities are states (else only the EE's three are).
    pub dough_velocities: bool,
}

impl StateLayout {
    /// Every velocity a state: x = [q; v; s] (paper eq. 3).
    pub fn full(world: &World, slips: usize) -> Self {
        StateLayout {
            nv: world.dofs(),
            slips,
            dough_velocities: true,
        }
    }

    /// The dough at rest at the start of every step: x = [q; v_EE; s].
    pub fn quasi_static(world: &World, slips: usize) -> Self {
        StateLayout {
            nv: world.dofs(),
            slips,
            dough_velocities: false,
        }
    }

    /// Velocity states.
    pub fn velocities(&self) -> usize {
        if self.dough_velocities { self.nv } else { 3 }
    }

    /// n_x.
    pub fn len(&self) -> usize {
        self.nv + self.velocities() + self.slips
    }

    /// Never empty (there is always the EE).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of velocity `dof` (0 ≤ dof < nv) in x, if it is a state.
    pub fn velocity(&self, dof: usize) -> Option<usize> {
        if self.dough_velocities {
            Some(self.nv + dof)
        } else {
            (dof >= self.nv - 3).then(|| self.nv + dof - (self.nv - 3))
        }
    }

    /// Index of slip `j` in x.
    pub fn slip(&self, j: usize) -> usize {
        self.nv + self.velocities() + j
    }

    /// The indices of the full [q; v; s] this layout keeps, in order.
    pub fn kept(&self) -> Vec<usize> {
        let nv = self.nv;
        (0..nv)
            .chain((0..nv).filter_map(|d| self.velocity(d).map(|_| nv + d)))
            .chain((0..self.slips).map(|j| 2 * nv + j))
            .collect()
    }

    /// The state as x in this layout.
    pub fn pack(&self, state: &State) -> DVector<f64> {
        let full = pack(state);
        DVector::from_iterator(self.len(), self.kept().into_iter().map(|i| full[i]))
    }
}

/// The LCS of `layout` from the full one: rows of dropped states removed, their columns
/// removed too (those states are taken as zero at the start of every step).
pub fn reduce(full: &Lcs, layout: &StateLayout) -> Lcs {
    if layout.dough_velocities {
        return full.clone();
    }
    let keep = layout.kept();
    let n = keep.len();
    let pick_rows = |m: &DMatrix<f64>| DMatrix::from_fn(n, m.ncols(), |r, c| m[(keep[r], c)]);
    let a = DMatrix::from_fn(n, n, |r, c| full.a[(keep[r], keep[c])]);
    let e = DMatrix::from_fn(full.e.nrows(), n, |r, c| full.e[(r, keep[c])]);
    Lcs {
        a,
        b: pick_rows(&full.b),
        d: pick_rows(&full.d),
        d0: DVector::from_fn(n, |r, _| full.d0[keep[r]]),
        e,
        f: full.f.clone(),
        h: full.h.clone(),
        c: full.c.clone(),
    }
}

/// [`linearize`] in a state layout.
pub fn linearize_in(
    world: &World,
    state: &State,
    contacts: &ContactSet,
    layout: &StateLayout,
) -> Result<Lcs, AssemblyError> {
    Ok(reduce(&linearize(world, state, contacts)?, layout))
}

/// The state as one vector [q; v; s].
pub fn pack(state: &State) -> DVector<f64> {
    DVector::from_iterator(
        state.q.len() + state.v.len() + state.slip.len(),
        state.q.iter().chain(&state.v).chain(&state.slip).copied(),
    )
}

/// The inverse of [`pack`] for a world.
pub fn unpack(world: &World, x: &DVector<f64>) -> State {
    let nv = world.dofs();
    State {
        q: x.rows(0, nv).iter().copied().collect(),
        v: x.rows(nv, nv).iter().copied().collect(),
        slip: x.rows(2 * nv, x.len() - 2 * nv).iter().copied().collect(),
    }
}

/// K₀ = ∂f/∂q of the direct springs at q (the true stiffness, not the PSD-clamped one).
fn spring_jacobian(world: &World, q: &[f64]) -> DMatrix<f64> {
    let nv = world.dofs();
    let mut k = DMatrix::zeros(nv, nv);
    for joint in &world.network.joints {
        let kd = joint.direct_stiffness();
        if kd == 0.0 {
            continue;
        }
        let p = |i: usize| Vector3::new(q[3 * i], q[3 * i + 1], q[3 * i + 2]);
        let d = p(joint.b) - p(joint.a);
        let l = d.norm().max(1e-12);
        let n = d / l;
        let g = 1.0 - joint.rest_length / l;
        let block =
            (n * n.transpose()) * (kd * (1.0 - g)) + nalgebra::Matrix3::identity() * (kd * g);
        for r in 0..3 {
            for c in 0..3 {
                let v = block[(r, c)];
                // f_a = +kd (l − l0) n, f_b = −f_a; ∂f_b/∂q_b = −block, etc.
                k[(3 * joint.a + r, 3 * joint.a + c)] -= v;
                k[(3 * joint.b + r, 3 * joint.b + c)] -= v;
                k[(3 * joint.a + r, 3 * joint.b + c)] += v;
                k[(3 * joint.b + r, 3 * joint.a + c)] += v;
            }
        }
    }
    k
}

/// Linearises the step of `world` around `state` with the modelled `contacts`.
pub fn linearize(
    world: &World,
    state: &State,
    contacts: &ContactSet,
) -> Result<Lcs, AssemblyError> {
    let asm = Assembly::new(world, state, contacts)?;
    let nv = asm.nv;
    let ns = state.slip.len();
    let nx = 2 * nv + ns;
    let nl = asm.lcp_size();
    let dt = world.dt;
    let n_vert = world.vertices();
    let q0 = DVector::from_column_slice(&state.q);

    // Column map C: G λ_G = G C λ.
    let ng = asm.g.ncols();
    let mut cmap = DMatrix::<f64>::zeros(ng, nl);
    for i in 0..nl {
        if let Some((col, sign)) = asm.column_of(i) {
            cmap[(col, i)] = sign;
        }
    }
    let k0 = spring_jacobian(world, &state.q);
    let mass = DMatrix::from_diagonal(&DVector::from_fn(nv, |i, _| world.mass_of(i)));
    let w_mass = asm.chol.solve(&mass); // W M
    let w_k = asm.chol.solve(&k0) * dt; // Δt W K₀
    let mut p = DMatrix::<f64>::zeros(nv, 3);
    for k in 0..3 {
        p[(3 * n_vert + k, k)] = 1.0;
    }
    let w_p = asm.chol.solve(&p) * dt; // Δt W P
    let w_gc = &asm.wg * &cmap; // W G C
    let f_const = &asm.force - &k0 * &q0;
    let v_const = asm.chol.solve(&f_const) * dt; // Δt W (f₀ − K₀ q₀)

    // v' = [Δt W K₀] q + [W M] v + [Δt W P] u + [W G C] λ + v_const.
    let mut a = DMatrix::<f64>::zeros(nx, nx);
    let mut b = DMatrix::<f64>::zeros(nx, 3);
    let mut d = DMatrix::<f64>::zeros(nx, nl);
    let mut d0 = DVector::<f64>::zeros(nx);
    // Velocity rows.
    a.view_mut((nv, 0), (nv, nv)).copy_from(&w_k);
    a.view_mut((nv, nv), (nv, nv)).copy_from(&w_mass);
    b.view_mut((nv, 0), (nv, 3)).copy_from(&w_p);
    d.view_mut((nv, 0), (nv, nl)).copy_from(&w_gc);
    d0.rows_mut(nv, nv).copy_from(&v_const);
    // Position rows: q' = q + Δt v'.
    for i in 0..nv {
        a[(i, i)] = 1.0;
    }
    let vel_a = a.view((nv, 0), (nv, nx)).clone_owned();
    let vel_b = b.view((nv, 0), (nv, 3)).clone_owned();
    let vel_d = d.view((nv, 0), (nv, nl)).clone_owned();
    a.view_mut((0, 0), (nv, nx))
        .zip_apply(&vel_a, |x, y| *x += dt * y);
    b.view_mut((0, 0), (nv, 3)).copy_from(&(&vel_b * dt));
    d.view_mut((0, 0), (nv, nl)).copy_from(&(&vel_d * dt));
    d0.rows_mut(0, nv).copy_from(&(&v_const * dt));
    // Slip rows: s' = e(q) + Δt jᵀ v' + Δt c λ_p, with e(q) ≈ e₀ + jᵀ(q − q₀).
    let (nc, nf) = (asm.nc(), asm.nf);
    let (_, _, sigma0, _) = asm.offsets();
    for pl in 0..asm.np() {
        let Some(k) = asm.slip_index[pl] else {
            continue;
        };
        let row = 2 * nv + k;
        let j = asm.g.column(nc * nf + nc + pl).clone_owned();
        let jt_a = j.transpose() * &vel_a;
        let jt_b = j.transpose() * &vel_b;
        let jt_d = j.transpose() * &vel_d;
        for c in 0..nx {
            a[(row, c)] = dt * jt_a[(0, c)];
        }
        for c in 0..nv {
            a[(row, c)] += j[c];
        }
        for c in 0..3 {
            b[(row, c)] = dt * jt_b[(0, c)];
        }
        for c in 0..nl {
            d[(row, c)] = dt * jt_d[(0, c)];
        }
        d[(row, sigma0 + 2 * pl)] += dt * asm.compliance[pl];
        d[(row, sigma0 + 2 * pl + 1)] -= dt * asm.compliance[pl];
        d0[row] = asm.elongation[pl] - j.dot(&q0) + dt * j.dot(&v_const);
    }

    // Complementarity: w = F λ + (rows of Gᵀ v*) + gap and elongation terms + Δt f_y.
    let mut f_rows = Vec::new();
    asm.lcp_matrix(&mut f_rows);
    let f = DMatrix::from_row_slice(nl, nl, &f_rows);
    let mut e = DMatrix::<f64>::zeros(nl, nx);
    let mut h = DMatrix::<f64>::zeros(nl, 3);
    let mut c = DVector::<f64>::zeros(nl);
    // v* = [Δt W K₀] q + [W M] v + [Δt W P] u + v_const.
    let (normal0, _, _, gamma0) = asm.offsets();
    for i in 0..nl {
        if let Some((col, sign)) = asm.column_of(i) {
            let g = asm.g.column(col);
            let gt_k = g.transpose() * &w_k;
            let gt_m = g.transpose() * &w_mass;
            let gt_p = g.transpose() * &w_p;
            for k in 0..nv {
                e[(i, k)] = sign * gt_k[(0, k)];
                e[(i, nv + k)] = sign * gt_m[(0, k)];
            }
            for k in 0..3 {
                h[(i, k)] = sign * gt_p[(0, k)];
            }
            c[i] = sign * g.dot(&v_const);
        }
    }
    for cidx in 0..nc {
        let row = normal0 + cidx;
        let g = asm.g.column(nc * nf + cidx);
        for k in 0..nv {
            e[(row, k)] += g[k] / dt;
        }
        c[row] += (asm.phi[cidx] - g.dot(&q0)) / dt;
    }
    for pl in 0..asm.np() {
        if asm.compliance[pl] > 0.0 {
            let g = asm.g.column(nc * nf + nc + pl);
            let slip = asm.slip_index[pl].expect("compliant joints carry slip");
            for (r, sign) in [(sigma0 + 2 * pl, 1.0), (sigma0 + 2 * pl + 1, -1.0)] {
                for k in 0..nv {
                    e[(r, k)] += sign * g[k] / dt;
                }
                e[(r, 2 * nv + slip)] -= sign / dt;
                c[r] += sign * (asm.elongation[pl] - g.dot(&q0)) / dt;
            }
        }
        let joint = &world.network.joints[asm.plastic[pl]];
        c[gamma0 + pl] = dt * joint.yield_force;
    }
    Ok(Lcs {
        a,
        b,
        d,
        d0,
        e,
        f,
        h,
        c,
    })
}
