//! The model fit's options (`--orders`, `--band`, `--weight` …) and its short
//! report, shared by `sismo identify` and `sismo demo`.

use crate::cli::args::{WeightArg, parse_pair};
use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::ident::{FitOptions, FitReport, FrfData, fit_frf};
use sismo_core::spectral::FrfEstimate;

/// How to fit.
#[derive(ClapArgs, Debug, Clone)]
pub struct FitArgs {
    /// Numerator and denominator degrees in z, as MATLAB's invfreqz takes them.
    #[arg(long, value_name = "NB,NA", default_value = "6,6")]
    pub orders: String,
    /// Explicit input delay in samples (z^-N in front of the model). A delay often
    /// replaces far non-minimum-phase zeros and is better conditioned.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub delay: usize,
    /// Fit band in Hz [default: every bin between DC and Nyquist].
    #[arg(long, value_name = "LO,HI")]
    pub band: Option<String>,
    /// Bin weighting: relative (1/|H|², log-like error), coherence (n·γ²/(1−γ²)),
    /// both, or none.
    #[arg(long, value_name = "KIND", value_enum, default_value_t = WeightArg::Both)]
    pub weight: WeightArg,
    /// Ignore bins whose coherence is below this.
    #[arg(long, value_name = "GAMMA2", default_value_t = 0.5)]
    pub min_coherence: f64,
    /// Sanathanan–Koerner iterations after the Levy solve.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub sk_iter: usize,
    /// Maximum Levenberg–Marquardt steps on the output error (0: none).
    #[arg(long, value_name = "N", default_value_t = 30)]
    pub refine_iter: usize,
    /// Keep poles outside the unit circle instead of reflecting them inside.
    #[arg(long)]
    pub allow_unstable: bool,
    /// Write the model even when the fit leaves more than 50 % RMS error over the
    /// band (by default such a fit is refused: it does not describe the data).
    #[arg(long)]
    pub allow_poor_fit: bool,
}

impl FitArgs {
    /// Validated fit options for data at `fs`.
    pub fn options(&self, fs: f64) -> Result<FitOptions> {
        let (nb, na): (usize, usize) = parse_pair(
            "--orders",
            &self.orders,
            "two whole numbers NB,NA such as 6,6",
        )?;
        if na == 0 && nb == 0 {
            return Err(user(
                "--orders 0,0 fits only a gain; give at least one pole or zero",
            ));
        }
        if na > 40 || nb > 40 {
            return Err(user(format!(
                "--orders {nb},{na}: degrees above 40 are not meaningful for a shake-table loop"
            )));
        }
        let mut o = FitOptions::new(nb, na);
        o.delay = self.delay;
        if let Some(b) = &self.band {
            let (lo, hi): (f64, f64) = parse_pair("--band", b, "two frequencies LO,HI in Hz")?;
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo) {
                return Err(user(format!("--band {b}: need 0 ≤ LO < HI")));
            }
            if hi > fs / 2.0 {
                return Err(user(format!(
                    "--band {b}: the upper edge {hi} Hz is above the Nyquist frequency {} Hz of --fs {fs}",
                    fs / 2.0
                )));
            }
            o.band_hz = Some((lo, hi));
        }
        o.weighting = self.weight.into();
        if !(0.0..=1.0).contains(&self.min_coherence) {
            return Err(user(format!(
                "--min-coherence must lie in [0, 1], got {}",
                self.min_coherence
            )));
        }
        o.min_coherence = self.min_coherence;
        o.sk_iterations = self.sk_iter;
        o.refine_iterations = self.refine_iter;
        o.enforce_stability = !self.allow_unstable;
        Ok(o)
    }
}

fn fmt_root(z: &C64) -> String {
    if z.im == 0.0 {
        format!("{:.4}", z.re)
    } else {
        format!("{:.4}{:+.4}j", z.re, z.im)
    }
}

/// Fits the estimate and prints the short report.
pub fn fit_and_report(est: &FrfEstimate, fit: &FitArgs) -> Result<FitReport> {
    let opts = fit.options(est.fs)?;
    let data = FrfData {
        freqs_hz: &est.freqs,
        h: &est.h1,
        coherence: Some(&est.coherence),
        segments: est.segments,
        fs: est.fs,
    };
    let r = fit_frf(&data, &opts)?;
    let pct = |v: f64| 100.0 * v;
    println!(
        "fitted ({},{}) model{} on {} bins, {:.2}–{:.2} Hz (H1 from {} averages)",
        opts.nb,
        opts.na,
        if opts.delay > 0 {
            format!(" with {} samples of delay", opts.delay)
        } else {
            String::new()
        },
        r.points_used,
        r.band_used_hz.0,
        r.band_used_hz.1,
        est.segments
    );
    println!(
        "  FRF error   max {:.3} %, rms {:.3} %   (Levy {:.3} %, SK {:.3} %, refined {:.3} % rms)",
        pct(r.max_rel_error),
        pct(r.rms_rel_error),
        pct(r.stages[0].rms_rel),
        pct(r.stages[1].rms_rel),
        pct(r.stages[2].rms_rel)
    );
    let pmax = r.poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
    println!(
        "  poles       largest |p| = {pmax:.4} ({}{})",
        if r.stable { "stable" } else { "UNSTABLE" },
        if r.stability_enforced {
            ", unstable poles were reflected inside"
        } else {
            ""
        }
    );
    if r.nmp_zeros.is_empty() {
        println!("  zeros       all inside the unit circle (minimum phase)");
    } else {
        println!(
            "  zeros       {} outside the unit circle (non-minimum phase): {}",
            r.nmp_zeros.len(),
            r.nmp_zeros
                .iter()
                .map(fmt_root)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(dc) = r.model.to_zpk().dc_gain() {
        println!("  DC gain     {dc:.4} ({:.2} dB)", 20.0 * dc.abs().log10());
    }
    Ok(r)
}
