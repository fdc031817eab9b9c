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

/// The whole-sample shift in `−max_shift..=max_shift` that minimises the RMS index:
/// positive when `y` lags `r` (`r[k]` matches `y[k + d]`), negative when it leads.
pub fn best_shift(r: &[f64], y: &[f64], max_shift: usize) -> Option<(i64, f64)> {
    if r.len() != y.len() {
        return None;
    }
    let n = r.len();
    let max = max_shift.min(n.saturating_sub(1));
    // Each shift's sums as `rms_index` forms them (in order, from the first pair),
    // four shifts side by side in one pass: the same arithmetic per shift, so the
    // same bits, with four independent additions in flight instead of one.
    let mut best: Option<(i64, f64)> = None;
    let mut consider = |d: i64, v: Option<f64>| {
        if let Some(v) = v
            && best.is_none_or(|(_, b)| v.total_cmp(&b).is_lt())
        {
            best = Some((d, v));
        }
    };
    // Lags d ≥ 0 pair r[k] with y[k + d]; leads pair r[k + d] with y[k].
    for lead in [false, true] {
        let first = usize::from(lead);
        let mut d0 = first;
        while d0 <= max {
            let lanes = (max + 1 - d0).min(4);
            let mut num = [-0.0f64; 4];
            let mut den = [-0.0f64; 4];
            let pair = |j: usize, k: usize| {
                let d = d0 + j;
                if lead {
                    (r[k + d], y[k])
                } else {
                    (r[k], y[k + d])
                }
            };
            // Every lane has pairs up to n − (d0 + lanes − 1); then each its tail.
            let common = n - (d0 + lanes - 1);
            for k in 0..common {
                for j in 0..lanes {
                    let (a, b) = pair(j, k);
                    num[j] += (a - b) * (a - b);
                    den[j] += a * a;
                }
            }
            for j in 0..lanes {
                for k in common..n - (d0 + j) {
                    let (a, b) = pair(j, k);
                    num[j] += (a - b) * (a - b);
                    den[j] += a * a;
                }
                let v = (num[j] / den[j]).sqrt();
                let d = (d0 + j) as i64;
                consider(
                    if lead { -d } else { d },
                    (den[j] > 0.0 && v.is_finite()).then_some(v),
                );
            }
            d0 += lanes;
        }
    }
    best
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
    let fwd = crate::fft::forward(n);
    let inv = crate::fft::inverse(n);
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

/// The RMS index split by frequency: for each band `[edges[i], edges[i+1])` Hz,
/// `sqrt(Σ_band |E|² / Σ_all |R|²)` with `E`, `R` the spectra of `r − y` and `r`
/// (one real FFT of the whole record each, no window). By Parseval the squares of
/// the parts add up to the square of [`rms_index`] when the edges cover 0 to fs/2
/// (the last band includes fs/2). `None` where [`rms_index`] is, or for edges that
/// are not increasing.
///
/// ```
/// use sismo_core::metrics::{rms_index, rms_index_by_band};
/// let r: Vec<f64> = (0..1000).map(|k| (0.02 * k as f64).sin()).collect();
/// let y: Vec<f64> = r.iter().enumerate().map(|(k, v)| 0.9 * v + 0.01 * (2.0 * k as f64).sin()).collect();
/// let parts = rms_index_by_band(&r, &y, 1000.0, &[0.0, 100.0, 500.0]).unwrap();
/// let whole: f64 = parts.iter().map(|p| p * p).sum::<f64>().sqrt();
/// assert!((whole - rms_index(&r, &y).unwrap()).abs() < 1e-12);
/// ```
pub fn rms_index_by_band(r: &[f64], y: &[f64], fs: f64, edges: &[f64]) -> Option<Vec<f64>> {
    rms_index(r, y)?;
    let increasing = edges.windows(2).all(|w| w[0] < w[1]);
    if edges.len() < 2 || !increasing || fs.is_nan() || fs <= 0.0 {
        return None;
    }
    let n = r.len();
    let fwd = crate::fft::forward(n);
    let spectrum = |x: Vec<f64>| {
        let mut buf = x;
        let mut spec = fwd.make_output_vec();
        fwd.process(&mut buf, &mut spec).ok().map(|_| spec)
    };
    let e = spectrum(r.iter().zip(y).map(|(a, b)| a - b).collect())?;
    let rs = spectrum(r.to_vec())?;
    // One-sided spectrum: every bin but DC (and Nyquist for an even length) stands
    // for two.
    let weight = |k: usize| {
        if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
            1.0
        } else {
            2.0
        }
    };
    let total: f64 = rs
        .iter()
        .enumerate()
        .map(|(k, c)| weight(k) * c.norm_sqr())
        .sum();
    let df = fs / n as f64;
    let last = edges.len() - 2;
    let parts = (0..=last)
        .map(|b| {
            let part: f64 = e
                .iter()
                .enumerate()
                .filter(|(k, _)| {
                    let f = *k as f64 * df;
                    f >= edges[b] && (f < edges[b + 1] || (b == last && f <= edges[b + 1]))
                })
                .map(|(k, c)| weight(k) * c.norm_sqr())
                .sum();
            (part / total).sqrt()
        })
        .collect::<Vec<f64>>();
    parts.iter().all(|v| v.is_finite()).then_some(parts)
}

