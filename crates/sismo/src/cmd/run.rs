//! `sismo run`: one test on the twin, recorded.

use super::design::{design_on_twin, load_design};
use crate::model_io::write_text;
use crate::reference_io::{G, RefArgs, Reference};
use crate::rig_io::load_rig;
use crate::table::write_csv;
use crate::{lab, user};
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_core::control::tvc_tune::TuneMode;
use sismo_core::control::{Gsig, LimitsPreview, preview_limits};
use sismo_core::plant::RigParams;
use sismo_lab::controllers::{ControllerKind, commanded_generator};
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignSettings, run_driven};
use sismo_lab::summary::RunSummary;
use sismo_lab::table::TwinTable;
use sismo_rt::offline::RunRecord;
use std::path::{Path, PathBuf};

/// Run one acceleration-tracking test on the digital twin and record it.
///
/// Runs any controller of a design (`sismo design`) offline on the twin, in
/// lock-step. Without --design it designs on the rig's twin first (about 2 s) and
/// saves the design as DIR/design.json.
///
/// Writes DIR/run.csv (every tick: time, reference, shaped reference, measured and
/// true acceleration, displacement, command, pressures; units in the header; a
/// feedforward's pre-actuation comes first) and DIR/summary.json (rms_index = the
/// paper's eq. 27 as a fraction of the measured acceleration, plus the true and
/// in-band indices, peak error, lag, limits used). The reference is checked
/// against the rig's stroke, velocity and acceleration limits through the TVC
/// reference generator before anything runs.
///
/// Examples: sismo run --reference random --band 2,45 --peak 0.5 --out runs/random;
/// sismo design --out d.json && sismo run --design d.json --controller proposed
/// --reference elcentro --time-scale 0.5 --peak 0.5 --out runs/elc
///
/// summary.json has the RMS indices and, under "metrics", what labs judge a test by:
/// peak error, correlation, response spectrum and PSD agreement.
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Controller: tvc, ffinv (ZMETC, the paper's), ffinv-zpetc, ffinv-npzi,
    /// ffinv-preview, proposed (ZMETC + observer, the paper's), proposed-zpetc, or
    /// precision (the design's best feedforward on its validation runs). Every
    /// feedforward beyond the paper's inverts the TVC's reference generator.
    #[arg(long, value_name = "NAME", default_value = "tvc")]
    pub controller: String,
    /// Design file from `sismo design` [default: design on the rig's twin first and
    /// save it in the output folder].
    #[arg(long, value_name = "FILE.json")]
    pub design: Option<PathBuf>,
    #[command(flatten)]
    pub reference: RefArgs,
    /// Rig file of the twin to run on [default: the design's own twin, else the
    /// embedded twin of the paper's table].
    #[arg(long, value_name = "FILE.toml")]
    pub rig: Option<PathBuf>,
    /// TVC reference generator Kg/(s² + vg·s + dg): damped (ω0 = 3.14 rad/s, ζ0 = 0.6,
    /// the default), paper (eq. 5 as printed: vg = 0.6, dg = 9.86, ζ ≈ 0.1) or VG,DG.
    /// On El Centro ×0.5 at 0.3 g the printed one uses twice the stroke (42 vs 21 mm)
    /// and leaves 4 mm ringing at 0.5 Hz for the same tracking. Only when designing
    /// (no --design) [default: damped].
    #[arg(long, value_name = "KIND")]
    pub gsig: Option<String>,
    /// TVC gains: auto (the paper's procedure on the linearised twin) or analytic
    /// (eq. 6–7). Only when designing (no --design) [default: auto].
    #[arg(long, value_name = "MODE")]
    pub tvc: Option<String>,
    /// Seed of the twin's sensor noise.
    #[arg(long, default_value_t = 7)]
    pub noise_seed: u64,
    /// Replay a drive saved by `sismo iterate` (its DIR/drive.csv) without iterating:
    /// the reference and the drive come from the file (the reference options are not
    /// used); give the design and controller it was iterated with.
    #[arg(long, value_name = "drive.csv")]
    pub drive: Option<PathBuf>,
    /// Write over an earlier run's results in the output folder (refused without it).
    #[arg(long)]
    pub force: bool,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Parses --gsig: damped, paper, or VG,DG (Kg = 1).
pub fn parse_gsig(s: &str) -> Result<Gsig> {
    match s {
        "damped" => Ok(Gsig::DAMPED),
        "paper" => Ok(Gsig::PAPER),
        other => {
            let bad = || {
                user(format!(
                    "--gsig '{other}' is unknown; use damped, paper or VG,DG (two positive numbers)"
                ))
            };
            let p: Vec<f64> = other
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| bad())?;
            match p.as_slice() {
                [vg, dg] if vg.is_finite() && dg.is_finite() && *vg > 0.0 && *dg > 0.0 => {
                    Ok(Gsig {
                        kg: 1.0,
                        vg: *vg,
                        dg: *dg,
                    })
                }
                _ => Err(bad()),
            }
        }
    }
}

