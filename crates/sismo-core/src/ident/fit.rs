//! Levy + Sanathanan–Koerner + Levenberg–Marquardt fitting.

use crate::linalg::lstsq;
use crate::tf::{Domain, Tf, Zpk};
use crate::{C64, Error, Result};
use std::f64::consts::PI;

/// Measured frequency-response data to fit.
#[derive(Debug, Clone, Copy)]
pub struct FrfData<'a> {
    /// Frequencies in Hz (strictly between 0 and Nyquist are used).
    pub freqs_hz: &'a [f64],
    /// Complex response at those frequencies.
    pub h: &'a [C64],
    /// Coherence γ² per bin, if measured.
    pub coherence: Option<&'a [f64]>,
    /// Number of averages behind the estimate (for coherence weights); 1 if unknown.
    pub segments: usize,
    /// Sample rate of the model to fit, Hz.
    pub fs: f64,
}

/// Per-bin weighting of the fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Weighting {
    /// Divide by |H|²: relative (log-like) error, what an inverse needs.
    pub relative: bool,
    /// Multiply by `n_d·γ²/(1−γ²)` (γ² capped at 0.99): trust clean bins more.
    pub coherence: bool,
}

/// Settings of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Numerator degree (b0..b_nb).
    pub nb: usize,
    /// Denominator degree (a1..a_na).
    pub na: usize,
    /// Explicit input delay in samples, `nk`.
    pub delay: usize,
    /// Band in Hz; `None` uses every bin strictly between DC and Nyquist.
    pub band_hz: Option<(f64, f64)>,
    /// Weighting.
    pub weighting: Weighting,
    /// Bins with coherence below this are ignored (0 keeps all).
    pub min_coherence: f64,
    /// Number of Sanathanan–Koerner iterations after the Levy solve.
    pub sk_iterations: usize,
    /// Maximum Levenberg–Marquardt steps on the output error (0 skips refinement).
    pub refine_iterations: usize,
    /// Reflect poles outside the unit circle inside and refit the numerator.
    pub enforce_stability: bool,
}

impl FitOptions {
    /// Defaults for a (nb, na) fit: relative weighting, coherence weighting when
    /// coherence is supplied, 20 SK iterations, up to 30 LM steps, stability enforced.
    pub fn new(nb: usize, na: usize) -> Self {
        FitOptions {
            nb,
            na,
            delay: 0,
            band_hz: None,
            weighting: Weighting {
                relative: true,
                coherence: true,
            },
            min_coherence: 0.0,
            sk_iterations: 20,
            refine_iterations: 30,
            enforce_stability: true,
        }
    }
}

/// A fitted discrete model `z^{-nk} B(z⁻¹)/A(z⁻¹)`.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedModel {
    /// Numerator coefficients b0..b_nb (powers of z⁻¹).
    pub b: Vec<f64>,
    /// Denominator coefficients 1, a1..a_na (powers of z⁻¹).
    pub a: Vec<f64>,
    /// Input delay nk in samples.
    pub delay: usize,
    /// Sample rate in Hz.
    pub fs: f64,
}

impl FittedModel {
    /// Response at a frequency in Hz.
    pub fn eval_hz(&self, f: f64) -> C64 {
        let x = C64::from_polar(1.0, -2.0 * PI * f / self.fs);
        eval_model(&self.b, &self.a, self.delay, x)
    }

    /// Polynomial form in descending powers of z (numerator and denominator of
    /// equal length: the z⁻¹ arrays padded, so scipy's `dlti(num, den)` reads it).
    pub fn to_tf(&self) -> Tf {
        let len = (self.delay + self.b.len()).max(self.a.len());
        let mut num = vec![0.0; len];
        num[self.delay..self.delay + self.b.len()].copy_from_slice(&self.b);
        let mut den = vec![0.0; len];
        den[..self.a.len()].copy_from_slice(&self.a);
        Tf {
            num,
            den,
            domain: Domain::discrete(self.fs),
        }
    }

    /// Factored form (zeros and poles, with those at the origin from the delay).
    pub fn to_zpk(&self) -> Zpk {
        let tf = self.to_tf();
        // Tf::new trims and normalises; coefficients here are finite by construction.
        match Tf::new(tf.num.clone(), tf.den.clone(), tf.domain) {
            Ok(t) => t.to_zpk(),
            Err(_) => tf.to_zpk(),
        }
    }
}

