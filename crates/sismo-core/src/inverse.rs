//! Stable inverses of discrete models with non-minimum-phase zeros.
//!
//! Write the model as `P(z) = K · Π(z − zₛ) Π(z − zᵤ) / Π(z − p)` with the
//! acceptable zeros `zₛ` inside the unit circle and the `m` unacceptable zeros `zᵤ`
//! on or outside it (`N_u(z) = Π(z − zᵤ)`), and let `r = #poles − #zeros` be its
//! relative degree (a pure delay counts in it). The exact inverse has poles at the
//! `zᵤ`, so every method replaces `1/N_u` by something stable:
//!
//! | method | `C(z)` | tracking `T = P·C` | preview |
//! |---|---|---|---|
//! | ZMETC (paper eq. 13–14) | `D / (K N_s N_u*)` | all-pass `N_u/N_u*` | `r` |
//! | ZPETC (Tomizuka) | `D N_u* / (K N_s N_u(1)² zᵐ)` | `|N_u|²/N_u(1)²`, zero phase | `r + m` |
//! | NPZ-ignore | `D / (K N_s N_u(1))` | `N_u/N_u(1)` | `r + m` |
//! | exact, truncated | `D/(K N_s zᵐ) · [zᵐ/N_u]₀..N` | `→ 1` as N grows | `r + N` |
//!
//! with `N_u*(z) = zᵐ N_u(1/z) = Π(1 − zᵤ z)` the reciprocal polynomial: it has the
//! roots `1/zᵤ`, `|N_u*| = |N_u|` on the unit circle and `N_u*(1) = N_u(1)`, so
//! every method has `T(1) = +1`, whatever the sign of `K`.
//!
//! Every inverse is stored as `C(z) = z^preview · fir(z⁻¹) · filter(z)` with `filter`
//! causal and proper and `fir` a causal FIR (just `[1]` except for the exact method):
//! `preview` samples of the future reference are needed. Offline, where the whole
//! reference is known, [`StableInverse::apply_offline`] uses them; online the same
//! causal filter runs `preview` samples late.

use crate::filter::{Fir, SosCoeffs, SosFilter};
use crate::tf::{Domain, Zpk};
use crate::{C64, Error, Result};
use std::f64::consts::PI;

/// Which stable inverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InverseMethod {
    /// Zero magnitude error tracking control: NMP zeros reflected inside (paper eq. 13).
    Zmetc,
    /// Zero phase error tracking control (Tomizuka 1987), DC gain normalised.
    Zpetc,
    /// Non-minimum-phase zeros ignored, DC gain matched.
    NpzIgnore,
    /// Exact stable inverse: the anticausal part's impulse response truncated after
    /// `n` samples of preview.
    Exact {
        /// Length of the anticausal expansion, samples.
        n: usize,
    },
}

/// The preview an exact inverse gets when none is asked, samples.
pub const DEFAULT_EXACT_PREVIEW: usize = 20;

/// The names [`InverseMethod`]'s `FromStr` reads, for messages.
pub const INVERSE_NAMES: &str = "zmetc, zpetc, npzi or preview (exact)";

impl std::str::FromStr for InverseMethod {
    type Err = crate::Error;

    /// `zmetc`, `zpetc`, `npzi`, or `preview` (also written `exact`) with
    /// [`DEFAULT_EXACT_PREVIEW`] samples; the one reading of an inverse's name, for
    /// the command line and the design file alike.
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "zmetc" => Ok(InverseMethod::Zmetc),
            "zpetc" => Ok(InverseMethod::Zpetc),
            "npzi" => Ok(InverseMethod::NpzIgnore),
            "preview" | "exact" => Ok(InverseMethod::Exact {
                n: DEFAULT_EXACT_PREVIEW,
            }),
            other => Err(crate::Error::invalid(
                "inverse method",
                format!("'{other}' is unknown; use {INVERSE_NAMES}"),
            )),
        }
    }
}

