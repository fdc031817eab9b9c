//! `sismo experiment`: the founding paper's §4 on the twin — tune, identify, invert,
//! compare — with a report a lab would keep.

use super::run::{parse_gsig, parse_tune, prepare_out_dir, summarise, tune_json, write_run_csv};
use crate::model_io::write_text;
use crate::plots::{self, BodeCurve, Line};
use crate::reference_io::G;
use crate::rig_io::load_rig;
use crate::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::{Value, json};
use sismo_core::C64;
use sismo_core::control::tvc_tune::{TvcLoopModel, tune_rig};
use sismo_core::control::{
    DisturbanceObserver, DobConfig, DobDesign, FeedforwardInverse, QFilter, Tvc, TvcConfig,
    TvcGains,
};
use sismo_core::ident::{FitOptions, FitReport, FrfData, fit_frf};
use sismo_core::inverse::{InverseMethod, StableInverse, design};
use sismo_core::plant::{RigParams, Twin, linearise};
use sismo_core::signal::{Level, parse_at2, preview_limits, random, record_to_reference, scale_to};
use sismo_core::spectral::{FrfEstimate, WelchConfig, WelchPlan};
use sismo_core::tf::Zpk;
use sismo_rt::offline::{DobTvcController, RunRecord, TvcController, run_twin};
use std::path::{Path, PathBuf};
use std::time::Instant;

const ELCENTRO: &str =
    include_str!("../../../../assets/ground-motions/RSN6_IMPVALL.I_I-ELC180-hor1.AT2");

