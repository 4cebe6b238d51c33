//! Extreme points: exact ones of a particle set (the sim's truth, and the estimator on particle
//! clouds), and robust ones of a noisy camera cloud.

use nalgebra::Vector3;

use crate::layout::{Assignment, VertexLayout};

/// Point `i` of an interleaved x y z slice.
#[inline]
pub fn point(points: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(points[3 * i], points[3 * i + 1], points[3 * i + 2])
}

/// The layout's extreme points of `points` (interleaved x y z) into `out` (one per vertex).
/// Returns the number of vertices whose cell held no point; those are placed at their rest
/// site scaled into the points' bounding box. `cells` is scratch (one entry per point).
pub fn extreme_points(
    layout: &VertexLayout,
    points: &[f64],
    out: &mut [Vector3<f64>],
    cells: &mut Vec<u16>,
) -> usize {
    let n = points.len() / 3;
    let m = layout.len();
    let out = &mut out[..m];
    if n == 0 {
        return m;
    }
    if layout.assignment == Assignment::Corners {
        let mut best = [f64::NEG_INFINITY; 8];
        for i in 0..n {
            let p = point(points, i);
            for v in 0..8 {
                let s = layout.directions[v].dot(&p);
                if s > best[v] {
                    best[v] = s;
                    out[v] = p;
                }
            }
        }
        return 0;
    }
    let (lo, hi) = bounds_of(points);
    let span = (hi - lo).map(|s| if s > 0.0 { s } else { 1.0 });
    assign(layout, points, &lo, &span, cells);
    let mut best = [f64::NEG_INFINITY; crate::MAX_LAYOUT_VERTICES];
    let mut count = [0usize; crate::MAX_LAYOUT_VERTICES];
    for o in out.iter_mut() {
        *o = Vector3::zeros();
    }
    if let Assignment::Lattice(_) = layout.assignment {
        lattice_extremes(layout, points, cells, out, &mut count);
    } else {
        // The furthest extent per cell, then the mean of the points within `tie` of it.
        for (i, &c) in cells.iter().enumerate() {
            let c = c as usize;
            count[c] += 1;
            let d = &layout.directions[c];
            if d.norm_squared() == 0.0 {
                out[c] += point(points, i);
            } else {
                best[c] = best[c].max(d.dot(&point(points, i)));
            }
        }
        let mut tied = [0usize; crate::MAX_LAYOUT_VERTICES];
        for (i, &c) in cells.iter().enumerate() {
            let c = c as usize;
            let d = &layout.directions[c];
            if d.norm_squared() == 0.0 {
                continue;
            }
            let p = point(points, i);
            if d.dot(&p) >= best[c] - layout.tie {
                out[c] += p;
                tied[c] += 1;
            }
        }
        for c in 0..m {
            if tied[c] > 0 {
                out[c] /= tied[c] as f64;
            }
        }
    }
    let mut empty = 0;
    for v in 0..m {
        if count[v] == 0 {
            out[v] = lo + layout.normalised[v].component_mul(&span);
            empty += 1;
        } else if layout.directions[v].norm_squared() == 0.0
            && !matches!(layout.assignment, Assignment::Lattice(_))
        {
            out[v] /= count[v] as f64;
        }
    }
    empty
}

/// The lattice rule, axis by axis (see [`crate::layout`]): along an axis the rest direction
/// points out on, the tie-mean of the cell's extreme coordinate (z: the extreme itself);
/// along the others, the cell's mean. Fills `count` with the points per cell; a cell without points is left to the
/// caller.
fn lattice_extremes(
    layout: &VertexLayout,
    points: &[f64],
    cells: &[u16],
    out: &mut [Vector3<f64>],
    count: &mut [usize],
) {
    const M: usize = crate::MAX_LAYOUT_VERTICES;
    let sign = |c: usize, a: usize| {
        let d = layout.directions[c][a];
        if d > 1e-9 {
            1.0
        } else if d < -1e-9 {
            -1.0
        } else {
            0.0
        }
    };
    let mut mean = [[0.0f64; 3]; M];
    let mut best = [[f64::NEG_INFINITY; 3]; M];
    for (i, &c) in cells.iter().enumerate() {
        let c = c as usize;
        count[c] += 1;
        for a in 0..3 {
            let x = points[3 * i + a];
            mean[c][a] += x;
            let s = sign(c, a);
            if s != 0.0 {
                best[c][a] = best[c][a].max(s * x);
            }
        }
    }
    let mut tied_sum = [[0.0f64; 3]; M];
    let mut tied = [[0usize; 3]; M];
    // Heights are the extreme particle's own: a top vertex is its cell's highest point.
    let tie = [layout.tie, layout.tie, 0.0];
    for (i, &c) in cells.iter().enumerate() {
        let c = c as usize;
        for a in 0..3 {
            let s = sign(c, a);
            let x = points[3 * i + a];
            if s != 0.0 && s * x >= best[c][a] - tie[a] {
                tied_sum[c][a] += x;
                tied[c][a] += 1;
            }
        }
    }
    for c in 0..layout.len() {
        if count[c] == 0 {
            continue;
        }
        for a in 0..3 {
            out[c][a] = if tied[c][a] > 0 {
                tied_sum[c][a] / tied[c][a] as f64
            } else {
                mean[c][a] / count[c] as f64
            };
        }
    }
}

