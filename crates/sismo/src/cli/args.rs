//! Values typed on the command line that several commands take: pairs (`LO,HI`),
//! the TVC's reference generator and tuning mode, an inverse method.

use crate::cli::error::user;
use anyhow::Result;
use sismo_core::control::Gsig;
use sismo_core::control::tvc_tune::TuneMode;
use sismo_core::inverse::{
    DEFAULT_EXACT_PREVIEW, INVERSE_NAMES, InverseMethod, StableInverse, design,
};
use sismo_core::tf::Zpk;

pub fn parse_pair<T: std::str::FromStr>(flag: &str, s: &str, what: &str) -> Result<(T, T)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(user(format!("{flag} takes {what}, got '{s}'")));
    }
    let a = parts[0].parse().map_err(|_| {
        user(format!(
            "{flag}: '{}' is not valid in '{s}' ({what})",
            parts[0]
        ))
    })?;
    let b = parts[1].parse().map_err(|_| {
        user(format!(
            "{flag}: '{}' is not valid in '{s}' ({what})",
            parts[1]
        ))
    })?;
    Ok((a, b))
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

/// `--tvc`: how the TVC gains are chosen on the twin.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum TuneArg {
    /// The paper's procedure on the linearised twin.
    Auto,
    /// Eq. 6–7 (they ignore the valve and the delays; refused when unstable).
    Analytic,
}

impl From<TuneArg> for TuneMode {
    fn from(t: TuneArg) -> Self {
        match t {
            TuneArg::Auto => TuneMode::Auto,
            TuneArg::Analytic => TuneMode::Analytic,
        }
    }
}

/// `--track`: what `precision` makes follow the reference.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackArg {
    /// The platform (fed through the rig file's sensing path).
    Platform,
    /// The measured acceleration.
    Sensor,
    /// Half way (through the square root of the path).
    Balanced,
    /// The share its validation runs choose.
    Auto,
}

impl From<TrackArg> for sismo_lab::design::Track {
    fn from(t: TrackArg) -> Self {
        use sismo_lab::design::Track;
        match t {
            TrackArg::Platform => Track::Platform,
            TrackArg::Sensor => Track::Sensor,
            TrackArg::Balanced => Track::Balanced,
            TrackArg::Auto => Track::Auto,
        }
    }
}

/// Parses the method and preview flags and designs the inverse.
pub fn build_inverse(model: &Zpk, method: &str, preview: Option<usize>) -> Result<StableInverse> {
    let m = method
        .parse::<InverseMethod>()
        .map_err(|_| {
            user(format!(
                "--method '{method}' is unknown; use {INVERSE_NAMES}"
            ))
        })?
        .with_preview(preview.unwrap_or(DEFAULT_EXACT_PREVIEW));
    if preview.is_some_and(|n| n > 10_000) {
        return Err(user(
            "--preview above 10000 samples is not meaningful; 3–50 is typical",
        ));
    }
    let inv = design(model, m)?;
    Ok(match m {
        InverseMethod::Exact { .. } => inv,
        _ => inv.with_extra_preview(preview.unwrap_or(0)),
    })
}

/// `--window`: the analysis window of a spectral estimate.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowArg {
    /// Periodic Hann (the default for random excitation).
    #[value(alias = "hanning")]
    Hann,
    /// Rectangular, for whole periods of a periodic excitation.
    #[value(aliases = ["rectangular", "boxcar"])]
    Rect,
    /// Flat-top: accurate amplitudes of sinusoids.
    #[value(alias = "flat-top")]
    Flattop,
}

impl From<WindowArg> for sismo_core::spectral::Window {
    fn from(w: WindowArg) -> Self {
        match w {
            WindowArg::Hann => Self::Hann,
            WindowArg::Rect => Self::Rectangular,
            WindowArg::Flattop => Self::FlatTop,
        }
    }
}

/// `--detrend`: what each segment loses before its FFT.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetrendArg {
    /// Its mean.
    #[value(alias = "mean")]
    Constant,
    /// Its least-squares line.
    Linear,
    /// Nothing.
    None,
}

impl From<DetrendArg> for sismo_core::spectral::Detrend {
    fn from(d: DetrendArg) -> Self {
        match d {
            DetrendArg::Constant => Self::Constant,
            DetrendArg::Linear => Self::Linear,
            DetrendArg::None => Self::None,
        }
    }
}

/// `--weight`: how the fit weights each bin.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightArg {
    /// Relative and coherence weighting together.
    Both,
    /// 1/|H|²: a log-like error.
    Relative,
    /// n·γ²/(1−γ²): the estimate's own confidence.
    Coherence,
    /// Every bin alike.
    None,
}

impl From<WeightArg> for sismo_core::ident::Weighting {
    fn from(w: WeightArg) -> Self {
        let (relative, coherence) = match w {
            WeightArg::Both => (true, true),
            WeightArg::Relative => (true, false),
            WeightArg::Coherence => (false, true),
            WeightArg::None => (false, false),
        };
        Self {
            relative,
            coherence,
        }
    }
}
