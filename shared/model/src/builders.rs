//! Builders of common bodies: the paper's 8-vertex / 18-joint cube (a 5-tetrahedron split:
//! 12 edges + 6 face diagonals) and n_x × n_y × n_z lattices of such cells, with alternating cell
//! parity so neighbouring cells share their face diagonals.
//!
//! Vertex numbering of a cell: index = x + 2y + 4z with x, y, z ∈ {0, 1}; in the cube this is
//! also the extreme-point direction [2x−1, 2y−1, 2z−1] of paper Fig. 3.

use std::collections::BTreeMap;

use crate::network::{Element, Joint, Network};
use crate::stiffness::{TET_EDGES, tet_spring_constants, tet_volume, yield_force};

/// Material constants (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus E (Pa).
    pub youngs_modulus: f64,
    /// Poisson ratio ν (used by the spring fit; a spring network itself has ν = 1/4).
    pub poisson_ratio: f64,
    /// Uniaxial yield stress σ_y (Pa).
    pub yield_stress: f64,
    /// Density (kg/m³).
    pub density: f64,
    /// For `hardening` elements: k₂ = ratio · k.
    pub hardening_ratio: f64,
}

/// Building a network failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    /// A tetrahedron has (numerically) zero volume.
    #[error("tetrahedron {index} {vertices:?} has zero volume")]
    DegenerateTetrahedron {
        /// Index in the list.
        index: usize,
        /// Its vertices.
        vertices: [usize; 4],
    },
    /// A tetrahedron names a vertex that does not exist.
    #[error("tetrahedron {index} names vertex {vertex}, but there are {count} vertices")]
    NoSuchVertex {
        /// Index in the list.
        index: usize,
        /// The vertex.
        vertex: usize,
        /// Vertices there are.
        count: usize,
    },
}

/// The 5-tetrahedron split of a cell with the given parity (local vertex indices).
pub fn cell_tetrahedra(odd: bool) -> [[usize; 4]; 5] {
    if odd {
        [
            [1, 2, 4, 7],
            [0, 1, 2, 4],
            [3, 1, 2, 7],
            [5, 1, 4, 7],
            [6, 2, 4, 7],
        ]
    } else {
        [
            [0, 3, 5, 6],
            [1, 0, 3, 5],
            [2, 0, 3, 6],
            [4, 0, 5, 6],
            [7, 3, 5, 6],
        ]
    }
}

/// A network from tetrahedra: edges become joints of type `element` with the summed
/// least-squares spring constants, eq. (8) yield forces, rest lengths of the given
/// positions; each tetrahedron's mass (density × volume) goes a quarter to each vertex.
pub fn from_tetrahedra(
    vertices: Vec<[f64; 3]>,
    tets: &[[usize; 4]],
    element: Element,
    material: &Material,
) -> Result<Network, BuildError> {
    let n = vertices.len();
    let mut masses = vec![0.0; n];
    let mut edges: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    for (index, tet) in tets.iter().enumerate() {
        if let Some(&vertex) = tet.iter().find(|&&v| v >= n) {
            return Err(BuildError::NoSuchVertex {
                index,
                vertex,
                count: n,
            });
        }
        let x = [
            vertices[tet[0]],
            vertices[tet[1]],
            vertices[tet[2]],
            vertices[tet[3]],
        ];
        let k = tet_spring_constants(&x, material.youngs_modulus, material.poisson_ratio).ok_or(
            BuildError::DegenerateTetrahedron {
                index,
                vertices: *tet,
            },
        )?;
        let mass = material.density * tet_volume(&x) / 4.0;
        for &v in tet {
            masses[v] += mass;
        }
        for (e, &(i, j)) in TET_EDGES.iter().enumerate() {
            let (a, b) = (tet[i].min(tet[j]), tet[i].max(tet[j]));
            *edges.entry((a, b)).or_insert(0.0) += k[e];
        }
    }
    let surface = boundary_faces(&vertices, tets);
    let joints = edges
        .into_iter()
        .map(|((a, b), k)| {
            let l = distance(vertices[a], vertices[b]);
            Joint {
                a,
                b,
                element,
                k,
                k2: if element == Element::Hardening {
                    material.hardening_ratio * k
                } else {
                    0.0
                },
                yield_force: yield_force(k, l, material.yield_stress, material.youngs_modulus),
                rest_length: l,
            }
        })
        .collect();
    Ok(Network {
        vertices,
        masses,
        joints,
        surface,
    })
}

/// The faces of exactly one tetrahedron, oriented counter-clockwise seen from outside (away
/// from the tetrahedron's fourth vertex), in a fixed order.
fn boundary_faces(vertices: &[[f64; 3]], tets: &[[usize; 4]]) -> Vec<[usize; 3]> {
    let mut count: BTreeMap<[usize; 3], (usize, [usize; 3])> = BTreeMap::new();
    for t in tets {
        for skip in 0..4 {
            let face: Vec<usize> = (0..4).filter(|&k| k != skip).map(|k| t[k]).collect();
            let mut f = [face[0], face[1], face[2]];
            // Orient away from the fourth vertex.
            let p = |i: usize| vertices[i];
            let (a, b, c, d) = (p(f[0]), p(f[1]), p(f[2]), p(t[skip]));
            let u: [f64; 3] = std::array::from_fn(|k| b[k] - a[k]);
            let v: [f64; 3] = std::array::from_fn(|k| c[k] - a[k]);
            let w: [f64; 3] = std::array::from_fn(|k| d[k] - a[k]);
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            if n[0] * w[0] + n[1] * w[1] + n[2] * w[2] > 0.0 {
                f.swap(1, 2);
            }
            let mut key = f;
            key.sort_unstable();
            count.entry(key).and_modify(|e| e.0 += 1).or_insert((1, f));
        }
    }
    count
        .into_values()
        .filter(|(k, _)| *k == 1)
        .map(|(_, f)| f)
        .collect()
}

