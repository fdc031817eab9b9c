//! `sismo iterate`: drive iteration (time waveform replication) on the twin or a rig.

use crate::cli::error::{lab, user};
use crate::cli::link::{Backend, connect_udp, parse_io};
use crate::cli::prepare::{PrepareArgs, Prepared, prepare, warn_limits, write_run_csv};
use crate::model_io::write_text;
use crate::reference_io::RefArgs;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_lab::columns::write_csv;
use sismo_lab::iterate::{BandShare, IterateOutcome, IterateSettings, Residual, Target, iterate};
use sismo_lab::table::TwinTable;
use sismo_report::figures::{self as plots, Line};
use sismo_report::html::{self as html, Figure, esc, peak_window, rig_summary};
use sismo_rt::safety::OverrunPolicy;
use std::path::{Path, PathBuf};

/// Iterate the drive of a controller until the table replicates the reference.
///
/// Plays the reference with a controller of a design (precision by default), measures,
/// corrects the drive with an inverse of the measured frequency response (the FRF
/// from drive to measured acceleration, re-estimated from the iterations' own runs,
/// learning only where it is coherent, in the reference's and the identified band,
/// and, with the accelerometer on the rod, below 0.7 × the joint's frequency, where
/// the sensor still tells the platform's motion), and plays again,
/// with a gain of G, G/2, G/3 … so that later iterations average rather than learn
/// the sensor's noise. When the design tracks the platform, the drive is corrected
/// toward the reference seen through the sensing path, so the platform converges.
///
/// Every drive is checked against the rig's limits before it is played and refused
/// with the scale that would fit; a run that diverges (worse than 1.25 × the best)
/// ends the iteration with the best drive kept. --start-level starts at a fraction of
/// the level (labs start fragile specimens at 25 %) and doubles it each iteration.
///
/// Writes DIR/iterations.json (each iteration's indices and metrics), DIR/drive.csv
/// (the best drive: time_s, reference_m_s2, motion_m_s2 the motion asked of the
/// controller, drive_m_s2 what its feedforward was fed), DIR/summary.json (the best
/// run's figures, the noise floor a perfect table would measure and how it was
/// measured, why it stopped, and where its error is left: the index split below,
/// inside and above the learning band and by octave), DIR/report.html,
/// DIR/convergence.png|svg and DIR/iter_K/run.csv.
/// `sismo run --drive DIR/drive.csv` and `sismo rt --drive …` replay the drive.
///
/// Example: sismo design --out d.json && sismo iterate --design d.json --reference
/// elcentro --time-scale 0.5 --peak 0.5 --iterations 3 --out it/elc
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Controller whose drive is iterated (any of `sismo run --help`).
    #[arg(long, value_name = "NAME", default_value = "precision")]
    pub controller: String,
    /// Design file from `sismo design` [default: design on the rig's twin first].
    #[arg(long, value_name = "FILE.json")]
    pub design: Option<PathBuf>,
    #[command(flatten)]
    pub reference: RefArgs,
    /// Rig file (the twin's physics offline; the limits every drive is checked
    /// against) [default: the design's twin, else the embedded default].
    #[arg(long, value_name = "FILE.toml")]
    pub rig: Option<PathBuf>,
    /// The table: twin (offline, lock-step) or udp://HOST:PORT (a rig, in real time).
    #[arg(long, value_name = "SCHEME", default_value = "twin")]
    pub io: String,
    /// Most iterations after the first run.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub iterations: usize,
    /// Stop at this target: an RMS index in percent (5 means 5 %; against the
    /// reference as the sensor should read it when the design tracks the platform), or srs:FRACTION
    /// or psd:FRACTION (e.g. srs:0.95: 95 % of the response-spectrum ordinates
    /// within ±10 %).
    #[arg(long, value_name = "PCT|srs:F|psd:F")]
    pub target: Option<String>,
    /// Learning gain G (γ = G, G/2, G/3, …), in (0, 1.5].
    #[arg(long, value_name = "G", default_value_t = 1.0)]
    pub gain: f64,
    /// Level of the first run as a fraction of the reference, doubled each iteration
    /// up to 1 (0.25 for a fragile specimen).
    #[arg(long, value_name = "FRACTION", default_value_t = 1.0)]
    pub start_level: f64,
    /// Seed of the twin's sensor noise for the first run (each iteration adds one).
    #[arg(long, default_value_t = 7)]
    pub noise_seed: u64,
    /// Over UDP: ask for SCHED_FIFO, locked memory and a pinned CPU.
    #[arg(long)]
    pub realtime: bool,
    /// Over UDP: what a loop overrun does (abort on a real table; record only for a
    /// twin that steps once per command).
    #[arg(long, value_name = "POLICY", default_value = "abort", value_parser = crate::cli::link::parse_overruns)]
    pub overruns: OverrunPolicy,
    #[command(flatten)]
    pub wait: crate::cli::link::WaitArgs,
    /// Live view of every run on the rig (only with --io udp://…; see `sismo rt
    /// --help`).
    #[command(flatten)]
    pub dashboard: crate::cli::link::DashboardArgs,
    #[command(flatten)]
    pub link: crate::cli::link::LinkArgs,
    /// Write over an earlier run's results in the output folder (refused without it).
    #[arg(long)]
    pub force: bool,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

