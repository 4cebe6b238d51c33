//! The pieces of paper eqs. (3)–(6) at one state: mass matrix with the stiff springs made
//! linearly implicit (Ĥ = M + Δt²H, H the springs' Hessian with its geometric part clamped
//! to be positive semidefinite, so compression never makes the LCP non-monotone), explicit
//! forces, contact and plastic Jacobians, gaps and elongations.
//!
//! LCP unknowns, in the paper's order (eq. 6): λ_t (n_c·n_f), λ_n (n_c), ζ (n_c), σ (2 per
//! plastic joint: +, −), γ (1 per plastic joint). Contacts are the EE–vertex pairs of the
//! [`ContactSet`] first, then its EE–face pairs, then its vertex–table pairs.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn, Vector3};

use crate::network::Element;
use crate::world::{ContactSet, State, World};

/// One external contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Contact {
    /// EE sphere against vertex i.
    EeVertex(usize),
    /// EE sphere against surface face f (`Network::surface[f]`), at the face's point nearest
    /// the sphere's centre: its barycentric weights spread the contact over the face's three
    /// vertices (frozen, with the normal, at the linearisation point).
    EeFace(usize),
    /// Vertex i against the table.
    Table(usize),
}

/// Barycentric weights of the point of triangle (a, b, c) nearest `p` (Ericson, Real-Time
/// Collision Detection, 5.1.5).
pub fn nearest_on_triangle(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> [f64; 3] {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    [1.0 - v - w, v, w]
}

/// The assembled model at one state.
pub struct Assembly {
    /// Generalised coordinates (3N + 3).
    pub nv: usize,
    /// Contacts, in LCP order.
    pub contacts: Vec<Contact>,
    /// Friction directions per contact.
    pub nf: usize,
    /// Plastic joints (indices into the network's joints), in LCP order.
    pub plastic: Vec<usize>,
    /// Ĥ = M + Δt² H.
    pub hhat: DMatrix<f64>,
    /// Its Cholesky factor.
    pub chol: Cholesky<f64, Dyn>,
    /// Jacobian columns: n_c·n_f tangents, n_c normals, one axial direction per plastic joint.
    pub g: DMatrix<f64>,
    /// Ĥ⁻¹ G.
    pub wg: DMatrix<f64>,
    /// Explicit forces f(q) (gravity, direct springs); the EE input is added by the caller.
    pub force: DVector<f64>,
    /// Signed gap of each contact (m).
    pub phi: Vec<f64>,
    /// Friction coefficient of each contact.
    pub mu: Vec<f64>,
    /// Elongation |d| − l₀ of each plastic joint (m).
    pub elongation: Vec<f64>,
    /// Compliance 1/(kΔt²) of each plastic joint (0 for pure sliders and parallel elements).
    pub compliance: Vec<f64>,
    /// Index into the slip state of each plastic joint (None without slip).
    pub slip_index: Vec<Option<usize>>,
}

/// The model cannot be assembled at this state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    /// A state vector has the wrong length.
    #[error("state.{field} has {got} entries, expected {expected}")]
    StateShape {
        /// Field.
        field: &'static str,
        /// Expected.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// A state entry is NaN or infinite.
    #[error("state.{field}[{index}] is not finite")]
    NonFinite {
        /// Field.
        field: &'static str,
        /// Index.
        index: usize,
    },
    /// Ĥ is not positive definite (a non-positive mass).
    #[error("the implicit mass matrix is not positive definite")]
    NotPositiveDefinite,
}

fn vec3(q: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(q[3 * i], q[3 * i + 1], q[3 * i + 2])
}

/// Two unit vectors completing `n` to an orthonormal frame.
pub fn tangents(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = n.cross(&helper).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

/// Friction direction k of `nf` around normal `n` (for the table: in the xy-plane, starting
/// along +x, so four directions are ±x, ±y).
pub fn friction_direction(n: &Vector3<f64>, k: usize, nf: usize) -> Vector3<f64> {
    let (t1, t2) = if n.z > 1.0 - 1e-12 {
        (Vector3::x(), Vector3::y())
    } else {
        tangents(n)
    };
    let angle = 2.0 * std::f64::consts::PI * k as f64 / nf as f64;
    t1 * angle.cos() + t2 * angle.sin()
}

impl Assembly {
    /// Assembles the model at `state` with `contacts`.
    pub fn new(
        world: &World,
        state: &State,
        contacts: &ContactSet,
    ) -> Result<Assembly, AssemblyError> {
        let net = &world.network;
        let n = net.len();
        let nv = world.dofs();
        let nf = world.friction_directions;
        let dt = world.dt;
        for (field, vec, expected) in [
            ("q", &state.q, nv),
            ("v", &state.v, nv),
            ("slip", &state.slip, net.slip_joints().len()),
        ] {
            if vec.len() != expected {
                return Err(AssemblyError::StateShape {
                    field,
                    expected,
                    got: vec.len(),
                });
            }
            if let Some(index) = vec.iter().position(|x| !x.is_finite()) {
                return Err(AssemblyError::NonFinite { field, index });
            }
        }
        let q = &state.q;
        let mut hhat = DMatrix::<f64>::zeros(nv, nv);
        let mut force = DVector::<f64>::zeros(nv);
        for i in 0..nv {
            hhat[(i, i)] = world.mass_of(i);
        }
        for i in 0..n {
            for k in 0..3 {
                force[3 * i + k] += net.masses[i] * world.gravity[k];
            }
        }
        let mut plastic = Vec::new();
        let mut elongation = Vec::new();
        let mut compliance = Vec::new();
        let mut slip_index = Vec::new();
        let mut axial = Vec::new();
        let mut slip_count = 0;
        for (ji, joint) in net.joints.iter().enumerate() {
            let d = vec3(q, joint.b) - vec3(q, joint.a);
            let l = d.norm();
            // Coincident vertices (a fully flowed zero-yield network) have no direction; +z
            // keeps the step defined.
            let nrm = if l > 1e-12 * joint.rest_length.max(1e-9) {
                d / l
            } else {
                Vector3::z()
            };
            let l = l.max(1e-12 * joint.rest_length.max(1e-9));
            let kd = joint.direct_stiffness();
            if kd > 0.0 {
                let f = kd * (l - joint.rest_length);
                for k in 0..3 {
                    force[3 * joint.a + k] += f * nrm[k];
                    force[3 * joint.b + k] -= f * nrm[k];
                }
                let geometric = (1.0 - joint.rest_length / l).max(0.0);
                let block = (nrm * nrm.transpose()) * (1.0 - geometric)
                    + nalgebra::Matrix3::identity() * geometric;
                let block = block * (kd * dt * dt);
                for r in 0..3 {
                    for c in 0..3 {
                        let v = block[(r, c)];
                        hhat[(3 * joint.a + r, 3 * joint.a + c)] += v;
                        hhat[(3 * joint.b + r, 3 * joint.b + c)] += v;
                        hhat[(3 * joint.a + r, 3 * joint.b + c)] -= v;
                        hhat[(3 * joint.b + r, 3 * joint.a + c)] -= v;
                    }
                }
            }
            if joint.element.is_plastic() {
                plastic.push(ji);
                axial.push(nrm);
                elongation.push(l - joint.rest_length);
                compliance.push(match joint.element {
                    Element::Series | Element::Hardening => 1.0 / (joint.k * dt * dt),
                    _ => 0.0,
                });
                if joint.element.has_slip() {
                    slip_index.push(Some(slip_count));
                    slip_count += 1;
                } else {
                    slip_index.push(None);
                }
            } else if joint.element.has_slip() {
                slip_count += 1;
            }
        }
        let chol = Cholesky::new(hhat.clone()).ok_or(AssemblyError::NotPositiveDefinite)?;

        let contact_list: Vec<Contact> = contacts
            .ee_vertex
            .iter()
            .map(|&i| Contact::EeVertex(i))
            .chain(contacts.ee_face.iter().map(|&f| Contact::EeFace(f)))
            .chain(contacts.table.iter().map(|&i| Contact::Table(i)))
            .collect();
        let nc = contact_list.len();
        let np = plastic.len();
        let ng = nc * nf + nc + np;
        let mut g = DMatrix::<f64>::zeros(nv, ng);
        let mut phi = Vec::with_capacity(nc);
        let mut mu = Vec::with_capacity(nc);
        let ee = vec3(q, n);
        for (c, contact) in contact_list.iter().enumerate() {
            // The dough side: up to three vertices with weights (a face's barycentric ones).
            let (points, normal, gap, friction, ee_side) = match *contact {
                Contact::EeVertex(i) => {
                    let d = vec3(q, i) - ee;
                    let dist = d.norm();
                    let normal = if dist > 1e-12 { d / dist } else { Vector3::z() };
                    (
                        [(i, 1.0), (i, 0.0), (i, 0.0)],
                        normal,
                        dist - world.ee_radius,
                        world.ee_friction,
                        true,
                    )
                }
                Contact::EeFace(f) => {
                    let [a, b, cc] = net.surface[f];
                    let (pa, pb, pc) = (vec3(q, a), vec3(q, b), vec3(q, cc));
                    let w = nearest_on_triangle(&ee, &pa, &pb, &pc);
                    let point = pa * w[0] + pb * w[1] + pc * w[2];
                    let outward = (pb - pa).cross(&(pc - pa));
                    let outward = if outward.norm() > 0.0 {
                        outward.normalize()
                    } else {
                        Vector3::z()
                    };
                    let d = point - ee;
                    let dist = d.norm();
                    let normal = if dist > 1e-12 { d / dist } else { -outward };
                    // A centre behind the face (inside the body) is a penetration.
                    let behind = (ee - point).dot(&outward) < 0.0;
                    let gap = if behind { -dist } else { dist } - world.ee_radius;
                    (
                        [(a, w[0]), (b, w[1]), (cc, w[2])],
                        normal,
                        gap,
                        world.ee_friction,
                        true,
                    )
                }
                Contact::Table(i) => (
                    [(i, 1.0), (i, 0.0), (i, 0.0)],
                    Vector3::z(),
                    q[3 * i + 2] - world.table_height,
                    world.table_friction,
                    false,
                ),
            };
            phi.push(gap);
            mu.push(friction);
            let mut put = |col: usize, dir: &Vector3<f64>| {
                for k in 0..3 {
                    for &(vertex, weight) in &points {
                        if weight != 0.0 {
                            g[(3 * vertex + k, col)] += weight * dir[k];
                        }
                    }
                    if ee_side {
                        g[(3 * n + k, col)] -= dir[k];
                    }
                }
            };
            for k in 0..nf {
                put(c * nf + k, &friction_direction(&normal, k, nf));
            }
            put(nc * nf + c, &normal);
        }
        for (p, &ji) in plastic.iter().enumerate() {
            let joint = &net.joints[ji];
            let col = nc * nf + nc + p;
            for k in 0..3 {
                g[(3 * joint.a + k, col)] -= axial[p][k];
                g[(3 * joint.b + k, col)] += axial[p][k];
            }
        }
        let wg = chol.solve(&g);
        Ok(Assembly {
            nv,
            contacts: contact_list,
            nf,
            plastic,
            hhat,
            chol,
            g,
            wg,
            force,
            phi,
            mu,
            elongation,
            compliance,
            slip_index,
        })
    }

    /// Contacts.
    pub fn nc(&self) -> usize {
        self.contacts.len()
    }

    /// Plastic joints.
    pub fn np(&self) -> usize {
        self.plastic.len()
    }

    /// LCP size: n_c(n_f + 2) + 3 n_p.
    pub fn lcp_size(&self) -> usize {
        self.nc() * (self.nf + 2) + 3 * self.np()
    }

    /// For LCP unknown i: the G column it acts through and the sign, if any.
    pub fn column_of(&self, i: usize) -> Option<(usize, f64)> {
        let (nc, nf, np) = (self.nc(), self.nf, self.np());
        let t = nc * nf;
        if i < t + nc {
            // Tangents and normals act through their own columns.
            Some((i, 1.0))
        } else if i < t + 2 * nc {
            None
        } else if i < t + 2 * nc + 2 * np {
            let k = i - t - 2 * nc;
            Some((t + nc + k / 2, if k.is_multiple_of(2) { 1.0 } else { -1.0 }))
        } else {
            None
        }
    }

    /// Index of the first ζ, σ and γ unknowns.
    pub fn offsets(&self) -> (usize, usize, usize, usize) {
        let (nc, nf, np) = (self.nc(), self.nf, self.np());
        let zeta = nc * nf + nc;
        let sigma = zeta + nc;
        let gamma = sigma + 2 * np;
        (nc * nf, zeta, sigma, gamma)
    }

    /// The LCP matrix (row-major, n × n) of eq. (6) with series compliance.
    pub fn lcp_matrix(&self, out: &mut Vec<f64>) {
        let n = self.lcp_size();
        out.clear();
        out.resize(n * n, 0.0);
        let gwg = self.g.transpose() * &self.wg;
        for i in 0..n {
            if let Some((ci, si)) = self.column_of(i) {
                for j in 0..n {
                    if let Some((cj, sj)) = self.column_of(j) {
                        out[i * n + j] = si * sj * gwg[(ci, cj)];
                    }
                }
            }
        }
        let (nc, nf) = (self.nc(), self.nf);
        let (normal0, zeta0, sigma0, gamma0) = self.offsets();
        for c in 0..nc {
            for k in 0..nf {
                let t = c * nf + k;
                out[t * n + zeta0 + c] = 1.0;
                out[(zeta0 + c) * n + t] = -1.0;
            }
            out[(zeta0 + c) * n + normal0 + c] = self.mu[c];
        }
        for p in 0..self.np() {
            let (sp, sm, gm) = (sigma0 + 2 * p, sigma0 + 2 * p + 1, gamma0 + p);
            out[sp * n + gm] = 1.0;
            out[sm * n + gm] = 1.0;
            out[gm * n + sp] = -1.0;
            out[gm * n + sm] = -1.0;
            let c = self.compliance[p];
            out[sp * n + sp] += c;
            out[sp * n + sm] -= c;
            out[sm * n + sp] -= c;
            out[sm * n + sm] += c;
        }
    }

    /// The LCP vector for unconstrained next velocities `vstar`, slips `slip` and step `dt`.
    pub fn lcp_vector(
        &self,
        world: &World,
        vstar: &DVector<f64>,
        slip: &[f64],
        out: &mut Vec<f64>,
    ) {
        let n = self.lcp_size();
        out.clear();
        out.resize(n, 0.0);
        let gv = self.g.transpose() * vstar;
        let dt = world.dt;
        let (nc, nf) = (self.nc(), self.nf);
        let (normal0, _, sigma0, gamma0) = self.offsets();
        for t in 0..nc * nf {
            out[t] = gv[t];
        }
        for c in 0..nc {
            out[normal0 + c] = self.phi[c] / dt + gv[normal0 + c];
        }
        for p in 0..self.np() {
            let mut r = gv[nc * nf + nc + p];
            if self.compliance[p] > 0.0 {
                let s = self.slip_index[p].map(|k| slip[k]).unwrap_or(0.0);
                r += (self.elongation[p] - s) / dt;
            }
            out[sigma0 + 2 * p] = r;
            out[sigma0 + 2 * p + 1] = -r;
            let joint = &world.network.joints[self.plastic[p]];
            out[gamma0 + p] = dt * joint.yield_force;
        }
    }

    /// Impulse per G column from an LCP solution z (tangents, normals, σ₊ − σ₋).
    pub fn column_impulses(&self, z: &[f64]) -> DVector<f64> {
        let (nc, nf, np) = (self.nc(), self.nf, self.np());
        let mut out = DVector::zeros(nc * nf + nc + np);
        for (i, zi) in z.iter().enumerate().take(self.lcp_size()) {
            if let Some((c, s)) = self.column_of(i) {
                out[c] += s * zi;
            }
        }
        out
    }
}
