//! Linear time-invariant transfer functions.
//!
//! Three forms, each carrying its [`Domain`] (continuous, or discrete with a sample rate):
//!
//! * [`Zpk`]: zeros, poles and gain, `k · Π(x − zᵢ) / Π(x − pᵢ)` with `x = s` or `z`.
//!   This is the form Sismo computes in; it keeps clustered poles near z = 1 accurate.
//! * [`Tf`]: numerator and denominator polynomials in **descending powers** of `s` or `z`
//!   (numpy / scipy / MATLAB order). For files and display; expanded high-order
//!   polynomials lose digits near z = 1.
//! * [`Sos`]: cascaded second-order sections in scipy's `[b0, b1, b2, 1, a1, a2]` layout
//!   (powers of z⁻¹), for running filters.
//!
//! Frequencies given to public functions are in Hz; a discrete model is evaluated at
//! `z = e^{j2πf/fs}`, a continuous one at `s = j2πf`.

mod analysis;
mod c2d;
mod sos;
mod zpk;

pub use analysis::{HinfNorm, hinf_norm};
pub use c2d::{Discretisation, c2d_tf, c2d_zpk};
pub use sos::Sos;
pub use zpk::{Tf, Zpk};

use crate::C64;
use std::f64::consts::PI;

/// Where a transfer function lives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Domain {
    /// Laplace domain, variable `s` in rad/s.
    Continuous,
    /// z domain at sample rate `fs` (Hz).
    Discrete {
        /// Sample rate in Hz.
        fs: f64,
    },
}

impl Domain {
    /// The discrete domain at `fs` Hz.
    pub fn discrete(fs: f64) -> Self {
        Domain::Discrete { fs }
    }

    /// The sample rate of a discrete domain.
    pub fn fs(&self) -> Option<f64> {
        match self {
            Domain::Continuous => None,
            Domain::Discrete { fs } => Some(*fs),
        }
    }

    /// The point of the frequency axis at `f_hz`: `j2πf` or `e^{j2πf/fs}`.
    pub fn point(&self, f_hz: f64) -> C64 {
        match self {
            Domain::Continuous => C64::new(0.0, 2.0 * PI * f_hz),
            Domain::Discrete { fs } => C64::from_polar(1.0, 2.0 * PI * f_hz / fs),
        }
    }

    /// The point where the DC gain is read: `s = 0` or `z = 1`.
    pub fn dc_point(&self) -> C64 {
        match self {
            Domain::Continuous => C64::new(0.0, 0.0),
            Domain::Discrete { .. } => C64::new(1.0, 0.0),
        }
    }

    /// True if a root at `r` is strictly stable in this domain.
    pub fn is_stable_root(&self, r: C64) -> bool {
        match self {
            Domain::Continuous => r.re < 0.0,
            Domain::Discrete { .. } => r.norm() < 1.0,
        }
    }

    pub(crate) fn validate(&self) -> crate::Result<()> {
        if let Domain::Discrete { fs } = self
            && !(fs.is_finite() && *fs > 0.0)
        {
            return Err(crate::Error::invalid(
                "fs",
                format!("the sample rate must be a positive number of Hz, got {fs}"),
            ));
        }
        Ok(())
    }
}
