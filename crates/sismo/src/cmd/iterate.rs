//! `sismo iterate`: drive iteration (time waveform replication) on the twin or a rig.

use crate::cli::error::{lab, user};
use crate::cli::link::{Backend, connect_udp, parse_io};
use crate::cli::prepare::{PrepareArgs, Prepared, prepare, warn_limits, write_run_csv};
use crate::reference_io::RefArgs;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_lab::columns::write_csv;
use sismo_lab::documents::{IterateContext, IterateSummary, IterationsDocument, write_json};
use sismo_lab::iterate::{BandShare, IterateSettings, Residual, Target, iterate};
use sismo_lab::table::TwinTable;
use sismo_report::html::rig_summary;
use sismo_report::iterate::{Header, write_report};
use sismo_rt::safety::OverrunPolicy;
use std::path::PathBuf;

/// Iterate the drive of a controller until the table replicates the reference.
///
/// Plays the reference with a controller of a design (precision by default), measures,
/// corrects the drive with an inverse of the measured frequency response (the FRF
/// from drive to measured acceleration, re-estimated from the iterations' own runs,
/// learning only where it is coherent, in the reference's and the identified band,
/// and, with the accelerometer on the rod, below 0.7 × the joint's frequency, where
/// the sensor still tells the platform's motion), and plays again. Each frequency
/// is corrected by the share of its error that repeats from run to run and that the
/// measured response is certain enough to remove (docs/drive-iteration.md): noise and
/// distortion that a new drive re-randomises are left alone. When the design tracks
/// the platform, the drive is corrected toward the reference seen through the
/// sensing path, so the platform converges.
///
/// Every drive is checked against the rig's limits before it is played; a corrected
/// drive is kept within 95 % of each limit (or the first drive's own peak): while
/// the stroke binds its lowest octaves are left out, then it is scaled down (½ …
/// 1/16); when nothing fits the iteration ends with the best drive. A run worse than the best is followed by a step half way
/// back toward the best drive with the gain halved; one worse than 1.5 × the best
/// ends the iteration with the best drive kept. When a run gets worse, a sentence
/// says where and why (on the terminal and in the report). --start-level starts at a fraction of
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
    /// Controller whose drive is iterated (any of `sismo run --help`) [default:
    /// precision, or the best the design offers].
    #[arg(long, value_name = "NAME")]
    pub controller: Option<String>,
    /// Play a design made on another table (moving mass, valve or oil-column
    /// frequency more than 10 % away from this rig's), with a warning in the
    /// console and in summary.json [default: refused].
    #[arg(long)]
    pub allow_other_rig: bool,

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
    /// Learning gain G, in (0, 1.5]: the most of a frequency's repeatable error one
    /// correction removes (halved after each worse run).
    #[arg(long, value_name = "G", default_value_t = 1.0)]
    pub gain: f64,
    /// Level of the first run as a fraction of the reference, doubled each iteration
    /// up to 1 (0.25 for a fragile specimen).
    #[arg(long, value_name = "FRACTION", default_value_t = 1.0)]
    pub start_level: f64,
    /// Seed of the twin's sensor noise for the first run (each iteration adds one).
    #[arg(long, default_value_t = sismo_lab::settings::defaults::NOISE_SEED)]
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
    let settings = IterateSettings {
        iterations: a.iterations,
        target: a.target.as_deref().map(parse_target).transpose()?,
        gain: a.gain,
        start_level: a.start_level,
        noise_seed: a.noise_seed,
        ..IterateSettings::default()
    };
    settings.validate().map_err(lab)?;
    a.link.budget()?;
    let prepared = prepare(&PrepareArgs {
        controller: a.controller.as_deref(),
        allow_other_rig: a.allow_other_rig,
        udp: matches!(backend, Backend::Udp(_)).then_some(a.io.as_str()),
        design: a.design.as_deref(),
        rig: a.rig.as_deref(),
        gsig: None,
        tvc: None,
        reference: &a.reference,
        out: &a.out,
        force: a.force,
    })?;
    let outcome = play(&a, backend, &prepared, &settings)?;
    let Prepared {
        kind,
        params,
        rig_desc,
        reference,
        design,
        design_desc,
        warnings,
        ..
    } = prepared;
    println!("reference: {}", reference.description);
    // Every iteration's run, the table of them, the best drive and the summary.
    for it in &outcome.iterations {
        write_run_csv(
            &a.out.join(format!("iter_{}", it.iteration)).join("run.csv"),
            &it.record,
        )?;
    }
    write_json(
        &a.out.join("iterations.json"),
        &IterationsDocument::of(&outcome),
    )
    .map_err(lab)?;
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
    let summary = IterateSummary::of(
        &outcome,
        &settings,
        &IterateContext {
            controller: kind.name(),
            design: &design_desc,
            reference: &reference.description,
            rig: &rig_desc,
            io: &a.io,
            target: a.target.as_deref(),
            warnings: &warnings,
            reference_unit: reference.unit.as_deref(),
        },
    );
    write_json(&a.out.join("summary.json"), &summary).map_err(lab)?;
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
    for w in sismo_lab::iterate::why_worse(&outcome) {
        println!("{w}");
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

/// Plays the iteration on the twin or on the rig over UDP (with the dashboard and
/// the stop key on a rig).
fn play(
    a: &Args,
    backend: Backend,
    p: &Prepared,
    settings: &IterateSettings,
) -> Result<sismo_lab::iterate::IterateOutcome> {
    let Prepared {
        kind,
        params,
        rig_desc,
        reference,
        design,
        ..
    } = p;
    let (kind, overruns) = (*kind, a.overruns);
    let mut progress = |s: &str| eprintln!("[iterate] {s}");
    Ok(match backend {
        Backend::Twin => {
            let mut table = TwinTable {
                params: params.clone(),
                description: rig_desc.clone(),
            };
            iterate(
                &mut table,
                design,
                kind,
                &reference.values,
                settings,
                &mut progress,
            )
            .map_err(lab)?
        }
        Backend::Udp(addr) => {
            let mut io = connect_udp(addr, Some(design.fs), &format!("--io {}", a.io), &a.link)?;
            let rig = crate::cli::link::RigSession {
                params,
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
                iterate(t, design, kind, &reference.values, settings, &mut progress).map_err(lab)
            });
            if let Some(v) = &view {
                v.finish();
            }
            outcome?
        }
    })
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
