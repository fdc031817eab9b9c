//! What the commands that play a test share before anything moves: the design
//! (loaded or made on the twin), the rig, the reference checked against the rig's
//! limits, the output folder, and the run's recording.

use crate::cli::args::{TuneArg, parse_gsig};
use crate::cli::error::{lab, user};
use crate::reference_io::{RefArgs, Reference};
use anyhow::Result;
use sismo_core::control::LimitsPreview;
use sismo_core::plant::RigParams;
use sismo_lab::controllers::ControllerKind;
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignOutcome, DesignSettings};
use sismo_lab::session::{self, DesignSource, RigCheck, RigChoice, RunRequest};
use sismo_lab::summary::RunSummary;
use sismo_rt::offline::RunRecord;
use std::path::Path;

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
    Ok(sismo_lab::columns::write_run_csv(path, rec)?)
}

/// The rig to run on: `--rig`, else the design's own twin, else the embedded default.
pub fn rig_for(rig: Option<&Path>, design: Option<&Design>) -> Result<(RigParams, String)> {
    session::rig_for(&rig_choice(rig), design).map_err(lab)
}

fn rig_choice(rig: Option<&Path>) -> RigChoice {
    rig.map_or(RigChoice::DesignsOwn, |p| RigChoice::File(p.into()))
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
    /// What was let through that a lab must know (printed already; for
    /// summary.json).
    pub warnings: Vec<String>,
}

/// Options of [`prepare`], as the user typed them.
pub struct PrepareArgs<'a> {
    /// `--controller` [default: precision, or the best the design offers].
    pub controller: Option<&'a str>,
    /// `--allow-other-rig`: play a design made on another table, with a warning.
    pub allow_other_rig: bool,
    /// The rig's `--io udp://…` when the test plays a rig over UDP: a design is
    /// then required (one made here would be a twin's), the rig file only declares
    /// the rig (a difference is said, not refused), and a design measured
    /// elsewhere is warned about.
    pub udp: Option<&'a str>,
    /// `--design`.
    pub design: Option<&'a Path>,
    /// `--rig`.
    pub rig: Option<&'a Path>,
    /// `--gsig` (only when designing).
    pub gsig: Option<&'a str>,
    /// `--tvc` (only when designing).
    pub tvc: Option<TuneArg>,
    /// The reference options.
    pub reference: &'a RefArgs,
    /// `--out`.
    pub out: &'a Path,
    /// `--force`: write over an earlier run's results in `out`.
    pub force: bool,
}

