//! The acceleration response spectrum: the peak absolute acceleration of a damped
//! single-degree-of-freedom oscillator on the table, for a set of natural
//! frequencies — what seismic qualification compares a test against.
//!
//! Each oscillator `ẍ + 2ζω·ẋ + ω²·x = −a(t)` (x relative to the base, a the base
//! acceleration) is stepped by the Nigam–Jennings recursion, exact when `a` is
//! piecewise linear between samples (Nigam & Jennings 1969): no integration error at
//! any step, for any natural frequency below Nyquist. The absolute acceleration is
//! `ẍ + a = −(2ζω·ẋ + ω²·x)`.

use crate::{Error, Result};

/// The exact transition over one sample of an oscillator with natural frequency
/// `f_hz` and damping `zeta` (0 < ζ < 1): `[x, v]⁺ = A·[x, v] + B·[a, a⁺]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oscillator {
    a: [[f64; 2]; 2],
    b: [[f64; 2]; 2],
    two_zeta_w: f64,
    w2: f64,
}

impl Oscillator {
    /// The recursion for `f_hz` at `fs` with damping `zeta`.
    pub fn new(f_hz: f64, zeta: f64, fs: f64) -> Result<Self> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
        }
        if !(f_hz.is_finite() && f_hz > 0.0 && f_hz < fs / 2.0) {
            return Err(Error::invalid(
                "frequency",
                format!("must lie in (0, {}) Hz, got {f_hz}", fs / 2.0),
            ));
        }
        if !(zeta.is_finite() && zeta > 0.0 && zeta < 1.0) {
            return Err(Error::invalid(
                "damping",
                format!("must lie in (0, 1), got {zeta}"),
            ));
        }
        let h = 1.0 / fs;
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let r = (1.0 - zeta * zeta).sqrt();
        let wd = w * r;
        let e = (-zeta * w * h).exp();
        let (s, c) = (wd * h).sin_cos();
        let q = zeta / r;
        let a = [
            [e * (q * s + c), e * s / wd],
            [-w / r * e * s, e * (c - q * s)],
        ];
        let w2 = w * w;
        let w3h = w2 * w * h;
        let k1 = (2.0 * zeta * zeta - 1.0) / (w2 * h);
        let k2 = 2.0 * zeta / w3h;
        let cs = c - q * s;
        let ds = wd * s + zeta * w * c;
        let b = [
            [
                e * ((k1 + zeta / w) * s / wd + (k2 + 1.0 / w2) * c) - k2,
                -e * (k1 * s / wd + k2 * c) - 1.0 / w2 + k2,
            ],
            [
                e * ((k1 + zeta / w) * cs - (k2 + 1.0 / w2) * ds) + 1.0 / (w2 * h),
                -e * (k1 * cs - k2 * ds) - 1.0 / (w2 * h),
            ],
        ];
        Ok(Oscillator {
            a,
            b,
            two_zeta_w: 2.0 * zeta * w,
            w2,
        })
    }

    /// The absolute acceleration at each sample of the base acceleration `base`,
    /// starting from rest (lazily: nothing is allocated).
    pub fn responses<'a>(&'a self, base: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        let mut state = (0.0, 0.0, 0.0); // x, v, previous base sample
        base.iter().map(move |&a1| {
            let (x, v, a0) = state;
            let xn = self.a[0][0] * x + self.a[0][1] * v + self.b[0][0] * a0 + self.b[0][1] * a1;
            let vn = self.a[1][0] * x + self.a[1][1] * v + self.b[1][0] * a0 + self.b[1][1] * a1;
            state = (xn, vn, a1);
            -(self.two_zeta_w * vn + self.w2 * xn)
        })
    }

    /// The peak absolute acceleration for `base`, from rest.
    pub fn peak(&self, base: &[f64]) -> f64 {
        self.responses(base).fold(0.0, |p, y| p.max(y.abs()))
    }
}

/// Frequencies spaced `1/per_octave` octave from `lo` up to `hi` inclusive (within
/// rounding), Hz.
pub fn octave_frequencies(lo: f64, hi: f64, per_octave: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi >= lo && per_octave > 0) {
        return Vec::new();
    }
    let n = ((hi / lo).log2() * per_octave as f64 + 1e-9).floor() as usize;
    (0..=n)
        .map(|k| lo * 2f64.powf(k as f64 / per_octave as f64))
        .collect()
}

