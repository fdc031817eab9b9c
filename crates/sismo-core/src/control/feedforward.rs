//! The feedforward inverse controller: the reference shaped by a stable inverse.

use crate::Result;
use crate::inverse::CausalInverse;
use crate::inverse::StableInverse;
use crate::tf::Zpk;

/// A reference shaped by an inverse, with the lag the method leaves.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaped {
    /// The drive: `lead + reference.len()` samples; sample `j` belongs to time
    /// `j − lead` of the reference (the first `lead` samples are pre-actuation).
    pub drive: Vec<f64>,
    /// Samples of pre-actuation before the reference's time 0 (= the preview).
    pub lead: usize,
    /// Samples of preview that were used (future reference read ahead).
    pub preview_used: usize,
    /// Whole samples by which the tracked output is expected to lag the reference
    /// (ZMETC's all-pass leaves about 3.4 samples on eq. 25; ZPETC, NPZ-ignore and the
    /// exact inverse leave 0 when their preview is used).
    pub residual_delay: usize,
}

/// Feedforward inverse: `u = C·r`.
#[derive(Debug, Clone)]
pub struct FeedforwardInverse {
    inverse: StableInverse,
    residual_delay: usize,
    online: CausalInverse,
}

impl FeedforwardInverse {
    /// Prepares the inverse of `model` for offline shaping and online stepping.
    pub fn new(inverse: StableInverse, model: &Zpk) -> Result<Self> {
        let tau = inverse.low_frequency_delay(model);
        let residual_delay = if tau.is_finite() {
            tau.round().max(0.0) as usize
        } else {
            0
        };
        let online = CausalInverse::new(&inverse)?;
        Ok(FeedforwardInverse {
            inverse,
            residual_delay,
            online,
        })
    }

    /// The inverse.
    pub fn inverse(&self) -> &StableInverse {
        &self.inverse
    }

    /// Shapes a whole reference known in advance, using the preview; the drive
    /// starts `lead` samples early so that nothing the inverse needs is lost.
    pub fn shape(&self, reference: &[f64]) -> Result<Shaped> {
        Ok(Shaped {
            drive: self.inverse.apply_with_preactuation(reference)?,
            lead: self.inverse.preview,
            preview_used: self.inverse.preview,
            residual_delay: self.residual_delay,
        })
    }

    /// Whole samples the tracked output lags the reference once the preview is used.
    pub fn residual_delay(&self) -> usize {
        self.residual_delay
    }

    /// Online, causal use: the drive lags the offline one by `preview` samples.
    /// Allocation-free.
    #[inline]
    pub fn step(&mut self, r: f64) -> f64 {
        self.online.step(r)
    }

    /// Clears the online state.
    pub fn reset(&mut self) {
        self.online.reset();
    }
}
