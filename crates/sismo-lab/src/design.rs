//! The design file: everything a controller needs, saved once and replayed on every
//! path (`sismo run`, `sismo rt`, the experiment).
//!
//! Written by [`crate::procedure::design`] as JSON (`design.json`). Conventions:
//!
//! * SI units; frequencies in Hz; the sample rate `fs` in Hz is the rate every
//!   discrete model in the file runs at.
//! * A discrete model is stored in zero-pole-gain form (`zeros`, `poles` as `[re, im]`
//!   pairs in the z plane, `gain` the ratio of the leading coefficients, as
//!   `scipy.signal.zpk2tf` uses it); the identified model also carries `num`/`den` in
//!   descending powers of z for scipy users (`dlti(num, den, dt=1/fs)`).
//! * A stable inverse is `C(z) = z^preview · fir(z⁻¹) · filter(z)`: `filter` causal
//!   and proper, `fir` causal taps in powers of z⁻¹, `preview` samples of the future
//!   reference read ahead (see `sismo_core::inverse`).
//! * An observer is `d̂ = Q·(F·y − z^{-q_delay}·u)` with F the causal part of the
//!   named inverse and `plant` the nominal loop from the acceleration reference to the
//!   measured acceleration (the identified model times the TVC's generator).
//! * The TVC gains are SI (Kfd 1/m, Kfv s/m, Kfa s²/m, Krd 1, Krv s, Kra s²) and
//!   the generator is `Kg/(s² + vg·s + dg)` (eq. 5), `{"kg", "vg", "dg"}`.
//! * `generator_inverse` is `{"corner_hz", "damping"}` of the regularised inverse
//!   of the generator that follows every feedforward beyond the paper's (see
//!   `sismo_core::control::GeneratorInverse`).
//! * `precision` names the inverse the `precision` controller uses, whether it
//!   compensates friction, and the validation runs it was chosen on (`null` if none
//!   could be run).
//! * `friction` (or `null` on a table without chamber pressures) holds the friction
//!   law fitted on the friction test (`sismo_core::friction`: levels in N, velocities
//!   in m/s, viscous N·s/m), the friction path `path` as `[f_hz, re, im]` rows of
//!   H_F in (m/s²)/N on a uniform grid, the (6,6) model of the table with friction
//!   conditioned out and its stable inverses (same layout as `model` and `inverses`).
//! * `sensing` is the path from the platform to the accelerometer the rig file
//!   declares (`anti_alias_hz`, and `joint` `{stiffness_n_per_m, damping_n_s_per_m,
//!   platform_kg}` when the accelerometer is on the rod; `sismo_core::sensing`) and
//!   `track`: `platform` (precision feeds its feedforward the reference through the
//!   path, so the platform follows the reference) or `sensor`.
//! * An observer's `q` is `{"kind": "low-pass" | "band-pass", "fb_hz", "xi"[, "hp_hz"]}`.
//!
//! Floats are written with the shortest text that reads back to the same bits, so
//! a run from a saved design is bit-identical to a run from the design in memory.

use crate::LabError;
use serde::{Deserialize, Serialize};
use sismo_core::C64;
use sismo_core::control::tvc_tune::TuneReport;
use sismo_core::control::{
    DobConfig, DobDesign, GeneratorInverseSpec, Gsig, QFilter, TvcConfig, TvcGains,
};
use sismo_core::friction::{FrictionFit, FrictionPath};
use sismo_core::ident::FitReport;
use sismo_core::inverse::{InverseMethod, StableInverse};
use sismo_core::plant::RigParams;
use sismo_core::sensing::SensingPath;
use sismo_core::tf::{Domain, Zpk};
use std::path::Path;

/// The `format` field of every design file.
pub const FORMAT: &str = "sismo-design";
/// The layout version this build writes and reads (4: the friction identification
/// and `precision.friction`; 3: the generator inverse and the
/// `precision` choice; 2 had gains, generator and Q as objects; 1 had them
/// flattened).
pub const FORMAT_VERSION: u32 = 4;

