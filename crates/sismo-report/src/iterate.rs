//! The report of `sismo iterate`: the convergence figure, the first and the best
//! iteration around the reference's peak, their response spectra and PSDs, where
//! the error is left, and report.html.

use crate::ReportError;
use crate::figures::{self as plots, Line};
use crate::html::{self as html, Figure, esc, peak_window};
use sismo_lab::documents::write_text;
use sismo_lab::iterate::{
    BandGain, BandShare, IterateOutcome, Iteration, Residual, Step, fit_words, why_worse,
};
use std::path::Path;

type Result<T> = std::result::Result<T, ReportError>;

/// Draws `out/convergence.png|svg` and the figures, and writes `out/report.html`.
pub fn write_report(out: &Path, o: &IterateOutcome, h: &Header, fs: f64) -> Result<()> {
    convergence(out, o, h)?;
    write_html(out, o, h, fs)
}

/// The RMS index per iteration: measured, sensed, true and the noise floor.
fn convergence(out: &Path, outcome: &IterateOutcome, h: &Header) -> Result<()> {
    // The convergence figure.
    let x: Vec<f64> = outcome
        .iterations
        .iter()
        .map(|i| i.iteration as f64)
        .collect();
    let meas: Vec<f64> = outcome
        .iterations
        .iter()
        .map(|i| 100.0 * i.summary.rms_index.unwrap_or(f64::NAN))
        .collect();
    let sensed: Vec<f64> = outcome
        .iterations
        .iter()
        .map(|i| 100.0 * i.rms_index_sensed)
        .collect();
    let truth: Vec<f64> = outcome
        .iterations
        .iter()
        .filter_map(|i| i.summary.rms_index_true_accel.map(|v| 100.0 * v))
        .collect();
    let floor = vec![100.0 * outcome.floor.noise_floor; x.len()];
    let mut lines = vec![
        Line {
            name: "measured",
            x: &x,
            y: &meas,
        },
        Line {
            name: "measured against the sensed reference",
            x: &x,
            y: &sensed,
        },
        Line {
            name: "noise floor (measured, perfect table)",
            x: &x,
            y: &floor,
        },
    ];
    if truth.len() == x.len() {
        lines.insert(
            2,
            Line {
                name: "true (platform)",
                x: &x,
                y: &truth,
            },
        );
    }
    plots::lines(
        &out.join("convergence"),
        &format!(
            "Drive iteration of {} on {}",
            h.controller,
            // The reference's name up to its details, a file by its own name, so
            // the title fits the figure.
            record_name(h.reference)
        ),
        "iteration",
        "RMS index (eq. 27), %",
        &lines,
    )?;
    Ok(())
}

/// What the iteration's report says it ran.
pub struct Header<'a> {
    /// The controller.
    pub controller: &'a str,
    /// The reference, as described.
    pub reference: &'a str,
    /// The design, as described.
    pub design: &'a str,
    /// The rig, summarised.
    pub rig: &'a str,
    /// The I/O.
    pub io: &'a str,
    /// Seed of iteration 0's sensor noise.
    pub noise_seed: u64,
}

