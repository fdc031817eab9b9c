//! Shared FRF estimation arguments and the FRF CSV file.

use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::spectral::{Detrend, FrfEstimate, WelchConfig, WelchPlan, Window};
use sismo_lab::columns::read_columns;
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
    #[arg(long, value_name = "NAME", default_value = "hann")]
    pub window: String,
    /// Per-segment detrending: constant (mean removed), linear or none.
    #[arg(long, value_name = "KIND", default_value = "constant")]
    pub detrend: String,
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
        let window = Window::parse(&self.window).ok_or_else(|| {
            user(format!(
                "--window '{}' is unknown; use hann, rect or flattop",
                self.window
            ))
        })?;
        let detrend = match self.detrend.as_str() {
            "constant" | "mean" => Detrend::Constant,
            "linear" => Detrend::Linear,
            "none" => Detrend::None,
            other => {
                return Err(user(format!(
                    "--detrend '{other}' is unknown; use constant, linear or none"
                )));
            }
        };
        let mut cfg = WelchConfig::new(self.fs, self.nperseg);
        cfg.noverlap = ((self.nperseg as f64) * self.overlap).round() as usize;
        cfg.noverlap = cfg.noverlap.min(self.nperseg - 1);
        cfg.window = window;
        cfg.detrend = detrend;
        Ok(cfg)
    }

    /// Reads the record and estimates H1, H2 and coherence.
    pub fn estimate(&self) -> Result<FrfEstimate> {
        let cfg = self.welch()?;
        let cols = read_columns(&self.input, &[&self.input_col, &self.output_col])?;
        let (u, y) = (&cols.data[0], &cols.data[1]);
        let n = u.len();
        if n < cfg.nperseg {
            return Err(user(format!(
                "{}: the record has {n} samples ({:.2} s) but one segment needs {} ({:.2} s); \
                 lower --nperseg or record longer",
                self.input.display(),
                n as f64 / self.fs,
                cfg.nperseg,
                cfg.nperseg as f64 / self.fs
            )));
        }
        let segs = cfg.segments(n);
        if segs < 2 {
            return Err(user(format!(
                "{}: only {segs} segment fits in {n} samples, so coherence is meaningless; \
                 lower --nperseg (at least 10 averages are advisable)",
                self.input.display()
            )));
        }
        if segs < 10 {
            eprintln!(
                "warning: only {segs} averages; H1 and coherence are noisy below about 10 \
                 (lower --nperseg or record longer)"
            );
        }
        // A channel that does not move, or one whose power overflows, gives no FRF.
        for (name, x) in [(&self.input_col, u), (&self.output_col, y)] {
            let m = x.iter().sum::<f64>() / n as f64;
            let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64;
            if !var.is_finite() {
                return Err(user(format!(
                    "{}: column '{name}' has values too large to square ({:.3e}); rescale the record",
                    self.input.display(),
                    x.iter().fold(0.0f64, |a, v| a.max(v.abs()))
                )));
            }
            if var <= 0.0 {
                return Err(user(format!(
                    "{}: column '{name}' is constant: there is no excitation or response to estimate an FRF from",
                    self.input.display()
                )));
            }
        }
        let mut plan = WelchPlan::new(cfg)?;
        let est = plan.cross_spectra(u, y)?.frf(self.fs);
        let bad = (0..est.freqs.len()).find(|&k| {
            !(est.h1[k].re.is_finite()
                && est.h1[k].im.is_finite()
                && est.h2[k].re.is_finite()
                && est.h2[k].im.is_finite()
                && est.coherence[k].is_finite())
        });
        if let Some(k) = bad {
            return Err(user(format!(
                "{}: the FRF is not finite at {:.3} Hz (a sample far beyond the others, or an input without power there); repair the record",
                self.input.display(),
                est.freqs[k]
            )));
        }
        Ok(est)
    }
}

/// Writes the FRF estimate (and, if given, a model's response at the same bins).
pub fn write_frf_csv(path: &Path, est: &FrfEstimate, model: Option<&[C64]>) -> Result<()> {
    Ok(sismo_lab::columns::write_frf_csv(path, est, model)?)
}
