//! The settings of the design procedure ([`crate::procedure::design`]) with their
//! defaults, the tuned TVC it hands on, and the H1 segment length every
//! identification uses.

use crate::design::{Track, TuningSummary};
use sismo_core::control::tvc_tune::{TuneMode, TuneReport};
use sismo_core::control::{GeneratorInverseSpec, Gsig, QFilter, TvcConfig};
use sismo_core::signal::G;

/// The defaults every front end reads (a command line's flags take their
/// defaults from here and from [`DesignSettings::default`]).
pub mod defaults {
    /// Seed of the design's tests and of a random reference.
    pub const SEED: u64 = 1;
    /// Seed of the twin's sensor noise in a run.
    pub const NOISE_SEED: u64 = 7;
    /// Identification test length, s.
    pub const IDENT_DURATION_S: f64 = 120.0;
    /// Identification test peak, g.
    pub const IDENT_PEAK_G: f64 = 0.5;
    /// The observer Q's bandwidth f_b, Hz.
    pub const Q_FB_HZ: f64 = 30.0;
    /// The observer Q's damping ξ.
    pub const Q_XI: f64 = 0.7;
    /// The observer's band-pass high-pass corner, Hz.
    pub const Q_HP_HZ: f64 = 1.0;
    /// Each validation run of precision's candidates, s.
    pub const VALIDATION_DURATION_S: f64 = 20.0;
    /// The friction test, s.
    pub const FRICTION_DURATION_S: f64 = 40.0;
    /// Peak of a synthetic reference, g.
    pub const REFERENCE_PEAK_G: f64 = 0.5;
}

/// Settings of [`design`].
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSettings {
    /// Seed of the identification excitation (and of the twin's noise during it).
    pub seed: u64,
    /// TVC reference generator.
    pub gsig: Gsig,
    /// How to choose the TVC gains on the twin (a rig is always tuned from
    /// measured responses).
    pub tune: TuneMode,
    /// Identification test length, s (the experiment's 120 s by default).
    pub ident_duration_s: f64,
    /// Identification test peak, m/s² (0.5 g by default).
    pub ident_peak_m_s2: f64,
    /// Identification band, Hz (2–100 Hz, capped at 0.45·fs).
    pub ident_band_hz: (f64, f64),
    /// The observer's Q (band-pass, f_b 30 Hz, ξ 0.7, high-pass 1 Hz by default).
    pub q: QFilter,
    /// Preview of the exact inverse, samples.
    pub exact_preview: usize,
    /// Tune from measured responses even on the twin (a rig always is).
    pub measured_tuning: bool,
    /// The conservative displacement gain of the measured tuning's first loop, 1/m.
    pub initial_kfd: f64,
    /// The regularised generator inverse after the feedforward controllers.
    pub generator_inverse: GeneratorInverseSpec,
    /// Length of each validation run that chooses `precision`'s feedforward, s
    /// (0 skips them, and `precision` is then not offered).
    pub validation_duration_s: f64,
    /// Length of the friction test, s (a slow test, on a table that reports its
    /// chamber pressures; its result offers friction-compensated candidates to
    /// `precision`); 0 skips it.
    pub friction_duration_s: f64,
    /// What `precision` makes follow the reference.
    pub track: Track,
}

impl Default for DesignSettings {
    fn default() -> Self {
        DesignSettings {
            seed: defaults::SEED,
            gsig: Gsig::DAMPED,
            tune: TuneMode::Auto,
            ident_duration_s: defaults::IDENT_DURATION_S,
            ident_peak_m_s2: defaults::IDENT_PEAK_G * G,
            ident_band_hz: (2.0, 100.0),
            q: QFilter::BandPass {
                fb_hz: defaults::Q_FB_HZ,
                xi: defaults::Q_XI,
                hp_hz: defaults::Q_HP_HZ,
            },
            exact_preview: 20,
            measured_tuning: false,
            initial_kfd: 50.0,
            generator_inverse: GeneratorInverseSpec::default(),
            validation_duration_s: defaults::VALIDATION_DURATION_S,
            friction_duration_s: defaults::FRICTION_DURATION_S,
            track: Track::Auto,
        }
    }
}

/// The chosen TVC and how.
#[derive(Debug, Clone)]
pub struct Tuned {
    /// The configuration.
    pub config: TvcConfig,
    /// The model's predictions for it.
    pub report: TuneReport,
    /// For the design file.
    pub summary: TuningSummary,
}

/// H1 segment length: about 2 s of data (a power of two), halved for short tests
/// until at least 50 averages enter (Hann, 50 % overlap), never below 256 samples.
pub fn segment_length(fs: f64, duration_s: f64) -> usize {
    let mut n = ((2.048 * fs).log2().round().exp2() as usize).max(256);
    while n > 256 && (2.0 * duration_s * fs / n as f64) < 50.0 {
        n /= 2;
    }
    n
}
