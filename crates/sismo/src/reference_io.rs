//! Building a reference from command-line arguments.

use crate::cli::error::user;
use crate::table::{read_columns, read_header};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::signal::{
    Level, cosine_taper, multisine, parse_at2, random, record_to_reference, scale_to, sine, sweep,
};
use std::path::Path;

/// g, for the edges only.
pub use sismo_core::signal::G;

const ELCENTRO: &str =
    include_str!("../../../assets/ground-motions/RSN6_IMPVALL.I_I-ELC180-hor1.AT2");
const NORTHRIDGE: &str =
    include_str!("../../../assets/ground-motions/RSN1690_NORTH151_SYL360-hor2.AT2");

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

/// A reference ready to run.
pub struct Reference {
    /// Acceleration per tick, m/s².
    pub values: Vec<f64>,
    /// What it is, for reports.
    pub description: String,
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

/// Unit of a record column from its name's suffix: `_m_s2` (or `m/s2`, `m/s^2`)
/// is m/s², `_g` (or `(g)`) is g; a name without a unit is read as g, as documented,
/// and said on stderr. Returns the factor to g.
fn column_unit_to_g(path: &Path, name: &str) -> f64 {
    let n = name.to_ascii_lowercase();
    if n.ends_with("_m_s2") || n.ends_with("m/s2") || n.ends_with("m/s^2") || n.ends_with("(m/s2)")
    {
        1.0 / G
    } else if n.ends_with("_g") || n.ends_with("(g)") || n == "g" {
        1.0
    } else {
        eprintln!(
            "note: {}: column '{name}' names no unit; read as g (name it accel_g or accel_m_s2 to say)",
            path.display()
        );
        1.0
    }
}

fn record_from_csv(path: &Path) -> Result<(f64, Vec<f64>)> {
    let names = read_header(path)?;
    if names.len() < 2 {
        return Err(user(format!(
            "{}: a record CSV needs a header and two columns (time in s, acceleration in g or m/s²); found {} column(s)",
            path.display(),
            names.len()
        )));
    }
    let to_g = column_unit_to_g(path, &names[1]);
    let c = read_columns(path, &[&names[0], &names[1]])?;
    let (t, a) = (&c.data[0], &c.data[1]);
    if t.len() < 2 {
        return Err(user(format!(
            "{}: the record needs at least 2 samples",
            path.display()
        )));
    }
    let dt = t[1] - t[0];
    if dt.is_nan() || dt <= 0.0 {
        return Err(user(format!(
            "{}: time must increase (line 3)",
            path.display()
        )));
    }
    for k in 1..t.len() {
        if ((t[k] - t[k - 1]) - dt).abs() > 1e-6 * dt.max(1e-9) + 1e-9 {
            return Err(user(format!(
                "{}: the time step changes at line {} ({} s instead of {dt} s); resample the record to a uniform step",
                path.display(),
                k + 2,
                t[k] - t[k - 1]
            )));
        }
    }
    Ok((dt, a.iter().map(|v| v * to_g).collect()))
}

impl RefArgs {
    /// Builds the reference at `fs` Hz, in m/s².
    pub fn build(&self, fs: f64) -> Result<Reference> {
        let level = match (self.peak, self.rms) {
            (Some(p), _) => {
                if !(p.is_finite() && p > 0.0 && p <= 20.0) {
                    return Err(user(format!("--peak must lie in (0, 20] g, got {p}")));
                }
                Some(Level::Peak(p * G))
            }
            (None, Some(r)) => {
                if !(r.is_finite() && r > 0.0 && r <= 10.0) {
                    return Err(user(format!("--rms must lie in (0, 10] g, got {r}")));
                }
                Some(Level::Rms(r * G))
            }
            (None, None) => None,
        };
        if !(self.time_scale.is_finite() && self.time_scale > 0.0 && self.time_scale <= 10.0) {
            return Err(user(format!(
                "--time-scale must lie in (0, 10], got {}",
                self.time_scale
            )));
        }
        let synthetic_level = level.unwrap_or(Level::Peak(0.5 * G));
        let lvl_text = match synthetic_level {
            Level::Peak(p) => format!("peak {:.3} g", p / G),
            Level::Rms(r) => format!("RMS {:.3} g", r / G),
        };
        let (values, description) = match self.reference.as_str() {
            "random" => {
                let (lo, hi) = band(&self.band)?;
                let v = random(fs, self.duration, lo, hi, synthetic_level, 0.25, self.seed)?;
                (
                    v,
                    format!(
                        "random {lo}–{hi} Hz, {lvl_text}, {} s, seed {}",
                        self.duration, self.seed
                    ),
                )
            }
            "multisine" => {
                let (lo, hi) = band(&self.band)?;
                let mut v = multisine(fs, self.duration, 2.0, lo, hi, synthetic_level)?;
                cosine_taper(&mut v, (0.25 * fs) as usize);
                (
                    v,
                    format!(
                        "Schroeder multisine {lo}–{hi} Hz, {lvl_text}, {} s",
                        self.duration
                    ),
                )
            }
            "sine" => {
                let amp = match synthetic_level {
                    Level::Peak(p) => p,
                    Level::Rms(r) => r * std::f64::consts::SQRT_2,
                };
                let v = sine(fs, self.duration, self.frequency, amp, 0.25)?;
                (
                    v,
                    format!(
                        "sine {} Hz, peak {:.3} g, {} s",
                        self.frequency,
                        amp / G,
                        self.duration
                    ),
                )
            }
            "sweep" => {
                let (lo, hi) = band(&self.band)?;
                let amp = match synthetic_level {
                    Level::Peak(p) => p,
                    Level::Rms(r) => r * std::f64::consts::SQRT_2,
                };
                let v = sweep(fs, self.duration, lo.max(0.1), hi, amp, 0.25)?;
                (
                    v,
                    format!(
                        "log sweep {}–{hi} Hz, peak {:.3} g, {} s",
                        lo.max(0.1),
                        amp / G,
                        self.duration
                    ),
                )
            }
            other => {
                let (name, dt, vals) = match other {
                    "elcentro" => {
                        let r = parse_at2(ELCENTRO)?;
                        (format!("El Centro 1940 ({})", r.event), r.dt, r.values_g)
                    }
                    "northridge" => {
                        let r = parse_at2(NORTHRIDGE)?;
                        (format!("Northridge 1994 ({})", r.event), r.dt, r.values_g)
                    }
                    path => {
                        let p = Path::new(path);
                        if !p.exists() {
                            return Err(user(format!(
                                "--reference '{path}': no such file, and not one of random, multisine, sine, sweep, elcentro, northridge"
                            )));
                        }
                        if path.to_ascii_lowercase().ends_with(".at2") {
                            let text = std::fs::read_to_string(p)
                                .map_err(|e| user(format!("cannot read {path}: {e}")))?;
                            let r = parse_at2(&text).map_err(|e| user(format!("{path}: {e}")))?;
                            (format!("{path} ({})", r.event), r.dt, r.values_g)
                        } else {
                            let (dt, v) = record_from_csv(p)?;
                            (path.to_string(), dt, v)
                        }
                    }
                };
                let dt_scaled = dt * self.time_scale;
                let mut v = record_to_reference(&vals, dt, self.time_scale, fs)?;
                if (v.len() as f64) < 0.5 * fs {
                    return Err(user(format!(
                        "{name}: the record lasts {:.3} s at time scale {}; a test needs at least 0.5 s",
                        v.len() as f64 / fs,
                        self.time_scale
                    )));
                }
                // What is left once the baseline is removed must move the table.
                let left = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                if left <= 1e-6 * G {
                    return Err(user(format!(
                        "{name}: the record's peak is {:.3e} g after baseline correction: there is nothing to play (is the acceleration column the right one, and in g or m/s²?)",
                        left / G
                    )));
                }
                if let Some(l) = level {
                    scale_to(&mut v, l)?;
                }
                let peak = v.iter().map(|x| x.abs()).fold(0.0, f64::max) / G;
                (
                    v,
                    format!(
                        "{name}, time scale {}, {:.2} s, peak {peak:.3} g",
                        self.time_scale,
                        vals.len() as f64 * dt_scaled
                    ),
                )
            }
        };
        Ok(Reference {
            values,
            description,
        })
    }
}