/// Relative FRF errors of each stage over the bins used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageErrors {
    /// Max relative error `|H − Ĥ|/|Ĥ|`.
    pub max_rel: f64,
    /// RMS relative error.
    pub rms_rel: f64,
}

/// The fitted model and its diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// The model.
    pub model: FittedModel,
    /// Max relative FRF error over the bins used.
    pub max_rel_error: f64,
    /// RMS relative FRF error over the bins used.
    pub rms_rel_error: f64,
    /// Errors after the Levy solve, after SK, and after refinement.
    pub stages: [StageErrors; 3],
    /// Zeros (z plane), origin included.
    pub zeros: Vec<C64>,
    /// Poles (z plane).
    pub poles: Vec<C64>,
    /// Zeros on or outside the unit circle.
    pub nmp_zeros: Vec<C64>,
    /// True if every pole is inside the unit circle.
    pub stable: bool,
    /// True if poles had to be reflected inside the circle.
    pub stability_enforced: bool,
    /// Number of frequency bins that entered the fit.
    pub points_used: usize,
    /// Lowest and highest frequency used, Hz.
    pub band_used_hz: (f64, f64),
    /// Condition estimate of the (scaled) Levy regression.
    pub cond_estimate: f64,
    /// Levenberg–Marquardt steps accepted.
    pub refine_steps: usize,
}

fn eval_model(b: &[f64], a: &[f64], nk: usize, x: C64) -> C64 {
    // x = z^-1; Horner in x over coefficient arrays in ascending powers of x.
    let hb = b
        .iter()
        .rev()
        .fold(C64::new(0.0, 0.0), |acc, &v| acc * x + v);
    let ha = a
        .iter()
        .rev()
        .fold(C64::new(0.0, 0.0), |acc, &v| acc * x + v);
    x.powu(nk as u32) * hb / ha
}

/// Prepared fit problem: selected bins, base weights and the basis e^{-jωk}.
struct Problem {
    h: Vec<C64>,
    w: Vec<f64>,
    /// basis[k * nbasis + i] = e^{-jω_k i}
    basis: Vec<C64>,
    nbasis: usize,
    freqs: Vec<f64>,
}

impl Problem {
    fn n(&self) -> usize {
        self.h.len()
    }
    fn e(&self, k: usize, i: usize) -> C64 {
        self.basis[k * self.nbasis + i]
    }
    fn num(&self, k: usize, b: &[f64], nk: usize) -> C64 {
        b.iter()
            .enumerate()
            .map(|(i, &v)| self.e(k, nk + i) * v)
            .sum()
    }
    fn den(&self, k: usize, a: &[f64]) -> C64 {
        a.iter().enumerate().map(|(i, &v)| self.e(k, i) * v).sum()
    }
}

