//! Test references: random, multisine, sine, sweep; resampling, time compression,
//! baseline correction and tapers.

use super::{band_limited_noise, cosine_taper};
use crate::{Error, Result};
use std::f64::consts::PI;

/// How to scale a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Level {
    /// Peak |a| in m/s².
    Peak(f64),
    /// RMS in m/s².
    Rms(f64),
}

/// Scales `x` in place to the level.
pub fn scale_to(x: &mut [f64], level: Level) -> Result<()> {
    let (have, want) = match level {
        Level::Peak(p) => (x.iter().map(|v| v.abs()).fold(0.0, f64::max), p),
        Level::Rms(r) => (
            (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt(),
            r,
        ),
    };
    if !(want.is_finite() && want > 0.0) {
        return Err(Error::invalid(
            "level",
            format!("must be positive, got {want}"),
        ));
    }
    if have == 0.0 {
        return Err(Error::invalid(
            "reference",
            "is identically zero and cannot be scaled",
        ));
    }
    let k = want / have;
    x.iter_mut().for_each(|v| *v *= k);
    Ok(())
}

/// Band-limited random reference: Gaussian noise limited to `[lo, hi]` Hz, with
/// half-cosine tapers of `taper_s` at both ends, scaled to `level`.
pub fn random(
    fs: f64,
    duration: f64,
    lo: f64,
    hi: f64,
    level: Level,
    taper_s: f64,
    seed: u64,
) -> Result<Vec<f64>> {
    let n = samples(fs, duration)?;
    let mut x = band_limited_noise(n, fs, lo, hi, seed)?;
    cosine_taper(&mut x, (taper_s * fs) as usize);
    scale_to(&mut x, level)?;
    Ok(x)
}

fn samples(fs: f64, duration: f64) -> Result<usize> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
    }
    if !(duration.is_finite() && duration > 0.0 && duration <= 24.0 * 3600.0) {
        return Err(Error::invalid(
            "duration",
            format!("must lie in (0, 86400] s, got {duration}"),
        ));
    }
    let n = (duration * fs).round() as usize;
    if n < 2 {
        return Err(Error::invalid("duration", "gives fewer than 2 samples"));
    }
    Ok(n)
}

/// Multisine with Schroeder phases `φ_k = −π k (k−1)/K` on the lines of a period of
/// `period_s` between `lo` and `hi` Hz, repeated over `duration`; unit-amplitude
/// lines, then scaled to `level`.
pub fn multisine(
    fs: f64,
    duration: f64,
    period_s: f64,
    lo: f64,
    hi: f64,
    level: Level,
) -> Result<Vec<f64>> {
    let n = samples(fs, duration)?;
    if !(period_s > 0.0 && period_s.is_finite()) {
        return Err(Error::invalid("period", "must be positive"));
    }
    let df = 1.0 / period_s;
    let k0 = (lo / df).ceil().max(1.0) as usize;
    let k1 = (hi / df).floor() as usize;
    if k1 < k0 || hi > fs / 2.0 {
        return Err(Error::invalid(
            "band",
            format!("no line of a {period_s} s period lies in {lo}–{hi} Hz below Nyquist"),
        ));
    }
    let kk = (k1 - k0 + 1) as f64;
    let mut x = vec![0.0; n];
    for (i, k) in (k0..=k1).enumerate() {
        // Schroeder: φ_k = −π k (k − 1)/K for k = 1..K (here k = i + 1).
        let phi = -PI * (i as f64 + 1.0) * (i as f64) / kk;
        let w = 2.0 * PI * k as f64 * df;
        for (j, v) in x.iter_mut().enumerate() {
            *v += (w * j as f64 / fs + phi).cos();
        }
    }
    scale_to(&mut x, level)?;
    Ok(x)
}

/// Sine of `freq` Hz and peak `amplitude` m/s², with tapered start and end.
pub fn sine(fs: f64, duration: f64, freq: f64, amplitude: f64, taper_s: f64) -> Result<Vec<f64>> {
    let n = samples(fs, duration)?;
    if !(freq > 0.0 && freq < fs / 2.0) {
        return Err(Error::invalid(
            "frequency",
            format!("must lie in (0, {}) Hz", fs / 2.0),
        ));
    }
    let mut x: Vec<f64> = (0..n)
        .map(|j| amplitude * (2.0 * PI * freq * j as f64 / fs).sin())
        .collect();
    cosine_taper(&mut x, (taper_s * fs) as usize);
    Ok(x)
}