/// Writes `out/report.html`: what ran, the table of iterations, the convergence,
/// the first and the best iteration around the reference's peak, their response
/// spectra and PSDs, and every file.
fn write_html(out: &Path, o: &IterateOutcome, h: &Header, fs: f64) -> Result<()> {
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| {
        sismo_lab::LabError::Input(format!("cannot create {}: {e}", fig_dir.display()))
    })?;
    let pct = |v: Option<f64>| {
        v.filter(|x| x.is_finite())
            .map(|x| format!("{:.2}", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    let first = &o.iterations[0];
    let best = &o.iterations[o.best];
    let mut figs = vec![Figure {
        png: "convergence.png".into(),
        title: "Convergence".into(),
        caption: format!(
            "The RMS index (eq. 27) per iteration: measured, against the sensed reference (what the learning \
             sees), on the platform where the rig reports it, and the noise floor (the measured index of a \
             perfect table with this sensor noise, {:.2} %). Stopped: {}.",
            100.0 * o.floor.noise_floor,
            o.stop
        ),
    }];
    // The first and the best run around the reference's peak.
    let cut = |it: &Iteration| -> (Vec<f64>, Vec<f64>) {
        let r = &it.record.reference[it.record.lead..];
        let y = &it.record.accel[it.record.lead..];
        (r.to_vec(), y.to_vec())
    };
    let (r0, y0) = cut(first);
    let (_, yb) = cut(best);
    let (w0, w1) = peak_window(&r0, fs);
    let t: Vec<f64> = (w0..w1).map(|k| k as f64 / fs).collect();
    let name0 = format!("iteration {}", first.iteration);
    let nameb = format!("iteration {} (best)", best.iteration);
    let mut lines = vec![Line {
        name: "reference",
        x: &t,
        y: &r0[w0..w1],
    }];
    lines.push(Line {
        name: &name0,
        x: &t,
        y: &y0[w0..w1],
    });
    if o.best != 0 {
        lines.push(Line {
            name: &nameb,
            x: &t,
            y: &yb[w0..w1],
        });
    }
    let window = format!("{:.2}–{:.2} s", w0 as f64 / fs, w1 as f64 / fs);
    plots::lines(
        &fig_dir.join("time"),
        &format!("reference and measured acceleration, {window}"),
        "time (s)",
        "acceleration (m/s²)",
        &lines,
    )?;
    figs.push(Figure {
        png: "figures/time.png".into(),
        title: "The first and the best iteration around the reference's peak".into(),
        caption: format!(
            "Measured acceleration over one second around the reference's peak ({window}): iteration {} \
             ({} % measured) and iteration {} ({} % measured).",
            first.iteration,
            pct(first.summary.rms_index),
            best.iteration,
            pct(best.summary.rms_index)
        ),
    });
    // Response spectrum and PSD, reference against the first and the best run.
    for (stem, what, ylabel, srs) in [
        (
            "srs",
            "5 %-damped acceleration response spectrum",
            "peak absolute acceleration (m/s²)",
            true,
        ),
        ("psd", "acceleration PSD", "PSD ((m/s²)²/Hz)", false),
    ] {
        let pair = |y: &[f64]| {
            if srs {
                sismo_core::metrics::srs_pair(&r0, y, fs)
            } else {
                sismo_core::metrics::psd_pair(&r0, y, fs)
            }
        };
        let (Some((f, a, b0)), Some((_, _, bb))) = (pair(&y0), pair(&yb)) else {
            continue;
        };
        let mut curves = vec![
            Line {
                name: "reference",
                x: &f,
                y: &a,
            },
            Line {
                name: &name0,
                x: &f,
                y: &b0,
            },
        ];
        if o.best != 0 {
            curves.push(Line {
                name: &nameb,
                x: &f,
                y: &bb,
            });
        }
        plots::spectra(&fig_dir.join(stem), what, ylabel, &curves)?;
        let score = |it: &Iteration| {
            let m = &it.summary.metrics;
            pct(if srs {
                m.srs_within_10pct
            } else {
                m.psd_within_3db
            })
        };
        figs.push(Figure {
            png: format!("figures/{stem}.png"),
            title: if srs { "Response spectrum".into() } else { "Power spectral density".into() },
            caption: format!(
                "{} of the reference (thick) and of the measured acceleration; {}: iteration {} {} %, \
                 iteration {} {} %.",
                if srs { "5 %-damped response spectrum (1/12 octave)" } else { "Welch PSD" },
                if srs { "ordinates within ±10 %" } else { "PSD lines in the reference's band within ±3 dB" },
                first.iteration,
                score(first),
                best.iteration,
                score(best)
            ),
        });
    }
    // Where the error is left: the sensed index octave by octave, first and best.
    let budget = residual_section(&fig_dir, o, first, best)?;
    if let Some((fig, _)) = &budget {
        figs.push(fig.clone());
    }
    let rows: Vec<Vec<String>> = o
        .iterations
        .iter()
        .map(|it| {
            let csv = format!("iter_{}/run.csv", it.iteration);
            let b = it.iteration == best.iteration;
            let bold = |s: String| if b { format!("<b>{s}</b>") } else { s };
            vec![
                format!("<a href=\"{csv}\">{}</a>", it.iteration),
                format!("{:.0}", 100.0 * it.level),
                bold(format!("{:.2}", 100.0 * it.rms_index_sensed)),
                bold(pct(it.summary.rms_index)),
                bold(pct(it.summary.rms_index_true_accel)),
                pct(it.summary.metrics.peak_error),
                pct(it.summary.metrics.srs_within_10pct),
                pct(it.summary.metrics.psd_within_3db),
                step_name(it.step).to_string(),
                pct(it.predicted_rms_index_sensed),
                it.correction
                    .as_ref()
                    .map(|c| format!("{:.3}", c.gain))
                    .unwrap_or_else(|| "–".into()),
            ]
        })
        .collect();
    let table = html::table(
        &[
            "iteration (run CSV)",
            "level (%)",
            "sensed (%)",
            "measured (%)",
            "true (%)",
            "peak (%)",
            "SRS ±10 % (%)",
            "PSD ±3 dB (%)",
            "step",
            "predicted (%)",
            "gain after",
        ],
        &rows,
        1,
    );
    let meta = html::header(&[
        (
            "seeds",
            esc(&format!(
                "sensor noise {} (iteration k plays with {} + k)",
                h.noise_seed, h.noise_seed
            )),
        ),
        ("rig", esc(&format!("{} ({})", h.rig, h.io))),
        ("controller", esc(&format!("{} of {}", h.controller, h.design))),
        ("reference", esc(h.reference)),
        (
            "files",
            "<a href=\"summary.json\">summary.json</a>, <a href=\"iterations.json\">iterations.json</a>, \
             <a href=\"drive.csv\">drive.csv</a> (replay with <code>sismo run --drive drive.csv</code> and the \
             summary's noise seed) and <a href=\"#files\">all the files</a>"
                .to_string(),
        ),
    ]);
    let body = format!(
        r#"<h1>Sismo: drive iteration of {controller}</h1>
{meta}
<h2>Iterations (RMS index, eq. 27)</h2>
{table}
<p class="small"><em>sensed</em>: against the reference seen through the sensing path (what the learning can see);
<em>measured</em>: against the reference itself; <em>true</em>: on the platform, where the rig reports it. The best
iteration (bold) is the one drive.csv holds. Noise floor {floor:.2} %: the measured index of a perfect table with
this sensor noise. <em>step</em>: how the run's drive was made (the last run's plus a correction, or half way back
from a worse run toward the best); <em>predicted</em>: its sensed index as the learning law predicted it before it was
played.</p>
{law}
{figures}
{budget}"#,
        controller = esc(h.controller),
        floor = 100.0 * o.floor.noise_floor,
        budget = budget.map(|(_, t)| t).unwrap_or_default(),
        law = law_section(o),
        figures = html::figures(&figs, 1),
    );
    Ok(write_text(
        &out.join("report.html"),
        &html::page("Sismo drive iteration", &body, out),
    )?)
}

fn step_name(s: Step) -> &'static str {
    match s {
        Step::First => "first",
        Step::Correction => "correction",
        Step::Halved => "half way back",
    }
}