/// A discrete model in zero-pole-gain form at the design's rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZpkFile {
    /// Zeros, `[re, im]`.
    pub zeros: Vec<[f64; 2]>,
    /// Poles, `[re, im]`.
    pub poles: Vec<[f64; 2]>,
    /// Gain (leading-coefficient ratio).
    pub gain: f64,
}

fn pairs(v: &[C64]) -> Vec<[f64; 2]> {
    v.iter().map(|c| [c.re, c.im]).collect()
}

fn roots(v: &[[f64; 2]]) -> Vec<C64> {
    v.iter().map(|p| C64::new(p[0], p[1])).collect()
}

impl ZpkFile {
    /// The file form of a discrete model.
    pub fn from_zpk(z: &Zpk) -> Self {
        ZpkFile {
            zeros: pairs(&z.zeros),
            poles: pairs(&z.poles),
            gain: z.gain,
        }
    }

    /// The model at `fs`, validated (finite numbers).
    pub fn to_zpk(&self, fs: f64, what: &str) -> Result<Zpk, LabError> {
        Zpk::new(
            roots(&self.zeros),
            roots(&self.poles),
            self.gain,
            Domain::discrete(fs),
        )
        .map_err(|e| LabError::Design(format!("{what}: {e}")))
    }
}

/// Where the design was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigSource {
    /// `twin` (the digital twin) or `udp://HOST:PORT` (a rig over the UDP boundary).
    pub io: String,
    /// The rig file, or "embedded default", or the rig's address.
    pub description: String,
    /// The table's parameters: the twin's when the table was the twin, what the
    /// rig file declared when it was a rig (none in designs written before designs
    /// recorded them). A design played on another table is checked against them.
    pub params: Option<RigParams>,
}

/// How the TVC gains were chosen and what the model of the loop predicts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuningSummary {
    /// `twin-model` (the paper's procedure on the linearised twin) or `measured`
    /// (from responses measured on the table).
    pub method: String,
    /// Modulus margin min |1 + L|.
    pub modulus_margin: f64,
    /// Where it is smallest, Hz.
    pub margin_at_hz: f64,
    /// −3 dB bandwidth of the displacement loop, Hz.
    pub displacement_bandwidth_hz: f64,
    /// −3 dB bandwidth of a/a_ref, Hz (modelled).
    pub accel_bandwidth_hz: f64,
    /// Peak of a/a_ref above 2 Hz, dB (modelled).
    pub accel_peak_db: f64,
    /// RMS |a/a_ref − 1| over 2–60 Hz (modelled).
    pub tracking_error_2_60hz: f64,
    /// Eq. 6–7 gains beside the chosen ones (SI), when the plant's ωh, ξh, Kv are known.
    pub analytic: Option<TvcGains>,
    /// What the measured tuning found (ωh, ξh, Kv of the fitted table), if measured.
    pub measured: Option<MeasuredPlant>,
}

/// The table's hydraulic parameters as fitted from measured responses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasuredPlant {
    /// Velocity gain Kv, m/s per unit command.
    pub kv: f64,
    /// Oil-column natural frequency ωh/(2π), Hz.
    pub fh_hz: f64,
    /// Oil-column damping ξh.
    pub xi_h: f64,
    /// Pure delay of the command-to-displacement path, s.
    pub delay_s: f64,
    /// RMS relative error of the fit over the band used.
    pub rms_rel_error: f64,
}

/// The TVC of the design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TvcFile {
    /// Gains (SI).
    pub gains: TvcGains,
    /// Reference generator `Kg/(s² + vg·s + dg)`.
    pub gsig: Gsig,
    /// Velocity-synthesis crossover, Hz.
    pub velocity_crossover_hz: f64,
    /// How the gains were chosen.
    pub tuning: TuningSummary,
}

