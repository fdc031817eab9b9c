//! Runtime filters: cascaded second-order sections in transposed direct form II.
//!
//! Configuration is separate from state. [`SosCoeffs`] is an immutable, validated
//! coefficient set made once from an [`Sos`]; [`SosFilter`] holds only the two state
//! words per section. One coefficient set can drive any number of channels, and
//! [`SosFilter::step`] allocates nothing and cannot panic.
//!
//! DF2T per section (`a0 = 1`):
//!
//! ```text
//! y  = b0·x + s1
//! s1 = b1·x − a1·y + s2
//! s2 = b2·x − a2·y
//! ```
//!
//! DF2T is chosen over DF1 because it needs two state words instead of four and has
//! good round-off behaviour in floating point; this matches `scipy.signal.sosfilt`.

use crate::tf::Sos;
use crate::{Error, Result};

/// Validated, normalised section coefficients `[b0, b1, b2, a1, a2]` (a0 divided out).
#[derive(Debug, Clone, PartialEq)]
pub struct SosCoeffs {
    sections: Vec<[f64; 5]>,
}

impl SosCoeffs {
    /// Prepares an SOS cascade for running; errors on non-finite numbers or `a0 = 0`.
    ///
    /// ```
    /// use sismo_core::filter::{SosCoeffs, SosFilter};
    /// use sismo_core::tf::Sos;
    /// let c = SosCoeffs::new(&Sos { sections: vec![[0.5, 0.0, 0.0, 1.0, -0.5, 0.0]], fs: 1.0 }).unwrap();
    /// let mut f = SosFilter::new(&c);
    /// assert_eq!(f.step(&c, 1.0), 0.5);
    /// ```
    pub fn new(sos: &Sos) -> Result<Self> {
        let mut sections = Vec::with_capacity(sos.sections.len());
        for (i, s) in sos.sections.iter().enumerate() {
            if s.iter().any(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "SOS coefficients",
                    index: i,
                });
            }
            if s[3] == 0.0 {
                return Err(Error::invalid(
                    "sos",
                    format!("section {i} has a0 = 0 and cannot be normalised"),
                ));
            }
            let a0 = s[3];
            sections.push([s[0] / a0, s[1] / a0, s[2] / a0, s[4] / a0, s[5] / a0]);
        }
        Ok(SosCoeffs { sections })
    }

    /// Appends a section already normalised (`[b0, b1, b2, a1, a2]`, a0 = 1): the
    /// cascade then runs it after the others.
    pub fn push_normalised(&mut self, section: [f64; 5]) -> Result<()> {
        if section.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "SOS coefficients",
                index: self.sections.len(),
            });
        }
        self.sections.push(section);
        Ok(())
    }

    /// Number of sections.
    pub fn len(&self) -> usize {
        self.sections.len()
    }

    /// The normalised sections, `[b0, b1, b2, a1, a2]` each (a0 = 1), in the order
    /// the cascade runs them.
    pub fn sections(&self) -> &[[f64; 5]] {
        &self.sections
    }

    /// True for an empty cascade (a unit gain).
    pub fn is_empty(&self) -> bool {
        self.sections.is_empty()
    }
}

/// One sample through one normalised section `[b0, b1, b2, a1, a2]` with its state
/// (transposed direct form II): the arithmetic every cascade here runs.
#[inline(always)]
pub(crate) fn sos_section(c: &[f64; 5], s: &mut [f64; 2], v: f64) -> f64 {
    let y = c[0] * v + s[0];
    s[0] = c[1] * v - c[3] * y + s[1];
    s[1] = c[2] * v - c[4] * y;
    y
}

/// The state of one channel of an SOS cascade.
#[derive(Debug, Clone, PartialEq)]
pub struct SosFilter {
    state: Vec<[f64; 2]>,
}

impl SosFilter {
    /// Zero state sized for `coeffs` (the only allocation a filter makes).
    pub fn new(coeffs: &SosCoeffs) -> Self {
        SosFilter {
            state: vec![[0.0; 2]; coeffs.len()],
        }
    }

    /// Clears the state.
    pub fn reset(&mut self) {
        for s in &mut self.state {
            *s = [0.0; 2];
        }
    }

    /// One sample through the cascade. Allocation-free; O(sections).
    ///
    /// The coefficient set must be the one the state was sized for; with a different
    /// number of sections only the common leading sections run.
    #[inline]
    pub fn step(&mut self, coeffs: &SosCoeffs, x: f64) -> f64 {
        let mut v = x;
        for (c, s) in coeffs.sections.iter().zip(self.state.iter_mut()) {
            v = sos_section(c, s, v);
        }
        v
    }

