//! PNG and SVG figures (plotters, pure-Rust backends, embedded DejaVu Sans so the
//! output is the same on every machine).

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use sismo_core::C64;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn ensure_font() {
    REGISTER.call_once(|| {
        // The font is embedded and valid; a failure here would only lose text.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const COLOURS: [RGBColor; 7] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// One curve of a Bode plot.
pub struct BodeCurve<'a> {
    /// Legend.
    pub name: &'a str,
    /// Frequencies, Hz.
    pub freqs: &'a [f64],
    /// Response.
    pub h: &'a [C64],
}

/// One curve of a time plot.
pub struct Line<'a> {
    /// Legend.
    pub name: &'a str,
    /// Abscissa.
    pub x: &'a [f64],
    /// Ordinate.
    pub y: &'a [f64],
}

fn unwrap_deg(h: &[C64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(h.len());
    let mut prev = 0.0;
    let mut off = 0.0;
    for (k, v) in h.iter().enumerate() {
        let mut p = v.arg().to_degrees() + off;
        if k > 0 {
            while p - prev > 180.0 {
                p -= 360.0;
                off -= 360.0;
            }
            while p - prev < -180.0 {
                p += 360.0;
                off += 360.0;
            }
        }
        prev = p;
        out.push(p);
    }
    out
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// The legend box every chart here uses.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    ch: &mut ChartContext<'a, DB, CT>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Runs `draw(root, args…)` on a bitmap and on an SVG backend, writing `stem.png`
/// and `stem.svg`; evaluates to both paths.
macro_rules! png_and_svg {
    ($stem:expr, $draw:ident ( $($arg:expr),* $(,)? )) => {{
        ensure_font();
        let png = $stem.with_extension("png");
        let svg = $stem.with_extension("svg");
        $draw(BitMapBackend::new(&png, SIZE).into_drawing_area(), $($arg),*)
            .with_context(|| format!("drawing {}", png.display()))?;
        $draw(SVGBackend::new(&svg, SIZE).into_drawing_area(), $($arg),*)
            .with_context(|| format!("drawing {}", svg.display()))?;
        Ok([png, svg])
    }};
}

fn draw_bode<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    curves: &[BodeCurve<'_>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow!("{e:?}"))?;
    let (top, bottom) = root.split_vertically((55).percent());
    let fmin = curves
        .iter()
        .flat_map(|c| c.freqs.iter().copied())
        .filter(|f| *f > 0.0)
        .fold(f64::INFINITY, f64::min);
    let fmax = curves
        .iter()
        .flat_map(|c| c.freqs.iter().copied())
        .fold(0.0, f64::max);
    let mags: Vec<Vec<f64>> = curves
        .iter()
        .map(|c| {
            c.h.iter()
                .map(|v| 20.0 * v.norm().max(1e-12).log10())
                .collect()
        })
        .collect();
    let phases: Vec<Vec<f64>> = curves.iter().map(|c| unwrap_deg(c.h)).collect();
    let (mlo, mhi) = range(mags.iter().flatten().copied());
    let (plo, phi) = range(phases.iter().flatten().copied());
    let mut mag = ChartBuilder::on(&top)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(25)
        .y_label_area_size(55)
        .build_cartesian_2d((fmin..fmax).log_scale(), mlo..mhi)
        .map_err(|e| anyhow!("{e:?}"))?;
    mag.configure_mesh()
        .y_desc("magnitude (dB)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, c) in curves.iter().enumerate() {
        let col = COLOURS[i % COLOURS.len()];
        mag.draw_series(LineSeries::new(
            c.freqs
                .iter()
                .zip(&mags[i])
                .filter(|(f, _)| **f > 0.0)
                .map(|(f, m)| (*f, *m)),
            col.stroke_width(2),
        ))
        .map_err(|e| anyhow!("{e:?}"))?
        .label(c.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    legend(&mut mag)?;
    let mut ph = ChartBuilder::on(&bottom)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d((fmin..fmax).log_scale(), plo..phi)
        .map_err(|e| anyhow!("{e:?}"))?;
    ph.configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc("phase (deg)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, c) in curves.iter().enumerate() {
        let col = COLOURS[i % COLOURS.len()];
        ph.draw_series(LineSeries::new(
            c.freqs
                .iter()
                .zip(&phases[i])
                .filter(|(f, _)| **f > 0.0)
                .map(|(f, p)| (*f, *p)),
            col.stroke_width(2),
        ))
        .map_err(|e| anyhow!("{e:?}"))?;
    }
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Line plots on linear axes, over measured `points` drawn as grey dots when given
/// (the curves then drawn thicker, a fit over its data).
fn draw_lines<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    points: Option<&Line<'_>>,
    lines: &[Line<'_>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let all = || points.into_iter().chain(lines.iter());
    let (xlo, xhi) = range(all().flat_map(|l| l.x.iter().copied()));
    let (ylo, yhi) = range(all().flat_map(|l| l.y.iter().copied()));
    let mut ch = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(xlo..xhi, ylo..yhi)
        .map_err(|e| anyhow!("{e:?}"))?;
    ch.configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    if let Some(p) = points {
        let grey = RGBColor(150, 150, 150);
        let step = (p.x.len() / 4000).max(1);
        ch.draw_series(
            p.x.iter()
                .zip(p.y)
                .step_by(step)
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(x, y)| Circle::new((*x, *y), 1, grey.filled())),
        )
        .map_err(|e| anyhow!("{e:?}"))?
        .label(p.name)
        .legend(move |(x, y)| Circle::new((x + 9, y), 3, grey.filled()));
    }
    let width = if points.is_some() { 2 } else { 1 };
    for (i, l) in lines.iter().enumerate() {
        let col = COLOURS[i % COLOURS.len()];
        // Thin long records to at most ~4000 points per line for file size.
        let step = (l.x.len() / 4000).max(1);
        ch.draw_series(LineSeries::new(
            l.x.iter().zip(l.y).step_by(step).map(|(x, y)| (*x, *y)),
            col.stroke_width(width),
        ))
        .map_err(|e| anyhow!("{e:?}"))?
        .label(l.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    legend(&mut ch)?;
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Spectra on log–log axes (frequency, and a positive quantity).
fn draw_spectra<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    ylabel: &str,
    lines: &[Line<'_>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let pos = |v: &f64| v.is_finite() && *v > 0.0;
    // Log axes: the data's own extent (the linear plots' padding could reach zero).
    let extent = |it: &mut dyn Iterator<Item = f64>| {
        it.filter(pos)
            .fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let (xlo, xhi) = extent(&mut lines.iter().flat_map(|l| l.x.iter().copied()));
    let (ylo, yhi) = extent(&mut lines.iter().flat_map(|l| l.y.iter().copied()));
    if !(xlo < xhi && ylo <= yhi) {
        return Err(anyhow!("nothing positive to draw on log axes"));
    }
    // Spectra far below the peak say nothing: show four decades at most.
    let (ylo, yhi) = ((ylo * 0.8).max(yhi * 1e-4), yhi * 1.25);
    let mut ch = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d((xlo..xhi).log_scale(), (ylo..yhi).log_scale())
        .map_err(|e| anyhow!("{e:?}"))?;
    ch.configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc(ylabel)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, l) in lines.iter().enumerate() {
        let col = COLOURS[i % COLOURS.len()];
        let pts = l.x.iter().zip(l.y).filter(|(x, y)| pos(x) && pos(y));
        ch.draw_series(LineSeries::new(
            pts.map(|(x, y)| (*x, *y)),
            col.stroke_width(if i == 0 { 3 } else { 1 }),
        ))
        .map_err(|e| anyhow!("{e:?}"))?
        .label(l.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    legend(&mut ch)?;
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Writes `stem.png` and `stem.svg` of spectra on log–log axes (the first curve,
/// the reference, drawn thick); returns both paths.
pub fn spectra(
    stem: &Path,
    title: &str,
    ylabel: &str,
    curves: &[Line<'_>],
) -> Result<[PathBuf; 2]> {
    png_and_svg!(stem, draw_spectra(title, ylabel, curves))
}

const SIZE: (u32, u32) = (900, 600);

/// Writes `stem.png` and `stem.svg`; returns both paths.
pub fn bode(stem: &Path, title: &str, curves: &[BodeCurve<'_>]) -> Result<[PathBuf; 2]> {
    png_and_svg!(stem, draw_bode(title, curves))
}

/// Writes `stem.png` and `stem.svg` of measured points under fitted curves;
/// returns both paths.
pub fn points_and_lines(
    stem: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    points: &Line<'_>,
    curves: &[Line<'_>],
) -> Result<[PathBuf; 2]> {
    png_and_svg!(
        stem,
        draw_lines(title, xlabel, ylabel, Some(points), curves)
    )
}

/// Writes `stem.png` and `stem.svg` of line plots; returns both paths.
pub fn lines(
    stem: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    curves: &[Line<'_>],
) -> Result<[PathBuf; 2]> {
    png_and_svg!(stem, draw_lines(title, xlabel, ylabel, None, curves))
}
