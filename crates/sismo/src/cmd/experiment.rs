//! `sismo experiment`: the founding paper's §4 on the twin — tune, identify, invert,
//! compare — with a report a lab would keep.

use super::design::rig_description;
use super::run::{checked_reference, parse_gsig, parse_tune, prepare_out_dir, write_run_csv};
use crate::model_io::write_text;
use crate::plots::{self, BodeCurve, Line};
use crate::reference_io::RefArgs;
use crate::rig_io::load_rig;
use crate::{lab, user};
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::{Value, json};
use sismo_core::C64;
use sismo_core::control::QFilter;
use sismo_core::control::TvcGains;
use sismo_core::control::tvc_tune::TvcLoopModel;
use sismo_core::plant::linearise;
use sismo_lab::controllers::ControllerKind;
use sismo_lab::iterate::{IterateSettings, iterate};
use sismo_lab::procedure::{DesignSettings, RunOutcome, compare, design};
use sismo_lab::summary::RunSummary;
use sismo_lab::table::TwinTable;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Reproduce the founding paper's experiment (§4) on the digital twin.
///
/// 1. tune TVC (automatic, with the analytic eq. 6–7 gains beside it);
/// 2. identify the TVC-controlled table: 0.5 g, 2–100 Hz random, H1 (Hann, 50 %
///    overlap), complex curve fit to a (6,6) model and, beyond the paper, a model with
///    an explicit delay;
/// 3. design the ZMETC inverse (eq. 26) and the disturbance observer (robust margin
///    of eq. 24 against the measured FRF);
/// 4. run TVC, TVC + feedforward inverse and the proposed scheme (feedforward inverse +
///    DOB), plus ZPETC, NPZ-ignore and preview inverses, on a 0.5 g 2–45 Hz random
///    reference and on a record (El Centro 1940 time-compressed by half by default);
/// 5. write design.json, report.json, report.html, every run as CSV and every figure
///    as PNG and SVG.
///
/// The procedure is the library's (`sismo design`) and every run is the same as
/// `sismo run --design DIR/design.json --controller C` with the experiment's
/// reference options and noise seed: the two give the same figures to the digit.
///
/// Examples: sismo experiment            (everything on the embedded twin);
/// sismo experiment --reference my-record.AT2 --peak 0.3 --rig my-rig.toml
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Rig file [default: the embedded twin of the paper's table].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Output folder [default: sismo-out/experiment-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Seed of the identification excitation and of the random reference.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Shorter identification (40 s) and records, for tests and a first look.
    #[arg(long)]
    quick: bool,
    /// TVC reference generator: damped (default), paper or VG,DG (see `sismo run --help`).
    #[arg(long, value_name = "KIND", default_value = "damped")]
    gsig: String,
    /// TVC gains: auto (the paper's procedure on the linearised twin) or analytic
    /// (eq. 6–7, which ignore the valve and the delays; refused when unstable).
    #[arg(long, value_name = "MODE", default_value = "auto")]
    tvc: String,
    /// The record of the earthquake comparison: elcentro, northridge, or a PEER
    /// .AT2 / CSV file (see `sismo run --help`).
    #[arg(long, value_name = "KIND|FILE", default_value = "elcentro")]
    reference: String,
    /// Peak of both references, g.
    #[arg(long, value_name = "G", default_value_t = 0.5)]
    peak: f64,
    /// Time scale of the record (0.5 halves its duration, as in the paper).
    #[arg(long, value_name = "FACTOR", default_value_t = 0.5)]
    time_scale: f64,
    /// Seed of the twin's sensor noise in the comparison runs (`sismo run`'s default).
    #[arg(long, default_value_t = 7)]
    noise_seed: u64,
    /// Bandwidth f_b of the observer's Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    fb: f64,
    /// High-pass corner of the observer's band-pass Q, Hz: below the test band, and
    /// above the generator's corner, where the loop from a_ref has no gain.
    #[arg(long, value_name = "HZ", default_value_t = 1.0)]
    hp: f64,
}

fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

struct Step {
    name: &'static str,
    start: Instant,
}

