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
