//! TVC tuning from responses measured on the table (a rig whose physics Sismo does
//! not know).
//!
//! 1. Close a conservative displacement loop (`Kfd = initial_kfd`, no acceleration
//!    feedback, no feedforward) and hold the table at zero.
//! 2. Add a band-limited random dither (1 Hz to min(200 Hz, 0.4·fs)) to the valve
//!    command: a 5 s probe at 2 % RMS, then a 20 s test whose level is set from the
//!    probe so that the measured acceleration peaks near min(1 g, half the rig's
//!    acceleration limit) and the displacement stays within a quarter of the stroke
//!    (1–20 % RMS). Below about 1 % the table's friction and the valve's dead zone,
//!    not its linear dynamics, dominate the response (coherence < 0.7 at 40 Hz on
//!    the default twin at 0.5 %, 0.93 at 1 %).
//! 3. Estimate the plant per unit command with the dither as the instrument
//!    (`P = S_dy / S_du`, unbiased by the feedback of sensor noise): the measured
//!    acceleration and the measured displacement.
//! 4. Fit `P_a(s) = Kv·s·e^{−sτ} / (s²/ωh² + 2ξh·s/ωh + 1)` (log-magnitude and phase,
//!    Nelder–Mead: `sismo_core::ident::fit_servo_plant`) over the bins with
//!    coherence ≥ 0.6 between 1 Hz and
//!    min(150 Hz, 0.3·fs), and the displacement sensor's own lag τx with
//!    `P_x = Kv·e^{−sτx} / (s·(s²/ωh² + 2ξh·s/ωh + 1))`.
//! 5. Run the paper's automatic tuning ([`auto_tune_scaled`]) on the loop model built
//!    from the fitted responses ([`TvcLoopModel::from_responses`]).
//!
//! The delays τ and τx absorb the hold, the computation delay, the valve's lag and
//! the sensors' filters; above the fitted band the model is an extrapolation, which
//! the tuning's modulus margin (≥ 0.5) has to cover.

use crate::LabError;
use crate::design::{MeasuredPlant, TuningSummary};
use crate::settings::{DesignSettings, Tuned, segment_length};
use crate::table::Table;
use sismo_core::C64;
use sismo_core::control::tvc_tune::{
    TuneReport, TvcLoopModel, VELOCITY_CROSSOVER_HZ, auto_tune_scaled,
};
use sismo_core::control::{Tvc, TvcConfig, TvcGains};
use sismo_core::ident::fit_servo_plant;
use sismo_core::plant::Measurement;
use sismo_core::signal::{G, band_limited_noise, cosine_taper};
use sismo_core::spectral::{WelchConfig, WelchPlan};
use sismo_rt::controller::{Controller, Tick};
use std::f64::consts::PI;

/// The displacement loop holding the table at zero while a dither is added to its
/// valve command. [`Tick::shaped`] carries the dither actually injected (the
/// instrument of the estimate), scaled by the soft start / abort ramp.
struct DitherController<'a> {
    tvc: Tvc,
    dither: &'a [f64],
    scale: f64,
}

impl Controller for DitherController<'_> {
    fn lead(&self) -> usize {
        0
    }
    fn ticks(&self) -> usize {
        self.dither.len()
    }
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let d = self.scale * self.dither.get(k).copied().unwrap_or(0.0);
        let o = self.tvc.step(0.0, m.disp, m.accel);
        let u = (o.command + d).clamp(-1.0, 1.0);
        Tick {
            command: u,
            reference: 0.0,
            shaped: d,
            x_ref: o.x_ref,
            a_gen: o.a_gen,
            v_hat: o.v_hat,
            saturated: o.saturated || u.abs() >= 1.0,
        }
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.scale = scale;
    }
}

fn initial_loop(s: &DesignSettings, fs: f64) -> TvcConfig {
    TvcConfig {
        gains: TvcGains::displacement_loop(s.initial_kfd),
        gsig: s.gsig,
        velocity_crossover_hz: VELOCITY_CROSSOVER_HZ,
        fs,
    }
}

fn dither(fs: f64, seconds: f64, rms: f64, seed: u64) -> Result<Vec<f64>, LabError> {
    let n = (seconds * fs).round() as usize;
    let mut d = band_limited_noise(n, fs, 1.0, 200.0_f64.min(0.4 * fs), seed)
        .map_err(LabError::core("dither"))?;
    d.iter_mut().for_each(|v| *v *= rms);
    cosine_taper(&mut d, (0.5 * fs) as usize);
    Ok(d)
}