impl TvcFile {
    /// From a configuration and its tuning report.
    pub fn new(cfg: &TvcConfig, tuning: TuningSummary) -> Self {
        TvcFile {
            gains: cfg.gains,
            gsig: cfg.gsig,
            velocity_crossover_hz: cfg.velocity_crossover_hz,
            tuning,
        }
    }

    /// The configuration at `fs`.
    pub fn config(&self, fs: f64) -> TvcConfig {
        TvcConfig {
            gains: self.gains,
            gsig: self.gsig,
            velocity_crossover_hz: self.velocity_crossover_hz,
            fs,
        }
    }
}

impl TuningSummary {
    /// From a tuning report.
    pub fn from_report(
        method: &str,
        r: &TuneReport,
        analytic: Option<TvcGains>,
        measured: Option<MeasuredPlant>,
    ) -> Self {
        TuningSummary {
            method: method.into(),
            modulus_margin: r.modulus_margin,
            margin_at_hz: r.margin_at_hz,
            displacement_bandwidth_hz: r.displacement_bandwidth_hz,
            accel_bandwidth_hz: r.accel_bandwidth_hz,
            accel_peak_db: r.accel_peak_db,
            tracking_error_2_60hz: r.tracking_error_2_60hz,
            analytic,
            measured,
        }
    }
}

/// The identification test and its estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentificationFile {
    /// The excitation, in words.
    pub excitation: String,
    /// Its duration, s.
    pub duration_s: f64,
    /// Its peak, m/s².
    pub peak_m_s2: f64,
    /// Its band, Hz.
    pub band_hz: [f64; 2],
    /// What was identified: input and output channels.
    pub path: String,
    /// H1 segment length, samples (Hann, 50 % overlap).
    pub nperseg: usize,
    /// Averages.
    pub averages: usize,
    /// Median coherence over the fitted band.
    pub median_coherence: f64,
}

/// A fitted model with its figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFileEntry {
    /// The model (delay folded in as poles at the origin).
    pub zpk: ZpkFile,
    /// Numerator, descending powers of z (for scipy).
    pub num: Vec<f64>,
    /// Denominator, descending powers of z.
    pub den: Vec<f64>,
    /// Orders (nb, na) of the fit.
    pub orders: [usize; 2],
    /// Explicit input delay of the fit, samples.
    pub input_delay_samples: usize,
    /// Max relative FRF error over the bins used.
    pub max_rel_error: f64,
    /// RMS relative FRF error over the bins used.
    pub rms_rel_error: f64,
    /// Every pole inside the unit circle.
    pub stable: bool,
    /// Band the fit used, Hz.
    pub band_used_hz: [f64; 2],
    /// Zeros on or outside the unit circle.
    pub nmp_zeros: Vec<[f64; 2]>,
}

impl ModelFileEntry {
    /// From a fit report.
    pub fn from_fit(r: &FitReport, nb: usize, na: usize) -> Self {
        let tf = r.model.to_tf();
        ModelFileEntry {
            zpk: ZpkFile::from_zpk(&r.model.to_zpk()),
            num: tf.num,
            den: tf.den,
            orders: [nb, na],
            input_delay_samples: r.model.delay,
            max_rel_error: r.max_rel_error,
            rms_rel_error: r.rms_rel_error,
            stable: r.stable,
            band_used_hz: [r.band_used_hz.0, r.band_used_hz.1],
            nmp_zeros: pairs(&r.nmp_zeros),
        }
    }
}

/// A stable inverse of the identified model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseFile {
    /// Its name in the design: `zmetc`, `zpetc`, `npzi` or `preview`.
    pub name: String,
    /// Preview, samples.
    pub preview: usize,
    /// Causal FIR taps (powers of z⁻¹) in series with `filter`.
    pub fir: Vec<f64>,
    /// The causal, proper part.
    pub filter: ZpkFile,
    /// The model's zeros the method treated as unacceptable.
    pub nmp_zeros: Vec<[f64; 2]>,
    /// Low-frequency lag of the tracking function P·C once the preview is used, samples.
    pub residual_lag_samples: f64,
    /// Largest |gain error| of P·C over 1–100 Hz, dB.
    pub max_gain_error_db: f64,
    /// Largest |phase error| of P·C over 1–100 Hz, degrees.
    pub max_phase_error_deg: f64,
}