/// What the learning law did after each run: the octaves it held back and why,
/// and a sentence for every run that got worse.
fn law_section(o: &IterateOutcome) -> String {
    let mut items: Vec<String> = o
        .iterations
        .iter()
        .filter_map(|it| {
            let c = it.correction.as_ref()?;
            let held: Vec<String> = c.bands.iter().filter_map(BandGain::held_back).collect();
            Some(format!(
                "After iteration {}: gain {:.3}{}; {}.",
                it.iteration,
                c.gain,
                fit_words(c.fit()),
                if held.is_empty() {
                    "every octave of the learning band at full gain".to_string()
                } else {
                    format!("held back in {}", held.join(", "))
                }
            ))
        })
        .collect();
    items.extend(why_worse(o));
    if items.is_empty() {
        return String::new();
    }
    format!(
        "<h3>What the learning law did</h3><p class=\"small\">Each octave is corrected by the share of its \
         error that repeats from run to run and that the measured response is certain enough to remove \
         (docs/drive-iteration.md); held back: <em>coherence</em> the error there does not repeat, \
         <em>model_error</em> the response is too uncertain, <em>noise</em> the sensor's own, <em>limits</em> the \
         step scaled to fit the rig.</p><ul>{}</ul>",
        items
            .iter()
            .map(|i| format!("<li>{}</li>", esc(i)))
            .collect::<String>()
    )
}

