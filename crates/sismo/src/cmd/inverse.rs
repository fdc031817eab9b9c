//! `sismo inverse`: a stable inverse of an identified model.

use crate::cli::args::build_inverse;
use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_core::control::FeedforwardInverse;
use sismo_core::inverse::StableInverse;
use sismo_core::poly::{poly_from_roots, polymul};
use sismo_lab::columns::{read_columns, write_csv};
use sismo_lab::documents::write_text;
use sismo_lab::model_io::read_plant;
use std::path::PathBuf;

/// Design a stable inverse of a model (ZMETC, ZPETC, NPZ-ignore or exact with
/// preview) and write it as a model file with "preview" (samples of future reference
/// it must be fed).
///
/// Methods: zmetc keeps the magnitude exact and leaves an all-pass phase lag (about
/// 3.4 samples on the paper's eq. 25; --preview 3 removes most of it); zpetc keeps the
/// phase exact; npzi drops the NMP zeros; preview is the exact stable inverse with
/// --preview N samples of anticausal expansion (default 20).
///
/// Example: sismo inverse --model model.json --method zmetc --out inverse.json
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// The model to invert (JSON: fs, num, den).
    #[arg(long, value_name = "FILE.json")]
    pub model: PathBuf,
    /// zmetc, zpetc, npzi or preview.
    #[arg(long, value_name = "METHOD", default_value = "zmetc")]
    pub method: String,
    /// Samples of preview: added to zmetc/zpetc/npzi, or the expansion length of preview.
    #[arg(long, value_name = "N")]
    pub preview: Option<usize>,
    /// Where to write the inverse.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// Shape a reference offline through the inverse: CSV file with a header.
    #[arg(
        long,
        value_name = "FILE.csv",
        requires = "column",
        requires = "drive_out"
    )]
    pub apply: Option<PathBuf>,
    /// Column of --apply holding the reference (m/s²).
    #[arg(long, value_name = "NAME")]
    pub column: Option<String>,
    /// Where to write the drive (with its pre-actuation samples before time 0).
    #[arg(long, value_name = "FILE.csv")]
    pub drive_out: Option<PathBuf>,
}

/// num/den (descending z) of the causal part `fir·filter`.
pub fn causal_polynomials(inv: &StableInverse) -> (Vec<f64>, Vec<f64>) {
    let f = &inv.filter;
    let num: Vec<f64> = polymul(&poly_from_roots(&f.zeros), &inv.fir)
        .iter()
        .map(|v| v * f.gain)
        .collect();
    let mut den = poly_from_roots(&f.poles);
    den.extend(std::iter::repeat_n(0.0, inv.fir.len() - 1));
    // Same length (the z^-1 reading coincides with the descending one).
    let n = num.len().max(den.len());
    let mut num_p = vec![0.0; n - num.len()];
    num_p.extend(num);
    let mut den_p = vec![0.0; n - den.len()];
    den_p.extend(den);
    (num_p, den_p)
}

pub fn run(a: Args) -> Result<()> {
    if a.out.is_none() && a.apply.is_none() {
        return Err(user(
            "nothing to do: give --out FILE.json and/or --apply FILE.csv",
        ));
    }
    let model = read_plant(&a.model)?;
    let inv = build_inverse(&model, &a.method, a.preview)?;
    let fs = inv.fs();
    let ff = FeedforwardInverse::new(inv.clone(), &model)?;
    println!(
        "{} inverse of {}: {} NMP zero(s) treated, preview {} samples, residual lag {} samples",
        inv.method.name(),
        a.model.display(),
        inv.nmp_zeros.len(),
        inv.preview,
        ff.residual_delay()
    );
    println!("  tracking T = P·C:   freq     gain       phase     |T-1|");
    let freqs: Vec<f64> = [1.0, 10.0, 20.0, 45.0, 60.0, 100.0]
        .into_iter()
        .filter(|f| *f < fs / 2.0)
        .collect();
    for (f, t) in freqs.iter().zip(inv.tracking(&model, &freqs)) {
        println!(
            "                    {f:>6.1} Hz {:>+8.3} dB {:>+8.2}° {:>8.4}",
            20.0 * t.norm().log10(),
            t.arg().to_degrees(),
            (t - 1.0).norm()
        );
    }
    let rep = inv.tracking_report(&model, 1.0_f64.min(fs / 4.0), (100.0_f64).min(0.45 * fs));
    if let Some(out) = &a.out {
        let (num, den) = causal_polynomials(&inv);
        let doc = json!({
            "fs": fs,
            "num": num,
            "den": den,
            "preview": inv.preview,
            "method": inv.method.name(),
            "of_model": a.model.display().to_string(),
            "nmp_zeros": inv.nmp_zeros.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>(),
            "tracking": {
                "band_hz": [1.0_f64.min(fs / 4.0), 100.0_f64.min(0.45 * fs)],
                "max_gain_error_db": rep.max_gain_error_db,
                "max_phase_error_deg": rep.max_phase_error_deg,
                "max_abs_error": rep.max_abs_error,
                "low_frequency_delay_samples": rep.delay_samples,
            },
        });
        write_text(out, &serde_json::to_string_pretty(&doc)?)?;
        println!("wrote {}", out.display());
    }
    if let (Some(path), Some(col), Some(drive_out)) = (&a.apply, &a.column, &a.drive_out) {
        let cols = read_columns(path, &[col])?;
        let r = &cols.data[0];
        if inv.preview >= r.len() {
            return Err(user(format!(
                "{}: the reference has {} samples but the inverse needs {} samples of preview; \
                 lower --preview or use a longer reference",
                path.display(),
                r.len(),
                inv.preview
            )));
        }
        let shaped = ff.shape(r)?;
        let lead = shaped.lead as f64;
        write_csv(
            drive_out,
            &["time_s", "drive_m_s2"],
            shaped
                .drive
                .iter()
                .enumerate()
                .map(|(j, v)| vec![(j as f64 - lead) / fs, *v]),
        )?;
        println!(
            "wrote {} ({} samples, {} of pre-actuation before time 0)",
            drive_out.display(),
            shaped.drive.len(),
            shaped.lead
        );
    }
    Ok(())
}
