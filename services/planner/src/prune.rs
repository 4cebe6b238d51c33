//! What one candidate's LCS models: **the parts of the network the sphere can act on within
//! the horizon**, in sets of fixed size, so every candidate of a scene has the same n_x and
//! m and the solvers' workspaces are sized once.
//!
//! - EE contacts: the `ee_contacts` surface faces nearest the sphere's centre, each at its
//!   point nearest the sphere (faces whose nearest points coincide, at a shared edge or
//!   vertex, count once; faces turned away from the sphere are not candidates) — the sphere
//!   presses the dough's surface, between vertices too; a network without faces (given by
//!   its joints) uses its nearest vertices;
//! - vertex–table contacts: the `table_contacts` lowest vertices (by default the network's
//!   bottom layer at rest, which carries the dough's weight);
//! - plastic joints with their slip: the `plastic_joints` series (or hardening) joints whose
//!   midpoints are nearest the sphere; the others are frozen as springs at their slip
//!   ([`knead_model::Network::freeze_joints`]): far from the sphere they stay elastic.
//!
//! Each set is kept in index order, so its bits in the plan (`contacts_kept`: bit i for the
//! EE–vertex pair of vertex i, bit 64 + i for vertex i on the table, bit 128 + f for the
//! EE–face pair of face f) mean the same whatever the distances. Whether the pruned contacts stay open is checked against the MPM truth
//! (`tests/closed_loop.rs`).

use knead_blocks::capacity::MAX_VERTICES;
use knead_model::world::{ContactSet, World};

/// Sizes of the modelled sets (from the scene's `[planner]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PruneSettings {
    /// EE–vertex contacts.
    pub ee_contacts: usize,
    /// Vertex–table contacts.
    pub table_contacts: usize,
    /// Series joints with a slip state.
    pub plastic_joints: usize,
}

/// The modelled contacts and plastic joints of one candidate.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Selection {
    /// Contacts.
    pub contacts: ContactSet,
    /// Joint indices (into the network's joints) kept with their slip, ascending.
    pub plastic: Vec<usize>,
}

/// The `n` indices of `0..len` with the smallest `key`, ascending by index (ties by index).
fn nearest(len: usize, n: usize, key: impl Fn(usize) -> f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..len).collect();
    order.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    order.truncate(n.min(len));
    order.sort_unstable();
    order
}

/// The selection for vertex positions `q` (world layout; the EE at `q[3N..3N+3]`).
pub fn select(world: &World, q: &[f64], s: &PruneSettings) -> Selection {
    let n = world.vertices();
    let ee = [q[3 * n], q[3 * n + 1], q[3 * n + 2]];
    let dist = |p: [f64; 3]| {
        let d: [f64; 3] = std::array::from_fn(|k| p[k] - ee[k]);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    let vertex = |i: usize| [q[3 * i], q[3 * i + 1], q[3 * i + 2]];
    let surface = &world.network.surface;
    let (ee_vertex, ee_face) = if surface.is_empty() {
        (nearest(n, s.ee_contacts, |i| dist(vertex(i))), Vec::new())
    } else {
        (Vec::new(), nearest_faces(world, q, ee, s.ee_contacts))
    };
    let table = nearest(n, s.table_contacts, |i| q[3 * i + 2]);
    let joints = &world.network.joints;
    let slip: Vec<usize> = world.network.slip_joints();
    let plastic = nearest(slip.len(), s.plastic_joints, |k| {
        let j = &joints[slip[k]];
        let (a, b) = (vertex(j.a), vertex(j.b));
        dist(std::array::from_fn(|c| 0.5 * (a[c] + b[c])))
    })
    .into_iter()
    .map(|k| slip[k])
    .collect();
    Selection {
        contacts: ContactSet {
            ee_vertex,
            ee_face,
            table,
        },
        plastic,
    }
}

/// The `contacts_kept` bit mask of a contact set.
pub fn kept_mask(set: &ContactSet) -> [u64; knead_blocks::capacity::MODE_WORDS] {
    let mut words = [0u64; knead_blocks::capacity::MODE_WORDS];
    let mut put = |bit: usize| words[bit / 64] |= 1 << (bit % 64);
    for &i in &set.ee_vertex {
        put(i);
    }
    for &i in &set.table {
        put(MAX_VERTICES + i);
    }
    for &f in &set.ee_face {
        if 2 * MAX_VERTICES + f < 64 * knead_blocks::capacity::MODE_WORDS {
            put(2 * MAX_VERTICES + f);
        }
    }
    words
}

/// The `count` front-facing surface faces nearest `ee`, one per distinct nearest point,
/// ascending by index.
fn nearest_faces(world: &World, q: &[f64], ee: [f64; 3], count: usize) -> Vec<usize> {
    use nalgebra::Vector3;
    let v = |i: usize| Vector3::new(q[3 * i], q[3 * i + 1], q[3 * i + 2]);
    let c = Vector3::from(ee);
    let mut faces: Vec<(f64, usize, Vector3<f64>)> = world
        .network
        .surface
        .iter()
        .enumerate()
        .filter_map(|(f, &[a, b, cc])| {
            let (pa, pb, pc) = (v(a), v(b), v(cc));
            let outward = (pb - pa).cross(&(pc - pa));
            let w = knead_model::assembly::nearest_on_triangle(&c, &pa, &pb, &pc);
            let point = pa * w[0] + pb * w[1] + pc * w[2];
            ((c - point).dot(&outward) >= 0.0).then(|| ((point - c).norm(), f, point))
        })
        .collect();
    faces.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut kept: Vec<(usize, Vector3<f64>)> = Vec::with_capacity(count);
    for (_, f, point) in faces {
        if kept.len() == count {
            break;
        }
        if kept.iter().all(|(_, p)| (p - point).norm() > 1e-6) {
            kept.push((f, point));
        }
    }
    let mut out: Vec<usize> = kept.into_iter().map(|(f, _)| f).collect();
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_keeps_index_order_and_breaks_ties_by_index() {
        let key = [3.0, 1.0, 2.0, 1.0, 0.5];
        assert_eq!(nearest(5, 3, |i| key[i]), vec![1, 3, 4]);
        assert_eq!(nearest(5, 9, |i| key[i]), vec![0, 1, 2, 3, 4]);
        assert_eq!(nearest(5, 0, |i| key[i]), Vec::<usize>::new());
    }
}
