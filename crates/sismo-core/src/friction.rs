//! Friction of the table, identified from a test and compensated in the feedforward.
//!
//! Seals and guides put a force on the moving mass that depends on its velocity:
//!
//! ```text
//! F(v) = (Fc + (Fs − Fc)·exp(−(v/vs)²))·tanh(v/vε) + b·v
//! ```
//!
//! Coulomb level `Fc`, static (breakaway) level `Fs`, Stribeck velocity `vs`, viscous
//! coefficient `b`; `vε` smooths the sign. Under acceleration control its effect is a
//! force disturbance: stick–slip at every velocity reversal, with harmonics up to
//! 10–60 Hz where a disturbance observer's band does not reach.
//!
//! ## Identification ([`fit_friction`])
//!
//! A table with chamber pressure transducers measures the force the cylinder puts
//! out, `A·(pa − pb)`. Along a slow test (low-frequency sines at several velocity
//! amplitudes, through the same loop as every test) the balance of forces on the
//! moving mass is
//!
//! ```text
//! A·(pa − pb) = m·a + F(v)
//! ```
//!
//! with `a` the measured acceleration and `v` the derivative of the measured
//! displacement. For each Stribeck velocity and smoothing velocity of a grid, and
//! each whole-sample latency of the displacement sensor (0–3), the rest is linear in
//! `(m, Fc, Fs − Fc, b)` and solved by least squares; the best residual wins. The
//! levels are kept non-negative (a term that would come out negative is dropped and
//! the fit redone). Every signal goes through the same zero-phase low-pass first
//! (20 Hz), so none leads another.
//!
//! **Stated error.** On the default twin (2 mg accelerometer and 1 µm
//! displacement noise, a 40 s test) the fit recovers a friction law it was not told
//! within 5 % on the Coulomb level and the viscous coefficient, 10 % on the static
//! level, a factor 1.5 on the Stribeck velocity and 2 % on the moving mass
//! (`sismo-lab`'s design tests, with a twin whose friction differs from the rig
//! file's); on noise-free data to a fraction of a percent (the tests here).
//!
//! ## The path to the acceleration ([`FrictionPath`])
//!
//! How a friction force shows in the measured acceleration depends on the whole
//! controlled table (valve, oil column, TVC). It is measured, not modelled: on the
//! identification record the friction force `F̂(v)` predicted from the measured
//! velocity is a second input beside the generator's acceleration `a_g`, and the
//! two-input H1 (conditioned spectra)
//!
//! ```text
//! y = H_lin·a_g + H_F·F̂,   [Saa SaF; conj(SaF) SFF]·[H_lin; H_F] = [Say; SFy]
//! ```
//!
//! separates the linear table `H_lin` (friction's level-dependent linearisation taken
//! out, which the ordinary H1 keeps in) from the friction path `H_F` (m/s² per N).
//!
//! ## Compensation ([`FrictionPath::correction`])
//!
//! Given a reference `r` known in advance, the velocity the table will have is the
//! velocity of the generator the TVC tracks (the effective generator after the
//! generator inverse); the friction it will meet is `F̂(v_ref)`; its effect on the
//! acceleration is `H_F·F̂(v_ref)`, applied offline in the frequency domain over the
//! identified band. A feedforward that inverts `H_lin` and is fed `r − H_F·F̂(v_ref)`
//! makes `y ≈ r`.

use crate::control::Gsig;
use crate::spectral::{WelchConfig, WelchPlan};
use crate::{C64, Error, Result};
use rayon::prelude::*;

/// A friction law `F(v) = (Fc + (Fs − Fc)·exp(−(v/vs)²))·tanh(v/vε) + b·v`, N.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrictionModel {
    /// Coulomb level Fc, N.
    pub coulomb_n: f64,
    /// Static (breakaway) level Fs ≥ Fc, N.
    pub static_n: f64,
    /// Stribeck velocity vs, m/s.
    pub stribeck_velocity_m_per_s: f64,
    /// Viscous coefficient b, N·s/m.
    pub viscous_n_s_per_m: f64,
    /// Smoothing velocity vε of the sign, m/s.
    pub smoothing_velocity_m_per_s: f64,
}

