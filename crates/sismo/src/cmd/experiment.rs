//! `sismo experiment`: the founding paper's §4 on the twin — tune, identify, invert,
//! compare — with a report a lab would keep.

use crate::cli::args::{TuneArg, parse_gsig};
use crate::cli::error::{lab, user};
use crate::cli::prepare::{prepare_out_dir, rig_description, write_run_csv};
use crate::reference_io::RefArgs;
use anyhow::Result;
use clap::Args as ClapArgs;
use rayon::prelude::*;
use sismo_core::C64;
use sismo_core::control::QFilter;
use sismo_lab::columns::write_frf_csv;
use sismo_lab::experiment::{ExperimentOutcome, ExperimentRun, ExperimentSpec, experiment};
use sismo_lab::procedure::DesignSettings;
use sismo_lab::rig_file::load_rig;
use sismo_lab::table::TwinTable;
use sismo_report::experiment::{ReportSettings, write_report};
use sismo_report::html;
use std::path::PathBuf;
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
    #[arg(long, default_value_t = sismo_lab::settings::defaults::SEED)]
    seed: u64,
    /// Shorter identification (40 s) and records, for tests and a first look.
    #[arg(long)]
    quick: bool,
    /// TVC reference generator: damped (default), paper or VG,DG (see `sismo run --help`).
    #[arg(long, value_name = "KIND", default_value = "damped")]
    gsig: String,
    /// TVC gains: auto (the paper's procedure on the linearised twin) or analytic
    /// (eq. 6–7, which ignore the valve and the delays; refused when unstable).
    #[arg(long, value_name = "MODE", value_enum, default_value_t = TuneArg::Auto)]
    tvc: TuneArg,
    /// The record of the earthquake comparison: elcentro, northridge, or a PEER
    /// .AT2 / CSV file (see `sismo run --help`).
    #[arg(long, value_name = "KIND|FILE", default_value = "elcentro")]
    reference: String,
    /// Unit of a CSV record's acceleration column: g, m/s2, cm/s2 or mm/s2
    /// [default: the unit its header names].
    #[arg(long, value_name = "UNIT", value_parser = crate::reference_io::parse_units)]
    units: Option<sismo_lab::reference::AccelUnit>,
    /// Peak of both references, g.
    #[arg(long, value_name = "G", default_value_t = sismo_lab::settings::defaults::REFERENCE_PEAK_G)]
    peak: f64,
    /// Time scale of the record (0.5 halves its duration, as in the paper).
    #[arg(long, value_name = "FACTOR", default_value_t = 0.5)]
    time_scale: f64,
    /// Seed of the twin's sensor noise in the comparison runs (`sismo run`'s default).
    #[arg(long, default_value_t = sismo_lab::settings::defaults::NOISE_SEED)]
    noise_seed: u64,
    /// Bandwidth f_b of the observer's Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = sismo_lab::settings::defaults::Q_FB_HZ)]
    fb: f64,
    /// High-pass corner of the observer's band-pass Q, Hz: below the test band, and
    /// above the generator's corner, where the loop from a_ref has no gain.
    #[arg(long, value_name = "HZ", default_value_t = sismo_lab::settings::defaults::Q_HP_HZ)]
    hp: f64,
    /// Leave out runs/*.csv, every channel of every run at every tick (about 90 MB at
    /// the defaults, 7 MB per earthquake run); report.html, report.json, design.json
    /// and the figures are complete without them, and any run can be made again
    /// with `sismo run` (the command is in report.json under "reproduce").
    #[arg(long)]
    no_run_csv: bool,
    /// Write over an earlier experiment's results in the output folder.
    #[arg(long)]
    force: bool,
}

fn timestamp() -> String {
    let [y, m, d, hh, mm, ss] = html::utc_fields();
    format!("{y:04}{m:02}{d:02}-{hh:02}{mm:02}{ss:02}")
}

