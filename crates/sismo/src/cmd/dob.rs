//! `sismo dob`: design the disturbance observer and test its robust stability.

use crate::cli::args::build_inverse;
use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_core::control::{DobConfig, DobDesign, QFilter};
use sismo_lab::columns::read_coherent_frf;
use sismo_lab::documents::write_text;
use sismo_lab::model_io::read_plant;
use std::path::PathBuf;

/// Design the inverse-model disturbance observer d̂ = Q·(F·y − z^-q·u) of the
/// paper's Fig. 3 around a model, and test its robust stability (eq. 24).
///
/// Q is eq. 23 (2nd-order low-pass, --fb, --xi) by Tustin prewarped at f_b, or with
/// --band-pass HZ a band-pass whose high-pass corner removes the closed-loop pole at
/// z = 1 that a low-pass Q causes on an acceleration loop (no DC gain). q is the
/// inverse's delay plus --io-delay samples of computation delay. With --frf (a CSV
/// from `sismo frf` or `sismo identify --frf-out`: freq_hz, h1_re, h1_im) the
/// multiplicative error Δ = H/P − 1 gives the margin; a design that fails is
/// refused with where it fails and the largest f_b that passes.
///
/// Example: sismo dob --model model.json --frf frf.csv --fb 30 --band-pass 0.5
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// The nominal model (JSON: fs, num, den).
    #[arg(long, value_name = "FILE.json")]
    model: PathBuf,
    /// Measured FRF of the actual plant (CSV with freq_hz, h1_re, h1_im).
    #[arg(long, value_name = "FILE.csv")]
    frf: Option<PathBuf>,
    /// Q bandwidth f_b in Hz.
    #[arg(long, value_name = "HZ")]
    fb: f64,
    /// Q damping ξ_b.
    #[arg(long, value_name = "X", default_value_t = 0.7)]
    xi: f64,
    /// Use a band-pass Q with this high-pass corner in Hz (below the test band).
    #[arg(long, value_name = "HZ")]
    band_pass: Option<f64>,
    /// The inverse used as F: zmetc, zpetc, npzi or preview.
    #[arg(long, value_name = "METHOD", default_value = "zmetc")]
    method: String,
    /// Preview of the inverse (as for `sismo inverse`).
    #[arg(long, value_name = "N")]
    preview: Option<usize>,
    /// Samples between reading y and applying u that the model does not contain.
    #[arg(long, value_name = "N", default_value_t = 1)]
    io_delay: usize,
    /// Bins of --frf whose coherence is below this are not used (Δ is unknown there).
    #[arg(long, value_name = "GAMMA2", default_value_t = 0.8)]
    min_coherence: f64,
    /// Override the delay q on u (default: inverse delay + io delay).
    #[arg(long, value_name = "N")]
    q_delay: Option<usize>,
    /// Write the design (Q, q, margins) as JSON.
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let model = read_plant(&a.model)?;
    let fs = model.domain.fs().unwrap_or(1.0);
    let q = match a.band_pass {
        None => QFilter::LowPass {
            fb_hz: a.fb,
            xi: a.xi,
        },
        Some(hp) => QFilter::BandPass {
            fb_hz: a.fb,
            xi: a.xi,
            hp_hz: hp,
        },
    };
    // Read the FRF first: a bad file is refused before any design work is reported.
    if !(0.0..=1.0).contains(&a.min_coherence) {
        return Err(user(format!(
            "--min-coherence must lie in [0, 1], got {}",
            a.min_coherence
        )));
    }
    let measured = a
        .frf
        .as_deref()
        .map(|p| read_coherent_frf(p, fs / 2.0, a.min_coherence))
        .transpose()?;
    let inv = build_inverse(&model, &a.method, a.preview)?;
    let d = DobDesign::new(
        &model,
        &inv,
        DobConfig {
            q,
            io_delay: a.io_delay,
            q_delay: a.q_delay,
        },
    )?;
    println!(
        "disturbance observer: Q {} f_b = {} Hz, ξ = {}{}, F = {} inverse, q = {} samples ({} of computation delay)",
        if a.band_pass.is_some() {
            "band-pass"
        } else {
            "low-pass"
        },
        a.fb,
        a.xi,
        a.band_pass
            .map(|h| format!(", high-pass {h} Hz"))
            .unwrap_or_default(),
        inv.method.name(),
        d.q_delay,
        a.io_delay
    );
    let (winding, min_rd, min_at) = d.nominal_loop();
    println!(
        "  nominal loop: min |1 + Q·M| = {min_rd:.3} at {min_at:.1} Hz, winding {winding} ({})",
        if d.nominally_stable() {
            "stable"
        } else {
            "UNSTABLE"
        }
    );
    if !d.nominally_stable() {
        return Err(user(
            "the nominal observer loop is unstable: lower --fb, or match --q-delay to the inverse's delay",
        ));
    }
    println!("  disturbance sensitivity |y/d_in| / |P|:");
    for f in [1.0, 5.0, 10.0, 20.0, 45.0] {
        if f >= fs / 2.0 {
            continue;
        }
        let r = d.nominal_responses(f);
        let p = model.eval(model.domain.point(f)).norm();
        println!(
            "    {f:>5.1} Hz  {:>+7.2} dB",
            20.0 * (r.from_input_disturbance.norm() / p).log10()
        );
    }
    let mut doc = json!({
        "fs": fs,
        "q_filter": {
            "kind": if a.band_pass.is_some() { "band-pass" } else { "low-pass" },
            "fb_hz": a.fb, "xi": a.xi, "hp_hz": a.band_pass,
            "num": sismo_core::poly::poly_from_roots(&d.q.zeros).iter().map(|v| v * d.q.gain).collect::<Vec<_>>(),
            "den": sismo_core::poly::poly_from_roots(&d.q.poles),
        },
        "inverse": inv.method.name(),
        "q_delay": d.q_delay,
        "io_delay": a.io_delay,
        "nominal_return_difference_min": min_rd,
        "nominal_return_difference_at_hz": min_at,
        "nominal_winding": winding,
        "nominally_stable": d.nominally_stable(),
    });
    if let Some((f, h)) = &measured {
        let rep = d.robust_stability(f, h)?;
        let lo = f.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = f.iter().copied().fold(0.0, f64::max);
        println!(
            "  robust stability against {} ({} bins with γ² ≥ {}, {lo:.1}–{hi:.1} Hz; Δ is unknown outside):",
            a.frf
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            f.len(),
            a.min_coherence
        );
        println!(
            "    ‖QΔ‖∞ = {:.3} at {:.1} Hz (eq. 24); exact small gain {:.3} at {:.1} Hz; margin {:.3}",
            rep.paper_norm,
            rep.paper_at_hz,
            rep.small_gain,
            rep.small_gain_at_hz,
            1.0 - rep.small_gain
        );
        doc["robust"] = json!({
            "frf_band_hz": [lo, hi], "bins": f.len(),
            "paper_norm": rep.paper_norm, "paper_at_hz": rep.paper_at_hz,
            "small_gain": rep.small_gain, "small_gain_at_hz": rep.small_gain_at_hz,
            "margin": 1.0 - rep.small_gain, "passes": rep.passes,
        });
        if !rep.passes {
            let best = d.largest_passing_fb(f, h)?;
            let hint = match best {
                Some(fb) => format!("the largest f_b that passes is {fb:.2} Hz"),
                None => "no f_b down to 0.2 Hz passes: re-identify the model".to_string(),
            };
            return Err(user(format!(
                "refused: the observer is not robustly stable against the measured FRF \
                 (small-gain {:.3} ≥ 1 at {:.1} Hz); {hint}",
                rep.small_gain, rep.small_gain_at_hz
            )));
        }
    }
    if let Some(out) = &a.out {
        write_text(out, &serde_json::to_string_pretty(&doc)?)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
