//! References: what the table is asked to follow, built at the rig's rate and
//! checked against its limits before anything moves.
//!
//! A [`ReferenceSpec`] names a synthetic signal (random, Schroeder multisine, sine,
//! log sweep) or a ground-motion record (the embedded El Centro 1940 and
//! Northridge 1994 records, a PEER `.AT2` file, or a CSV file of time and
//! acceleration), with its level and, for a record, its time scale. [`build`] turns
//! it into samples at `fs` Hz in m/s²; [`check_against`] runs them through the TVC's
//! reference generator(s) and refuses a reference the rig cannot play with a
//! [`LimitsRefusal`] that says by how much to scale it.
//!
//! ```
//! use sismo_lab::reference::{ReferenceSpec, Shape, build};
//! let spec = ReferenceSpec { duration_s: 2.0, ..ReferenceSpec::new(Shape::Random { band_hz: (2.0, 45.0), seed: 1 }) };
//! let r = build(&spec, 1000.0).unwrap();
//! assert_eq!(r.values.len(), 2000);
//! ```

use crate::columns::{read_columns, read_header};
use crate::error::{LabError, LimitsRefusal};
use sismo_core::control::{Gsig, LimitsPreview, preview_limits};
use sismo_core::plant::LimitParams;
use sismo_core::signal::{
    G, Level, cosine_taper, multisine, parse_at2, random, record_to_reference, scale_to, sine,
    sweep,
};
use std::path::{Path, PathBuf};

/// El Centro 1940, Imperial Valley, component 180 (PEER NGA-West2 RSN 6).
pub const ELCENTRO_AT2: &str =
    include_str!("../../../assets/ground-motions/RSN6_IMPVALL.I_I-ELC180-hor1.AT2");
/// Northridge 1994 aftershock, Sylmar, component 360 (PEER NGA-West2 RSN 1690).
pub const NORTHRIDGE_AT2: &str =
    include_str!("../../../assets/ground-motions/RSN1690_NORTH151_SYL360-hor2.AT2");

/// The taper at both ends of a synthetic reference, s.
pub const SYNTHETIC_TAPER_S: f64 = 0.25;
/// The level of a synthetic reference when none is given: 0.5 g peak.
pub const DEFAULT_SYNTHETIC_PEAK_M_S2: f64 = 0.5 * G;
/// Largest peak a reference may be scaled to, m/s² (20 g).
pub const MAX_PEAK_M_S2: f64 = 20.0 * G;
/// Largest RMS a reference may be scaled to, m/s² (10 g).
pub const MAX_RMS_M_S2: f64 = 10.0 * G;
/// Largest time scale of a record.
pub const MAX_TIME_SCALE: f64 = 10.0;
/// The shortest test, s.
pub const MIN_TEST_S: f64 = 0.5;

/// A ground-motion record.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// El Centro 1940 (embedded).
    ElCentro,
    /// The Northridge 1994 aftershock (embedded).
    Northridge,
    /// A PEER `.AT2` file.
    At2(PathBuf),
    /// A CSV file with a header: time in s first, acceleration second (m/s² when
    /// its name ends in `_m_s2` or `m/s2`, g otherwise).
    Csv(PathBuf),
}

/// The unit of a record's acceleration column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelUnit {
    /// Standard gravity, g (9.80665 m/s²).
    G,
    /// m/s².
    MetrePerS2,
    /// cm/s² (gal).
    CentimetrePerS2,
    /// mm/s².
    MillimetrePerS2,
}

impl AccelUnit {
    /// The names a caller may give: `g`, `m/s2`, `cm/s2`, `mm/s2`.
    pub const NAMES: &'static str = "g, m/s2, cm/s2 (gal) or mm/s2";

    /// Factor from this unit to g.
    pub fn to_g(self) -> f64 {
        match self {
            AccelUnit::G => 1.0,
            AccelUnit::MetrePerS2 => 1.0 / G,
            AccelUnit::CentimetrePerS2 => 0.01 / G,
            AccelUnit::MillimetrePerS2 => 0.001 / G,
        }
    }