    /// Filters a block; `output` gets `min(input.len(), output.len())` samples.
    pub fn process(&mut self, coeffs: &SosCoeffs, input: &[f64], output: &mut [f64]) {
        for (x, y) in input.iter().zip(output.iter_mut()) {
            *y = self.step(coeffs, *x);
        }
    }

    /// Filters a block in place.
    pub fn process_in_place(&mut self, coeffs: &SosCoeffs, data: &mut [f64]) {
        for v in data.iter_mut() {
            *v = self.step(coeffs, *v);
        }
    }
}

/// A band's weight at `f`: 1 inside `[lo, hi]`, raised-cosine edges a quarter of
/// `lo` wide below and a quarter of `lo` wide above, 0 beyond.
pub fn band_weight(f: f64, lo: f64, hi: f64) -> f64 {
    let w = 0.25 * lo.max(1e-3);
    if f < lo - w || f > hi + w {
        0.0
    } else if f < lo {
        0.5 * (1.0 + (std::f64::consts::PI * (lo - f) / w).cos())
    } else if f > hi {
        0.5 * (1.0 + (std::f64::consts::PI * (f - hi) / w).cos())
    } else {
        1.0
    }
}

/// Filters a whole record offline through the frequency response `h(f)` (f in Hz,
/// 0 to Nyquist): one FFT of the record zero-padded to at least twice its length
/// (so a response that is not causal does not wrap around), multiplied by `h`, and
/// back. For corrections computed ahead of a run, never in the loop.
pub fn apply_response(x: &[f64], fs: f64, h: impl Fn(f64) -> crate::C64) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let m = (2 * n + 4096).next_power_of_two();
    let mut ext = x.to_vec();
    ext.resize(m, 0.0);
    let fwd = crate::fft::forward(m);
    let inv = crate::fft::inverse(m);
    let mut spec = fwd.make_output_vec();
    // The buffers come from the plans: the transforms cannot fail on length.
    if fwd.process(&mut ext, &mut spec).is_err() {
        return vec![0.0; n];
    }
    for (k, c) in spec.iter_mut().enumerate() {
        let hk = h(k as f64 * fs / m as f64);
        *c = if hk.re.is_finite() && hk.im.is_finite() {
            *c * hk / m as f64
        } else {
            crate::C64::new(0.0, 0.0)
        };
    }
    // A real signal's DC and Nyquist bins are real.
    spec[0].im = 0.0;
    if let Some(c) = spec.last_mut() {
        c.im = 0.0;
    }
    let mut out = inv.make_output_vec();
    if inv.process(&mut spec, &mut out).is_err() {
        return vec![0.0; n];
    }
    out.truncate(n);
    out
}