impl InverseFile {
    /// From an inverse (named by its method) and its tracking figures on `model`.
    pub fn new(inv: &StableInverse, model: &Zpk) -> Self {
        let fs = inv.fs();
        let t = inv.tracking_report(model, 1.0, 100.0_f64.min(0.45 * fs));
        InverseFile {
            name: inv.method.name().into(),
            preview: inv.preview,
            fir: inv.fir.clone(),
            filter: ZpkFile::from_zpk(&inv.filter),
            nmp_zeros: pairs(&inv.nmp_zeros),
            residual_lag_samples: t.delay_samples,
            max_gain_error_db: t.max_gain_error_db,
            max_phase_error_deg: t.max_phase_error_deg,
        }
    }

    /// The inverse at `fs`.
    pub fn to_inverse(&self, fs: f64) -> Result<StableInverse, LabError> {
        let method = self
            .name
            .parse::<InverseMethod>()
            .map_err(|e| LabError::Design(format!("inverses: {e}")))?
            .with_preview(self.fir.len().saturating_sub(1));
        if self.fir.is_empty() || self.fir.iter().any(|v| !v.is_finite()) {
            return Err(LabError::Design(format!(
                "inverse '{}': fir must hold finite taps",
                self.name
            )));
        }
        let filter = self
            .filter
            .to_zpk(fs, &format!("inverse '{}' filter", self.name))?;
        if !filter.is_stable() {
            return Err(LabError::Design(format!(
                "inverse '{}': its filter has a pole on or outside the unit circle; a stable inverse cannot",
                self.name
            )));
        }
        Ok(StableInverse {
            method,
            filter,
            fir: self.fir.clone(),
            preview: self.preview,
            nmp_zeros: roots(&self.nmp_zeros),
        })
    }
}

/// A disturbance observer around one of the inverses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObserverFile {
    /// The inverse whose causal part is F (and which the proposed controller also
    /// uses as its feedforward).
    pub inverse: String,
    /// Q as designed.
    pub q: QFilter,
    /// Q discretised (Tustin prewarped at f_b).
    pub q_zpk: ZpkFile,
    /// Delay on u, samples.
    pub q_delay: usize,
    /// Computation delay outside the model, samples.
    pub io_delay: usize,
    /// The nominal loop plant P_n (a_meas / a_ref: identified model × generator).
    pub plant: ZpkFile,
    /// Winding number of 1 + Q·M_n (0: nominally stable).
    pub nominal_winding: i64,
    /// min |1 + Q·M_n|.
    pub nominal_return_difference_min: f64,
    /// Eq. 24 value max |Q·Δ| against the measured FRF.
    pub paper_norm: f64,
    /// Where it peaks, Hz.
    pub paper_at_hz: f64,
    /// Exact small-gain value (< 1 passes).
    pub small_gain: f64,
    /// Where it peaks, Hz.
    pub small_gain_at_hz: f64,
    /// Band and bins of the robust test.
    pub robust_test_band_hz: [f64; 2],
    /// FRF bins the robust test used (coherence ≥ 0.8).
    pub robust_test_bins: usize,
    /// Nominally stable and small gain < 1.
    pub passes: bool,
}

impl ObserverFile {
    /// The observer design, rebuilt from the stored numbers, with `inverse` as F.
    pub fn to_design(&self, fs: f64, inverse: &StableInverse) -> Result<DobDesign, LabError> {
        let q = self.q_zpk.to_zpk(fs, "observer q")?;
        let model = self.plant.to_zpk(fs, "observer plant")?;
        if self.q_delay == 0 {
            return Err(LabError::Design(
                "observer q_delay must be at least 1 sample".into(),
            ));
        }
        Ok(DobDesign {
            q,
            inverse: inverse.clone(),
            model,
            io_delay: self.io_delay,
            q_delay: self.q_delay,
            config: DobConfig {
                q: self.q,
                io_delay: self.io_delay,
                q_delay: Some(self.q_delay),
            },
        })
    }
}