fn parse_target(s: &str) -> Result<Target> {
    let bad = || {
        user(format!(
            "--target '{s}': use a percentage (5 for an RMS index of 5 %), srs:FRACTION or psd:FRACTION"
        ))
    };
    let frac = |v: &str| -> Result<f64> {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0 && *x <= 1.0)
            .ok_or_else(bad)
    };
    if let Some(v) = s.strip_prefix("srs:") {
        return Ok(Target::Srs(frac(v)?));
    }
    if let Some(v) = s.strip_prefix("psd:") {
        return Ok(Target::Psd(frac(v)?));
    }
    let p: f64 = s.parse().map_err(|_| bad())?;
    if !(p.is_finite() && p > 0.0 && p < 100.0) {
        return Err(bad());
    }
    Ok(Target::RmsIndex(p / 100.0))
}

pub fn run(a: Args) -> Result<()> {
    let backend = parse_io(&a.io)?;
    a.dashboard.only_on_a_rig(&backend)?;
    a.link.only_on_a_rig(&backend)?;
    let overruns = a.overruns;
    let settings = IterateSettings {
        iterations: a.iterations,
        target: a.target.as_deref().map(parse_target).transpose()?,
        gain: a.gain,
        start_level: a.start_level,
        noise_seed: a.noise_seed,
        ..IterateSettings::default()
    };
    if !(a.gain.is_finite() && a.gain > 0.0 && a.gain <= 1.5) {
        return Err(user(format!("--gain must lie in (0, 1.5], got {}", a.gain)));
    }
    if !(a.start_level.is_finite() && a.start_level > 0.0 && a.start_level <= 1.0) {
        return Err(user(format!(
            "--start-level must lie in (0, 1], got {}",
            a.start_level
        )));
    }
    if a.iterations > 50 {
        return Err(user(format!(
            "--iterations: at most 50, got {}",
            a.iterations
        )));
    }
    let Prepared {
        kind,
        params,
        rig_desc,
        reference,
        design,
        design_desc,
        ..
    } = prepare(&PrepareArgs {
        controller: &a.controller,
        design: a.design.as_deref(),
        rig: a.rig.as_deref(),
        gsig: None,
        tvc: None,
        reference: &a.reference,
        out: &a.out,
        force: a.force,
    })?;
    println!("reference: {}", reference.description);
    let mut progress = |s: &str| eprintln!("[iterate] {s}");
    let outcome = match backend {
        Backend::Twin => {
            let mut table = TwinTable {
                params: params.clone(),
                description: rig_desc.clone(),
            };
            iterate(
                &mut table,
                &design,
                kind,
                &reference.values,
                &settings,
                &mut progress,
            )
            .map_err(lab)?
        }
        Backend::Udp(addr) => {
            let mut io = connect_udp(addr, Some(design.fs), &format!("--io {}", a.io), &a.link)?;
            let rig = crate::cli::link::RigSession {
                params: &params,
                io_name: &a.io,
                realtime: a.realtime,
                overruns,
                wait: a.wait,
            };
            let stop = crate::cli::link::stop_flag()?;
            let mut view = a.dashboard.open(
                &stop,
                &format!(
                    "sismo iterate · {} · {}",
                    kind.name(),
                    reference.description
                ),
            )?;
            let outcome = rig.run(&mut io, stop, view.as_mut(), |t| {
                iterate(
                    t,
                    &design,
                    kind,
                    &reference.values,
                    &settings,
                    &mut progress,
                )
                .map_err(lab)
            });
            if let Some(v) = &view {
                v.finish();
            }
            outcome?
        }
    };
    // Every iteration's run, and the table of them.
    let mut rows = Vec::new();
    for it in &outcome.iterations {
        write_run_csv(
            &a.out.join(format!("iter_{}", it.iteration)).join("run.csv"),
            &it.record,
        )?;
        let mut v = serde_json::to_value(it.summary.metrics)?;
        v["iteration"] = json!(it.iteration);
        v["rms_index_sensed"] = json!(it.rms_index_sensed);
        v["level"] = json!(it.level);
        v["gain_after"] = json!(it.gain);
        v["rms_index_in_band_60hz"] = json!(it.summary.rms_index_in_band_60hz);
        v["limits_exceeded"] = json!(it.summary.limits_exceeded);
        v["residual"] = json!(it.residual.as_ref().map(|r| json!({
            "below": r.below, "learned": r.learned, "above": r.above,
        })));
        rows.push(v);
    }
    write_text(
        &a.out.join("iterations.json"),
        &serde_json::to_string_pretty(&rows)?,
    )?;
    let fs = design.fs;
    write_csv(
        &a.out.join("drive.csv"),
        &["time_s", "reference_m_s2", "motion_m_s2", "drive_m_s2"],
        (0..outcome.drive.len()).map(|k| {
            vec![
                k as f64 / fs,
                reference.values[k],
                outcome.motion[k],
                outcome.drive[k],
            ]
        }),
    )?;
    let best = &outcome.iterations[outcome.best];
    warn_limits(&best.summary);
    let mut summary = serde_json::to_value(&best.summary)?;
    summary["controller"] = json!(kind.name());
    summary["design"] = json!(design_desc);
    summary["reference"] = json!(reference.description);
    summary["rig"] = json!(rig_desc);
    summary["io"] = json!(a.io);
    summary["best_iteration"] = json!(best.iteration);
    // `sismo run --drive DIR/drive.csv --noise-seed N` replays the best run exactly.
    summary["noise_seed"] = json!(a.noise_seed.wrapping_add(best.iteration as u64));
    summary["rms_index_sensed"] = json!(best.rms_index_sensed);
    summary["iterations_played"] = json!(outcome.iterations.len());
    summary["stopped"] = json!(outcome.stop);
    summary["learning_band_hz"] = json!([outcome.learning_band_hz.0, outcome.learning_band_hz.1]);
    summary["residual"] = json!(best.residual);
    summary["noise_floor"] = json!(outcome.floor.noise_floor);
    summary["noise_floor_how"] = json!({
        "method": "√(sensing² + noise²): sensing = RMS index of the reference through the design's sensing path (0 when the sensor is tracked); noise = RMS of the measured acceleration on a still test (the controller on a zero reference, first 0.5 s left out) over the reference's RMS",
        "sensing": outcome.floor.sensing,
        "noise": outcome.floor.noise,
        "still_rms_m_s2": outcome.floor.still_rms_m_s2,
        "still_s": outcome.floor.still_s,
    });
    summary["settings"] = json!({
        "iterations": a.iterations, "target": a.target, "gain": a.gain,
        "start_level": a.start_level, "noise_seed": a.noise_seed,
    });
    summary["sismo_version"] = json!(env!("CARGO_PKG_VERSION"));
    write_text(
        &a.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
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
        &a.out.join("convergence"),
        &format!(
            "Drive iteration of {} on {}",
            kind.name(),
            // The reference's name up to its details, so the title fits the figure.
            reference
                .description
                .split([',', '('])
                .next()
                .unwrap_or("the reference")
                .trim()
        ),
        "iteration",
        "RMS index (eq. 27), %",
        &lines,
    )?;
    let pct = |v: Option<f64>| {
        v.map(|x| format!("{:.2} %", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    for it in &outcome.iterations {
        println!(
            "iteration {} ({:.0} % level): RMS index {:.2} % against the sensed reference, {} measured, {} true",
            it.iteration,
            100.0 * it.level,
            100.0 * it.rms_index_sensed,
            pct(it.summary.rms_index),
            pct(it.summary.rms_index_true_accel)
        );
    }
    println!(
        "best: iteration {} ({} measured, {} true); noise floor {:.2} %; stopped: {}",
        best.iteration,
        pct(best.summary.rms_index),
        pct(best.summary.rms_index_true_accel),
        100.0 * outcome.floor.noise_floor,
        outcome.stop
    );
    if let Some(r) = &best.residual {
        println!("{}", residual_line(r, outcome.learning_band_hz));
    }
    write_report(
        &a.out,
        &outcome,
        &Header {
            controller: kind.name(),
            reference: &reference.description,
            design: &design_desc,
            rig: &rig_summary(&params, &rig_desc),
            io: &a.io,
            noise_seed: a.noise_seed,
        },
        fs,
    )?;
    println!(
        "wrote {}/report.html, iterations.json, drive.csv, summary.json, convergence.png|svg, figures/ and iter_*/run.csv",
        a.out.display()
    );
    Ok(())
}

/// Where the best run's error is left, in one sentence: the parts of its RMS index
/// below, inside and above the learning band.
fn residual_line(r: &Residual, band: (f64, f64)) -> String {
    let part = |b: &BandShare| match b.truth {
        Some(t) => format!("{:.2} % ({:.2} % true)", 100.0 * b.sensed, 100.0 * t),
        None => format!("{:.2} %", 100.0 * b.sensed),
    };
    format!(
        "left in the best run (sensed): {} inside the learning band {:.2}–{:.1} Hz, {} above it (out of reach of a correction learnt inside it), {} below it",
        part(&r.learned),
        band.0,
        band.1,
        part(&r.above),
        part(&r.below)
    )
}

/// What the iteration's report says it ran.
struct Header<'a> {
    controller: &'a str,
    reference: &'a str,
    design: &'a str,
    rig: &'a str,
    io: &'a str,
    noise_seed: u64,
}

/// Writes `out/report.html`: what ran, the table of iterations, the convergence,
/// the first and the best iteration around the reference's peak, their response
/// spectra and PSDs, and every file.
fn write_report(out: &Path, o: &IterateOutcome, h: &Header, fs: f64) -> Result<()> {
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)
        .map_err(|e| user(format!("cannot create {}: {e}", fig_dir.display())))?;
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
    let cut = |it: &sismo_lab::iterate::Iteration| -> (Vec<f64>, Vec<f64>) {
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
        let score = |it: &sismo_lab::iterate::Iteration| {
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
                format!("{:.3}", it.gain),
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
this sensor noise.</p>
{figures}
{budget}"#,
        controller = esc(h.controller),
        floor = 100.0 * o.floor.noise_floor,
        budget = budget.map(|(_, t)| t).unwrap_or_default(),
        figures = html::figures(&figs, 1),
    );
    write_text(
        &out.join("report.html"),
        &html::page("Sismo drive iteration", &body, out),
    )
}

/// The report's error budget: a figure of the sensed RMS index octave by octave for
/// the first and the best run, and the table of the best run's parts below,
/// inside and above the learning band with its octaves. `None` when a run has no
/// budget (a non-finite response).
fn residual_section(
    fig_dir: &Path,
    o: &IterateOutcome,
    first: &sismo_lab::iterate::Iteration,
    best: &sismo_lab::iterate::Iteration,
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