impl Step {
    fn new(name: &'static str) -> Self {
        eprintln!("[{name}] ...");
        Step {
            name,
            start: Instant::now(),
        }
    }
    fn done(self, timings: &mut Vec<(String, f64)>) {
        let s = self.start.elapsed().as_secs_f64();
        eprintln!("[{}] done in {:.2} s", self.name, s);
        timings.push((self.name.to_string(), s));
    }
}

/// One controller's run on one reference.
struct RunResult {
    reference: &'static str,
    controller: String,
    rec: sismo_rt::offline::RunRecord,
    lead: usize,
    summary: RunSummary,
}

/// The paper's published figures, for the report.
fn paper_numbers() -> Value {
    json!({
        "tvc_gains_paper_units": {"kfd": 22.5, "kfa": 0.025, "kfv": 0.0, "krd": 1.0, "krv": 0.84, "kra": 0.00053},
        "oil_column_hz": 32.0,
        "tvc_bandwidth_hz": 60.0,
        "eq25_nmp_zeros": [[7.337, 0.0], [1.0395, 2.0714], [1.0395, -2.0714]],
        "rms_index": {
            "random": {"tvc": 1.4492, "ffinv": 0.9087, "proposed": 0.7212},
            "earthquake": {"tvc": 1.0037, "ffinv": 0.5924, "proposed": 0.4082},
        },
        "earthquake_record": "1987 Baja California, duration compressed by half (ours: El Centro 1940, same treatment)",
    })
}

fn table_row(r: &RunResult) -> String {
    let s = &r.summary;
    let pct = |v: Option<f64>| {
        v.map(|v| format!("{:>8.2}", 100.0 * v))
            .unwrap_or_else(|| "       –".into())
    };
    let m = &s.metrics;
    format!(
        "{:<11} {:<15} {} {} {} {}   {:>4} {} {} {}",
        r.reference,
        r.controller,
        pct(s.rms_index),
        pct(s.rms_index_true_accel),
        pct(s.rms_index_in_band_60hz),
        pct(s.rms_index_delay_removed),
        s.delay_samples.map(|v| v.to_string()).unwrap_or_default(),
        pct(m.peak_error),
        pct(m.srs_within_10pct),
        pct(m.psd_within_3db),
    )
}

