//! The reference options of the command line (`--reference`, `--band`, `--peak` …)
//! as a [`ReferenceSpec`] of the library, which builds it.

use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::signal::Level;
use sismo_lab::reference::{ReferenceSpec, Shape, parse_band};

/// g, for the edges only.
pub use sismo_core::signal::G;
/// A reference ready to run.
pub use sismo_lab::reference::Reference;

/// The acceleration reference to run.
#[derive(ClapArgs, Debug, Clone)]
pub struct RefArgs {
    /// random, multisine, sine, sweep, elcentro (1940, embedded), northridge
    /// (1994 aftershock, embedded), or a file: PEER .AT2 (in g), or CSV with a header
    /// whose first column is time and second the acceleration, each naming its unit:
    /// time_s, (s), time_ms, (ms); accel_g, (g), [g], accel_m_s2, (m/s^2), m/s²,
    /// (cm/s^2), gal, (mm/s^2). An acceleration column that names no unit is
    /// refused: give --units.
    #[arg(long, value_name = "KIND|FILE", default_value = "random")]
    pub reference: String,
    /// Band of random and multisine references, Hz; sweep from LO to HI.
    #[arg(long, value_name = "LO,HI", default_value = "2,45")]
    pub band: String,
    /// Peak acceleration in g: scales a synthetic reference or a record to it
    /// [default: 0.5 g for a synthetic reference; a record plays at its own peak].
    #[arg(long, value_name = "G")]
    pub peak: Option<f64>,
    /// RMS acceleration in g (random and multisine, instead of --peak).
    #[arg(long, value_name = "G", conflicts_with = "peak")]
    pub rms: Option<f64>,
    /// Duration of a synthetic reference, s.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub duration: f64,
    /// Frequency of a sine reference, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    pub frequency: f64,
    /// Time scale of a record (0.5 halves its duration, as in the paper).
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Seed of a random reference.
    #[arg(long, default_value_t = sismo_lab::settings::defaults::SEED)]
    pub seed: u64,
    /// Unit of a CSV record's acceleration column: g, m/s2, cm/s2 (gal) or mm/s2;
    /// overrides what its header says [default: the unit the header names].
    #[arg(long, value_name = "UNIT", value_parser = parse_units)]
    pub units: Option<sismo_lab::reference::AccelUnit>,
}

/// `--units UNIT`.
pub fn parse_units(s: &str) -> Result<sismo_lab::reference::AccelUnit, String> {
    s.parse()
}

fn band(s: &str) -> Result<(f64, f64)> {
    parse_band(s).ok_or_else(|| {
        user(format!(
            "--band takes LO,HI in Hz with 0 ≤ LO < HI, got '{s}'"
        ))
    })
}

impl RefArgs {
    /// The options as the library's specification.
    pub fn spec(&self) -> Result<ReferenceSpec> {
        let level = match (self.peak, self.rms) {
            (Some(p), _) => Some(Level::Peak(p * G)),
            (None, Some(r)) => Some(Level::Rms(r * G)),
            (None, None) => None,
        };
        // Only the shapes with a band parse it: a sine or a record ignores --band.
        let band_hz = match self.reference.as_str() {
            "random" | "multisine" | "sweep" => band(&self.band)?,
            _ => (0.0, 0.0),
        };
        let shape = Shape::named(&self.reference, band_hz, self.frequency, self.seed);
        Ok(ReferenceSpec {
            shape,
            level,
            duration_s: self.duration,
            time_scale: self.time_scale,
            units: self.units,
        })
    }
}
