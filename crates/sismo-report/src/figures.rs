//! PNG and SVG figures (plotters, pure-Rust backends, embedded DejaVu Sans so the
//! output is the same on every machine).

use crate::FigureError;
use plotters::coord::Shift;
use plotters::coord::ranged1d::AsRangedCoord;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};
use sismo_core::C64;
use std::path::{Path, PathBuf};
use std::sync::Once;

type Result<T> = std::result::Result<T, FigureError>;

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

/// The colour of a curve: every controller, and the reference, has its own in every
/// figure (TVC is always red, the reference always black); other curves take the
/// palette in order.
fn colour(name: &str, i: usize) -> RGBColor {
    let fixed = [
        ("reference", RGBColor(0, 0, 0)),
        ("tvc", RGBColor(214, 39, 40)),
        ("ffinv", RGBColor(31, 119, 180)),
        ("proposed", RGBColor(44, 160, 44)),
        ("ffinv-zpetc", RGBColor(255, 127, 14)),
        ("proposed-zpetc", RGBColor(140, 86, 75)),
        ("ffinv-preview", RGBColor(227, 119, 194)),
        ("ffinv-npzi", RGBColor(188, 189, 34)),
        ("precision", RGBColor(148, 103, 189)),
    ];
    if let Some((_, c)) = fixed.iter().find(|(n, _)| *n == name) {
        return *c;
    }
    if name.starts_with("precision-it") {
        return RGBColor(23, 190, 207);
    }
    COLOURS[i % COLOURS.len()]
}

/// Every integer multiple of a power of ten in `[lo, hi]`, with whether it is a
/// decade.
fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return out;
    }
    let mut e = lo.log10().floor() as i32;
    while 10f64.powi(e) <= hi * (1.0 + 1e-9) {
        for m in 1..10 {
            let v = m as f64 * 10f64.powi(e);
            if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                out.push((v, m == 1));
            }
        }
        e += 1;
    }
    out
}

/// Which axis of a chart [`log_grid`] draws.
#[derive(Clone, Copy, PartialEq)]
enum Axis {
    X,
    Y,
}

