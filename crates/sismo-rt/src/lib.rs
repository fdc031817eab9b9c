//! # sismo-rt
//!
//! The real-time side of Sismo: it owns time and the outside world. It holds the
//! controller interface, offline lock-step runs against the in-process twin, the
//! periodic loop on absolute deadlines with jitter statistics ([`rt`], [`timing`]),
//! the `Io` boundary (today the in-process twin) and the crash-safe recorder
//! ([`recorder`]). The UDP boundary to a rig and the safety interlocks come next.

pub mod offline;
pub mod recorder;
pub mod rt;
pub mod safety;
pub mod timing;
pub mod udp;

pub use sismo_core as core;
