//! `sismo rig`: print, check and linearise rig files.

use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::plant::{linearise, merritt};
use sismo_lab::rig_file::{DEFAULT_RIG_TOML, load_rig};
use std::path::PathBuf;

/// Print the embedded default rig, or check a rig file and report its hydraulic
/// natural frequency ωh, damping ξh and valve gain Kv (numeric Jacobian of the twin
/// and Merritt's analytic model, eq. 4 of the paper).
///
/// Example: sismo rig --print-default > my-rig.toml; edit; sismo rig --rig my-rig.toml
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Print the embedded default rig file (TOML with comments) and exit.
    #[arg(long)]
    print_default: bool,
    /// Rig file to check [default: the embedded default rig].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Rod position of the operating point, m.
    #[arg(long, value_name = "M", default_value_t = 0.0)]
    position: f64,
}

pub fn run(a: Args) -> Result<()> {
    if a.print_default {
        print!("{DEFAULT_RIG_TOML}");
        return Ok(());
    }
    let p = load_rig(a.rig.as_deref())?;
    if a.position.is_nan() || a.position.abs() >= p.cylinder.half_stroke_m {
        return Err(user(format!(
            "--position {} lies outside the stroke ±{} m",
            a.position, p.cylinder.half_stroke_m
        )));
    }
    let m = merritt(&p, a.position)?;
    let l = linearise(&p, a.position, 0.0, false)?;
    let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
    println!(
        "rig {}: moving mass {:.0} kg, Ap {:.2} cm², supply {:.1} MPa",
        a.rig
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "embedded default".into()),
        p.moving_mass(),
        p.piston_area() * 1e4,
        p.hydraulics.supply_pa / 1e6
    );
    println!(
        "operating point x = {} m, spool at null, Coulomb friction left out:",
        a.position
    );
    println!(
        "  Merritt (eq. 4): ωh = 2π·{:.2} Hz, ξh = {:.4}, Kv = {:.4} (m/s) per unit opening",
        hz(m.omega_h),
        m.xi_h,
        m.kv
    );
    println!(
        "  twin Jacobian:   ωh = 2π·{:.2} Hz, ξh = {:.4}, Kv = {:.4} (m/s) per unit opening",
        hz(l.omega_h),
        l.xi_h,
        l.kv
    );
    println!("  eigenvalues of the Jacobian (1/s):");
    let mut ev = l.eigenvalues.clone();
    ev.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    // A root at the origin (the table's position, an integrator: TVC closes it)
    // has no damping ratio; anything slower than 0.01 rad/s (a period of ten
    // minutes) is that root, moved off zero by rounding.
    for e in ev.iter().filter(|e| e.im >= 0.0) {
        let w = e.norm();
        let zeta = if w > 1e-2 {
            format!("ζ {:.3}", -e.re / w)
        } else {
            "ζ –  (integrator: the table's position)".to_string()
        };
        println!(
            "    {:>12.2} {:+12.2}j   {:>8.2} Hz  {zeta}",
            e.re,
            e.im,
            hz(w),
        );
    }
    Ok(())
}
