//! The report of `sismo experiment`: the paper's figures drawn from the
//! experiment's outcome (the loops of the twin's linearised model, the
//! identification, the inverse, friction; the time histories, spectra and the
//! drive iteration of the runs), `report.json` as the typed
//! [`ExperimentReport`] and `report.html`.

use crate::ReportError;
use crate::figures::{self as plots, BodeCurve, Line};
use crate::html::{self as html, Figure, esc};
use serde_json::{Value, json};
use sismo_core::C64;
use sismo_core::control::TvcGains;
use sismo_core::control::tvc_tune::TvcLoopModel;
use sismo_core::plant::RigParams;
use sismo_lab::controllers::{ControllerKind, available};
use sismo_lab::documents::{
    DocFormat, ExperimentReport, FigureEntry, LinearisationSummary, PaperNumbers, ReferencePair,
    ReportRun, write_json, write_text,
};
use sismo_lab::experiment::{ExperimentOutcome, ExperimentRun, Timing};
use std::path::Path;
use std::time::Instant;

type Result<T> = std::result::Result<T, ReportError>;

/// What the report says about how it was made, beside the outcome.
#[derive(Debug, Clone)]
pub struct ReportSettings {
    /// The rig, as described (its file, or the embedded twin).
    pub rig_description: String,
    /// Shorter identification and references.
    pub quick: bool,
    /// Seed of the design's tests and of the random reference.
    pub seed: u64,
    /// Seed of the sensors' noise.
    pub noise_seed: u64,
    /// How to replay one run (a command line, say).
    pub reproduce: String,
    /// Whether the runs' CSVs were written to `runs/`.
    pub run_csvs: bool,
}

/// Draws every figure into `out/figures`, writes `out/report.json` and
/// `out/report.html`, and returns the report document.
pub fn write_report(
    out: &Path,
    outcome: &ExperimentOutcome,
    params: &RigParams,
    settings: &ReportSettings,
) -> Result<ExperimentReport> {
    let start = Instant::now();
    let fig_dir = out.join("figures");
    let mut design_figs = loop_figures(outcome, params, out, &fig_dir)?;
    design_figs.extend(model_figures(outcome, params, out, &fig_dir)?);
    let mut result_figs = iteration_figure(outcome, out, &fig_dir)?;
    result_figs.extend(time_history_figures(outcome, params, out, &fig_dir)?);
    result_figs.extend(spectra_figures(outcome, params, out, &fig_dir)?);
    // The time histories first, then the spectra, then the iteration.
    result_figs.sort_by_key(|f| {
        f.png
            .trim_start_matches("figures/fig")
            .split('_')
            .next()
            .and_then(|n| n.parse::<u32>().ok())
            .unwrap_or(u32::MAX)
    });
    // Files numbered as the report numbers them: the results first, then the design.
    for (i, f) in result_figs
        .iter_mut()
        .chain(design_figs.iter_mut())
        .enumerate()
    {
        renumber(out, f, i + 1)?;
    }
    let mut timings = outcome.timings.clone();
    timings.push(Timing {
        step: "figures".into(),
        seconds: start.elapsed().as_secs_f64(),
    });
    let lin = &outcome.linearisation;
    let report = ExperimentReport {
        format: DocFormat::of("sismo-experiment-report"),
        sismo_version: env!("CARGO_PKG_VERSION").into(),
        rig: settings.rig_description.clone(),
        quick: settings.quick,
        seed: settings.seed,
        noise_seed: settings.noise_seed,
        references: ReferencePair {
            random: outcome.random.description.clone(),
            earthquake: outcome.earthquake.description.clone(),
            earthquake_unit: outcome.earthquake.unit.clone(),
        },
        reproduce: settings.reproduce.clone(),
        linearisation: LinearisationSummary {
            omega_h_hz: lin.omega_h / (2.0 * std::f64::consts::PI),
            xi_h: lin.xi_h,
            kv: lin.kv,
        },
        design: outcome.design.design.clone(),
        runs: outcome
            .runs
            .iter()
            .map(|r| ReportRun {
                reference: r.reference.into(),
                controller: r.controller.clone(),
                csv: settings
                    .run_csvs
                    .then(|| format!("runs/{}-{}.csv", r.reference, r.controller)),
                summary: r.summary.clone(),
            })
            .collect(),
        checks: outcome.checks.clone(),
        notes: outcome.notes.clone(),
        paper: PaperNumbers::published(),
        figures: result_figs
            .iter()
            .chain(&design_figs)
            .enumerate()
            .map(|(i, f)| FigureEntry {
                number: i + 1,
                title: f.title.clone(),
                caption: f.caption.clone(),
                png: f.png.clone(),
                svg: f.png.replace(".png", ".svg"),
            })
            .collect(),
        timings_s: timings,
    };
    write_json(&out.join("report.json"), &report)?;
    write_html(
        out,
        &report,
        outcome,
        &result_figs,
        &design_figs,
        &html::rig_summary(params, &settings.rig_description),
    )?;
    Ok(report)
}

