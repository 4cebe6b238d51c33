//! PNG line plots with plotters, labelled with a TrueType font found on the machine
//! (DejaVu Sans, as Debian ships it).

use std::path::Path;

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

/// Widest picture drawn (px): wider ones are unreadable on a laptop screen.
pub const MAX_WIDTH: u32 = 1600;

/// One chart of a [`grid`]: its title (which should say which direction is better), axes
/// and any number of labelled series.
pub struct Panel<'a> {
    /// Title above the chart.
    pub title: String,
    /// x axis label.
    pub x_label: &'a str,
    /// y axis label.
    pub y_label: &'a str,
    /// A log-scaled x axis (latencies, solve times).
    pub log_x: bool,
    /// A log-scaled y axis (costs over decades).
    pub log_y: bool,
    /// How x tick values read (e.g. [`duration_us`]); None: plain numbers.
    pub x_format: Option<fn(&f64) -> String>,
    /// The series, each its own colour, with a legend when there is more than one.
    pub series: Vec<Series<'a>>,
}

impl<'a> Panel<'a> {
    /// A panel with linear axes and plain tick numbers.
    pub fn linear(
        title: impl Into<String>,
        x_label: &'a str,
        y_label: &'a str,
        series: Vec<Series<'a>>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label,
            y_label,
            log_x: false,
            log_y: false,
            x_format: None,
            series,
        }
    }
}

/// A tick label for a value in µs: `1 µs`, `10 µs`, `1 ms`, `2.5 s`.
pub fn duration_us(v: &f64) -> String {
    let v = *v;
    let (x, unit) = if v >= 1e6 {
        (v / 1e6, "s")
    } else if v >= 1e3 {
        (v / 1e3, "ms")
    } else {
        (v, "µs")
    };
    format!("{} {unit}", short_number(x))
}

/// A tick label for a value in ms (log axes of solve times).
pub fn duration_ms(v: &f64) -> String {
    duration_us(&(v * 1e3))
}

/// A number as a person writes it on an axis: `0.1`, `2.5`, `300`, never `9.99999e-5`.
pub fn short_number(x: f64) -> String {
    // Ticks computed as sums land a rounding error off zero: that is zero on an axis.
    if x.abs() < 1e-12 {
        return "0".into();
    }
    let a = x.abs();
    if a >= 1e5 {
        let (v, unit) = if a >= 1e9 {
            (x / 1e9, "G")
        } else if a >= 1e6 {
            (x / 1e6, "M")
        } else {
            (x / 1e3, "k")
        };
        return format!("{}{unit}", short_number(v));
    }
    if a < 1e-3 {
        return format!("{x:.0e}");
    }
    let digits = (2 - a.log10().floor() as i32).clamp(0, 4) as usize;
    let t = format!("{x:.digits$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

/// Draws `panels` as a grid of `columns` charts per row into `path`, at most
/// [`MAX_WIDTH`] wide. Series of fewer than 40 points are drawn with markers.
pub fn grid(path: &Path, title: &str, columns: usize, panels: &[Panel<'_>]) -> Result<(), String> {
    ensure_font()?;
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let width = (520 * columns as u32).min(MAX_WIDTH);
    let height = 40 + 380 * rows as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, (FontFamily::SansSerif, 20))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((rows, columns));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel<'_>,
) -> Result<(), String> {
    let all = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, y0, y1) = bounds(all.clone());
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, (FontFamily::SansSerif, 15))
        .margin(10)
        .x_label_area_size(38)
        .y_label_area_size(56);
    // Whole decades around the positive data on a log axis.
    let decades = |lo: f64, hi: f64| {
        let lo = 10f64.powf(lo.max(1e-12).log10().floor());
        (lo, 10f64.powf(hi.max(lo * 10.0).log10().ceil()))
    };
    // The smallest positive value (1 when there is none: an empty decade frame).
    let positive = |pick: fn(&(f64, f64)) -> f64| {
        let v = all
            .clone()
            .map(pick)
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold(f64::MAX, f64::min);
        if v == f64::MAX { 1.0 } else { v }
    };
    if panel.log_x {
        (x0, x1) = decades(positive(|p| p.0), x1);
    }
    let (y0, y1) = if panel.log_y {
        decades(positive(|p| p.1), y1)
    } else {
        (y0, y1)
    };
    let fmt = panel.x_format.unwrap_or(|v| short_number(*v));
    macro_rules! chart_on {
        ($x:expr, $y:expr) => {{
            let mut chart = builder
                .build_cartesian_2d($x, $y)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label)
                .y_desc(panel.y_label)
                .x_label_formatter(&fmt)
                .y_label_formatter(&|v| short_number(*v))
                .label_style((FontFamily::SansSerif, 12))
                .draw()
                .map_err(|e| e.to_string())?;
            draw_series(&mut chart, panel)
        }};
    }
    match (panel.log_x, panel.log_y) {
        (true, true) => chart_on!((x0..x1).log_scale(), (y0..y1).log_scale()),
        (true, false) => chart_on!((x0..x1).log_scale(), y0..y1),
        (false, true) => chart_on!(x0..x1, (y0..y1).log_scale()),
        (false, false) => chart_on!(x0..x1, y0..y1),
    }
}

