//! The reference options of the command line (`--reference`, `--band`, `--peak` …)
//! as a [`ReferenceSpec`] of the library, which builds it.

use crate::cli::error::{lab, user};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::signal::Level;
use sismo_lab::reference::{Record, ReferenceSpec, Shape, build};

/// g, for the edges only.
pub use sismo_core::signal::G;
/// A reference ready to run.
pub use sismo_lab::reference::Reference;

/// The acceleration reference to run.
#[derive(ClapArgs, Debug, Clone)]
pub struct RefArgs {
    /// random, multisine, sine, sweep, elcentro (1940, embedded), northridge
    /// (1994 aftershock, embedded), or a file: PEER .AT2, or CSV with a header whose
    /// first column is time in s and second the acceleration — in m/s² when its name
    /// ends in _m_s2, in g otherwise (name it _g to say so).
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
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn band(s: &str) -> Result<(f64, f64)> {
    let p: Vec<&str> = s.split(',').map(str::trim).collect();
    let parse = |v: &str| v.parse::<f64>().ok().filter(|x| x.is_finite());
    match (
        p.len(),
        p.first().and_then(|v| parse(v)),
        p.get(1).and_then(|v| parse(v)),
    ) {
        (2, Some(a), Some(b)) if a >= 0.0 && b > a => Ok((a, b)),
        _ => Err(user(format!(
            "--band takes LO,HI in Hz with 0 ≤ LO < HI, got '{s}'"
        ))),
    }
}

impl RefArgs {
    /// The options as the library's specification.
    pub fn spec(&self) -> Result<ReferenceSpec> {
        let level = match (self.peak, self.rms) {
            (Some(p), _) => Some(Level::Peak(p * G)),
            (None, Some(r)) => Some(Level::Rms(r * G)),
            (None, None) => None,
        };
        let shape = match self.reference.as_str() {
            "random" => Shape::Random {
                band_hz: band(&self.band)?,
                seed: self.seed,
            },
            "multisine" => Shape::Multisine {
                band_hz: band(&self.band)?,
            },
            "sine" => Shape::Sine {
                frequency_hz: self.frequency,
            },
            "sweep" => Shape::Sweep {
                band_hz: band(&self.band)?,
            },
            other => Shape::Record(Record::from_name(other)),
        };
        Ok(ReferenceSpec {
            shape,
            level,
            duration_s: self.duration,
            time_scale: self.time_scale,
        })
    }

    /// Builds the reference at `fs` Hz, in m/s²; what the reader assumed is said on
    /// stderr.
    pub fn build(&self, fs: f64) -> Result<Reference> {
        let r = build(&self.spec()?, fs).map_err(lab)?;
        for n in &r.notes {
            eprintln!("note: {n}");
        }
        Ok(r)
    }
}
