//! Controllers: the feedforward inverse and the disturbance observer (and, later,
//! three-variable control and iterative schemes).
//!
//! Designs are prepared outside the loop; the per-tick objects hold state only and
//! their `step` allocates nothing and never panics.

mod dob;
mod feedforward;
mod proposed;
mod tvc;
pub mod tvc_tune;

pub use dob::{DisturbanceObserver, DobConfig, DobDesign, LoopResponses, QFilter, RobustReport};
pub use feedforward::{FeedforwardInverse, Shaped};
pub use proposed::FeedforwardDob;
pub use tvc::{Gsig, Tvc, TvcConfig, TvcGains, TvcOutput};

use crate::Result;
use crate::filter::{Fir, SosCoeffs, SosFilter};
use crate::inverse::StableInverse;

/// The causal part of a stable inverse, `fir(z⁻¹)·filter(z)`, running sample by
/// sample (online it is `preview` samples late compared with the offline inverse).
#[derive(Debug, Clone)]
pub struct CausalInverse {
    coeffs: SosCoeffs,
    state: SosFilter,
    fir: Fir,
}

impl CausalInverse {
    /// Prepares the filters of `inv`.
    pub fn new(inv: &StableInverse) -> Result<Self> {
        let coeffs = SosCoeffs::new(&inv.filter.to_sos()?)?;
        let state = SosFilter::new(&coeffs);
        Ok(CausalInverse {
            coeffs,
            state,
            fir: Fir::new(inv.fir.clone())?,
        })
    }

    /// One sample. Allocation-free.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let v = self.fir.step(x);
        self.state.step(&self.coeffs, v)
    }

    /// Clears the state.
    pub fn reset(&mut self) {
        self.state.reset();
        self.fir.reset();
    }
}