impl FrictionModel {
    /// The force opposing motion at velocity `v` (same sign as `v`), N.
    #[inline]
    pub fn force(&self, v: f64) -> f64 {
        let s = v / self.stribeck_velocity_m_per_s;
        let level = self.coulomb_n + (self.static_n - self.coulomb_n) * (-(s * s)).exp();
        level * (v / self.smoothing_velocity_m_per_s).tanh() + self.viscous_n_s_per_m * v
    }

    /// Checks the law: levels finite and non-negative with Fs ≥ Fc, velocities positive.
    pub fn validate(&self) -> Result<()> {
        for (n, v) in [
            ("friction.coulomb_n", self.coulomb_n),
            ("friction.static_n", self.static_n),
            ("friction.viscous_n_s_per_m", self.viscous_n_s_per_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    n,
                    format!("must be finite and ≥ 0, got {v}"),
                ));
            }
        }
        if self.static_n < self.coulomb_n {
            return Err(Error::invalid(
                "friction.static_n",
                format!(
                    "must be ≥ the Coulomb level {} N, got {}",
                    self.coulomb_n, self.static_n
                ),
            ));
        }
        for (n, v) in [
            (
                "friction.stribeck_velocity_m_per_s",
                self.stribeck_velocity_m_per_s,
            ),
            (
                "friction.smoothing_velocity_m_per_s",
                self.smoothing_velocity_m_per_s,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(n, format!("must be positive, got {v}")));
            }
        }
        Ok(())
    }
}

/// Filters `x` through the zero-phase real response `h(f)` (f in Hz) by one FFT,
/// after padding both ends by reflection (so the edges do not ring against zeros).
pub fn zero_phase(x: &[f64], fs: f64, h: impl Fn(f64) -> f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let pad = n.min(4096).min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    ext.extend((1..=pad).rev().map(|k| 2.0 * x[0] - x[k]));
    ext.extend_from_slice(x);
    ext.extend((1..=pad).map(|k| 2.0 * x[n - 1] - x[n - 1 - k]));
    let m = ext.len().next_power_of_two();
    ext.resize(m, *ext.last().unwrap_or(&0.0));
    let fwd = crate::fft::forward(m);
    let inv = crate::fft::inverse(m);
    let mut spec = fwd.make_output_vec();
    // Lengths match the plans by construction: the transforms cannot fail.
    if fwd.process(&mut ext, &mut spec).is_err() {
        return x.to_vec();
    }
    for (k, c) in spec.iter_mut().enumerate() {
        *c *= h(k as f64 * fs / m as f64) / m as f64;
    }
    let mut out = inv.make_output_vec();
    if inv.process(&mut spec, &mut out).is_err() {
        return x.to_vec();
    }
    out[pad..pad + n].to_vec()
}

/// The low-pass every signal of the friction fit goes through: |H|² of a
/// fourth-order Butterworth at `fc`, applied forwards and backwards (zero phase).
fn lowpass(x: &[f64], fs: f64, fc: f64) -> Vec<f64> {
    zero_phase(x, fs, |f| 1.0 / (1.0 + (f / fc).powi(8)))
}

/// Central-difference derivative (one-sided at the ends).
fn derivative(x: &[f64], fs: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| match (k, n) {
            (_, 0 | 1) => 0.0,
            (0, _) => (x[1] - x[0]) * fs,
            (k, n) if k == n - 1 => (x[n - 1] - x[n - 2]) * fs,
            (k, _) => 0.5 * (x[k + 1] - x[k - 1]) * fs,
        })
        .collect()
}

/// The velocity from a displacement sensor read `shift` samples late: the record
/// advanced by `shift`, low-passed at `fc` with zero phase, differentiated.
pub fn velocity_from_displacement(disp: &[f64], fs: f64, fc: f64, shift: usize) -> Vec<f64> {
    let n = disp.len();
    let advanced: Vec<f64> = (0..n)
        .map(|k| disp[(k + shift).min(n.saturating_sub(1))])
        .collect();
    derivative(&lowpass(&advanced, fs, fc), fs)
}

/// Cut-off of the friction fit's low-pass, Hz.
pub const FIT_LOWPASS_HZ: f64 = 20.0;