fn prepare(data: &FrfData<'_>, o: &FitOptions) -> Result<Problem> {
    if !(data.fs.is_finite() && data.fs > 0.0) {
        return Err(Error::invalid(
            "fs",
            format!(
                "the sample rate must be a positive number of Hz, got {}",
                data.fs
            ),
        ));
    }
    if data.freqs_hz.len() != data.h.len() {
        return Err(Error::invalid(
            "frf",
            format!(
                "{} frequencies but {} response values",
                data.freqs_hz.len(),
                data.h.len()
            ),
        ));
    }
    if let Some(c) = data.coherence
        && c.len() != data.h.len()
    {
        return Err(Error::invalid(
            "coherence",
            format!("{} values for {} frequencies", c.len(), data.h.len()),
        ));
    }
    let nyq = data.fs / 2.0;
    let (lo, hi) = match o.band_hz {
        Some((lo, hi)) => {
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo) {
                return Err(Error::invalid(
                    "band",
                    format!("must be LO,HI with 0 ≤ LO < HI, got {lo},{hi}"),
                ));
            }
            if hi > nyq {
                return Err(Error::invalid(
                    "band",
                    format!("the upper edge {hi} Hz lies above the Nyquist frequency {nyq} Hz"),
                ));
            }
            (lo, hi)
        }
        None => (0.0, nyq),
    };
    if !(0.0..=1.0).contains(&o.min_coherence) {
        return Err(Error::invalid(
            "min-coherence",
            format!("must lie in [0, 1], got {}", o.min_coherence),
        ));
    }
    let nd = data.segments.max(1) as f64;
    let mut h = Vec::new();
    let mut w = Vec::new();
    let mut freqs = Vec::new();
    for (k, (&f, &hk)) in data.freqs_hz.iter().zip(data.h).enumerate() {
        if !(f > 0.0 && f < nyq && f >= lo && f <= hi) {
            continue;
        }
        if !(hk.re.is_finite() && hk.im.is_finite()) {
            return Err(Error::NonFinite {
                what: "frequency response",
                index: k,
            });
        }
        let g = data.coherence.map(|c| c[k]);
        if let Some(g) = g {
            if !g.is_finite() {
                return Err(Error::NonFinite {
                    what: "coherence",
                    index: k,
                });
            }
            if g < o.min_coherence {
                continue;
            }
        }
        let mag2 = hk.norm_sqr();
        if mag2 == 0.0 {
            continue;
        }
        let mut wk = 1.0;
        if o.weighting.relative {
            wk /= mag2;
        }
        if o.weighting.coherence
            && let Some(g) = g
        {
            let g = g.clamp(1e-6, 0.99);
            wk *= nd * g / (1.0 - g);
        }
        h.push(hk);
        w.push(wk);
        freqs.push(f);
    }
    let unknowns = o.nb + 1 + o.na;
    if h.len() < unknowns {
        return Err(Error::Underdetermined {
            reason: format!(
                "{} frequency bins are usable in the band {lo}–{hi} Hz but a ({},{}) model{} \
                 has {unknowns} coefficients: lower the orders, widen the band, lower the \
                 coherence threshold or use a longer segment (finer resolution)",
                h.len(),
                o.nb,
                o.na,
                if o.delay > 0 {
                    format!(" with delay {}", o.delay)
                } else {
                    String::new()
                }
            ),
        });
    }
    // Normalise weights so the largest is 1 (scale-free; keeps LM's λ meaningful).
    let wmax = w.iter().copied().fold(0.0, f64::max);
    for v in &mut w {
        *v /= wmax;
    }
    let nbasis = (o.nb + o.delay).max(o.na) + 1;
    let mut basis = Vec::with_capacity(h.len() * nbasis);
    for &f in &freqs {
        // Direct evaluation (not a running product) keeps every power exact to rounding.
        let w = 2.0 * PI * f / data.fs;
        basis.extend((0..nbasis).map(|i| C64::from_polar(1.0, -w * i as f64)));
    }
    Ok(Problem {
        h,
        w,
        basis,
        nbasis,
        freqs,
    })
}

/// Reusable buffers for the linear solves.
struct Work {
    a: Vec<f64>,
    rhs: Vec<f64>,
    x: Vec<f64>,
}

/// One weighted equation-error solve: minimise Σ w_k/|A_prev|² · |B − H A|².
fn levy_solve(
    p: &Problem,
    o: &FitOptions,
    prev_den: Option<&[C64]>,
    work: &mut Work,
) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    let n = p.n();
    let m = 2 * n;
    let nu = o.nb + 1 + o.na;
    work.a.clear();
    work.a.resize(m * nu, 0.0);
    work.rhs.clear();
    work.rhs.resize(m, 0.0);
    work.x.clear();
    work.x.resize(nu, 0.0);
    // Rows in order of decreasing weight: Householder QR is accurate for strongly
    // graded row weights (SK's 1/|A|² spans many decades) when the heavy rows come
    // first (Powell & Reid).
    let weights: Vec<f64> = (0..n)
        .map(|k| match prev_den {
            Some(d) => p.w[k] / d[k].norm_sqr(),
            None => p.w[k],
        })
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| weights[j].total_cmp(&weights[i]));
    for (row, &k) in order.iter().enumerate() {
        let s = weights[k].sqrt();
        let hk = p.h[k];
        for i in 0..=o.nb {
            let e = p.e(k, o.delay + i) * s;
            work.a[i * m + 2 * row] = e.re;
            work.a[i * m + 2 * row + 1] = e.im;
        }
        for l in 1..=o.na {
            let e = -hk * p.e(k, l) * s;
            let col = o.nb + l;
            work.a[col * m + 2 * row] = e.re;
            work.a[col * m + 2 * row + 1] = e.im;
        }
        work.rhs[2 * row] = hk.re * s;
        work.rhs[2 * row + 1] = hk.im * s;
    }
    let info = lstsq(&mut work.a, m, nu, &mut work.rhs, &mut work.x)?;
    let b = work.x[..=o.nb].to_vec();
    let mut a = vec![1.0];
    a.extend_from_slice(&work.x[o.nb + 1..]);
    Ok((b, a, info.cond_estimate))
}