/// A saved design: see the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// Always [`FORMAT`].
    pub format: String,
    /// Layout version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// The Sismo version that wrote it.
    pub sismo_version: String,
    /// Seed of the identification excitation (and of the twin's noise there).
    pub seed: u64,
    /// Sample rate every model runs at, Hz.
    pub fs: f64,
    /// The table it was made on.
    pub rig: RigSource,
    /// Three-variable control.
    pub tvc: TvcFile,
    /// The identification test.
    pub identification: IdentificationFile,
    /// The identified model of the loop from the generator's acceleration a_g to the
    /// measured acceleration (the generator itself is known exactly and kept apart).
    pub model: ModelFileEntry,
    /// Beyond the paper: the best (3,6) model with an explicit delay, if one fitted.
    pub model_with_delay: Option<ModelFileEntry>,
    /// Stable inverses of `model`.
    pub inverses: Vec<InverseFile>,
    /// Disturbance observers (only robustly stable ones are used by controllers).
    pub observers: Vec<ObserverFile>,
    /// The regularised generator inverse after the feedforward controllers.
    pub generator_inverse: GeneratorInverseSpec,
    /// What `precision` runs, chosen on measured evidence.
    pub precision: Option<PrecisionChoice>,
    /// The friction identification, if the table reports its chamber pressures.
    pub friction: Option<FrictionFile>,
    /// The sensing path and what `precision` makes follow the reference.
    pub sensing: SensingFile,
    /// What the design procedure decided and why, in words.
    pub notes: Vec<String>,
}

/// One validation run of a candidate for `precision`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationRun {
    /// The candidate controller.
    pub controller: String,
    /// Its RMS index (eq. 27, measured acceleration, fraction).
    pub rms_index: f64,
    /// Its RMS index on the platform's acceleration, where the table reports it.
    pub rms_index_true: Option<f64>,
    /// Its platform index estimated from the measurement through the inverse
    /// sensing path (what any table can say about its platform).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_index_platform_estimate: Option<f64>,
    /// The share of the sensing path it ran with (track auto), when not 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share: Option<f64>,
}

/// The feedforward `precision` runs and the evidence for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrecisionChoice {
    /// The inverse (a name in `inverses`, or in `friction.inverses` when `friction`).
    pub inverse: String,
    /// Friction compensated: the inverse of the friction-conditioned model, fed the
    /// reference minus the friction path's prediction.
    pub friction: bool,
    /// Shift of the friction correction, samples (positive: applied later), chosen
    /// on the validation runs.
    pub friction_delay_samples: i32,
    /// The validation test, in words.
    pub validation: String,
    /// Every candidate's result.
    pub runs: Vec<ValidationRun>,
    /// The candidate chosen, as named in `runs` (absent in designs written
    /// before designs said it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chosen: Option<String>,
}

/// What `precision` makes follow the reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Track {
    /// The platform: the feedforward is fed the reference through the known sensing
    /// path, so the platform follows the reference and the sensor reads it through
    /// the path (the measured index then carries the path's own difference).
    #[default]
    Platform,
    /// The sensor: the measured acceleration follows the reference, the platform
    /// leads it by the anti-alias lag and overshoots by the joint's shape.
    Sensor,
    /// Half way: the feedforward is fed the reference through the square root of the
    /// sensing path, so the platform and the sensor are each off the reference by
    /// about half the path's difference (the two indices balanced).
    Balanced,
    /// Chosen by the design: the share of the path (1, ¾ or ½) whose validation run
    /// scores the lowest of its measured index and its platform index estimated
    /// through the inverse path (`SensingFile::share`).
    Auto,
}