impl InverseMethod {
    /// This method with `n` samples of preview if it is an exact inverse.
    pub fn with_preview(self, n: usize) -> InverseMethod {
        match self {
            InverseMethod::Exact { .. } => InverseMethod::Exact { n },
            other => other,
        }
    }

    /// Short name as the CLI writes it.
    pub fn name(&self) -> &'static str {
        match self {
            InverseMethod::Zmetc => "zmetc",
            InverseMethod::Zpetc => "zpetc",
            InverseMethod::NpzIgnore => "npzi",
            InverseMethod::Exact { .. } => "preview",
        }
    }
}

/// A designed stable inverse `C(z) = z^preview · fir(z⁻¹) · filter(z)`.
#[derive(Debug, Clone, PartialEq)]
pub struct StableInverse {
    /// How it was made.
    pub method: InverseMethod,
    /// The causal, proper part.
    pub filter: Zpk,
    /// Causal FIR taps in powers of z⁻¹, in series with `filter`.
    pub fir: Vec<f64>,
    /// Samples of future reference the inverse needs.
    pub preview: usize,
    /// The unacceptable zeros of the model that the method treated.
    pub nmp_zeros: Vec<C64>,
}

/// How well `T = P·C` tracks, over a band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingReport {
    /// Largest |20 log10 |T|| in dB.
    pub max_gain_error_db: f64,
    /// Largest |phase(T)| in degrees (phase unwrapped from the low end).
    pub max_phase_error_deg: f64,
    /// Largest |T − 1|.
    pub max_abs_error: f64,
    /// Low-frequency group delay of T in samples (positive = T lags).
    pub delay_samples: f64,
}

fn validate_model(p: &Zpk) -> Result<f64> {
    let fs = p.domain.fs().ok_or_else(|| {
        Error::invalid(
            "model",
            "is continuous; stable inverses are designed for discrete models",
        )
    })?;
    if p.gain == 0.0 {
        return Err(Error::invalid("model", "has zero gain and no inverse"));
    }
    if !p.is_stable() {
        let worst = p.poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
        return Err(Error::invalid(
            "model",
            format!(
                "is unstable (a pole at |z| = {worst:.4} ≥ 1): the inverse of an unstable \
                 model is not a feedforward controller; re-identify the table with a stabilising loop"
            ),
        ));
    }
    Ok(fs)
}

/// `Π(1 − zᵤ)` (real for conjugate-closed sets).
fn nu_at_one(zu: &[C64]) -> f64 {
    zu.iter()
        .map(|z| C64::new(1.0, 0.0) - z)
        .product::<C64>()
        .re
}

