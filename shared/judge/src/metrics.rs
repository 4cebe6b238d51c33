//! Per-frame measures of the dough: the top surface's height map (flatten) and the
//! footprint's centroid and principal axis (push).

/// Width of one height-map column (m): 5 mm, about 1.3 particle spacings of the default
/// resolution (Δx 7.5 mm, 2 particles per axis per cell), so every column inside the
/// footprint holds a particle.
pub const COLUMN: f64 = 0.005;

/// The top surface as a grid of columns, each the height of its highest particle centre
/// above the table (NaN where a column holds no particle). Column (i, j) covers
/// x ∈ [(i0 + i)·COLUMN, (i0 + i + 1)·COLUMN) and likewise y: the grid is aligned to the
/// world's origin, so maps of different frames compare cell by cell.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeightMap {
    /// Index of the first column along x and y (world x = index·COLUMN).
    pub origin: [i64; 2],
    /// Columns along x.
    pub nx: usize,
    /// Columns along y.
    pub ny: usize,
    /// Heights (m), row-major in y: `heights[j·nx + i]`.
    pub heights: Vec<f64>,
    sorted: Vec<f64>,
}

impl HeightMap {
    /// Height of column (i, j) (NaN when empty).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.heights[j * self.nx + i]
    }

    /// The heights of the columns that hold a particle, ascending.
    pub fn occupied_sorted(&self) -> &[f64] {
        &self.sorted
    }
}

/// Flatten measures of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlattenMetrics {
    /// Median column height (m above the table).
    pub p50: f64,
    /// 90th percentile of the column heights (m).
    pub p90: f64,
    /// Highest column (m).
    pub max: f64,
    /// Footprint: occupied columns × COLUMN² (m²).
    pub footprint: f64,
    /// Occupied columns.
    pub columns: usize,
    /// Particles in the frame.
    pub particles: usize,
}

/// The `p`-quantile (0 ≤ p ≤ 1) of ascending `sorted` by the nearest rank: the smallest
/// value with at least a fraction p of the values at or below it (NaN when empty).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn column(x: f64) -> i64 {
    (x / COLUMN).floor() as i64
}

/// Most columns a height map holds: 1 048 576, a 5.1 m square. Points spread wider are not
/// a dough on a table (a corrupt or foreign cloud): their measures are NaN, nothing is
/// allocated for them.
pub const MAX_MAP_COLUMNS: usize = 1 << 20;

/// The height map of `points` (x y z interleaved, world frame) above `table` into `map`,
/// and its measures. Non-finite points are skipped (and not counted); points spread over
/// more than [`MAX_MAP_COLUMNS`] columns give NaN measures and an empty map.
pub fn flatten_metrics(points: &[f64], table: f64, map: &mut HeightMap) -> FlattenMetrics {
    let mut lo = [i64::MAX; 2];
    let mut hi = [i64::MIN; 2];
    let mut particles = 0;
    for p in points.chunks_exact(3) {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        particles += 1;
        for a in 0..2 {
            let c = column(p[a]);
            lo[a] = lo[a].min(c);
            hi[a] = hi[a].max(c);
        }
    }
    map.heights.clear();
    map.sorted.clear();
    let span = |a: usize| (hi[a] as i128 - lo[a] as i128 + 1).max(0) as u128;
    if particles == 0 || span(0) * span(1) > MAX_MAP_COLUMNS as u128 {
        map.origin = [0, 0];
        map.nx = 0;
        map.ny = 0;
        return FlattenMetrics {
            p50: f64::NAN,
            p90: f64::NAN,
            max: f64::NAN,
            particles,
            ..FlattenMetrics::default()
        };
    }
    map.origin = lo;
    map.nx = (hi[0] - lo[0] + 1) as usize;
    map.ny = (hi[1] - lo[1] + 1) as usize;
    map.heights.resize(map.nx * map.ny, f64::NAN);
    for p in points.chunks_exact(3) {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        let i = (column(p[0]) - lo[0]) as usize;
        let j = (column(p[1]) - lo[1]) as usize;
        let h = &mut map.heights[j * map.nx + i];
        let z = p[2] - table;
        if h.is_nan() || z > *h {
            *h = z;
        }
    }
    map.sorted
        .extend(map.heights.iter().copied().filter(|h| !h.is_nan()));
    map.sorted.sort_by(f64::total_cmp);
    let s = &map.sorted;
    FlattenMetrics {
        p50: percentile(s, 0.5),
        p90: percentile(s, 0.9),
        max: *s.last().expect("a particle makes a column"),
        footprint: s.len() as f64 * COLUMN * COLUMN,
        columns: s.len(),
        particles,
    }
}

/// Push measures of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PushMetrics {
    /// Centroid of the particles (m).
    pub centroid: [f64; 3],
    /// Distance of the centroid's x, y to the target (m).
    pub error: f64,
    /// Yaw of the footprint's principal axis (rad, in (−π/2, π/2]): the direction of the
    /// largest variance of the particles' x, y.
    pub yaw: f64,
    /// 1 − λ_min/λ_max of that covariance: 0 for a round or square footprint, whose axis is
    /// then undefined (its yaw says nothing), toward 1 for an elongated one.
    pub anisotropy: f64,
    /// Particles in the frame.
    pub particles: usize,
}

/// Centroid, error against `target` and principal axis of `points` (x y z interleaved).
pub fn push_metrics(points: &[f64], target: [f64; 2]) -> PushMetrics {
    let mut n = 0usize;
    let mut c = [0.0; 3];
    for p in points.chunks_exact(3) {
        if p.iter().all(|v| v.is_finite()) {
            n += 1;
            for k in 0..3 {
                c[k] += p[k];
            }
        }
    }
    if n == 0 {
        return PushMetrics {
            centroid: [f64::NAN; 3],
            error: f64::NAN,
            yaw: f64::NAN,
            anisotropy: f64::NAN,
            particles: 0,
        };
    }
    let c = c.map(|v| v / n as f64);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points.chunks_exact(3) {
        if p.iter().all(|v| v.is_finite()) {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            sxx += dx * dx;
            syy += dy * dy;
            sxy += dx * dy;
        }
    }
    // Eigen-decomposition of the 2 × 2 covariance in closed form.
    let yaw = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mean = 0.5 * (sxx + syy);
    let radius = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (big, small) = (mean + radius, mean - radius);
    let anisotropy = if big > 0.0 { 1.0 - small / big } else { 0.0 };
    let (ex, ey) = (c[0] - target[0], c[1] - target[1]);
    PushMetrics {
        centroid: c,
        error: (ex * ex + ey * ey).sqrt(),
        yaw,
        anisotropy,
        particles: n,
    }
}
