//! The background grid: a dense box of nodes around the particles' bounding box plus a margin,
//! moved and grown as the dough moves. Each worker scatters into its own copy; the copies are
//! summed in a fixed order, so results do not depend on thread timing.

/// Nodes of margin on every side beyond the particles' stencils, so small motions do not
/// force a resize every substep.
pub(crate) const MARGIN: i64 = 3;

/// One node: momentum (then velocity) x y z and mass.
pub(crate) type Node = [f64; 4];

/// The grid's placement and its per-worker buffers.
#[derive(Debug)]
pub(crate) struct Grid {
    /// Global index of local node (0, 0, 0); node (i, j, k) sits at (origin + (i, j, k))·Δx.
    pub origin: [i64; 3],
    /// Nodes per axis.
    pub dims: [usize; 3],
    /// One buffer per worker; buffer 0 holds the reduced grid after the grid phase.
    pub buffers: Vec<Vec<Node>>,
}

impl Grid {
    pub fn new(workers: usize) -> Self {
        Self {
            origin: [0; 3],
            dims: [0; 3],
            buffers: (0..workers).map(|_| Vec::new()).collect(),
        }
    }

    /// Number of nodes in use.
    pub fn nodes(&self) -> usize {
        self.dims.iter().product()
    }

    /// Makes the grid cover the stencils of bases `lo ..= hi` (global, per axis). Returns true
    /// when it moved. Allocates only when the node count exceeds every earlier one.
    pub fn cover(&mut self, lo: [i64; 3], hi: [i64; 3]) -> bool {
        let inside = (0..3)
            .all(|i| lo[i] >= self.origin[i] && hi[i] + 2 < self.origin[i] + self.dims[i] as i64);
        let needed: [usize; 3] = std::array::from_fn(|i| (hi[i] + 3 - lo[i]).max(1) as usize);
        // Shrink only when far too large, so clearing stays proportional to the dough.
        let oversized = (0..3).any(|i| self.dims[i] > 2 * (needed[i] + 2 * MARGIN as usize));
        if inside && !oversized {
            return false;
        }
        self.origin = std::array::from_fn(|i| lo[i] - MARGIN);
        self.dims = std::array::from_fn(|i| needed[i] + 2 * MARGIN as usize);
        let nodes = self.nodes();
        for b in &mut self.buffers {
            if b.len() < nodes {
                b.resize(nodes, [0.0; 4]);
            }
        }
        true
    }
}
