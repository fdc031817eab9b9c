//! Drive iteration (time waveform replication): play, measure, correct the drive
//! with an inverse of the measured frequency response, play again.
//!
//! What is iterated is the motion `v` asked of a controller of a design: its drive
//! (the sequence its feedforward is fed, `controllers::build_driven`) is the
//! controller's own for `v` ([`crate::controllers::initial_drive`]: `precision`'s
//! sensing-path and friction-corrected sequence, `v` itself for every other
//! controller), so a friction compensation follows the corrected motion. Iteration
//! 0 asks for the reference; the run is always judged against the reference.
//!
//! ## The learning law
//!
//! ```text
//! v_{k+1} = v_k + IFFT( g(f) · E_k(f) / T̂_k(f) ),   E_k = FFT(t − y_k)
//! ```
//!
//! * `t` is what the sensor must read: the reference through the design's sensing
//!   path when the design tracks the platform (so the platform, not the sensor,
//!   converges), the reference itself otherwise.
//! * `T̂_k` is the FRF from the motion asked to the measured acceleration, H1 over
//!   the iterations' own pairs, their cross-spectra pooled (Welch, Hann, 50 %
//!   overlap); where it is not coherent the design's model `P·C` stands in, inside
//!   the identified band.
//! * `g(f)` is the gain per frequency of [`crate::learning`]: the share of the
//!   error that repeats from run to run and that the response is certain enough to
//!   remove, `G·(1 − Δ)·R/((1 − Δ)²·R + σ²)`, with its convergence condition
//!   (Δ < 1) and the next index predicted before the drive is played. Inside the
//!   learning band only: the reference's own band (0.5 %–99.5 % of its power)
//!   widened by half an octave each side, below 0.4·fs, up to the identification
//!   band's top for a controller whose tracking function the design models, and
//!   below 0.7 × the joint's frequency when the platform is aimed at with the
//!   accelerometer on the rod (`SensingPath::observable_below_hz`).
//!
//! ## Safety
//!
//! Each new drive is checked before it is played: its motion through the generator
//! the controller makes the TVC track, against the rig's stroke, velocity and
//! acceleration limits. A corrected drive is fitted into [`LEARNT_LIMIT_SHARE`]
//! (95 %) of each limit, or the first drive's own peak where that is higher (near
//! its end of stroke a cylinder's oil column stiffens and the table no longer
//! answers as measured): a correction that does not fit is scaled by ½, ¼ … 1/16
//! until it does; when none fits, the drive is not played, the iteration stops
//! with the best drive so far and says which limit.
//! After a run worse than the best, the next motion is half way back toward the
//! best one and the gain is halved (two full-level runs in a row no better than
//! the best end the iteration, by the stop rule below); a
//! run worse than [`DIVERGED`] × the best ends it at once with the best drive kept.
//! Optional level scheduling starts at a fraction of the level (`start_level`) and
//! doubles it each iteration up to 1; only full-level runs compete for the best
//! drive.
//!
//! ## Judged on what the sensor should read
//!
//! Every decision (best, divergence, no improvement, an RMS target) uses the RMS
//! index of the measured acceleration against `t` — the reference through the
//! sensing path when the platform is tracked — which a lab can compute; the index
//! against the reference itself is reported beside it.
//!
//! ## Stop rules
//!
//! The target (RMS index, or `srs_within_10pct` / `psd_within_3db` at or above a
//! fraction), the maximum count, or no improvement (the index not 1 % better than
//! the best for two full-level iterations in a row).

use crate::LabError;
use crate::controllers::{ControllerKind, build_driven, commanded_generator, initial_drive};
use crate::design::{Design, Track};
pub use crate::learning::{BandGain, Limiter, ModelTracking, PooledFrf, hz_band, octave_edges};
use crate::learning::{Fit, LawInputs, plan_step};
use crate::summary::{RunSummary, summarise};
use crate::table::Table;
use sismo_core::control::{Limit, preview_limits};
use sismo_core::metrics::{reference_band, rms_index, rms_index_by_band};
use sismo_rt::offline::RunRecord;

/// What the iteration aims for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// RMS index (eq. 27, measured) at or below this fraction.
    RmsIndex(f64),
    /// `srs_within_10pct` at or above this fraction.
    Srs(f64),
    /// `psd_within_3db` at or above this fraction.
    Psd(f64),
}

impl Target {
    fn reached(&self, s: &RunSummary, sensed: f64) -> bool {
        match *self {
            Target::RmsIndex(v) => sensed <= v,
            Target::Srs(v) => s.metrics.srs_within_10pct.is_some_and(|x| x >= v),
            Target::Psd(v) => s.metrics.psd_within_3db.is_some_and(|x| x >= v),
        }
    }

    /// In words.
    pub fn describe(&self) -> String {
        match *self {
            Target::RmsIndex(v) => format!("RMS index ≤ {:.2} %", 100.0 * v),
            Target::Srs(v) => format!("srs_within_10pct ≥ {v:.3}"),
            Target::Psd(v) => format!("psd_within_3db ≥ {v:.3}"),
        }
    }
}

