//! What can go wrong in a procedure ([`LabError`]), and the refusal of a
//! reference the rig cannot play ([`LimitsRefusal`]).

use sismo_core::control::LimitsPreview;
use sismo_core::signal::G;

/// What can go wrong in a procedure. `Settings`, `Design` and `Refused` are the
/// user's to fix (bad settings or files, a request the table cannot meet);
/// `Table`, `Aborted` and `Io` come from the table or the machine; `Internal` is a
/// numerical step that did not converge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LabError {
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
    /// A design file is malformed or inconsistent.
    #[error("design: {0}")]
    Design(String),
    /// The request cannot be met on this table (limits, identifiability).
    #[error("{0}")]
    Refused(String),
    /// The table misbehaved (the twin diverged).
    #[error("{0}")]
    Table(String),
    /// A real-time test ended in a controlled abort.
    #[error("{0}")]
    Aborted(String),
    /// Reading or writing a file failed.
    #[error("{0}")]
    Io(String),
    /// A numerical step failed (no convergence).
    #[error("internal: {0}")]
    Internal(String),
    /// A file's content is not what it must be (the message names the file, and
    /// the line and column or the field).
    #[error("{0}")]
    Input(String),
    /// A setting outside what it allows, by the library's name for it (`peak`,
    /// `time_scale`); a front end names its own flag for it.
    #[error("{name} must lie in {allowed}, got {value}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// What it allows.
        allowed: String,
        /// What it was given.
        value: String,
    },
    /// A record's acceleration column names no unit the reader knows (a front
    /// end says how its user gives one).
    #[error(
        "{file}: the acceleration column '{column}' names no unit, and a record read in the wrong unit plays 9.81 times too strong or too weak; name the unit in the header (accel_g, accel_m_s2, 'Acceleration (m/s^2)', 'a (cm/s^2)') or give it"
    )]
    UnknownUnit {
        /// The record file.
        file: String,
        /// The column's name as written.
        column: String,
    },
    /// A design made on another table than the one it would play on.
    #[error(
        "the design was made on another table ({design_table}) than {rig}: {}; make a design on this rig, or allow the other rig's design to play",
        differences.iter().map(|d| d.to_string()).collect::<Vec<_>>().join("; ")
    )]
    OtherRig {
        /// The table the design was made on.
        design_table: String,
        /// The rig it would play on.
        rig: String,
        /// Each difference beyond the tolerance.
        differences: Vec<RigDifference>,
    },
    /// A reference the rig cannot play, with the scale that would fit.
    #[error("{0}")]
    Limits(Box<LimitsRefusal>),
    /// A core computation refused or failed; `context` says which.
    #[error("{context}: {source}")]
    Core {
        /// What was being computed.
        context: String,
        /// The core's error.
        #[source]
        source: sismo_core::Error,
    },
}

impl LabError {
    /// Wraps a core error with what was being computed (`LabError::Core`), its
    /// type kept as the source.
    pub fn core(context: impl Into<String>) -> impl FnOnce(sismo_core::Error) -> LabError {
        let context = context.into();
        move |source| LabError::Core { context, source }
    }

    /// True when the user can fix it (exit code 2 in the CLI).
    pub fn is_user_error(&self) -> bool {
        match self {
            LabError::Settings(_)
            | LabError::Design(_)
            | LabError::Refused(_)
            | LabError::Io(_)
            | LabError::Input(_)
            | LabError::Setting { .. }
            | LabError::UnknownUnit { .. }
            | LabError::OtherRig { .. }
            | LabError::Limits(_) => true,
            LabError::Core { source, .. } => source.is_user_error(),
            LabError::Table(_) | LabError::Aborted(_) | LabError::Internal(_) => false,
        }
    }
}

/// A reference the rig cannot play: what it asks, which limits it goes beyond and
/// by how much to scale it.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitsRefusal {
    /// The reference.
    pub description: String,
    /// The most demanding preview.
    pub preview: LimitsPreview,
    /// Each limit it goes beyond, with the factor: `(name, factor > 1)`.
    pub beyond: Vec<(&'static str, f64)>,
    /// The peak acceleration that would fit, g (1 % inside the scale to fit).
    pub fitting_peak_g: f64,
    /// The unit a record was read in, and from where (none for a synthetic
    /// reference): said before a smaller peak is suggested, since a wrong unit
    /// is the likelier cause.
    pub unit: Option<String>,
}

impl LimitsRefusal {
    /// The refusal in words, with `how` the way to ask for a smaller peak (the
    /// CLI says `--peak`, a program its own).
    pub fn message(&self, how: &str) -> String {
        let pv = &self.preview;
        let beyond: Vec<String> = self
            .beyond
            .iter()
            .map(|(n, f)| format!("{n} {f:.2}×"))
            .collect();
        let unit = self
            .unit
            .as_ref()
            .map(|u| format!("the record was read in {u}: check that unit first; if it is right, "))
            .unwrap_or_default();
        format!(
            "refused: the reference ({}) exceeds the rig's {} limit (needs {:.1} mm, {:.3} m/s, {:.3} g; beyond the limits: {}); \
             {unit}scale it by {:.3} or less (for example {how} {:.3}) or time-compress a record",
            self.description,
            pv.binding,
            pv.peak_disp_m * 1e3,
            pv.peak_vel_m_s,
            pv.peak_accel_m_s2 / G,
            beyond.join(", "),
            pv.scale_to_fit,
            self.fitting_peak_g
        )
    }
}

impl std::fmt::Display for LimitsRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message("a peak of (g)"))
    }
}

/// One way a rig differs from the table a design was made on.
#[derive(Debug, Clone, PartialEq)]
pub struct RigDifference {
    /// What differs (`moving mass`, `valve natural frequency`, `oil-column frequency`).
    pub what: &'static str,
    /// Its value on the design's table.
    pub design: f64,
    /// Its value on this rig.
    pub rig: f64,
    /// The unit of both.
    pub unit: &'static str,
}

impl std::fmt::Display for RigDifference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {:.1} {} in the design, {:.1} {} on this rig ({:+.0} %)",
            self.what,
            self.design,
            self.unit,
            self.rig,
            self.unit,
            100.0 * (self.rig / self.design - 1.0)
        )
    }
}
