//! `sismo identify`: H1 of a test record, then a discrete model fitted to it.

use crate::frf_io::{FrfArgs, write_frf_csv};
use crate::model_io::write_identified;
use crate::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::ident::{FitOptions, FitReport, FrfData, Weighting, fit_frf};
use sismo_core::spectral::FrfEstimate;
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
    #[arg(long, value_name = "KIND", default_value = "both")]
    pub weight: String,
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
        o.weighting = match self.weight.as_str() {
            "both" => Weighting {
                relative: true,
                coherence: true,
            },
            "relative" => Weighting {
                relative: true,
                coherence: false,
            },
            "coherence" => Weighting {
                relative: false,
                coherence: true,
            },
            "none" => Weighting {
                relative: false,
                coherence: false,
            },
            other => {
                return Err(user(format!(
                    "--weight '{other}' is unknown; use both, relative, coherence or none"
                )));
            }
        };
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
