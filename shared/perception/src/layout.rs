//! Which points belong to which vertex of the network, and in which direction its extreme lies.
//!
//! * **Box corners** (the paper's 8-vertex body, Fig. 3): vertex i is the extreme of *all*
//!   points in its direction d_i ∈ {±1}³, the sign of its rest offset from the centroid.
//! * **Lattices** (n_x × n_y × n_z, at least one count ≥ 3) and any other network: the
//!   generalisation. Points and rest vertices are both normalised to the unit box by their own
//!   bounding boxes; each point belongs to the vertex nearest in that normalised space (its
//!   Voronoi cell; for a lattice the nearest lattice site, found by rounding); vertex i is the
//!   extreme of its cell's points along its normalised rest direction from the centroid, or,
//!   for a vertex at the centroid (the middle of a 3 × 3 × 3 lattice), the mean of its cell.
//!   On a box-shaped body this puts every vertex on the surface at its rest site and every
//!   corner where the 8-vertex rule puts it.
//!
//!   A vertex in the middle of a face or an edge has no single extreme particle: a whole
//!   layer of particles lies at nearly the same extent (a flat top), and the first of them
//!   would jump across the cell from frame to frame. So extremes are **means of the points
//!   within `tie` of the furthest** (half a particle spacing: the outermost layer), and a
//!   *lattice* vertex takes them axis by axis: along each axis its rest direction points
//!   out on, the cell's extent that way (the tie-mean of the points' coordinate in x and y;
//!   in z the extreme point's own height); along the others, the cell's centroid. A top
//!   vertex is then its cell's highest point (the surface a flatten task is judged on) over
//!   the cell's middle, a bottom vertex sits on the table, and a corner is where its cell's
//!   extents meet — also when the dough bulges and its corners round off.

use nalgebra::Vector3;

/// How points are assigned to vertices.
#[derive(Debug, Clone, PartialEq)]
pub enum Assignment {
    /// 8 vertices at the corners of their bounding box: global extremes.
    Corners,
    /// A full n_x × n_y × n_z lattice (vertex index i + n_x(j + n_y k)): cell by rounding.
    Lattice([usize; 3]),
    /// Any other vertex set: nearest normalised rest vertex.
    Voronoi,
}

/// The network's vertices at rest, as the extraction sees them.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexLayout {
    /// Rest positions (m).
    pub rest: Vec<Vector3<f64>>,
    /// Rest positions normalised to the unit box.
    pub normalised: Vec<Vector3<f64>>,
    /// Unit direction of each vertex's extreme (zero for a vertex at the centroid).
    pub directions: Vec<Vector3<f64>>,
    /// The assignment rule.
    pub assignment: Assignment,
    /// Points within this distance (m) of a cell's furthest along its direction make its
    /// extreme (their mean); 0 takes the furthest point alone. Not used by the corner rule.
    pub tie: f64,
}

/// A vertex set that has no extreme-point layout.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LayoutError {
    /// No vertices, or more than the blocks carry.
    #[error("expected 1 ..= {max} vertices, got {got}")]
    Count {
        /// Given.
        got: usize,
        /// Largest allowed.
        max: usize,
    },
    /// The vertices span no volume.
    #[error("the vertices are flat along axis {axis}: no box to normalise by")]
    Flat {
        /// 0, 1 or 2.
        axis: usize,
    },
}

