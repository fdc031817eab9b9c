//! `sismo run`: one test on the twin, recorded.

use crate::model_io::write_text;
use crate::reference_io::{G, RefArgs, Reference};
use crate::rig_io::load_rig;
use crate::table::write_csv;
use crate::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_core::control::tvc_tune::{TuneMode, TuneReport, tune_rig};
use sismo_core::control::{Gsig, Tvc, TvcConfig};
use sismo_core::metrics::{
    best_lag, peak_error, rms_index, rms_index_delay_removed, rms_index_in_band,
};
use sismo_core::plant::{RigParams, Twin};
use sismo_core::signal::{LimitsPreview, preview_limits};
use sismo_rt::offline::{RunRecord, TvcController, run_twin};
use std::path::{Path, PathBuf};

/// Run one acceleration-tracking test on the digital twin and record it.
///
/// Writes DIR/run.csv (every tick: time, reference, shaped reference, measured and
/// true acceleration, displacement, command, pressures; units in the header) and
/// DIR/summary.json (rms_index = the paper's eq. 27 as a fraction of the measured
/// acceleration, plus the true and in-band indices, peak error, delay, limits used).
/// The reference is checked against the rig's stroke, velocity and acceleration
/// limits through the TVC reference generator before anything runs.
///
/// Examples: sismo run --reference random --band 2,45 --peak 0.5 --out runs/random;
/// sismo run --reference elcentro --time-scale 0.5 --peak 0.4 --out runs/elc
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Controller: tvc (the feedforward inverse and the proposed scheme come with the
    /// experiment).
    #[arg(long, value_name = "NAME", default_value = "tvc")]
    pub controller: String,
    #[command(flatten)]
    pub reference: RefArgs,
    /// Rig file [default: the embedded twin of the paper's table].
    #[arg(long, value_name = "FILE.toml")]
    pub rig: Option<PathBuf>,
    /// TVC reference generator Kg/(s² + vg·s + dg): damped (ω0 = 3.14 rad/s, ζ0 = 0.6,
    /// the default), paper (eq. 5 as printed: vg = 0.6, dg = 9.86, ζ ≈ 0.1) or VG,DG.
    /// On El Centro ×0.5 at 0.3 g the printed one uses twice the stroke (42 vs 21 mm)
    /// and leaves 4 mm ringing at 0.5 Hz for the same tracking.
    #[arg(long, value_name = "KIND", default_value = "damped")]
    pub gsig: String,
    /// TVC gains: auto (the paper's procedure on the linearised twin) or analytic (eq. 6–7).
    #[arg(long, value_name = "MODE", default_value = "auto")]
    pub tvc: String,
    /// Seed of the twin's sensor noise.
    #[arg(long, default_value_t = 7)]
    pub noise_seed: u64,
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
/// velocity and acceleration limits through the TVC generator; refuses it with the
/// scale factor that would fit.
pub fn checked_reference(
    params: &RigParams,
    args: &RefArgs,
    gsig: Gsig,
) -> Result<(Reference, LimitsPreview)> {
    let fs = params.simulation.sample_rate_hz;
    let reference = args.build(fs)?;
    let lim = &params.limits;
    let pv = preview_limits(
        &reference.values,
        fs,
        gsig,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )?;
    if !pv.fits() {
        return Err(user(format!(
            "refused: the reference ({}) exceeds the rig's {} limit (needs {:.1} mm, {:.3} m/s, {:.3} g); \
             scale it by {:.3} or less (for example --peak {:.3}) or time-compress a record",
            reference.description,
            pv.binding,
            pv.peak_disp_m * 1e3,
            pv.peak_vel_m_s,
            pv.peak_accel_m_s2 / G,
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

/// Figures of one run.
pub struct RunSummary {
    /// JSON summary.
    pub json: serde_json::Value,
    /// Paper's index on the measured acceleration.
    pub rms_index: f64,
}

/// Indices and peaks of a recorded run (skipping nothing: the reference is tapered).
pub fn summarise(rec: &RunRecord, fs: f64, params: &RigParams) -> RunSummary {
    let r = &rec.reference;
    let nz = |v: Option<f64>| v.filter(|x| x.is_finite());
    let idx = nz(rms_index(r, &rec.accel)).unwrap_or(f64::MAX);
    let idx_true = nz(rms_index(r, &rec.table_accel));
    let idx_band = nz(rms_index_in_band(r, &rec.table_accel, fs, 60.0));
    let lag = best_lag(r, &rec.table_accel, 50);
    let pmin = rec
        .pa
        .iter()
        .chain(&rec.pb)
        .copied()
        .fold(f64::INFINITY, f64::min);
    let pmax = rec.pa.iter().chain(&rec.pb).copied().fold(0.0, f64::max);
    let maxabs = |v: &[f64]| v.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let json = json!({
        "rms_index": idx,
        "rms_index_true_accel": idx_true,
        "rms_index_in_band_60hz": idx_band,
        "peak_error": nz(peak_error(r, &rec.accel)),
        "peak_error_g": nz(peak_error(r, &rec.accel)).map(|v| v / G),
        "delay_samples": lag.map(|l| l.0),
        "rms_index_delay_removed": lag.map(|l| l.1),
        "delay_removed_index_at": lag.map(|l| rms_index_delay_removed(r, &rec.table_accel, l.0)),
        "peak_reference_g": maxabs(r) / G,
        "peak_table_accel_g": maxabs(&rec.table_accel) / G,
        "peak_displacement_m": maxabs(&rec.table_disp),
        "peak_velocity_m_per_s": maxabs(&rec.table_vel),
        "stroke_used": maxabs(&rec.table_disp) / params.limits.stroke_m,
        "pressure_min_pa": pmin,
        "pressure_max_pa": pmax,
        "saturated_ticks": rec.saturated_ticks,
        "samples": r.len(),
        "fs": fs,
    });
    RunSummary {
        json,
        rms_index: idx,
    }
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

/// Gains and tuning figures as JSON.
pub fn tune_json(cfg: &TvcConfig, rep: &TuneReport) -> serde_json::Value {
    let g = &cfg.gains;
    json!({
        "units": "SI: Kfd 1/m, Kfv s/m, Kfa s^2/m (valve command per unit), Krd 1, Krv s, Kra s^2",
        "kfd": g.kfd, "kfv": g.kfv, "kfa": g.kfa, "krd": g.krd, "krv": g.krv, "kra": g.kra,
        "analytic": {"kfd": rep.analytic.kfd, "kfv": rep.analytic.kfv, "kfa": rep.analytic.kfa,
                     "krd": rep.analytic.krd, "krv": rep.analytic.krv, "kra": rep.analytic.kra},
        "modulus_margin": rep.modulus_margin,
        "margin_at_hz": rep.margin_at_hz,
        "stable": rep.stable,
        "displacement_bandwidth_hz": rep.displacement_bandwidth_hz,
        "accel_bandwidth_hz_model": rep.accel_bandwidth_hz,
        "accel_peak_db_model": rep.accel_peak_db,
        "tracking_error_2_60hz_model": rep.tracking_error_2_60hz,
        "gsig": {"kg": cfg.gsig.kg, "vg": cfg.gsig.vg, "dg": cfg.gsig.dg,
                 "damping": cfg.gsig.damping(), "natural_hz": cfg.gsig.natural_hz()},
        "velocity_crossover_hz": cfg.velocity_crossover_hz,
    })
}

pub fn run(a: Args) -> Result<()> {
    if a.controller != "tvc" {
        return Err(user(format!(
            "--controller '{}' is not available in `sismo run` yet; use tvc",
            a.controller
        )));
    }
    let gsig = parse_gsig(&a.gsig)?;
    let mode = parse_tune(&a.tvc)?;
    prepare_out_dir(&a.out)?;
    let params = load_rig(a.rig.as_deref())?;
    let fs = params.simulation.sample_rate_hz;
    let (reference, pv) = checked_reference(&params, &a.reference, gsig)?;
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
    let (cfg, rep) = tune_rig(&params, gsig, mode)?;
    println!(
        "TVC: Kfd {:.2} 1/m, Kfv {:.4} s/m, Kfa {:.5} s²/m, Krv {:.5} s, Kra {:.3e} s² (modulus margin {:.2})",
        cfg.gains.kfd,
        cfg.gains.kfv,
        cfg.gains.kfa,
        cfg.gains.krv,
        cfg.gains.kra,
        rep.modulus_margin
    );
    let mut twin = Twin::new(&params, a.noise_seed)?;
    let mut ctrl = TvcController::new(Tvc::new(cfg)?, &reference.values);
    let n = reference.values.len();
    let rec = run_twin(&mut twin, &mut ctrl, &reference.values, n);
    if twin.diverged() {
        return Err(user(
            "the twin diverged (a state became non-finite); check the rig file",
        ));
    }
    let s = summarise(&rec, fs, &params);
    let mut summary = s.json;
    summary["controller"] = json!("tvc");
    summary["reference"] = json!(reference.description);
    summary["tvc"] = tune_json(&cfg, &rep);
    summary["limits_preview"] = json!({
        "peak_disp_m": pv.peak_disp_m, "peak_vel_m_s": pv.peak_vel_m_s,
        "peak_accel_m_s2": pv.peak_accel_m_s2, "scale_to_fit": pv.scale_to_fit, "binding": pv.binding,
    });
    summary["rig"] = json!(
        a.rig
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "embedded default".into())
    );
    summary["noise_seed"] = json!(a.noise_seed);
    summary["sismo_version"] = json!(env!("CARGO_PKG_VERSION"));
    write_run_csv(&a.out.join("run.csv"), &rec)?;
    write_text(
        &a.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "RMS index (eq. 27): {:.2} % measured, {:.2} % true table acceleration, {:.2} % in band (0–60 Hz); delay {} samples",
        100.0 * s.rms_index,
        100.0 * summary["rms_index_true_accel"].as_f64().unwrap_or(f64::NAN),
        100.0
            * summary["rms_index_in_band_60hz"]
                .as_f64()
                .unwrap_or(f64::NAN),
        summary["delay_samples"]
    );
    println!("wrote {}/run.csv and summary.json", a.out.display());
    Ok(())
}
