//! The candidate EE positions of one planning cycle (sampling-based C3+, after Venkatesh et
//! al., RA-L 2025, and Push Anything, ICRA 2026): index 0 is the EE where it is; while
//! repositioning, index 1 is the move's target; then `samples` new positions drawn from the
//! network's surface:
//!
//! - **flatten**: over the top layer — its vertices, the midpoints of the joints between
//!   them and the centroids of the surface faces among them — the sphere `sample_gap` above
//!   the site, drawn with probability ∝ (height above the target + 0.5 mm)², so the high
//!   parts of the dough are tried most, and moved off the site by up to `sample_jitter`
//!   (uniform over a disc), so that over the cycles the sphere is also tried over the rims
//!   a press leaves between the sites;
//! - **push**: around the block at mid-height (at least 2 mm above the table), the sphere
//!   `sample_gap` off the vertices' extent, at angles within ±30° of straight behind the
//!   block (seen from the target).
//!
//! A sample's EE velocity is zero (a repositioning move ends at rest); samples outside the
//! bridge's workspace are dropped. The draw is a pure function of the seed, the cycle count
//! and the estimate, so a replay draws the same samples.

use knead_model::scene_task::TaskKind;

use crate::task_cost::{TaskCost, centroid};

/// What a candidate is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CandidateKind {
    /// The EE's current state.
    Current,
    /// The current repositioning target.
    Target,
    /// A new sample.
    Sample,
}

/// One candidate EE state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// EE position (m).
    pub position: [f64; 3],
    /// EE velocity (m/s).
    pub velocity: [f64; 3],
    /// Which.
    pub kind: CandidateKind,
}

/// Where samples may go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleSpace {
    /// Sphere radius (m).
    pub radius: f64,
    /// Gap between the sphere and the dough at a sample (m).
    pub gap: f64,
    /// Flatten: the largest offset of a sample from its site (m), uniform over a disc.
    pub jitter: f64,
    /// Table height (m).
    pub table: f64,
    /// Workspace box of the EE centre (m).
    pub workspace_min: [f64; 3],
    /// See `workspace_min`.
    pub workspace_max: [f64; 3],
}

/// A small, fast, seedable generator (SplitMix64): the draw must not depend on anything but
/// its seed.
#[derive(Debug, Clone)]
pub struct SplitMix(u64);

impl SplitMix {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix(seed)
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// The sites of the top layer: each top vertex, the midpoint of each joint between two top
/// vertices and the centroid of each surface face of three top vertices.
fn flatten_sites(
    cost: &TaskCost,
    joints: &[(usize, usize)],
    faces: &[[usize; 3]],
    vertices: &[f64],
) -> Vec<[f64; 3]> {
    let p = |i: usize| [vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]];
    let on_top = |i: &usize| cost.top.contains(i);
    let mut sites: Vec<[f64; 3]> = cost.top.iter().map(|&i| p(i)).collect();
    for &(a, b) in joints {
        if on_top(&a) && on_top(&b) {
            let (pa, pb) = (p(a), p(b));
            sites.push(std::array::from_fn(|k| 0.5 * (pa[k] + pb[k])));
        }
    }
    for f in faces.iter().filter(|f| f.iter().all(on_top)) {
        let (pa, pb, pc) = (p(f[0]), p(f[1]), p(f[2]));
        sites.push(std::array::from_fn(|k| (pa[k] + pb[k] + pc[k]) / 3.0));
    }
    sites
}

/// A flatten sample moved off its site `s` by up to `space.jitter`, uniformly over a disc,
/// and lifted clear of every site within the sphere's radius of where it lands: the sample
/// is an EE position a move ends at, above the dough, never in it. It is not kept inside
/// the top vertices' extent: they sit over their cells' middles, and the rims a press
/// leaves at the block's edge lie beyond them (a sample off the dough predicts no gain and
/// is not chosen).
fn jittered(s: [f64; 3], sites: &[[f64; 3]], space: &SampleSpace, rng: &mut SplitMix) -> [f64; 3] {
    let (rho, phi) = (
        space.jitter * rng.uniform().sqrt(),
        std::f64::consts::TAU * rng.uniform(),
    );
    let (x, y) = (s[0] + rho * phi.cos(), s[1] + rho * phi.sin());
    let r = space.radius;
    let z = sites
        .iter()
        .filter_map(|t| {
            let d = (t[0] - x).hypot(t[1] - y);
            (d < r).then(|| t[2] + (r * r - d * d).sqrt())
        })
        .fold(s[2] + r, f64::max);
    [x, y, z + space.gap]
}

