//! Typed errors for the numerical core.
//!
//! Every variant names what was wrong so that the binary can tell the user what to
//! change. The core never panics on bad numbers: it returns one of these.

use thiserror::Error;

/// Result alias used throughout `sismo-core`.
pub type Result<T> = std::result::Result<T, Error>;

/// Errors raised by the numerical core.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// An argument is outside its admissible range.
    #[error("{name}: {reason}")]
    InvalidArgument {
        /// Which argument (in the user's words where possible).
        name: &'static str,
        /// What is wrong with it and what would be accepted.
        reason: String,
    },
    /// A value is NaN or infinite.
    #[error("{what} contains a non-finite value (NaN or infinity) at index {index}")]
    NonFinite {
        /// What the values are.
        what: &'static str,
        /// Position of the first bad value.
        index: usize,
    },
    /// A signal is too short for the requested analysis.
    #[error("{what} has {got} samples but at least {needed} are needed{hint}")]
    TooShort {
        /// What the signal is.
        what: &'static str,
        /// How many samples are needed.
        needed: usize,
        /// How many were given.
        got: usize,
        /// A hint on what to change (starts with "; " when present).
        hint: String,
    },
    /// A least-squares problem has fewer independent equations than unknowns.
    #[error("the data cannot support this model: {reason}")]
    Underdetermined {
        /// Why (how many equations, how many unknowns, or rank).
        reason: String,
    },
    /// An iterative algorithm did not converge.
    #[error("{what} did not converge: {reason}")]
    NoConvergence {
        /// Which algorithm.
        what: &'static str,
        /// Details.
        reason: String,
    },
}

impl Error {
    /// True when the caller's input caused it (a bad argument, non-finite or too
    /// short data, orders the data cannot support); false when an iterative
    /// algorithm did not converge, which is not the user's to fix.
    pub fn is_user_error(&self) -> bool {
        !matches!(self, Error::NoConvergence { .. })
    }

    /// Shorthand for [`Error::InvalidArgument`].
    pub fn invalid(name: &'static str, reason: impl Into<String>) -> Self {
        Error::InvalidArgument {
            name,
            reason: reason.into(),
        }
    }
}

/// Returns an error naming the first non-finite value of `values`.
pub fn ensure_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}