    /// The unit as written in reports.
    pub fn symbol(self) -> &'static str {
        match self {
            AccelUnit::G => "g",
            AccelUnit::MetrePerS2 => "m/s²",
            AccelUnit::CentimetrePerS2 => "cm/s²",
            AccelUnit::MillimetrePerS2 => "mm/s²",
        }
    }

    /// The unit a column's name states, from its ending: `_g`, `(g)`, `[g]`;
    /// `_m_s2`, `_ms2`, `(m/s^2)`, `(m/s2)`, `m/s²`; `_cm_s2`, `(cm/s^2)`, `gal`;
    /// `_mm_s2`, `(mm/s^2)` (case and the spaces before a bracket ignored).
    /// `None` when it states none.
    pub fn of_column(name: &str) -> Option<AccelUnit> {
        let n = name.trim().to_lowercase();
        // The unit inside a trailing bracket; else an underscore suffix; else the
        // last word (the whole name when it is one word).
        let bracket = |open: char, close: char| {
            n.strip_suffix(close)
                .and_then(|h| h.rsplit_once(open).map(|(_, u)| u.trim().to_string()))
        };
        let unit = if let Some(inner) = bracket('(', ')').or_else(|| bracket('[', ']')) {
            inner
        } else if let Some(u) = ["_m_s2", "_ms2", "_cm_s2", "_mm_s2", "_gal", "_g"]
            .iter()
            .find(|u| n.ends_with(*u))
        {
            u.trim_start_matches('_').to_string()
        } else {
            n.rsplit(char::is_whitespace)
                .next()
                .unwrap_or("")
                .to_string()
        };
        match unit.as_str() {
            "g" => Some(AccelUnit::G),
            "m/s^2" | "m/s2" | "m/s²" | "m_s2" | "ms2" | "m·s^-2" | "m·s⁻²" | "m/s/s" => {
                Some(AccelUnit::MetrePerS2)
            }
            "cm/s^2" | "cm/s2" | "cm/s²" | "cm_s2" | "gal" => Some(AccelUnit::CentimetrePerS2),
            "mm/s^2" | "mm/s2" | "mm/s²" | "mm_s2" => Some(AccelUnit::MillimetrePerS2),
            _ => None,
        }
    }
}

impl std::str::FromStr for AccelUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_lowercase().as_str() {
            "g" => Ok(AccelUnit::G),
            "m/s2" | "m/s^2" | "m/s²" | "m_s2" => Ok(AccelUnit::MetrePerS2),
            "cm/s2" | "cm/s^2" | "cm/s²" | "gal" => Ok(AccelUnit::CentimetrePerS2),
            "mm/s2" | "mm/s^2" | "mm/s²" => Ok(AccelUnit::MillimetrePerS2),
            other => Err(format!(
                "unknown unit '{other}' (one of {})",
                AccelUnit::NAMES
            )),
        }
    }
}

/// The unit of a record's time column from its name: `_s`, `(s)`, `[s]` are
/// seconds, `_ms`, `(ms)`, `[ms]` milliseconds; `None` when it states none.
/// Returns the factor to seconds.
pub fn time_unit_of_column(name: &str) -> Option<f64> {
    let n: String = name.trim().to_lowercase().replace(' ', "");
    if n.ends_with("_ms") || n.ends_with("(ms)") || n.ends_with("[ms]") {
        Some(1e-3)
    } else if n.ends_with("_s") || n.ends_with("(s)") || n.ends_with("[s]") || n.ends_with("(sec)")
    {
        Some(1.0)
    } else {
        None
    }
}

impl Record {
    /// A record named on a command line: `elcentro`, `northridge`, or a path
    /// (`.AT2` read as PEER, anything else as CSV).
    pub fn from_name(name: &str) -> Record {
        match name {
            "elcentro" => Record::ElCentro,
            "northridge" => Record::Northridge,
            path if path.to_ascii_lowercase().ends_with(".at2") => Record::At2(path.into()),
            path => Record::Csv(path.into()),
        }
    }
}

/// The signal's shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Band-limited Gaussian noise.
    Random {
        /// Band, Hz.
        band_hz: (f64, f64),
        /// Seed.
        seed: u64,
    },
    /// Schroeder-phased multisine on a 0.5 Hz grid.
    Multisine {
        /// Band, Hz.
        band_hz: (f64, f64),
    },
    /// A sine.
    Sine {
        /// Frequency, Hz.
        frequency_hz: f64,
    },
    /// A logarithmic sweep.
    Sweep {
        /// From, to, Hz.
        band_hz: (f64, f64),
    },
    /// A ground-motion record.
    Record(Record),
}