/// Renames a figure's PNG and SVG (`figures/figK_name.*`) to the number `n` the
/// report gives it (`figures/figNN_name.*`).
fn renumber(out: &Path, f: &mut Figure, n: usize) -> Result<()> {
    let Some(rest) = f
        .png
        .strip_prefix("figures/fig")
        .and_then(|r| r.split_once('_').map(|(_, name)| name.to_string()))
    else {
        return Ok(());
    };
    let png = format!("figures/fig{n:02}_{rest}");
    for (from, to) in [
        (f.png.clone(), png.clone()),
        (f.png.replace(".png", ".svg"), png.replace(".png", ".svg")),
    ] {
        if from != to && out.join(&from).exists() {
            std::fs::rename(out.join(&from), out.join(&to))
                .map_err(|e| sismo_lab::LabError::Io(format!("renaming {from} to {to}: {e}")))?;
        }
    }
    f.png = png;
    Ok(())
}

/// A figure whose PNG is named relative to the report's folder.
fn fig(out: &Path, png: &Path, title: &str, caption: String) -> Figure {
    Figure {
        png: png.strip_prefix(out).unwrap_or(png).display().to_string(),
        title: title.to_string(),
        caption,
    }
}

/// The twin's displacement and acceleration loops with and without the
/// acceleration feedback and the feedforward (the paper's Figs. 6 and 7).
fn loop_figures(
    outcome: &ExperimentOutcome,
    params: &RigParams,
    out: &Path,
    fig_dir: &Path,
) -> Result<Vec<Figure>> {
    let mut design_figs = Vec::new();
    let fig = |png: &Path, title: &str, caption: String| fig(out, png, title, caption);
    let tvc = outcome.design.tuned.config;
    let tune = &outcome.design.tuned.report;
    let gsig = tvc.gsig;
    let lin = &outcome.linearisation;
    let loop_model = TvcLoopModel::new(params, lin, gsig, tvc.velocity_crossover_hz)?;
    let no_kfa = TvcGains {
        kfa: 0.0,
        ..tvc.gains
    };
    let no_ff = TvcGains {
        krv: 0.0,
        kra: 0.0,
        ..tvc.gains
    };
    let f_model = loop_model.freqs.clone();
    let d_with = loop_model.displacement_loop(&tvc.gains);
    let d_without = loop_model.displacement_loop(&no_kfa);
    let a_with = loop_model.accel_response(&tvc.gains);
    let a_without = loop_model.accel_response(&no_ff);
    let sel = |h: &[C64]| -> (Vec<f64>, Vec<C64>) {
        f_model
            .iter()
            .zip(h)
            .filter(|(f, _)| **f >= 0.5 && **f <= 300.0)
            .map(|(f, v)| (*f, *v))
            .unzip()
    };
    let (f1, dw) = sel(&d_with);
    let (_, dwo) = sel(&d_without);
    // A closed loop that is unstable has no frequency response: it is left out, and
    // the caption says so.
    let displacement_only_stable = loop_model.is_stable(&no_kfa);
    let mut curves6 = vec![BodeCurve {
        name: "TVC (displacement + acceleration feedback)",
        freqs: &f1,
        h: &dw,
    }];
    if displacement_only_stable {
        curves6.push(BodeCurve {
            name: "displacement feedback only (Kfa = 0)",
            freqs: &f1,
            h: &dwo,
        });
    }
    let p = plots::bode(
        &fig_dir.join("fig6_displacement_frf"),
        "displacement loop x/x_c (model of the twin)",
        &curves6,
    )?;
    design_figs.push(fig(
        &p[0],
        "Displacement loop x/x_c with and without acceleration feedback (the paper's Fig. 6)",
        if displacement_only_stable {
            format!(
                "From the twin's linearised model with the tuned gains (Kfd {:.1} 1/m, Kfa {:.5} s²/m). \
                 The acceleration feedback damps the oil-column resonance at {:.1} Hz.",
                tvc.gains.kfd, tvc.gains.kfa, lin.omega_h / (2.0 * std::f64::consts::PI)
            )
        } else {
            format!(
                "From the twin's linearised model with the tuned gains (Kfd {:.1} 1/m, Kfa {:.5} s²/m). \
                 With displacement feedback only (Kfa = 0) the loop is unstable at this Kfd, so it has no \
                 frequency response and is not drawn: the acceleration feedback is what makes this gain usable \
                 (oil column at {:.1} Hz).",
                tvc.gains.kfd, tvc.gains.kfa, lin.omega_h / (2.0 * std::f64::consts::PI)
            )
        },
    ));
    let (_, aw) = sel(&a_with);
    let (_, awo) = sel(&a_without);
    let p = plots::bode(
        &fig_dir.join("fig7_acceleration_frf"),
        "acceleration a/a_ref (model of the twin)",
        &[
            BodeCurve {
                name: "TVC with feedforward",
                freqs: &f1,
                h: &aw,
            },
            BodeCurve {
                name: "without feedforward (Krv = Kra = 0)",
                freqs: &f1,
                h: &awo,
            },
        ],
    )?;
    design_figs.push(fig(
        &p[0],
        "Acceleration a/a_ref with and without the TVC feedforward (the paper's Fig. 7)",
        format!(
            "From the twin's linearised model. The feedforward (Krv {:.5} s, Kra {:.3e} s²) widens the \
             modelled acceleration bandwidth to {:.1} Hz.",
            tvc.gains.krv, tvc.gains.kra, tune.accel_bandwidth_hz
        ),
    ));
    Ok(design_figs)
}