/// Builds the reference at the rig's rate and checks it against the rig's stroke,
/// velocity and acceleration limits through each generator of `generators` — the
/// TVC's own, and the effective one of a controller that inverts it, which restores
/// the reference's long-period motion — refusing it with the scale factor that
/// would fit all of them. Returns the most demanding preview.
pub fn checked_reference(
    params: &RigParams,
    args: &RefArgs,
    generators: &[Gsig],
) -> Result<(Reference, LimitsPreview)> {
    let fs = params.simulation.sample_rate_hz;
    let reference = args.build(fs)?;
    let lim = &params.limits;
    let mut worst: Option<LimitsPreview> = None;
    for g in generators {
        let pv = preview_limits(
            &reference.values,
            fs,
            *g,
            lim.stroke_m,
            lim.velocity_m_per_s,
            lim.accel_m_s2,
        )?;
        if worst.is_none_or(|w| pv.scale_to_fit < w.scale_to_fit) {
            worst = Some(pv);
        }
    }
    let pv = worst.ok_or_else(|| anyhow::anyhow!("no generator to check the reference with"))?;
    if !pv.fits() {
        // Every limit it goes beyond, with its factor.
        let beyond: Vec<String> = [
            ("stroke", pv.peak_disp_m / lim.stroke_m),
            ("velocity", pv.peak_vel_m_s / lim.velocity_m_per_s),
            ("acceleration", pv.peak_accel_m_s2 / lim.accel_m_s2),
        ]
        .iter()
        .filter(|(_, f)| *f > 1.0)
        .map(|(n, f)| format!("{n} {f:.2}×"))
        .collect();
        return Err(user(format!(
            "refused: the reference ({}) exceeds the rig's {} limit (needs {:.1} mm, {:.3} m/s, {:.3} g; beyond the limits: {}); \
             scale it by {:.3} or less (for example --peak {:.3}) or time-compress a record",
            reference.description,
            pv.binding,
            pv.peak_disp_m * 1e3,
            pv.peak_vel_m_s,
            pv.peak_accel_m_s2 / G,
            beyond.join(", "),
            pv.scale_to_fit,
            pv.peak_accel_m_s2 / G * pv.scale_to_fit * 0.99
        )));
    }
    Ok((reference, pv))
}

/// Parses --tvc.
pub fn parse_tune(s: &str) -> Result<TuneMode> {
    match s {
        "auto" => Ok(TuneMode::Auto),
        "analytic" => Ok(TuneMode::Analytic),
        other => Err(user(format!(
            "--tvc '{other}' is unknown; use auto or analytic"
        ))),
    }
}

/// Checks that `dir` can be written, before any work.
/// Refuses an output folder that already holds an earlier run's results (its
/// summary, recording or report), unless `force`: nothing of a test is overwritten
/// by accident.
pub fn refuse_earlier_results(dir: &Path, force: bool) -> Result<()> {
    if force {
        return Ok(());
    }
    for f in [
        "summary.json",
        "run.csv",
        "report.html",
        "report.json",
        "iterations.json",
    ] {
        if dir.join(f).exists() {
            return Err(user(format!(
                "{} already holds an earlier run's results ({f}); give another --out, or --force to write over them",
                dir.display()
            )));
        }
    }
    Ok(())
}

pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        user(format!(
            "cannot create output folder {}: {e}",
            dir.display()
        ))
    })?;
    let probe = dir.join(".sismo-write-test");
    std::fs::write(&probe, b"").map_err(|e| {
        user(format!(
            "cannot write in output folder {}: {e}",
            dir.display()
        ))
    })?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Writes run.csv.
pub fn write_run_csv(path: &Path, rec: &RunRecord) -> Result<()> {
    write_csv(
        path,
        &[
            "time_s",
            "reference_m_s2",
            "shaped_reference_m_s2",
            "accel_measured_m_s2",
            "accel_table_m_s2",
            "disp_measured_m",
            "disp_table_m",
            "vel_table_m_per_s",
            "disp_reference_m",
            "valve_command",
            "spool",
            "pressure_a_pa",
            "pressure_b_pa",
        ],
        (0..rec.t.len()).map(|k| {
            vec![
                rec.t[k],
                rec.reference[k],
                rec.shaped[k],
                rec.accel[k],
                rec.table_accel[k],
                rec.disp[k],
                rec.table_disp[k],
                rec.table_vel[k],
                rec.x_ref[k],
                rec.command[k],
                rec.spool[k],
                rec.pa[k],
                rec.pb[k],
            ]
        }),
    )
}