pub fn run(a: Args) -> Result<()> {
    let t_all = Instant::now();
    let gsig = parse_gsig(&a.gsig)?;
    let mode = parse_tune(&a.tvc)?;
    if !(a.peak.is_finite() && a.peak > 0.0 && a.peak <= 5.0) {
        return Err(user(format!("--peak must lie in (0, 5] g, got {}", a.peak)));
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("sismo-out/experiment-{}", timestamp())));
    prepare_out_dir(&out)?;
    let runs_dir = out.join("runs");
    let fig_dir = out.join("figures");
    prepare_out_dir(&runs_dir)?;
    prepare_out_dir(&fig_dir)?;
    let params = load_rig(a.rig.as_deref())?;
    let rig_desc = rig_description(a.rig.as_deref());
    let fs = params.simulation.sample_rate_hz;
    let mut timings = Vec::new();
    let mut figures: Vec<(String, String)> = Vec::new();
    let rel = |p: &Path| p.strip_prefix(&out).unwrap_or(p).display().to_string();

    // 1–3. The design: the library's procedure on the twin.
    let step = Step::new("1–3 tune, identify, design");
    let settings = DesignSettings {
        seed: a.seed,
        gsig,
        tune: mode,
        ident_duration_s: if a.quick { 40.0 } else { 120.0 },
        q: QFilter::BandPass {
            fb_hz: a.fb,
            xi: 0.7,
            hp_hz: a.hp,
        },
        ..DesignSettings::default()
    };
    let mut table = TwinTable {
        params: params.clone(),
        description: rig_desc.clone(),
    };
    let outcome = design(&mut table, &settings, &mut |s: &str| eprintln!("  {s}")).map_err(lab)?;
    let d = &outcome.design;
    d.save(&out.join("design.json")).map_err(lab)?;
    let tvc = outcome.tuned.config;
    let tune = &outcome.tuned.report;
    step.done(&mut timings);

    let step = Step::new("figures of the design");
    let lin = linearise(&params, 0.0, 0.0, false)?;
    let loop_model = TvcLoopModel::new(&params, &lin, gsig, tvc.velocity_crossover_hz)?;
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
    let p = plots::bode(
        &fig_dir.join("fig6_displacement_frf"),
        "Fig. 6: displacement loop x/x_c (model of the twin)",
        &[
            BodeCurve {
                name: "TVC (displacement + acceleration feedback)",
                freqs: &f1,
                h: &dw,
            },
            BodeCurve {
                name: "displacement feedback only (Kfa = 0)",
                freqs: &f1,
                h: &dwo,
            },
        ],
    )?;
    figures.push((
        "Fig. 6 — displacement FRF with and without acceleration feedback".into(),
        rel(&p[0]),
    ));
    let (_, aw) = sel(&a_with);
    let (_, awo) = sel(&a_without);
    let p = plots::bode(
        &fig_dir.join("fig7_acceleration_frf"),
        "Fig. 7: acceleration a/a_ref (model of the twin)",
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
    figures.push((
        "Fig. 7 — acceleration FRF with and without feedforward".into(),
        rel(&p[0]),
    ));
    let id = &outcome.identified;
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
        .map(|b| format!("fitted (3,6) with {} samples of delay", b.model.delay))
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
        "Fig. 8: identified TVC-controlled table (a_meas / a_g)",
        &curves,
    )?;
    figures.push((
        "Fig. 8 — measured FRF and the identified models".into(),
        rel(&p[0]),
    ));
    crate::frf_io::write_frf_csv(
        &out.join("identification_frf.csv"),
        est,
        Some(
            &est.freqs
                .iter()
                .map(|&f| fit66.model.eval_hz(f))
                .collect::<Vec<_>>(),
        ),
    )?;
    let model = d.model().map_err(lab)?;
    let zmetc = d.inverse("zmetc").map_err(lab)?;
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
        "Fig. 9: ZMETC inverse against the ideal inverse 1/P",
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
    figures.push((
        "Fig. 9 — ZMETC inverse, ideal inverse and tracking function".into(),
        rel(&p[0]),
    ));
    if let Some(fr) = &outcome.friction {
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
            "Fig. 16: friction identified on the friction test",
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
        figures.push((
            format!(
                "Fig. 16 — friction: Coulomb {:.0} N, static {:.0} N, Stribeck {:.1} mm/s, viscous {:.0} N·s/m",
                fit.model.coulomb_n,
                fit.model.static_n,
                1e3 * fit.model.stribeck_velocity_m_per_s,
                fit.model.viscous_n_s_per_m
            ),
            rel(&p[0]),
        ));
    }
    step.done(&mut timings);

    // 4. Run and compare: the same references and noise seed as `sismo run` gets
    // from these options.
    let step = Step::new("4 run and compare");
    let dur = if a.quick { 5.0 } else { 10.0 };
    let random_args = RefArgs {
        reference: "random".into(),
        band: "2,45".into(),
        peak: Some(a.peak),
        rms: None,
        duration: dur,
        frequency: 10.0,
        time_scale: 1.0,
        seed: a.seed,
    };
    let record_args = RefArgs {
        reference: a.reference.clone(),
        time_scale: a.time_scale,
        ..random_args.clone()
    };
    // Every controller must fit: the TVC's generator and the generator-inverting
    // feedforwards' effective one.
    let generators = [gsig, d.generator_inverse.effective()];
    let (r_random, _) = checked_reference(&params, &random_args, &generators)?;
    let (r_eq, _) = checked_reference(&params, &record_args, &generators)?;
    let offered = sismo_lab::controllers::available(d);
    let (compared, skipped) = compare(
        &mut table,
        d,
        &[("random", &r_random.values), ("earthquake", &r_eq.values)],
        &ControllerKind::ALL,
        a.noise_seed,
    )
    .map_err(lab)?;
    let mut results: Vec<RunResult> = Vec::new();
    for c in compared {
        let RunOutcome {
            controller,
            record,
            summary,
        } = c.outcome;
        let rname = if c.reference == "random" {
            "random"
        } else {
            "earthquake"
        };
        write_run_csv(&runs_dir.join(format!("{rname}-{controller}.csv")), &record)?;
        results.push(RunResult {
            reference: rname,
            controller: controller.name().to_string(),
            lead: record.lead,
            rec: record,
            summary,
        });
    }
    // Drive iteration of precision on both references (3 iterations), beside the
    // runs without iteration; its convergence as a figure.
    let mut conv: Vec<(&str, Vec<f64>, Vec<f64>)> = Vec::new();
    if offered.contains(&ControllerKind::Precision) {
        for (rname, r) in [("random", &r_random.values), ("earthquake", &r_eq.values)] {
            let it = iterate(
                &mut table,
                d,
                ControllerKind::Precision,
                r,
                &IterateSettings {
                    noise_seed: a.noise_seed,
                    ..IterateSettings::default()
                },
                &mut |_| {},
            )
            .map_err(lab)?;
            conv.push((
                rname,
                it.iterations
                    .iter()
                    .map(|i| 100.0 * i.rms_index_sensed)
                    .collect(),
                it.iterations
                    .iter()
                    .map(|i| 100.0 * i.summary.rms_index_true_accel.unwrap_or(f64::NAN))
                    .collect(),
            ));
            let best = it
                .iterations
                .into_iter()
                .nth(it.best)
                .ok_or_else(|| anyhow::anyhow!("the iteration kept no run"))?;
            let name = format!("precision-it{}", best.iteration);
            write_run_csv(&runs_dir.join(format!("{rname}-{name}.csv")), &best.record)?;
            results.push(RunResult {
                reference: rname,
                controller: name,
                lead: best.record.lead,
                rec: best.record,
                summary: best.summary,
            });
        }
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
            "Fig. 17: drive iteration of precision",
            "iteration",
            "RMS index (eq. 27), %",
            &lines,
        )?;
        figures.push((
            "Fig. 17 — drive iteration: the index against the sensed reference and the platform's, per iteration".into(),
            rel(&p[0]),
        ));
    }
    // Each reference's rows together, the iterated one after the others.
    results.sort_by_key(|r| r.reference != "random");
    // Time histories: a 1 s window in the middle, reference and each main controller.
    for rname in ["random", "earthquake"] {
        let group: Vec<&RunResult> = results
            .iter()
            .filter(|r| {
                r.reference == rname
                    && ["tvc", "ffinv", "proposed"].contains(&r.controller.as_str())
            })
            .collect();
        if group.is_empty() {
            continue;
        }
        let n0 = group[0].rec.t.len() - group[0].lead;
        let (w0, w1) = (n0 / 2, (n0 / 2 + (fs as usize)).min(n0));
        let cut =
            |rr: &RunResult, v: &[f64]| -> Vec<f64> { v[rr.lead + w0..rr.lead + w1].to_vec() };
        let t: Vec<f64> = (w0..w1).map(|k| k as f64 / fs).collect();
        let refw = cut(group[0], &group[0].rec.reference);
        let ys: Vec<(String, Vec<f64>)> = group
            .iter()
            .map(|rr| (rr.controller.clone(), cut(rr, &rr.rec.accel)))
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
        let (fig_a, fig_e) = if rname == "random" {
            ("fig10_random", "fig11_random_error")
        } else {
            ("fig12_earthquake", "fig13_earthquake_error")
        };
        for (stem, what, ylabel, curves) in [
            (
                fig_a,
                "reference and measured acceleration",
                "acceleration (m/s²)",
                &lines_v,
            ),
            (fig_e, "tracking error", "error (m/s²)", &lines_e),
        ] {
            let p = plots::lines(
                &fig_dir.join(stem),
                &format!("{rname}: {what} (1 s window)"),
                "time (s)",
                ylabel,
                curves,
            )?;
            figures.push((format!("{rname} — {what}"), rel(&p[0])));
        }
    }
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
        for rr in results.iter().filter(|r| {
            r.reference == rname
                && ["tvc", "ffinv", "proposed", "precision"].contains(&r.controller.as_str())
        }) {
            let (r, y) = (&rr.rec.reference[rr.lead..], &rr.rec.accel[rr.lead..]);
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
        figures.push((format!("{rname} — {what}"), rel(&p[0])));
    }
    step.done(&mut timings);

    // 5. Report.
    let step = Step::new("5 report");
    let runs_json: Vec<Value> = results
        .iter()
        .map(|r| -> Result<Value> {
            let mut v = serde_json::to_value(&r.summary)?;
            v["reference"] = json!(r.reference);
            v["controller"] = json!(r.controller);
            v["csv"] = json!(format!("runs/{}-{}.csv", r.reference, r.controller));
            Ok(v)
        })
        .collect::<Result<_>>()?;
    let paper = paper_numbers();
    let index_of = |rname: &str, c: &str| {
        results
            .iter()
            .find(|r| r.reference == rname && r.controller == c)
            .and_then(|r| r.summary.rms_index)
    };
    let ffinv_beats_tvc = ["random", "earthquake"]
        .iter()
        .all(|r| matches!((index_of(r, "ffinv"), index_of(r, "tvc")), (Some(a), Some(b)) if a < b));
    let dob_effect: Vec<Value> = ["random", "earthquake"]
        .iter()
        .map(|r| {
            json!({"reference": r, "ffinv": index_of(r, "ffinv"), "proposed": index_of(r, "proposed"),
                   "dob_helps": matches!((index_of(r, "proposed"), index_of(r, "ffinv")), (Some(a), Some(b)) if a < b)})
        })
        .collect();
    let mut notes = d.notes.clone();
    notes.extend(skipped);
    for r in &results {
        for e in &r.summary.limits_exceeded {
            notes.push(format!("{} / {}: {e}", r.reference, r.controller));
        }
    }
    let report = json!({
        "sismo_version": env!("CARGO_PKG_VERSION"),
        "rig": rig_desc,
        "quick": a.quick,
        "seed": a.seed,
        "noise_seed": a.noise_seed,
        "references": {"random": r_random.description, "earthquake": r_eq.description},
        "reproduce": format!(
            "sismo run --design design.json --controller C --reference {} --time-scale {} --peak {} --noise-seed {} (and --reference random --band 2,45 --duration {dur} --seed {} --peak {})",
            a.reference, a.time_scale, a.peak, a.noise_seed, a.seed, a.peak
        ),
        "linearisation": {"omega_h_hz": lin.omega_h / (2.0 * std::f64::consts::PI), "xi_h": lin.xi_h, "kv": lin.kv},
        "design": d,
        "runs": runs_json,
        "checks": {"ffinv_beats_tvc_on_both": ffinv_beats_tvc, "dob_effect": dob_effect},
        "notes": notes,
        "paper": paper,
        "figures": figures.iter().map(|(t, p)| json!({"title": t, "png": p, "svg": p.replace(".png", ".svg")})).collect::<Vec<_>>(),
        "timings_s": timings.iter().map(|(n, s)| json!({"step": n, "seconds": s})).collect::<Vec<_>>(),
    });
    write_text(
        &out.join("report.json"),
        &serde_json::to_string_pretty(&report)?,
    )?;
    write_html(&out.join("report.html"), &report, &results, &figures)?;
    step.done(&mut timings);

    // Console summary.
    println!(
        "Sismo experiment on {} ({:.2} s)",
        rig_desc,
        t_all.elapsed().as_secs_f64()
    );
    println!(
        "TVC: Kfd {:.1} 1/m, Kfa {:.5} s²/m, Krv {:.5} s, Kra {:.3e} s²; modelled acceleration bandwidth {:.1} Hz",
        tvc.gains.kfd, tvc.gains.kfa, tvc.gains.krv, tvc.gains.kra, tune.accel_bandwidth_hz
    );
    println!(
        "identified (6,6): FRF error {:.2} % rms, NMP zeros {}",
        100.0 * fit66.rms_rel_error,
        fit66
            .nmp_zeros
            .iter()
            .map(|z| format!("{:.3}{:+.3}j", z.re, z.im))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let zm = d.inverses.iter().find(|i| i.name == "zmetc");
    println!(
        "ZMETC inverse: lag {:.2} samples; observer: {}",
        zm.map(|i| i.residual_lag_samples).unwrap_or(f64::NAN),
        if d.observers.iter().any(|o| o.passes) {
            format!("f_b {} Hz band-pass", a.fb)
        } else {
            "none robustly stable".to_string()
        }
    );
    println!();
    println!(
        "RMS index (eq. 27), %:   measured     true  in-band  lag-free  shift     peak   SRS±10%   PSD±3dB"
    );
    println!("reference   controller");
    for r in &results {
        println!("{}", table_row(r));
    }
    println!(
        "paper: random TVC 144.92, ffinv 90.87, proposed 72.12; earthquake TVC 100.37, ffinv 59.24, proposed 40.82"
    );
    for n in &notes {
        println!("note: {n}");
    }
    println!(
        "wrote {}/report.html, report.json, design.json, runs/*.csv, figures/*.png|svg",
        out.display()
    );
    Ok(())
}

