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
pub mod documents;
pub mod error;
pub mod experiment;
pub mod frf;
pub mod iterate;
pub mod learning;
pub mod model_io;
pub mod procedure;
pub mod realtime;
pub mod reference;
pub mod rig_file;
pub mod session;
pub mod settings;
pub mod study;
pub mod study_file;
pub mod summary;
pub mod table;
pub mod tuning;

pub use error::{LabError, LimitsRefusal};