/// A friction law fitted to a test, with the figures behind it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrictionFit {
    /// The law.
    pub model: FrictionModel,
    /// The moving mass fitted beside it, kg.
    pub mass_kg: f64,
    /// Latency of the displacement sensor the fit found, samples.
    pub disp_shift_samples: usize,
    /// RMS of the force residual, N.
    pub residual_rms_n: f64,
    /// RMS of the measured cylinder force over the fit, N.
    pub force_rms_n: f64,
    /// Largest |velocity| in the fit, m/s.
    pub max_velocity_m_per_s: f64,
    /// Samples used.
    pub samples: usize,
}

/// Solves the small normal equations `G·x = c` (G symmetric positive definite,
/// n ≤ 4) by Cholesky; `None` when G is not positive definite.
fn solve_spd(g: &[[f64; 4]; 4], c: &[f64; 4], n: usize) -> Option<[f64; 4]> {
    let mut l = [[0.0f64; 4]; 4];
    for i in 0..n {
        for j in 0..=i {
            let mut s = g[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 1e-12 * g[i][i].abs().max(f64::MIN_POSITIVE) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; 4];
    for i in 0..n {
        let mut s = c[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0f64; 4];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

/// Least squares of `f` on the columns `cols` (each a closure of the row), returns
/// the coefficients and the residual sum of squares.
fn lsq(rows: usize, cols: &[&dyn Fn(usize) -> f64], f: &[f64]) -> Option<(Vec<f64>, f64)> {
    let n = cols.len();
    let mut g = [[0.0f64; 4]; 4];
    let mut c = [0.0f64; 4];
    let mut ff = 0.0;
    let mut row = [0.0f64; 4];
    for k in 0..rows {
        for (j, col) in cols.iter().enumerate() {
            row[j] = col(k);
        }
        for i in 0..n {
            for j in 0..=i {
                g[i][j] += row[i] * row[j];
            }
            c[i] += row[i] * f[k];
        }
        ff += f[k] * f[k];
    }
    for i in 0..n {
        for j in 0..i {
            g[j][i] = g[i][j];
        }
    }
    // Scale to unit diagonal for the factorisation.
    let d: Vec<f64> = (0..n)
        .map(|i| g[i][i].sqrt().max(f64::MIN_POSITIVE))
        .collect();
    let mut gs = [[0.0f64; 4]; 4];
    let mut cs = [0.0f64; 4];
    for i in 0..n {
        for j in 0..n {
            gs[i][j] = g[i][j] / (d[i] * d[j]);
        }
        cs[i] = c[i] / d[i];
    }
    let xs = solve_spd(&gs, &cs, n)?;
    let x: Vec<f64> = (0..n).map(|i| xs[i] / d[i]).collect();
    // ‖f − Ax‖² = fᵀf − 2xᵀc + xᵀGx.
    let mut rss = ff;
    for i in 0..n {
        rss -= 2.0 * x[i] * c[i];
        for j in 0..n {
            rss += x[i] * g[i][j] * x[j];
        }
    }
    Some((x, rss.max(0.0)))
}

/// Fits the friction law and the moving mass to a test: the cylinder force
/// `force = A·(pa − pb)` (N), the measured acceleration (m/s²) and displacement (m),
/// sampled at `fs`, the first `skip` samples left out. See the module docs.
pub fn fit_friction(
    force: &[f64],
    accel: &[f64],
    disp: &[f64],
    fs: f64,
    skip: usize,
) -> Result<FrictionFit> {
    let n = force.len();
    if accel.len() != n || disp.len() != n {
        return Err(Error::invalid(
            "friction test",
            "force, acceleration and displacement must have the same length",
        ));
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
    }
    if force
        .iter()
        .chain(accel)
        .chain(disp)
        .any(|v| !v.is_finite())
    {
        return Err(Error::invalid(
            "friction test",
            "a sample is not finite (does the table report its chamber pressures?)",
        ));
    }
    let fc = FIT_LOWPASS_HZ.min(0.2 * fs);
    // The fit needs a few periods of data after the skip and the edges.
    let edge = (fs / fc) as usize * 4;
    if n < skip + 2 * edge + (2.0 * fs) as usize {
        return Err(Error::invalid(
            "friction test",
            format!("too short: {n} samples at {fs} Hz"),
        ));
    }
    let ff = lowpass(force, fs, fc);
    let af = lowpass(accel, fs, fc);
    // The velocity keeps more bandwidth than the fit's low-pass (the law is sharp at
    // reversals); each friction regressor then goes through the same low-pass as the
    // force, so both sides of the balance see the same filter.
    let fv = (2.5 * fc).min(0.4 * fs);
    // Decimate the rows to about 10·fc: the signals hold nothing above fc.
    let step = ((fs / (10.0 * fc)).floor() as usize).max(1);
    let idx: Vec<usize> = (skip + edge..n - edge).step_by(step).collect();
    let f_rows: Vec<f64> = idx.iter().map(|&k| ff[k]).collect();
    let a_rows: Vec<f64> = idx.iter().map(|&k| af[k]).collect();
    let rows = idx.len();
    let force_rms = (f_rows.iter().map(|v| v * v).sum::<f64>() / rows as f64).sqrt();
    let mut best: Option<(f64, FrictionFit)> = None;
    // Two passes over the grid: the displacement latency first (one smoothing
    // velocity, every third Stribeck velocity), then the whole grid at that latency.
    const EPS: [f64; 5] = [5e-5, 1e-4, 2e-4, 5e-4, 1e-3];
    let search =
        |shifts: &[usize], epss: &[f64], js: &[usize], best: &mut Option<(f64, FrictionFit)>| {
            for &shift in shifts {
                let v_all = velocity_from_displacement(disp, fs, fv, shift);
                let pick = |x: &[f64]| -> Vec<f64> { idx.iter().map(|&k| x[k]).collect() };
                let v = pick(&lowpass(&v_all, fs, fc));
                let vmax = v_all[skip..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
                if vmax <= 0.0 {
                    continue;
                }
                for &veps in epss {
                    let sgn_all: Vec<f64> = v_all.iter().map(|x| (x / veps).tanh()).collect();
                    let sgn = pick(&lowpass(&sgn_all, fs, fc));
                    // The Stribeck velocities side by side; the best taken in
                    // their order (the first of equal residuals), as one by one.
                    let fits: Vec<Option<(f64, FrictionFit)>> = js
                        .par_iter()
                        .map(|&j| {
                            let vs = 2e-4 * (250.0f64).powf(j as f64 / 24.0);
                            let strib_all: Vec<f64> = v_all
                                .iter()
                                .zip(&sgn_all)
                                .map(|(x, s)| s * (-(x / vs) * (x / vs)).exp())
                                .collect();
                            let strib = pick(&lowpass(&strib_all, fs, fc));
                            let ca = |k: usize| a_rows[k];
                            let cs = |k: usize| sgn[k];
                            let cst = |k: usize| strib[k];
                            let cv = |k: usize| v[k];
                            // Active set: drop a level that comes out negative and refit.
                            let mut keep = [true; 3];
                            let fit = loop {
                                let mut cols: Vec<&dyn Fn(usize) -> f64> = vec![&ca];
                                let terms: [&dyn Fn(usize) -> f64; 3] = [&cs, &cst, &cv];
                                for (t, on) in terms.iter().zip(keep) {
                                    if on {
                                        cols.push(*t);
                                    }
                                }
                                let Some((x, rss)) = lsq(rows, &cols, &f_rows) else {
                                    break None;
                                };
                                let mut coef = [0.0f64; 3];
                                let mut p = 1;
                                for (t, on) in keep.iter().enumerate() {
                                    if *on {
                                        coef[t] = x[p];
                                        p += 1;
                                    }
                                }
                                let worst = (0..3)
                                    .filter(|&t| keep[t] && coef[t] < 0.0)
                                    .min_by(|&a, &b| coef[a].total_cmp(&coef[b]));
                                match worst {
                                    Some(t) => keep[t] = false,
                                    None => break Some((x[0], coef, rss)),
                                }
                            };
                            let (m, coef, rss) = fit?;
                            if m.is_nan() || m <= 0.0 {
                                return None;
                            }
                            Some((
                                rss,
                                FrictionFit {
                                    model: FrictionModel {
                                        coulomb_n: coef[0],
                                        static_n: coef[0] + coef[1],
                                        stribeck_velocity_m_per_s: vs,
                                        viscous_n_s_per_m: coef[2],
                                        smoothing_velocity_m_per_s: veps,
                                    },
                                    mass_kg: m,
                                    disp_shift_samples: shift,
                                    residual_rms_n: (rss / rows as f64).sqrt(),
                                    force_rms_n: force_rms,
                                    max_velocity_m_per_s: vmax,
                                    samples: rows,
                                },
                            ))
                        })
                        .collect();
                    for (rss, fit) in fits.into_iter().flatten() {
                        if best.as_ref().is_none_or(|(b, _)| rss < *b) {
                            *best = Some((rss, fit));
                        }
                    }
                }
            }
        };
    let coarse: Vec<usize> = (0..25).step_by(3).collect();
    search(&[0, 1, 2, 3], &[2e-4], &coarse, &mut best);
    if let Some(shift) = best.as_ref().map(|(_, f)| f.disp_shift_samples) {
        let all: Vec<usize> = (0..25).collect();
        search(&[shift], &EPS, &all, &mut best);
    }
    let (_, fit) = best.ok_or_else(|| {
        Error::invalid(
            "friction test",
            "no physical fit (positive mass, non-negative levels): did the table move?",
        )
    })?;
    fit.model.validate()?;
    Ok(fit)
}

/// The friction force a test measured, for plots and checks: the cylinder force
/// less the fitted inertia, `A·(pa − pb) − m·a`, against the velocity, through the
/// fit's own filters and displacement latency. Returns (velocity m/s, force N).
pub fn measured_friction(
    force: &[f64],
    accel: &[f64],
    disp: &[f64],
    fs: f64,
    fit: &FrictionFit,
) -> (Vec<f64>, Vec<f64>) {
    let fc = FIT_LOWPASS_HZ.min(0.2 * fs);
    let fv = (2.5 * fc).min(0.4 * fs);
    let f = lowpass(force, fs, fc);
    let a = lowpass(accel, fs, fc);
    let v = lowpass(
        &velocity_from_displacement(disp, fs, fv, fit.disp_shift_samples),
        fs,
        fc,
    );
    let fr = f.iter().zip(&a).map(|(f, a)| f - fit.mass_kg * a).collect();
    (v, fr)
}

/// The friction path of the controlled table, measured by two-input H1 (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionPath {
    /// Bin frequencies, Hz.
    pub freqs: Vec<f64>,
    /// The table's linear response a_g → measured acceleration, friction conditioned out.
    pub h_linear: Vec<C64>,
    /// The friction path F̂ → measured acceleration, (m/s²)/N.
    pub h_friction: Vec<C64>,
    /// Multiple coherence of both inputs with the output.
    pub coherence: Vec<f64>,
    /// Segments averaged.
    pub segments: usize,
    /// Sample rate, Hz.
    pub fs: f64,
}

impl FrictionPath {
    /// Estimates both paths from an input `a_in` (the generator's acceleration), the
    /// friction force predicted along the record `friction` and the output `y`.
    pub fn estimate(
        a_in: &[f64],
        friction: &[f64],
        y: &[f64],
        fs: f64,
        nperseg: usize,
    ) -> Result<FrictionPath> {
        let mut plan = WelchPlan::new(WelchConfig::new(fs, nperseg))?;
        let af = plan.cross_spectra(a_in, friction)?;
        let ay = plan.cross_spectra(a_in, y)?;
        let fy = plan.csd(friction, y)?;
        let nb = af.freqs.len();
        let mut h_linear = vec![C64::new(0.0, 0.0); nb];
        let mut h_friction = vec![C64::new(0.0, 0.0); nb];
        let mut coherence = vec![0.0; nb];
        for k in 0..nb {
            let (saa, sff, saf) = (af.guu[k], af.gyy[k], af.guy[k]);
            let (say, sfy, syy) = (ay.guy[k], fy[k], ay.gyy[k]);
            let det = saa * sff - saf.norm_sqr();
            if det.is_nan() || det <= 1e-12 * saa * sff || saa.is_nan() || saa <= 0.0 {
                continue;
            }
            // [saa saf; conj(saf) sff]⁻¹ = [sff −saf; −conj(saf) saa]/det.
            let hl = (say * sff - saf * sfy) / det;
            let hf = (sfy * saa - saf.conj() * say) / det;
            h_linear[k] = hl;
            h_friction[k] = hf;
            if syy > 0.0 {
                coherence[k] = ((hl.conj() * say + hf.conj() * sfy).re / syy).clamp(0.0, 1.0);
            }
        }
        Ok(FrictionPath {
            freqs: af.freqs,
            h_linear,
            h_friction,
            coherence,
            segments: af.segments,
            fs,
        })
    }

    /// `H_F` at `f` by linear interpolation on the bins (zero off the grid).
    fn h_at(&self, f: f64) -> C64 {
        let n = self.freqs.len();
        if n < 2 || f < self.freqs[0] || f > self.freqs[n - 1] {
            return C64::new(0.0, 0.0);
        }
        let df = self.freqs[1] - self.freqs[0];
        let x = (f - self.freqs[0]) / df;
        let k = (x.floor() as usize).min(n - 2);
        let t = x - k as f64;
        self.h_friction[k] * (1.0 - t) + self.h_friction[k + 1] * t
    }

    /// The acceleration friction adds to a run of `reference` (m/s² per tick), to be
    /// subtracted from what the feedforward is fed: `H_F·F̂(v_ref)` over `band`
    /// (raised-cosine edges a quarter of the lower edge wide), `v_ref` the velocity
    /// of the generator `gen` driven by the reference (module docs).
    pub fn correction(
        &self,
        reference: &[f64],
        model: &FrictionModel,
        gen_: Gsig,
        band_hz: (f64, f64),
    ) -> Result<Vec<f64>> {
        model.validate()?;
        let fs = self.fs;
        let v = generator_velocity(reference, gen_, fs)?;
        let fr: Vec<f64> = v.iter().map(|&x| model.force(x)).collect();
        let (lo, hi) = band_hz;
        Ok(crate::filter::apply_response(&fr, fs, |f| {
            self.h_at(f) * crate::filter::band_weight(f, lo, hi)
        }))
    }
}

/// The velocity reference of the generator `g` driven by `a_ref`:
/// `v = Kg·s/(s² + vg·s + dg)·a_ref`, bilinear at `fs` (as the TVC runs it).
pub fn generator_velocity(a_ref: &[f64], g: Gsig, fs: f64) -> Result<Vec<f64>> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
    }
    let k = 2.0 * fs;
    // (Kg·s)/(s² + vg·s + dg) with s = k·(z − 1)/(z + 1).
    let d0 = k * k + g.vg * k + g.dg;
    let b = [g.kg * k / d0, 0.0, -g.kg * k / d0];
    let a = [2.0 * (g.dg - k * k) / d0, (k * k - g.vg * k + g.dg) / d0];
    let mut s = [0.0f64; 2];
    Ok(a_ref
        .iter()
        .map(|&u| {
            let y = b[0] * u + s[0];
            s[0] = b[1] * u - a[0] * y + s[1];
            s[1] = b[2] * u - a[1] * y;
            y
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAW: FrictionModel = FrictionModel {
        coulomb_n: 150.0,
        static_n: 200.0,
        stribeck_velocity_m_per_s: 0.005,
        viscous_n_s_per_m: 2000.0,
        smoothing_velocity_m_per_s: 2e-4,
    };

    #[test]
    fn the_law_has_its_levels() {
        assert!((LAW.force(1.0) - (150.0 + 2000.0)).abs() < 1e-9);
        assert!((LAW.force(-1.0) + (150.0 + 2000.0)).abs() < 1e-9);
        // Just past the smoothing, before Stribeck decays: near the static level.
        let v = 5e-3 * 0.2;
        let want = (150.0 + 50.0 * (-0.04f64).exp()) * (5.0f64).tanh() + 2000.0 * v;
        assert!((LAW.force(v) - want).abs() < 1e-9);
        assert_eq!(LAW.force(0.0), 0.0);
        assert!(LAW.validate().is_ok());
        let mut bad = LAW;
        bad.static_n = 100.0;
        assert!(bad.validate().is_err());
        bad = LAW;
        bad.stribeck_velocity_m_per_s = 0.0;
        assert!(bad.validate().is_err());
    }

    #[test]
    fn zero_phase_passes_dc_and_a_slow_sine_untouched() {
        let fs = 1000.0;
        let x: Vec<f64> = (0..5000)
            .map(|k| 2.0 + (2.0 * std::f64::consts::PI * 1.0 * k as f64 / fs).sin())
            .collect();
        let y = lowpass(&x, fs, 20.0);
        for k in 100..4900 {
            assert!((y[k] - x[k]).abs() < 1e-6, "{k}: {} vs {}", y[k], x[k]);
        }
        // A 100 Hz tone is attenuated by |H|² = 1/(1 + 5⁸).
        let z: Vec<f64> = (0..5000)
            .map(|k| (2.0 * std::f64::consts::PI * 100.0 * k as f64 / fs).sin())
            .collect();
        let w = lowpass(&z, fs, 20.0);
        let peak = w[1000..4000].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak < 1e-4, "{peak}");
    }

    #[test]
    fn generator_velocity_integrates_in_band() {
        // A 5 Hz acceleration sine, well above a 0.1 Hz generator: v = −A/(ω)·cos.
        let fs = 1000.0;
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let a: Vec<f64> = (0..60000).map(|k| (w * k as f64 / fs).sin()).collect();
        let g = crate::control::GeneratorInverseSpec::default().effective();
        let v = generator_velocity(&a, g, fs).unwrap();
        // The continuous response jω·Kg/(dg − ω² + jω·vg) in steady state.
        let h = C64::new(0.0, w * g.kg) / C64::new(g.dg - w * w, w * g.vg);
        for k in 55000..56000 {
            let want = (h * C64::from_polar(1.0, w * k as f64 / fs)).im;
            assert!((v[k] - want).abs() < 1e-3 / w, "{k}: {} vs {want}", v[k]);
        }
    }

    /// A synthetic friction test: sines of several velocity amplitudes, the force
    /// made from the law and a mass, measured displacement late by one sample.
    fn synthetic(noise: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let fs = 1000.0;
        let m = 540.0;
        let mut rng = crate::noise::Gaussian::new(3);
        let (mut f, mut a, mut x) = (Vec::new(), Vec::new(), Vec::new());
        let mut prev = 0.0;
        for vamp in [0.0015, 0.003, 0.006, 0.03, 0.12] {
            let w = 2.0 * std::f64::consts::PI;
            for k in 0..8000 {
                let t = k as f64 / fs;
                let env = (std::f64::consts::PI * t / 8.0).sin().powi(2);
                let d = vamp / w * env * (w * t).sin();
                x.push(prev);
                prev = d;
                // Derivatives by the closed form of env·sin.
                let de = std::f64::consts::PI / 8.0 * (2.0 * std::f64::consts::PI * t / 8.0).sin();
                let dde = 2.0
                    * (std::f64::consts::PI / 8.0).powi(2)
                    * (2.0 * std::f64::consts::PI * t / 8.0).cos();
                let v = vamp / w * (de * (w * t).sin() + env * w * (w * t).cos());
                let acc = vamp / w
                    * (dde * (w * t).sin() + 2.0 * de * w * (w * t).cos()
                        - env * w * w * (w * t).sin());
                a.push(acc + noise * rng.sample());
                f.push(m * acc + LAW.force(v) + 10.0 * noise * rng.sample());
            }
        }
        (f, a, x)
    }

    #[test]
    fn fit_recovers_a_known_law_and_latency() {
        let (f, a, x) = synthetic(0.0);
        let fit = fit_friction(&f, &a, &x, 1000.0, 0).unwrap();
        let m = fit.model;
        assert_eq!(fit.disp_shift_samples, 1);
        // Noise-free data: every term to a fraction of a percent (the Stribeck
        // velocity to its grid's step, a factor 250^(1/24) ≈ 1.26).
        assert!((fit.mass_kg - 540.0).abs() < 1e-3 * 540.0, "{fit:?}");
        assert!((m.coulomb_n - 150.0).abs() < 0.01 * 150.0, "{fit:?}");
        assert!((m.static_n - 200.0).abs() < 0.01 * 200.0, "{fit:?}");
        assert!(
            (m.viscous_n_s_per_m - 2000.0).abs() < 0.01 * 2000.0,
            "{fit:?}"
        );
        assert!(
            (m.stribeck_velocity_m_per_s / 0.005).ln().abs() < 0.12,
            "{fit:?}"
        );
        assert_eq!(m.smoothing_velocity_m_per_s, 2e-4);
        assert!(fit.residual_rms_n < 1e-3 * fit.force_rms_n, "{fit:?}");
    }

    #[test]
    fn fit_keeps_levels_non_negative_and_refuses_a_still_table() {
        // No friction at all: the levels come out zero, never negative.
        let (mut f, a, x) = synthetic(0.0);
        let law_free: Vec<f64> = f.iter().zip(&a).map(|(_, acc)| 540.0 * acc).collect();
        f.copy_from_slice(&law_free);
        let fit = fit_friction(&f, &a, &x, 1000.0, 0).unwrap();
        assert!(
            fit.model.coulomb_n >= 0.0 && fit.model.coulomb_n < 1.0,
            "{fit:?}"
        );
        assert!(fit.model.viscous_n_s_per_m >= 0.0 && fit.model.viscous_n_s_per_m < 10.0);
        let still = vec![0.0; 40000];
        assert!(fit_friction(&still, &still, &still, 1000.0, 0).is_err());
        let mut nan = x.clone();
        nan[100] = f64::NAN;
        assert!(fit_friction(&f, &a, &nan, 1000.0, 0).is_err());
        assert!(fit_friction(&f[..10], &a[..10], &x[..10], 1000.0, 0).is_err());
    }

    #[test]
    fn two_input_h1_separates_a_known_friction_path() {
        // y = h_lin * a + h_f * F with F a nonlinear function of a's integral.
        let fs = 1000.0;
        let n = 60000;
        let mut rng = crate::noise::Gaussian::new(9);
        let a: Vec<f64> = (0..n).map(|_| rng.sample()).collect();
        let mut vel = 0.0;
        let fr: Vec<f64> = a
            .iter()
            .map(|x| {
                vel = 0.99 * vel + x / fs;
                LAW.force(vel)
            })
            .collect();
        // h_lin: 0.8·a[k] + 0.1·a[k−1]; h_f: −0.002·F[k−2].
        let y: Vec<f64> = (0..n)
            .map(|k| {
                0.8 * a[k] + if k >= 1 { 0.1 * a[k - 1] } else { 0.0 }
                    - if k >= 2 { 0.002 * fr[k - 2] } else { 0.0 }
            })
            .collect();
        let p = FrictionPath::estimate(&a, &fr, &y, fs, 1024).unwrap();
        for k in [10usize, 50, 200, 400] {
            let w = 2.0 * std::f64::consts::PI * p.freqs[k] / fs;
            let z1 = C64::from_polar(1.0, -w);
            let hl = C64::new(0.8, 0.0) + z1 * 0.1;
            let hf = z1 * z1 * -0.002;
            assert!(
                (p.h_linear[k] - hl).norm() < 2e-3,
                "{k}: {} vs {hl}",
                p.h_linear[k]
            );
            assert!(
                (p.h_friction[k] - hf).norm() < 0.02 * hf.norm(),
                "{k}: {} vs {hf}",
                p.h_friction[k]
            );
            assert!(p.coherence[k] > 0.999);
        }
    }

    #[test]
    fn correction_is_the_friction_path_applied_to_the_predicted_force() {
        // A pure-gain friction path over the whole band: the correction is the
        // gain times the law at the generator's velocity, away from the edges.
        let fs = 1000.0;
        let freqs: Vec<f64> = (0..=512).map(|k| k as f64 * fs / 1024.0).collect();
        let p = FrictionPath {
            h_linear: vec![C64::new(1.0, 0.0); freqs.len()],
            h_friction: vec![C64::new(-1e-3, 0.0); freqs.len()],
            coherence: vec![1.0; freqs.len()],
            freqs,
            segments: 1,
            fs,
        };
        let law = FrictionModel {
            coulomb_n: 0.0,
            static_n: 0.0,
            viscous_n_s_per_m: 1000.0,
            ..LAW
        };
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let r: Vec<f64> = (0..60000).map(|k| (w * k as f64 / fs).sin()).collect();
        let g = crate::control::GeneratorInverseSpec::default().effective();
        let c = p.correction(&r, &law, g, (1.0, 400.0)).unwrap();
        let v = generator_velocity(&r, g, fs).unwrap();
        for k in 40000..50000 {
            let want = -1e-3 * 1000.0 * v[k];
            assert!(
                (c[k] - want).abs() < 2e-3 * 1000.0 * 1e-3 / w * 5.0,
                "{k}: {} vs {want}",
                c[k]
            );
        }
    }
}