/// Designs a stable inverse of `p`. Zeros with `|z| ≥ 1` are the unacceptable ones.
///
/// ```
/// use sismo_core::inverse::{design, InverseMethod};
/// use sismo_core::tf::{Domain, Zpk};
/// use sismo_core::C64;
/// // (z - 2)/(z (z - 0.5)): one NMP zero at 2.
/// let p = Zpk::new(vec![C64::new(2.0, 0.0)], vec![C64::new(0.0, 0.0), C64::new(0.5, 0.0)], 1.0,
///                  Domain::discrete(100.0)).unwrap();
/// let inv = design(&p, InverseMethod::Zmetc).unwrap();
/// let t1 = p.eval(C64::new(1.0, 0.0)) * inv.eval(C64::new(1.0, 0.0));
/// assert!((t1 - 1.0).norm() < 1e-12);
/// ```
pub fn design(p: &Zpk, method: InverseMethod) -> Result<StableInverse> {
    let fs = validate_model(p)?;
    let d = Domain::discrete(fs);
    let (mp, nmp) = p.split_zeros(1.0);
    let zs = mp.zeros;
    let zu = nmp.zeros;
    let m = zu.len();
    if p.zeros.len() > p.poles.len() {
        return Err(Error::invalid(
            "model",
            format!(
                "is improper ({} zeros, {} poles): a plant cannot respond before it is driven",
                p.zeros.len(),
                p.poles.len()
            ),
        ));
    }
    let k = p.gain;
    let origin = C64::new(0.0, 0.0);
    // The raw inverse C = z^preview · (zeros, poles, gain); then made proper below.
    let (zeros, mut poles, gain, fir, extra_preview) = match method {
        InverseMethod::Zmetc => {
            let mut poles = zs.clone();
            poles.extend(zu.iter().map(|z| z.inv()));
            let lead: C64 = zu.iter().map(|z| -z).product();
            (p.poles.clone(), poles, 1.0 / (k * lead.re), vec![1.0], 0)
        }
        InverseMethod::Zpetc => {
            let nu1 = nu_at_one(&zu);
            let mut zeros = p.poles.clone();
            zeros.extend(zu.iter().map(|z| z.inv()));
            let mut poles = zs.clone();
            poles.extend(std::iter::repeat_n(origin, m));
            let lead: C64 = zu.iter().map(|z| -z).product();
            (zeros, poles, lead.re / (k * nu1 * nu1), vec![1.0], 0)
        }
        InverseMethod::NpzIgnore => {
            let nu1 = nu_at_one(&zu);
            (p.poles.clone(), zs.clone(), 1.0 / (k * nu1), vec![1.0], 0)
        }
        InverseMethod::Exact { n } => {
            if n > 100_000 {
                return Err(Error::invalid(
                    "preview",
                    format!("{n} samples of preview is not meaningful; use 10–50"),
                ));
            }
            // First factor D/(K N_s z^m); second z^m/N_u(z) expanded in powers of z.
            let mut poles = zs.clone();
            poles.extend(std::iter::repeat_n(origin, m));
            if m == 0 {
                // Minimum phase already: the plain inverse is exact.
                (p.poles.clone(), poles, 1.0 / k, vec![1.0], 0)
            } else {
                let mut g = anticausal_series(&zu, n);
                // Rescale the truncated series so that its DC value is exact
                // (z^m/N_u at z = 1 is 1/N_u(1)): T(1) = 1 whatever n.
                let sum: f64 = g.iter().sum();
                let want = 1.0 / nu_at_one(&zu);
                if sum != 0.0 && sum.is_finite() {
                    g.iter_mut().for_each(|v| *v *= want / sum);
                }
                // z^n · Σ_j g_{n-j} z^-j: taps reversed, n samples of preview.
                let fir: Vec<f64> = g.iter().rev().copied().collect();
                (p.poles.clone(), poles, 1.0 / k, fir, n)
            }
        }
    };
    // C(z) has (zeros - poles) samples of excess: that many samples of preview, and
    // the same number of poles at the origin make the remaining filter proper.
    let excess = zeros.len() as isize - poles.len() as isize;
    let preview_from_excess = excess.max(0) as usize;
    poles.extend(std::iter::repeat_n(origin, preview_from_excess));
    let filter = Zpk::new(zeros, poles, gain, d)?.cancel_exact();
    Ok(StableInverse {
        method,
        filter,
        fir,
        preview: preview_from_excess + extra_preview,
        nmp_zeros: zu,
    })
}

/// Power-series coefficients `g_0..g_n` of `z^m / N_u(z)` in positive powers of z,
/// stable inside `|z| < min |zᵤ|` (the anticausal, stable expansion).
fn anticausal_series(zu: &[C64], n: usize) -> Vec<f64> {
    let m = zu.len();
    // Q(w) = Π(1 − w/zᵤ) (real coefficients, ascending powers, Q(0) = 1).
    let mut q = vec![C64::new(1.0, 0.0)];
    for z in zu {
        let a = -z.inv();
        let mut next = vec![C64::new(0.0, 0.0); q.len() + 1];
        for (i, &v) in q.iter().enumerate() {
            next[i] += v;
            next[i + 1] += v * a;
        }
        q = next;
    }
    let q: Vec<f64> = q.iter().map(|v| v.re).collect();
    // 1/Q(w) = Σ c_k w^k by long division.
    let mut c = vec![0.0; n + 1];
    c[0] = 1.0;
    for kk in 1..=n {
        let mut s = 0.0;
        for j in 1..=m.min(kk) {
            s -= q[j] * c[kk - j];
        }
        c[kk] = s;
    }
    // z^m/N_u(z) = z^m / (Π(−zᵤ) · Q(z)) = Σ c_k z^{k+m} / Π(−zᵤ).
    let lead: f64 = zu.iter().map(|z| -z).product::<C64>().re;
    let mut g = vec![0.0; n + 1];
    for kk in m..=n {
        g[kk] = c[kk - m] / lead;
    }
    g
}