/// The identification (Fig. 8), the ZMETC inverse (Fig. 9) and, when it was
/// identified, the friction law (Fig. 16).
fn model_figures(
    outcome: &ExperimentOutcome,
    params: &RigParams,
    out: &Path,
    fig_dir: &Path,
) -> Result<Vec<Figure>> {
    let mut design_figs = Vec::new();
    let fig = |png: &Path, title: &str, caption: String| fig(out, png, title, caption);
    let fs = params.simulation.sample_rate_hz;
    let d = &outcome.design.design;
    let id = &outcome.design.identified;
    let est = &id.frf;
    let fit66 = &id.fit66;
    let band: Vec<usize> = (0..est.freqs.len())
        .filter(|&k| est.freqs[k] >= 1.0 && est.freqs[k] <= 100.0_f64.min(0.45 * fs))
        .collect();
    let fb: Vec<f64> = band.iter().map(|&k| est.freqs[k]).collect();
    let hb: Vec<C64> = band.iter().map(|&k| est.h1[k]).collect();
    let m66: Vec<C64> = fb.iter().map(|&f| fit66.model.eval_hz(f)).collect();
    let mut curves = vec![
        BodeCurve {
            name: "measured H1",
            freqs: &fb,
            h: &hb,
        },
        BodeCurve {
            name: "fitted (6,6)",
            freqs: &fb,
            h: &m66,
        },
    ];
    let md: Vec<C64> = match &id.fit_delay {
        Some(b) => fb.iter().map(|&f| b.model.eval_hz(f)).collect(),
        None => Vec::new(),
    };
    let dname = id
        .fit_delay
        .as_ref()
        .map(|b| {
            format!(
                "fitted (3,6) with {} sample{} of delay",
                b.model.delay,
                if b.model.delay == 1 { "" } else { "s" }
            )
        })
        .unwrap_or_default();
    if id.fit_delay.is_some() {
        curves.push(BodeCurve {
            name: &dname,
            freqs: &fb,
            h: &md,
        });
    }
    let p = plots::bode(
        &fig_dir.join("fig8_identification"),
        "identified TVC-controlled table (a_meas / a_g)",
        &curves,
    )?;
    design_figs.push(fig(
        &p[0],
        "Identification of the TVC-controlled table (the paper's Fig. 8)",
        format!(
            "H1 estimate from the identification run and the fitted (6,6) model: FRF error {:.2} % rms \
             over the fit band; non-minimum-phase zeros {}. The estimate is in identification_frf.csv.",
            100.0 * fit66.rms_rel_error,
            html::zeros_text(&fit66.nmp_zeros)
        ),
    ));
    let model = d.model()?;
    let zmetc = d.inverse("zmetc")?;
    let ideal: Vec<C64> = fb.iter().map(|&f| 1.0 / fit66.model.eval_hz(f)).collect();
    let inv_h: Vec<C64> = fb
        .iter()
        .map(|&f| zmetc.eval(model.domain.point(f)))
        .collect();
    let t_h: Vec<C64> = fb
        .iter()
        .map(|&f| zmetc.eval(model.domain.point(f)) * fit66.model.eval_hz(f))
        .collect();
    let p = plots::bode(
        &fig_dir.join("fig9_inverse"),
        "ZMETC inverse against the ideal inverse 1/P",
        &[
            BodeCurve {
                name: "ideal 1/P (unstable)",
                freqs: &fb,
                h: &ideal,
            },
            BodeCurve {
                name: "ZMETC inverse",
                freqs: &fb,
                h: &inv_h,
            },
            BodeCurve {
                name: "tracking T = P·C",
                freqs: &fb,
                h: &t_h,
            },
        ],
    )?;
    let zm_lag = d
        .inverses
        .iter()
        .find(|i| i.name == "zmetc")
        .map(|i| i.residual_lag_samples)
        .unwrap_or(f64::NAN);
    design_figs.push(fig(
        &p[0],
        "ZMETC inverse against the ideal inverse 1/P, and the tracking function (the paper's Fig. 9)",
        format!(
            "The ideal inverse (wide, light) is unstable: the model has non-minimum-phase zeros. ZMETC keeps \
             its magnitude exactly (the curves coincide in the upper panel) and gives up phase; the tracking \
             function P·C is flat in magnitude with a residual lag of {} samples.",
            if zm_lag.is_finite() { format!("{zm_lag:.2}") } else { "–".into() }
        ),
    ));
    if let Some(fr) = &outcome.design.friction {
        let fit = &fr.file.fit;
        let (v, f) = fr.measured(fs);
        // The Stribeck region and the viscous slope: ±8 Stribeck velocities.
        let window = 8.0 * fit.model.stribeck_velocity_m_per_s;
        let skip = fs as usize;
        let (pv, pf): (Vec<f64>, Vec<f64>) = v
            .iter()
            .zip(&f)
            .skip(skip)
            .filter(|(v, _)| v.abs() <= window)
            .map(|(v, f)| (1e3 * v, *f))
            .unzip();
        let lv: Vec<f64> = (-400..=400).map(|k| window * k as f64 / 400.0).collect();
        let lf: Vec<f64> = lv.iter().map(|&v| fit.model.force(v)).collect();
        let lv_mm: Vec<f64> = lv.iter().map(|v| 1e3 * v).collect();
        let p = plots::points_and_lines(
            &fig_dir.join("fig16_friction"),
            "friction identified on the friction test",
            "velocity (mm/s)",
            "friction force A·(pa − pb) − m·a (N)",
            &Line {
                name: "measured",
                x: &pv,
                y: &pf,
            },
            &[Line {
                name: "fitted Coulomb + Stribeck + viscous",
                x: &lv_mm,
                y: &lf,
            }],
        )?;
        design_figs.push(fig(
            &p[0],
            "Friction identified on the friction test",
            format!(
                "Friction force A·(pa − pb) − m·a against velocity on the slow friction test, and the fitted law: \
                 Coulomb {:.0} N, static {:.0} N, Stribeck velocity {:.1} mm/s, viscous {:.0} N·s/m. Only the \
                 piston area comes from the rig file.",
                fit.model.coulomb_n,
                fit.model.static_n,
                1e3 * fit.model.stribeck_velocity_m_per_s,
                fit.model.viscous_n_s_per_m
            ),
        ));
    }
    Ok(design_figs)
}

