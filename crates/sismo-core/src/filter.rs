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

    /// Number of sections.
    pub fn len(&self) -> usize {
        self.sections.len()
    }

    /// True for an empty cascade (a unit gain).
    pub fn is_empty(&self) -> bool {
        self.sections.is_empty()
    }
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
            let y = c[0] * v + s[0];
            s[0] = c[1] * v - c[3] * y + s[1];
            s[1] = c[2] * v - c[4] * y;
            v = y;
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
    fn pair_lanes_equal_single_filters_bit_for_bit() {
        let c = SosCoeffs::new(&Sos {
            sections: vec![
                [0.3, -0.1, 0.05, 1.0, -1.6, 0.7],
                [1.0, 0.5, 0.25, 1.0, -0.9, 0.2],
            ],
            fs: 1.0,
        })
        .unwrap();
        let (mut a, mut b, mut p) = (
            SosFilter::new(&c),
            SosFilter::new(&c),
            SosFilterPair::new(&c),
        );
        for k in 0..200 {
            let (x, y) = ((0.37 * k as f64).sin(), (0.11 * k as f64).cos());
            let out = p.step(&c, [x, y]);
            assert_eq!(out, [a.step(&c, x), b.step(&c, y)]);
        }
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

/// Two channels through one SOS cascade (the same coefficients), computed side by
/// side so that the two lanes share each instruction (SSE2 packs two f64): the
/// feedforward inverse on the reference and the observer's inverse on the
/// measurement are such a pair. Each lane gives exactly what a [`SosFilter`] gives.
#[derive(Debug, Clone, PartialEq)]
pub struct SosFilterPair {
    state: Vec<[[f64; 2]; 2]>,
}

impl SosFilterPair {
    /// Zero state for `coeffs`.
    pub fn new(coeffs: &SosCoeffs) -> Self {
        SosFilterPair {
            state: vec![[[0.0; 2]; 2]; coeffs.len()],
        }
    }

    /// One sample of each lane. Allocation-free.
    #[inline]
    pub fn step(&mut self, coeffs: &SosCoeffs, x: [f64; 2]) -> [f64; 2] {
        let mut v = x;
        for (c, s) in coeffs.sections.iter().zip(self.state.iter_mut()) {
            let y = [c[0] * v[0] + s[0][0], c[0] * v[1] + s[0][1]];
            s[0] = [
                c[1] * v[0] - c[3] * y[0] + s[1][0],
                c[1] * v[1] - c[3] * y[1] + s[1][1],
            ];
            s[1] = [c[2] * v[0] - c[4] * y[0], c[2] * v[1] - c[4] * y[1]];
            v = y;
        }
        v
    }

    /// Clears both lanes.
    pub fn reset(&mut self) {
        for s in &mut self.state {
            *s = [[0.0; 2]; 2];
        }
    }
}
