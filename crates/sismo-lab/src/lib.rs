//! # sismo-lab
//!
//! The procedures of Sismo over any table — the twin offline, or any
//! [`sismo_rt::io::Io`] (the twin in real time, a rig over UDP) — as typed library
//! functions: settings in, serialisable results out, for a lab's own programs
//! (`crates/sismo-lab/examples`) and for the `sismo` command line alike.
//!
//! * [`reference`]: references (synthetic, embedded and file records) built at the
//!   rig's rate and checked against its limits.
//! * [`session`]: a test's preparation (design loaded or made, rig, reference
//!   checked against its limits, the rate checked).
//! * [`rig_file`]: rig files (TOML) and the embedded default rig.
//! * [`columns`]: numeric columns of CSV files.
//! * [`procedure`]: the paper's §4 — [`procedure::tune`], [`procedure::identify`],
//!   [`procedure::design_inverses`], all three as [`procedure::design`] — and
//!   [`procedure::run_controller`] to play a controller of a design.
//! * [`settings`]: the design procedure's settings and their defaults.
//! * [`tuning`]: TVC tuning from measured responses, for a rig whose physics is
//!   unknown.
//! * [`design`]: the design file (`design.json`) every path replays.
//! * [`controllers`]: the controllers a design offers, by name.
//! * [`table`]: the [`table::Table`] a procedure plays its tests on.
//! * [`summary`]: what a run scored.
//! * [`experiment`]: the founding paper's experiment on a twin, its runs side by
//!   side on the machine's cores.
//! * [`iterate`]: drive iteration (time waveform replication) on any table.
//! * [`study`]: robustness studies, one design on many rig variants, on every core.

pub mod columns;
pub mod controllers;
pub mod design;
pub mod experiment;
pub mod iterate;
pub mod procedure;
pub mod reference;
pub mod rig_file;
pub mod session;
pub mod settings;
pub mod study;
pub mod summary;
pub mod table;
pub mod tuning;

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
    /// A reference the rig cannot play, with the scale that would fit.
    #[error("{0}")]
    Limits(Box<reference::LimitsRefusal>),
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
    /// True when the user can fix it (exit code 2 in the CLI).
    pub fn is_user_error(&self) -> bool {
        match self {
            LabError::Settings(_)
            | LabError::Design(_)
            | LabError::Refused(_)
            | LabError::Io(_)
            | LabError::Input(_)
            | LabError::Setting { .. }
            | LabError::Limits(_) => true,
            LabError::Core { source, .. } => source.is_user_error(),
            LabError::Table(_) | LabError::Aborted(_) | LabError::Internal(_) => false,
        }
    }
}
