//! `sismo design`: the paper's §4 procedure on a table, saved as a design file.

use crate::cli::args::{TrackArg, TuneArg, parse_gsig};
use crate::cli::error::{lab, user};
use crate::cli::link::{
    Backend, LinkArgs, RigSession, connect_udp, parse_io, parse_overruns, stop_flag,
};
use crate::cli::prepare::{design_on_twin, rig_description, step_printer};
use crate::reference_io::G;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::control::{GeneratorInverseSpec, QFilter};
use sismo_lab::controllers::available;
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignSettings, design};
use sismo_lab::rig_file::load_rig;
use sismo_rt::safety::OverrunPolicy;
use std::path::PathBuf;

/// Design every controller for a table and save it as a design file.
///
/// Runs the founding paper's §4 on the table it is given: tune three-variable
/// control (on the twin from its linearised model; on a rig from responses measured
/// on it, with a conservative displacement loop and a valve dither), run the
/// identification test through the same loop that later runs the tests (random,
/// 2–100 Hz), estimate H1 and fit a (6,6) model (and a (3,6) model with a delay),
/// design every stable inverse (zmetc, zpetc, npzi, preview) and the disturbance
/// observers with their robust margin against the measured FRF.
///
/// The design file (JSON, documented in the sismo-lab crate's `design` module)
/// holds everything a controller needs; `sismo run`, `sismo rt` and the
/// experiment replay it:
///
///   sismo design --out design.json
///   sismo run --design design.json --controller proposed --reference elcentro --time-scale 0.5 --out runs/p
///   sismo rt --design design.json --controller ffinv-zpetc --io udp://192.0.2.10:47000 --reference elcentro --out runs/rig
///
/// Over UDP every test runs in real time on the rig (the identification takes
/// --ident-duration seconds, with a progress line); the rig file then supplies only
/// the table's limits and sensor ranges.
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The table: twin (the digital twin, offline) or udp://HOST:PORT (a rig, or
    /// `sismo twin --listen`, in real time).
    #[arg(long, value_name = "SCHEME", default_value = "twin")]
    pub io: String,
    /// Rig file [default: the embedded twin of the paper's table]. Over UDP only its
    /// limits and sensor ranges are used.
    #[arg(long, value_name = "FILE.toml")]
    pub rig: Option<PathBuf>,
    /// Seed of the identification excitation (and of the twin's noise during it).
    #[arg(long, default_value_t = sismo_lab::settings::defaults::SEED)]
    pub seed: u64,
    /// Length of the identification test, s.
    #[arg(long, value_name = "S", default_value_t = sismo_lab::settings::defaults::IDENT_DURATION_S)]
    pub ident_duration: f64,
    /// Peak of the identification test, g.
    #[arg(long, value_name = "G", default_value_t = sismo_lab::settings::defaults::IDENT_PEAK_G)]
    pub ident_peak: f64,
    /// TVC reference generator: damped, paper or VG,DG (see `sismo run --help`).
    #[arg(long, value_name = "KIND", default_value = "damped")]
    pub gsig: String,
    /// TVC gains on the twin: auto (the paper's procedure on the linearised twin) or
    /// analytic (eq. 6–7).
    #[arg(long, value_name = "MODE", value_enum, default_value_t = TuneArg::Auto)]
    pub tvc: TuneArg,
    /// Tune TVC from measured responses even on the twin (a rig always is).
    #[arg(long)]
    pub measured_tuning: bool,
    /// Bandwidth f_b of the observer's Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = sismo_lab::settings::defaults::Q_FB_HZ)]
    pub fb: f64,
    /// High-pass corner of the observer's band-pass Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = sismo_lab::settings::defaults::Q_HP_HZ)]
    pub hp: f64,
    /// Corner of the regularised generator inverse that follows the feedforwards
    /// beyond the paper's (ffinv-zpetc, ffinv-npzi, ffinv-preview, precision), Hz:
    /// below it the drive stops restoring the reference's long-period motion. Lower
    /// tracks records' low frequencies better and needs more stroke.
    #[arg(long, value_name = "HZ", default_value_t = 0.1)]
    pub generator_corner: f64,
    /// Length of each validation run that picks precision's feedforward, s (0: none,
    /// and precision is not offered).
    #[arg(long, value_name = "S", default_value_t = sismo_lab::settings::defaults::VALIDATION_DURATION_S)]
    pub validation_duration: f64,
    /// Band of the identification test, Hz: LO,HI. Cover the band of the references
    /// you will play (the fit and every inverse are only as good as the identified
    /// band; below LO the model extrapolates). HI is capped at 0.45·fs.
    #[arg(long, value_name = "LO,HI", default_value = "2,100")]
    pub ident_band: String,
    /// What precision makes follow the reference: auto (the design plays precision
    /// at 1, ¾ and ½ of the sensing path and keeps the share whose larger index —
    /// measured, or the platform's estimated through the inverse path — is lowest),
    /// platform (its feedforward is fed
    /// the reference through the rig file's sensing path: anti-alias filter, and the
    /// rod–platform joint when the accelerometer is on the rod) or sensor (the
    /// measured acceleration follows it; the platform then leads and overshoots) or
    /// balanced (fed through the square root of the path: platform and sensor each
    /// off by about half the path's difference).
    #[arg(long, value_name = "WHAT", value_enum, default_value_t = TrackArg::Auto)]
    pub track: TrackArg,
    /// Length of the friction test, s: slow 1 Hz sines at five velocity amplitudes
    /// through the TVC, fitted to Coulomb, Stribeck and viscous friction from the
    /// chamber pressures (a table without pressure transducers skips it). 0 skips it;
    /// precision then runs without friction compensation.
    #[arg(long, value_name = "S", default_value_t = sismo_lab::settings::defaults::FRICTION_DURATION_S)]
    pub friction_duration: f64,
    /// Over UDP: ask for SCHED_FIFO, locked memory and a pinned CPU.
    #[arg(long)]
    pub realtime: bool,
    /// Over UDP: what a loop overrun (a tick that misses its period) does: abort, as a real
    /// table needs, or record (count it in the summary and go on), only for a twin,
    /// which steps once per command whatever the clock says.
    #[arg(long, value_name = "POLICY", default_value = "abort", value_parser = parse_overruns)]
    pub overruns: OverrunPolicy,
    #[command(flatten)]
    pub wait: crate::cli::link::WaitArgs,
    /// Live view of every run on the rig (only with --io udp://…; see `sismo rt
    /// --help`).
    #[command(flatten)]
    pub dashboard: crate::cli::link::DashboardArgs,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Where to write the design.
    #[arg(long, value_name = "FILE.json", default_value = "design.json")]
    pub out: PathBuf,
}

