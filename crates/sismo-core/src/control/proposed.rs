//! The paper's proposed controller as one online step: feedforward inverse and
//! disturbance observer sharing one stable inverse (Fig. 3 with C = F).

use super::DobDesign;
use super::dob::ObserverCore;
use crate::Result;
use crate::filter::{Fir, SosCoeffs, SosFilterPair};

/// `u = C·r − Q·(C·y − z^{-q}·u)`, with the inverse C run on the reference and on
/// the measurement as the two lanes of one [`SosFilterPair`] (the same arithmetic as
/// a [`super::FeedforwardInverse`] followed by a [`super::DisturbanceObserver`], in
/// about two thirds of the time). Online, the feedforward is causal: the output lags
/// the reference by the inverse's preview.
#[derive(Debug, Clone)]
pub struct FeedforwardDob {
    pair: SosFilterPair,
    fir_r: Fir,
    fir_y: Fir,
    // Most inverses have no FIR part: skip it on the hot path.
    has_fir: bool,
    core: ObserverCore,
}

impl FeedforwardDob {
    /// Prepares the step from an observer design (its inverse is also the feedforward).
    pub fn new(design: &DobDesign) -> Result<Self> {
        let inv = SosCoeffs::new(&design.inverse.filter.to_sos()?)?;
        let fir = Fir::new(design.inverse.fir.clone())?;
        Ok(FeedforwardDob {
            pair: SosFilterPair::new(&inv),
            has_fir: !fir.is_identity(),
            fir_r: fir.clone(),
            fir_y: fir,
            core: ObserverCore::new(design)?,
        })
    }

    /// One tick from the reference and this tick's measured acceleration; returns the
    /// acceleration reference for the TVC. Allocation-free, never panics: a
    /// non-finite input freezes the estimate for the tick and is counted.
    #[inline]
    pub fn step(&mut self, r: f64, y: f64) -> f64 {
        if !(r.is_finite() && y.is_finite()) {
            return self.core.hold(r);
        }
        let x = if self.has_fir {
            [self.fir_r.step(r), self.fir_y.step(y)]
        } else {
            [r, y]
        };
        let [uff, fy] = self.pair.step(x);
        self.core.update(uff, fy)
    }

    /// The latest disturbance estimate.
    pub fn estimate(&self) -> f64 {
        self.core.estimate()
    }

    /// Ticks whose input was not finite.
    pub fn bad_inputs(&self) -> u64 {
        self.core.bad_inputs()
    }

    /// Clears every state.
    pub fn reset(&mut self) {
        self.pair.reset();
        self.fir_r.reset();
        self.fir_y.reset();
        self.core.reset();
    }
}