/// The drive iteration of precision on both references (the RMS index per
/// iteration, sensed and on the platform).
fn iteration_figure(
    outcome: &ExperimentOutcome,
    out: &Path,
    fig_dir: &Path,
) -> Result<Vec<Figure>> {
    let mut result_figs = Vec::new();
    let fig = |png: &Path, title: &str, caption: String| fig(out, png, title, caption);
    // Drive iteration of precision on both references (3 iterations), beside the
    // runs without iteration; its convergence as a figure.
    let conv: Vec<(&str, Vec<f64>, Vec<f64>)> = outcome
        .convergence
        .iter()
        .map(|c| {
            let pct = |v: &[f64]| v.iter().map(|x| 100.0 * x).collect::<Vec<f64>>();
            (c.reference, pct(&c.sensed), pct(&c.true_index))
        })
        .collect();
    if available(&outcome.design.design).contains(&ControllerKind::Precision) {
        let xs: Vec<Vec<f64>> = conv
            .iter()
            .map(|(_, s, _)| (0..s.len()).map(|k| k as f64).collect())
            .collect();
        let names: Vec<(String, String)> = conv
            .iter()
            .map(|(r, _, _)| (format!("{r}: sensed"), format!("{r}: true (platform)")))
            .collect();
        let mut lines = Vec::new();
        for (i, (_, s, t)) in conv.iter().enumerate() {
            lines.push(Line {
                name: &names[i].0,
                x: &xs[i],
                y: s,
            });
            lines.push(Line {
                name: &names[i].1,
                x: &xs[i],
                y: t,
            });
        }
        let p = plots::lines(
            &fig_dir.join("fig17_iteration"),
            "drive iteration of precision",
            "iteration",
            "RMS index (eq. 27), %",
            &lines,
        )?;
        let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
        result_figs.push(fig(
            &p[0],
            "Drive iteration of precision",
            format!(
                "The RMS index per iteration (0 = precision without iteration), against the sensed reference \
                 (what the iteration can see) and on the platform (the twin's truth). {}",
                conv.iter()
                    .map(|(r, sn, t)| format!(
                        "{r}: {:.2} % → {:.2} % sensed, {:.2} % → {:.2} % on the platform.",
                        sn.first().copied().unwrap_or(f64::NAN),
                        last(sn),
                        t.first().copied().unwrap_or(f64::NAN),
                        last(t)
                    ))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        ));
    }
    Ok(result_figs)
}

/// A fraction as "12.34 %", "–" when missing.
fn pct_of(v: Option<f64>) -> String {
    v.map(|x| format!("{:.2} %", 100.0 * x))
        .unwrap_or_else(|| "–".into())
}

/// The runs drawn for `rname`: the paper's three controllers, the best of the
/// others and the iterated drive.
fn shown<'a>(runs: &'a [ExperimentRun], rname: &str) -> Vec<&'a ExperimentRun> {
    let of = |c: &str| {
        runs.iter()
            .find(|r| r.reference == rname && r.controller == c)
    };
    let mut v: Vec<&ExperimentRun> = ["tvc", "ffinv", "proposed"]
        .iter()
        .filter_map(|c| of(c))
        .collect();
    let best_other = runs
        .iter()
        .filter(|r| {
            r.reference == rname
                && !["tvc", "ffinv", "proposed"].contains(&r.controller.as_str())
                && !r.controller.starts_with("precision-it")
        })
        .min_by(|x, y| {
            let k = |r: &ExperimentRun| r.summary.rms_index.unwrap_or(f64::INFINITY);
            k(x).total_cmp(&k(y))
        });
    v.extend(best_other);
    v.extend(
        runs.iter()
            .filter(|r| r.reference == rname && r.controller.starts_with("precision-it")),
    );
    v
}