/// The panel's series on its chart (log or linear x): lines, markers on sparse series, and a
/// legend when there is more than one.
fn draw_series<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    panel: &Panel<'_>,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    for (i, s) in panel.series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .filter(|p| (!panel.log_x || p.0 > 0.0) && (!panel.log_y || p.1 > 0.0))
            .collect();
        // Thin lines on dense, jagged series: plotters joins wide lines with mitres, which
        // spike far out of the chart at sharp turns.
        let width = if pts.len() > 200 { 1 } else { 2 };
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(width)))
            .map_err(|e| e.to_string())?
            .label(s.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        if pts.len() < 40 {
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(|e| e.to_string())?;
        }
    }
    if panel.series.len() > 1 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FontFamily::SansSerif, 11))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Draws `panels` (one series each) as a grid of at most three charts a row into `path`.
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[Series<'_>],
) -> Result<(), String> {
    let grid_panels: Vec<Panel<'_>> = panels
        .iter()
        .map(|s| {
            Panel::linear(
                s.label,
                x_label,
                y_label,
                vec![Series {
                    label: s.label,
                    points: s.points,
                }],
            )
        })
        .collect();
    grid(path, title, 3, &grid_panels)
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
    if x0 > x1 || y0 > y1 {
        // Nothing finite to show: an empty unit frame.
        return (0.0, 1.0, 0.0, 1.0);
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

/// Draws labelled points (e.g. each strategy's time to reach against its final error): one
/// colour per point and the labels (as given) in a legend beside the chart, so points that fall on top
/// of each other stay readable; linear axes from 0 with formatted ticks.
pub fn labelled_points(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(String, f64, f64)],
) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (1100, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, (FontFamily::SansSerif, 18))
        .map_err(|e| e.to_string())?;
    let (chart_area, legend_area) = root.split_horizontally(760);
    let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.1, p.2)).collect();
    let (_, x1, _, y1) = bounds(xy.iter());
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x1.max(1e-9) * 1.05, 0.0..y1.max(1e-9) * 1.08)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&|v| short_number(*v))
        .y_label_formatter(&|v| short_number(*v))
        .label_style((FontFamily::SansSerif, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (_, x, y)) in points.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        if (i / COLOURS.len()).is_multiple_of(2) {
            chart
                .draw_series(std::iter::once(Circle::new((*x, *y), 7, c.filled())))
                .map_err(|e| e.to_string())?;
        } else {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (*x, *y),
                    8,
                    c.filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    for (i, (label, _, _)) in points.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let top = 40 + 28 * i as i32;
        let shape: DynElement<'_, _, (i32, i32)> = if (i / COLOURS.len()).is_multiple_of(2) {
            Circle::new((14, top), 7, c.filled()).into_dyn()
        } else {
            TriangleMarker::new((14, top), 8, c.filled()).into_dyn()
        };
        legend_area.draw(&shape).map_err(|e| e.to_string())?;
        legend_area
            .draw(&Text::new(
                label.clone(),
                (30, top - 7),
                (FontFamily::SansSerif, 13).into_font(),
            ))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