/// The console's table row of one run.
fn table_row(r: &ExperimentRun) -> String {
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

impl Args {
    /// The options as the library's experiment.
    fn spec(&self) -> Result<ExperimentSpec> {
        if !(self.peak.is_finite() && self.peak > 0.0 && self.peak <= 5.0) {
            return Err(user(format!(
                "--peak must lie in (0, 5] g, got {}",
                self.peak
            )));
        }
        let settings = DesignSettings {
            seed: self.seed,
            gsig: parse_gsig(&self.gsig)?,
            tune: self.tvc.into(),
            ident_duration_s: if self.quick { 40.0 } else { 120.0 },
            q: QFilter::BandPass {
                fb_hz: self.fb,
                xi: sismo_lab::settings::defaults::Q_XI,
                hp_hz: self.hp,
            },
            ..DesignSettings::default()
        };
        let random = self.random_args();
        let record = RefArgs {
            reference: self.reference.clone(),
            time_scale: self.time_scale,
            units: self.units,
            ..random.clone()
        };
        Ok(ExperimentSpec {
            settings,
            random: random.spec()?,
            earthquake: record.spec()?,
            noise_seed: self.noise_seed,
        })
    }

    /// The random reference: the same options `sismo run` takes.
    fn random_args(&self) -> RefArgs {
        RefArgs {
            reference: "random".into(),
            band: "2,45".into(),
            peak: Some(self.peak),
            rms: None,
            duration: self.duration(),
            frequency: 10.0,
            time_scale: 1.0,
            seed: self.seed,
            units: None,
        }
    }

    /// Length of the random reference, s.
    fn duration(&self) -> f64 {
        if self.quick { 5.0 } else { 10.0 }
    }

    /// How to replay one run with `sismo run`.
    fn reproduce(&self) -> String {
        format!(
            "sismo run --design design.json --controller C --reference {} --time-scale {} --peak {} --noise-seed {} (and --reference random --band 2,45 --duration {} --seed {} --peak {})",
            self.reference,
            self.time_scale,
            self.peak,
            self.noise_seed,
            self.duration(),
            self.seed,
            self.peak
        )
    }
}

pub fn run(a: Args) -> Result<()> {
    let t_all = Instant::now();
    let spec = a.spec()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("sismo-out/experiment-{}", timestamp())));
    crate::cli::prepare::refuse_earlier_results(&out, a.force)?;
    prepare_out_dir(&out)?;
    let runs_dir = out.join("runs");
    if !a.no_run_csv {
        prepare_out_dir(&runs_dir)?;
    }
    prepare_out_dir(&out.join("figures"))?;
    let params = load_rig(a.rig.as_deref())?;
    let rig_desc = rig_description(a.rig.as_deref());
    let mut table = TwinTable {
        params: params.clone(),
        description: rig_desc.clone(),
    };
    let outcome = experiment(&mut table, &spec, &mut |s: &str| eprintln!("[{s}]")).map_err(lab)?;
    for r in [&outcome.random, &outcome.earthquake] {
        for n in &r.notes {
            eprintln!("note: {n}");
        }
    }
    eprintln!("[write]");
    let d = &outcome.design.design;
    d.save(&out.join("design.json")).map_err(lab)?;
    let id = &outcome.design.identified;
    let model: Vec<C64> = id
        .frf
        .freqs
        .iter()
        .map(|&f| id.fit66.model.eval_hz(f))
        .collect();
    write_frf_csv(&out.join("identification_frf.csv"), &id.frf, Some(&model)).map_err(lab)?;
    let settings = ReportSettings {
        rig_description: rig_desc.clone(),
        quick: a.quick,
        seed: a.seed,
        noise_seed: a.noise_seed,
        reproduce: a.reproduce(),
        run_csvs: !a.no_run_csv,
    };
    // The run CSVs (number formatting, most of the writing) on one core, the
    // figures and the report on the other.
    let (csvs, report) = rayon::join(
        || -> Result<()> {
            if !a.no_run_csv {
                outcome.runs.par_iter().try_for_each(|run| {
                    write_run_csv(
                        &runs_dir.join(format!("{}-{}.csv", run.reference, run.controller)),
                        &run.record,
                    )
                })?;
            }
            Ok(())
        },
        || write_report(&out, &outcome, &params, &settings),
    );
    csvs?;
    report?;
    print_summary(&a, &outcome, &rig_desc, t_all.elapsed().as_secs_f64());
    let (files, bytes) = html::folder_size(&out);
    println!(
        "wrote {}/report.html, report.json, design.json, figures/*.png|svg{} ({files} files, {}{})",
        out.display(),
        if a.no_run_csv { "" } else { ", runs/*.csv" },
        html::size(bytes),
        if a.no_run_csv {
            ""
        } else {
            "; --no-run-csv leaves the run CSVs out"
        }
    );
    Ok(())
}

/// The console's summary: the tuned loop, the model, the inverse and observer,
/// the table of every run, the paper's numbers and the notes.
fn print_summary(a: &Args, outcome: &ExperimentOutcome, rig_desc: &str, seconds: f64) {
    let d = &outcome.design.design;
    let tvc = outcome.design.tuned.config;
    let tune = &outcome.design.tuned.report;
    let fit66 = &outcome.design.identified.fit66;
    println!("Sismo experiment on {rig_desc} ({seconds:.2} s)");
    println!(
        "TVC: Kfd {:.1} 1/m, Kfa {:.5} s²/m, Krv {:.5} s, Kra {:.3e} s²; modelled acceleration bandwidth {:.1} Hz",
        tvc.gains.kfd, tvc.gains.kfa, tvc.gains.krv, tvc.gains.kra, tune.accel_bandwidth_hz
    );
    println!(
        "identified (6,6): FRF error {:.2} % rms, NMP zeros {}",
        100.0 * fit66.rms_rel_error,
        html::zeros_text(&fit66.nmp_zeros)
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
    for r in &outcome.runs {
        println!("{}", table_row(r));
    }
    println!(
        "paper: random TVC 144.92, ffinv 90.87, proposed 72.12; earthquake TVC 100.37, ffinv 59.24, proposed 40.82"
    );
    for n in &outcome.notes {
        println!("note: {n}");
    }
}