fn play_dither(
    table: &mut dyn Table,
    cfg: TvcConfig,
    d: &[f64],
    seed: u64,
    what: &str,
) -> Result<sismo_rt::offline::RunRecord, LabError> {
    let tvc = Tvc::new(cfg).map_err(|e| LabError::Settings(format!("initial loop: {e}")))?;
    let mut ctrl = DitherController {
        tvc,
        dither: d,
        scale: 1.0,
    };
    table.play(&mut ctrl, seed, what)
}

/// Step 1 on a rig: see the module docs.
pub fn tune_measured(table: &mut dyn Table, s: &DesignSettings) -> Result<Tuned, LabError> {
    let fs = table.fs();
    if !(s.initial_kfd.is_finite() && s.initial_kfd > 0.0) {
        return Err(LabError::Settings(format!(
            "the initial displacement gain must be positive, got {} 1/m",
            s.initial_kfd
        )));
    }
    let cfg0 = initial_loop(s, fs);
    let lim = table.limits();
    let probe_rms = 0.02;
    let probe = dither(fs, 5.0, probe_rms, s.seed.wrapping_add(300))?;
    let rec = play_dither(
        table,
        cfg0,
        &probe,
        s.seed.wrapping_add(301),
        "tuning probe",
    )?;
    let peak = |v: &[f64]| v.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let (pk_a, pk_x) = (peak(&rec.accel), peak(&rec.disp));
    let target_a = (1.0 * G).min(0.5 * lim.accel_m_s2);
    let mut k = if pk_a > 0.0 { target_a / pk_a } else { 1.0 };
    if pk_x > 0.0 {
        k = k.min(0.25 * lim.stroke_m / pk_x);
    }
    let rms = (probe_rms * k).clamp(0.01, 0.2);
    let test = dither(fs, 20.0, rms, s.seed.wrapping_add(302))?;
    let rec = play_dither(table, cfg0, &test, s.seed.wrapping_add(303), "tuning test")?;
    let nperseg = segment_length(fs, 20.0);
    let mut plan =
        WelchPlan::new(WelchConfig::new(fs, nperseg)).map_err(LabError::core("tuning FRF"))?;
    let mut est = |y: &[f64]| {
        plan.cross_spectra(&rec.shaped, y)
            .map(|c| c.frf(fs))
            .map_err(LabError::core("tuning FRF"))
    };
    let du = est(&rec.command)?;
    let da = est(&rec.accel)?;
    let dx = est(&rec.disp)?;
    let pa: Vec<C64> = da.h1.iter().zip(&du.h1).map(|(a, u)| a / u).collect();
    let px: Vec<C64> = dx.h1.iter().zip(&du.h1).map(|(x, u)| x / u).collect();
    let coh: Vec<f64> = da
        .coherence
        .iter()
        .zip(&du.coherence)
        .map(|(a, b)| a.min(*b))
        .collect();
    let (plant, rel) = fit_servo_plant(&da.freqs, &pa, &px, &coh, (1.0, 150.0_f64.min(0.3 * fs)))
        .map_err(|e| match e {
        sismo_core::Error::NoConvergence { .. } => {
            LabError::Internal(format!("the tuning test's plant fit: {e}"))
        }
        e => LabError::Refused(format!(
            "the tuning test: {e} (a larger initial Kfd or a quieter table)"
        )),
    })?;
    let model = TvcLoopModel::from_responses(fs, s.gsig, VELOCITY_CROSSOVER_HZ, |f| {
        Ok((
            plant.disp(f, plant.tau_x),
            plant.accel(f),
            plant.disp(f, plant.tau),
        ))
    })
    .map_err(LabError::core("loop model"))?;
    let report: TuneReport = auto_tune_scaled(&model, plant.wh, plant.xi, plant.kv, 0.5, 60.0)
        .map_err(|e| LabError::Refused(format!("tuning from measurements: {e}")))?;
    let config = TvcConfig {
        gains: report.gains,
        ..cfg0
    };
    let measured = MeasuredPlant {
        kv: plant.kv,
        fh_hz: plant.wh / (2.0 * PI),
        xi_h: plant.xi,
        delay_s: plant.tau,
        rms_rel_error: rel,
    };
    let summary =
        TuningSummary::from_report("measured", &report, Some(report.analytic), Some(measured));
    Ok(Tuned {
        config,
        report,
        summary,
    })
}