/// The RMS index of the parts of `r` and `y` below `fc_hz`.
pub fn rms_index_in_band(r: &[f64], y: &[f64], fs: f64, fc_hz: f64) -> Option<f64> {
    rms_index(&lowpass_fft(r, fs, fc_hz), &lowpass_fft(y, fs, fc_hz))
}

/// The Pearson correlation of `r` and `y` (1 is a perfect match of shape).
pub fn correlation(r: &[f64], y: &[f64]) -> Option<f64> {
    if r.len() != y.len() || r.len() < 2 {
        return None;
    }
    let n = r.len() as f64;
    let (mr, my) = (r.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sry, mut srr, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in r.iter().zip(y) {
        sry += (a - mr) * (b - my);
        srr += (a - mr) * (a - mr);
        syy += (b - my) * (b - my);
    }
    let c = sry / (srr * syy).sqrt();
    c.is_finite().then_some(c)
}

/// The peak error as labs quote it: `(max|y| − max|r|) / max|r|`, signed (positive
/// when the table overshoots the reference's peak).
pub fn peak_error_signed(r: &[f64], y: &[f64]) -> Option<f64> {
    if r.len() != y.len() || r.is_empty() {
        return None;
    }
    let pr = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let py = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let e = (py - pr) / pr;
    (pr > 0.0 && e.is_finite()).then_some(e)
}

/// Welch segment for the lab metrics: about 2 s, a power of two, at least 8
/// averages where the record allows, at least 64 samples.
fn metric_segment(n: usize, fs: f64) -> usize {
    let target = (2.0 * fs).max(64.0) as usize;
    let mut seg = target.next_power_of_two();
    while seg > 64 && seg * 4 > n {
        seg /= 2;
    }
    seg
}

/// The band that holds the reference's energy: the frequencies below which 0.5 %
/// and 99.5 % of its power lies (Welch PSD), Hz.
pub fn reference_band(r: &[f64], fs: f64) -> Option<(f64, f64)> {
    reference_spectra(r, fs).band
}

fn band_of(p: &[f64], fs: f64, seg: usize) -> Option<(f64, f64)> {
    let total: f64 = p.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let df = fs / seg as f64;
    let (mut acc, mut lo, mut hi) = (0.0, None, None);
    for (k, v) in p.iter().enumerate() {
        acc += v;
        if lo.is_none() && acc >= 0.005 * total {
            lo = Some((k as f64 * df).max(df));
        }
        if hi.is_none() && acc >= 0.995 * total {
            hi = Some(k as f64 * df);
        }
    }
    match (lo, hi) {
        (Some(l), Some(h)) if h > l => Some((l, h)),
        _ => None,
    }
}

/// What the metrics compute from a reference alone: its Welch PSD, its band and
/// its response spectrum over [`srs_band`]. Every run of a test is judged against
/// the same reference, and so is each figure of it, so the last few are kept
/// (the reference itself with them: a hit is the same samples, bit for bit, at
/// the same rate).
struct ReferenceSpectra {
    fs: f64,
    reference: Vec<f64>,
    /// The Welch segment, and the PSD at it (none when the reference is shorter).
    psd: Option<(usize, Vec<f64>)>,
    band: Option<(f64, f64)>,
    /// The response spectrum's frequencies and the reference's ordinates (none
    /// if the reference is not finite).
    srs: Option<(Vec<f64>, Vec<f64>)>,
}

/// References longer than this are not kept (a long record's spectra are
/// computed again rather than held).
const KEPT_SAMPLES: usize = 1 << 21;
/// How many references' spectra are kept.
const KEPT_REFERENCES: usize = 8;

static KEPT: std::sync::Mutex<Vec<std::sync::Arc<ReferenceSpectra>>> =
    std::sync::Mutex::new(Vec::new());

fn same_samples(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn reference_spectra(r: &[f64], fs: f64) -> std::sync::Arc<ReferenceSpectra> {
    use std::sync::Arc;
    let kept = |list: &Vec<Arc<ReferenceSpectra>>| {
        list.iter()
            .find(|k| k.fs.to_bits() == fs.to_bits() && same_samples(&k.reference, r))
            .cloned()
    };
    if let Some(hit) = KEPT.lock().ok().and_then(|l| kept(&l)) {
        return hit;
    }
    let seg = metric_segment(r.len(), fs);
    let psd = (r.len() >= seg)
        .then(|| {
            let mut w =
                crate::spectral::WelchPlan::new(crate::spectral::WelchConfig::new(fs, seg)).ok()?;
            w.psd(r).ok().map(|p| (seg, p))
        })
        .flatten();
    let band = psd.as_ref().and_then(|(seg, p)| band_of(p, fs, *seg));
    let srs = {
        let [lo, hi] = srs_band(band, fs);
        let f = crate::response_spectrum::octave_frequencies(lo, hi, 12);
        crate::response_spectrum::response_spectrum(r, fs, &f, 0.05)
            .ok()
            .map(|sr| (f, sr))
    };
    let made = Arc::new(ReferenceSpectra {
        fs,
        reference: r.to_vec(),
        psd,
        band,
        srs,
    });
    if r.len() <= KEPT_SAMPLES
        && let Ok(mut list) = KEPT.lock()
        && kept(&list).is_none()
    {
        list.insert(0, made.clone());
        list.truncate(KEPT_REFERENCES);
    }
    made
}

/// How a run compares with its reference the way a lab judges a test.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LabMetrics {
    /// Eq. 27 on the measured acceleration, fraction.
    pub rms_index: Option<f64>,
    /// Eq. 27 on the platform's acceleration, where the table reports it.
    pub rms_index_true: Option<f64>,
    /// `(max|y| − max|r|)/max|r|`, measured, signed fraction.
    pub peak_error: Option<f64>,
    /// Pearson correlation of reference and measured acceleration.
    pub correlation: Option<f64>,
    /// Fraction of the 5 %-damped response-spectrum ordinates (1/12 octave over
    /// `srs_band_hz`) of the measured acceleration within ±10 % of the reference's.
    pub srs_within_10pct: Option<f64>,
    /// The spectrum's band: the reference's band within 0.5–33 Hz, Hz.
    pub srs_band_hz: Option<[f64; 2]>,
    /// Fraction of Welch PSD lines in the reference's band where the measured
    /// acceleration is within ±3 dB of the reference.
    pub psd_within_3db: Option<f64>,
    /// The reference's band (0.5 %–99.5 % of its power), Hz.
    pub psd_band_hz: Option<[f64; 2]>,
}

/// A spectrum of the reference and the same spectrum of the response, at `freqs`.
pub type SpectrumPair = (Vec<f64>, Vec<f64>, Vec<f64>);

/// The band of the response-spectrum comparison: the reference's band (see
/// [`reference_band`]) clipped to 0.5–33 Hz (and below a tenth of the rate), or
/// 0.5–33 Hz if that leaves nothing.
fn srs_band(band: Option<(f64, f64)>, fs: f64) -> [f64; 2] {
    let top = 33.0_f64.min(0.1 * fs);
    match band {
        Some((lo, hi)) if hi.min(top) > lo.max(0.5) * 1.1 => [lo.max(0.5), hi.min(top)],
        _ => [0.5, top],
    }
}

/// The response spectra of the reference (kept) and of `y` over the reference's
/// [`srs_band`].
fn srs_pair_of(rs: &ReferenceSpectra, y: &[f64]) -> Option<SpectrumPair> {
    let (f, sr) = rs.srs.as_ref()?;
    let sy = crate::response_spectrum::response_spectrum(y, rs.fs, f, 0.05).ok()?;
    Some((f.clone(), sr.clone(), sy))
}

/// The Welch PSDs of the reference (kept) and of `y` over `(lo, hi)`.
fn psd_pair_of(rs: &ReferenceSpectra, y: &[f64], (lo, hi): (f64, f64)) -> Option<SpectrumPair> {
    let (seg, pr) = rs.psd.as_ref()?;
    let mut w =
        crate::spectral::WelchPlan::new(crate::spectral::WelchConfig::new(rs.fs, *seg)).ok()?;
    let py = w.psd(y).ok()?;
    let f = w.frequencies();
    let keep: Vec<usize> = (0..f.len()).filter(|&k| f[k] >= lo && f[k] <= hi).collect();
    Some((
        keep.iter().map(|&k| f[k]).collect(),
        keep.iter().map(|&k| pr[k]).collect(),
        keep.iter().map(|&k| py[k]).collect(),
    ))
}

/// Response spectra (5 % damping, 1/12 octave over the reference's band within
/// 0.5–33 Hz) of `r` and `y`: frequencies, reference ordinates, response ordinates
/// (m/s²).
pub fn srs_pair(r: &[f64], y: &[f64], fs: f64) -> Option<SpectrumPair> {
    srs_pair_of(&reference_spectra(r, fs), y)
}

/// Welch PSDs of `r` and `y` over the reference's band: frequencies, reference,
/// response ((m/s²)²/Hz).
pub fn psd_pair(r: &[f64], y: &[f64], fs: f64) -> Option<SpectrumPair> {
    let rs = reference_spectra(r, fs);
    psd_pair_of(&rs, y, rs.band?)
}

/// The fraction of `(reference, response)` ordinates for which `close` holds
/// (none if there are no ordinates).
fn fraction_where(p: &SpectrumPair, close: impl Fn(f64, f64) -> bool) -> Option<f64> {
    let (_, a, b) = p;
    let n = a.iter().zip(b).filter(|(a, b)| close(**a, **b)).count();
    (!a.is_empty()).then(|| n as f64 / a.len() as f64)
}

/// The lab metrics of a run: `r` the reference, `y` the measured acceleration,
/// `truth` the platform's, where known (all m/s² at `fs`, the same length).
pub fn lab_metrics(r: &[f64], y: &[f64], truth: Option<&[f64]>, fs: f64) -> LabMetrics {
    let usable = r.len() == y.len() && y.iter().all(|v| v.is_finite());
    let rs = usable.then(|| reference_spectra(r, fs));
    let band = rs.as_ref().and_then(|rs| rs.band);
    let srs_band_hz = usable.then(|| srs_band(band, fs));
    let srs = rs.as_ref().and_then(|rs| srs_pair_of(rs, y));
    let psd = rs
        .as_ref()
        .and_then(|rs| band.and_then(|b| psd_pair_of(rs, y, b)));
    LabMetrics {
        rms_index: rms_index(r, y),
        rms_index_true: truth.and_then(|t| rms_index(r, t)),
        peak_error: usable.then(|| peak_error_signed(r, y)).flatten(),
        correlation: usable.then(|| correlation(r, y)).flatten(),
        srs_within_10pct: srs
            .as_ref()
            .and_then(|p| fraction_where(p, |a, b| a > 0.0 && (b / a - 1.0).abs() <= 0.10)),
        srs_band_hz: srs.as_ref().and(srs_band_hz),
        psd_within_3db: psd.as_ref().and_then(|p| {
            fraction_where(p, |a, b| {
                a > 0.0 && b > 0.0 && (10.0 * (b / a).log10()).abs() <= 3.0
            })
        }),
        psd_band_hz: band.map(|(l, h)| [l, h]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shift search as it was written first: every shift's index on its own.
    fn best_shift_one_by_one(r: &[f64], y: &[f64], max_shift: usize) -> Option<(i64, f64)> {
        if r.len() != y.len() {
            return None;
        }
        let max = max_shift.min(r.len().saturating_sub(1));
        let lags = (0..=max).map(|d| (d as i64, rms_index(&r[..r.len() - d], &y[d..])));
        let leads = (1..=max).map(|d| (-(d as i64), rms_index(&r[d..], &y[..y.len() - d])));
        lags.chain(leads)
            .filter_map(|(d, v)| v.map(|v| (d, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    #[test]
    fn the_shift_search_side_by_side_gives_the_one_by_one_bits() {
        let mut g = crate::noise::Gaussian::new(11);
        for (n, max, lag) in [
            (2000, 50, 3usize),
            (1999, 50, 0),
            (120, 50, 7),
            (60, 50, 2),
            (5, 50, 1),
            (1, 50, 0),
            (2, 1, 0),
            (700, 7, 5),
            (700, 0, 0),
        ] {
            let r: Vec<f64> = (0..n).map(|_| g.sample()).collect();
            let y: Vec<f64> = (0..n)
                .map(|k| if k >= lag { 0.9 * r[k - lag] } else { 0.0 } + 0.05 * g.sample())
                .collect();
            for (a, b) in [(&r, &y), (&y, &r)] {
                let ours = best_shift(a, b, max);
                let theirs = best_shift_one_by_one(a, b, max);
                assert_eq!(
                    ours.map(|(d, v)| (d, v.to_bits())),
                    theirs.map(|(d, v)| (d, v.to_bits())),
                    "n {n}, max {max}"
                );
            }
        }
        // A silent reference has no index at any shift.
        assert_eq!(best_shift(&[0.0; 30], &[1.0; 30], 5), None);
        assert_eq!(best_shift(&[1.0; 3], &[1.0; 4], 5), None);
    }

    #[test]
    fn the_index_split_by_band_finds_an_error_where_it_is_and_adds_up() {
        let fs = 1000.0;
        let n = 20_000;
        let r = crate::signal::band_limited_noise(n, fs, 2.0, 45.0, 3).unwrap();
        let rr = (r.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        // A 150 Hz sine of RMS 0.05·rr on a perfect run: all of it in 128–256 Hz.
        let a = 0.05 * rr * std::f64::consts::SQRT_2;
        let y: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(k, v)| v + a * (2.0 * std::f64::consts::PI * 150.0 * k as f64 / fs).sin())
            .collect();
        let edges = [0.0, 2.0, 45.0, 128.0, 256.0, 500.0];
        let parts = rms_index_by_band(&r, &y, fs, &edges).unwrap();
        assert!((parts[3] - 0.05).abs() < 1e-9, "{parts:?}");
        assert!(parts.iter().enumerate().all(|(i, p)| i == 3 || *p < 1e-12));
        // A scaled, noisy run: the squares add up to the whole index's, for even
        // and odd lengths (the Nyquist bin counted once).
        for len in [n, n - 1] {
            let mut g = crate::noise::Gaussian::new(5);
            let (r, y): (Vec<f64>, Vec<f64>) = r[..len]
                .iter()
                .map(|v| (*v, 0.93 * v + 0.02 * g.sample()))
                .unzip();
            let parts = rms_index_by_band(&r, &y, fs, &edges).unwrap();
            let whole = parts.iter().map(|p| p * p).sum::<f64>().sqrt();
            let idx = rms_index(&r, &y).unwrap();
            assert!((whole - idx).abs() < 1e-12 * idx, "{whole} vs {idx}");
        }
        // Bad edges and a silent reference give nothing.
        assert_eq!(rms_index_by_band(&r, &y, fs, &[0.0, 0.0, 500.0]), None);
        assert_eq!(rms_index_by_band(&r, &y, fs, &[10.0]), None);
        assert_eq!(rms_index_by_band(&[0.0; 8], &[1.0; 8], fs, &edges), None);
    }

    #[test]
    fn lab_metrics_of_a_perfect_and_of_a_scaled_run() {
        let fs = 1000.0;
        let r = crate::signal::band_limited_noise(20_000, fs, 2.0, 45.0, 3).unwrap();
        let m = lab_metrics(&r, &r, Some(&r), fs);
        assert_eq!(m.rms_index, Some(0.0));
        assert_eq!(m.srs_within_10pct, Some(1.0));
        assert_eq!(m.psd_within_3db, Some(1.0));
        assert!((m.correlation.unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(m.peak_error, Some(0.0));
        let band = m.psd_band_hz.unwrap();
        assert!(
            band[0] > 1.0 && band[0] < 3.0 && band[1] > 40.0 && band[1] < 47.0,
            "{band:?}"
        );
        // 1.2× everywhere: every spectral ordinate 20 % high (outside ±10 %), the PSD
        // 1.58 dB high (inside ±3 dB); 1.5×: 3.5 dB, outside.
        let y: Vec<f64> = r.iter().map(|v| 1.2 * v).collect();
        let m = lab_metrics(&r, &y, None, fs);
        assert_eq!(m.srs_within_10pct, Some(0.0));
        assert_eq!(m.psd_within_3db, Some(1.0));
        assert!((m.peak_error.unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(m.rms_index_true, None);
        let y: Vec<f64> = r.iter().map(|v| 1.5 * v).collect();
        assert_eq!(lab_metrics(&r, &y, None, fs).psd_within_3db, Some(0.0));
        // A response with NaN has no spectral metrics, and no NaN anywhere.
        let mut bad = r.clone();
        bad[5] = f64::NAN;
        let m = lab_metrics(&r, &bad, None, fs);
        assert_eq!(
            (m.srs_within_10pct, m.psd_within_3db, m.correlation),
            (None, None, None)
        );
    }

    #[test]
    fn shifts_are_found_both_ways() {
        let r: Vec<f64> = (0..300)
            .map(|k| (0.1 * k as f64).sin() + (0.37 * k as f64).cos())
            .collect();
        let late: Vec<f64> = (0..300)
            .map(|k| if k >= 2 { r[k - 2] } else { 0.0 })
            .collect();
        let early: Vec<f64> = (0..300)
            .map(|k| r.get(k + 3).copied().unwrap_or(0.0))
            .collect();
        assert_eq!(best_shift(&r, &late, 10).unwrap().0, 2);
        assert_eq!(best_shift(&r, &early, 10).unwrap().0, -3);
        assert!(best_shift(&r, &early, 10).unwrap().1 < 1e-12);
    }

    #[test]
    fn delay_removal_finds_a_pure_lag() {
        let r: Vec<f64> = (0..200).map(|k| (0.1 * k as f64).sin()).collect();
        let mut y = vec![0.0; 3];
        y.extend_from_slice(&r[..197]);
        assert!(rms_index(&r, &y).unwrap() > 0.2);
        assert!(rms_index_delay_removed(&r, &y, 3).unwrap() < 1e-15);
        assert_eq!(best_shift(&r, &y, 10).unwrap().0, 3);
        assert_eq!(rms_index(&[0.0], &[1.0]), None);
    }

    /// The reference's spectra are kept between calls: what comes out with them
    /// kept is what comes out computed afresh (after eight other references have
    /// pushed them out), and a reference one bit away is not taken for the kept one.
    #[test]
    fn kept_reference_spectra_give_the_same_bits_and_only_for_the_same_reference() {
        let fs = 1000.0;
        let mut g = crate::noise::Gaussian::new(5);
        let r: Vec<f64> = (0..8000).map(|_| g.sample()).collect();
        let y: Vec<f64> = r.iter().map(|v| 0.9 * v + 0.01 * g.sample()).collect();
        let bits = |m: &LabMetrics| format!("{m:?}");
        let first = lab_metrics(&r, &y, None, fs);
        let again = lab_metrics(&r, &y, None, fs);
        assert_eq!(bits(&first), bits(&again));
        let (srs, psd) = (srs_pair(&r, &y, fs), psd_pair(&r, &y, fs));
        for k in 0..KEPT_REFERENCES + 1 {
            let other: Vec<f64> = r.iter().map(|v| v * (2.0 + k as f64)).collect();
            lab_metrics(&other, &y, None, fs);
        }
        let fresh = lab_metrics(&r, &y, None, fs);
        assert_eq!(bits(&first), bits(&fresh));
        assert_eq!(srs, srs_pair(&r, &y, fs));
        assert_eq!(psd, psd_pair(&r, &y, fs));
        // One sample changed: its own spectrum, not the kept one (the largest
        // sample doubled moves the stiff oscillators' peaks).
        let srs = srs.unwrap();
        let peak = (0..r.len())
            .max_by(|&a, &b| r[a].abs().total_cmp(&r[b].abs()))
            .unwrap();
        let mut near = r.clone();
        near[peak] *= 2.0;
        let near_srs = srs_pair(&near, &y, fs).unwrap();
        assert_eq!(
            near_srs.1,
            crate::response_spectrum::response_spectrum(&near, fs, &near_srs.0, 0.05).unwrap()
        );
        assert_ne!(
            near_srs.1, srs.1,
            "the kept spectrum was taken for another reference"
        );
        // One bit away: computed afresh too.
        let mut bit = r.clone();
        bit[peak] = f64::from_bits(bit[peak].to_bits() ^ 1);
        let bit_srs = srs_pair(&bit, &y, fs).unwrap();
        assert_eq!(
            bit_srs.1,
            crate::response_spectrum::response_spectrum(&bit, fs, &bit_srs.0, 0.05).unwrap()
        );
        let slow = srs_pair(&r, &y, 500.0).unwrap();
        assert_ne!(slow.0, srs.0);
    }
}
