//! Tracking metrics.

/// The paper's RMS index (eq. 27), `sqrt(Σ(r − y)² / Σ r²)`, as a fraction
/// (1.0 = 100 %). Returns `None` for an empty or all-zero reference, or lengths that
/// differ.
///
/// ```
/// use sismo_core::metrics::rms_index;
/// assert_eq!(rms_index(&[1.0, -1.0], &[1.0, -1.0]), Some(0.0));
/// assert_eq!(rms_index(&[1.0, -1.0], &[0.0, 0.0]), Some(1.0));
/// ```
pub fn rms_index(r: &[f64], y: &[f64]) -> Option<f64> {
    if r.len() != y.len() || r.is_empty() {
        return None;
    }
    let num: f64 = r.iter().zip(y).map(|(a, b)| (a - b) * (a - b)).sum();
    let den: f64 = r.iter().map(|a| a * a).sum();
    let v = (num / den).sqrt();
    (den > 0.0 && v.is_finite()).then_some(v)
}

/// The RMS index after removing a known lag: `r[k]` is compared with `y[k + delay]`
/// over the samples where both exist.
pub fn rms_index_delay_removed(r: &[f64], y: &[f64], delay: usize) -> Option<f64> {
    if r.len() != y.len() || delay >= r.len() {
        return None;
    }
    let n = r.len() - delay;
    rms_index(&r[..n], &y[delay..delay + n])
}

/// The whole-sample lag (0..=max_lag) that minimises the RMS index of `y` against `r`.
pub fn best_lag(r: &[f64], y: &[f64], max_lag: usize) -> Option<(usize, f64)> {
    (0..=max_lag)
        .filter_map(|d| rms_index_delay_removed(r, y, d).map(|v| (d, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Largest absolute error `max |r − y|`.
pub fn peak_error(r: &[f64], y: &[f64]) -> Option<f64> {
    if r.len() != y.len() || r.is_empty() {
        return None;
    }
    Some(
        r.iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    )
}

/// Zero-phase brick-wall low-pass by FFT (for the in-band index): every component
/// above `fc_hz` removed.
pub fn lowpass_fft(x: &[f64], fs: f64, fc_hz: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let mut planner = realfft::RealFftPlanner::<f64>::new();
    let fwd = planner.plan_fft_forward(n);
    let inv = planner.plan_fft_inverse(n);
    let mut buf = x.to_vec();
    let mut spec = fwd.make_output_vec();
    if fwd.process(&mut buf, &mut spec).is_err() {
        return x.to_vec();
    }
    let df = fs / n as f64;
    for (k, v) in spec.iter_mut().enumerate() {
        if k as f64 * df > fc_hz {
            *v = crate::C64::new(0.0, 0.0);
        }
    }
    spec[0].im = 0.0;
    if n.is_multiple_of(2) {
        let last = spec.len() - 1;
        spec[last].im = 0.0;
    }
    let mut y = inv.make_output_vec();
    if inv.process(&mut spec, &mut y).is_err() {
        return x.to_vec();
    }
    y.iter_mut().for_each(|v| *v /= n as f64);
    y
}

/// The RMS index of the parts of `r` and `y` below `fc_hz`.
pub fn rms_index_in_band(r: &[f64], y: &[f64], fs: f64, fc_hz: f64) -> Option<f64> {
    rms_index(&lowpass_fft(r, fs, fc_hz), &lowpass_fft(y, fs, fc_hz))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_removal_finds_a_pure_lag() {
        let r: Vec<f64> = (0..200).map(|k| (0.1 * k as f64).sin()).collect();
        let mut y = vec![0.0; 3];
        y.extend_from_slice(&r[..197]);
        assert!(rms_index(&r, &y).unwrap() > 0.2);
        assert!(rms_index_delay_removed(&r, &y, 3).unwrap() < 1e-15);
        assert_eq!(best_lag(&r, &y, 10).unwrap().0, 3);
        assert_eq!(rms_index(&[0.0], &[1.0]), None);
    }
}