/// Convenience: filters a whole signal from zero state (like `scipy.signal.sosfilt`).
pub fn sosfilt(sos: &Sos, x: &[f64]) -> Result<Vec<f64>> {
    let c = SosCoeffs::new(sos)?;
    let mut f = SosFilter::new(&c);
    let mut y = x.to_vec();
    f.process_in_place(&c, &mut y);
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impulse_response_of_one_pole() {
        let sos = Sos {
            sections: vec![[1.0, 0.0, 0.0, 1.0, -0.9, 0.0]],
            fs: 1.0,
        };
        let mut x = vec![0.0; 20];
        x[0] = 1.0;
        let y = sosfilt(&sos, &x).unwrap();
        for (k, v) in y.iter().enumerate() {
            assert!((v - 0.9f64.powi(k as i32)).abs() < 1e-15);
        }
    }

    #[test]
    fn apply_response_matches_a_causal_filter_and_a_pure_advance() {
        // A one-pole low-pass y = 0.1·x + 0.9·y⁻ as a response, against the recursion.
        let x: Vec<f64> = (0..3000)
            .map(|k| ((k * 37 % 101) as f64 - 50.0) / 50.0)
            .collect();
        let fs = 1000.0;
        let y = apply_response(&x, fs, |f| {
            let z1 = crate::C64::from_polar(1.0, -2.0 * std::f64::consts::PI * f / fs);
            crate::C64::new(0.1, 0.0) / (crate::C64::new(1.0, 0.0) - z1 * 0.9)
        });
        let mut s = 0.0;
        for k in 0..x.len() {
            s = 0.1 * x[k] + 0.9 * s;
            assert!((y[k] - s).abs() < 1e-9, "{k}: {} vs {s}", y[k]);
        }
        // e^{+jωT}: a one-sample advance, not causal, and no wrap-around of the end.
        let a = apply_response(&x, fs, |f| {
            crate::C64::from_polar(1.0, 2.0 * std::f64::consts::PI * f / fs)
        });
        for k in 0..x.len() - 1 {
            assert!((a[k] - x[k + 1]).abs() < 1e-9, "{k}");
        }
        assert!(apply_response(&[], fs, |_| crate::C64::new(1.0, 0.0)).is_empty());
    }

    #[test]
    fn reset_restores_zero_state() {
        let c = SosCoeffs::new(&Sos {
            sections: vec![[1.0, 0.5, 0.25, 1.0, -0.5, 0.1]],
            fs: 1.0,
        })
        .unwrap();
        let mut f = SosFilter::new(&c);
        let a: Vec<f64> = (0..5).map(|k| f.step(&c, k as f64)).collect();
        f.reset();
        let b: Vec<f64> = (0..5).map(|k| f.step(&c, k as f64)).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn fir_and_delay_match_direct_convolution() {
        let taps = vec![0.3, -0.2, 0.7, 0.1];
        let x: Vec<f64> = (0..20).map(|k| ((k * 7 % 5) as f64) - 2.0).collect();
        let mut f = Fir::new(taps.clone()).unwrap();
        let mut d = DelayLine::new(3);
        for k in 0..x.len() {
            let want: f64 = (0..taps.len())
                .filter(|j| *j <= k)
                .map(|j| taps[j] * x[k - j])
                .sum();
            assert!((f.step(x[k]) - want).abs() < 1e-15);
            let dk = d.step(x[k]);
            assert_eq!(dk, if k >= 3 { x[k - 3] } else { 0.0 });
        }
        assert!(Fir::new(vec![]).is_err());
    }

    #[test]
    fn rejects_bad_coefficients() {
        let bad = Sos {
            sections: vec![[1.0, f64::NAN, 0.0, 1.0, 0.0, 0.0]],
            fs: 1.0,
        };
        assert!(SosCoeffs::new(&bad).is_err());
        let zero = Sos {
            sections: vec![[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
            fs: 1.0,
        };
        assert!(SosCoeffs::new(&zero).is_err());
    }
}

/// A causal FIR filter `y[k] = Σ h_j x[k − j]` with a fixed ring buffer.
///
/// Taps and state live together here because an FIR's state is just its input
/// history; the buffer is sized once in [`Fir::new`] and `step` never allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct Fir {
    taps: Vec<f64>,
    hist: Vec<f64>,
    pos: usize,
}

impl Fir {
    /// An FIR with the given taps (powers of z⁻¹); errors on an empty or non-finite set.
    ///
    /// ```
    /// use sismo_core::filter::Fir;
    /// let mut f = Fir::new(vec![0.5, 0.5]).unwrap();
    /// assert_eq!(f.step(2.0), 1.0);
    /// assert_eq!(f.step(0.0), 1.0);
    /// assert!(!f.is_identity() && Fir::new(vec![1.0]).unwrap().is_identity());
    /// ```
    pub fn new(taps: Vec<f64>) -> Result<Self> {
        if taps.is_empty() {
            return Err(Error::invalid("fir", "needs at least one tap"));
        }
        crate::error::ensure_finite("FIR taps", &taps)?;
        let n = taps.len();
        Ok(Fir {
            taps,
            hist: vec![0.0; n],
            pos: 0,
        })
    }

    /// True for the single unit tap, whose output is its input exactly (callers
    /// on a hot path skip it).
    pub fn is_identity(&self) -> bool {
        self.taps.as_slice() == [1.0]
    }

    /// One sample; allocation-free, O(taps).
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let n = self.taps.len();
        if n == 1 {
            return self.taps[0] * x;
        }
        self.hist[self.pos] = x;
        // hist[pos] is x[k], hist[pos-1] is x[k-1], ... (mod n).
        let mut acc = 0.0;
        let (newer, older) = self.hist.split_at(self.pos + 1);
        for (h, v) in self
            .taps
            .iter()
            .zip(newer.iter().rev().chain(older.iter().rev()))
        {
            acc += h * v;
        }
        self.pos = if self.pos + 1 == n { 0 } else { self.pos + 1 };
        acc
    }

    /// Clears the history.
    pub fn reset(&mut self) {
        self.hist.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }
}

/// A pure delay of `n` samples, `y[k] = x[k − n]`, on a fixed ring buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine {
    buf: Vec<f64>,
    pos: usize,
}

impl DelayLine {
    /// A delay of `n` samples (0 passes the input through).
    pub fn new(n: usize) -> Self {
        DelayLine {
            buf: vec![0.0; n],
            pos: 0,
        }
    }

    /// Pushes `x[k]` and returns `x[k − n]`. Allocation-free.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if self.buf.is_empty() {
            return x;
        }
        let out = self.buf[self.pos];
        self.buf[self.pos] = x;
        self.pos = if self.pos + 1 == self.buf.len() {
            0
        } else {
            self.pos + 1
        };
        out
    }

    /// The value that the next `step` will return (`x[k + 1 − n]`), without pushing.
    #[inline]
    pub fn peek(&self) -> Option<f64> {
        self.buf.get(self.pos).copied()
    }

    /// Clears the buffer.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }
}