impl StableInverse {
    /// The same inverse fed `n` more samples ahead, `z^n·C`: used with ZMETC, whose
    /// all-pass error is nearly a pure delay (3.4 samples on eq. 25), it removes most
    /// of the phase error when the reference is known in advance.
    pub fn with_extra_preview(mut self, n: usize) -> Self {
        self.preview += n;
        self
    }

    /// Value of `C(z)` (preview included).
    pub fn eval(&self, z: C64) -> C64 {
        let x = z.inv();
        let fir = self
            .fir
            .iter()
            .rev()
            .fold(C64::new(0.0, 0.0), |acc, &v| acc * x + v);
        z.powu(self.preview as u32) * fir * self.filter.eval(z)
    }

    /// Sample rate in Hz.
    pub fn fs(&self) -> f64 {
        self.filter.domain.fs().unwrap_or(1.0)
    }

    /// The causal part `fir(z⁻¹)·filter(z)` evaluated at `z` (what runs online).
    pub fn eval_causal(&self, z: C64) -> C64 {
        self.eval(z) * z.powi(-(self.preview as i32))
    }

    /// The tracking function `T = P·C` at frequencies in Hz.
    pub fn tracking(&self, p: &Zpk, f_hz: &[f64]) -> Vec<C64> {
        f_hz.iter()
            .map(|&f| {
                let z = p.domain.point(f);
                p.eval(z) * self.eval(z)
            })
            .collect()
    }

    /// Gain, phase and delay of `T = P·C` over `[lo, hi]` Hz (401 points).
    pub fn tracking_report(&self, p: &Zpk, lo: f64, hi: f64) -> TrackingReport {
        let n = 401;
        let f: Vec<f64> = (0..n)
            .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
            .collect();
        let t = self.tracking(p, &f);
        let mut max_g: f64 = 0.0;
        let mut max_p: f64 = 0.0;
        let mut max_a: f64 = 0.0;
        let mut prev = 0.0;
        let mut offset = 0.0;
        let mut phases = Vec::with_capacity(n);
        for (k, v) in t.iter().enumerate() {
            max_g = max_g.max((20.0 * v.norm().log10()).abs());
            max_a = max_a.max((v - 1.0).norm());
            let mut ph = v.arg() + offset;
            if k > 0 {
                while ph - prev > PI {
                    ph -= 2.0 * PI;
                    offset -= 2.0 * PI;
                }
                while ph - prev < -PI {
                    ph += 2.0 * PI;
                    offset += 2.0 * PI;
                }
            }
            prev = ph;
            phases.push(ph);
            max_p = max_p.max(ph.to_degrees().abs());
        }
        TrackingReport {
            max_gain_error_db: max_g,
            max_phase_error_deg: max_p,
            max_abs_error: max_a,
            delay_samples: self.low_frequency_delay(p),
        }
    }

    /// Group delay of `T` near DC, in samples, from the phase slope at 0.1 % of fs.
    pub fn low_frequency_delay(&self, p: &Zpk) -> f64 {
        let fs = self.fs();
        let f = 1e-3 * fs;
        let t = self.tracking(p, &[f])[0];
        let w = 2.0 * PI * f / fs;
        -t.arg() / w
    }

