//! The estimator's core: vertex positions from a cloud, velocities by a filtered difference,
//! a quality figure, and an honest refusal when the cloud is too thin.
//!
//! From particle clouds the vertices are the exact extreme points. From a depth cloud:
//! * each extreme is robust ([`RobustSettings`]): isolated points are ignored and the first
//!   few supported candidates averaged;
//! * the cloud's points lie on splat surfaces, `splat_radius` beyond the particle centres the
//!   truth is measured at: each extreme is moved back by that radius along its direction;
//! * the bottom face is occluded: a vertex whose direction points down sits at
//!   `table_height + bottom_offset` (the lowest particle layer on the table), and its x and y
//!   are the robust extremes of the lower half of the visible points along ±x and ±y
//!   separately (or of all of them, when the lower half is hidden too): along the diagonal the
//!   two visible side faces tie across the hidden edge;
//! * the EE sphere is in the picture ([`VertexEstimator::update_masked`]): its points are
//!   removed by its reported pose, and a vertex it hides from the camera keeps its last seen
//!   position and is flagged occluded — never estimated from the dough beside the shadow.

use nalgebra::Vector3;

use crate::extreme::{RobustExtractor, RobustSettings, assign, bounds_of, extreme_points, point};
use crate::layout::VertexLayout;
use crate::mask::EeMask;

/// Estimator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// Fewer points than this: no estimate (flagged). Default 50.
    pub min_points: usize,
    /// Weight of the newest difference in the velocity filter (0 … 1]. Default 0.5.
    pub velocity_alpha: f64,
    /// Table plane height (m), bounding the occluded bottom of depth clouds.
    pub table_height: f64,
    /// Height of the lowest particle layer's centres above the table (m): half the particle
    /// spacing for a block sampled on the table.
    pub bottom_offset: f64,
    /// Radius of the camera's splats (m), undone on depth clouds.
    pub splat_radius: f64,
    /// Robust extremes on depth clouds.
    pub robust: RobustSettings,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            min_points: 50,
            velocity_alpha: 0.5,
            table_height: 0.0,
            bottom_offset: 0.001875,
            splat_radius: 0.001875,
            robust: RobustSettings::default(),
        }
    }
}

/// One frame's estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The cloud was too thin: positions are the last good ones (or the rest layout) and must
    /// not be planned on.
    pub too_few_points: bool,
    /// Velocities are not valid yet (first good frame).
    pub no_velocity: bool,
    /// RMS over the points of how far each lies outside the vertices' bounding box (m): 0 when
    /// the vertex model encloses the cloud, growing as dough bulges beyond it, and with noise
    /// and outliers.
    pub quality: f64,
    /// Vertices whose cell held no point (placed at their rest site in the points' box).
    pub empty_cells: usize,
    /// Vertices the EE hid from the camera (see [`VertexEstimator::occluded`]).
    pub occluded: usize,
    /// Points the EE mask removed as the tool's own returns.
    pub masked_points: usize,
}

/// Vertex estimation with its scratch and filter state.
#[derive(Debug, Clone)]
pub struct VertexEstimator {
    layout: VertexLayout,
    settings: EstimatorSettings,
    positions: Vec<Vector3<f64>>,
    velocities: Vec<Vector3<f64>>,
    scratch: Vec<Vector3<f64>>,
    cells: Vec<u16>,
    robust: RobustExtractor,
    last_time: Option<f64>,
    /// Per vertex: hidden behind the EE in the latest frame.
    occluded: Vec<bool>,
    /// The cloud without the EE's points (capacity for a full block, so masking never
    /// allocates).
    kept: Vec<f64>,
}

impl VertexEstimator {
    /// An estimator for `layout`; positions start at the rest layout.
    pub fn new(layout: VertexLayout, settings: EstimatorSettings) -> Self {
        let m = layout.len();
        Self {
            positions: layout.rest.clone(),
            velocities: vec![Vector3::zeros(); m],
            scratch: vec![Vector3::zeros(); m],
            cells: Vec::with_capacity(1 << 15),
            robust: RobustExtractor::with_capacity(1 << 15),
            last_time: None,
            occluded: vec![false; m],
            kept: Vec::with_capacity(3 << 15),
            layout,
            settings,
        }
    }