/// A reference to build: the shape, its level, length and time scale.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSpec {
    /// What signal.
    pub shape: Shape,
    /// Peak or RMS acceleration, m/s² [default: a synthetic reference at 0.5 g
    /// peak; a record at its own level].
    pub level: Option<Level>,
    /// Length of a synthetic reference, s.
    pub duration_s: f64,
    /// Time scale of a record (0.5 halves its duration, as in the paper).
    pub time_scale: f64,
    /// The unit of a CSV record's acceleration column, overriding its header
    /// [default: the unit the header names; a header that names none is refused].
    pub units: Option<AccelUnit>,
}

impl Shape {
    /// The shape a name asks for (`random`, `multisine`, `sine`, `sweep`, or a
    /// record: see [`Record::from_name`]), with the band (random, multisine and
    /// sweep), the frequency (sine) and the seed (random) it takes.
    pub fn named(name: &str, band_hz: (f64, f64), frequency_hz: f64, seed: u64) -> Shape {
        match name {
            "random" => Shape::Random { band_hz, seed },
            "multisine" => Shape::Multisine { band_hz },
            "sine" => Shape::Sine { frequency_hz },
            "sweep" => Shape::Sweep { band_hz },
            other => Shape::Record(Record::from_name(other)),
        }
    }
}

/// A band `LO,HI` in Hz with 0 ≤ LO < HI, as a study file or a command line
/// writes it.
pub fn parse_band(s: &str) -> Option<(f64, f64)> {
    let p: Vec<&str> = s.split(',').map(str::trim).collect();
    let parse = |v: &str| v.parse::<f64>().ok().filter(|x| x.is_finite());
    match (
        p.len(),
        p.first().and_then(|v| parse(v)),
        p.get(1).and_then(|v| parse(v)),
    ) {
        (2, Some(a), Some(b)) if a >= 0.0 && b > a => Some((a, b)),
        _ => None,
    }
}

impl ReferenceSpec {
    /// `shape` with the defaults: its own level, 10 s, time scale 1.
    pub fn new(shape: Shape) -> ReferenceSpec {
        ReferenceSpec {
            shape,
            level: None,
            duration_s: 10.0,
            time_scale: 1.0,
            units: None,
        }
    }
}

/// A reference ready to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Acceleration per tick, m/s².
    pub values: Vec<f64>,
    /// What it is, for reports.
    pub description: String,
    /// What the reader noticed and assumed.
    pub notes: Vec<String>,
    /// The unit a record was read in and where that came from (`g (PEER AT2)`,
    /// `m/s² (column 'Acceleration (m/s^2)')`); none for a synthetic reference.
    pub unit: Option<String>,
}

fn setting(name: &'static str, allowed: &str, value: f64) -> LabError {
    // A value converted from g and back shows as it was typed.
    let shown = (value * 1e9).round() / 1e9;
    LabError::Setting {
        name,
        allowed: allowed.into(),
        value: if shown.is_finite() { shown } else { value }.to_string(),
    }
}

fn band_ok(name: &'static str, (lo, hi): (f64, f64)) -> Result<(f64, f64), LabError> {
    if lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo {
        Ok((lo, hi))
    } else {
        Err(LabError::Setting {
            name,
            allowed: "LO,HI in Hz with 0 ≤ LO < HI".into(),
            value: format!("{lo},{hi}"),
        })
    }
}

fn core(context: &str) -> impl FnOnce(sismo_core::Error) -> LabError {
    LabError::core(context)
}