/// The report's error budget: a figure of the sensed RMS index octave by octave for
/// the first and the best run, and the table of the best run's parts below,
/// inside and above the learning band with its octaves. `None` when a run has no
/// budget (a non-finite response).
fn residual_section(
    fig_dir: &Path,
    o: &IterateOutcome,
    first: &Iteration,
    best: &Iteration,
) -> Result<Option<(Figure, String)>> {
    let (Some(r0), Some(rb)) = (&first.residual, &best.residual) else {
        return Ok(None);
    };
    // Octave centres on a log axis (the first octave, from 0, at 0.5 Hz); a part too
    // small for the log axis is drawn at 0.001 %.
    let centre = |b: &BandShare| {
        if b.lo_hz > 0.0 {
            (b.lo_hz * b.hi_hz).sqrt()
        } else {
            0.5 * b.hi_hz
        }
    };
    let f: Vec<f64> = rb.octaves.iter().map(centre).collect();
    let pct = |r: &Residual| -> Vec<f64> {
        r.octaves
            .iter()
            .map(|b| (100.0 * b.sensed).max(1e-3))
            .collect()
    };
    let (y0, yb) = (pct(r0), pct(rb));
    let name0 = format!("iteration {}", first.iteration);
    let nameb = format!("iteration {} (best)", best.iteration);
    let mut curves = vec![Line {
        name: &name0,
        x: &f,
        y: &y0,
    }];
    if o.best != 0 {
        curves.push(Line {
            name: &nameb,
            x: &f,
            y: &yb,
        });
    }
    plots::spectra(
        &fig_dir.join("residual"),
        "sensed RMS index by octave",
        "part of the RMS index (%)",
        &curves,
    )?;
    let (lo, hi) = o.learning_band_hz;
    let fig = Figure {
        png: "figures/residual.png".into(),
        title: "Where the error is left".into(),
        caption: format!(
            "The sensed RMS index of iteration {} and of iteration {} split by octave (each point one octave, at \
             its centre; the squares of the parts add up to the square of the index). The iterations learn over \
             {lo:.2}–{hi:.1} Hz; what stays above it is out of reach of a correction learnt there.",
            first.iteration, best.iteration
        ),
    };
    let cell = |v: Option<f64>| {
        v.map(|x| format!("{:.2}", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    let row = |what: String, b: &BandShare| vec![what, cell(Some(b.sensed)), cell(b.truth)];
    let mut rows = vec![
        row(
            format!("below the learning band (&lt; {lo:.2} Hz)"),
            &rb.below,
        ),
        row(
            format!("<b>inside the learning band ({lo:.2}–{hi:.1} Hz)</b>"),
            &rb.learned,
        ),
        row(
            format!("above the learning band (&gt; {hi:.1} Hz)"),
            &rb.above,
        ),
    ];
    rows.extend(
        rb.octaves
            .iter()
            .map(|b| row(format!("octave {:.0}–{:.0} Hz", b.lo_hz, b.hi_hz), b)),
    );
    let table = html::table(&["band", "sensed (%)", "true (%)"], &rows, 1);
    Ok(Some((
        fig,
        format!(
            "<h2>Where the error is left (iteration {})</h2>\n{table}\n<p class=\"small\">Parts of the RMS index \
             by band (one FFT of the whole run): the squares of the three parts, as of the octaves, add up to the \
             square of the index.</p>",
            best.iteration
        ),
    )))
}

/// A reference's short name for a title: its description up to the details
/// (`El Centro 1940`, `random 2–45 Hz`), a record file by its file name alone.
fn record_name(description: &str) -> String {
    let head = description
        .split([',', '('])
        .next()
        .unwrap_or("the reference")
        .trim();
    std::path::Path::new(head)
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .filter(|_| head.contains('/') || head.contains('\\'))
        .unwrap_or_else(|| head.to_string())
}

#[cfg(test)]
mod title_tests {
    use super::record_name;

    #[test]
    fn titles_name_a_record_by_its_file_name() {
        assert_eq!(
            record_name("/home/lab/records/kobe-1995.csv, time scale 0.5, 20.00 s, peak 0.300 g"),
            "kobe-1995.csv"
        );
        assert_eq!(
            record_name("El Centro 1940 (Imperial Valley-02), time scale 0.5"),
            "El Centro 1940"
        );
        assert_eq!(
            record_name("random 2–45 Hz, peak 0.500 g"),
            "random 2–45 Hz"
        );
    }
}
