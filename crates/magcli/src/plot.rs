//! Figures with plotters: line charts (sweeps, CDFs), trajectories, building maps. The output
//! format follows the file extension (`.svg`, else PNG). Every figure is drawn into memory
//! and written with [`magcore::durable::write_atomic`] ([`write_png`], [`write_svg`]): a
//! figure on disk is whole, never half drawn.
use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
static FONT_ONCE: Once = Once::new();

/// Registers the bundled font once (every figure calls this first).
pub(crate) fn register_font() {
    FONT_ONCE.call_once(|| {
        // The bundled font keeps the binary free of fontconfig/freetype.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A named series of (x, y) points.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Palette index of the line's colour (`None`: the series' position in the chart).
    pub color: Option<usize>,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// A shaded band `(x, low, high)` around the line (a seed range); empty = none.
    pub band: Vec<(f64, f64, f64)>,
}

impl Series {
    /// A solid line in the next colour of the palette.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            label: label.into(),
            points,
            color: None,
            dashed: false,
            band: Vec::new(),
        }
    }
}

fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let bands = series
        .iter()
        .flat_map(|s| &s.band)
        .flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)]);
    for p in series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .chain(bands)
    {
        b = (b.0.min(p.0), b.1.max(p.0), b.2.min(p.1), b.3.max(p.1));
    }
    if !b.0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad_y = ((b.3 - b.2) * 0.05).max(1e-6);
    let pad_x = if b.1 > b.0 { 0.0 } else { 1.0 };
    (
        b.0 - pad_x,
        b.1 + pad_x,
        (b.2 - pad_y).min(0.0f64.max(b.2 - pad_y)),
        b.3 + pad_y,
    )
}

fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    xl: &str,
    yl: &str,
    series: &[Series],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let (x0, x1, y0, y1) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc(xl)
        .y_desc(yl)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, s) in series.iter().enumerate().filter(|(_, s)| s.band.len() >= 2) {
        let color = palette(s.color.unwrap_or(i));
        let mut poly: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
        poly.extend(s.band.iter().rev().map(|b| (b.0, b.1)));
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly,
                color.mix(0.15).filled(),
            )))
            .map_err(plot_err)?;
    }
    for (i, s) in series.iter().enumerate() {
        let color = palette(s.color.unwrap_or(i));
        let drawn = if s.dashed {
            chart.draw_series(DashedLineSeries::new(
                s.points.iter().copied(),
                8,
                5,
                color.stroke_width(2),
            ))
        } else {
            chart.draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
        };
        let dashed = s.dashed;
        drawn
            .map_err(|e| anyhow!("{e:?}"))?
            .label(s.label.clone())
            .legend(move |(x, y)| {
                let end = if dashed { x + 8 } else { x + 18 };
                PathElement::new(vec![(x, y), (end, y)], color.stroke_width(2))
            });
        chart
            .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(|e| anyhow!("{e:?}"))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    area.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Whether `path` names an SVG file (else the figure is a PNG).
fn is_svg(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"))
}

/// Draws a `size` bitmap with `draw` in memory, encodes it as PNG and writes it to `path`
/// atomically (folders created).
pub(crate) fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let area = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&area)?;
        area.present().map_err(plot_err)?;
    }
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header()?;
    w.write_image_data(&rgb)?;
    w.finish()?;
    magcore::durable::write_atomic(path, &bytes)?;
    Ok(())
}

/// Draws a `size` SVG with `draw` in memory and writes it to `path` atomically.
pub(crate) fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut svg = String::new();
    {
        let area = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&area)?;
        area.present().map_err(plot_err)?;
    }
    magcore::durable::write_atomic(path, svg.as_bytes())?;
    Ok(())
}