/// The acceleration response spectrum of `accel` (m/s² at `fs`) at `freqs` with
/// damping `zeta`: the peak absolute acceleration of each oscillator over the
/// record, starting from rest, m/s².
pub fn response_spectrum(accel: &[f64], fs: f64, freqs: &[f64], zeta: f64) -> Result<Vec<f64>> {
    if let Some(i) = accel.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "acceleration",
            format!("sample {i} is not a number"),
        ));
    }
    let oscillators = freqs
        .iter()
        .map(|&f| Oscillator::new(f, zeta, fs))
        .collect::<Result<Vec<_>>>()?;
    let mut peaks = Vec::with_capacity(oscillators.len());
    for chunk in oscillators.chunks(LANES) {
        // A short last chunk is padded with copies of its last oscillator, whose
        // extra peaks are dropped.
        let lanes: [Oscillator; LANES] = std::array::from_fn(|i| chunk[i.min(chunk.len() - 1)]);
        peaks.extend_from_slice(&peaks_of(&lanes, accel)[..chunk.len()]);
    }
    Ok(peaks)
}

/// Oscillators stepped together over one pass of the record.
const LANES: usize = 4;

/// The peaks of `LANES` oscillators over `base`, stepped side by side: each lane's
/// recursion is [`Oscillator::responses`]' own arithmetic in its order (the same
/// bits), and the independent lanes fill the processor's pipeline where one
/// recursion would wait on its previous step.
fn peaks_of(o: &[Oscillator; LANES], base: &[f64]) -> [f64; LANES] {
    let mut x = [0.0; LANES];
    let mut v = [0.0; LANES];
    let mut peak = [0.0f64; LANES];
    let mut a0 = 0.0;
    for &a1 in base {
        for i in 0..LANES {
            let c = &o[i];
            let xn = c.a[0][0] * x[i] + c.a[0][1] * v[i] + c.b[0][0] * a0 + c.b[0][1] * a1;
            let vn = c.a[1][0] * x[i] + c.a[1][1] * v[i] + c.b[1][0] * a0 + c.b[1][1] * a1;
            x[i] = xn;
            v[i] = vn;
            let y = -(c.two_zeta_w * vn + c.w2 * xn);
            peak[i] = peak[i].max(y.abs());
        }
        a0 = a1;
    }
    peak
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oscillators_stepped_side_by_side_give_each_ones_own_peak_to_the_bit() {
        let fs = 1000.0;
        let base: Vec<f64> = (0..5000)
            .map(|k| {
                let t = k as f64 / fs;
                (7.0 * t).sin() + 0.3 * (51.0 * t).cos() * (-(t - 2.0).powi(2)).exp()
            })
            .collect();
        // 7 frequencies: one full chunk and a padded one.
        let freqs = octave_frequencies(0.5, 33.0, 12)[..7].to_vec();
        let fast = response_spectrum(&base, fs, &freqs, 0.05).unwrap();
        for (f, p) in freqs.iter().zip(&fast) {
            let one = Oscillator::new(*f, 0.05, fs).unwrap().peak(&base);
            assert_eq!(one.to_bits(), p.to_bits(), "{f} Hz");
        }
        assert!(response_spectrum(&base, fs, &[], 0.05).unwrap().is_empty());
    }

    /// The exact one-step transition by the matrix exponential of the augmented
    /// system [x, v, a, ȧ] (ȧ constant over the step): scaling and squaring of a
    /// Taylor series — an independent route to the same numbers.
    fn expm_step(f: f64, zeta: f64, fs: f64) -> [[f64; 4]; 4] {
        let w = 2.0 * std::f64::consts::PI * f;
        let h = 1.0 / fs;
        let m = [
            [0.0, 1.0, 0.0, 0.0],
            [-w * w, -2.0 * zeta * w, -1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0],
        ];
        let mul = |a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]| {
            let mut c = [[0.0; 4]; 4];
            for i in 0..4 {
                for j in 0..4 {
                    for k in 0..4 {
                        c[i][j] += a[i][k] * b[k][j];
                    }
                }
            }
            c
        };
        let squarings = 10;
        let t = h / (1u32 << squarings) as f64;
        let mut term = [[0.0; 4]; 4];
        let mut e = [[0.0; 4]; 4];
        for i in 0..4 {
            term[i][i] = 1.0;
            e[i][i] = 1.0;
        }
        let mt: [[f64; 4]; 4] = std::array::from_fn(|i| std::array::from_fn(|j| m[i][j] * t));
        for n in 1..20 {
            term = mul(&term, &mt);
            for i in 0..4 {
                for j in 0..4 {
                    term[i][j] /= n as f64;
                    e[i][j] += term[i][j];
                }
            }
        }
        for _ in 0..squarings {
            e = mul(&e, &e);
        }
        e
    }

    #[test]
    fn the_recursion_is_the_exact_transition() {
        for (f, zeta, fs) in [
            (0.5, 0.05, 1000.0),
            (10.0, 0.05, 1000.0),
            (33.0, 0.02, 200.0),
            (100.0, 0.3, 1000.0),
        ] {
            let o = Oscillator::new(f, zeta, fs).unwrap();
            let e = expm_step(f, zeta, fs);
            let h = 1.0 / fs;
            // [x, v]⁺ = E[0..2][0..2]·[x, v] + E[.][2]·a + E[.][3]·(a⁺ − a)/h.
            let want_a = [[e[0][0], e[0][1]], [e[1][0], e[1][1]]];
            let want_b = [
                [e[0][2] - e[0][3] / h, e[0][3] / h],
                [e[1][2] - e[1][3] / h, e[1][3] / h],
            ];
            for i in 0..2 {
                for j in 0..2 {
                    let tol = 1e-9 * want_a[i][j].abs().max(1e-12);
                    assert!(
                        (o.a[i][j] - want_a[i][j]).abs() <= tol.max(1e-13),
                        "A{i}{j} at {f} Hz"
                    );
                    let scale = want_b[0][0]
                        .abs()
                        .max(want_b[0][1].abs())
                        .max(want_b[i][j].abs());
                    assert!(
                        (o.b[i][j] - want_b[i][j]).abs() <= 1e-8 * scale,
                        "B{i}{j} at {f} Hz: {} vs {}",
                        o.b[i][j],
                        want_b[i][j]
                    );
                }
            }
        }
    }

    #[test]
    fn a_long_sine_gives_the_closed_form_transmissibility() {
        // Steady state of the absolute acceleration for a base sine of frequency f:
        // |T| = sqrt((1 + (2ζr)²) / ((1 − r²)² + (2ζr)²)), r = f/fn.
        let fs = 1000.0;
        let f = 5.0;
        let zeta = 0.05;
        let n = 40_000;
        let w = 2.0 * std::f64::consts::PI * f;
        let base: Vec<f64> = (0..n).map(|k| (w * k as f64 / fs).sin()).collect();
        for fnat in [1.0, 4.0, 5.0, 7.5, 30.0] {
            let o = Oscillator::new(fnat, zeta, fs).unwrap();
            let y: Vec<f64> = o.responses(&base).collect();
            // The transient has decayed by e^{-ζωn·t} after 30 s; take the last 2 s.
            let amp = y[n - 2000..].iter().map(|v| v.abs()).fold(0.0, f64::max);
            let r = f / fnat;
            let t = ((1.0 + (2.0 * zeta * r).powi(2))
                / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)))
            .sqrt();
            assert!((amp / t - 1.0).abs() < 2e-4, "fn {fnat}: {amp} vs {t}");
        }
    }

    #[test]
    fn a_stiff_oscillator_reads_the_peak_acceleration() {
        // Far above the record's content the oscillator moves with the base: the
        // spectrum's high-frequency end is the peak ground acceleration.
        let fs = 1000.0;
        let base: Vec<f64> = (0..4000)
            .map(|k| {
                let t = k as f64 / fs;
                (2.0 * std::f64::consts::PI * 1.3 * t).sin() * (-(t - 2.0).powi(2)).exp()
            })
            .collect();
        let pga = base.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let s = response_spectrum(&base, fs, &[100.0], 0.05).unwrap();
        assert!((s[0] / pga - 1.0).abs() < 1e-3, "{} vs {pga}", s[0]);
        assert!(response_spectrum(&[0.0, f64::NAN], fs, &[1.0], 0.05).is_err());
        assert!(Oscillator::new(600.0, 0.05, fs).is_err());
    }

    #[test]
    fn twelve_per_octave_from_half_a_hertz_to_33() {
        let f = octave_frequencies(0.5, 33.0, 12);
        assert_eq!(f.len(), 73);
        assert!((f[12] - 1.0).abs() < 1e-12 && (f[72] - 32.0).abs() < 1e-9);
    }
}