/// Logarithmic sine sweep from `f0` to `f1` Hz at constant peak `amplitude`.
pub fn sweep(
    fs: f64,
    duration: f64,
    f0: f64,
    f1: f64,
    amplitude: f64,
    taper_s: f64,
) -> Result<Vec<f64>> {
    let n = samples(fs, duration)?;
    if !(f0 > 0.0 && f1 > f0 && f1 < fs / 2.0) {
        return Err(Error::invalid(
            "band",
            format!("need 0 < F0 < F1 < {} Hz", fs / 2.0),
        ));
    }
    let k = (f1 / f0).ln() / duration;
    let mut x: Vec<f64> = (0..n)
        .map(|j| {
            let t = j as f64 / fs;
            amplitude * (2.0 * PI * f0 * ((k * t).exp() - 1.0) / k).sin()
        })
        .collect();
    cosine_taper(&mut x, (taper_s * fs) as usize);
    Ok(x)
}

/// The longest record that can be played, s.
pub const MAX_RECORD_SECONDS: f64 = 3600.0;

/// Band-limited (FFT) resampling of a record sampled every `dt` s to `fs` Hz.
/// The record is treated as periodic, so taper it first. Refuses a record longer
/// than [`MAX_RECORD_SECONDS`] or one that would need more than
/// `MAX_RECORD_SAMPLES` samples, before allocating.
pub fn resample(x: &[f64], dt: f64, fs: f64) -> Result<Vec<f64>> {
    if x.len() < 2 {
        return Err(Error::invalid("record", "needs at least 2 samples"));
    }
    if !(dt > 0.0 && dt.is_finite() && fs > 0.0 && fs.is_finite()) {
        return Err(Error::invalid("resample", "dt and fs must be positive"));
    }
    let n = x.len();
    let seconds = n as f64 * dt;
    if seconds > MAX_RECORD_SECONDS {
        return Err(Error::invalid(
            "record",
            format!(
                "lasts {seconds:.0} s ({n} samples at a step of {dt} s); at most {MAX_RECORD_SECONDS} s can be played — check the time step"
            ),
        ));
    }
    let m_f = (seconds * fs).round();
    if m_f > super::at2::MAX_RECORD_SAMPLES as f64 {
        return Err(Error::invalid(
            "record",
            format!(
                "would need {m_f:.0} samples at {fs} Hz; at most {} are allowed",
                super::at2::MAX_RECORD_SAMPLES
            ),
        ));
    }
    let m = m_f as usize;
    if m < 2 {
        return Err(Error::invalid(
            "resample",
            "the result would have fewer than 2 samples",
        ));
    }
    let fwd = crate::fft::forward(n);
    let inv = crate::fft::inverse(m);
    let mut buf = x.to_vec();
    let mut spec = fwd.make_output_vec();
    fwd.process(&mut buf, &mut spec)
        .map_err(|e| Error::invalid("fft", e.to_string()))?;
    let mut out_spec = inv.make_input_vec();
    let keep = spec.len().min(out_spec.len());
    out_spec[..keep].copy_from_slice(&spec[..keep]);
    // The DC bin, and the Nyquist bin of an even output length, must be real.
    out_spec[0].im = 0.0;
    if m.is_multiple_of(2) {
        let last = out_spec.len() - 1;
        out_spec[last].im = 0.0;
    }
    let mut y = inv.make_output_vec();
    inv.process(&mut out_spec, &mut y)
        .map_err(|e| Error::invalid("fft", e.to_string()))?;
    let k = 1.0 / n as f64;
    y.iter_mut().for_each(|v| *v *= k);
    Ok(y)
}

/// Removes the mean and the least-squares straight line from an acceleration
/// record (the simplest baseline correction; the TVC generator's high-pass then
/// keeps the table centred).
pub fn baseline_correct(x: &mut [f64]) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let nf = n as f64;
    let tm = 0.5 * (nf - 1.0);
    let mean = x.iter().sum::<f64>() / nf;
    let stt = nf * (nf * nf - 1.0) / 12.0;
    let sty: f64 = x.iter().enumerate().map(|(k, v)| (k as f64 - tm) * v).sum();
    let slope = sty / stt;
    for (k, v) in x.iter_mut().enumerate() {
        *v -= mean + slope * (k as f64 - tm);
    }
}

/// A ground-motion record (values in g, every `dt` s) made ready for the table: in
/// m/s², baseline-corrected, tapered over 0.5 s at both ends, time-scaled by
/// `time_scale` (0.5 halves the duration, as in the paper) and resampled to `fs`.
pub fn record_to_reference(
    values_g: &[f64],
    dt: f64,
    time_scale: f64,
    fs: f64,
) -> Result<Vec<f64>> {
    if !(time_scale.is_finite() && time_scale > 0.0) {
        return Err(Error::invalid(
            "time scale",
            format!("must be positive, got {time_scale}"),
        ));
    }
    let dt_scaled = dt * time_scale;
    let mut v: Vec<f64> = values_g.iter().map(|g| g * crate::signal::G).collect();
    baseline_correct(&mut v);
    cosine_taper(&mut v, ((0.5 / dt_scaled) as usize).max(1));
    resample(&v, dt_scaled, fs)
}
