//! The disturbance observer's tick for a fixed shape: the same arithmetic as
//! [`DisturbanceObserver`], to the bit, with F's and Q's sections and the delay on
//! u held inline in one struct and the section counts known to the compiler.
//!
//! Why: the observer's tick is short enough that its bookkeeping (the vectors'
//! lengths and pointers, the loops over sections, the ring buffer's checks) was
//! about as many instructions as its arithmetic. With the counts as constants the
//! cascades unroll into straight-line code.

use super::{DisturbanceObserver, DobDesign};
use crate::Result;
use crate::filter::{SosCoeffs, sos_section};

/// The longest delay on u held inline.
pub const MAX_INLINE_DELAY: usize = 32;

/// Calls `$m!((NF, NQ), ...)` with every shape of [`InlineObserver`] the
/// controllers are built with (F of 1–5 sections, Q of 1–3): the one list the
/// builder and the tests share.
#[macro_export]
macro_rules! for_each_inline_shape {
    ($m:ident) => {
        $m!(
            (1, 1),
            (2, 1),
            (3, 1),
            (4, 1),
            (5, 1),
            (1, 2),
            (2, 2),
            (3, 2),
            (4, 2),
            (5, 2),
            (1, 3),
            (2, 3),
            (3, 3),
            (4, 3),
            (5, 3)
        )
    };
}

/// One tick of the observer: `u = u_ff − Q·(F·y − u[k−q])`.
pub trait ObserverStep {
    /// One tick from the feedforward's value and this tick's measured
    /// acceleration. Allocation-free, never panics; a non-finite input freezes the
    /// estimate for the tick and is counted.
    fn step(&mut self, u_ff: f64, y: f64) -> f64;
}

impl ObserverStep for DisturbanceObserver {
    #[inline]
    fn step(&mut self, u_ff: f64, y: f64) -> f64 {
        DisturbanceObserver::step(self, u_ff, y)
    }
}

/// A [`DisturbanceObserver`] whose F has `NF` sections and no FIR part and whose Q
/// has `NQ` sections, with a delay of at most [`MAX_INLINE_DELAY`] samples.
#[derive(Debug, Clone)]
#[repr(C, align(64))]
pub struct InlineObserver<const NF: usize, const NQ: usize> {
    f_state: [[f64; 2]; NF],
    q_state: [[f64; 2]; NQ],
    d_hat: f64,
    pos: usize,
    delay_len: usize,
    f: [[f64; 5]; NF],
    q: [[f64; 5]; NQ],
    delay: [f64; MAX_INLINE_DELAY],
    bad_inputs: u64,
}

impl<const NF: usize, const NQ: usize> InlineObserver<NF, NQ> {
    /// The observer of `design` if it has this shape, else `None`.
    pub fn new(design: &DobDesign) -> Result<Option<Self>> {
        // The general observer's checks: finite sections (in `SosCoeffs::new`) and
        // a delay of at least one sample.
        if design.q_delay == 0 {
            return Err(crate::Error::invalid("q", "must be at least 1 sample"));
        }
        let f = SosCoeffs::new(&design.inverse.filter.to_sos()?)?;
        let q = SosCoeffs::new(&design.q.to_sos()?)?;
        let unit_fir = design.inverse.fir.as_slice() == [1.0];
        if !unit_fir || f.len() != NF || q.len() != NQ || design.q_delay > MAX_INLINE_DELAY {
            return Ok(None);
        }
        Ok(Some(InlineObserver {
            f_state: [[0.0; 2]; NF],
            q_state: [[0.0; 2]; NQ],
            d_hat: 0.0,
            pos: 0,
            delay_len: design.q_delay,
            f: std::array::from_fn(|i| f.sections()[i]),
            q: std::array::from_fn(|i| q.sections()[i]),
            delay: [0.0; MAX_INLINE_DELAY],
            bad_inputs: 0,
        }))
    }

    /// Pushes `u` into the delay line.
    #[inline(always)]
    fn push(&mut self, u: f64) {
        if let Some(slot) = self.delay.get_mut(self.pos) {
            *slot = u;
        }
        self.pos = if self.pos + 1 == self.delay_len {
            0
        } else {
            self.pos + 1
        };
    }

    /// The latest disturbance estimate d̂.
    pub fn estimate(&self) -> f64 {
        self.d_hat
    }

    /// Ticks whose input was not finite.
    pub fn bad_inputs(&self) -> u64 {
        self.bad_inputs
    }
}

impl<const NF: usize, const NQ: usize> ObserverStep for InlineObserver<NF, NQ> {
    #[inline]
    fn step(&mut self, u_ff: f64, y: f64) -> f64 {
        if !(y.is_finite() && u_ff.is_finite()) {
            // As the general observer: the estimate is frozen and the tick counted.
            self.bad_inputs += 1;
            let u = if u_ff.is_finite() {
                u_ff - self.d_hat
            } else {
                0.0
            };
            self.push(u);
            return u;
        }
        let mut v = y;
        for i in 0..NF {
            v = sos_section(&self.f[i], &mut self.f_state[i], v);
        }
        let u_old = self.delay.get(self.pos).copied().unwrap_or(0.0);
        let mut w = v - u_old;
        for i in 0..NQ {
            w = sos_section(&self.q[i], &mut self.q_state[i], w);
        }
        self.d_hat = w;
        let u = u_ff - w;
        self.push(u);
        u
    }
}