/// Draws a line chart to `path` (PNG or SVG), with the series' bands shaded.
pub fn line_chart(path: &Path, title: &str, xl: &str, yl: &str, series: &[Series]) -> Result<()> {
    register_font();
    let size = (900, 560);
    if is_svg(path) {
        write_svg(path, size, |a| draw_lines(a, title, xl, yl, series))
    } else {
        write_png(path, size, |a| draw_lines(a, title, xl, yl, series))
    }
}

/// Viridis-like colour map of `t` in [0, 1] (five anchors, linear in between).
fn colormap(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    ramp(&A, t)
}

/// The colour at `t` in [0, 1] (clamped) of a ramp through `stops`, linear in between.
pub(crate) fn ramp(stops: &[(f64, f64, f64)], t: f64) -> RGBColor {
    let segments = stops.len().saturating_sub(1).max(1);
    let t = t.clamp(0.0, 1.0) * segments as f64;
    let i = (t.floor() as usize).min(segments - 1);
    let f = t - i as f64;
    let (a, b) = (stops[i], stops[(i + 1).min(stops.len() - 1)]);
    RGBColor(
        (a.0 + f * (b.0 - a.0)) as u8,
        (a.1 + f * (b.1 - a.1)) as u8,
        (a.2 + f * (b.2 - a.2)) as u8,
    )
}

/// A bitmap chart with metres on both axes (floors, maps).
pub(crate) type MetreChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A plotters error as an [`anyhow::Error`] (plotters' errors are only `Debug` here).
pub(crate) fn plot_err(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow!("{e:?}")
}

/// Axes `x (m)` and `y (m)`, without a mesh.
pub(crate) fn metre_axes(chart: &mut MetreChart) -> Result<()> {
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(plot_err)
}

/// The colour range of a map: the 2nd and 98th percentiles of its finite values.
fn colour_range(grid: &[f64]) -> (f64, f64) {
    let mut sorted: Vec<f64> = grid.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let lo = sorted.get(sorted.len() / 50).copied().unwrap_or(0.0);
    let hi = sorted
        .get(sorted.len() * 49 / 50)
        .copied()
        .unwrap_or(1.0)
        .max(lo + 1e-6);
    (lo, hi)
}

/// A PNG map of |B| at hand height over the building, corridors outlined, walks drawn.
pub fn building_map(data: &magcore::synth::SynthData, path: &Path) -> Result<()> {
    register_font();
    let b = &data.building;
    let [w, h] = b.footprint_m;
    let res = 0.25;
    let (nx, ny, grid) = data.field.magnitude_grid(0.0, w, 0.0, h, res, 1.1);
    let (lo, hi) = colour_range(&grid);
    let px = 12.0; // pixels per metre
    let (iw, ih) = ((w * px) as u32 + 150, (h * px) as u32 + 90);
    write_png(path, (iw, ih), |root| {
        draw_map(root, data, (&grid, nx, ny, res), (lo, hi))
    })
}

/// The map of [`building_map`] on `root`: the |B| grid (`nx` x `ny` cells of `res` m) in the
/// colour range `lo..hi`, the building, the colour bar.
fn draw_map(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    data: &magcore::synth::SynthData,
    (grid, nx, ny, res): (&[f64], usize, usize, f64),
    (lo, hi): (f64, f64),
) -> Result<()> {
    let b = &data.building;
    let [w, h] = b.footprint_m;
    let iw = root.dim_in_pixel().0;
    root.fill(&WHITE).map_err(plot_err)?;
    let (main, bar) = root.split_horizontally(iw - 90);
    let mut chart = ChartBuilder::on(&main)
        .caption(
            format!("{}: |B| at 1.1 m ({lo:.0}-{hi:.0} µT), walks", b.name),
            ("sans-serif", 18),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..w, 0.0..h)
        .map_err(plot_err)?;
    metre_axes(&mut chart)?;
    chart
        .draw_series(
            (0..ny)
                .flat_map(|j| (0..nx).map(move |i| (i, j)))
                .map(|(i, j)| {
                    let v = grid[j * nx + i];
                    let (x, y) = (i as f64 * res, j as f64 * res);
                    let c = colormap((v - lo) / (hi - lo));
                    Rectangle::new([(x, y), (x + res, y + res)], c.mix(0.55).filled())
                }),
        )
        .map_err(plot_err)?;
    draw_building(&mut chart, data)?;
    colour_bar(&bar, lo, hi)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Corridor outlines, the walks and the landmarks (columns, elevators, stairs) with a legend.
fn draw_building<'a, 'b: 'a>(
    chart: &mut MetreChart<'a, 'b>,
    data: &magcore::synth::SynthData,
) -> Result<()> {
    let b = &data.building;
    for c in &b.corridors {
        let (p, q) = (b.nodes[c.a], b.nodes[c.b]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = dx.hypot(dy).max(1e-9);
        let (nx_, ny_) = (-dy / len * c.width_m / 2.0, dx / len * c.width_m / 2.0);
        let poly = vec![
            (p[0] + nx_, p[1] + ny_),
            (q[0] + nx_, q[1] + ny_),
            (q[0] - nx_, q[1] - ny_),
            (p[0] - nx_, p[1] - ny_),
            (p[0] + nx_, p[1] + ny_),
        ];
        chart
            .draw_series(std::iter::once(PathElement::new(
                poly,
                BLACK.stroke_width(1),
            )))
            .map_err(plot_err)?;
    }
    for (k, t) in data.traces.iter().enumerate() {
        let pts: Vec<(f64, f64)> = t
            .pos_m
            .iter()
            .flatten()
            .step_by(5)
            .map(|p| (p[0], p[1]))
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts,
                palette(k + 3).mix(0.8).stroke_width(1),
            )))
            .map_err(plot_err)?;
    }
    for (pts, color, label) in [
        (&b.columns, BLACK, "column"),
        (&b.elevators, RED, "elevator"),
        (&b.stairs, MAGENTA, "stairs"),
    ] {
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Cross::new((p[0], p[1]), 3, color.stroke_width(2))),
            )
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| Cross::new((x, y), 3, color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)
}