/// `count` samples for the estimate's vertex positions (3 per vertex) in cycle `cycle`.
#[allow(clippy::too_many_arguments)]
pub fn draw_samples(
    cost: &TaskCost,
    joints: &[(usize, usize)],
    faces: &[[usize; 3]],
    vertices: &[f64],
    space: &SampleSpace,
    count: usize,
    seed: u64,
    cycle: u64,
) -> Vec<Candidate> {
    let mut rng = SplitMix::new(seed ^ cycle.wrapping_mul(0xA24B_AED4_963E_E407));
    let inside = |p: &[f64; 3]| {
        (0..3).all(|k| p[k] >= space.workspace_min[k] && p[k] <= space.workspace_max[k])
    };
    let mut out = Vec::with_capacity(count);
    match cost.kind {
        TaskKind::Flatten => {
            let sites = flatten_sites(cost, joints, faces, vertices);
            let mut weight: Vec<f64> = sites
                .iter()
                .map(|s| ((s[2] - cost.target_height).max(0.0) + 5e-4).powi(2))
                .collect();
            for _ in 0..count.min(sites.len()) {
                let total: f64 = weight.iter().sum();
                if total <= 0.0 {
                    break;
                }
                let mut pick = rng.uniform() * total;
                let mut chosen = weight.len() - 1;
                for (i, w) in weight.iter().enumerate() {
                    if pick < *w {
                        chosen = i;
                        break;
                    }
                    pick -= w;
                }
                weight[chosen] = 0.0;
                let s = sites[chosen];
                let position = if space.jitter > 0.0 {
                    jittered(s, &sites, space, &mut rng)
                } else {
                    [s[0], s[1], s[2] + space.radius + space.gap]
                };
                if inside(&position) {
                    out.push(Candidate {
                        position,
                        velocity: [0.0; 3],
                        kind: CandidateKind::Sample,
                    });
                }
            }
        }
        TaskKind::Push => {
            let c = centroid(vertices);
            let top = vertices
                .chunks_exact(3)
                .map(|p| p[2])
                .fold(f64::MIN, f64::max);
            let z =
                (space.table + 0.5 * (top - space.table)).max(space.table + space.radius + 0.002);
            let goal = (cost.target[1] - c[1]).atan2(cost.target[0] - c[0]);
            for _ in 0..count {
                let theta = goal
                    + std::f64::consts::PI
                    + (rng.uniform() - 0.5) * std::f64::consts::FRAC_PI_3;
                let d = [theta.cos(), theta.sin()];
                let extent = vertices
                    .chunks_exact(3)
                    .map(|p| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1])
                    .fold(0.0, f64::max);
                let r = extent + space.radius + space.gap;
                let position = [c[0] + r * d[0], c[1] + r * d[1], z];
                if inside(&position) {
                    out.push(Candidate {
                        position,
                        velocity: [0.0; 3],
                        kind: CandidateKind::Sample,
                    });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cost, the joints, the faces and the vertices of a top layer.
    type TopLayer = (TaskCost, Vec<(usize, usize)>, Vec<[usize; 3]>, Vec<f64>);

    /// A 3 × 3 top layer 40 mm up, 20 mm apart (vertex 4, the middle, 4 mm higher), its 12
    /// joints, four of its faces, and the cost that makes it the top.
    fn top_layer() -> TopLayer {
        let mut vertices = Vec::new();
        for j in 0..3 {
            for i in 0..3 {
                let z = if i == 1 && j == 1 { 0.044 } else { 0.04 };
                vertices.extend([0.02 * (i as f64 - 1.0), 0.02 * (j as f64 - 1.0), z]);
            }
        }
        let mut joints = Vec::new();
        for j in 0..3 {
            for i in 0..2 {
                joints.push((3 * j + i, 3 * j + i + 1)); // along x
                joints.push((j + 3 * i, j + 3 * (i + 1))); // along y
            }
        }
        let faces = vec![[0, 1, 4], [1, 2, 4], [3, 4, 6], [4, 7, 6]];
        let cost = TaskCost {
            kind: TaskKind::Flatten,
            top: (0..9).collect(),
            target_height: 0.025,
            target: [0.0; 2],
            tolerance: 0.003,
            vertex_weight: 400.0,
            velocity_weight: 1.0,
            force_weight: 0.01,
            terminal_weight: 10.0,
        };
        (cost, joints, faces, vertices)
    }

    fn space(jitter: f64) -> SampleSpace {
        SampleSpace {
            radius: 0.02,
            gap: 0.002,
            jitter,
            table: 0.0,
            workspace_min: [-0.3, -0.3, 0.0],
            workspace_max: [0.3, 0.3, 0.4],
        }
    }

    /// The x–y distance from `p` to the nearest site, and that site's height.
    fn nearest_site(sites: &[[f64; 3]], p: &[f64; 3]) -> (f64, f64) {
        sites
            .iter()
            .map(|s| ((s[0] - p[0]).hypot(s[1] - p[1]), s[2]))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap()
    }

    #[test]
    fn without_jitter_every_sample_is_on_a_site() {
        let (cost, joints, faces, v) = top_layer();
        let sites = flatten_sites(&cost, &joints, &faces, &v);
        for cycle in 0..20 {
            let samples = draw_samples(&cost, &joints, &faces, &v, &space(0.0), 4, 7, cycle);
            assert_eq!(samples.len(), 4);
            for s in &samples {
                let (d, z) = nearest_site(&sites, &s.position);
                assert!(d < 1e-12, "{d}");
                assert!((s.position[2] - (z + 0.022)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn jitter_spreads_samples_uniformly_over_its_disc_above_the_dough() {
        // The vertices only (no joints or faces), all but the middle one far below the
        // target: nearly every draw is the middle vertex, and those within 10 mm of it are
        // its (the others are 20 mm away).
        let (cost, _, _, mut v) = top_layer();
        for i in (0..9).filter(|&i| i != 4) {
            v[3 * i + 2] = 0.0;
        }
        let (site, jitter) = ([0.0, 0.0, 0.044], 0.01);
        let (mut count, mut inner) = (0, 0);
        for cycle in 0..400 {
            let samples = draw_samples(&cost, &[], &[], &v, &space(jitter), 1, 7, cycle);
            let again = draw_samples(&cost, &[], &[], &v, &space(jitter), 1, 7, cycle);
            assert_eq!(samples, again, "the draw is a function of seed and cycle");
            for s in &samples {
                let d = (s.position[0] - site[0]).hypot(s.position[1] - site[1]);
                if d > jitter + 1e-12 {
                    continue; // another vertex's
                }
                assert!(d > 1e-6, "not moved");
                assert!((s.position[2] - (site[2] + 0.022)).abs() < 1e-12);
                count += 1;
                inner += usize::from(d < jitter / 2f64.sqrt());
            }
        }
        assert!(count >= 390, "{count} of 400 from the middle vertex");
        // Uniform over the disc: half its area, so half the samples, within r/√2 (±5σ).
        let half = count / 2;
        assert!(inner.abs_diff(half) <= 50, "{inner} of {count} within r/√2");
    }

    #[test]
    fn a_jittered_sample_is_clear_of_the_sites_under_it() {
        let (cost, joints, faces, v) = top_layer();
        let (sites, r, jitter) = (flatten_sites(&cost, &joints, &faces, &v), 0.02, 0.03);
        for cycle in 0..200 {
            for s in draw_samples(&cost, &joints, &faces, &v, &space(jitter), 4, 7, cycle) {
                let p = s.position;
                for t in &sites {
                    let d2 = (t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2) + (t[2] - p[2]).powi(2);
                    assert!(d2.sqrt() >= r - 1e-12, "{p:?} is in the dough at {t:?}");
                }
            }
        }
    }
}