/// The rig to run on: `--rig`, else the design's own twin, else the embedded default.
pub fn rig_for(rig: Option<&Path>, design: Option<&Design>) -> Result<(RigParams, String)> {
    match (rig, design.and_then(|d| d.rig.params.clone())) {
        (Some(p), _) => Ok((load_rig(Some(p))?, p.display().to_string())),
        (None, Some(params)) => {
            let d = design
                .map(|d| d.rig.description.clone())
                .unwrap_or_default();
            Ok((params, format!("{d} (the design's twin)")))
        }
        (None, None) => Ok((load_rig(None)?, "embedded default".into())),
    }
}

/// What `sismo run` and `sismo rt` share before anything moves: the controller,
/// the rig, the reference checked against it, and the design.
pub struct Prepared {
    /// The controller.
    pub kind: ControllerKind,
    /// The rig (the twin's parameters, and the limits the supervisor enforces).
    pub params: RigParams,
    /// Where the rig came from.
    pub rig_desc: String,
    /// The reference at the rig's rate.
    pub reference: Reference,
    /// What it asks of the table.
    pub preview: LimitsPreview,
    /// The design.
    pub design: Design,
    /// Where the design came from.
    pub design_desc: String,
}

/// Options of [`prepare`], as the user typed them.
pub struct PrepareArgs<'a> {
    /// `--controller`.
    pub controller: &'a str,
    /// `--design`.
    pub design: Option<&'a Path>,
    /// `--rig`.
    pub rig: Option<&'a Path>,
    /// `--gsig` (only when designing).
    pub gsig: Option<&'a str>,
    /// `--tvc` (only when designing).
    pub tvc: Option<&'a str>,
    /// The reference options.
    pub reference: &'a RefArgs,
    /// `--out`.
    pub out: &'a Path,
    /// `--force`: write over an earlier run's results in `out`.
    pub force: bool,
}

/// Checks everything cheap first (controller, output folder, design file, rig,
/// reference against the rig's limits); then, without `--design`, designs on the
/// rig's twin (said on stderr, saved as `out/design.json`).
pub fn prepare(a: &PrepareArgs) -> Result<Prepared> {
    refuse_earlier_results(a.out, a.force)?;
    let kind = ControllerKind::parse(a.controller)
        .map_err(|e| user(format!("--controller '{}': {e}", a.controller)))?;
    if a.design.is_some() && (a.gsig.is_some() || a.tvc.is_some()) {
        return Err(user(
            "--gsig and --tvc choose how a design is made; a saved --design already fixes them \
             (drop them, or make a new design with `sismo design --gsig … --tvc …`)",
        ));
    }
    let loaded = a.design.map(load_design).transpose()?;
    let (params, rig_desc) = rig_for(a.rig, loaded.as_ref())?;
    let settings = DesignSettings {
        gsig: parse_gsig(a.gsig.unwrap_or("damped"))?,
        tune: parse_tune(a.tvc.unwrap_or("auto"))?,
        ..DesignSettings::default()
    };
    let gsig = loaded.as_ref().map_or(settings.gsig, |d| d.tvc.gsig);
    let gi = loaded
        .as_ref()
        .map_or(settings.generator_inverse, |d| d.generator_inverse);
    let (reference, preview) =
        checked_reference(&params, a.reference, &[commanded_generator(gsig, gi, kind)])?;
    // The output folder once the request is known to be playable: a refusal leaves
    // nothing behind.
    prepare_out_dir(a.out)?;
    let (design, design_desc) = match (loaded, a.design) {
        (Some(d), Some(p)) => (d, p.display().to_string()),
        _ => {
            eprintln!(
                "no --design given: designing on the twin of {rig_desc} first (tune, {} s identification, inverses, observers)",
                settings.ident_duration_s
            );
            let d = design_on_twin(&params, &rig_desc, &settings)?.design;
            let saved = a.out.join("design.json");
            d.save(&saved).map_err(lab)?;
            eprintln!("design saved as {}", saved.display());
            (d, saved.display().to_string())
        }
    };
    let fs = params.simulation.sample_rate_hz;
    if (design.fs - fs).abs() > 1e-9 * fs {
        return Err(user(format!(
            "the design is for {} Hz but the rig runs at {fs} Hz; make a design for this rig",
            design.fs
        )));
    }
    Ok(Prepared {
        kind,
        params,
        rig_desc,
        reference,
        preview,
        design,
        design_desc,
    })
}