/// One second around each reference's peak: the reference and the measured
/// acceleration, and the tracking error (the paper's Figs. 10–13).
fn time_history_figures(
    outcome: &ExperimentOutcome,
    params: &RigParams,
    out: &Path,
    fig_dir: &Path,
) -> Result<Vec<Figure>> {
    let mut result_figs = Vec::new();
    let fig = |png: &Path, title: &str, caption: String| fig(out, png, title, caption);
    let fs = params.simulation.sample_rate_hz;
    for rname in ["random", "earthquake"] {
        let group = shown(&outcome.runs, rname);
        if group.is_empty() {
            continue;
        }
        let g0 = group[0];
        let (w0, w1) = html::peak_window(&g0.record.reference[g0.record.lead..], fs);
        let cut = |rr: &ExperimentRun, v: &[f64]| -> Vec<f64> {
            v[rr.record.lead + w0..rr.record.lead + w1].to_vec()
        };
        let t: Vec<f64> = (w0..w1).map(|k| k as f64 / fs).collect();
        let refw = cut(g0, &g0.record.reference);
        let ys: Vec<(String, Vec<f64>)> = group
            .iter()
            .map(|rr| (rr.controller.clone(), cut(rr, &rr.record.accel)))
            .collect();
        let errs: Vec<(String, Vec<f64>)> = ys
            .iter()
            .map(|(n, y)| (n.clone(), y.iter().zip(&refw).map(|(a, b)| a - b).collect()))
            .collect();
        let mut lines_v = vec![Line {
            name: "reference",
            x: &t,
            y: &refw,
        }];
        for (n, y) in &ys {
            lines_v.push(Line { name: n, x: &t, y });
        }
        let lines_e: Vec<Line> = errs
            .iter()
            .map(|(n, e)| Line {
                name: n,
                x: &t,
                y: e,
            })
            .collect();
        let (fig_a, fig_e, paper_a, paper_e) = if rname == "random" {
            ("fig10_random", "fig11_random_error", "Fig. 10", "Fig. 11")
        } else {
            (
                "fig12_earthquake",
                "fig13_earthquake_error",
                "Fig. 12",
                "Fig. 13",
            )
        };
        let indices = group
            .iter()
            .map(|rr| format!("{} {}", rr.controller, pct_of(rr.summary.rms_index)))
            .collect::<Vec<_>>()
            .join(", ");
        let window = format!("{:.2}–{:.2} s", w0 as f64 / fs, w1 as f64 / fs);
        for (stem, what, ylabel, curves, paper_fig) in [
            (
                fig_a,
                "reference and measured acceleration",
                "acceleration (m/s²)",
                &lines_v,
                paper_a,
            ),
            (
                fig_e,
                "tracking error (measured − reference)",
                "error (m/s²)",
                &lines_e,
                paper_e,
            ),
        ] {
            let p = plots::lines(
                &fig_dir.join(stem),
                &format!("{rname}: {what}, {window}"),
                "time (s)",
                ylabel,
                curves,
            )?;
            result_figs.push(fig(
                &p[0],
                &format!("{rname}: {what} around the reference's peak (the paper's {paper_fig})"),
                format!(
                    "One second around the peak of the reference ({window}), measured acceleration; the paper's three \
                     controllers, the best of the others and the iterated drive. RMS index over the whole record \
                     (eq. 27, measured): {indices}."
                ),
            ));
        }
    }
    Ok(result_figs)
}