/// Builds the reference at `fs` Hz, in m/s².
pub fn build(spec: &ReferenceSpec, fs: f64) -> Result<Reference, LabError> {
    match spec.level {
        Some(Level::Peak(p)) if !(p.is_finite() && p > 0.0 && p <= MAX_PEAK_M_S2) => {
            return Err(setting("peak", "(0, 20] g", p / G));
        }
        Some(Level::Rms(r)) if !(r.is_finite() && r > 0.0 && r <= MAX_RMS_M_S2) => {
            return Err(setting("rms", "(0, 10] g", r / G));
        }
        _ => {}
    }
    let ts = spec.time_scale;
    if !(ts.is_finite() && ts > 0.0 && ts <= MAX_TIME_SCALE) {
        return Err(setting("time_scale", "(0, 10]", ts));
    }
    let synthetic_level = spec
        .level
        .unwrap_or(Level::Peak(DEFAULT_SYNTHETIC_PEAK_M_S2));
    let lvl_text = match synthetic_level {
        Level::Peak(p) => format!("peak {:.3} g", p / G),
        Level::Rms(r) => format!("RMS {:.3} g", r / G),
    };
    let amplitude = match synthetic_level {
        Level::Peak(p) => p,
        Level::Rms(r) => r * std::f64::consts::SQRT_2,
    };
    let dur = spec.duration_s;
    let taper = SYNTHETIC_TAPER_S;
    let (values, description, notes) = match &spec.shape {
        Shape::Random { band_hz, seed } => {
            let (lo, hi) = band_ok("band", *band_hz)?;
            let v = random(fs, dur, lo, hi, synthetic_level, taper, *seed)
                .map_err(core("random reference"))?;
            let d = format!("random {lo}–{hi} Hz, {lvl_text}, {dur} s, seed {seed}");
            (v, d, Vec::new())
        }
        Shape::Multisine { band_hz } => {
            let (lo, hi) = band_ok("band", *band_hz)?;
            let mut v = multisine(fs, dur, 2.0, lo, hi, synthetic_level)
                .map_err(core("multisine reference"))?;
            cosine_taper(&mut v, (taper * fs) as usize);
            let d = format!("Schroeder multisine {lo}–{hi} Hz, {lvl_text}, {dur} s");
            (v, d, Vec::new())
        }
        Shape::Sine { frequency_hz } => {
            let v =
                sine(fs, dur, *frequency_hz, amplitude, taper).map_err(core("sine reference"))?;
            let d = format!(
                "sine {frequency_hz} Hz, peak {:.3} g, {dur} s",
                amplitude / G
            );
            (v, d, Vec::new())
        }
        Shape::Sweep { band_hz } => {
            let (lo, hi) = band_ok("band", *band_hz)?;
            let lo = lo.max(0.1);
            let v = sweep(fs, dur, lo, hi, amplitude, taper).map_err(core("sweep reference"))?;
            let d = format!(
                "log sweep {lo}–{hi} Hz, peak {:.3} g, {dur} s",
                amplitude / G
            );
            (v, d, Vec::new())
        }
        Shape::Record(rec) => {
            let (v, d, notes, unit) = record(rec, spec.level, spec.units, ts, fs)?;
            return Ok(Reference {
                values: v,
                description: d,
                notes,
                unit: Some(unit),
            });
        }
    };
    Ok(Reference {
        values,
        description,
        notes,
        unit: None,
    })
}

/// A record at `fs` after baseline correction, scaled to `level` if given; with
/// the unit it was read in (`units` overrides a CSV header's).
fn record(
    rec: &Record,
    level: Option<Level>,
    units: Option<AccelUnit>,
    time_scale: f64,
    fs: f64,
) -> Result<(Vec<f64>, String, Vec<String>, String), LabError> {
    let mut notes = Vec::new();
    let at2_unit = "g (PEER AT2)".to_string();
    let (name, dt, vals, unit) = match rec {
        Record::ElCentro => {
            let r = parse_at2(ELCENTRO_AT2).map_err(core("El Centro"))?;
            (
                format!("El Centro 1940 ({})", r.event),
                r.dt,
                r.values_g,
                at2_unit,
            )
        }
        Record::Northridge => {
            let r = parse_at2(NORTHRIDGE_AT2).map_err(core("Northridge"))?;
            (
                format!("Northridge 1994 ({})", r.event),
                r.dt,
                r.values_g,
                at2_unit,
            )
        }
        Record::At2(p) | Record::Csv(p) => {
            let path = p.display().to_string();
            if !p.exists() {
                return Err(LabError::Input(format!(
                    "reference '{path}': no such file, and not one of random, multisine, sine, sweep, elcentro, northridge"
                )));
            }
            if matches!(rec, Record::At2(_)) {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| LabError::Input(format!("cannot read {path}: {e}")))?;
                let r = parse_at2(&text).map_err(|e| LabError::Input(format!("{path}: {e}")))?;
                (format!("{path} ({})", r.event), r.dt, r.values_g, at2_unit)
            } else {
                let (dt, v, unit) = record_from_csv(p, units, &mut notes)?;
                (path, dt, v, unit)
            }
        }
    };
    let dt_scaled = dt * time_scale;
    let mut v = record_to_reference(&vals, dt, time_scale, fs).map_err(core(&name))?;
    if (v.len() as f64) < MIN_TEST_S * fs {
        return Err(LabError::Input(format!(
            "{name}: the record lasts {:.3} s at time scale {time_scale}; a test needs at least 0.5 s",
            v.len() as f64 / fs,
        )));
    }
    // What is left once the baseline is removed must move the table.
    let left = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if left <= 1e-6 * G {
        return Err(LabError::Input(format!(
            "{name}: the record's peak is {:.3e} g after baseline correction (read in {unit}): there is nothing to play (is the acceleration column the right one, and its unit?)",
            left / G
        )));
    }
    if let Some(l) = level {
        scale_to(&mut v, l).map_err(core(&name))?;
    }
    let peak = v.iter().map(|x| x.abs()).fold(0.0, f64::max) / G;
    let description = format!(
        "{name}, time scale {time_scale}, {:.2} s, peak {peak:.3} g",
        vals.len() as f64 * dt_scaled
    );
    Ok((v, description, notes, unit))
}

