//! The boundary to a rig: one exchange per tick (command out, sensors in), and the
//! in-process twin behind it.
//!
//! Its own module so that the loop, the safety supervisor and the UDP backend all
//! depend on it and not on one another.

use sismo_core::plant::{Measurement, Twin};

/// Why an exchange with the rig failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IoFault {
    /// More consecutive answers lost than the link budget allows.
    #[error(
        "I/O timeout: {consecutive} consecutive answers lost (the link budget allows {allowed})"
    )]
    Timeout {
        /// Answers lost in a row.
        consecutive: u32,
        /// The budget's limit.
        allowed: u32,
    },
    /// Too many answers lost within the sliding window.
    #[error(
        "link loss: {lost} of the last {window} answers lost (the link budget allows {allowed})"
    )]
    LossRate {
        /// Answers lost in the window.
        lost: u32,
        /// The window, ticks.
        window: u32,
        /// The budget's limit.
        allowed: u32,
    },
    /// The rig side is gone.
    #[error("the rig disconnected")]
    Disconnected,
    /// Duplicate, malformed, foreign or unauthenticated datagrams beyond the link
    /// budget.
    #[error(
        "link quality: {count} {class} datagrams in {sent} ticks (the link budget allows 0.5 % of bad datagrams)"
    )]
    LinkQuality {
        /// The class that dominated: "duplicate", "malformed", "foreign" or
        /// "unauthenticated".
        class: &'static str,
        /// Datagrams of that class.
        count: u64,
        /// Commands sent so far.
        sent: u64,
    },
}

/// The boundary to a rig: one exchange per tick (command out, sensors in).
///
/// Fields of [`Measurement`] the rig cannot see (the true platform motion, the
/// pressures of a rig without transducers) are NaN; `accel` and `disp` are always
/// the sensors the controller closes its loop on.
pub trait Io {
    /// Applies `command` (normalised valve command, ±1 = ± rated current) and
    /// returns this tick's sensors. Allocation-free.
    fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault>;
    /// A short name for logs.
    fn name(&self) -> &'static str;
    /// The sample rate the rig runs at, Hz.
    fn fs(&self) -> f64;
    /// Answers lost on the link so far (a link that cannot lose any, such as the
    /// in-process twin, reports 0). Allocation-free.
    fn lost(&self) -> u64 {
        0
    }
}

/// The in-process twin, in lock-step with the loop.
#[derive(Debug)]
pub struct TwinIo {
    /// The twin.
    pub twin: Twin,
}

impl Io for TwinIo {
    #[inline]
    fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault> {
        Ok(self.twin.step(command))
    }
    fn name(&self) -> &'static str {
        "twin"
    }
    fn fs(&self) -> f64 {
        1.0 / self.twin.period()
    }
}