/// The grid and labels of a logarithmic axis, drawn by hand (plotters' own leave
/// out the labels below 10 Hz and bunch lines near 10 and 100): a light line at
/// every integer multiple of a power of ten across the chart, a darker one at each
/// decade, labels at 1, 2 and 5 of each decade. `(lo, hi)` is the logarithmic
/// axis's extent, `(a0, a1)` the other axis's.
fn log_grid<DB: DrawingBackend, X: Ranged<ValueType = f64>, Y: Ranged<ValueType = f64>>(
    ch: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    axis: Axis,
    (lo, hi): (f64, f64),
    (a0, a1): (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let at = |v: f64, a: f64| if axis == Axis::X { (v, a) } else { (a, v) };
    let (offset, pos) = if axis == Axis::X {
        ((0, 6), Pos::new(HPos::Center, VPos::Top))
    } else {
        ((-6, 0), Pos::new(HPos::Right, VPos::Center))
    };
    for (v, decade) in log_ticks(lo, hi) {
        let col = if decade {
            RGBColor(170, 170, 170)
        } else {
            RGBColor(222, 222, 222)
        };
        ch.draw_series(std::iter::once(PathElement::new(
            vec![at(v, a0), at(v, a1)],
            col.stroke_width(1),
        )))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
        let text = log_label(&v);
        if !text.is_empty() {
            let style = TextStyle::from(("sans-serif", 13).into_font()).pos(pos);
            ch.draw_series(std::iter::once(
                EmptyElement::at(at(v, a0)) + Text::new(text, offset, style),
            ))
            .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
        }
    }
    Ok(())
}

/// Labels of a logarithmic axis at 1, 2 and 5 of each decade only (the grid keeps
/// every integer multiple): readable below 10 Hz, not crowded above 50.
fn log_label(v: &f64) -> String {
    if !(v.is_finite() && *v > 0.0) {
        return String::new();
    }
    let e = v.log10().floor();
    let mant = v / 10f64.powf(e);
    let near = |m: f64| (mant - m).abs() < 1e-6 * m;
    if !(near(1.0) || near(2.0) || near(5.0)) {
        return String::new();
    }
    if *v >= 1.0 {
        format!("{v:.0}")
    } else {
        let digits = (-e) as usize;
        format!("{v:.digits$}")
    }
}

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

/// The corner of the plot where the legend hides the fewest points: the one whose
/// box (40 % of the width, 30 % of the height) holds the least data, with `x`
/// and `y` already mapped to 0..1 across the axes.
fn emptiest_corner(points: impl Iterator<Item = (f64, f64)>) -> SeriesLabelPosition {
    let mut count = [0usize; 4];
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        let (l, r, b, t) = (x < 0.4, x > 0.6, y < 0.3, y > 0.7);
        count[0] += (t && r) as usize;
        count[1] += (t && l) as usize;
        count[2] += (b && r) as usize;
        count[3] += (b && l) as usize;
    }
    let best = (0..4).min_by_key(|&i| count[i]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

/// The legend box every chart here uses, in the given corner.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    ch: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    ch.configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    Ok(())
}

/// Runs `draw(root, args…)` on an SVG backend and writes `stem.svg` and `stem.png`
/// through [`write_figure`]; evaluates to both paths.
macro_rules! png_and_svg {
    ($stem:expr, $draw:ident ( $($arg:expr),* $(,)? )) => {{
        ensure_font();
        let mut text = String::new();
        $draw(SVGBackend::with_string(&mut text, SIZE).into_drawing_area(), $($arg),*)
            .map_err(|e| FigureError::Draw(format!("drawing {}: {e}", $stem.display())))?;
        write_figure($stem, &text)
    }};
}

/// The embedded font as a font database for the SVG renderer.
fn font_db() -> std::sync::Arc<resvg::usvg::fontdb::Database> {
    static DB: std::sync::OnceLock<std::sync::Arc<resvg::usvg::fontdb::Database>> =
        std::sync::OnceLock::new();
    DB.get_or_init(|| {
        let mut db = resvg::usvg::fontdb::Database::new();
        db.load_font_data(FONT.to_vec());
        std::sync::Arc::new(db)
    })
    .clone()
}

/// Writes a figure drawn as SVG: its text set in the embedded DejaVu Sans and
/// turned into outlines, so the SVG looks the same in every viewer (it names no
/// font), and the PNG rendered from the same outlines (plotters' own bitmap text
/// drops each glyph's side bearing, which ran words together).
fn write_figure(stem: &Path, svg: &str) -> Result<[PathBuf; 2]> {
    let png = stem.with_extension("png");
    let svg_path = stem.with_extension("svg");
    let svg = svg.replace("font-family=\"sans-serif\"", "font-family=\"DejaVu Sans\"");
    let opt = resvg::usvg::Options {
        font_family: "DejaVu Sans".into(),
        fontdb: font_db(),
        ..resvg::usvg::Options::default()
    };
    let tree = resvg::usvg::Tree::from_str(&svg, &opt)
        .map_err(|e| FigureError::Draw(format!("figure {}: {e}", svg_path.display())))?;
    std::fs::write(
        &svg_path,
        tree.to_string(&resvg::usvg::WriteOptions::default()),
    )
    .map_err(|e| FigureError::Write {
        path: svg_path.display().to_string(),
        message: e.to_string(),
    })?;
    let mut pixmap = resvg::tiny_skia::Pixmap::new(SIZE.0, SIZE.1).ok_or_else(|| {
        FigureError::Draw(format!("figure {}: no pixmap of {SIZE:?}", png.display()))
    })?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    pixmap.save_png(&png).map_err(|e| FigureError::Write {
        path: png.display().to_string(),
        message: e.to_string(),
    })?;
    Ok([png, svg_path])
}

fn draw_bode<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    curves: &[BodeCurve<'_>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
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
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    mag.configure_mesh()
        .y_desc("magnitude (dB)")
        .disable_x_mesh()
        .x_labels(0)
        .x_label_formatter(&|_| String::new())
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    log_grid(&mut mag, Axis::X, (fmin, fmax), (mlo, mhi))?;
    // The first curve (what the others are compared with) is drawn wide and light
    // underneath, so a curve on top of it never hides it.
    let style = |i: usize| -> ShapeStyle {
        let col = COLOURS[i % COLOURS.len()];
        if i == 0 && curves.len() > 1 {
            col.mix(0.45).stroke_width(6)
        } else {
            col.stroke_width(2)
        }
    };
    for (i, c) in curves.iter().enumerate() {
        let st = style(i);
        mag.draw_series(LineSeries::new(
            c.freqs
                .iter()
                .zip(&mags[i])
                .filter(|(f, _)| **f > 0.0)
                .map(|(f, m)| (*f, *m)),
            st,
        ))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?
        .label(c.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], st));
    }
    let (flo, fhi) = (fmin.log10(), fmax.log10());
    let at = emptiest_corner(curves.iter().zip(&mags).flat_map(|(c, m)| {
        c.freqs
            .iter()
            .zip(m)
            .filter(|(f, _)| **f > 0.0)
            .map(move |(f, m)| ((f.log10() - flo) / (fhi - flo), (m - mlo) / (mhi - mlo)))
    }));
    legend(&mut mag, at)?;
    let mut ph = ChartBuilder::on(&bottom)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d((fmin..fmax).log_scale(), plo..phi)
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    ph.configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc("phase (deg)")
        .disable_x_mesh()
        .x_labels(0)
        .x_label_formatter(&|_| String::new())
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    log_grid(&mut ph, Axis::X, (fmin, fmax), (plo, phi))?;
    for (i, c) in curves.iter().enumerate() {
        ph.draw_series(LineSeries::new(
            c.freqs
                .iter()
                .zip(&phases[i])
                .filter(|(f, _)| **f > 0.0)
                .map(|(f, p)| (*f, *p)),
            style(i),
        ))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    }
    root.present()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    Ok(())
}