/// Distance between two points.
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// An axis-aligned box `size` with its minimum corner at `min_corner`, `counts[a]` vertices
/// along axis a (2 × 2 × 2: the paper's 8-vertex cube; 3 × 3 × 2: a two-layer slab whose top
/// layer has 9 vertices; 3 × 3 × 3: 27), split into 5 tetrahedra per cell.
/// Vertex index = i + n_x·(j + n_y·k).
///
/// Masses are lumped per cell, an eighth of each cell's mass on each of its corners, so the
/// vertices of a uniform lattice carry equal shares of their neighbourhood (a corner 1/8 of a
/// cell, an edge vertex 2/8, …). The 5-tetrahedron split's own quarter-per-tetrahedron
/// lumping would put 36 g and 7.2 g on alternate corners of the dough cube — the corner that
/// heads the central tetrahedron gets 5 shares, the others 2 — a mass distribution the
/// dough does not have.
pub fn lattice(
    counts: [usize; 3],
    size: [f64; 3],
    min_corner: [f64; 3],
    element: Element,
    material: &Material,
) -> Result<Network, BuildError> {
    assert!(
        counts.iter().all(|&c| c >= 2),
        "a lattice needs at least 2 vertices per axis"
    );
    let [nx, ny, nz] = counts;
    let id = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let mut vertices = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                vertices.push([
                    min_corner[0] + size[0] * i as f64 / (nx - 1) as f64,
                    min_corner[1] + size[1] * j as f64 / (ny - 1) as f64,
                    min_corner[2] + size[2] * k as f64 / (nz - 1) as f64,
                ]);
            }
        }
    }
    let mut tets = Vec::new();
    let mut masses = vec![0.0; vertices.len()];
    let cell_mass =
        material.density * size[0] * size[1] * size[2] / ((nx - 1) * (ny - 1) * (nz - 1)) as f64;
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let local = |v: usize| id(i + (v & 1), j + ((v >> 1) & 1), k + ((v >> 2) & 1));
                for t in cell_tetrahedra((i + j + k) % 2 == 1) {
                    tets.push([local(t[0]), local(t[1]), local(t[2]), local(t[3])]);
                }
                for v in 0..8 {
                    masses[local(v)] += cell_mass / 8.0;
                }
            }
        }
    }
    let mut network = from_tetrahedra(vertices, &tets, element, material)?;
    network.masses = masses;
    Ok(network)
}

/// The paper's 8-vertex, 18-joint cube.
pub fn cube(
    size: [f64; 3],
    min_corner: [f64; 3],
    element: Element,
    material: &Material,
) -> Result<Network, BuildError> {
    lattice([2; 3], size, min_corner, element, material)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dough() -> Material {
        Material {
            youngs_modulus: 8000.0,
            poisson_ratio: 0.3,
            yield_stress: 800.0,
            density: 1200.0,
            hardening_ratio: 0.0,
        }
    }

    #[test]
    fn the_cube_has_8_vertices_18_joints_and_its_mass() {
        let net = cube([0.06, 0.06, 0.04], [0.0; 3], Element::Series, &dough()).unwrap();
        assert_eq!(net.len(), 8);
        assert_eq!(net.joints.len(), 18);
        let mass = 1200.0 * 0.06 * 0.06 * 0.04;
        assert!((net.total_mass() - mass).abs() < 1e-12 * mass);
        assert!(net.joints.iter().all(|j| j.k > 0.0 && j.yield_force > 0.0));
    }

    #[test]
    fn lattices_share_face_diagonals() {
        let net = lattice([3; 3], [0.06; 3], [0.0; 3], Element::Spring, &dough()).unwrap();
        assert_eq!(net.len(), 27);
        // 54 cell edges on the grid lines + 36 face diagonals + 8 cells × 0 interior = 90.
        assert_eq!(net.joints.len(), 54 + 36);
        let net4 = lattice([4; 3], [0.06; 3], [0.0; 3], Element::Spring, &dough()).unwrap();
        assert_eq!(net4.len(), 64);
        assert!((net4.total_mass() - 1200.0 * 0.06f64.powi(3)).abs() < 1e-12);
    }

    #[test]
    fn a_two_layer_slab_has_nine_top_vertices_and_uniform_masses() {
        let size = [0.06, 0.06, 0.04];
        let net = lattice([3, 3, 2], size, [0.0; 3], Element::Series, &dough()).unwrap();
        assert_eq!(net.len(), 18);
        let top = net.vertices.iter().filter(|v| v[2] > 0.039).count();
        assert_eq!(top, 9);
        // 33 grid edges + 20 face diagonals.
        assert_eq!(net.joints.len(), 53);
        let total = 1200.0 * 0.06 * 0.06 * 0.04;
        assert!((net.total_mass() - total).abs() < 1e-12 * total);
        // Per cell an eighth to each corner: a box corner 1/8 cell, an edge middle 2/8, the
        // face centre 4/8 (4 cells of total/4).
        let cell = total / 4.0;
        assert!((net.masses[0] - cell / 8.0).abs() < 1e-15);
        assert!((net.masses[1] - cell / 4.0).abs() < 1e-15);
        assert!((net.masses[4] - cell / 2.0).abs() < 1e-15);
    }

    #[test]
    fn the_cube_lumps_its_mass_uniformly() {
        let net = cube([0.06, 0.06, 0.04], [0.0; 3], Element::Series, &dough()).unwrap();
        let each = 1200.0 * 0.06 * 0.06 * 0.04 / 8.0;
        assert!(net.masses.iter().all(|m| (m - each).abs() < 1e-15));
    }
}
