//! PNG figures with plotters and an embedded font (Ubuntu Light, from egui's font
//! crate), so a headless machine without fonts draws them the same.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 600);

/// Why a figure was not drawn.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error("the embedded font does not load")]
    Font,
    #[error("drawing a figure: {0}")]
    Draw(String),
    #[error("writing {}: {message}", path.display())]
    Write { path: PathBuf, message: String },
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for FigureError {
    fn from(error: DrawingAreaErrorKind<E>) -> Self {
        Self::Draw(error.to_string())
    }
}

/// The error of presenting `path`'s drawing (the PNG written).
fn writing<E: std::fmt::Display>(path: &Path) -> impl FnOnce(E) -> FigureError + '_ {
    move |error| FigureError::Write {
        path: path.to_owned(),
        message: error.to_string(),
    }
}

pub type Result<T> = std::result::Result<T, FigureError>;

fn register_font() -> Result<()> {
    static REGISTER: Once = Once::new();
    let mut result = Ok(());
    REGISTER.call_once(|| {
        result = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        )
        .map_err(|_| FigureError::Font);
    });
    result
}

/// One line (with markers) of a chart.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// How an axis is scaled.
#[derive(Clone, Copy, PartialEq)]
pub enum Scale {
    Linear,
    /// Symmetric log: sign(x)·log10(1 + |x|/0.001), so ±γ over decades share one axis.
    SymLog,
}

impl Scale {
    fn map(self, x: f64) -> f64 {
        match self {
            Scale::Linear => x,
            Scale::SymLog => x.signum() * (1.0 + x.abs() / 1e-3).log10(),
        }
    }
}

pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub x_scale: Scale,
}

/// A line chart of `series` into the PNG `path`.
pub fn lines(path: &Path, chart: &Chart, series: &[Series]) -> Result<()> {
    register_font()?;
    let mapped: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .map(|&(x, y)| (chart.x_scale.map(x), y))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect()
        })
        .collect();
    let (x_range, y_range) = bounds(mapped.iter().flatten().copied());
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut plot = ChartBuilder::on(&root)
        .caption(chart.title, (FONT, 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range, y_range)?;
    let x_scale = chart.x_scale;
    let format_x = move |x: &f64| match x_scale {
        Scale::Linear => tick(*x),
        Scale::SymLog => tick(x.signum() * (10f64.powf(x.abs()) - 1.0) * 1e-3),
    };
    plot.configure_mesh()
        .x_desc(chart.x_label)
        .y_desc(chart.y_label)
        .label_style((FONT, 15))
        .x_label_formatter(&format_x)
        .draw()?;
    for (k, (s, points)) in series.iter().zip(&mapped).enumerate() {
        let color = Palette99::pick(k).to_rgba();
        plot.draw_series(LineSeries::new(
            points.iter().copied(),
            color.stroke_width(2),
        ))?
        .label(s.name.clone())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
        if points.len() <= 40 {
            plot.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        }
    }
    if series.len() > 1 {
        plot.configure_series_labels()
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present().map_err(writing(path))?;
    Ok(())
}

/// One panel of [`bands`]: thin grey lines (say, demonstrations) under a mean with a
/// band around it.
pub struct BandPanel {
    pub title: String,
    pub lines: Vec<Vec<(f64, f64)>>,
    pub mean: Vec<(f64, f64)>,
    pub lower: Vec<(f64, f64)>,
    pub upper: Vec<(f64, f64)>,
}

/// Panels in a grid of two columns into the PNG `path`, under one caption.
pub fn bands(path: &Path, caption: &str, x_label: &str, panels: &[BandPanel]) -> Result<()> {
    register_font()?;
    let rows = panels.len().div_ceil(2);
    let root = BitMapBackend::new(path, (1200, 330 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(caption, (FONT, 26))?;
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, 2))) {
        let all = panel
            .lines
            .iter()
            .flatten()
            .chain(&panel.lower)
            .chain(&panel.upper)
            .copied();
        let (x_range, y_range) = bounds(all);
        let mut plot = ChartBuilder::on(&area)
            .caption(&panel.title, (FONT, 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(x_range, y_range)?;
        plot.configure_mesh()
            .x_desc(x_label)
            .label_style((FONT, 13))
            .x_label_formatter(&|x| tick(*x))
            .y_label_formatter(&|y| tick(*y))
            .draw()?;
        let band: Vec<(f64, f64)> = panel
            .upper
            .iter()
            .chain(panel.lower.iter().rev())
            .copied()
            .collect();
        plot.draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2).filled())))?;
        for line in &panel.lines {
            plot.draw_series(LineSeries::new(line.iter().copied(), BLACK.mix(0.25)))?;
        }
        plot.draw_series(LineSeries::new(
            panel.mean.iter().copied(),
            BLUE.stroke_width(2),
        ))?;
    }
    root.present().map_err(writing(path))?;
    Ok(())
}

