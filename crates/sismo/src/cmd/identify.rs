//! `sismo identify`: H1 of a test record, then a discrete model fitted to it.

use crate::cli::error::user;
use crate::fit_io::{FitArgs, fit_and_report};
use crate::frf_io::{FrfArgs, write_frf_csv};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::ident::FitReport;
use sismo_lab::model_io::write_identified;
use std::path::PathBuf;

/// Identify a discrete transfer function from a test record.
///
/// Reads the excitation and response columns of a CSV file, estimates H1 and the
/// coherence by Welch averaging, and fits z^-nk·B(z⁻¹)/A(z⁻¹) over the band by
/// complex curve fitting (Levy, Sanathanan–Koerner iterations, Levenberg–Marquardt
/// on the output error), QR-based throughout. The model file holds fs, num, den in
/// descending powers of z (scipy.signal.dlti reads it), zeros, poles and the fit
/// diagnostics.
///
/// Example (the paper's identification): sismo identify --input test.csv --fs 1000
/// --input-col command --output-col accel --orders 6,6 --band 2,100 --out model.json
#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(flatten)]
    pub frf: FrfArgs,
    #[command(flatten)]
    pub fit: FitArgs,
    /// Where to write the model JSON.
    #[arg(long, value_name = "FILE.json")]
    pub out: PathBuf,
    /// Also write the FRF, coherence and the model's response as CSV.
    #[arg(long, value_name = "FILE.csv")]
    pub frf_out: Option<PathBuf>,
}

/// RMS relative FRF error above which a fit is refused without `--allow-poor-fit`.
pub const MAX_FIT_RMS_ERROR: f64 = 0.5;

/// Refuses a fit that does not describe the data, or a model called stable with a
/// pole on the unit circle (|p| within 1e-9 of 1), unless the flags allow them.
pub fn check_fit(r: &FitReport, fit: &FitArgs) -> Result<()> {
    if !(r.rms_rel_error.is_finite() && r.max_rel_error.is_finite()) {
        return Err(user("the fit's error is not finite; no model written"));
    }
    if r.rms_rel_error > MAX_FIT_RMS_ERROR && !fit.allow_poor_fit {
        return Err(user(format!(
            "the fit leaves {:.1} % RMS error over the band (more than {:.0} %): it does not describe the data; \
             no model written (check the columns and the band, change --orders, or keep it with --allow-poor-fit)",
            100.0 * r.rms_rel_error,
            100.0 * MAX_FIT_RMS_ERROR
        )));
    }
    let pmax = r.poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
    if pmax >= 1.0 - 1e-9 && !fit.allow_unstable {
        return Err(user(format!(
            "the fitted model has a pole at |p| = {pmax:.9}, on or outside the unit circle: not stable; \
             no model written (change --orders or --band, or keep it with --allow-unstable)"
        )));
    }
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    // Validate every setting before reading the data.
    a.frf.welch()?;
    a.fit.options(a.frf.fs)?;
    let est = a.frf.estimate()?;
    let r = fit_and_report(&est, &a.fit)?;
    check_fit(&r, &a.fit)?;
    write_identified(&a.out, &r, est.segments)?;
    println!("wrote {}", a.out.display());
    if let Some(p) = &a.frf_out {
        let m: Vec<C64> = est.freqs.iter().map(|&f| r.model.eval_hz(f)).collect();
        write_frf_csv(p, &est, Some(&m))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