    /// The layout.
    pub fn layout(&self) -> &VertexLayout {
        &self.layout
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// Latest vertex positions (m).
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// Latest vertex velocities (m/s).
    pub fn velocities(&self) -> &[Vector3<f64>] {
        &self.velocities
    }

    /// Per vertex, whether the EE hid it from the camera in the latest frame: its position is
    /// then the last one seen (its velocity decays toward zero) and must not be trusted as a
    /// measurement.
    pub fn occluded(&self) -> &[bool] {
        &self.occluded
    }

    /// Forgets the filter state (a scene-time reset).
    pub fn reset(&mut self) {
        self.last_time = None;
        self.velocities
            .iter_mut()
            .for_each(|v| *v = Vector3::zeros());
    }

    /// Estimates from `points` (interleaved x y z) taken at `time` (s); `depth` selects the
    /// camera-cloud rules over the exact particle rule.
    pub fn update(&mut self, points: &[f64], depth: bool, time: f64) -> Estimate {
        self.update_inner(points, depth, time, None, 0)
    }

    /// [`VertexEstimator::update`] for a cloud that may see the EE: the points `mask` covers
    /// are dropped first, and a vertex the sphere hides — its last position, or its new one
    /// within one further margin of the shadow, where the extreme was cut off by it — keeps
    /// its last position and is flagged in [`VertexEstimator::occluded`].
    pub fn update_masked(
        &mut self,
        points: &[f64],
        depth: bool,
        time: f64,
        mask: &EeMask,
    ) -> Estimate {
        let mut kept = std::mem::take(&mut self.kept);
        kept.resize(points.len(), 0.0);
        let n = mask.retain_dough(points, &mut kept);
        let masked = points.len() / 3 - n;
        let e = self.update_inner(&kept[..3 * n], depth, time, Some(mask), masked);
        self.kept = kept;
        e
    }

    fn update_inner(
        &mut self,
        points: &[f64],
        depth: bool,
        time: f64,
        mask: Option<&EeMask>,
        masked_points: usize,
    ) -> Estimate {
        let n = points.len() / 3;
        self.occluded.iter_mut().for_each(|o| *o = false);
        if n < self.settings.min_points || !points.iter().all(|p| p.is_finite()) {
            return Estimate {
                too_few_points: true,
                no_velocity: self.last_time.is_none(),
                quality: f64::NAN,
                empty_cells: self.layout.len(),
                occluded: 0,
                masked_points,
            };
        }
        let empty_cells = if depth {
            self.depth_extremes(points)
        } else {
            let mut out = std::mem::take(&mut self.scratch);
            let empty = extreme_points(&self.layout, points, &mut out, &mut self.cells);
            self.scratch = out;
            empty
        };
        if empty_cells == usize::MAX {
            return Estimate {
                too_few_points: true,
                no_velocity: self.last_time.is_none(),
                quality: f64::NAN,
                empty_cells: self.layout.len(),
                occluded: 0,
                masked_points,
            };
        }
        let mut occluded = 0;
        if let Some(m) = mask {
            for v in 0..self.layout.len() {
                if m.hides(&self.positions[v]) || m.hides_within(&self.scratch[v], m.margin) {
                    self.scratch[v] = self.positions[v];
                    self.occluded[v] = true;
                    occluded += 1;
                }
            }
        }
        let no_velocity = match self.last_time {
            Some(t0) if time > t0 => {
                let a = self.settings.velocity_alpha;
                let dt = time - t0;
                for ((v, new), old) in self
                    .velocities
                    .iter_mut()
                    .zip(&self.scratch)
                    .zip(&self.positions)
                {
                    *v = (new - old) / dt * a + *v * (1.0 - a);
                }
                false
            }
            _ => true,
        };
        self.positions.copy_from_slice(&self.scratch);
        self.last_time = Some(time);
        Estimate {
            too_few_points: false,
            no_velocity,
            quality: self.box_rms(points),
            empty_cells,
            occluded,
            masked_points,
        }
    }

    /// Depth-cloud vertices into `scratch`; `usize::MAX` when a needed extreme had too few
    /// supported points.
    fn depth_extremes(&mut self, points: &[f64]) -> usize {
        let s = self.settings;
        let floor = s.table_height + s.bottom_offset;
        let (lo, hi) = bounds_of(points);
        let mid = 0.5 * (hi.z + floor);
        let corners = self.layout.assignment == crate::layout::Assignment::Corners;
        if !corners {
            let lo = Vector3::new(lo.x, lo.y, floor);
            let span = (hi - lo).map(|v| if v > 0.0 { v } else { 1.0 });
            assign(&self.layout, points, &lo, &span, &mut self.cells);
        }
        let mut empty = 0;
        // For box corners the hidden bottom vertices share their per-axis extremes (±x, ±y of
        // the lower points): each is computed once per frame. Key: axis · 2 + (sign > 0).
        let mut axis_extremes: [Option<Option<f64>>; 4] = [None; 4];
        for v in 0..self.layout.len() {
            let d = self.layout.directions[v];
            let cells = &self.cells;
            let in_cell = |i: usize| corners || cells[i] as usize == v;
            let found = if d.norm_squared() == 0.0 {
                // A centre vertex: the mean of its cell's points.
                let (sum, k) = (0..points.len() / 3)
                    .filter(|&i| in_cell(i))
                    .fold((Vector3::zeros(), 0), |(s, k), i| {
                        (s + point(points, i), k + 1)
                    });
                (k > 0).then(|| sum / k as f64)
            } else if d.z < -1e-9 {
                let flat = Vector3::new(d.x, d.y, 0.0);
                if flat.norm() < 1e-9 {
                    // Straight down: below the cell's mean.
                    let (sum, k) = (0..points.len() / 3)
                        .filter(|&i| in_cell(i))
                        .fold((Vector3::zeros(), 0), |(s, k), i| {
                            (s + point(points, i), k + 1)
                        });
                    (k > 0).then(|| Vector3::new(sum.x / k as f64, sum.y / k as f64, floor))
                } else {
                    // Hidden bottom corner: x and y separately, from the lowest visible
                    // points along each axis (a diagonal would tie across the hidden edge).
                    let low = |i: usize| in_cell(i) && points[3 * i + 2] < mid;
                    let mut p = Vector3::new(0.0, 0.0, floor);
                    let mut ok = true;
                    for axis in 0..2 {
                        let mut dir = Vector3::zeros();
                        dir[axis] = d[axis].signum();
                        if d[axis].abs() < 1e-9 {
                            dir[axis] = 0.0;
                        }
                        if dir.norm_squared() == 0.0 {
                            continue;
                        }
                        let key = axis * 2 + usize::from(dir[axis] > 0.0);
                        let cached = if corners { axis_extremes[key] } else { None };
                        let value = match cached {
                            Some(v) => v,
                            None => {
                                let v = self
                                    .robust
                                    .extreme(points, low, &dir, &s.robust)
                                    .or_else(|| {
                                        self.robust.extreme(points, in_cell, &dir, &s.robust)
                                    })
                                    .map(|e| e[axis] - dir[axis] * s.splat_radius);
                                if corners {
                                    axis_extremes[key] = Some(v);
                                }
                                v
                            }
                        };
                        match value {
                            Some(x) => p[axis] = x,
                            None => ok = false,
                        }
                    }
                    ok.then_some(p)
                }
            } else {
                self.robust
                    .extreme(points, in_cell, &d, &s.robust)
                    .map(|e| e - d * s.splat_radius)
            };
            match found {
                Some(p) => self.scratch[v] = p,
                None if corners => return usize::MAX,
                None => {
                    self.scratch[v] = self.positions[v];
                    empty += 1;
                }
            }
        }
        empty
    }

    /// RMS of the points' distances outside the vertices' bounding box.
    fn box_rms(&self, points: &[f64]) -> f64 {
        let (lo, hi) = crate::layout::bounds(self.positions.iter());
        let mut sum = 0.0;
        let n = points.len() / 3;
        for i in 0..n {
            let p = point(points, i);
            sum += (lo - p)
                .sup(&(p - hi))
                .sup(&Vector3::zeros())
                .norm_squared();
        }
        (sum / n.max(1) as f64).sqrt()
    }
}