/// Points as dots into the PNG `path`.
pub fn scatter(path: &Path, chart: &Chart, points: &[(f64, f64)]) -> Result<()> {
    scatter_groups(
        path,
        chart,
        &[Series {
            name: String::new(),
            points: points.to_vec(),
        }],
    )
}

/// Groups of points as dots, one colour and legend entry per group, into the PNG `path`.
pub fn scatter_groups(path: &Path, chart: &Chart, groups: &[Series]) -> Result<()> {
    register_font()?;
    let (x_range, y_range) = bounds(groups.iter().flat_map(|g| g.points.iter().copied()));
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    let mut plot = cartesian(&root, chart, x_range, y_range, true)?;
    dots(&mut plot, groups, 5)?;
    root.present().map_err(writing(path))?;
    Ok(())
}

/// Groups of points as dots over thin grey polylines (say, a court's lines and the
/// segments joining each landing to its target), into the PNG `path`; the axes fit
/// both and keep x and y to one scale, as a map does.
pub fn map(path: &Path, chart: &Chart, lines: &[Vec<(f64, f64)>], groups: &[Series]) -> Result<()> {
    register_font()?;
    let (x_range, y_range) = bounds(
        groups
            .iter()
            .flat_map(|g| g.points.iter().copied())
            .chain(lines.iter().flatten().copied()),
    );
    // One metre is as long along y as along x (the figure is 900 × 600 pixels).
    let (width, height) = (x_range.end - x_range.start, y_range.end - y_range.start);
    let aspect = SIZE.0 as f64 / SIZE.1 as f64;
    let (x_range, y_range) = if width / height > aspect {
        let grow = (width / aspect - height) / 2.0;
        (x_range, (y_range.start - grow)..(y_range.end + grow))
    } else {
        let grow = (height * aspect - width) / 2.0;
        ((x_range.start - grow)..(x_range.end + grow), y_range)
    };
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    let mut plot = cartesian(&root, chart, x_range, y_range, false)?;
    for line in lines {
        plot.draw_series(std::iter::once(PathElement::new(
            line.clone(),
            RGBColor(140, 140, 140).stroke_width(1),
        )))?;
    }
    dots(&mut plot, groups, 4)?;
    root.present().map_err(writing(path))?;
    Ok(())
}

/// One arrow of a quiver plot, on a cell of the grid shaded by `value`.
pub struct Arrow {
    pub at: (f64, f64),
    pub direction: (f64, f64),
    pub value: f64,
}