/// A drawing failure, as the figures report it.
fn drawn(e: impl std::fmt::Debug) -> FigureError {
    FigureError::Draw(format!("{e:?}"))
}

/// A chart on the axes `X` and `Y`.
type Chart<'a, DB, X, Y> = ChartContext<
    'a,
    DB,
    Cartesian2d<<X as AsRangedCoord>::CoordDescType, <Y as AsRangedCoord>::CoordDescType>,
>;

/// The report's plot frame: white, the title on top, the labels' room
/// (`y_room` pixels for the y labels), on the axes `x` and `y`.
fn captioned<'a, DB: DrawingBackend, X: AsRangedCoord, Y: AsRangedCoord>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    y_room: u32,
    x: X,
    y: Y,
) -> Result<Chart<'a, DB, X, Y>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(drawn)?;
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(y_room)
        .build_cartesian_2d(x, y)
        .map_err(drawn)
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
    let all = || points.into_iter().chain(lines.iter());
    let (xlo, xhi) = range(all().flat_map(|l| l.x.iter().copied()));
    let (ylo, yhi) = range(all().flat_map(|l| l.y.iter().copied()));
    let mut ch = captioned(&root, title, 60, xlo..xhi, ylo..yhi)?;
    // Counts (iterations) are labelled at whole numbers only.
    let whole = all().all(|l| l.x.iter().all(|x| x.fract() == 0.0)) && xhi - xlo <= 60.0;
    let mut mesh = ch.configure_mesh();
    mesh.x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 13));
    if whole {
        mesh.x_labels(((xhi - xlo).ceil() as usize + 1).max(2))
            .x_label_formatter(&whole_label);
    }
    mesh.draw()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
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
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?
        .label(p.name)
        .legend(move |(x, y)| Circle::new((x + 9, y), 3, grey.filled()));
    }
    let width = if points.is_some() { 2 } else { 1 };
    for (i, l) in lines.iter().enumerate() {
        let col = colour(l.name, i);
        // Thin long records to at most ~4000 points per line for file size.
        let step = (l.x.len() / 4000).max(1);
        ch.draw_series(LineSeries::new(
            l.x.iter().zip(l.y).step_by(step).map(|(x, y)| (*x, *y)),
            col.stroke_width(width),
        ))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?
        .label(l.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    let at = emptiest_corner(all().flat_map(|l| {
        l.x.iter()
            .zip(l.y)
            .map(|(x, y)| ((x - xlo) / (xhi - xlo), (y - ylo) / (yhi - ylo)))
    }));
    legend(&mut ch, at)?;
    root.present()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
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
        return Err(FigureError::Draw(
            "nothing positive to draw on log axes".into(),
        ));
    }
    // Spectra far below the peak say nothing: show four decades at most.
    let (ylo, yhi) = ((ylo * 0.8).max(yhi * 1e-4), yhi * 1.25);
    let mut ch = captioned(
        &root,
        title,
        70,
        (xlo..xhi).log_scale(),
        (ylo..yhi).log_scale(),
    )?;
    ch.configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc(ylabel)
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .y_labels(0)
        .x_label_formatter(&|_| String::new())
        .y_label_formatter(&|_| String::new())
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
    log_grid(&mut ch, Axis::X, (xlo, xhi), (ylo, yhi))?;
    log_grid(&mut ch, Axis::Y, (ylo, yhi), (xlo, xhi))?;
    for (i, l) in lines.iter().enumerate() {
        let col = colour(l.name, i);
        let pts = l.x.iter().zip(l.y).filter(|(x, y)| pos(x) && pos(y));
        ch.draw_series(LineSeries::new(
            pts.map(|(x, y)| (*x, *y)),
            col.stroke_width(if i == 0 { 3 } else { 1 }),
        ))
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?
        .label(l.name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    let (lx0, lx1, ly0, ly1) = (xlo.log10(), xhi.log10(), ylo.log10(), yhi.log10());
    let at = emptiest_corner(lines.iter().flat_map(|l| {
        l.x.iter()
            .zip(l.y)
            .filter(|(x, y)| pos(x) && pos(y))
            .map(move |(x, y)| {
                (
                    (x.log10() - lx0) / (lx1 - lx0),
                    (y.log10() - ly0) / (ly1 - ly0),
                )
            })
    }));
    legend(&mut ch, at)?;
    root.present()
        .map_err(|e| FigureError::Draw(format!("{e:?}")))?;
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

/// Writes `stem.png` and `stem.svg` of independent cases: each series a marker
/// of its own shape and colour, no line between them (the cases are not a
/// sequence); `marked` are abscissas where a case was left out (unstable), drawn
/// as red crosses along the bottom with `marked_name` in the legend. Returns
/// both paths.
pub fn markers(
    stem: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Line<'_>],
    marked: &[f64],
    marked_name: &str,
) -> Result<[PathBuf; 2]> {
    png_and_svg!(
        stem,
        draw_markers(title, xlabel, ylabel, series, marked, marked_name)
    )
}

/// An axis label at whole numbers only (counts: iterations, variants).
fn whole_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

fn draw_markers<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Line<'_>],
    marked: &[f64],
    marked_name: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: &dyn std::fmt::Debug| drawn(e);
    let (xlo, xhi) = range(
        series
            .iter()
            .flat_map(|l| l.x.iter().copied())
            .chain(marked.iter().copied()),
    );
    let (ylo, yhi) = range(series.iter().flat_map(|l| l.y.iter().copied()).chain([0.0]));
    let (xlo, xhi) = (xlo - 0.5, xhi + 0.5);
    let mut ch = captioned(&root, title, 60, xlo..xhi, ylo..yhi)?;
    // Variants are counted: labelled at whole numbers only.
    ch.configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 13))
        .x_label_formatter(&whole_label)
        .draw()
        .map_err(|e| err(&e))?;
    for (i, l) in series.iter().enumerate() {
        let col = colour(l.name, i);
        let pts: Vec<(f64, f64)> =
            l.x.iter()
                .zip(l.y)
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(x, y)| (*x, *y))
                .collect();
        let shape = i % 4;
        let drawn = match shape {
            0 => ch.draw_series(
                pts.iter()
                    .map(|p| Circle::new(*p, 4, col.filled()).into_dyn()),
            ),
            1 => ch.draw_series(
                pts.iter()
                    .map(|p| TriangleMarker::new(*p, 5, col.filled()).into_dyn()),
            ),
            2 => ch.draw_series(
                pts.iter()
                    .map(|p| Circle::new(*p, 4, col.stroke_width(2)).into_dyn()),
            ),
            _ => ch.draw_series(
                pts.iter()
                    .map(|p| Cross::new(*p, 4, col.stroke_width(2)).into_dyn()),
            ),
        }
        .map_err(|e| err(&e))?;
        drawn.label(l.name).legend(move |(x, y)| match shape {
            0 => Circle::new((x + 9, y), 4, col.filled()).into_dyn(),
            1 => TriangleMarker::new((x + 9, y), 5, col.filled()).into_dyn(),
            2 => Circle::new((x + 9, y), 4, col.stroke_width(2)).into_dyn(),
            _ => Cross::new((x + 9, y), 4, col.stroke_width(2)).into_dyn(),
        });
    }
    if !marked.is_empty() {
        let red = RGBColor(198, 40, 40);
        let at = ylo + 0.03 * (yhi - ylo);
        ch.draw_series(
            marked
                .iter()
                .map(|x| Cross::new((*x, at), 6, red.stroke_width(3))),
        )
        .map_err(|e| err(&e))?
        .label(marked_name)
        .legend(move |(x, y)| Cross::new((x + 9, y), 5, red.stroke_width(3)));
    }
    let at = emptiest_corner(series.iter().flat_map(|l| {
        l.x.iter()
            .zip(l.y)
            .map(|(x, y)| ((x - xlo) / (xhi - xlo), (y - ylo) / (yhi - ylo)))
    }));
    legend(&mut ch, at)?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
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