impl VertexLayout {
    /// The layout of rest vertices `rest` (at most `max` of them).
    pub fn new(rest: &[[f64; 3]], max: usize) -> Result<Self, LayoutError> {
        if rest.is_empty() || rest.len() > max {
            return Err(LayoutError::Count {
                got: rest.len(),
                max,
            });
        }
        let rest: Vec<Vector3<f64>> = rest.iter().map(|r| Vector3::from(*r)).collect();
        let (lo, hi) = bounds(rest.iter());
        for axis in 0..3 {
            if hi[axis] - lo[axis] <= 1e-12 * (1.0 + hi[axis].abs()) {
                return Err(LayoutError::Flat { axis });
            }
        }
        let normalised: Vec<Vector3<f64>> = rest
            .iter()
            .map(|r| (r - lo).component_div(&(hi - lo)))
            .collect();
        let centroid = normalised.iter().sum::<Vector3<f64>>() / normalised.len() as f64;
        let near = |a: f64, b: f64| (a - b).abs() < 1e-9;
        let directions = normalised
            .iter()
            .map(|u| {
                let d = u - centroid;
                if d.norm() < 1e-9 {
                    Vector3::zeros()
                } else {
                    d.normalize()
                }
            })
            .collect();
        let corners = normalised.len() == 8
            && normalised
                .iter()
                .all(|u| u.iter().all(|c| near(*c, 0.0) || near(*c, 1.0)));
        let lattice = lattice_counts(&normalised);
        let assignment = if corners {
            Assignment::Corners
        } else if let Some(counts) = lattice {
            Assignment::Lattice(counts)
        } else {
            Assignment::Voronoi
        };
        Ok(Self {
            rest,
            normalised,
            directions,
            assignment,
            tie: 0.0,
        })
    }

    /// This layout with extremes averaged over the points within `tie` (m) of the furthest.
    pub fn with_tie(mut self, tie: f64) -> Self {
        self.tie = tie.max(0.0);
        self
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when there are none (never, once built).
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// The vertex whose cell holds the point with normalised coordinates `u`.
    pub fn cell_of(&self, u: &Vector3<f64>) -> usize {
        match self.assignment {
            Assignment::Corners => (0..8)
                .min_by(|&a, &b| {
                    (self.normalised[a] - u)
                        .norm_squared()
                        .total_cmp(&(self.normalised[b] - u).norm_squared())
                })
                .unwrap_or(0),
            Assignment::Lattice([nx, ny, nz]) => {
                let q = |c: f64, n: usize| {
                    let s = (n - 1) as f64;
                    ((c * s).round().clamp(0.0, s)) as usize
                };
                q(u[0], nx) + nx * (q(u[1], ny) + ny * q(u[2], nz))
            }
            Assignment::Voronoi => (0..self.normalised.len())
                .min_by(|&a, &b| {
                    (self.normalised[a] - u)
                        .norm_squared()
                        .total_cmp(&(self.normalised[b] - u).norm_squared())
                })
                .unwrap_or(0),
        }
    }
}

/// The per-axis counts when the normalised vertices are a full lattice (index i + n_x(j +
/// n_y k), at least one count ≥ 3: the 2 × 2 × 2 box is the corner rule's).
fn lattice_counts(normalised: &[Vector3<f64>]) -> Option<[usize; 3]> {
    let near = |a: f64, b: f64| (a - b).abs() < 1e-9;
    let mut counts = [0usize; 3];
    for (axis, count) in counts.iter_mut().enumerate() {
        let mut values: Vec<f64> = normalised.iter().map(|u| u[axis]).collect();
        values.sort_by(f64::total_cmp);
        values.dedup_by(|a, b| near(*a, *b));
        *count = values.len();
    }
    let [nx, ny, nz] = counts;
    if counts.iter().any(|&c| c < 2)
        || counts.iter().all(|&c| c == 2)
        || nx * ny * nz != normalised.len()
    {
        return None;
    }
    let on_grid = normalised.iter().enumerate().all(|(idx, u)| {
        let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
        near(u[0], i as f64 / (nx - 1) as f64)
            && near(u[1], j as f64 / (ny - 1) as f64)
            && near(u[2], k as f64 / (nz - 1) as f64)
    });
    on_grid.then_some(counts)
}

/// Component-wise bounds of a set of vectors.
pub fn bounds<'a>(points: impl Iterator<Item = &'a Vector3<f64>>) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}