fn record_from_csv(
    path: &Path,
    units: Option<AccelUnit>,
    notes: &mut Vec<String>,
) -> Result<(f64, Vec<f64>, String), LabError> {
    let names = read_header(path)?;
    if names.len() < 2 {
        return Err(LabError::Input(format!(
            "{}: a record CSV needs a header and two columns (time, then acceleration, each naming its unit: time_s, accel_g); found {} column(s)",
            path.display(),
            names.len()
        )));
    }
    let column = &names[1];
    let (unit, unit_text) = match (units, AccelUnit::of_column(column)) {
        (Some(u), Some(h)) if u != h => {
            notes.push(format!(
                "{}: column '{column}' names {} but the record is read in {}, as asked",
                path.display(),
                h.symbol(),
                u.symbol()
            ));
            (
                u,
                format!(
                    "{} (as asked; the column '{column}' names {})",
                    u.symbol(),
                    h.symbol()
                ),
            )
        }
        (Some(u), _) => (u, format!("{} (as asked, column '{column}')", u.symbol())),
        (None, Some(h)) => (h, format!("{} (column '{column}')", h.symbol())),
        (None, None) => {
            return Err(LabError::UnknownUnit {
                file: path.display().to_string(),
                column: column.clone(),
            });
        }
    };
    let to_g = unit.to_g();
    let time_factor = match time_unit_of_column(&names[0]) {
        Some(f) => f,
        None => {
            notes.push(format!(
                "{}: time column '{}' names no unit; read in seconds (name it time_s or time_ms to say)",
                path.display(),
                names[0]
            ));
            1.0
        }
    };
    let c = read_columns(path, &[&names[0], &names[1]])?;
    let t: Vec<f64> = c.data[0].iter().map(|v| v * time_factor).collect();
    let a = &c.data[1];
    if t.len() < 2 {
        return Err(LabError::Input(format!(
            "{}: the record needs at least 2 samples",
            path.display()
        )));
    }
    let dt = t[1] - t[0];
    if dt.is_nan() || dt <= 0.0 {
        return Err(LabError::Input(format!(
            "{}: time must increase (line 3)",
            path.display()
        )));
    }
    for k in 1..t.len() {
        if ((t[k] - t[k - 1]) - dt).abs() > 1e-6 * dt.max(1e-9) + 1e-9 {
            return Err(LabError::Input(format!(
                "{}: the time step changes at line {} ({} s instead of {dt} s); resample the record to a uniform step",
                path.display(),
                k + 2,
                t[k] - t[k - 1]
            )));
        }
    }
    Ok((dt, a.iter().map(|v| v * to_g).collect(), unit_text))
}

