//! Which external contacts the planner's LCS models: **only those that can close within the
//! horizon**. An EE–vertex pair is kept when its gap |p_ee − p_v| − r is below
//! `ee_contact_margin` plus the distance the pair's closing speed covers in the horizon; a
//! vertex–table pair when the vertex's height above the table is below
//! `table_contact_margin` plus its downward speed times the horizon. With pruning off every
//! pair is kept (n_c = 2N). The kept set travels in the plan (`contacts_kept`: bit i for the
//! EE–vertex pair of vertex i, bit 64 + i for vertex i on the table) and in the log.

use knead_blocks::capacity::MAX_VERTICES;
use knead_model::world::{ContactSet, World};

/// Pruning parameters (from the scene's `[planner]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PruneSettings {
    /// Prune at all.
    pub enabled: bool,
    /// EE–vertex gap margin (m).
    pub ee_margin: f64,
    /// Vertex height margin above the table (m).
    pub table_margin: f64,
    /// The horizon's duration (s).
    pub horizon_s: f64,
}

/// The contacts to model at positions `q` and velocities `v` (world layout).
pub fn select_contacts(world: &World, q: &[f64], v: &[f64], s: &PruneSettings) -> ContactSet {
    if !s.enabled {
        return ContactSet::all(world);
    }
    let n = world.vertices();
    let ee = [q[3 * n], q[3 * n + 1], q[3 * n + 2]];
    let ee_v = [v[3 * n], v[3 * n + 1], v[3 * n + 2]];
    let mut set = ContactSet::default();
    for i in 0..n {
        let d: [f64; 3] = std::array::from_fn(|k| ee[k] - q[3 * i + k]);
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let gap = dist - world.ee_radius;
        // Closing speed: the relative velocity against the pair's normal (vertex → EE).
        let closing = if dist > 1e-12 {
            -(0..3)
                .map(|k| (ee_v[k] - v[3 * i + k]) * d[k] / dist)
                .sum::<f64>()
        } else {
            0.0
        };
        if gap < s.ee_margin + closing.max(0.0) * s.horizon_s {
            set.ee_vertex.push(i);
        }
        let height = q[3 * i + 2] - world.table_height;
        if height < s.table_margin + (-v[3 * i + 2]).max(0.0) * s.horizon_s {
            set.table.push(i);
        }
    }
    set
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
    words
}
