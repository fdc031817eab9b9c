//! The frequency response of a recorded test: H1, H2 and coherence from two
//! columns of a CSV file, with the checks that make the estimate worth fitting
//! (enough samples and averages, channels that move, finite numbers).

use crate::LabError;
use crate::columns::read_columns;
use sismo_core::spectral::{FrfEstimate, WelchConfig, WelchPlan};
use std::path::Path;

fn user(msg: String) -> LabError {
    LabError::Input(msg)
}

/// An FRF estimated from a record, with the number of averages behind it.
#[derive(Debug, Clone)]
pub struct RecordEstimate {
    /// H1, H2 and coherence per bin.
    pub estimate: FrfEstimate,
    /// Welch segments averaged (below about 10, H1 and coherence are noisy).
    pub averages: usize,
}

/// Reads columns `input_col` (the excitation) and `output_col` (the response) of
/// `path` and estimates their FRF with `cfg`. Refuses a record shorter than a
/// segment or with fewer than two, a channel that is constant or too large to
/// square, and an estimate that is not finite.
pub fn estimate_record(
    path: &Path,
    input_col: &str,
    output_col: &str,
    cfg: WelchConfig,
) -> Result<RecordEstimate, LabError> {
    let fs = cfg.fs;
    let cols = read_columns(path, &[input_col, output_col])?;
    let (u, y) = (&cols.data[0], &cols.data[1]);
    let n = u.len();
    if n < cfg.nperseg {
        return Err(user(format!(
            "{}: the record has {n} samples ({:.2} s) but one segment needs {} ({:.2} s); \
             lower the segment length or record longer",
            path.display(),
            n as f64 / fs,
            cfg.nperseg,
            cfg.nperseg as f64 / fs
        )));
    }
    let segs = cfg.segments(n);
    if segs < 2 {
        return Err(user(format!(
            "{}: only {segs} segment fits in {n} samples, so coherence is meaningless; \
             lower the segment length (at least 10 averages are advisable)",
            path.display()
        )));
    }
    // A channel that does not move, or one whose power overflows, gives no FRF.
    for (name, x) in [(input_col, u), (output_col, y)] {
        let m = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64;
        if !var.is_finite() {
            return Err(user(format!(
                "{}: column '{name}' has values too large to square ({:.3e}); rescale the record",
                path.display(),
                x.iter().fold(0.0f64, |a, v| a.max(v.abs()))
            )));
        }
        if var <= 0.0 {
            return Err(user(format!(
                "{}: column '{name}' is constant: there is no excitation or response to estimate an FRF from",
                path.display()
            )));
        }
    }
    let core = |source| LabError::Core {
        context: format!("estimating the FRF of {}", path.display()),
        source,
    };
    let mut plan = WelchPlan::new(cfg).map_err(core)?;
    let est = plan.cross_spectra(u, y).map_err(core)?.frf(fs);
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
            path.display(),
            est.freqs[k]
        )));
    }
    Ok(RecordEstimate {
        estimate: est,
        averages: segs,
    })
}
