//! `sismo frf`: H1, H2 and coherence of a test record, as CSV.

use crate::frf_io::{FrfArgs, write_frf_csv};
use anyhow::Result;
use clap::Args as ClapArgs;
use std::path::PathBuf;

/// Estimate an FRF from a CSV record and write it as CSV.
///
/// Columns written: freq_hz, h1_re, h1_im, h1_mag_db, h1_phase_deg, h2_re, h2_im,
/// coherence, h1_random_error (the normalised random error of |H1|,
/// sqrt(1−γ²)/(|γ|·sqrt(2·n_d))).
#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(flatten)]
    frf: FrfArgs,
    /// Where to write the FRF.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let est = a.frf.estimate()?;
    write_frf_csv(&a.out, &est, None)?;
    println!(
        "H1 from {} averages ({} bins, {:.4} Hz resolution): wrote {}",
        est.segments,
        est.freqs.len(),
        a.frf.fs / a.frf.nperseg as f64,
        a.out.display()
    );
    Ok(())
}