    /// Applies the inverse to a whole reference known in advance, on the
    /// reference's own time base: the preview is used (the reference is taken as zero
    /// after its end), so `P·u ≈ r` without lag. What the inverse would have done
    /// before time 0 (pre-actuation) is dropped; see
    /// [`StableInverse::apply_with_preactuation`] to keep it.
    pub fn apply_offline(&self, r: &[f64]) -> Result<Vec<f64>> {
        let u = self.apply_with_preactuation(r)?;
        Ok(u[self.preview..].to_vec())
    }

    /// Like [`StableInverse::apply_offline`] but keeping the `preview` samples of
    /// pre-actuation: the result has `r.len() + preview` samples and its sample `j`
    /// belongs to time `j − preview`. Start the drive that much earlier.
    pub fn apply_with_preactuation(&self, r: &[f64]) -> Result<Vec<f64>> {
        let mut x = r.to_vec();
        x.extend(std::iter::repeat_n(0.0, self.preview));
        self.apply_causal(&x)
    }

    /// Runs the causal part `fir·filter` over a signal from zero state.
    pub fn apply_causal(&self, x: &[f64]) -> Result<Vec<f64>> {
        let mut run = CausalInverse::new(self)?;
        Ok(x.iter().map(|&v| run.step(v)).collect())
    }
}

/// The causal part of a stable inverse, `fir(z⁻¹)·filter(z)`, running sample by
/// sample (online it is `preview` samples late compared with the offline inverse,
/// unless it is fed the reference `preview` samples ahead).
#[derive(Debug, Clone)]
pub struct CausalInverse {
    coeffs: SosCoeffs,
    state: SosFilter,
    fir: Fir,
    // Most inverses have a unit FIR part (x·1 = x exactly): skipped on the hot path.
    unit_fir: bool,
}

impl CausalInverse {
    /// Prepares the filters of `inv`.
    pub fn new(inv: &StableInverse) -> Result<Self> {
        let coeffs = SosCoeffs::new(&inv.filter.to_sos()?)?;
        let state = SosFilter::new(&coeffs);
        let fir = Fir::new(inv.fir.clone())?;
        Ok(CausalInverse {
            coeffs,
            state,
            unit_fir: fir.is_identity(),
            fir,
        })
    }

    /// This inverse followed by the TVC generator's inverse `g`, as one cascade:
    /// the same sections in the same order, so each sample of a finite input gives
    /// what `g.step(self.step(x))` gives, to the last bit, in one pass.
    pub fn followed_by(mut self, g: &crate::control::GeneratorInverse) -> Result<Self> {
        self.coeffs.push_normalised(g.section())?;
        self.state = SosFilter::new(&self.coeffs);
        Ok(self)
    }

    /// One sample. Allocation-free.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let v = if self.unit_fir { x } else { self.fir.step(x) };
        self.state.step(&self.coeffs, v)
    }

    /// Clears the state.
    pub fn reset(&mut self) {
        self.state.reset();
        self.fir.reset();
    }
}

#[cfg(test)]
mod name_tests {
    use super::*;

