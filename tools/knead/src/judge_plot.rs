//! The judge's picture of a flatten run: the top surface's height map at the start and at the
//! end (heat maps on one colour scale, 5 mm columns, world x and y in mm), and the column p90
//! and max over scene time against the target's limits. Push runs get the centroid error over
//! time.

use std::path::Path;

use knead_judge::{COLUMN, HeightMap, Judge, JudgeTask};
use plotters::prelude::*;
use plotters::style::FontFamily;

use crate::plot::{COLOURS, ensure_font};

/// A colour for `t` in [0, 1] (a perceptually ordered blue → yellow ramp).
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = t.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if t <= b {
            let f = (t - a) / (b - a);
            let c: [f64; 3] = std::array::from_fn(|k| ca[k] + f * (cb[k] - ca[k]));
            return RGBColor(c[0] as u8, c[1] as u8, c[2] as u8);
        }
    }
    RGBColor(253, 231, 37)
}

fn map_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    map: &HeightMap,
    extent: ([f64; 2], [f64; 2]),
    scale: (f64, f64),
) -> Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FontFamily::SansSerif, 16))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(extent.0[0]..extent.1[0], extent.0[1]..extent.1[1])
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (mm)")
        .y_desc("y (mm)")
        .label_style((FontFamily::SansSerif, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    let c = COLUMN * 1e3;
    let cells = (0..map.ny).flat_map(|j| (0..map.nx).map(move |i| (i, j)));
    chart
        .draw_series(cells.filter_map(|(i, j)| {
            let h = map.get(i, j);
            if h.is_nan() {
                return None;
            }
            let x = (map.origin[0] + i as i64) as f64 * c;
            let y = (map.origin[1] + j as i64) as f64 * c;
            let t = (h * 1e3 - scale.0) / (scale.1 - scale.0).max(1e-9);
            Some(Rectangle::new([(x, y), (x + c, y + c)], ramp(t).filled()))
        }))
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    scale: (f64, f64),
) -> Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .caption("height (mm)", (FontFamily::SansSerif, 13))
        .margin_top(40)
        .margin_bottom(46)
        .margin_right(8)
        .y_label_area_size(34)
        .build_cartesian_2d(0.0..1.0, scale.0..scale.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style((FontFamily::SansSerif, 12))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    let steps = 64;
    let dy = (scale.1 - scale.0) / steps as f64;
    chart
        .draw_series((0..steps).map(|k| {
            let y = scale.0 + k as f64 * dy;
            Rectangle::new(
                [(0.0, y), (1.0, y + dy)],
                ramp(k as f64 / steps as f64).filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws `judge`'s picture into `path`; `title` names the run.
pub fn draw(path: &Path, title: &str, judge: &Judge) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (1560, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, (FontFamily::SansSerif, 20))
        .map_err(|e| e.to_string())?;
    let frames = judge.frames();
    match judge.task() {
        JudgeTask::Flatten {
            target, tolerance, ..
        } => {
            let (start, end) = judge.maps().ok_or("the run has no frame to draw")?;
            let cols = root.split_by_breakpoints([470, 940, 1020], [] as [u32; 0]);
            let (lo, hi) = extent(&[start, end]);
            let heights = start
                .occupied_sorted()
                .iter()
                .chain(end.occupied_sorted())
                .map(|h| h * 1e3);
            let (h0, h1) = heights.fold((f64::MAX, f64::MIN), |(a, b), h| (a.min(h), b.max(h)));
            let scale = (h0.min(target * 1e3).floor(), h1.ceil().max(h0 + 1.0));
            let t0 = frames.first().map_or(0.0, |f| f.time);
            let t1 = frames.last().map_or(0.0, |f| f.time);
            map_panel(
                &cols[0],
                &format!("top surface at {t0:.2} s (start)"),
                start,
                (lo, hi),
                scale,
            )?;
            map_panel(
                &cols[1],
                &format!("top surface at {t1:.2} s (end)"),
                end,
                (lo, hi),
                scale,
            )?;
            colour_bar(&cols[2], scale)?;
            let p90: Vec<(f64, f64)> = frames
                .iter()
                .filter_map(|f| f.flatten.map(|m| (f.time, m.p90 * 1e3)))
                .collect();
            let max: Vec<(f64, f64)> = frames
                .iter()
                .filter_map(|f| f.flatten.map(|m| (f.time, m.max * 1e3)))
                .collect();
            let limits = [
                ("p90 limit (target + tolerance)", (target + tolerance) * 1e3),
                (
                    "max limit (target + 2 tolerance)",
                    (target + 2.0 * tolerance) * 1e3,
                ),
            ];
            let y_hi = max.iter().map(|p| p.1).fold(limits[1].1, f64::max) + 1.0;
            let y_lo = p90.iter().map(|p| p.1).fold(target * 1e3, f64::min) - 1.0;
            let mut chart = ChartBuilder::on(&cols[3])
                .caption(
                    "column p90 and max over time (lower is better)",
                    (FontFamily::SansSerif, 16),
                )
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(t0..t1.max(t0 + 1e-3), y_lo..y_hi)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("scene time (s)")
                .y_desc("height (mm)")
                .label_style((FontFamily::SansSerif, 12))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .draw()
                .map_err(|e| e.to_string())?;
            for (i, (label, pts)) in [("column p90", &p90), ("column max", &max)]
                .into_iter()
                .enumerate()
            {
                let c = COLOURS[i];
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(|e| e.to_string())?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
            }
            for (i, (label, y)) in limits.into_iter().enumerate() {
                let c = COLOURS[i].mix(0.6);
                chart
                    .draw_series(DashedLineSeries::new(
                        [(t0, y), (t1, y)],
                        6,
                        4,
                        c.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(label)
                    .legend(move |(x, yy)| PathElement::new(vec![(x, yy), (x + 18, yy)], c));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FontFamily::SansSerif, 12))
                .draw()
                .map_err(|e| e.to_string())?;
        }
        JudgeTask::Push { tolerance, .. } => {
            let err: Vec<(f64, f64)> = frames
                .iter()
                .filter_map(|f| f.push.map(|m| (f.time, m.error * 1e3)))
                .collect();
            let t0 = err.first().map_or(0.0, |p| p.0);
            let t1 = err.last().map_or(1.0, |p| p.0);
            let y1 = err.iter().map(|p| p.1).fold(tolerance * 1e3, f64::max) * 1.1;
            let mut chart = ChartBuilder::on(&root)
                .caption(
                    "centroid error over time (lower is better)",
                    (FontFamily::SansSerif, 16),
                )
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(t0..t1.max(t0 + 1e-3), 0.0..y1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("scene time (s)")
                .y_desc("centroid error (mm)")
                .label_style((FontFamily::SansSerif, 12))
                .draw()
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(err, COLOURS[0].stroke_width(2)))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(DashedLineSeries::new(
                    [(t0, tolerance * 1e3), (t1, tolerance * 1e3)],
                    6,
                    4,
                    COLOURS[1].stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
        }
    }
    root.present().map_err(|e| e.to_string())
}

/// The x, y extent (mm) covering every map, square.
fn extent(maps: &[&HeightMap]) -> ([f64; 2], [f64; 2]) {
    let c = COLUMN * 1e3;
    let mut lo = [f64::MAX; 2];
    let mut hi = [f64::MIN; 2];
    for m in maps {
        lo[0] = lo[0].min(m.origin[0] as f64 * c);
        lo[1] = lo[1].min(m.origin[1] as f64 * c);
        hi[0] = hi[0].max((m.origin[0] + m.nx as i64) as f64 * c);
        hi[1] = hi[1].max((m.origin[1] + m.ny as i64) as f64 * c);
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * c;
    let mid = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    (
        [mid[0] - 0.5 * span, mid[1] - 0.5 * span],
        [mid[0] + 0.5 * span, mid[1] + 0.5 * span],
    )
}