/// Settings of [`iterate`].
#[derive(Debug, Clone, PartialEq)]
pub struct IterateSettings {
    /// Most iterations after the first run (the first run is iteration 0).
    pub iterations: usize,
    /// Stop once reached.
    pub target: Option<Target>,
    /// Learning gain G (γ_k = G/(k + 1)), in (0, 1.5].
    pub gain: f64,
    /// Level of the first run as a fraction of the reference (doubled each
    /// iteration up to 1); 1 plays every run at full level.
    pub start_level: f64,
    /// Seed of the twin's sensor noise for iteration 0 (iteration k adds k); a rig
    /// ignores it.
    pub noise_seed: u64,
    /// Length of the still test that measures the sensor noise for the noise
    /// floor, s (0: none).
    pub still_s: f64,
}

impl Default for IterateSettings {
    fn default() -> Self {
        IterateSettings {
            iterations: 3,
            target: None,
            gain: 1.0,
            start_level: 1.0,
            noise_seed: crate::settings::defaults::NOISE_SEED,
            still_s: 2.0,
        }
    }
}

impl IterateSettings {
    /// Refuses a gain outside (0, 1.5], a start level outside (0, 1] and more
    /// than 50 iterations.
    pub fn validate(&self) -> Result<(), LabError> {
        let setting = |name: &'static str, allowed: &str, value: String| LabError::Setting {
            name,
            allowed: allowed.into(),
            value,
        };
        if !(self.gain.is_finite() && self.gain > 0.0 && self.gain <= 1.5) {
            return Err(setting("gain", "(0, 1.5]", self.gain.to_string()));
        }
        if !(self.start_level.is_finite() && self.start_level > 0.0 && self.start_level <= 1.0) {
            return Err(setting(
                "start_level",
                "(0, 1]",
                self.start_level.to_string(),
            ));
        }
        if self.iterations > 50 {
            return Err(setting("iterations", "0–50", self.iterations.to_string()));
        }
        Ok(())
    }
}

/// One played iteration.
#[derive(Debug, Clone)]
pub struct Iteration {
    /// 0 for the first run.
    pub iteration: usize,
    /// Level it was played at (fraction of the reference).
    pub level: f64,
    /// Learning gain applied after it.
    pub gain: f64,
    /// RMS index of the measured acceleration against what the sensor must read
    /// (the reference through the sensing path when the platform is tracked; the
    /// reference itself otherwise): what the iteration is judged on.
    pub rms_index_sensed: f64,
    /// The sensed index the learning law predicted for it before it was played
    /// (a correction's run at full level after a full-level one).
    pub predicted_rms_index_sensed: Option<f64>,
    /// How its motion was made.
    pub step: Step,
    /// The correction planned from it, when one was.
    pub correction: Option<Correction>,
    /// Its figures (against the reference at its level).
    pub summary: RunSummary,
    /// Where its error lies in frequency (`None` for a non-finite run).
    pub residual: Option<Residual>,
    /// Its record.
    pub record: RunRecord,
}

/// How an iteration's motion was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    /// The reference itself (iteration 0).
    First,
    /// The last run's motion plus a correction planned by the learning law.
    Correction,
    /// Half way back from a worse run toward the best drive.
    Halved,
}

/// The correction planned from a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Correction {
    /// Gain applied (G, halved after each worse run, times `scale`).
    pub gain: f64,
    /// Share of the planned step played (below 1 to fit the rig's limits).
    pub scale: f64,
    /// Below this the step was left out to fit the rig's stroke, Hz (0: nothing).
    pub low_cut_hz: f64,
    /// Gain per octave and why it was held back.
    pub bands: Vec<BandGain>,
    /// The next run's sensed index, predicted before it was played.
    pub predicted_rms_index_sensed: Option<f64>,
}

impl Correction {
    /// How much of the planned step was played.
    pub fn fit(&self) -> Fit {
        Fit {
            scale: self.scale,
            low_cut_hz: self.low_cut_hz,
        }
    }
}

/// One band of an error budget: the RMS index restricted to `[lo_hz, hi_hz)`,
/// as a fraction of the whole target's RMS (the squares of a budget's bands add up
/// to the square of the whole index).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BandShare {
    /// Lower edge, Hz.
    pub lo_hz: f64,
    /// Upper edge, Hz.
    pub hi_hz: f64,
    /// Measured acceleration against what the sensor must read.
    pub sensed: f64,
    /// The platform against the reference, where the truth is known (the twin).
    #[serde(rename = "true")]
    pub truth: Option<f64>,
}

/// Where a run's error lies: below, inside and above the learning band (what
/// an iteration can correct is inside), and octave by octave.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Residual {
    /// Below the learning band.
    pub below: BandShare,
    /// Inside the learning band: what the iterations correct.
    pub learned: BandShare,
    /// Above the learning band, up to fs/2: out of reach of a correction learnt
    /// inside it (on the default twin, friction's stick–slip at every reversal).
    pub above: BandShare,
    /// Octaves 0–1, 1–2, 2–4 … Hz, the last ending at fs/2.
    pub octaves: Vec<BandShare>,
}