/// With `--drive FILE`: the file's reference replaces the one built from the
/// options, and its drive is checked against the rig's limits; returns the drive.
pub fn replayed_drive(
    path: Option<&Path>,
    design: &Design,
    kind: ControllerKind,
    params: &RigParams,
    reference: &mut Reference,
) -> Result<Option<Vec<f64>>> {
    let Some(p) = path else {
        return Ok(None);
    };
    let (r, d) = super::iterate::load_drive(p, design.fs)?;
    sismo_lab::iterate::check_drive(design, kind, &d, &params.limits)
        .map_err(|e| user(format!("{}: {e}", p.display())))?;
    reference.values = r;
    reference.description = format!("the reference of the drive {}", p.display());
    Ok(Some(d))
}

/// Prints the limits a run's motion went beyond, and whether the supervisor of a
/// real-time run would have aborted it.
pub fn warn_limits(s: &RunSummary) {
    for e in &s.limits_exceeded {
        eprintln!("warning: {e}");
    }
}

pub fn run(a: Args) -> Result<()> {
    let Prepared {
        kind,
        params,
        rig_desc,
        mut reference,
        preview: pv,
        design,
        design_desc,
    } = prepare(&PrepareArgs {
        controller: &a.controller,
        design: a.design.as_deref(),
        rig: a.rig.as_deref(),
        gsig: a.gsig.as_deref(),
        tvc: a.tvc.as_deref(),
        reference: &a.reference,
        out: &a.out,
        force: a.force,
    })?;
    let drive = replayed_drive(a.drive.as_deref(), &design, kind, &params, &mut reference)?;
    let lim = &params.limits;
    println!("reference: {}", reference.description);
    println!(
        "  needs peak {:.1} mm, {:.3} m/s, {:.3} g (limits {:.0} mm, {} m/s, {:.2} g)",
        pv.peak_disp_m * 1e3,
        pv.peak_vel_m_s,
        pv.peak_accel_m_s2 / G,
        lim.stroke_m * 1e3,
        lim.velocity_m_per_s,
        lim.accel_m_s2 / G
    );
    let mut table = TwinTable {
        params: params.clone(),
        description: rig_desc.clone(),
    };
    let out = run_driven(
        &mut table,
        &design,
        kind,
        &reference.values,
        drive,
        a.noise_seed,
    )
    .map_err(lab)?;
    let mut summary = serde_json::to_value(&out.summary)?;
    summary["controller"] = json!(kind.name());
    summary["reference"] = json!(reference.description);
    summary["design"] = json!(design_desc);
    summary["tvc"] = json!(design.tvc);
    summary["limits_preview"] = json!({
        "peak_disp_m": pv.peak_disp_m, "peak_vel_m_s": pv.peak_vel_m_s,
        "peak_accel_m_s2": pv.peak_accel_m_s2, "scale_to_fit": pv.scale_to_fit, "binding": pv.binding,
    });
    warn_limits(&out.summary);
    summary["rig"] = json!(rig_desc);
    summary["noise_seed"] = json!(a.noise_seed);
    summary["sensing"] = sismo_lab::controllers::sensing_summary(&design, kind, &reference.values);
    summary["sismo_version"] = json!(env!("CARGO_PKG_VERSION"));
    write_run_csv(&a.out.join("run.csv"), &out.record)?;
    write_text(
        &a.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    let pct = |v: Option<f64>| {
        v.map(|x| format!("{:.2} %", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    println!(
        "{}: RMS index (eq. 27) {} measured, {} true table acceleration, {} in band (0–60 Hz); shift {} samples (+ late, − early)",
        kind.name(),
        pct(out.summary.rms_index),
        pct(out.summary.rms_index_true_accel),
        pct(out.summary.rms_index_in_band_60hz),
        out.summary
            .delay_samples
            .map(|v| v.to_string())
            .unwrap_or_else(|| "–".into())
    );
    let m = &out.summary.metrics;
    println!(
        "lab metrics: peak error {}, correlation {}, response spectrum within ±10 % at {} of its ordinates, PSD within ±3 dB at {} of its lines",
        pct(m.peak_error),
        m.correlation
            .map(|c| format!("{c:.4}"))
            .unwrap_or_else(|| "–".into()),
        pct(m.srs_within_10pct),
        pct(m.psd_within_3db)
    );
    if let Some(f) = summary["sensing"]["floor"].as_f64() {
        println!(
            "sensing: {} tracks the platform; the sensing path alone (anti-alias lag, the joint) puts {:.2} % between platform and sensor on this reference, the measured index of a platform that tracked exactly",
            kind.name(),
            100.0 * f
        );
    }
    println!("wrote {}/run.csv and summary.json", a.out.display());
    Ok(())
}