/// The spectra labs judge a test by: the earthquake's 5 %-damped response
/// spectrum and the random test's PSD, reference against measured.
fn spectra_figures(
    outcome: &ExperimentOutcome,
    params: &RigParams,
    out: &Path,
    fig_dir: &Path,
) -> Result<Vec<Figure>> {
    let mut result_figs = Vec::new();
    let fig = |png: &Path, title: &str, caption: String| fig(out, png, title, caption);
    let fs = params.simulation.sample_rate_hz;
    // The spectra labs judge a test by: the earthquake's 5 %-damped response
    // spectrum and the random test's PSD, reference against measured.
    for (rname, stem, what, ylabel) in [
        (
            "earthquake",
            "fig14_earthquake_srs",
            "5 %-damped acceleration response spectrum",
            "peak absolute acceleration (m/s²)",
        ),
        (
            "random",
            "fig15_random_psd",
            "acceleration PSD",
            "PSD ((m/s²)²/Hz)",
        ),
    ] {
        let mut curves: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        let mut scores = Vec::new();
        for rr in shown(&outcome.runs, rname) {
            let (r, y) = (
                &rr.record.reference[rr.record.lead..],
                &rr.record.accel[rr.record.lead..],
            );
            let pair = if rname == "earthquake" {
                sismo_core::metrics::srs_pair(r, y, fs)
            } else {
                sismo_core::metrics::psd_pair(r, y, fs)
            };
            if let Some((f, a, b)) = pair {
                if curves.is_empty() {
                    curves.push(("reference".into(), f.clone(), a));
                }
                curves.push((rr.controller.clone(), f, b));
                let m = &rr.summary.metrics;
                let score = if rname == "earthquake" {
                    m.srs_within_10pct
                } else {
                    m.psd_within_3db
                };
                scores.push(format!("{} {}", rr.controller, pct_of(score)));
            }
        }
        if curves.is_empty() {
            continue;
        }
        let lines_s: Vec<Line> = curves
            .iter()
            .map(|(n, f, v)| Line {
                name: n,
                x: f,
                y: v,
            })
            .collect();
        let p = plots::spectra(
            &fig_dir.join(stem),
            &format!("{rname}: {what}"),
            ylabel,
            &lines_s,
        )?;
        let (title, caption) = if rname == "earthquake" {
            (
                "earthquake: 5 %-damped acceleration response spectrum",
                format!(
                    "Peak absolute acceleration of 5 %-damped oscillators (1/12 octave) driven by the reference \
                     (thick) and by each measured acceleration. Ordinates within ±10 % of the reference's: {}.",
                    scores.join(", ")
                ),
            )
        } else {
            (
                "random: acceleration power spectral density",
                format!(
                    "Welch PSD of the reference (thick) and of each measured acceleration. PSD lines in the \
                     reference's band within ±3 dB: {}.",
                    scores.join(", ")
                ),
            )
        };
        result_figs.push(fig(&p[0], title, caption));
    }
    Ok(result_figs)
}
/// A number of a JSON value with `digits` decimals, "–" when missing.
fn num(v: &Value, digits: usize) -> String {
    v.as_f64()
        .filter(|x| x.is_finite())
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// A fraction as a percentage, "–" when missing or not finite.
fn pct_f(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{:.2}", 100.0 * x))
        .unwrap_or_else(|| "–".into())
}

/// A fraction as a percentage, "–" when missing.
fn pct(v: &Value) -> String {
    v.as_f64()
        .filter(|x| x.is_finite())
        .map(|x| format!("{:.2}", 100.0 * x))
        .unwrap_or_else(|| "–".into())
}

/// The design as readable tables with units (the whole design is in design.json).
fn design_tables(d: &Value) -> String {
    let g = &d["tvc"]["gains"];
    let t = &d["tvc"]["tuning"];
    let m = &d["model"];
    let zeros: Vec<String> = m["nmp_zeros"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|z| {
                    format!(
                        "{}{:+.3}j",
                        num(&z[0], 3),
                        z[1].as_f64().unwrap_or(f64::NAN)
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let row = |k: &str, v: String, u: &str| vec![esc(k), v, esc(u)];
    let mut tvc = vec![
        row("Kfd (displacement feedback)", num(&g["kfd"], 2), "1/m"),
        row("Kfv (velocity feedback)", num(&g["kfv"], 5), "s/m"),
        row("Kfa (acceleration feedback)", num(&g["kfa"], 6), "s²/m"),
        row("Krd (displacement feedforward)", num(&g["krd"], 3), "–"),
        row("Krv (velocity feedforward)", num(&g["krv"], 6), "s"),
        row(
            "Kra (acceleration feedforward)",
            g["kra"]
                .as_f64()
                .map(|x| format!("{x:.3e}"))
                .unwrap_or_else(|| "–".into()),
            "s²",
        ),
        row("tuning", esc(t["method"].as_str().unwrap_or("–")), ""),
        row("modulus margin", num(&t["modulus_margin"], 3), "–"),
        row(
            "modelled acceleration bandwidth",
            num(&t["accel_bandwidth_hz"], 1),
            "Hz",
        ),
        row(
            "modelled displacement bandwidth",
            num(&t["displacement_bandwidth_hz"], 1),
            "Hz",
        ),
    ];
    tvc.push(row(
        "generator inverse corner",
        num(&d["generator_inverse"]["corner_hz"], 2),
        "Hz",
    ));
    let mut out = String::from("<h3>Three-variable control</h3>");
    out += &html::table(&["quantity", "value", "unit"], &tvc, 1);
    out += "<h3>Identified model and inverses</h3>";
    let mut model = vec![
        row(
            "orders (numerator, denominator)",
            format!("{}", m["orders"]).replace(['[', ']'], ""),
            "",
        ),
        row(
            "fit band",
            format!(
                "{}–{}",
                num(&m["band_used_hz"][0], 1),
                num(&m["band_used_hz"][1], 1)
            ),
            "Hz",
        ),
        row("FRF error (rms, relative)", pct(&m["rms_rel_error"]), "%"),
        row(
            "non-minimum-phase zeros",
            if zeros.is_empty() {
                "none".into()
            } else {
                zeros.join(", ")
            },
            "z-plane",
        ),
    ];
    if !d["model_with_delay"].is_null() {
        model.push(row(
            "model with delay: FRF error",
            pct(&d["model_with_delay"]["rms_rel_error"]),
            "%",
        ));
    }
    out += &html::table(&["quantity", "value", "unit"], &model, 1);
    let inv: Vec<Vec<String>> = d["inverses"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|i| {
            vec![
                esc(i["name"].as_str().unwrap_or("")),
                i["preview"].to_string(),
                num(&i["residual_lag_samples"], 3),
                num(&i["max_gain_error_db"], 3),
                num(&i["max_phase_error_deg"], 2),
            ]
        })
        .collect();
    out += "<p></p>";
    out += &html::table(
        &[
            "inverse",
            "preview (samples)",
            "residual lag (samples)",
            "max gain error (dB)",
            "max phase error (°)",
        ],
        &inv,
        1,
    );
    let obs: Vec<Vec<String>> = d["observers"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|o| {
            vec![
                esc(o["inverse"].as_str().unwrap_or("")),
                esc(o["q"]["kind"].as_str().unwrap_or("")),
                num(&o["q"]["fb_hz"], 1),
                o["q_delay"].to_string(),
                format!(
                    "{} at {} Hz",
                    num(&o["small_gain"], 3),
                    num(&o["small_gain_at_hz"], 1)
                ),
                if o["passes"].as_bool().unwrap_or(false) {
                    "robustly stable".into()
                } else {
                    "refused".into()
                },
            ]
        })
        .collect();
    if !obs.is_empty() {
        out += "<h3>Disturbance observers</h3>";
        out += &html::table(
            &[
                "on inverse",
                "Q",
                "f_b (Hz)",
                "q (samples)",
                "small-gain figure (eq. 24)",
                "verdict",
            ],
            &obs,
            2,
        );
    }
    let f = &d["friction"];
    if !f.is_null() {
        let fm = &f["fit"]["model"];
        out += "<h3>Friction (identified on the table)</h3>";
        out += &html::table(
            &["quantity", "value", "unit"],
            &[
                row("Coulomb", num(&fm["coulomb_n"], 1), "N"),
                row("static", num(&fm["static_n"], 1), "N"),
                row(
                    "Stribeck velocity",
                    fm["stribeck_velocity_m_per_s"]
                        .as_f64()
                        .map(|v| format!("{:.2}", 1e3 * v))
                        .unwrap_or_else(|| "–".into()),
                    "mm/s",
                ),
                row("viscous", num(&fm["viscous_n_s_per_m"], 0), "N·s/m"),
                row("moving mass (fitted)", num(&f["fit"]["mass_kg"], 1), "kg"),
                row(
                    "piston area (rig file)",
                    num(
                        &(f["piston_area_m2"]
                            .as_f64()
                            .map(|a| json!(1e4 * a))
                            .unwrap_or(Value::Null)),
                        1,
                    ),
                    "cm²",
                ),
                row(
                    "fit residual (rms)",
                    num(&f["fit"]["residual_rms_n"], 1),
                    "N",
                ),
            ],
            1,
        );
    }
    let pr = &d["precision"];
    if !pr.is_null() {
        out += &format!(
            "<h3>precision: the feedforward chosen on evidence</h3><p class=\"small\">Validation test: {}. \
             Chosen: <b>{}</b>, in bold below, on what any table can tell: the measured index and \
             the platform's index estimated from the measurement through the inverse sensing path \
             (the twin's true platform index is shown beside them, for comparison; it chose nothing).</p>",
            esc(pr["validation"].as_str().unwrap_or("")),
            esc(pr["chosen"]
                .as_str()
                .map(String::from)
                .unwrap_or_else(|| format!(
                    "ffinv-{}{}",
                    pr["inverse"].as_str().unwrap_or(""),
                    if pr["friction"].as_bool().unwrap_or(false) {
                        " with friction compensation"
                    } else {
                        ""
                    }
                ))
                .as_str())
        );
        let chosen = pr["chosen"].as_str();
        let rows: Vec<Vec<String>> = pr["runs"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|r| {
                let b = chosen.is_some() && r["controller"].as_str() == chosen;
                let cell = |s: String| if b { format!("<b>{s}</b>") } else { s };
                vec![
                    cell(esc(r["controller"].as_str().unwrap_or(""))),
                    cell(pct(&r["rms_index"])),
                    cell(pct(&r["rms_index_platform_estimate"])),
                    pct(&r["rms_index_true"]),
                ]
            })
            .collect();
        out += &html::table(
            &[
                "candidate",
                "measured (%)",
                "platform, estimated (%)",
                "platform, twin's truth (%)",
            ],
            &rows,
            1,
        );
    }
    if !d["sensing"].is_null() {
        let sp = &d["sensing"]["path"];
        out += &format!(
            "<p class=\"small\">Sensing path (rig file): anti-alias filter {} Hz; rod–platform joint {} N/m, {} N·s/m; \
             precision tracks the {}.</p>",
            num(&sp["anti_alias_hz"], 0),
            sp["joint"]["stiffness_n_per_m"]
                .as_f64()
                .map(|x| format!("{x:.3e}"))
                .unwrap_or_else(|| "–".into()),
            num(&sp["joint"]["damping_n_s_per_m"], 0),
            esc(d["sensing"]["track"].as_str().unwrap_or("platform")),
        );
    }
    out
}

/// Writes `out/report.html`: what was run, the results table, the results'
/// figures, then the observer, the notes, the design and every file.
fn write_html(
    out: &Path,
    report: &ExperimentReport,
    outcome: &ExperimentOutcome,
    result_figs: &[Figure],
    design_figs: &[Figure],
    rig: &str,
) -> Result<()> {
    let results = &outcome.runs;
    // The lowest measured index of each reference is in bold.
    let best = |rname: &str| {
        results
            .iter()
            .filter(|r| r.reference == rname)
            .filter_map(|r| r.summary.rms_index)
            .fold(f64::INFINITY, f64::min)
    };
    let mut rows = Vec::new();
    for r in results {
        let s = &r.summary;
        let p = report.paper.index(r.reference, &r.controller);
        let csv = format!("runs/{}-{}.csv", r.reference, r.controller);
        let name = if out.join(&csv).exists() {
            format!("<a href=\"{}\">{}</a>", esc(&csv), esc(&r.controller))
        } else {
            esc(&r.controller)
        };
        let b = r.summary.rms_index == Some(best(r.reference));
        let measured = if b {
            format!("<b>{}</b>", pct_f(s.rms_index))
        } else {
            pct_f(s.rms_index)
        };
        rows.push(vec![
            r.reference.to_string(),
            name,
            measured,
            pct_f(s.rms_index_true_accel),
            pct_f(s.rms_index_in_band_60hz),
            pct_f(s.rms_index_delay_removed),
            s.delay_samples
                .map(|v| v.to_string())
                .unwrap_or_else(|| "–".into()),
            pct_f(s.metrics.peak_error),
            pct_f(s.metrics.srs_within_10pct),
            pct_f(s.metrics.psd_within_3db),
            pct_f(p),
        ]);
    }
    let results_table = html::table(
        &[
            "reference",
            "controller (run CSV)",
            "measured",
            "true",
            "in band",
            "lag-free",
            "shift",
            "peak",
            "SRS ±10 %",
            "PSD ±3 dB",
            "paper",
        ],
        &rows,
        2,
    );
    let notes: String = report
        .notes
        .iter()
        .map(|n| format!("<li>{}</li>", esc(n)))
        .collect();
    let dob_words: String = report
        .checks
        .dob_effect
        .iter()
        .map(|e| {
            format!(
                "<li>{}: feedforward inverse {} %, with the observer {} % — the observer {}.</li>",
                esc(&e.reference),
                pct_f(e.ffinv),
                pct_f(e.proposed),
                if e.dob_helps {
                    "helps"
                } else {
                    "does not help here"
                }
            )
        })
        .collect();
    let meta = html::header(&[
        (
            "seeds",
            esc(&format!(
                "design and random reference {}, sensor noise {}",
                report.seed, report.noise_seed
            )),
        ),
        ("rig", esc(rig)),
        (
            "references",
            esc(&format!(
                "{}; {}{}",
                report.references.random,
                report.references.earthquake,
                report
                    .references
                    .earthquake_unit
                    .as_ref()
                    .map(|u| format!(" (read in {u})"))
                    .unwrap_or_default()
            )),
        ),
        (
            "files",
            format!(
                "<a href=\"report.json\">report.json</a> (every number here), <a href=\"design.json\">design.json</a> \
                 (replay with <code>sismo run --design design.json --controller C</code>), \
                 <a href=\"identification_frf.csv\">identification_frf.csv</a>, {} and <a href=\"#files\">all the files</a>",
                if out.join("runs").is_dir() {
                    "every run's CSV (linked from the table)"
                } else {
                    "no run CSVs (--no-run-csv)"
                }
            ),
        ),
    ]);
    let headline = headline(results);
    let n_results = result_figs.len();
    let body = format!(
        r#"<h1>Sismo: the founding paper's experiment on the digital twin</h1>
<p class="small">Tang, Zhu, Shen &amp; Li (2014), §4: three-variable control, identification of the TVC-controlled
table, a ZMETC inverse and a disturbance observer, compared with Sismo's further controllers.</p>
<p class="headline">{headline}</p>
{meta}
<h2>Tracking (RMS index, eq. 27, %)</h2>
{results_table}
<p class="small"><em>measured</em>: the paper's index on the measured acceleration (the lowest per reference in bold);
<em>true</em>: on the twin's true platform acceleration; <em>in band</em>: 0–60 Hz; <em>lag-free</em>: after the best
whole-sample shift (<em>shift</em>, positive when the table lags); <em>peak</em>: signed error of the peak;
<em>SRS ±10 %</em>: share of 5 %-damped response-spectrum ordinates within ±10 %; <em>PSD ±3 dB</em>: share of PSD
lines in the reference's band within ±3 dB. The paper's numbers come from another table and record (1987 Baja
California): for comparison, not targets.</p>
{result_figures}
<h2>What the disturbance observer does here</h2><ul>{dob_words}</ul>
<p class="small">The twin contains the disturbances the paper names: valve dead zone, joint clearance, friction.</p>
<h2>Notes</h2><ul class="small">{notes}</ul>
<h2>Design</h2>
{design_figures}
{design}"#,
        result_figures = html::figures(result_figs, 1),
        design_figures = html::figures(design_figs, n_results + 1),
        design = design_tables(&serde_json::to_value(&report.design)?),
    );
    Ok(write_text(
        &out.join("report.html"),
        &html::page("Sismo experiment", &body, out),
    )?)
}

/// The report's opening sentences: per reference, the controller with the
/// lowest measured index and the first limit its motion went beyond (if any),
/// and where iterating the drive raised the measured index while the platform's
/// own came down.
fn headline(runs: &[ExperimentRun]) -> String {
    let mut out = Vec::new();
    for rname in ["random", "earthquake"] {
        let of = |c: &str| {
            runs.iter()
                .find(|r| r.reference == rname && r.controller == c)
        };
        let Some(best) = runs
            .iter()
            .filter(|r| r.reference == rname)
            .filter(|r| r.summary.rms_index.is_some())
            .min_by(|a, b| {
                a.summary
                    .rms_index
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&b.summary.rms_index.unwrap_or(f64::INFINITY))
            })
        else {
            continue;
        };
        let limit = best
            .summary
            .limits_exceeded
            .first()
            .map(|e| format!("; its motion went beyond a limit ({e})"))
            .unwrap_or_default();
        out.push(format!(
            "On the {rname} reference <b>{}</b> tracks best: {} % measured, {} % on the platform{limit}.",
            esc(&best.controller),
            pct_f(best.summary.rms_index),
            pct_f(best.summary.rms_index_true_accel),
        ));
        let iterated = runs
            .iter()
            .find(|r| r.reference == rname && r.controller.starts_with("precision-it"));
        if let (Some(p), Some(it)) = (of("precision"), iterated) {
            let (pm, im) = (p.summary.rms_index, it.summary.rms_index);
            let (pt, itt) = (
                p.summary.rms_index_true_accel,
                it.summary.rms_index_true_accel,
            );
            if let (Some(pm), Some(im), Some(pt), Some(itt)) = (pm, im, pt, itt)
                && im > pm
                && itt < pt
            {
                out.push(format!(
                    "Iterating precision's drive ({}) raised the measured index from {} % to {} % while the \
                     platform's came down from {} % to {} %: the iteration aims at the platform, and the \
                     accelerometer reads it through the sensing path (anti-alias lag, the joint), so a \
                     platform on the reference reads off it.",
                    esc(&it.controller),
                    pct_f(Some(pm)),
                    pct_f(Some(im)),
                    pct_f(Some(pt)),
                    pct_f(Some(itt)),
                ));
            }
        }
    }
    out.join(" ")
}
