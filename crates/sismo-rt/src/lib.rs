//! # sismo-rt
//!
//! The real-time side of Sismo: it owns time and the outside world. This crate
//! will hold the periodic control loop, the `Io` boundary to a rig or a twin, the
//! safety interlocks and the recorder. For now it re-exports the core so that the
//! application depends on one stack.

pub use sismo_core as core;