/// Reproduce the founding paper's experiment (§4) on the digital twin.
///
/// 1. tune TVC (automatic, with the analytic eq. 6–7 gains beside it);
/// 2. identify the TVC-controlled table: 0.5 g, 2–100 Hz random, H1 (Hann, 50 %
///    overlap), complex curve fit to a (6,6) model and, beyond the paper, a model with
///    an explicit delay;
/// 3. design the ZMETC inverse (eq. 26) and the disturbance observer (robust margin
///    of eq. 24 against the measured FRF);
/// 4. run TVC, TVC + feedforward inverse and the proposed scheme (feedforward inverse +
///    DOB), plus ZPETC and preview inverses, on a 0.5 g 2–45 Hz random reference and on
///    El Centro 1940 time-compressed by half;
/// 5. write report.json, report.html, every run as CSV and every figure as PNG and SVG.
///
/// Example: sismo experiment            (everything on the embedded twin)
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Rig file [default: the embedded twin of the paper's table].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Output folder [default: sismo-out/experiment-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Seed of the references and of the sensor noise.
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

fn pairs(v: &[C64]) -> Vec<[f64; 2]> {
    v.iter().map(|c| [c.re, c.im]).collect()
}

/// One controller's run on one reference.
struct RunResult {
    reference: &'static str,
    controller: String,
    rec: RunRecord,
    lead: usize,
    summary: Value,
}

struct Designs {
    tvc: TvcConfig,
    model: Zpk,
    inverses: Vec<(&'static str, StableInverse)>,
    dobs: Vec<(&'static str, DobDesign)>,
}

fn run_one(
    params: &RigParams,
    d: &Designs,
    controller: &str,
    reference: &[f64],
    noise_seed: u64,
) -> Result<(RunRecord, usize)> {
    let mut twin = Twin::new(params, noise_seed)?;
    let tvc = Tvc::new(d.tvc)?;
    let inv_of = |name: &str| -> Result<&StableInverse> {
        d.inverses
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, i)| i)
            .ok_or_else(|| anyhow::anyhow!("no inverse {name}"))
    };
    let (method, with_dob) = match controller {
        "tvc" => return Ok((run_padded(&mut twin, tvc, reference, reference), 0)),
        "ffinv" => ("zmetc", false),
        "proposed" => ("zmetc", true),
        "ffinv-zpetc" => ("zpetc", false),
        "proposed-zpetc" => ("zpetc", true),
        "ffinv-preview" => ("preview", false),
        other => return Err(anyhow::anyhow!("unknown controller {other}")),
    };
    let inv = inv_of(method)?;
    let ff = FeedforwardInverse::new(inv.clone(), &d.model)?;
    let shaped = ff.shape(reference)?;
    let lead = shaped.lead;
    let mut padded = vec![0.0; lead];
    padded.extend_from_slice(reference);
    let rec = if with_dob {
        let dob_design = d
            .dobs
            .iter()
            .find(|(n, _)| *n == method)
            .map(|(_, x)| x)
            .ok_or_else(|| anyhow::anyhow!("no observer for {method}"))?;
        let mut ctrl = DobTvcController {
            tvc,
            dob: DisturbanceObserver::new(dob_design)?,
            feedforward: &shaped.drive,
        };
        let n = padded.len();
        run_twin(&mut twin, &mut ctrl, &padded, n)
    } else {
        run_padded(&mut twin, tvc, &padded, &shaped.drive)
    };
    Ok((rec, lead))
}

fn run_padded(twin: &mut Twin, tvc: Tvc, reference: &[f64], drive: &[f64]) -> RunRecord {
    let mut ctrl = TvcController::new(tvc, drive);
    let n = reference.len();
    let mut rec = run_twin(twin, &mut ctrl, reference, n);
    // The controller saw the drive; the record keeps the original reference beside it.
    rec.shaped = drive[..n].to_vec();
    rec
}

fn estimate_frf(r: &[f64], y: &[f64], fs: f64, nperseg: usize) -> Result<FrfEstimate> {
    let mut plan = WelchPlan::new(WelchConfig::new(fs, nperseg))?;
    Ok(plan.cross_spectra(r, y)?.frf(fs))
}

fn fit(est: &FrfEstimate, nb: usize, na: usize, delay: usize) -> Result<FitReport> {
    let mut o = FitOptions::new(nb, na);
    o.delay = delay;
    o.band_hz = Some((2.0, 100.0_f64.min(0.45 * est.fs)));
    o.min_coherence = 0.5;
    Ok(fit_frf(
        &FrfData {
            freqs_hz: &est.freqs,
            h: &est.h1,
            coherence: Some(&est.coherence),
            segments: est.segments,
            fs: est.fs,
        },
        &o,
    )?)
}

fn fit_json(r: &FitReport) -> Value {
    let tf = r.model.to_tf();
    json!({
        "fs": r.model.fs, "num": tf.num, "den": tf.den,
        "input_delay_samples": r.model.delay,
        "zeros": pairs(&r.zeros), "poles": pairs(&r.poles), "nmp_zeros": pairs(&r.nmp_zeros),
        "max_rel_error": r.max_rel_error, "rms_rel_error": r.rms_rel_error,
        "stable": r.stable, "band_used_hz": [r.band_used_hz.0, r.band_used_hz.1],
    })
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

fn earthquake(
    params: &RigParams,
    gsig: sismo_core::control::Gsig,
    quick: bool,
) -> Result<(Vec<f64>, String)> {
    let fs = params.simulation.sample_rate_hz;
    let rec = parse_at2(ELCENTRO)?;
    let n_keep = if quick {
        rec.values_g.len().min(2000)
    } else {
        rec.values_g.len()
    };
    let dt = rec.dt * 0.5;
    let mut r = record_to_reference(&rec.values_g[..n_keep], rec.dt, 0.5, fs)?;
    // Scale to fit: at most 0.5 g, at most 90 % of the binding rig limit.
    scale_to(&mut r, Level::Peak(0.5 * G))?;
    let lim = &params.limits;
    let pv = preview_limits(
        &r,
        fs,
        gsig,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )?;
    let k = (0.9 * pv.scale_to_fit).min(1.0);
    r.iter_mut().for_each(|x| *x *= k);
    let peak = 0.5 * k;
    Ok((
        r,
        format!(
            "El Centro 1940 (180°), time-compressed by half, {:.1} s, scaled to {peak:.3} g peak ({} limit binds at {:.2} g)",
            n_keep as f64 * dt,
            pv.binding,
            0.5 * pv.scale_to_fit
        ),
    ))
}

fn table_row(r: &RunResult) -> String {
    let s = &r.summary;
    let pct = |k: &str| {
        s[k].as_f64()
            .map(|v| format!("{:>8.2}", 100.0 * v))
            .unwrap_or_else(|| "       –".into())
    };
    format!(
        "{:<11} {:<15} {} {} {} {}   {:>4}",
        r.reference,
        r.controller,
        pct("rms_index"),
        pct("rms_index_true_accel"),
        pct("rms_index_in_band_60hz"),
        pct("rms_index_delay_removed"),
        s["delay_samples"]
            .as_u64()
            .map(|v| v.to_string())
            .unwrap_or_default()
    )
}

pub fn run(a: Args) -> Result<()> {
    let t_all = Instant::now();
    let gsig = parse_gsig(&a.gsig)?;
    let mode = parse_tune(&a.tvc)?;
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
    let fs = params.simulation.sample_rate_hz;
    let mut timings = Vec::new();
    let mut figures: Vec<(String, String)> = Vec::new();
    let rel = |p: &Path| p.strip_prefix(&out).unwrap_or(p).display().to_string();

    // 1. Tune.
    let step = Step::new("1 tune TVC");
    let (tvc, tune) = tune_rig(&params, gsig, mode).map_err(|e| {
        user(format!(
            "the experiment stops at the tuning step: {e}. Check the rig file (valve, masses, delays)"
        ))
    })?;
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
    step.done(&mut timings);

    // 2. Identify.
    let step = Step::new("2 identify");
    let id_seconds = if a.quick { 40.0 } else { 120.0 };
    let nperseg = if a.quick { 1024 } else { 2048 };
    let excitation = random(
        fs,
        id_seconds,
        2.0,
        100.0_f64.min(0.45 * fs),
        Level::Peak(0.5 * G),
        0.5,
        a.seed,
    )?;
    let lim = &params.limits;
    let pv = preview_limits(
        &excitation,
        fs,
        gsig,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )?;
    if !pv.fits() {
        return Err(user(format!(
            "the identification excitation exceeds the rig's {} limit (scale {:.3}); the rig is too small for a 0.5 g test",
            pv.binding, pv.scale_to_fit
        )));
    }
    let mut twin = Twin::new(&params, a.seed.wrapping_add(100))?;
    let id_rec = run_padded(&mut twin, Tvc::new(tvc)?, &excitation, &excitation);
    // The loop seen from a_ref contains the generator's s²·Gsig, known exactly, with a
    // double zero at DC that a 2–100 Hz fit cannot place (it lands a zero near z = 1
    // and the inverse gets a pole there). So, as DESIGN.md advises, identify the rest:
    // from the generator's own acceleration a_g to the measured acceleration.
    let est = estimate_frf(&id_rec.a_gen, &id_rec.accel, fs, nperseg)?;
    let est_full = estimate_frf(&excitation, &id_rec.accel, fs, nperseg)?;
    let fit66 = fit(&est, 6, 6, 0)?;
    // Beyond the paper: the best explicit delay for a (3,6) model.
    let mut best_delay: Option<FitReport> = None;
    for d in 1..=10 {
        if let Ok(r) = fit(&est, 3, 6, d)
            && r.stable
            && best_delay
                .as_ref()
                .is_none_or(|b| r.rms_rel_error < b.rms_rel_error)
        {
            best_delay = Some(r);
        }
    }
    let model = fit66.model.to_zpk();
    if !model.is_stable() {
        return Err(user(
            "the identified (6,6) model is unstable; the TVC loop of this rig is not identifiable as is",
        ));
    }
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
    let md: Vec<C64> = match &best_delay {
        Some(b) => fb.iter().map(|&f| b.model.eval_hz(f)).collect(),
        None => Vec::new(),
    };
    let dname = best_delay
        .as_ref()
        .map(|b| format!("fitted (3,6) with {} samples of delay", b.model.delay))
        .unwrap_or_default();
    if best_delay.is_some() {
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
        &est,
        Some(
            &est.freqs
                .iter()
                .map(|&f| fit66.model.eval_hz(f))
                .collect::<Vec<_>>(),
        ),
    )?;
    step.done(&mut timings);

    // 3. Design.
    let step = Step::new("3 design inverse and DOB");
    let zmetc = design(&model, InverseMethod::Zmetc)?;
    let zpetc = design(&model, InverseMethod::Zpetc)?;
    let exact = design(&model, InverseMethod::Exact { n: 20 })?;
    let track = zmetc.tracking_report(&model, 1.0, 100.0_f64.min(0.45 * fs));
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
    // The observer sees the whole loop from a_ref: P = P_rest · s²Gsig (exact), and
    // is tested against the measured a_meas/a_ref where the coherence is good.
    let p_full = model.series(&gsig.acceleration_tf(fs)?)?;
    // Only where the excitation put energy (2–100 Hz) and the coherence is good: Δ is
    // unknown elsewhere, which the report says.
    let good: Vec<usize> = (0..est_full.freqs.len())
        .filter(|&k| {
            let f = est_full.freqs[k];
            (2.0..=100.0).contains(&f) && est_full.coherence[k] >= 0.8
        })
        .collect();
    let gf: Vec<f64> = good.iter().map(|&k| est_full.freqs[k]).collect();
    let gh: Vec<C64> = good.iter().map(|&k| est_full.h1[k]).collect();
    let q = QFilter::BandPass {
        fb_hz: a.fb,
        xi: 0.7,
        hp_hz: a.hp,
    };
    let mut dob_notes = Vec::new();
    let mut dobs = Vec::new();
    let mut dob_json = json!({});
    for (name, inv) in [("zmetc", &zmetc), ("zpetc", &zpetc)] {
        // q from the rest of the loop (the generator's phase lead at 1 Hz is not a delay).
        let tau = inv.low_frequency_delay(&model);
        let q_delay = (inv.preview as f64 + tau).round().max(1.0) as usize;
        let cfg = DobConfig {
            q,
            io_delay: 0,
            q_delay: Some(q_delay),
        };
        let mut d = DobDesign::new(&p_full, inv, cfg)?;
        let mut rep = d.robust_stability(&gf, &gh)?;
        let mut fb_used = a.fb;
        if !rep.passes
            && let Some(best) = d.largest_passing_fb(&gf, &gh)?
        {
            fb_used = 0.9 * best;
            d = DobDesign::new(
                &p_full,
                inv,
                DobConfig {
                    q: q.with_fb(fb_used),
                    ..cfg
                },
            )?;
            rep = d.robust_stability(&gf, &gh)?;
            dob_notes.push(format!(
                "{name}: f_b = {} Hz failed the robust test; used {fb_used:.1} Hz (90 % of the largest passing)",
                a.fb
            ));
        }
        dob_json[name] = json!({
            "robust_test_band_hz": [2.0, 100.0], "robust_test_bins": gf.len(),
            "q": "band-pass", "fb_hz": fb_used, "xi": 0.7, "hp_hz": a.hp, "q_delay": d.q_delay,
            "nominal_return_difference_min": d.nominal_loop().1, "nominally_stable": d.nominally_stable(),
            "paper_norm": rep.paper_norm, "paper_at_hz": rep.paper_at_hz,
            "small_gain": rep.small_gain, "small_gain_at_hz": rep.small_gain_at_hz,
            "margin": 1.0 - rep.small_gain, "passes": rep.passes,
        });
        if rep.passes {
            dobs.push((name, d));
        } else {
            dob_notes.push(format!(
                "{name}: no robustly stable observer; its proposed run is skipped"
            ));
        }
    }
    let designs = Designs {
        tvc,
        model: model.clone(),
        inverses: vec![
            ("zmetc", zmetc.clone()),
            ("zpetc", zpetc),
            ("preview", exact),
        ],
        dobs,
    };
    step.done(&mut timings);

    // 4. Run and compare.
    let step = Step::new("4 run and compare");
    let dur = if a.quick { 5.0 } else { 10.0 };
    let r_random = random(
        fs,
        dur,
        2.0,
        45.0,
        Level::Peak(0.5 * G),
        0.25,
        a.seed.wrapping_add(7),
    )?;
    let (r_eq, eq_desc) = earthquake(&params, gsig, a.quick)?;
    let random_desc = format!(
        "random 2–45 Hz, 0.5 g peak, {dur} s, seed {}",
        a.seed.wrapping_add(7)
    );
    let controllers = [
        "tvc",
        "ffinv",
        "proposed",
        "ffinv-zpetc",
        "proposed-zpetc",
        "ffinv-preview",
    ];
    let mut results: Vec<RunResult> = Vec::new();
    for (rname, r) in [("random", &r_random), ("earthquake", &r_eq)] {
        for c in controllers {
            if c.starts_with("proposed") {
                let m = if c == "proposed" { "zmetc" } else { "zpetc" };
                if !designs.dobs.iter().any(|(n, _)| *n == m) {
                    continue;
                }
            }
            let (rec, lead) = run_one(&params, &designs, c, r, a.seed.wrapping_add(200))?;
            let s = summarise(&rec, fs, &params);
            let mut summary = s.json;
            summary["pre_actuation_samples"] = json!(lead);
            write_run_csv(&runs_dir.join(format!("{rname}-{c}.csv")), &rec)?;
            results.push(RunResult {
                reference: rname,
                controller: c.to_string(),
                rec,
                lead,
                summary,
            });
        }
    }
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
    step.done(&mut timings);

    // 5. Report.
    let step = Step::new("5 report");
    let runs_json: Vec<Value> = results
        .iter()
        .map(|r| {
            let mut v = r.summary.clone();
            v["reference"] = json!(r.reference);
            v["controller"] = json!(r.controller);
            v["csv"] = json!(format!("runs/{}-{}.csv", r.reference, r.controller));
            v
        })
        .collect();
    let paper = paper_numbers();
    let index_of = |rname: &str, c: &str| {
        results
            .iter()
            .find(|r| r.reference == rname && r.controller == c)
            .and_then(|r| r.summary["rms_index"].as_f64())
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
    let report = json!({
        "sismo_version": env!("CARGO_PKG_VERSION"),
        "rig": a.rig.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "embedded default".into()),
        "quick": a.quick,
        "seed": a.seed,
        "references": {"random": random_desc, "earthquake": eq_desc},
        "tvc": tune_json(&tvc, &tune),
        "linearisation": {"omega_h_hz": lin.omega_h / (2.0 * std::f64::consts::PI), "xi_h": lin.xi_h, "kv": lin.kv},
        "identification": {
            "excitation": format!("random 2–100 Hz, 0.5 g peak, {id_seconds} s"),
            "input": "the TVC generator's acceleration a_g (s²·Gsig of the reference, known exactly), output the measured acceleration",
            "h1": {"window": "hann", "overlap": 0.5, "nperseg": nperseg, "averages": est.segments},
        },
        "identified": fit_json(&fit66),
        "identified_with_delay": best_delay.as_ref().map(fit_json),
        "inverse": {
            "method": "zmetc",
            "preview": zmetc.preview,
            "low_frequency_delay_samples": track.delay_samples,
            "max_phase_error_deg_1_100hz": track.max_phase_error_deg,
            "max_gain_error_db_1_100hz": track.max_gain_error_db,
        },
        "dob": dob_json,
        "dob_notes": dob_notes,
        "runs": runs_json,
        "checks": {"ffinv_beats_tvc_on_both": ffinv_beats_tvc, "dob_effect": dob_effect},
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
        report["rig"].as_str().unwrap_or(""),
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
    println!(
        "ZMETC inverse: lag {:.2} samples; observer: {}",
        track.delay_samples,
        if designs.dobs.is_empty() {
            "none robustly stable".to_string()
        } else {
            format!("f_b {} Hz band-pass", a.fb)
        }
    );
    println!();
    println!("RMS index (eq. 27), %:   measured     true  in-band  lag-free   lag");
    println!("reference   controller");
    for r in &results {
        println!("{}", table_row(r));
    }
    println!(
        "paper: random TVC 144.92, ffinv 90.87, proposed 72.12; earthquake TVC 100.37, ffinv 59.24, proposed 40.82"
    );
    for n in &report["dob_notes"].as_array().cloned().unwrap_or_default() {
        println!("note: {}", n.as_str().unwrap_or(""));
    }
    println!(
        "wrote {}/report.html, report.json, runs/*.csv, figures/*.png|svg",
        out.display()
    );
    Ok(())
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
        let s = &r.summary;
        let p = &paper[r.reference][r.controller.as_str()];
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            r.reference,
            esc(&r.controller),
            pct(&s["rms_index"]),
            pct(&s["rms_index_true_accel"]),
            pct(&s["rms_index_in_band_60hz"]),
            pct(&s["rms_index_delay_removed"]),
            s["delay_samples"],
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
    let notes: String = report["dob_notes"]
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
acceleration; <em>in band</em> keeps 0–60 Hz; <em>lag-free</em> removes the best whole-sample lag. The paper's
numbers come from a different table and record (1987 Baja California); they are shown for comparison, not as targets.</p>
<table><tr><th>reference</th><th>controller</th><th>measured</th><th>true</th><th>in band</th><th>lag-free</th><th>lag</th><th>paper</th></tr>
{rows}</table>
<h2>What the disturbance observer does here</h2><ul>{dob_words}{notes}</ul>
<p>The twin contains the disturbances the paper names: valve dead zone, joint clearance, friction.</p>
<h2>Design</h2>
<pre>{design}</pre>
<h2>Figures</h2>
{figs}
</body></html>
"#,
        rig = esc(report["rig"].as_str().unwrap_or("")),
        rr = esc(report["references"]["random"].as_str().unwrap_or("")),
        re = esc(report["references"]["earthquake"].as_str().unwrap_or("")),
        design = esc(&serde_json::to_string_pretty(&json!({
            "tvc": report["tvc"], "identified": report["identified"], "inverse": report["inverse"], "dob": report["dob"]
        }))?),
    );
    write_text(path, &html)
}