/// The error budget of a run: `y` (measured) against `target` (what the sensor
/// must read), and `truth` (the platform, where known) against `reference`, split
/// at the learning band `band` and by octave. `None` when an index is undefined.
pub fn residual(
    target: &[f64],
    y: &[f64],
    reference: &[f64],
    truth: Option<&[f64]>,
    fs: f64,
    band: (f64, f64),
) -> Option<Residual> {
    let nyq = 0.5 * fs;
    let split = |edges: &[f64]| -> Option<Vec<BandShare>> {
        let sensed = rms_index_by_band(target, y, fs, edges)?;
        let truth = match truth {
            Some(t) => Some(rms_index_by_band(reference, t, fs, edges)?),
            None => None,
        };
        Some(
            edges
                .windows(2)
                .enumerate()
                .map(|(i, w)| BandShare {
                    lo_hz: w[0],
                    hi_hz: w[1],
                    sensed: sensed[i],
                    truth: truth.as_ref().map(|t| t[i]),
                })
                .collect(),
        )
    };
    let (lo, hi) = (band.0.clamp(0.0, nyq), band.1.clamp(0.0, nyq));
    // Empty outer bands (a band from 0 or up to fs/2) are kept, at zero.
    let mut edges = vec![0.0];
    if lo > 0.0 {
        edges.push(lo);
    }
    if hi > edges[edges.len() - 1] {
        edges.push(hi);
    }
    if nyq > edges[edges.len() - 1] {
        edges.push(nyq);
    }
    let parts = split(&edges)?;
    let zero = |lo_hz: f64, hi_hz: f64| BandShare {
        lo_hz,
        hi_hz,
        sensed: 0.0,
        truth: truth.map(|_| 0.0),
    };
    let mut it = parts.into_iter();
    let below = if lo > 0.0 { it.next()? } else { zero(0.0, 0.0) };
    let learned = it.next()?;
    let above = it.next().unwrap_or(zero(hi, hi));
    Some(Residual {
        below,
        learned,
        above,
        octaves: split(&octave_edges(fs))?,
    })
}

/// The measured index a perfect table would score with this sensor, and how it
/// was measured.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NoiseFloor {
    /// The floor, fraction: √(sensing² + noise²).
    pub noise_floor: f64,
    /// The sensing path's part: the index of the reference through the path (0
    /// when the sensor is tracked).
    pub sensing: f64,
    /// The sensor noise's part: its RMS over the reference's RMS.
    pub noise: f64,
    /// The measured acceleration's RMS on the still test, m/s² (0 without one).
    pub still_rms_m_s2: f64,
    /// Length of the still test, s.
    pub still_s: f64,
}

/// The result of [`iterate`].
#[derive(Debug, Clone)]
pub struct IterateOutcome {
    /// Every played iteration, in order.
    pub iterations: Vec<Iteration>,
    /// Index in `iterations` of the best full-level run.
    pub best: usize,
    /// The motion asked of the controller on the best run (full level), m/s² per tick.
    pub motion: Vec<f64>,
    /// The best drive (full level): what the controller's feedforward was fed, m/s²
    /// per tick.
    pub drive: Vec<f64>,
    /// Why it stopped.
    pub stop: String,
    /// What a perfect table would measure.
    pub floor: NoiseFloor,
    /// The learning band, Hz.
    pub learning_band_hz: (f64, f64),
}

/// The best full-level run so far: its index in the iterations, its sensed index,
/// and its (motion, drive).
type Best = (usize, f64, (Vec<f64>, Vec<f64>));

/// The learning band's edges for a reference: its own band (0.5 %–99.5 % of its
/// power) widened by half an octave each side, within [0.2 Hz, 0.4·fs].
pub fn learning_band(reference: &[f64], fs: f64) -> (f64, f64) {
    let (lo, hi) = reference_band(reference, fs).unwrap_or((0.5, 0.4 * fs));
    (
        (lo / std::f64::consts::SQRT_2).max(0.2),
        (hi * std::f64::consts::SQRT_2).min(0.4 * fs),
    )
}

/// Measures the noise floor: a still test (the controller on a zero reference) for
/// the sensor noise, and the sensing path's own index on the reference.
/// What an iteration makes the sensor read: the reference through the whole sensing
/// path (so the platform converges on the reference) unless the design tracks the
/// sensor. A feedforward balances platform and sensor because it leaves a residual
/// on both (`Track::Balanced`, `Track::Auto`); an iteration can remove the residual,
/// so it aims at the platform.
pub fn iteration_target(design: &Design, reference: &[f64]) -> Vec<f64> {
    if design.sensing.track == Track::Sensor {
        reference.to_vec()
    } else {
        design.sensing.path.sensor_target(reference, design.fs)
    }
}