/// Checks `reference` (at `fs`) against the rig's stroke, velocity and
/// acceleration limits through each generator of `generators` — the TVC's own,
/// and the effective one of a controller that inverts it, which restores the
/// reference's long-period motion. Returns the most demanding preview, or a
/// [`LabError::Limits`] refusal with the scale that would fit all of them.
pub fn check_against(
    limits: &LimitParams,
    fs: f64,
    reference: &Reference,
    generators: &[Gsig],
) -> Result<LimitsPreview, LabError> {
    let mut worst: Option<LimitsPreview> = None;
    for g in generators {
        let pv = preview_limits(
            &reference.values,
            fs,
            *g,
            limits.stroke_m,
            limits.velocity_m_per_s,
            limits.accel_m_s2,
        )
        .map_err(core("limits preview"))?;
        if worst.is_none_or(|w| pv.scale_to_fit < w.scale_to_fit) {
            worst = Some(pv);
        }
    }
    let pv = worst
        .ok_or_else(|| LabError::Internal("no generator to check the reference with".into()))?;
    if pv.fits() {
        return Ok(pv);
    }
    let beyond = [
        ("stroke", pv.peak_disp_m / limits.stroke_m),
        ("velocity", pv.peak_vel_m_s / limits.velocity_m_per_s),
        ("acceleration", pv.peak_accel_m_s2 / limits.accel_m_s2),
    ]
    .into_iter()
    .filter(|(_, f)| *f > 1.0)
    .collect();
    Err(LabError::Limits(Box::new(LimitsRefusal {
        description: reference.description.clone(),
        preview: pv,
        beyond,
        fitting_peak_g: pv.peak_accel_m_s2 / G * pv.scale_to_fit * 0.99,
        unit: reference.unit.clone(),
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_s_unit_is_read_from_its_name_or_refused() {
        use AccelUnit::*;
        for (name, unit) in [
            ("accel_g", Some(G)),
            ("a (g)", Some(G)),
            ("A [G]", Some(G)),
            ("g", Some(G)),
            ("accel_m_s2", Some(MetrePerS2)),
            ("accel_ms2", Some(MetrePerS2)),
            ("Acceleration (m/s^2)", Some(MetrePerS2)),
            ("Acceleration (m/s2)", Some(MetrePerS2)),
            ("acc m/s²", Some(MetrePerS2)),
            ("a [m/s^2]", Some(MetrePerS2)),
            ("a (cm/s^2)", Some(CentimetrePerS2)),
            ("accel gal", Some(CentimetrePerS2)),
            ("accel_gal", Some(CentimetrePerS2)),
            ("a (mm/s^2)", Some(MillimetrePerS2)),
            ("accel", None),
            ("Acceleration", None),
            ("acceleration (ft/s^2)", None),
            ("signal", None),
            ("tag", None),
        ] {
            assert_eq!(AccelUnit::of_column(name), unit, "{name}");
        }
        for (name, f) in [
            ("time_s", Some(1.0)),
            ("Time (s)", Some(1.0)),
            ("t [s]", Some(1.0)),
            ("time_ms", Some(1e-3)),
            ("t (ms)", Some(1e-3)),
            ("time", None),
        ] {
            assert_eq!(time_unit_of_column(name), f, "{name}");
        }
        assert_eq!("m/s2".parse::<AccelUnit>(), Ok(MetrePerS2));
        assert_eq!("gal".parse::<AccelUnit>(), Ok(CentimetrePerS2));
        assert!("ft/s2".parse::<AccelUnit>().is_err());
    }

    /// A CSV record is read in the unit its header names, refused when it names
    /// none, and read in the unit given over the header; a time column in ms is
    /// read as such; the unit read is reported, and a limit refusal names it.
    #[test]
    fn csv_records_take_their_unit_from_the_header_or_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, header: &str, dt: f64, scale: f64| {
            let p = dir.path().join(name);
            let mut text = format!("{header}\n");
            for k in 0..4000 {
                let t = k as f64 * 0.005;
                let env = (std::f64::consts::PI * t / 20.0).sin().powi(2);
                let a = 0.49 * (2.0 * std::f64::consts::PI * 2.0 * t).sin() * env;
                text.push_str(&format!("{},{}\n", k as f64 * dt, a * scale));
            }
            std::fs::write(&p, text).unwrap();
            p
        };
        let peak = |r: &Reference| r.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let spec = |p: &Path, units: Option<AccelUnit>| ReferenceSpec {
            units,
            ..ReferenceSpec::new(Shape::Record(Record::Csv(p.into())))
        };
        let ms2 = write("ms2.csv", "Time (s),Acceleration (m/s^2)", 0.005, 1.0);
        let r = build(&spec(&ms2, None), 1000.0).unwrap();
        assert!((peak(&r) - 0.49).abs() < 0.01, "{}", peak(&r));
        assert_eq!(
            r.unit.as_deref(),
            Some("m/s² (column 'Acceleration (m/s^2)')")
        );
        let g = write("g.csv", "time_ms,accel_g", 5.0, 0.1);
        let r = build(&spec(&g, None), 1000.0).unwrap();
        assert!((peak(&r) - 0.049 * G).abs() < 0.01 * G, "{}", peak(&r));
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        let plain = write("plain.csv", "time,accel", 0.005, 1.0);
        match build(&spec(&plain, None), 1000.0) {
            Err(LabError::UnknownUnit { column, .. }) => assert_eq!(column, "accel"),
            other => panic!("{other:?}"),
        }
        let r = build(&spec(&plain, Some(AccelUnit::MetrePerS2)), 1000.0).unwrap();
        assert!((peak(&r) - 0.49).abs() < 0.01);
        assert!(
            r.notes
                .iter()
                .any(|n| n.contains("names no unit; read in seconds"))
        );
        let r = build(&spec(&plain, Some(AccelUnit::CentimetrePerS2)), 1000.0).unwrap();
        assert!((peak(&r) - 0.0049).abs() < 1e-4);
        // Read in g, the same numbers are 9.81 times stronger: the refusal says in
        // which unit it read them before it suggests a smaller peak.
        let strong = write("strong.csv", "time_s,accel_g", 0.005, 8.0);
        let r = build(&spec(&strong, None), 1000.0).unwrap();
        let lim = sismo_core::plant::RigParams::default().limits;
        match check_against(&lim, 1000.0, &r, &[Gsig::DAMPED]) {
            Err(LabError::Limits(refusal)) => {
                let m = refusal.message("--peak");
                assert!(m.contains("read in g (column 'accel_g')"), "{m}");
                assert!(
                    m.find("read in").unwrap() < m.find("--peak").unwrap(),
                    "{m}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn embedded_records_build_at_their_own_level_and_time_scale() {
        for (rec, name) in [
            (Record::ElCentro, "El Centro"),
            (Record::Northridge, "Northridge"),
        ] {
            let spec = ReferenceSpec {
                time_scale: 0.5,
                ..ReferenceSpec::new(Shape::Record(rec))
            };
            let r = build(&spec, 1000.0).unwrap();
            assert!(r.description.starts_with(name), "{}", r.description);
            assert!(r.values.len() > 5000 && r.values.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn a_level_is_reached_and_a_bad_one_names_its_setting() {
        let mut spec = ReferenceSpec::new(Shape::Record(Record::ElCentro));
        spec.level = Some(Level::Peak(0.3 * G));
        let r = build(&spec, 1000.0).unwrap();
        let peak = r.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((peak - 0.3 * G).abs() < 1e-9, "{peak}");
        spec.level = Some(Level::Peak(25.0 * G));
        match build(&spec, 1000.0) {
            Err(LabError::Setting { name, .. }) => assert_eq!(name, "peak"),
            other => panic!("{other:?}"),
        }
        spec.level = None;
        spec.time_scale = 0.0;
        assert!(matches!(
            build(&spec, 1000.0),
            Err(LabError::Setting {
                name: "time_scale",
                ..
            })
        ));
    }

    #[test]
    fn a_reference_beyond_the_limits_is_refused_with_the_scale_that_fits() {
        let limits = sismo_core::plant::RigParams::default().limits;
        let mut spec = ReferenceSpec::new(Shape::Record(Record::ElCentro));
        spec.level = Some(Level::Peak(3.0 * G));
        let r = build(&spec, 1000.0).unwrap();
        let e = check_against(&limits, 1000.0, &r, &[Gsig::DAMPED]).unwrap_err();
        let LabError::Limits(refusal) = e else {
            panic!("{e:?}")
        };
        assert!(refusal.preview.scale_to_fit < 1.0);
        assert!(refusal.beyond.iter().any(|(n, _)| *n == "acceleration"));
        // The scale it names fits.
        let mut scaled = r.clone();
        for v in &mut scaled.values {
            *v *= refusal.preview.scale_to_fit * 0.999;
        }
        assert!(check_against(&limits, 1000.0, &scaled, &[Gsig::DAMPED]).is_ok());
        assert!(refusal.message("--peak").contains("--peak"));
    }
}