/// Checks everything cheap first (controller, output folder, design file, rig,
/// reference against the rig's limits: [`session::plan`]); then, without
/// `--design`, designs on the rig's twin (said on stderr, saved as
/// `out/design.json`).
pub fn prepare(a: &PrepareArgs) -> Result<Prepared> {
    if let Some(io) = a.udp
        && a.design.is_none()
    {
        return Err(user(format!(
            "--io {io} plays a rig: give the design measured on it with --design (make one with \
             `sismo design --io {io} --rig RIG.toml --out design.json`); without --design a \
             design would be made on a twin and played on the rig"
        )));
    }
    refuse_earlier_results(a.out, a.force)?;
    let kind = a
        .controller
        .map(|c| ControllerKind::parse(c).map_err(|e| user(format!("--controller '{c}': {e}"))))
        .transpose()?;
    if a.design.is_some() && (a.gsig.is_some() || a.tvc.is_some()) {
        return Err(user(
            "--gsig and --tvc choose how a design is made; a saved --design already fixes them \
             (drop them, or make a new design with `sismo design --gsig … --tvc …`)",
        ));
    }
    let design = match a.design {
        Some(p) => DesignSource::File(p.into()),
        None => DesignSource::Make(DesignSettings {
            gsig: parse_gsig(a.gsig.unwrap_or("damped"))?,
            tune: a.tvc.unwrap_or(TuneArg::Auto).into(),
            ..DesignSettings::default()
        }),
    };
    let request = RunRequest {
        controller: kind,
        design,
        rig: rig_choice(a.rig),
        reference: a.reference.spec()?,
        rig_check: if a.allow_other_rig || a.udp.is_some() {
            RigCheck::Warn
        } else {
            RigCheck::Refuse
        },
    };
    let plan = session::plan(&request).map_err(lab)?;
    for n in &plan.reference.notes {
        eprintln!("note: {n}");
    }
    // The output folder once the request is known to be playable: a refusal leaves
    // nothing behind.
    prepare_out_dir(a.out)?;
    if plan.loaded.is_none() {
        eprintln!(
            "no --design given: designing on the twin of {} first (tune, {} s identification, inverses, observers)",
            plan.rig_desc, plan.settings.ident_duration_s
        );
    }
    let mut p = plan.design(&mut step_printer()).map_err(lab)?;
    for w in &p.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(io) = a.udp {
        p.warnings.extend(not_measured_here(&p.design, io));
    }
    if let Some(u) = &p.reference.unit {
        eprintln!("the record is read in {u}");
    }
    let design_desc = match &p.design_file {
        Some(f) => f.display().to_string(),
        None => {
            let saved = a.out.join("design.json");
            p.design.save(&saved).map_err(lab)?;
            eprintln!("design saved as {}", saved.display());
            saved.display().to_string()
        }
    };
    Ok(Prepared {
        kind: p.kind,
        params: p.params,
        rig_desc: p.rig_desc,
        reference: p.reference,
        preview: p.preview,
        design: p.design,
        design_desc,
        warnings: p.warnings,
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
    path.map(|p| session::replay_drive(p, design, kind, params, reference).map_err(lab))
        .transpose()
}

/// Prints the limits a run's motion went beyond, and whether the supervisor of a
/// real-time run would have aborted it.
pub fn warn_limits(s: &RunSummary) {
    for e in &s.limits_exceeded {
        eprintln!("warning: {e}");
    }
}

/// Prints each step of a design with the time since it began.
pub fn step_printer() -> impl FnMut(&str) {
    let t0 = std::time::Instant::now();
    move |s: &str| eprintln!("[design {:5.1} s] {s}", t0.elapsed().as_secs_f64())
}

/// Designs on the twin of `params`, each step printed.
pub fn design_on_twin(
    params: &RigParams,
    description: &str,
    s: &DesignSettings,
) -> Result<DesignOutcome> {
    session::design_on_twin(params, description, s, &mut step_printer()).map_err(lab)
}

/// Reads `--design FILE`.
pub fn load_design(path: &Path) -> Result<Design> {
    session::load_design(path).map_err(lab)
}

/// The rig's description for reports.
pub fn rig_description(rig: Option<&Path>) -> String {
    rig.map(|p| p.display().to_string())
        .unwrap_or_else(|| "embedded default".into())
}

/// The console's lines of a run's tracking, the same for `sismo run` and `sismo
/// rt`: the RMS indices and the lag, the lab's metrics and, when the controller
/// tracks the platform, the sensing path's floor.
pub fn print_run(kind: ControllerKind, s: &RunSummary, sensing: &serde_json::Value) {
    let pct = |v: Option<f64>| {
        v.map(|x| format!("{:.2} %", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    println!(
        "{}: RMS index (eq. 27) {} measured, {} true table acceleration, {} in band (0–60 Hz); shift {} samples (+ late, − early)",
        kind.name(),
        pct(s.rms_index),
        pct(s.rms_index_true_accel),
        pct(s.rms_index_in_band_60hz),
        s.delay_samples
            .map(|v| v.to_string())
            .unwrap_or_else(|| "–".into())
    );
    let m = &s.metrics;
    println!(
        "lab metrics: peak error {}, correlation {}, response spectrum within ±10 % at {} of its ordinates, PSD within ±3 dB at {} of its lines",
        pct(m.peak_error),
        m.correlation
            .map(|c| format!("{c:.4}"))
            .unwrap_or_else(|| "–".into()),
        pct(m.srs_within_10pct),
        pct(m.psd_within_3db)
    );
    if let Some(f) = sensing["floor"].as_f64() {
        println!(
            "sensing: {} tracks the platform; the sensing path alone (anti-alias lag, the joint) puts {:.2} % between platform and sensor on this reference, the measured index of a platform that tracked exactly",
            kind.name(),
            100.0 * f
        );
    }
}

/// Over UDP, the warning for a design that was not measured on the rig at `io`
/// (said on stderr; returned for summary.json), if it was not.
fn not_measured_here(design: &Design, io: &str) -> Option<String> {
    (design.rig.io != io).then(|| {
        let w = format!(
            "the design was made on {} ({}), not measured on this rig ({io}): identify it over \
             the link (`sismo design --io {io}`) before trusting its feedforwards",
            design.rig.description, design.rig.io
        );
        eprintln!("warning: {w}");
        w
    })
}
