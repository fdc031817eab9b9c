//! # sismo-rt
//!
//! The real-time side of Sismo: it owns time and the outside world. Today it holds
//! the controller interface and offline lock-step runs against the in-process twin;
//! the periodic loop, the UDP boundary to a rig, safety interlocks and the recorder
//! come next.

pub mod offline;

pub use sismo_core as core;