impl Track {
    /// Its name.
    pub fn name(&self) -> &'static str {
        match self {
            Track::Platform => "platform",
            Track::Sensor => "sensor",
            Track::Balanced => "balanced",
            Track::Auto => "auto",
        }
    }

    /// The share of the sensing path the platform is corrected for: 1 platform,
    /// ½ balanced, 0 sensor (auto: 1 until the design has chosen).
    pub fn share(&self) -> f64 {
        match self {
            Track::Platform | Track::Auto => 1.0,
            Track::Balanced => 0.5,
            Track::Sensor => 0.0,
        }
    }
}

/// The sensing path the design knows (from the rig file) and what `precision`
/// tracks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensingFile {
    /// The path from the platform to the accelerometer.
    pub path: SensingPath,
    /// What `precision` makes follow the reference.
    pub track: Track,
    /// With `track` auto: the share of the path the design chose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share: Option<f64>,
}

impl SensingFile {
    /// The share of the sensing path the platform is corrected for.
    pub fn share(&self) -> f64 {
        self.share
            .filter(|s| s.is_finite() && (0.0..=1.0).contains(s))
            .unwrap_or(self.track.share())
    }

    /// What the sensor is to read for `reference` (what `precision`'s feedforward
    /// and an iteration aim the measurement at): `S^share·reference`.
    pub fn target(&self, reference: &[f64], fs: f64) -> Vec<f64> {
        self.path.target_share(reference, fs, self.share())
    }

    /// The sensing floors of `reference`: the measured and the true index a table
    /// whose sensor read [`SensingFile::target`] exactly would score, the sensing
    /// path being all that is left.
    pub fn floors(&self, reference: &[f64], fs: f64) -> (Option<f64>, Option<f64>) {
        let share = self.share();
        let measured = self.path.target_share(reference, fs, share);
        // The platform reads the sensor's target through S⁻¹: S^(share − 1).
        let platform = sismo_core::filter::apply_response(reference, fs, |f| {
            self.path.response_share(f, share - 1.0)
        });
        (
            sismo_core::metrics::rms_index(reference, &measured),
            sismo_core::metrics::rms_index(reference, &platform),
        )
    }
}

/// The friction identification: the law, its path to the acceleration, and the
/// model and inverses of the table with friction conditioned out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrictionFile {
    /// The friction test, in words.
    pub test: String,
    /// Piston area the cylinder force was computed with, m² (the rig file's geometry).
    pub piston_area_m2: f64,
    /// The fitted law and its figures.
    pub fit: FrictionFit,
    /// Band over which the path is used, Hz.
    pub path_band_hz: [f64; 2],
    /// H_F as `[f_hz, re, im]` on a uniform grid, (m/s²)/N.
    pub path: Vec<[f64; 3]>,
    /// The (6,6) model of the table with friction conditioned out.
    pub model: ModelFileEntry,
    /// Stable inverses of that model.
    pub inverses: Vec<InverseFile>,
}

impl FrictionFile {
    /// The friction path, for [`FrictionPath::correction`].
    pub fn path(&self, fs: f64) -> Result<FrictionPath, LabError> {
        let n = self.path.len();
        if n < 2 {
            return Err(LabError::Design(
                "friction.path needs at least two rows".into(),
            ));
        }
        let df = self.path[1][0] - self.path[0][0];
        let uniform = df > 0.0
            && self.path.iter().enumerate().all(|(k, r)| {
                r.iter().all(|v| v.is_finite())
                    && (r[0] - (self.path[0][0] + k as f64 * df)).abs() <= 1e-6 * df.max(1.0)
            });
        if !uniform {
            return Err(LabError::Design(
                "friction.path must be finite rows [f_hz, re, im] on a uniform, rising grid".into(),
            ));
        }
        Ok(FrictionPath {
            freqs: self.path.iter().map(|r| r[0]).collect(),
            h_linear: vec![C64::new(0.0, 0.0); n],
            h_friction: self.path.iter().map(|r| C64::new(r[1], r[2])).collect(),
            coherence: vec![0.0; n],
            segments: 0,
            fs,
        })
    }