fn errors(p: &Problem, b: &[f64], a: &[f64], nk: usize) -> StageErrors {
    let mut max: f64 = 0.0;
    let mut ss = 0.0;
    for k in 0..p.n() {
        let hm = p.num(k, b, nk) / p.den(k, a);
        let e = (hm - p.h[k]).norm() / p.h[k].norm();
        let e = if e.is_finite() { e } else { f64::INFINITY };
        max = max.max(e);
        ss += e * e;
    }
    StageErrors {
        max_rel: max,
        rms_rel: (ss / p.n() as f64).sqrt(),
    }
}

fn oe_cost(p: &Problem, b: &[f64], a: &[f64], nk: usize) -> f64 {
    let mut c = 0.0;
    for k in 0..p.n() {
        let r = p.num(k, b, nk) / p.den(k, a) - p.h[k];
        c += p.w[k] * r.norm_sqr();
    }
    if c.is_finite() { c } else { f64::INFINITY }
}

/// Levenberg–Marquardt on the weighted output error. Returns accepted steps.
fn refine(
    p: &Problem,
    o: &FitOptions,
    b: &mut Vec<f64>,
    a: &mut Vec<f64>,
    work: &mut Work,
) -> usize {
    let n = p.n();
    let nu = o.nb + 1 + o.na;
    let m = 2 * n + nu;
    let mut cost = oe_cost(p, b, a, o.delay);
    let mut lambda: f64 = 1e-3;
    let mut accepted = 0;
    let mut jac = vec![0.0; 2 * n * nu];
    let mut res = vec![0.0; 2 * n];
    for _ in 0..o.refine_iterations {
        // Residuals and Jacobian at the current point.
        for k in 0..n {
            let s = p.w[k].sqrt();
            let bn = p.num(k, b, o.delay);
            let ad = p.den(k, a);
            let r = (bn / ad - p.h[k]) * s;
            res[k] = r.re;
            res[n + k] = r.im;
            for i in 0..=o.nb {
                let d = p.e(k, o.delay + i) / ad * s;
                jac[i * 2 * n + k] = d.re;
                jac[i * 2 * n + n + k] = d.im;
            }
            for l in 1..=o.na {
                let d = -bn * p.e(k, l) / (ad * ad) * s;
                let col = o.nb + l;
                jac[col * 2 * n + k] = d.re;
                jac[col * 2 * n + n + k] = d.im;
            }
        }
        // Damped Gauss-Newton step: [J; sqrt(λ)·diag(|J_j|)] δ = [−r; 0], by QR.
        let mut improved = false;
        for _ in 0..8 {
            work.a.clear();
            work.a.resize(m * nu, 0.0);
            work.rhs.clear();
            work.rhs.resize(m, 0.0);
            work.x.clear();
            work.x.resize(nu, 0.0);
            for j in 0..nu {
                let src = &jac[j * 2 * n..(j + 1) * 2 * n];
                let dst = &mut work.a[j * m..j * m + 2 * n];
                dst.copy_from_slice(src);
                let cn = src.iter().map(|v| v * v).sum::<f64>().sqrt();
                work.a[j * m + 2 * n + j] = lambda.sqrt() * cn.max(1e-300);
            }
            for i in 0..2 * n {
                work.rhs[i] = -res[i];
            }
            if lstsq(&mut work.a, m, nu, &mut work.rhs, &mut work.x).is_err() {
                lambda *= 10.0;
                continue;
            }
            let mut bt = b.clone();
            let mut at = a.clone();
            for i in 0..=o.nb {
                bt[i] += work.x[i];
            }
            for l in 1..=o.na {
                at[l] += work.x[o.nb + l];
            }
            let c = oe_cost(p, &bt, &at, o.delay);
            if c < cost {
                let rel = (cost - c) / cost.max(1e-300);
                *b = bt;
                *a = at;
                cost = c;
                lambda = (lambda / 3.0).max(1e-12);
                accepted += 1;
                improved = rel > 1e-13;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    accepted
}

/// Refits the numerator with the denominator fixed (after stabilising it).
fn refit_numerator(p: &Problem, o: &FitOptions, a: &[f64], work: &mut Work) -> Result<Vec<f64>> {
    let n = p.n();
    let m = 2 * n;
    let nu = o.nb + 1;
    work.a.clear();
    work.a.resize(m * nu, 0.0);
    work.rhs.clear();
    work.rhs.resize(m, 0.0);
    work.x.clear();
    work.x.resize(nu, 0.0);
    for k in 0..n {
        let s = p.w[k].sqrt();
        let ad = p.den(k, a);
        for i in 0..nu {
            let e = p.e(k, o.delay + i) / ad * s;
            work.a[i * m + k] = e.re;
            work.a[i * m + n + k] = e.im;
        }
        work.rhs[k] = p.h[k].re * s;
        work.rhs[n + k] = p.h[k].im * s;
    }
    lstsq(&mut work.a, m, nu, &mut work.rhs, &mut work.x)?;
    Ok(work.x.clone())
}

/// Fits `z^{-nk} B(z⁻¹)/A(z⁻¹)` to FRF data. See the module docs for the method.
///
/// ```
/// use sismo_core::ident::{fit_frf, FitOptions, FrfData};
/// use sismo_core::C64;
/// // Data from 0.2 / (1 - 0.8 z^-1) at fs = 100 Hz.
/// let f: Vec<f64> = (1..50).map(|k| k as f64).collect();
/// let h: Vec<C64> = f.iter().map(|&f| {
///     let x = C64::from_polar(1.0, -2.0 * std::f64::consts::PI * f / 100.0);
///     C64::new(0.2, 0.0) / (C64::new(1.0, 0.0) - x * 0.8)
/// }).collect();
/// let data = FrfData { freqs_hz: &f, h: &h, coherence: None, segments: 1, fs: 100.0 };
/// let r = fit_frf(&data, &FitOptions::new(0, 1)).unwrap();
/// assert!((r.model.a[1] + 0.8).abs() < 1e-12 && (r.model.b[0] - 0.2).abs() < 1e-12);
/// ```
pub fn fit_frf(data: &FrfData<'_>, o: &FitOptions) -> Result<FitReport> {
    let p = prepare(data, o)?;
    let mut work = Work {
        a: Vec::new(),
        rhs: Vec::new(),
        x: Vec::new(),
    };
    let (mut b, mut a, cond) = levy_solve(&p, o, None, &mut work)?;
    let levy_err = errors(&p, &b, &a, o.delay);
    let mut den = vec![C64::new(0.0, 0.0); p.n()];
    for _ in 0..o.sk_iterations {
        for k in 0..p.n() {
            den[k] = p.den(k, &a);
        }
        if den.iter().any(|d| d.norm_sqr() == 0.0 || !d.re.is_finite()) {
            break;
        }
        let (bn, an, _) = levy_solve(&p, o, Some(&den), &mut work)?;
        let change = an
            .iter()
            .zip(&a)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        b = bn;
        a = an;
        if change < 1e-14 {
            break;
        }
    }
    let sk_err = errors(&p, &b, &a, o.delay);
    let refine_steps = if o.refine_iterations > 0 {
        refine(&p, o, &mut b, &mut a, &mut work)
    } else {
        0
    };
    let mut stability_enforced = false;
    if o.enforce_stability {
        let poles = crate::poly::roots(&a);
        if poles.iter().any(|z| z.norm() >= 1.0) {
            let reflected: Vec<C64> = poles
                .iter()
                .map(|&z| {
                    if z.norm() >= 1.0 {
                        z.conj().inv() * (1.0 - 1e-9)
                    } else {
                        z
                    }
                })
                .collect();
            // A(z^-1) = Π(1 - p z^-1): the monic descending polynomial in z.
            a = crate::poly::poly_from_roots(&reflected);
            a.resize(o.na + 1, 0.0);
            b = refit_numerator(&p, o, &a, &mut work)?;
            stability_enforced = true;
        }
    }
    let final_err = errors(&p, &b, &a, o.delay);
    if b.iter().chain(&a).any(|v| !v.is_finite()) {
        return Err(Error::NoConvergence {
            what: "curve fit",
            reason: "the coefficients are not finite; lower the orders or check the data".into(),
        });
    }
    let model = FittedModel {
        b,
        a,
        delay: o.delay,
        fs: data.fs,
    };
    let zpk = model.to_zpk();
    let nmp_zeros = zpk.nmp_zeros();
    let stable = zpk.is_stable();
    Ok(FitReport {
        max_rel_error: final_err.max_rel,
        rms_rel_error: final_err.rms_rel,
        stages: [levy_err, sk_err, final_err],
        zeros: zpk.zeros,
        poles: zpk.poles,
        nmp_zeros,
        stable,
        stability_enforced,
        points_used: p.n(),
        band_used_hz: (p.freqs[0], p.freqs[p.n() - 1]),
        cond_estimate: cond,
        refine_steps,
        model,
    })
}
