//! Excitation and reference signals: random, multisine, sine and sweep references,
//! ground-motion records (PEER AT2), resampling, time compression, baseline
//! correction and tapers, and ground motions of chosen shapes made here
//! ([`synthetic`]). (The limits preview, which runs the TVC's reference
//! generator, lives in [`crate::control`].)
//!
//! Everything is seeded and deterministic: the generator is ChaCha8 (a named
//! algorithm whose output does not change between versions of `rand`), and Gaussian
//! samples come from the Box–Muller transform written here.

mod at2;
mod reference;
pub mod synthetic;

pub use crate::noise::Gaussian;
pub use at2::{MAX_RECORD_SAMPLES, Record, parse_at2};
pub use reference::{
    Level, MAX_RECORD_SECONDS, baseline_correct, multisine, random, record_to_reference, resample,
    scale_to, sine, sweep,
};

/// Standard gravity, m/s² (used only to read records in g).
pub const G: f64 = 9.80665;

use crate::{Error, Result};

/// Band-limited Gaussian noise: white noise whose spectrum is zeroed outside
/// `[lo, hi]` Hz (brick wall in the FFT of the whole record), scaled to unit RMS.
///
/// ```
/// use sismo_core::signal::band_limited_noise;
/// let x = band_limited_noise(4096, 1000.0, 2.0, 45.0, 7).unwrap();
/// let rms = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
/// assert!((rms - 1.0).abs() < 1e-12);
/// ```
pub fn band_limited_noise(n: usize, fs: f64, lo: f64, hi: f64, seed: u64) -> Result<Vec<f64>> {
    if n < 2 {
        return Err(Error::invalid(
            "duration",
            "the signal needs at least 2 samples",
        ));
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::invalid(
            "fs",
            format!("must be a positive number of Hz, got {fs}"),
        ));
    }
    if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi && hi <= fs / 2.0) {
        return Err(Error::invalid(
            "band",
            format!(
                "must satisfy 0 ≤ LO < HI ≤ {} Hz (Nyquist), got {lo},{hi}",
                fs / 2.0
            ),
        ));
    }
    let mut g = Gaussian::new(seed);
    let mut x = g.samples(n);
    let fwd = crate::fft::forward(n);
    let inv = crate::fft::inverse(n);
    let mut spec = fwd.make_output_vec();
    fwd.process(&mut x, &mut spec)
        .map_err(|e| Error::invalid("fft", e.to_string()))?;
    let df = fs / n as f64;
    let mut kept = 0;
    for (k, v) in spec.iter_mut().enumerate() {
        let f = k as f64 * df;
        if f < lo || f > hi || k == 0 {
            *v = num_complex::Complex64::new(0.0, 0.0);
        } else {
            kept += 1;
        }
    }
    if kept == 0 {
        return Err(Error::invalid(
            "band",
            format!("{lo}–{hi} Hz holds no frequency line of a {n}-sample record; lengthen it"),
        ));
    }
    if n.is_multiple_of(2) {
        let last = spec.len() - 1;
        spec[last].im = 0.0;
    }
    let mut y = inv.make_output_vec();
    inv.process(&mut spec, &mut y)
        .map_err(|e| Error::invalid("fft", e.to_string()))?;
    let rms = (y.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    for v in &mut y {
        *v /= rms;
    }
    Ok(y)
}

/// Applies half-cosine ramps of `n` samples at both ends, in place: the signal then
/// starts and ends at zero with zero slope, so filters and inverses see no step.
pub fn cosine_taper(x: &mut [f64], n: usize) {
    let n = n.min(x.len() / 2);
    for k in 0..n {
        let w = 0.5 - 0.5 * (std::f64::consts::PI * k as f64 / n as f64).cos();
        x[k] *= w;
        let j = x.len() - 1 - k;
        x[j] *= w;
    }
}
