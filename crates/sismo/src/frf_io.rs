//! Shared FRF estimation arguments and the FRF CSV file.

use crate::cli::args::{DetrendArg, WindowArg};
use crate::cli::error::{lab, user};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::spectral::{FrfEstimate, WelchConfig};
use sismo_lab::LabError;
use sismo_lab::frf::estimate_record;
use std::path::{Path, PathBuf};

/// Where the test record is and how to estimate its FRF.
#[derive(ClapArgs, Debug, Clone)]
pub struct FrfArgs {
    /// CSV file with a header row naming the columns.
    #[arg(long, value_name = "FILE.csv")]
    pub input: PathBuf,
    /// Sample rate of the record in Hz.
    #[arg(long, value_name = "HZ")]
    pub fs: f64,
    /// Column holding the excitation (use the noise-free digital command).
    #[arg(long, value_name = "NAME")]
    pub input_col: String,
    /// Column holding the response.
    #[arg(long, value_name = "NAME")]
    pub output_col: String,
    /// Welch segment length in samples (frequency resolution fs/N). 2048 at 1 kHz
    /// resolves the paper's 58 Hz, ζ = 0.06 mode with about 100 averages in 120 s.
    #[arg(long, value_name = "N", default_value_t = 2048)]
    pub nperseg: usize,
    /// Segment overlap as a fraction of the segment length, in [0, 1).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.5)]
    pub overlap: f64,
    /// Analysis window: hann, rect (for whole periods of a periodic excitation) or flattop.
    #[arg(long, value_name = "NAME", value_enum, default_value_t = WindowArg::Hann)]
    pub window: WindowArg,
    /// Per-segment detrending: constant (mean removed), linear or none.
    #[arg(long, value_name = "KIND", value_enum, default_value_t = DetrendArg::Constant)]
    pub detrend: DetrendArg,
}

impl FrfArgs {
    /// Validates the settings into a Welch configuration.
    pub fn welch(&self) -> Result<WelchConfig> {
        if !(self.fs.is_finite() && (1.0..=1e6).contains(&self.fs)) {
            return Err(user(format!(
                "--fs must be a sample rate in [1, 1e6] Hz, got {}",
                self.fs
            )));
        }
        if self.nperseg > 1 << 22 {
            return Err(user(format!(
                "--nperseg {} is beyond 4194304 samples a segment may hold",
                self.nperseg
            )));
        }
        if !(0.0..1.0).contains(&self.overlap) {
            return Err(user(format!(
                "--overlap must lie in [0, 1), got {} (0.5 is usual with a Hann window)",
                self.overlap
            )));
        }
        if self.nperseg < 16 {
            return Err(user(format!(
                "--nperseg {} is too short for a spectral estimate; use at least 16 (2048 at 1 kHz is typical)",
                self.nperseg
            )));
        }
        let mut cfg = WelchConfig::new(self.fs, self.nperseg);
        cfg.noverlap = ((self.nperseg as f64) * self.overlap).round() as usize;
        cfg.noverlap = cfg.noverlap.min(self.nperseg - 1);
        cfg.window = self.window.into();
        cfg.detrend = self.detrend.into();
        Ok(cfg)
    }

    /// Reads the record and estimates H1, H2 and coherence.
    pub fn estimate(&self) -> Result<FrfEstimate> {
        let cfg = self.welch()?;
        let e =
            estimate_record(&self.input, &self.input_col, &self.output_col, cfg).map_err(|e| {
                match e {
                    LabError::Input(m) => user(m.replace("the segment length", "--nperseg")),
                    other => lab(other),
                }
            })?;
        if e.averages < 10 {
            eprintln!(
                "warning: only {} averages; H1 and coherence are noisy below about 10 \
                 (lower --nperseg or record longer)",
                e.averages
            );
        }
        Ok(e.estimate)
    }
}

/// Writes the FRF estimate (and, if given, a model's response at the same bins).
pub fn write_frf_csv(path: &Path, est: &FrfEstimate, model: Option<&[C64]>) -> Result<()> {
    Ok(sismo_lab::columns::write_frf_csv(path, est, model)?)
}