fn noise_floor(
    table: &mut dyn Table,
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
    s: &IterateSettings,
) -> Result<(NoiseFloor, Vec<f64>), LabError> {
    let fs = design.fs;
    let sensing = if design.sensing.track == Track::Sensor {
        0.0
    } else {
        let t = iteration_target(design, reference);
        rms_index(reference, &t).unwrap_or(0.0)
    };
    let r_rms =
        (reference.iter().map(|v| v * v).sum::<f64>() / reference.len().max(1) as f64).sqrt();
    let mut still_rms = 0.0;
    let mut still = Vec::new();
    if s.still_s > 0.0 {
        let zero = vec![0.0; (s.still_s * fs).round().max(1.0) as usize];
        let mut ctrl = build_driven(design, kind, &zero, Some(zero.clone()))?;
        let rec = table.play(ctrl.as_mut(), s.noise_seed.wrapping_add(1000), "still test")?;
        let y = &rec.accel[rec.lead.min(rec.accel.len())..];
        // The first half second lets the loop settle.
        let y = &y[((0.5 * fs) as usize).min(y.len())..];
        if !y.is_empty() {
            let m = y.iter().sum::<f64>() / y.len() as f64;
            still_rms = (y.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / y.len() as f64).sqrt();
            still = y.iter().map(|v| v - m).collect();
        }
    }
    let noise = if r_rms > 0.0 { still_rms / r_rms } else { 0.0 };
    Ok((
        NoiseFloor {
            noise_floor: (sensing * sensing + noise * noise).sqrt(),
            sensing,
            noise,
            still_rms_m_s2: still_rms,
            still_s: s.still_s,
        },
        still,
    ))
}

/// Why full-level runs got worse than the one before, a sentence each: the
/// octave whose sensed error rose most, what the correction that made the run did
/// there (its gain and what held it), and what followed (a step half way back, or
/// the best drive kept). Empty when no run got worse.
pub fn why_worse(o: &IterateOutcome) -> Vec<String> {
    let its = &o.iterations;
    let mut out = Vec::new();
    for k in 1..its.len() {
        let (prev, it) = (&its[k - 1], &its[k]);
        if prev.level < 1.0 || it.level < 1.0 || it.rms_index_sensed <= prev.rms_index_sensed {
            continue;
        }
        let (Some(rp), Some(ri)) = (&prev.residual, &it.residual) else {
            continue;
        };
        // The octave whose share of the index rose most (in squares, which add up).
        let Some((i, _)) = rp
            .octaves
            .iter()
            .zip(&ri.octaves)
            .map(|(a, b)| b.sensed * b.sensed - a.sensed * a.sensed)
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        let (a, b) = (&rp.octaves[i], &ri.octaves[i]);
        let band = hz_band(a.lo_hz, a.hi_hz);
        let what = match (it.step, prev.correction.as_ref()) {
            (Step::Correction, Some(c)) => {
                let g = c
                    .bands
                    .iter()
                    .find(|g| g.lo_hz == a.lo_hz && g.hi_hz == a.hi_hz);
                match g {
                    Some(g) => format!(
                        "where the correction after iteration {} used a gain of {:.2}: {}",
                        prev.iteration,
                        g.gain,
                        match g.limited_by {
                            None => "the full gain, and the table answered there other than its measured response predicted (a nonlinearity, or an error that did not repeat)".to_string(),
                            Some(l) => format!("held back ({}) because {}", l.name(), reason(l)),
                        }
                    ),
                    None => "which the correction did not reach".to_string(),
                }
            }
            (Step::Halved, _) => {
                "after a step half way back toward the best drive, which did not recover it"
                    .to_string()
            }
            _ => String::new(),
        };
        let next = match its.get(k + 1) {
            Some(n) if n.step == Step::Halved => {
                "the next run stepped half way back toward the best drive, with half the gain"
                    .to_string()
            }
            Some(_) => "the next correction started from it".to_string(),
            None => format!(
                "the best drive (iteration {}) is the one kept",
                its[o.best].iteration
            ),
        };
        out.push(format!(
            "Iteration {} was worse than iteration {} ({:.2} % against {:.2} %{}): most of the rise was in {band} ({:.2} → {:.2} %), {what}; {next}.",
            it.iteration,
            prev.iteration,
            100.0 * it.rms_index_sensed,
            100.0 * prev.rms_index_sensed,
            it.predicted_rms_index_sensed
                .map(|p| format!(", {:.2} % predicted", 100.0 * p))
                .unwrap_or_default(),
            100.0 * a.sensed,
            100.0 * b.sensed,
        ));
    }
    out
}

/// What a limiter means, for a sentence.
fn reason(l: Limiter) -> &'static str {
    match l {
        Limiter::Band => "it lies outside the learning band",
        Limiter::Coherence => "the error there did not repeat from run to run",
        Limiter::ModelError => "the table's response there was too uncertain",
        Limiter::Limits => "the step was scaled to keep the drive inside the rig's limits",
        Limiter::Noise => "the error there is the sensor's own noise",
    }
}

