//! # sismo-rt
//!
//! The real-time side of Sismo: it owns time and the outside world. It holds the
//! controller interface every path runs ([`controller`]), offline lock-step runs
//! against the in-process twin ([`offline`]), the periodic loop on absolute
//! deadlines with jitter statistics ([`rt`], [`timing`]), the `Io` boundary
//! ([`io`]: the in-process twin; [`udp`]: a rig over UDP), the live feed to a viewer
//! ([`live`]), the safety supervisor
//! ([`safety`]) and the crash-safe recorder ([`recorder`]).

pub mod controller;
pub mod entropy;
pub mod io;
pub mod live;
pub mod offline;
pub mod recorder;
pub mod rt;
pub mod safety;
pub mod timing;
pub mod udp;

pub use sismo_core as core;