    #[test]
    fn every_name_reads_back_and_an_unknown_one_is_refused() {
        for m in [
            InverseMethod::Zmetc,
            InverseMethod::Zpetc,
            InverseMethod::NpzIgnore,
            InverseMethod::Exact { n: 7 },
        ] {
            let back: InverseMethod = m.name().parse().unwrap();
            assert_eq!(back.with_preview(7), m);
        }
        assert_eq!(
            "exact".parse::<InverseMethod>().unwrap(),
            InverseMethod::Exact {
                n: DEFAULT_EXACT_PREVIEW
            }
        );
        let e = "kaiser".parse::<InverseMethod>().unwrap_err().to_string();
        assert!(
            e.contains("'kaiser' is unknown") && e.contains("zmetc"),
            "{e}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_inverse_followed_by_the_generator_inverse_is_the_two_in_series_to_the_bit() {
        use crate::control::{GeneratorInverse, GeneratorInverseSpec, Gsig};
        let fs = 1000.0;
        let inv = design(&model(), InverseMethod::Zpetc).unwrap();
        let g = GeneratorInverse::new(Gsig::DAMPED, GeneratorInverseSpec::default(), fs).unwrap();
        let mut two = (CausalInverse::new(&inv).unwrap(), g);
        let mut one = CausalInverse::new(&inv).unwrap().followed_by(&g).unwrap();
        let x = crate::signal::band_limited_noise(4000, fs, 0.5, 200.0, 2).unwrap();
        for (k, &v) in x.iter().enumerate() {
            let a = two.1.step(two.0.step(v));
            let b = one.step(v);
            assert_eq!(a.to_bits(), b.to_bits(), "sample {k}: {a} vs {b}");
        }
    }

    fn model() -> Zpk {
        // A delay plus a real NMP zero at 3 and a stable pair.
        Zpk::new(
            vec![C64::new(3.0, 0.0), C64::new(0.5, 0.0)],
            vec![
                C64::new(0.0, 0.0),
                C64::from_polar(0.9, 0.3),
                C64::from_polar(0.9, -0.3),
            ],
            -0.05,
            Domain::discrete(1000.0),
        )
        .unwrap()
    }

    #[test]
    fn every_method_has_unit_dc_tracking_and_states_its_preview() {
        let p = model();
        for (m, want_preview) in [
            (InverseMethod::Zmetc, 1),
            (InverseMethod::Zpetc, 2),
            (InverseMethod::NpzIgnore, 2),
            (InverseMethod::Exact { n: 30 }, 31),
        ] {
            let inv = design(&p, m).unwrap();
            let t1 = p.eval(C64::new(1.0, 0.0)) * inv.eval(C64::new(1.0, 0.0));
            assert!((t1 - 1.0).norm() < 1e-6, "{m:?}: T(1) = {t1}");
            assert_eq!(inv.preview, want_preview, "{m:?}");
            assert!(inv.filter.relative_degree() >= 0, "{m:?} filter improper");
            assert!(inv.filter.is_stable(), "{m:?}");
        }
    }

    #[test]
    fn zmetc_is_all_pass_and_zpetc_zero_phase() {
        let p = model();
        let f: Vec<f64> = (1..100).map(|k| k as f64 * 4.0).collect();
        let zm = design(&p, InverseMethod::Zmetc).unwrap();
        for t in zm.tracking(&p, &f) {
            assert!((t.norm() - 1.0).abs() < 1e-12);
        }
        let zp = design(&p, InverseMethod::Zpetc).unwrap();
        for t in zp.tracking(&p, &f) {
            assert!(t.im.abs() < 1e-12 * t.norm() && t.re > 0.0);
        }
    }

    #[test]
    fn exact_inverse_converges_with_preview() {
        let p = model();
        let f: Vec<f64> = (1..50).map(|k| k as f64 * 2.0).collect();
        let err = |n| {
            let inv = design(&p, InverseMethod::Exact { n }).unwrap();
            inv.tracking(&p, &f)
                .iter()
                .map(|t| (t - 1.0).norm())
                .fold(0.0, f64::max)
        };
        // The truncation error decays like (1/3)^n.
        assert!(err(10) < 1e-3 && err(30) < 1e-12, "{} {}", err(10), err(30));
    }

    #[test]
    fn unstable_or_improper_models_are_refused() {
        let d = Domain::discrete(100.0);
        let unstable = Zpk::new(vec![], vec![C64::new(1.2, 0.0)], 1.0, d).unwrap();
        assert!(
            design(&unstable, InverseMethod::Zmetc)
                .unwrap_err()
                .to_string()
                .contains("unstable")
        );
        let improper = Zpk::new(vec![C64::new(0.1, 0.0)], vec![], 1.0, d).unwrap();
        assert!(
            design(&improper, InverseMethod::Zmetc)
                .unwrap_err()
                .to_string()
                .contains("improper")
        );
        let cont = Zpk::new(vec![], vec![C64::new(-1.0, 0.0)], 1.0, Domain::Continuous).unwrap();
        assert!(design(&cont, InverseMethod::Zpetc).is_err());
    }
}
