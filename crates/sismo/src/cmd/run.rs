//! `sismo run`: one test on the twin, recorded.

use crate::cli::args::TuneArg;
use crate::cli::error::lab;
use crate::cli::prepare::{
    PrepareArgs, Prepared, prepare, replayed_drive, warn_limits, write_run_csv,
};

use crate::reference_io::{G, RefArgs};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_lab::documents::{DocFormat, LimitsPreviewDoc, RunDocument, write_json};
use sismo_lab::procedure::run_driven;
use sismo_lab::table::TwinTable;
use std::path::PathBuf;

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
    /// feedforward beyond the paper's inverts the TVC's reference generator
    /// [default: precision, or the best the design offers: proposed, ffinv, tvc].
    #[arg(long, value_name = "NAME")]
    pub controller: Option<String>,
    /// Play a design made on another table (moving mass, valve or oil-column
    /// frequency more than 10 % away from this rig's), with a warning in the
    /// console and in summary.json [default: refused].
    #[arg(long)]
    pub allow_other_rig: bool,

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
    #[arg(long, value_name = "MODE", value_enum)]
    pub tvc: Option<TuneArg>,
    /// Seed of the twin's sensor noise.
    #[arg(long, default_value_t = sismo_lab::settings::defaults::NOISE_SEED)]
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

pub fn run(a: Args) -> Result<()> {
    let Prepared {
        kind,
        params,
        rig_desc,
        mut reference,
        preview: pv,
        design,
        design_desc,
        warnings,
    } = prepare(&PrepareArgs {
        controller: a.controller.as_deref(),
        allow_other_rig: a.allow_other_rig,
        udp: None,
        design: a.design.as_deref(),
        rig: a.rig.as_deref(),
        gsig: a.gsig.as_deref(),
        tvc: a.tvc,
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
    warn_limits(&out.summary);
    let summary = RunDocument {
        format: DocFormat::of("sismo-run-summary"),
        controller: kind.name().into(),
        reference: reference.description.clone(),
        design: design_desc,
        tvc: design.tvc.clone(),
        limits_preview: LimitsPreviewDoc::of(&pv),
        rig: rig_desc,
        noise_seed: a.noise_seed,
        sensing: sismo_lab::controllers::sensing_summary(&design, kind, &reference.values),
        reference_unit: reference.unit.clone(),
        warnings,
        sismo_version: env!("CARGO_PKG_VERSION").into(),
        summary: out.summary.clone(),
    };
    write_run_csv(&a.out.join("run.csv"), &out.record)?;
    write_json(&a.out.join("summary.json"), &summary).map_err(lab)?;
    crate::cli::prepare::print_run(kind, &out.summary, &summary.sensing);
    println!("wrote {}/run.csv and summary.json", a.out.display());
    Ok(())
}