/// The colour bar of a map, `lo..hi` µT.
fn colour_bar(area: &DrawingArea<BitMapBackend, Shift>, lo: f64, hi: f64) -> Result<()> {
    let steps = 50;
    let mut cb = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(40)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(plot_err)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("µT")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(plot_err)?;
    cb.draw_series((0..steps).map(|s| {
        let a = lo + (hi - lo) * s as f64 / steps as f64;
        let b2 = lo + (hi - lo) * (s + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b2)],
            colormap(s as f64 / steps as f64).mix(0.55).filled(),
        )
    }))
    .map_err(plot_err)?;
    Ok(())
}

/// True and predicted positions on the floor (PNG or SVG).
pub fn trajectory(
    path: &Path,
    title: &str,
    truth: &[(f64, f64)],
    pred: &[(f64, f64)],
) -> Result<()> {
    register_font();
    let series = [
        Series::new("truth", truth.to_vec()),
        Series::new("prediction", pred.to_vec()),
    ];
    let (x0, x1, y0, y1) = bounds(&series);
    let b = (x0, x1, y0, y1);
    if is_svg(path) {
        write_svg(path, (800, 800), |a| scatter(a, title, &series, b))
    } else {
        write_png(path, (800, 800), |a| scatter(a, title, &series, b))
    }
}

fn scatter<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    series: &[Series],
    b: (f64, f64, f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(b.0..b.1, b.2..b.3)
        .map_err(|e| anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, s) in series.iter().enumerate() {
        let c = palette(i);
        chart
            .draw_series(s.points.iter().map(|&p| Circle::new(p, 2, c.filled())))
            .map_err(|e| anyhow!("{e:?}"))?
            .label(s.label.clone())
            .legend(move |(x, y)| Circle::new((x, y), 3, c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    area.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}
