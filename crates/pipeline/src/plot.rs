//! Error-against-cost plots (plotters): one marker per run on log axes, the Pareto front
//! drawn and its runs labelled, as PNG and SVG. Text is DejaVu Sans, the font the pov crate
//! ships, registered with plotters once, so plots look the same on every machine.

use anyhow::{Context, Result};
use ooze_io::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::io::Write as _;
use std::path::Path;
use std::sync::OnceLock;

/// Plot size in pixels (PNG) and user units (SVG).
pub const SIZE: (u32, u32) = (1000, 700);

/// One run on the plot.
#[derive(Clone, Debug)]
pub(crate) struct Point {
    /// Wall time (s).
    pub cost: f64,
    pub error: f64,
    pub label: String,
    pub pareto: bool,
    /// The reference run: not drawn (its error is zero, up to rounding).
    pub reference: bool,
}

fn register_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, ooze_pov::FONT_BYTES)
            .is_ok()
    });
    anyhow::ensure!(ok, "the shipped DejaVu Sans does not load as a plot font");
    Ok(())
}

/// The range a log axis needs to show `values` (positive ones only), padded by a factor 1.6.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() {
        lo / 1.6..hi * 1.6
    } else {
        0.1..10.0
    }
}

/// Tick positions for a log axis over `r`: 1-2-5 steps per decade, or 1-1.5-2-3-5-7 where
/// that gives fewer than four ticks (a range inside one decade).
fn ticks(r: &std::ops::Range<f64>) -> Vec<f64> {
    let gen = |mantissas: &[f64]| -> Vec<f64> {
        let (lo, hi) = (r.start.log10().floor() as i32, r.end.log10().ceil() as i32);
        (lo..=hi)
            .flat_map(|e| mantissas.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|v| *v >= r.start && *v <= r.end)
            .collect()
    };
    let coarse = gen(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 4 {
        coarse
    } else {
        gen(&[1.0, 1.5, 2.0, 3.0, 5.0, 7.0])
    }
}

/// A tick value with three significant digits and no trailing zeros: `0.05`, `1.5`, `20`.
fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The points that can be drawn on log axes (not the reference, positive and finite), and
/// the title with what is left out.
fn drawable<'a>(title: &str, points: &'a [Point]) -> (Vec<&'a Point>, String) {
    let shown: Vec<&Point> = points
        .iter()
        .filter(|p| {
            !p.reference
                && p.cost > 0.0
                && p.error > 0.0
                && p.cost.is_finite()
                && p.error.is_finite()
        })
        .collect();
    let refs = points.iter().filter(|p| p.reference).count();
    let failed = points
        .iter()
        .filter(|p| !p.reference && (!p.cost.is_finite() || !p.error.is_finite()))
        .count();
    let zero = points.len() - shown.len() - refs - failed;
    let mut hidden = Vec::new();
    if refs > 0 {
        hidden.push("the reference".to_string());
    }
    if failed > 0 {
        hidden.push(format!("{failed} failed"));
    }
    if zero > 0 {
        hidden.push(format!("{zero} with zero error"));
    }
    let caption = if hidden.is_empty() {
        title.to_string()
    } else {
        format!("{title} (not drawn: {})", hidden.join(", "))
    };
    (shown, caption)
}

/// Where the label of front point `k` goes: right of its marker, or left of it in the right
/// half of the plot (`lx..hx`, log cost), where it would run off the edge (about 7 px a
/// character at 14 px); alternately above and below so neighbours on the front do not
/// overprint.
fn label_offset(p: &Point, k: usize, lx: f64, hx: f64) -> (i32, i32) {
    let right_half = (p.cost.ln() - lx) / (hx - lx) > 0.5;
    let dx = if right_half {
        -10 - 7 * p.label.chars().count() as i32
    } else {
        10
    };
    let dy = if k.is_multiple_of(2) { -20 } else { 6 };
    (dx, dy)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    points: &[Point],
    error_label: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (shown, caption) = drawable(title, points);
    let xr = log_range(shown.iter().map(|p| p.cost));
    let xr2 = xr.clone();
    let yr = log_range(shown.iter().map(|p| p.error));
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 22))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            xr2.clone().log_scale().with_key_points(ticks(&xr2)),
            yr.clone().log_scale().with_key_points(ticks(&yr)),
        )?;
    chart
        .configure_mesh()
        .x_desc("wall time (s): simulation + meshing the final frame")
        .y_desc(error_label)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .light_line_style(RGBColor(238, 238, 238))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    chart
        .draw_series(
            shown
                .iter()
                .map(|p| Circle::new((p.cost, p.error), 5, blue.filled())),
        )?
        .label("run")
        .legend(move |(x, y)| Circle::new((x, y), 5, blue.filled()));
    let mut front: Vec<&Point> = shown.iter().copied().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    chart
        .draw_series(LineSeries::new(
            front.iter().map(|p| (p.cost, p.error)),
            red.stroke_width(2),
        ))?
        .label("Pareto front")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x - 10, y), (x + 10, y)], red.stroke_width(2))
        });
    chart.draw_series(
        front
            .iter()
            .map(|p| Circle::new((p.cost, p.error), 7, red.stroke_width(2))),
    )?;
    // Labels beside their markers (see `label_offset`).
    let (lx, hx) = (xr.start.ln(), xr.end.ln());
    chart.draw_series(front.iter().enumerate().map(|(k, p)| {
        let (dx, dy) = label_offset(p, k, lx, hx);
        EmptyElement::at((p.cost, p.error))
            + Text::new(p.label.clone(), (dx, dy), ("sans-serif", 14).into_font())
    }))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()?;
    root.present()
}

/// Writes `STEM.png` and `STEM.svg`, each atomically.
pub(crate) fn write_plots(
    stem: &Path,
    title: &str,
    points: &[Point],
    error_label: &str,
) -> Result<()> {
    register_font()?;
    let (w, h) = SIZE;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, title, points, error_label).map_err(|e| anyhow::anyhow!("SVG plot: {e:?}"))?;
    }
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        draw(&root, title, points, error_label).map_err(|e| anyhow::anyhow!("PNG plot: {e:?}"))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).context("plot buffer has the wrong size")?;
    let png = ooze_pov::encode_png(&img)?;
    let svg_path = stem.with_extension("svg");
    write_atomic(&svg_path, |f| f.write_all(svg.as_bytes()))
        .with_context(|| format!("cannot write {}", svg_path.display()))?;
    let png_path = stem.with_extension("png");
    write_atomic(&png_path, |f| f.write_all(&png))
        .with_context(|| format!("cannot write {}", png_path.display()))?;
    Ok(())
}