/// The design as a small table with units (the whole design is in design.json).
fn design_table(d: &Value, esc: &dyn Fn(&str) -> String) -> String {
    let num = |v: &Value, digits: usize| {
        v.as_f64()
            .map(|x| format!("{x:.digits$}"))
            .unwrap_or_else(|| "–".into())
    };
    let g = &d["tvc"]["gains"];
    let t = &d["tvc"]["tuning"];
    let m = &d["model"];
    let zeros: Vec<String> = m["nmp_zeros"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|z| {
                    format!(
                        "{:.3}{:+.3}j",
                        z[0].as_f64().unwrap_or(f64::NAN),
                        z[1].as_f64().unwrap_or(f64::NAN)
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let mut rows = vec![
        (
            "TVC gains".to_string(),
            format!(
                "Kfd {} 1/m, Kfa {} s²/m, Krv {} s, Kra {} s² ({} tuning, modulus margin {})",
                num(&g["kfd"], 1),
                num(&g["kfa"], 5),
                num(&g["krv"], 5),
                g["kra"]
                    .as_f64()
                    .map(|x| format!("{x:.3e}"))
                    .unwrap_or_default(),
                t["method"].as_str().unwrap_or(""),
                num(&t["modulus_margin"], 2)
            ),
        ),
        (
            "identified model".to_string(),
            format!(
                "(6,6), FRF error {} % rms over {}–{} Hz; non-minimum-phase zeros {}",
                m["rms_rel_error"]
                    .as_f64()
                    .map(|x| format!("{:.2}", 100.0 * x))
                    .unwrap_or_default(),
                num(&m["band_used_hz"][0], 1),
                num(&m["band_used_hz"][1], 1),
                zeros.join(", ")
            ),
        ),
    ];
    for o in d["observers"].as_array().into_iter().flatten() {
        rows.push((
            format!("observer on {}", o["inverse"].as_str().unwrap_or("")),
            format!(
                "Q {} f_b {} Hz, q = {} samples; small gain {} at {} Hz → {}",
                o["q"]["kind"].as_str().unwrap_or(""),
                num(&o["q"]["fb_hz"], 1),
                o["q_delay"],
                num(&o["small_gain"], 3),
                num(&o["small_gain_at_hz"], 1),
                if o["passes"].as_bool().unwrap_or(false) {
                    "robustly stable"
                } else {
                    "refused"
                }
            ),
        ));
    }
    let body: String = rows
        .iter()
        .map(|(k, v)| {
            format!(
                "<tr><td>{}</td><td style=\"text-align:left\">{}</td></tr>\n",
                esc(k),
                esc(v)
            )
        })
        .collect();
    format!("<table>{body}</table>")
}

fn write_html(
    path: &Path,
    report: &Value,
    results: &[RunResult],
    figures: &[(String, String)],
) -> Result<()> {
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let pct = |v: &Value| {
        v.as_f64()
            .map(|x| format!("{:.2}", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    let paper = &report["paper"]["rms_index"];
    let mut rows = String::new();
    for r in results {
        let s = serde_json::to_value(&r.summary)?;
        let p = &paper[r.reference][r.controller.as_str()];
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            r.reference,
            esc(&r.controller),
            pct(&s["rms_index"]),
            pct(&s["rms_index_true_accel"]),
            pct(&s["rms_index_in_band_60hz"]),
            pct(&s["rms_index_delay_removed"]),
            s["delay_samples"],
            pct(&s["metrics"]["peak_error"]),
            pct(&s["metrics"]["correlation"]),
            pct(&s["metrics"]["srs_within_10pct"]),
            pct(&s["metrics"]["psd_within_3db"]),
            if p.is_null() { "–".into() } else { pct(p) }
        ));
    }
    let mut figs = String::new();
    for (t, p) in figures {
        figs.push_str(&format!(
            "<figure><img src=\"{p}\" alt=\"{t}\"><figcaption>{t} (<a href=\"{svg}\">SVG</a>)</figcaption></figure>\n",
            t = esc(t),
            svg = p.replace(".png", ".svg")
        ));
    }
    let notes: String = report["notes"]
        .as_array()
        .map(|v| {
            v.iter()
                .filter_map(|n| n.as_str())
                .map(|n| format!("<li>{}</li>", esc(n)))
                .collect()
        })
        .unwrap_or_default();
    let dob_words: String = report["checks"]["dob_effect"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|e| {
                    format!(
                        "<li>{}: feedforward inverse {} %, with the observer {} % — the observer {}.</li>",
                        e["reference"].as_str().unwrap_or(""),
                        pct(&e["ffinv"]),
                        pct(&e["proposed"]),
                        if e["dob_helps"].as_bool().unwrap_or(false) { "helps" } else { "does not help here" }
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let html = format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Sismo experiment</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;line-height:1.4}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:3px 8px;text-align:right}}
td:first-child,td:nth-child(2){{text-align:left}}figure{{margin:1.5em 0}}img{{max-width:100%}}</style></head>
<body>
<h1>Sismo: the founding paper's experiment on the digital twin</h1>
<p>Tang, Zhu, Shen &amp; Li (2014), §4, reproduced on {rig}. References: {rr}; {re}.</p>
<h2>Tracking (RMS index, eq. 27, %)</h2>
<p><em>measured</em> is the paper's index on the measured acceleration; <em>true</em> uses the twin's true platform
acceleration; <em>in band</em> keeps 0–60 Hz; <em>lag-free</em> removes the best whole-sample shift (<em>shift</em>:
positive when the table lags, negative when it leads). The lab metrics are on the measured acceleration: <em>peak</em>
the signed error of the peak, <em>corr.</em> the correlation, <em>SRS ±10 %</em> the fraction of 5 %-damped
response-spectrum ordinates (1/12 octave over the record's band within 0.5–33 Hz) within ±10 % of the reference's,
<em>PSD ±3 dB</em> the fraction of PSD lines in the reference's band within ±3 dB. The paper's
numbers come from a different table and record (1987 Baja California); they are shown for comparison, not as targets.</p>
<table><tr><th>reference</th><th>controller</th><th>measured</th><th>true</th><th>in band</th><th>lag-free</th><th>shift</th><th>peak</th><th>corr.</th><th>SRS ±10 %</th><th>PSD ±3 dB</th><th>paper</th></tr>
{rows}</table>
<h2>What the disturbance observer does here</h2><ul>{dob_words}</ul>
<p>The twin contains the disturbances the paper names: valve dead zone, joint clearance, friction.</p>
<h2>Notes</h2><ul>{notes}</ul>
<h2>Figures</h2>
{figs}
<h2>Design</h2>
{design}
<p>Everything a controller needs is in <a href="design.json">design.json</a> (replay it with
<code>sismo run --design design.json --controller C</code>); every number above is in
<a href="report.json">report.json</a>, every run as CSV in <code>runs/</code>.</p>
</body></html>
"#,
        rig = esc(report["rig"].as_str().unwrap_or("")),
        rr = esc(report["references"]["random"].as_str().unwrap_or("")),
        re = esc(report["references"]["earthquake"].as_str().unwrap_or("")),
        design = design_table(&report["design"], &esc),
    );
    write_text(path, &html)
}