/// Bounds of an interleaved point slice.
pub fn bounds_of(points: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for c in points.chunks_exact(3) {
        let p = Vector3::new(c[0], c[1], c[2]);
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    (lo, hi)
}

/// Each point's vertex cell, normalising by the box `lo … lo + span`.
pub fn assign(
    layout: &VertexLayout,
    points: &[f64],
    lo: &Vector3<f64>,
    span: &Vector3<f64>,
    cells: &mut Vec<u16>,
) {
    cells.clear();
    for c in points.chunks_exact(3) {
        let u = (Vector3::new(c[0], c[1], c[2]) - lo).component_div(span);
        cells.push(layout.cell_of(&u) as u16);
    }
}

/// How a camera cloud's extremes are made robust to noise and outliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustSettings {
    /// Candidates: the `top` points furthest along the direction. Default 64.
    pub top: usize,
    /// A candidate counts only with at least `support_count` other candidates within
    /// `support_radius` (m): isolated outliers ("flying pixels") never do. Defaults 3, 4 mm.
    pub support_count: usize,
    /// See `support_count`.
    pub support_radius: f64,
    /// The extreme is the mean of the first `rank` supported candidates: averaging removes
    /// most of the +2σ bias the single furthest noisy point has. Default 4.
    pub rank: usize,
}

impl Default for RobustSettings {
    fn default() -> Self {
        Self {
            top: 64,
            support_count: 3,
            support_radius: 0.004,
            rank: 4,
        }
    }
}

/// Scratch for [`RobustExtractor::extreme`]; sized once, reused every frame.
#[derive(Debug, Clone, Default)]
pub struct RobustExtractor {
    scored: Vec<(f64, u32)>,
    candidates: Vec<Vector3<f64>>,
}

impl RobustExtractor {
    /// Scratch for clouds of up to `points` points.
    pub fn with_capacity(points: usize) -> Self {
        Self {
            scored: Vec::with_capacity(points),
            candidates: Vec::with_capacity(256),
        }
    }

    /// The robust extreme of the points `i` with `keep(i)` along unit `dir`, or `None` when
    /// too few are supported.
    pub fn extreme(
        &mut self,
        points: &[f64],
        keep: impl Fn(usize) -> bool,
        dir: &Vector3<f64>,
        s: &RobustSettings,
    ) -> Option<Vector3<f64>> {
        self.scored.clear();
        for i in 0..points.len() / 3 {
            if keep(i) {
                self.scored.push((-dir.dot(&point(points, i)), i as u32));
            }
        }
        let mut top = s.top.max(s.rank).min(self.scored.len());
        if top == 0 {
            return None;
        }
        let r2 = s.support_radius * s.support_radius;
        // Outliers can crowd the first candidates (flying pixels lie towards the camera): widen
        // the candidate set until enough supported points are found, or all were looked at.
        let mut sorted = 0;
        loop {
            if top < self.scored.len() {
                let rest = &mut self.scored[sorted..];
                rest.select_nth_unstable_by(top - sorted - 1, |a, b| a.0.total_cmp(&b.0));
            }
            self.scored[sorted..top]
                .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            sorted = top;
            self.candidates.clear();
            self.candidates.extend(
                self.scored[..top]
                    .iter()
                    .map(|&(_, i)| point(points, i as usize)),
            );
            let mut sum = Vector3::zeros();
            let mut taken = 0;
            for (a, p) in self.candidates.iter().enumerate() {
                let support = self
                    .candidates
                    .iter()
                    .enumerate()
                    .filter(|(b, q)| *b != a && (p - *q).norm_squared() <= r2)
                    .count();
                if support >= s.support_count {
                    sum += p;
                    taken += 1;
                    if taken == s.rank {
                        return Some(sum / taken as f64);
                    }
                }
            }
            if top == self.scored.len() || top >= MAX_CANDIDATES {
                return None;
            }
            top = (2 * top).min(self.scored.len()).min(MAX_CANDIDATES);
        }
    }
}

/// The widest candidate set [`RobustExtractor::extreme`] looks at (its support check is
/// quadratic in it).
pub const MAX_CANDIDATES: usize = 1024;