/// Settings from the command line.
pub fn settings(a: &Args) -> Result<DesignSettings> {
    if !(a.ident_peak.is_finite() && a.ident_peak > 0.0 && a.ident_peak <= 5.0) {
        return Err(user(format!(
            "--ident-peak must lie in (0, 5] g, got {}",
            a.ident_peak
        )));
    }
    if !(a.ident_duration.is_finite() && (10.0..=3600.0).contains(&a.ident_duration)) {
        return Err(user(format!(
            "--ident-duration must lie in [10, 3600] s, got {}",
            a.ident_duration
        )));
    }
    if !(a.generator_corner.is_finite() && a.generator_corner > 0.0 && a.generator_corner <= 5.0) {
        return Err(user(format!(
            "--generator-corner must lie in (0, 5] Hz (0.05–0.3 Hz is usual), got {}",
            a.generator_corner
        )));
    }
    let gi = GeneratorInverseSpec {
        corner_hz: a.generator_corner,
        ..GeneratorInverseSpec::default()
    };
    if !(a.validation_duration.is_finite() && (0.0..=600.0).contains(&a.validation_duration)) {
        return Err(user(format!(
            "--validation-duration must lie in [0, 600] s, got {}",
            a.validation_duration
        )));
    }
    if !(a.friction_duration.is_finite()
        && (a.friction_duration == 0.0 || (10.0..=600.0).contains(&a.friction_duration)))
    {
        return Err(user(format!(
            "--friction-duration must be 0 (no friction test) or lie in [10, 600] s, got {}",
            a.friction_duration
        )));
    }
    let (lo, hi): (f64, f64) = crate::cli::args::parse_pair(
        "--ident-band",
        &a.ident_band,
        "LO,HI in Hz, for example 1,100",
    )?;
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.1 && hi > 2.0 * lo && hi <= 1e5) {
        return Err(user(format!(
            "--ident-band needs 0.1 ≤ LO and HI > 2·LO (Hz), got {lo},{hi}"
        )));
    }
    Ok(DesignSettings {
        seed: a.seed,
        ident_band_hz: (lo, hi),
        track: a.track.into(),
        friction_duration_s: a.friction_duration,
        generator_inverse: gi,
        validation_duration_s: a.validation_duration,
        gsig: parse_gsig(&a.gsig)?,
        tune: a.tvc.into(),
        ident_duration_s: a.ident_duration,
        ident_peak_m_s2: a.ident_peak * G,
        q: QFilter::BandPass {
            fb_hz: a.fb,
            xi: sismo_lab::settings::defaults::Q_XI,
            hp_hz: a.hp,
        },
        measured_tuning: a.measured_tuning,
        ..DesignSettings::default()
    })
}