    /// The named inverse of the friction-conditioned model.
    pub fn inverse(&self, name: &str, fs: f64) -> Result<StableInverse, LabError> {
        self.inverses
            .iter()
            .find(|i| i.name == name)
            .ok_or_else(|| {
                LabError::Design(format!(
                    "the design's friction identification has no '{name}' inverse"
                ))
            })?
            .to_inverse(fs)
    }

    fn validate(&self, fs: f64) -> Result<(), LabError> {
        self.fit
            .model
            .validate()
            .map_err(|e| LabError::Design(format!("{e}")))?;
        self.path(fs)?;
        let m = self.model.zpk.to_zpk(fs, "friction.model")?;
        if !m.is_stable() {
            return Err(LabError::Design("friction.model: unstable".into()));
        }
        for i in &self.inverses {
            i.to_inverse(fs)?;
        }
        Ok(())
    }
}

impl Design {
    /// The TVC configuration.
    pub fn tvc_config(&self) -> TvcConfig {
        self.tvc.config(self.fs)
    }

    /// The identified model (the loop after the generator).
    pub fn model(&self) -> Result<Zpk, LabError> {
        self.model.zpk.to_zpk(self.fs, "model")
    }

    /// The named inverse.
    pub fn inverse(&self, name: &str) -> Result<StableInverse, LabError> {
        self.inverses
            .iter()
            .find(|i| i.name == name)
            .ok_or_else(|| {
                LabError::Design(format!(
                    "the design has no '{name}' inverse (it has: {})",
                    self.inverses
                        .iter()
                        .map(|i| i.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?
            .to_inverse(self.fs)
    }

    /// The observer around the named inverse, if the design has a robustly stable one.
    pub fn observer(&self, inverse: &str) -> Result<Option<DobDesign>, LabError> {
        match self
            .observers
            .iter()
            .find(|o| o.inverse == inverse && o.passes)
        {
            Some(o) => Ok(Some(o.to_design(self.fs, &self.inverse(inverse)?)?)),
            None => Ok(None),
        }
    }

    /// Checks what a reader must be able to rely on.
    pub fn validate(&self) -> Result<(), LabError> {
        if self.format != FORMAT {
            return Err(LabError::Design(format!(
                "format is '{}', not '{FORMAT}': not a Sismo design file",
                self.format
            )));
        }
        if self.format_version != FORMAT_VERSION {
            return Err(LabError::Design(format!(
                "format_version {} is not {FORMAT_VERSION}, which this Sismo reads; make the design again with this Sismo",
                self.format_version
            )));
        }
        if !(self.fs.is_finite() && self.fs > 0.0 && self.fs <= 1e6) {
            return Err(LabError::Design(format!(
                "fs must lie in (0, 1e6] Hz, got {}",
                self.fs
            )));
        }
        sismo_core::control::Tvc::new(self.tvc_config())
            .map_err(|e| LabError::Design(format!("tvc: {e}")))?;
        self.generator_inverse
            .validate(self.fs)
            .map_err(|e| LabError::Design(format!("{e}")))?;
        if let Some(f) = &self.friction {
            f.validate(self.fs)?;
        }
        self.sensing
            .path
            .validate()
            .map_err(|e| LabError::Design(format!("{e}")))?;
        if let Some(p) = &self.precision {
            let known = if p.friction {
                self.friction
                    .as_ref()
                    .is_some_and(|f| f.inverses.iter().any(|i| i.name == p.inverse))
            } else {
                self.inverses.iter().any(|i| i.name == p.inverse)
            };
            if !known {
                return Err(LabError::Design(format!(
                    "precision.inverse '{}' is not one of the design's {}inverses",
                    p.inverse,
                    if p.friction {
                        "friction-conditioned "
                    } else {
                        ""
                    }
                )));
            }
        }
        let m = self.model()?;
        if !m.is_stable() {
            return Err(LabError::Design("model: unstable".into()));
        }
        for i in &self.inverses {
            i.to_inverse(self.fs)?;
        }
        for o in &self.observers {
            o.to_design(self.fs, &self.inverse(&o.inverse)?)?;
        }
        Ok(())
    }

    /// Writes the design as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<(), LabError> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| LabError::Design(format!("cannot serialise the design: {e}")))?;
        std::fs::write(path, text + "\n")
            .map_err(|e| LabError::Io(format!("cannot write {}: {e}", path.display())))
    }

    /// Reads and validates a design file.
    pub fn load(path: &Path) -> Result<Design, LabError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LabError::Io(format!("cannot read {}: {e}", path.display())))?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// Parses and validates the text of a design file; errors start with `origin`
    /// (the file's name).
    pub fn from_json(text: &str, origin: &str) -> Result<Design, LabError> {
        let bad = |e: serde_json::Error| {
            LabError::Design(format!(
                "{origin}: {e} (a design file is what the design procedure writes)"
            ))
        };
        // Format and version first: a file of another layout is named as such, not
        // by the first field it lacks.
        let v: serde_json::Value = serde_json::from_str(text).map_err(bad)?;
        let (format, version) = (v.get("format"), v.get("format_version"));
        if format.and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(LabError::Design(format!(
                "{origin}: format is {}, not \"{FORMAT}\": not a Sismo design file",
                format.map_or("missing".to_string(), |f| f.to_string())
            )));
        }
        if version.and_then(|n| n.as_u64()) != Some(FORMAT_VERSION as u64) {
            return Err(LabError::Design(format!(
                "{origin}: format_version {} is not {FORMAT_VERSION}, which this Sismo reads; make the design again with this Sismo",
                version.map_or("missing".to_string(), |n| n.to_string())
            )));
        }
        let d: Design = serde_json::from_value(v).map_err(bad)?;
        d.validate()
            .map_err(|e| LabError::Design(format!("{origin}: {e}")))?;
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sismo_core::signal::{Level, random};

    /// On the default rig's sensing path (anti-alias lag, the joint's shape) and a
    /// 2–45 Hz random reference: tracking the platform leaves the whole path on the
    /// measured index and nothing on the true one, tracking the sensor the reverse,
    /// and the balanced target splits it about evenly.
    #[test]
    fn the_sensing_floors_of_each_target() {
        let fs = 1000.0;
        let r = random(fs, 20.0, 2.0, 45.0, Level::Peak(0.5 * 9.80665), 0.25, 1).unwrap();
        let path = SensingPath::from_rig(&RigParams::default());
        let floors = |track| {
            SensingFile {
                path,
                track,
                share: None,
            }
            .floors(&r, fs)
        };
        let (pm, pt) = floors(Track::Platform);
        let (sm, st) = floors(Track::Sensor);
        let (bm, bt) = floors(Track::Balanced);
        let (pm, pt, sm, st, bm, bt) = (
            pm.unwrap(),
            pt.unwrap(),
            sm.unwrap(),
            st.unwrap(),
            bm.unwrap(),
            bt.unwrap(),
        );
        assert!(pt < 1e-9 && sm < 1e-9, "{pt} {sm}");
        assert!(pm > 0.08 && st > 0.08, "{pm} {st}");
        assert!((bm - bt).abs() < 0.1 * bm, "{bm} vs {bt}");
        assert!(bm < 0.6 * pm && bt < 0.6 * st, "{bm} {bt} vs {pm} {st}");
        // The target is what precision aims the sensor at.
        let t = SensingFile {
            path,
            track: Track::Balanced,
            share: None,
        }
        .target(&r, fs);
        assert_eq!(sismo_core::metrics::rms_index(&r, &t), Some(bm));
    }
}