/// A quiver plot into the PNG `path`: each arrow on its grid cell (`spacing` wide and
/// high), the cells shaded by value (viridis, bright = high). Arrows keep their
/// direction on screen; their lengths are relative, capped at a cell, so where they
/// shrink to points the field vanishes.
pub fn quiver(path: &Path, chart: &Chart, spacing: (f64, f64), arrows: &[Arrow]) -> Result<()> {
    register_font()?;
    let (sx, sy) = spacing;
    let (x_range, y_range) = bounds(arrows.iter().flat_map(|a| {
        [
            (a.at.0 - 0.5 * sx, a.at.1 - 0.5 * sy),
            (a.at.0 + 0.5 * sx, a.at.1 + 0.5 * sy),
        ]
    }));
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    let mut plot = cartesian(&root, chart, x_range, y_range, false)?;
    let finite = || arrows.iter().map(|a| a.value).filter(|v| v.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max).max(lo + 1e-12);
    plot.draw_series(arrows.iter().map(|a| {
        let color = ViridisRGB::get_color_normalized(a.value.clamp(lo, hi), lo, hi);
        let (x, y) = a.at;
        Rectangle::new(
            [(x - 0.5 * sx, y - 0.5 * sy), (x + 0.5 * sx, y + 0.5 * sy)],
            color.filled(),
        )
    }))?;
    // Lengths in grid cells, relative to the 75th percentile so one huge arrow does not
    // flatten the others.
    let cells = |a: &Arrow| (a.direction.0 / sx).hypot(a.direction.1 / sy);
    let mut lengths: Vec<f64> = arrows.iter().map(cells).filter(|l| l.is_finite()).collect();
    lengths.sort_by(f64::total_cmp);
    let reference = lengths
        .get(lengths.len() * 3 / 4)
        .copied()
        .filter(|l| *l > 0.0)
        .unwrap_or(1.0);
    for a in arrows {
        let length = cells(a);
        if !(length > 0.0 && length.is_finite()) {
            continue;
        }
        let drawn = 0.8 * (length / reference).min(1.0);
        let (ux, uy) = (a.direction.0 / sx / length, a.direction.1 / sy / length);
        let (x, y) = a.at;
        let tip = (x + drawn * ux * 0.5 * sx, y + drawn * uy * 0.5 * sy);
        let tail = (x - drawn * ux * 0.5 * sx, y - drawn * uy * 0.5 * sy);
        let head = 0.3 * drawn;
        let barb = |turn: f64| {
            let (c, s) = (turn.cos(), turn.sin());
            let (bx, by) = (-(ux * c - uy * s), -(ux * s + uy * c));
            (tip.0 + head * bx * 0.5 * sx, tip.1 + head * by * 0.5 * sy)
        };
        let style = WHITE.stroke_width(2);
        plot.draw_series([
            PathElement::new([tail, tip], style),
            PathElement::new([barb(0.5), tip, barb(-0.5)], style),
        ])?;
    }
    root.present().map_err(writing(path))?;
    Ok(())
}

/// Each group's points as dots of `radius` pixels, one colour and legend entry per group
/// (one group alone: blue, no legend).
fn dots<'b, 'a: 'b>(plot: &mut Plot<'b, 'a>, groups: &[Series], radius: u32) -> Result<()> {
    for (k, group) in groups.iter().enumerate() {
        let color = if groups.len() == 1 {
            BLUE.to_rgba()
        } else {
            Palette99::pick(k).to_rgba()
        };
        plot.draw_series(
            group
                .points
                .iter()
                .map(|&p| Circle::new(p, radius, color.filled())),
        )?
        .label(group.name.clone())
        .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
    }
    if groups.len() > 1 {
        plot.configure_series_labels()
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

type Plot<'b, 'a> =
    ChartContext<'b, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A white canvas with `chart`'s caption and labelled axes (a grid when `mesh`).
fn cartesian<'b, 'a>(
    root: &'b DrawingArea<BitMapBackend<'a>, Shift>,
    chart: &Chart,
    x_range: std::ops::Range<f64>,
    y_range: std::ops::Range<f64>,
    mesh: bool,
) -> Result<Plot<'b, 'a>> {
    root.fill(&WHITE)?;
    let mut plot = ChartBuilder::on(root)
        .caption(chart.title, (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range, y_range)?;
    let mut axes = plot.configure_mesh();
    if !mesh {
        axes.disable_mesh();
    }
    axes.x_desc(chart.x_label)
        .y_desc(chart.y_label)
        .label_style((FONT, 15))
        .x_label_formatter(&|x| tick(*x))
        .y_label_formatter(&|y| tick(*y))
        .draw()?;
    Ok(plot)
}

/// A tick label without trailing zeros: 50, 0.25, 1e-3.
fn tick(x: f64) -> String {
    let text = format!("{x:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".to_owned()
    } else {
        text.to_owned()
    }
}

fn bounds(
    points: impl Iterator<Item = (f64, f64)>,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let pad = |lo: f64, hi: f64| {
        if !(lo.is_finite() && hi.is_finite()) {
            return 0.0..1.0;
        }
        let margin = if hi > lo {
            0.05 * (hi - lo)
        } else {
            0.5 * lo.abs().max(1.0)
        };
        (lo - margin)..(hi + margin)
    };
    (pad(x0, x1), pad(y0, y1))
}