/// The peaks a drive asks of the table through the generator `kind` makes the
/// TVC track, against `lim`.
fn preview(
    design: &Design,
    kind: ControllerKind,
    drive: &[f64],
    lim: &sismo_core::plant::LimitParams,
) -> Result<sismo_core::control::LimitsPreview, LabError> {
    let g = commanded_generator(design.tvc.gsig, design.generator_inverse, kind);
    preview_limits(
        drive,
        design.fs,
        g,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .map_err(|e| LabError::Refused(format!("drive: {e}")))
}

/// Checks a drive against the rig's limits through the generator `kind` makes the
/// TVC track; `Err` with the limit and the scale that would fit.
pub fn check_drive(
    design: &Design,
    kind: ControllerKind,
    drive: &[f64],
    lim: &sismo_core::plant::LimitParams,
) -> Result<(), LabError> {
    let pv = preview(design, kind, drive, lim)?;
    if pv.fits() {
        Ok(())
    } else {
        Err(LabError::Refused(format!(
            "the drive exceeds the rig's {} limit (needs {:.1} mm, {:.3} m/s, {:.3} m/s²); a drive scaled by {:.3} would fit",
            pv.binding,
            pv.peak_disp_m * 1e3,
            pv.peak_vel_m_s,
            pv.peak_accel_m_s2,
            pv.scale_to_fit
        )))
    }
}

/// The share of each of the rig's limits a learnt drive may use, unless the
/// reference's own drive already needs more (then as much as it needs): near its
/// end of stroke a cylinder's oil column stiffens and the table no longer
/// answers as the iterations measured it (docs/drive-iteration.md, the fling).
pub const LEARNT_LIMIT_SHARE: f64 = 0.95;

/// The limits every corrected drive is fitted into: [`LEARNT_LIMIT_SHARE`] of the
/// rig's, or the first drive's own peaks where those are higher.
pub fn learning_limits(
    design: &Design,
    kind: ControllerKind,
    first_drive: &[f64],
    lim: &sismo_core::plant::LimitParams,
) -> Result<sismo_core::plant::LimitParams, LabError> {
    let pv = preview(design, kind, first_drive, lim)?;
    let share = |limit: f64, need: f64| (LEARNT_LIMIT_SHARE * limit).max(need).min(limit);
    Ok(sismo_core::plant::LimitParams {
        stroke_m: share(lim.stroke_m, pv.peak_disp_m),
        velocity_m_per_s: share(lim.velocity_m_per_s, pv.peak_vel_m_s),
        accel_m_s2: share(lim.accel_m_s2, pv.peak_accel_m_s2),
    })
}

/// Iterates `kind` of `design` on `reference` (m/s² per tick) on `table`: see the
/// module docs. `progress` is told each iteration's result.
pub fn iterate(
    table: &mut dyn Table,
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
    s: &IterateSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<IterateOutcome, LabError> {
    iterate_from(table, design, kind, reference, s, None, progress)
}

/// [`iterate`] with iteration 0 already played: `first` is `kind`'s own run on
/// `reference` at full level with the sensors' noise seeded `s.noise_seed` on
/// this table (what [`crate::procedure::run_controller`] plays), so it is not
/// played again. Refused when `s.start_level` is below 1 (iteration 0 is then a
/// run at a lower level).
pub fn iterate_from(
    table: &mut dyn Table,
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
    s: &IterateSettings,
    mut first: Option<RunRecord>,
    progress: &mut dyn FnMut(&str),
) -> Result<IterateOutcome, LabError> {
    if first.is_some() && s.start_level < 1.0 {
        return Err(LabError::Internal(
            "iteration 0 was played at full level but the iteration starts lower".into(),
        ));
    }
    let fs = table.fs();
    if (fs - design.fs).abs() > 1e-9 * fs {
        return Err(LabError::Refused(format!(
            "the design is for {} Hz but the table runs at {fs} Hz; redo the design on this table",
            design.fs
        )));
    }
    s.validate()?;
    let n = reference.len();
    if n < (2.0 * fs) as usize {
        return Err(LabError::Settings(format!(
            "the reference is {:.2} s long; drive iteration needs at least 2 s to estimate the table's response",
            n as f64 / fs
        )));
    }
    let lim = table.limits();
    let target: Vec<f64> = iteration_target(design, reference);
    let model = ModelTracking::of(design, kind)?;
    let band = match &model {
        // Learn over the identified band too: friction's harmonics above the
        // reference's band are errors the model lets the drive reach.
        Some(m) => {
            let b = learning_band(reference, fs);
            (b.0, b.1.max(m.band.1.min(0.4 * fs)))
        }
        None => learning_band(reference, fs),
    };
    // When the platform is aimed at, only where the sensor tells the platform's
    // motion: above, matching the sensor's target moves the platform away from
    // the reference (on the default twin identified to 400 Hz, learning to 400 Hz
    // left 7.9 % true on the RK4 twin of the time, against 5.4 % with the band
    // kept below the joint).
    let observable = design.sensing.path.observable_below_hz(fs);
    let capped = design.sensing.track != Track::Sensor && band.1 > observable;
    let band = if capped {
        (band.0.min(0.5 * observable), observable)
    } else {
        band
    };
    let (floor, still) = noise_floor(table, design, kind, reference, s)?;
    progress(&format!(
        "noise floor {:.2} % (sensing path {:.2} %, sensor noise {:.2} %: {:.4} m/s² RMS on a {} s still test); learning over {:.2}–{:.1} Hz{}",
        100.0 * floor.noise_floor,
        100.0 * floor.sensing,
        100.0 * floor.noise,
        floor.still_rms_m_s2,
        floor.still_s,
        band.0,
        band.1,
        if capped {
            " (kept below 0.7 × the joint's frequency: above it the rod's accelerometer does not tell the platform's motion)"
        } else {
            ""
        }
    ));
    let mut frf = PooledFrf::new(fs, n)?;
    // The still test's PSD, where it is long enough for the estimate's segments.
    let sensor_noise_psd = frf.psd(&still).ok();
    let ctx = Context {
        design,
        kind,
        reference,
        target: &target,
        band,
        model: model.as_ref(),
        sensor_noise_psd,
        learn_lim: learning_limits(design, kind, &initial_drive(design, kind, reference)?, &lim)?,
        lim,
        fs,
    };
    // The iterated quantity is the motion asked of the controller, `v`: the drive
    // is the controller's own sequence for it (for precision the sensing path and
    // the friction correction follow the corrected motion, so friction stays
    // compensated where the table now reverses).
    let mut st = State {
        virt: reference.to_vec(),
        iterations: Vec::new(),
        best: None,
        stale: 0,
        level: s.start_level,
        how: Step::First,
        predicted: None,
        gain_scale: 1.0,
        last: None,
        repeat_noise: None,
    };
    let mut k = 0usize;
    let stop = loop {
        let level = st.level;
        let r_lvl: Vec<f64> = reference.iter().map(|v| v * level).collect();
        let v_lvl: Vec<f64> = st.virt.iter().map(|v| v * level).collect();
        let d_lvl = initial_drive(design, kind, &v_lvl)?;
        if let Err(e) = check_drive(design, kind, &d_lvl, &ctx.lim) {
            break format!("iteration {k} was not played: {e}");
        }
        let record = match first.take() {
            Some(played) if k == 0 => played,
            _ => {
                let label = format!("iteration {k}");
                let mut ctrl = build_driven(design, kind, &r_lvl, Some(d_lvl.clone()))?;
                table.play(ctrl.as_mut(), s.noise_seed.wrapping_add(k as u64), &label)?
            }
        };
        let y = match judge(&ctx, &mut st, k, record, d_lvl, s, progress) {
            Verdict::Continue(y) => y,
            Verdict::Stop(why) => break why,
        };
        if k >= s.iterations {
            break format!("the maximum of {} iterations was reached", s.iterations);
        }
        if let Some(why) = next_motion(&ctx, &mut st, &mut frf, k, y, s, progress)? {
            break why;
        }
        k += 1;
    };
    let Some((best_i, _, (best_motion, best_drive))) = st.best else {
        return Err(LabError::Refused(format!(
            "no full-level iteration finished ({stop}); nothing to keep"
        )));
    };
    Ok(IterateOutcome {
        iterations: st.iterations,
        best: best_i,
        motion: best_motion,
        drive: best_drive,
        stop,
        floor,
        learning_band_hz: band,
    })
}

/// What every iteration shares.
struct Context<'a> {
    design: &'a Design,
    kind: ControllerKind,
    reference: &'a [f64],
    target: &'a [f64],
    band: (f64, f64),
    model: Option<&'a ModelTracking>,
    sensor_noise_psd: Option<Vec<f64>>,
    lim: sismo_core::plant::LimitParams,
    /// What a corrected drive is fitted into ([`learning_limits`]).
    learn_lim: sismo_core::plant::LimitParams,
    fs: f64,
}

/// Where the iteration is.
struct State {
    /// The motion asked of the controller at full level.
    virt: Vec<f64>,
    iterations: Vec<Iteration>,
    best: Option<Best>,
    stale: usize,
    level: f64,
    /// How the next motion was made.
    how: Step,
    /// The sensed index predicted for the next run.
    predicted: Option<f64>,
    /// Halved after every worse run.
    gain_scale: f64,
    /// The last full-level run a step was taken from.
    last: Option<LastRun>,
    /// The PSD of the error's part that did not repeat, as last measured.
    repeat_noise: Option<Vec<f64>>,
}

/// A full-level run the next motion was made from.
struct LastRun {
    /// The motion it asked.
    virt: Vec<f64>,
    /// What it measured.
    y: Vec<f64>,
    /// After a correction played at full level: the error it was planned on and
    /// what it was expected to remove from it.
    expected: Option<(Vec<f64>, Vec<f64>)>,
}

/// What [`judge`] decides.
enum Verdict {
    /// Go on, learning from the measured response (at the run's level).
    Continue(Vec<f64>),
    /// Stop, for this reason.
    Stop(String),
}

/// A worse run than this many times the best ends the iteration (a safety stop).
pub const DIVERGED: f64 = 1.5;

/// Scores a played iteration and decides whether the iteration stops there.
fn judge(
    ctx: &Context,
    st: &mut State,
    k: usize,
    record: RunRecord,
    d_lvl: Vec<f64>,
    s: &IterateSettings,
    progress: &mut dyn FnMut(&str),
) -> Verdict {
    let (fs, n, level) = (ctx.fs, ctx.reference.len(), st.level);
    let summary = summarise(&record, fs, &ctx.lim);
    let lead = record.lead;
    let y: Vec<f64> = (0..n)
        .map(|j| record.accel.get(lead + j).copied().unwrap_or(0.0))
        .collect();
    // Judged against what the sensor must read (the reference through the
    // sensing path when the platform is tracked): the error a lab can measure.
    let t_lvl: Vec<f64> = ctx.target.iter().map(|v| v * level).collect();
    let r_lvl: Vec<f64> = ctx.reference.iter().map(|v| v * level).collect();
    let idx = rms_index(&t_lvl, &y).unwrap_or(f64::INFINITY);
    progress(&format!(
        "iteration {k} at {:.0} % level: RMS index {:.2} % against the sensed reference{}, {:.2} % measured{}",
        100.0 * level,
        100.0 * idx,
        st.predicted
            .map(|p| format!(" ({:.2} % predicted)", 100.0 * p))
            .unwrap_or_default(),
        100.0 * summary.rms_index.unwrap_or(f64::NAN),
        summary
            .rms_index_true_accel
            .map(|t| format!(", {:.2} % true", 100.0 * t))
            .unwrap_or_default()
    ));
    let full = level >= 1.0;
    let finite = y.iter().all(|v| v.is_finite()) && idx.is_finite();
    let truth: Option<Vec<f64>> = record
        .table_accel
        .get(lead..lead + n)
        .filter(|t| t.iter().all(|v| v.is_finite()))
        .map(<[f64]>::to_vec);
    let residual = if finite {
        residual(&t_lvl, &y, &r_lvl, truth.as_deref(), fs, ctx.band)
    } else {
        None
    };
    st.iterations.push(Iteration {
        iteration: k,
        level,
        gain: 0.0,
        rms_index_sensed: idx,
        predicted_rms_index_sensed: st.predicted.take(),
        step: st.how,
        correction: None,
        summary: summary.clone(),
        residual,
        record,
    });
    if !finite {
        return Verdict::Stop(format!(
            "iteration {k} gave a non-finite response; the best drive so far is kept"
        ));
    }
    if !full {
        return Verdict::Continue(y);
    }
    if let Some((_, b, _)) = &st.best
        && idx > DIVERGED * b
    {
        return Verdict::Stop(format!(
            "iteration {k} diverged ({:.2} % against the best {:.2} %): reverted to the best drive",
            100.0 * idx,
            100.0 * b
        ));
    }
    match &st.best {
        Some((_, b, _)) if idx > 0.99 * b => st.stale += 1,
        _ => st.stale = 0,
    }
    if st.best.as_ref().is_none_or(|(_, b, _)| idx < *b) {
        st.best = Some((st.iterations.len() - 1, idx, (st.virt.clone(), d_lvl)));
    }
    if let Some(t) = s.target
        && t.reached(&summary, idx)
    {
        return Verdict::Stop(format!(
            "the target ({}) was reached at iteration {k}",
            t.describe()
        ));
    }
    if st.stale >= 2 {
        return Verdict::Stop(format!(
            "no improvement for two iterations (at iteration {k})"
        ));
    }
    Verdict::Continue(y)
}

/// The motion of the next iteration: a correction planned by the learning law
/// (scaled down until its drive fits the rig's limits), or, after a run worse
/// than the best, half way back toward the best drive with the gain halved.
fn next_motion(
    ctx: &Context,
    st: &mut State,
    frf: &mut PooledFrf,
    k: usize,
    y: Vec<f64>,
    s: &IterateSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<Option<String>, LabError> {
    let level = st.level;
    let v_lvl: Vec<f64> = st.virt.iter().map(|v| v * level).collect();
    frf.add(&v_lvl, &y)?;
    let y_full: Vec<f64> = y.iter().map(|v| v / level).collect();
    let full = level >= 1.0;
    let next_level = (2.0 * level).min(1.0);
    let this = st.iterations.len() - 1;
    let idx = st.iterations[this].rms_index_sensed;
    if full
        && let Some((bi, b, (vb, _))) = &st.best
        && *bi != this
    {
        let (bi, b) = (*bi, *b);
        let halfway = vb
            .iter()
            .zip(&st.virt)
            .map(|(b, v)| b + 0.5 * (v - b))
            .collect();
        st.last = Some(LastRun {
            virt: std::mem::replace(&mut st.virt, halfway),
            y: y_full,
            expected: None,
        });
        st.gain_scale *= 0.5;
        st.how = Step::Halved;
        st.level = next_level;
        progress(&format!(
            "iteration {k} was worse than the best ({:.2} % against {:.2} % at iteration {bi}): the next drive is half way back toward the best, and the learning gain is halved to {:.3}",
            100.0 * idx,
            100.0 * b,
            s.gain * st.gain_scale
        ));
        return Ok(None);
    }
    let err: Vec<f64> = ctx.target.iter().zip(&y_full).map(|(t, y)| t - y).collect();
    let last = if full { st.last.take() } else { None };
    let last_step: Option<(Vec<f64>, Vec<f64>)> = last.as_ref().map(|l| {
        (
            st.virt.iter().zip(&l.virt).map(|(a, b)| a - b).collect(),
            y_full.iter().zip(&l.y).map(|(a, b)| a - b).collect(),
        )
    });
    // What did not repeat: this error against the last one less what the last
    // step was expected to remove; half its power is one run's share.
    if let Some((e_prev, removal)) = last.and_then(|l| l.expected) {
        let rho: Vec<f64> = err
            .iter()
            .zip(e_prev.iter().zip(&removal))
            .map(|(e, (p, r))| e - p + r)
            .collect();
        st.repeat_noise = frf
            .psd(&rho)
            .ok()
            .map(|p| p.iter().map(|v| 0.5 * v).collect());
    }
    let gain = s.gain * st.gain_scale;
    let step = plan_step(
        frf,
        &LawInputs {
            err: &err,
            fs: ctx.fs,
            band: ctx.band,
            model: ctx.model,
            sensor_noise_psd: ctx.sensor_noise_psd.as_deref(),
            last_step: last_step
                .as_ref()
                .map(|(a, b)| (a.as_slice(), b.as_slice())),
            repeat_noise_psd: st.repeat_noise.as_deref(),
            gain,
        },
    )?;
    let Some((fit, next)) = fit_step(ctx, st, &step, next_level)? else {
        return Ok(Some(format!(
            "iteration {} was not played: the correction after iteration {k} takes the drive beyond {:.0} % of the rig's limits (or the first drive's own peaks) even without its lowest three octaves and at 1/16 of the rest; the best drive is kept",
            k + 1,
            100.0 * LEARNT_LIMIT_SHARE
        )));
    };
    let predicted = (full && next_level >= 1.0)
        .then(|| step.predicted_power_ratio(fit))
        .flatten()
        .map(|r| idx * r.sqrt());
    let bands = step.fitted_bands(fit);
    progress(&correction_line(
        k,
        gain * fit.scale,
        fit,
        &bands,
        predicted,
    ));
    let row = &mut st.iterations[this];
    row.gain = gain * fit.scale;
    row.correction = Some(Correction {
        gain: gain * fit.scale,
        scale: fit.scale,
        low_cut_hz: fit.low_cut_hz,
        bands,
        predicted_rms_index_sensed: predicted,
    });
    if full {
        let removal = step.expected_removal(&err, ctx.fs, fit);
        st.last = Some(LastRun {
            virt: std::mem::replace(&mut st.virt, next),
            y: y_full,
            expected: Some((err, removal)),
        });
    } else {
        st.virt = next;
    }
    st.how = Step::Correction;
    st.predicted = predicted;
    st.level = next_level;
    Ok(None)
}

/// The most of `step` whose drive fits the learning limits, and the motion it
/// makes: the whole step; while the stroke binds, without its lowest octaves
/// (the cut raised an octave at a time from the learning band's lower edge, three
/// at most: the long-period part takes the stroke); then ½, ¼ … 1/16 of it.
/// `None` when nothing fits.
fn fit_step(
    ctx: &Context,
    st: &State,
    step: &crate::learning::Step,
    next_level: f64,
) -> Result<Option<(Fit, Vec<f64>)>, LabError> {
    let mut fit = Fit::WHOLE;
    let mut cuts = 0;
    loop {
        let c = step.fitted_correction(fit, ctx.fs);
        let cand: Vec<f64> = st.virt.iter().zip(&c).map(|(v, c)| v + c).collect();
        let v_next: Vec<f64> = cand.iter().map(|v| v * next_level).collect();
        let d = initial_drive(ctx.design, ctx.kind, &v_next)?;
        let pv = preview(ctx.design, ctx.kind, &d, &ctx.learn_lim)?;
        if pv.fits() {
            return Ok(Some((fit, cand)));
        }
        if pv.binding == Limit::Stroke && cuts < 3 {
            cuts += 1;
            fit.low_cut_hz = ctx.band.0.max(0.1) * f64::from(1u32 << cuts);
        } else if fit.scale > 1.0 / 16.0 {
            fit.scale *= 0.5;
        } else {
            return Ok(None);
        }
    }
}

/// `(without what lies below 0.7 Hz, the step scaled by 0.5, to fit the rig's
/// limits)`, or nothing for the whole step.
pub fn fit_words(fit: Fit) -> String {
    let mut parts = Vec::new();
    if fit.low_cut_hz > 0.0 {
        parts.push(format!("without what lies below {:.2} Hz", fit.low_cut_hz));
    }
    if fit.scale < 1.0 {
        parts.push(format!("the step scaled by {}", fit.scale));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({}, to fit the rig's limits)", parts.join(", "))
    }
}

/// The console line of a planned correction: its gain and the bands it held back.
fn correction_line(
    k: usize,
    gain: f64,
    fit: Fit,
    bands: &[BandGain],
    predicted: Option<f64>,
) -> String {
    let held: Vec<String> = bands.iter().filter_map(BandGain::held_back).collect();
    format!(
        "correction after iteration {k}: gain {gain:.3}{}{}{}",
        fit_words(fit),
        if held.is_empty() {
            String::new()
        } else {
            format!("; held back in {}", held.join(", "))
        },
        predicted
            .map(|p| format!("; the next run is predicted at {:.2} %", 100.0 * p))
            .unwrap_or_default()
    )
}