/// Prints what a design holds, in a few lines.
pub fn print_design(d: &Design) {
    let g = &d.tvc.gains;
    println!(
        "TVC ({}): Kfd {:.1} 1/m, Kfa {:.5} s²/m, Krv {:.5} s, Kra {:.3e} s²; modulus margin {:.2}",
        d.tvc.tuning.method, g.kfd, g.kfa, g.krv, g.kra, d.tvc.tuning.modulus_margin
    );
    println!(
        "identified (6,6): FRF error {:.2} % rms over {:.0}–{:.0} Hz, {} averages",
        100.0 * d.model.rms_rel_error,
        d.model.band_used_hz[0],
        d.model.band_used_hz[1],
        d.identification.averages
    );
    for o in &d.observers {
        println!(
            "observer on {}: f_b {:.1} Hz, small gain {:.3} → {}",
            o.inverse,
            o.q.fb_hz(),
            o.small_gain,
            if o.passes {
                "robustly stable"
            } else {
                "refused"
            }
        );
    }
    for n in &d.notes {
        println!("note: {n}");
    }
    println!(
        "controllers: {}",
        available(d)
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
}

pub fn run(a: Args) -> Result<()> {
    let s = settings(&a)?;
    let backend = parse_io(&a.io)?;
    a.dashboard.only_on_a_rig(&backend)?;
    a.link.only_on_a_rig(&backend)?;
    let params = load_rig(a.rig.as_deref())?;
    if let Some(dir) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| user(format!("cannot create {}: {e}", dir.display())))?;
    }
    let outcome = match backend {
        Backend::Twin => design_on_twin(&params, &rig_description(a.rig.as_deref()), &s)?,
        Backend::Udp(addr) => {
            let mut io = connect_udp(addr, None, &format!("--io {}", a.io), &a.link)?;
            eprintln!(
                "designing on the rig at {addr} ({} Hz) in real time: about {:.0} s of tests",
                sismo_rt::io::Io::fs(&io),
                a.ident_duration + 30.0
            );
            let rig = RigSession {
                params: &params,
                io_name: &a.io,
                realtime: a.realtime,
                overruns: a.overruns,
                wait: a.wait,
            };
            let stop = stop_flag()?;
            let mut view = a
                .dashboard
                .open(&stop, &format!("sismo design · {}", a.io))?;
            let result = rig.run(&mut io, stop, view.as_mut(), |t| {
                design(t, &s, &mut step_printer()).map_err(lab)
            });
            if let Some(v) = &view {
                v.finish();
            }
            result?
        }
    };
    outcome.design.save(&a.out).map_err(lab)?;
    print_design(&outcome.design);
    println!("wrote {}", a.out.display());
    Ok(())
}
