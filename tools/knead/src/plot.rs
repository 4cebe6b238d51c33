//! PNG line plots with plotters, labelled with a TrueType font found on the machine
//! (DejaVu Sans, as Debian ships it).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontFamily, register_font};

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers the font once; an error names where it was looked for.
pub fn ensure_font() -> Result<(), String> {
    static FONT: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                return register_font("sans-serif", FontStyle::Normal, bytes)
                    .map_err(|_| format!("{p} is not a usable font"));
            }
        }
        Err(format!(
            "no font for plot labels: install Debian's fonts-dejavu-core (looked in {})",
            FONT_PATHS.join(", ")
        ))
    })
    .clone()
}

/// One named series of (x, y) points.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Points.
    pub points: &'a [(f64, f64)],
}

/// Draws `panels` side by side (one chart each) into `path`.
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[Series<'_>],
) -> Result<(), String> {
    ensure_font()?;
    let width = 360 * panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (width, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, (FontFamily::SansSerif, 20))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, series) in areas.iter().zip(panels) {
        let frame = Frame {
            caption: series.label,
            caption_size: 16,
            margin: 10,
            y_label_area: 48,
        };
        let mut chart = linear_chart(area, &frame, series.points.iter(), x_label, y_label)?;
        chart
            .draw_series(LineSeries::new(
                series.points.iter().copied(),
                BLUE.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Caption and spacing of one chart.
struct Frame<'a> {
    caption: &'a str,
    caption_size: u32,
    margin: u32,
    y_label_area: u32,
}

/// A chart on `area` with linear axes over the points' bounds, its caption and a labelled
/// mesh.
fn linear_chart<'a, 'p, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    frame: &Frame<'_>,
    points: impl Iterator<Item = &'p (f64, f64)>,
    x_label: &str,
    y_label: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let (x0, x1, y0, y1) = bounds(points);
    let mut chart = ChartBuilder::on(area)
        .caption(frame.caption, (FontFamily::SansSerif, frame.caption_size))
        .margin(frame.margin)
        .x_label_area_size(36)
        .y_label_area_size(frame.y_label_area)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FontFamily::SansSerif, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

fn bounds<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let pad = |a: f64, b: f64| {
        let d = (b - a).abs().max(1e-9) * 0.08;
        (a - d, b + d)
    };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    (x0, x1, y0, y1)
}

pub const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

/// Draws several series as lines in one chart, with a legend.
pub fn overlay(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let frame = Frame {
        caption: title,
        caption_size: 18,
        margin: 12,
        y_label_area: 52,
    };
    let points = series.iter().flat_map(|s| s.points.iter());
    let mut chart = linear_chart(&root, &frame, points, x_label, y_label)?;
    for (i, s) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(s.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FontFamily::SansSerif, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Draws labelled points (e.g. a Pareto front: cost against time per configuration), x on a
/// log scale.
pub fn labelled_points(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(String, f64, f64)],
) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.1, p.2)).collect();
    let (x0, x1, y0, y1) = bounds(xy.iter());
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FontFamily::SansSerif, 18))
        .margin(14)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d((x0.max(1e-6) * 0.7..x1 * 2.0).log_scale(), y0.min(0.0)..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FontFamily::SansSerif, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (label, x, y)) in points.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(std::iter::once(Circle::new((*x, *y), 5, c.filled())))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, *y),
                (FontFamily::SansSerif, 12).into_font(),
            )))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
