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
//! v_{k+1} = v_k + γ_k · IFFT( W(f) · E_k(f) / T̂_k(f) ),   E_k = FFT(t − y_k)
//! ```
//!
//! * `t` is what the sensor must read: the reference through the design's sensing
//!   path when the design tracks the platform (so the platform, not the sensor,
//!   converges), the reference itself otherwise.
//! * `T̂_k` is the FRF from the motion asked to the measured acceleration, H1 over
//!   the iterations' own pairs, their cross-spectra pooled (Welch, Hann, 50 %
//!   overlap), as commercial TWR re-estimates it: iteration 0 learns with its own
//!   pair, and every iteration adds averages.
//! * `W` is the learning band (the reference's own band, 0.5 %–99.5 % of its power,
//!   widened by half an octave each side, and below 0.4·fs; for a controller whose
//!   tracking function the design models, up to the identification band's top too,
//!   where friction's harmonics are), kept below the frequency where the sensor
//!   stops telling the platform's motion when the platform is aimed at (0.7 × the
//!   joint's frequency with the accelerometer on the rod:
//!   `SensingPath::observable_below_hz`), with raised-cosine edges. Where the measured
//!   FRF is coherent (γ² ≥ 0.8) it is used; where it is not (γ² < 0.6: the drive has
//!   little power there) the design's model `P·C` is, inside the identified band;
//!   between, a blend; elsewhere, and where |T̂| < 0.1, no learning.
//! * `γ_k = G/(k + 1)` (1, ½, ⅓ … for `G` = 1): the later iterations average rather
//!   than chase the sensor noise of the last run.
//!
//! ## Safety
//!
//! Each new drive is checked before it is played: its motion through the generator
//! the controller makes the TVC track, against the rig's stroke, velocity and
//! acceleration limits. A drive that does not fit is not played: the iteration stops,
//! keeps the best drive so far and says which limit and the scale that would fit.
//! A run whose index is worse than 1.25 × the best so far is divergence: the best
//! drive is kept and the iteration stops. Optional level scheduling starts at a
//! fraction of the level (`start_level`) and doubles it each iteration up to 1;
//! only full-level runs compete for the best drive.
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
use crate::summary::{RunSummary, summarise};
use crate::table::Table;
use sismo_core::C64;
use sismo_core::control::preview_limits;
use sismo_core::filter::{apply_response, band_weight};
use sismo_core::metrics::{reference_band, rms_index, rms_index_by_band};
use sismo_core::spectral::{WelchConfig, WelchPlan};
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
    /// Its figures (against the reference at its level).
    pub summary: RunSummary,
    /// Where its error lies in frequency (`None` for a non-finite run).
    pub residual: Option<Residual>,
    /// Its record.
    pub record: RunRecord,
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
    // 0, 1, 2, 4 … Hz below fs/2, then fs/2.
    let mut oct = vec![0.0];
    let mut edge = 1.0;
    while edge < nyq {
        oct.push(edge);
        edge *= 2.0;
    }
    oct.push(nyq);
    Some(Residual {
        below,
        learned,
        above,
        octaves: split(&oct)?,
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

/// Pooled cross-spectra of the iterations' motion/response pairs.
pub struct PooledFrf {
    plan: WelchPlan,
    guu: Vec<f64>,
    gyy: Vec<f64>,
    guy: Vec<C64>,
}

impl PooledFrf {
    /// For records of `n` samples at `fs`.
    pub fn new(fs: f64, n: usize) -> Result<Self, LabError> {
        // About 2 s segments, fewer for short records (at least 8 averages).
        let mut nper = ((2.048 * fs).log2().round().exp2() as usize).max(256);
        while nper > 256 && 2 * n / nper < 16 {
            nper /= 2;
        }
        let plan =
            WelchPlan::new(WelchConfig::new(fs, nper)).map_err(LabError::core("iteration FRF"))?;
        let b = plan.bins();
        Ok(PooledFrf {
            plan,
            guu: vec![0.0; b],
            gyy: vec![0.0; b],
            guy: vec![C64::new(0.0, 0.0); b],
        })
    }

    /// Adds one pair.
    pub fn add(&mut self, u: &[f64], y: &[f64]) -> Result<(), LabError> {
        let cs = self
            .plan
            .cross_spectra(u, y)
            .map_err(LabError::core("iteration FRF"))?;
        for k in 0..self.guu.len() {
            self.guu[k] += cs.guu[k];
            self.gyy[k] += cs.gyy[k];
            self.guy[k] += cs.guy[k];
        }
        Ok(())
    }

    /// (frequency step, T̂ per bin, coherence per bin).
    fn estimate(&self) -> (f64, Vec<C64>, Vec<f64>) {
        let df = self.plan.config().fs / self.plan.config().nperseg as f64;
        let t = (0..self.guu.len())
            .map(|k| {
                if self.guu[k] > 0.0 {
                    self.guy[k] / self.guu[k]
                } else {
                    C64::new(0.0, 0.0)
                }
            })
            .collect();
        let c = (0..self.guu.len())
            .map(|k| {
                let d = self.guu[k] * self.gyy[k];
                if d > 0.0 {
                    (self.guy[k].norm_sqr() / d).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect();
        (df, t, c)
    }
}

/// The model of the drive → measured response a controller gives: the identified
/// model times its inverse (preview included), for the controllers that invert the
/// TVC's generator (whose tracking function is then that product); `None` for the
/// others.
pub struct ModelTracking {
    model: sismo_core::tf::Zpk,
    inverse: sismo_core::inverse::StableInverse,
    /// The identification band the model holds over, Hz.
    pub band: (f64, f64),
}

impl ModelTracking {
    /// For `kind` of `design`.
    pub fn of(design: &Design, kind: ControllerKind) -> Result<Option<ModelTracking>, LabError> {
        if !kind.inverts_generator() {
            return Ok(None);
        }
        let band = (
            design.identification.band_hz[0],
            design.identification.band_hz[1],
        );
        let (model, inverse) = match (kind, &design.precision) {
            (ControllerKind::Precision, Some(p)) if p.friction => {
                let f = design.friction.as_ref().ok_or_else(|| {
                    LabError::Design(
                        "precision compensates friction without a friction identification".into(),
                    )
                })?;
                (
                    f.model.zpk.to_zpk(design.fs, "friction.model")?,
                    f.inverse(&p.inverse, design.fs)?,
                )
            }
            (ControllerKind::Precision, Some(p)) => (design.model()?, design.inverse(&p.inverse)?),
            (ControllerKind::Precision, None) => return Ok(None),
            (k, _) => match k.inverse() {
                Some(i) => (design.model()?, design.inverse(i)?),
                None => return Ok(None),
            },
        };
        Ok(Some(ModelTracking {
            model,
            inverse,
            band,
        }))
    }

    fn at(&self, f: f64) -> C64 {
        let z = self.model.domain.point(f);
        self.model.eval(z) * self.inverse.eval(z)
    }
}

/// The correction `IFFT(W·E/T̂)` of an error record: `T̂` measured where it is
/// coherent, the model's where the measurement is not but the identification
/// covered it, no learning elsewhere.
pub fn correction(
    err: &[f64],
    fs: f64,
    band: (f64, f64),
    frf: &PooledFrf,
    model: Option<&ModelTracking>,
) -> Vec<f64> {
    let (df, t, coh) = frf.estimate();
    let n = t.len();
    apply_response(err, fs, |f| {
        let w = band_weight(f, band.0, band.1);
        if w == 0.0 || n < 2 {
            return C64::new(0.0, 0.0);
        }
        let x = (f / df).min((n - 1) as f64);
        let k = (x.floor() as usize).min(n - 2);
        let a = x - k as f64;
        let tk = t[k] * (1.0 - a) + t[k + 1] * a;
        let ck = coh[k] * (1.0 - a) + coh[k + 1] * a;
        // Trust the measurement from γ² = 0.8 up, the model below 0.6, a smooth
        // blend between; without a model, no learning where the response is noise.
        let cm = ((ck - 0.6) / 0.2).clamp(0.0, 1.0);
        let (tt, wm) = match model {
            Some(m) if f >= m.band.0 && f <= m.band.1 => (tk * cm + m.at(f) * (1.0 - cm), 1.0),
            _ => (tk, cm),
        };
        if tt.norm() < 0.1 || wm == 0.0 {
            return C64::new(0.0, 0.0);
        }
        C64::new(w * wm, 0.0) / tt
    })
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
) -> Result<NoiseFloor, LabError> {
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
        }
    }
    let noise = if r_rms > 0.0 { still_rms / r_rms } else { 0.0 };
    Ok(NoiseFloor {
        noise_floor: (sensing * sensing + noise * noise).sqrt(),
        sensing,
        noise,
        still_rms_m_s2: still_rms,
        still_s: s.still_s,
    })
}

/// Checks a drive against the rig's limits through the generator `kind` makes the
/// TVC track; `Err` with the limit and the scale that would fit.
pub fn check_drive(
    design: &Design,
    kind: ControllerKind,
    drive: &[f64],
    lim: &sismo_core::plant::LimitParams,
) -> Result<(), LabError> {
    let g = commanded_generator(design.tvc.gsig, design.generator_inverse, kind);
    let pv = preview_limits(
        drive,
        design.fs,
        g,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .map_err(|e| LabError::Refused(format!("drive: {e}")))?;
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
    let floor = noise_floor(table, design, kind, reference, s)?;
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
    // The iterated quantity is the motion asked of the controller, `v`: the drive
    // is the controller's own sequence for it (for precision the sensing path and
    // the friction correction follow the corrected motion, so friction stays
    // compensated where the table now reverses).
    let mut virt = reference.to_vec();
    let mut iterations: Vec<Iteration> = Vec::new();
    let mut best: Option<Best> = None;
    let mut stale = 0usize;
    let mut level = s.start_level;
    let stop;
    let mut k = 0usize;
    loop {
        // Play the drive at this level.
        let r_lvl: Vec<f64> = reference.iter().map(|v| v * level).collect();
        let v_lvl: Vec<f64> = virt.iter().map(|v| v * level).collect();
        let d_lvl = initial_drive(design, kind, &v_lvl)?;
        if let Err(e) = check_drive(design, kind, &d_lvl, &lim) {
            stop = format!("iteration {k} was not played: {e}");
            break;
        }
        let record = match first.take() {
            Some(played) if k == 0 => played,
            _ => {
                let label = format!("iteration {k}");
                let mut ctrl = build_driven(design, kind, &r_lvl, Some(d_lvl.clone()))?;
                table.play(ctrl.as_mut(), s.noise_seed.wrapping_add(k as u64), &label)?
            }
        };
        let summary = summarise(&record, fs, &lim);
        let lead = record.lead;
        let y: Vec<f64> = (0..n)
            .map(|j| record.accel.get(lead + j).copied().unwrap_or(0.0))
            .collect();
        // Judged against what the sensor must read (the reference through the
        // sensing path when the platform is tracked): the error a lab can measure.
        let t_lvl: Vec<f64> = target.iter().map(|v| v * level).collect();
        let idx = rms_index(&t_lvl, &y).unwrap_or(f64::INFINITY);
        let gain = s.gain / (k + 1) as f64;
        progress(&format!(
            "iteration {k} at {:.0} % level: RMS index {:.2} % against the sensed reference, {:.2} % measured{}",
            100.0 * level,
            100.0 * idx,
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
            residual(&t_lvl, &y, &r_lvl, truth.as_deref(), fs, band)
        } else {
            None
        };
        iterations.push(Iteration {
            iteration: k,
            level,
            gain,
            rms_index_sensed: idx,
            summary: summary.clone(),
            residual,
            record,
        });
        if !finite {
            stop =
                format!("iteration {k} gave a non-finite response; the best drive so far is kept");
            break;
        }
        if full {
            match &best {
                Some((_, b, _)) if idx > 1.25 * b => {
                    stop = format!(
                        "iteration {k} diverged ({:.2} % against the best {:.2} %): reverted to the best drive",
                        100.0 * idx,
                        100.0 * b
                    );
                    break;
                }
                Some((_, b, _)) if idx > 0.99 * b => stale += 1,
                _ => stale = 0,
            }
            if best.as_ref().is_none_or(|(_, b, _)| idx < *b) {
                best = Some((iterations.len() - 1, idx, (virt.clone(), d_lvl.clone())));
            }
            if let Some(t) = s.target
                && t.reached(&summary, idx)
            {
                stop = format!("the target ({}) was reached at iteration {k}", t.describe());
                break;
            }
            if stale >= 2 {
                stop = format!("no improvement for two iterations (at iteration {k})");
                break;
            }
        }
        if k >= s.iterations {
            stop = format!("the maximum of {} iterations was reached", s.iterations);
            break;
        }
        // Learn: the error at this level, scaled back to full level.
        frf.add(&v_lvl, &y)?;
        let err: Vec<f64> = target
            .iter()
            .zip(&y)
            .map(|(t, y)| (level * t - y) / level)
            .collect();
        let c = correction(&err, fs, band, &frf, model.as_ref());
        virt.iter_mut().zip(&c).for_each(|(d, c)| *d += gain * c);
        level = (2.0 * level).min(1.0);
        k += 1;
    }
    let Some((best_i, _, (best_motion, best_drive))) = best else {
        return Err(LabError::Refused(format!(
            "no full-level iteration finished ({stop}); nothing to keep"
        )));
    };
    Ok(IterateOutcome {
        iterations,
        best: best_i,
        motion: best_motion,
        drive: best_drive,
        stop,
        floor,
        learning_band_hz: band,
    })
}
