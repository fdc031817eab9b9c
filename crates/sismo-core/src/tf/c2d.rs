//! Continuous-to-discrete conversion: Tustin (bilinear, optional prewarp) and ZOH.

use super::{Domain, Tf, Zpk};
use crate::poly::{poly_from_roots, polyval_c};
use crate::{C64, Error, Result};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

/// How to discretise a continuous model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discretisation {
    /// Bilinear transform `s = c (z − 1)/(z + 1)` with `c = 2 fs`, or, with a prewarp
    /// frequency `f_p`, `c = 2π f_p / tan(π f_p / fs)` so that the discrete response
    /// equals the continuous one exactly at `f_p`.
    Tustin {
        /// Prewarp frequency in Hz (None: plain bilinear).
        prewarp_hz: Option<f64>,
    },
    /// Zero-order hold on the input: exact for piecewise-constant inputs.
    Zoh,
}

fn check_target(fs: f64) -> Result<()> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::invalid(
            "fs",
            format!("the sample rate must be a positive number of Hz, got {fs}"),
        ));
    }
    Ok(())
}

fn require_continuous(d: Domain) -> Result<()> {
    if d != Domain::Continuous {
        return Err(Error::invalid(
            "model",
            "is already discrete; c2d takes a continuous model",
        ));
    }
    Ok(())
}

/// Discretises a continuous zpk model at `fs` Hz.
///
/// Tustin maps every root through `z = (c + s)/(c − s)` and puts the zeros at
/// infinity at `z = −1` (as `scipy.signal.bilinear_zpk`). ZOH goes through
/// [`c2d_tf`].
///
/// ```
/// use sismo_core::tf::{c2d_zpk, Discretisation, Domain, Zpk};
/// use sismo_core::C64;
/// // 1/(s + 1) at 10 Hz: DC gain is kept.
/// let h = Zpk::new(vec![], vec![C64::new(-1.0, 0.0)], 1.0, Domain::Continuous).unwrap();
/// let d = c2d_zpk(&h, 10.0, Discretisation::Tustin { prewarp_hz: None }).unwrap();
/// assert!((d.dc_gain().unwrap() - 1.0).abs() < 1e-14);
/// ```
pub fn c2d_zpk(h: &Zpk, fs: f64, method: Discretisation) -> Result<Zpk> {
    require_continuous(h.domain)?;
    check_target(fs)?;
    match method {
        Discretisation::Tustin { prewarp_hz } => {
            if h.zeros.len() > h.poles.len() {
                return Err(Error::invalid(
                    "model",
                    "is improper (more zeros than poles); the bilinear transform needs a proper model",
                ));
            }
            let c = match prewarp_hz {
                None => 2.0 * fs,
                Some(fp) => {
                    if !(fp.is_finite() && fp > 0.0 && fp < fs / 2.0) {
                        return Err(Error::invalid(
                            "prewarp",
                            format!(
                                "the prewarp frequency must lie in (0, {}) Hz, got {fp}",
                                fs / 2.0
                            ),
                        ));
                    }
                    2.0 * PI * fp / (PI * fp / fs).tan()
                }
            };
            let cc = C64::new(c, 0.0);
            let map = |s: &C64| (cc + s) / (cc - s);
            let mut zeros: Vec<C64> = h.zeros.iter().map(map).collect();
            let poles: Vec<C64> = h.poles.iter().map(map).collect();
            let num: C64 = h.zeros.iter().map(|z| cc - z).product();
            let den: C64 = h.poles.iter().map(|p| cc - p).product();
            let gain = h.gain * (num / den).re;
            zeros.extend(std::iter::repeat_n(
                C64::new(-1.0, 0.0),
                h.poles.len() - h.zeros.len(),
            ));
            Zpk::new(zeros, poles, gain, Domain::discrete(fs))
        }
        Discretisation::Zoh => {
            let tf = h.to_tf();
            if !tf.is_proper() {
                return Err(Error::invalid(
                    "model",
                    "is improper (more zeros than poles); ZOH needs a proper model",
                ));
            }
            // Poles map exactly (p -> e^{pT}); only the numerator is recomputed.
            let (num_d, poles_d) = zoh_parts(&tf, fs, Some(&h.poles))?;
            let lead = num_d.iter().copied().find(|v| *v != 0.0).unwrap_or(0.0);
            let zeros = if lead == 0.0 {
                Vec::new()
            } else {
                crate::poly::roots(&num_d)
            };
            Zpk::new(zeros, poles_d, lead, Domain::discrete(fs))
        }
    }
}

/// Discretises a continuous polynomial model at `fs` Hz.
///
/// ZOH: the model is put in controllable canonical form, `[A B; 0 0]·T` is
/// exponentiated (Padé scaling and squaring), the denominator is `Π(z − e^{pᵢT})`
/// over the continuous poles, and the numerator is recovered by sampling
/// `den(z)·(C (zI − Ad)⁻¹ Bd + D)` at `n + 1` points of a circle and inverting the
/// DFT — no non-symmetric eigenvalue problem is solved.
pub fn c2d_tf(h: &Tf, fs: f64, method: Discretisation) -> Result<Tf> {
    require_continuous(h.domain)?;
    check_target(fs)?;
    if !h.is_proper() {
        return Err(Error::invalid(
            "model",
            "is improper (numerator degree above denominator degree); c2d needs a proper model",
        ));
    }
    match method {
        Discretisation::Tustin { .. } => c2d_zpk(&h.to_zpk(), fs, method).map(|z| z.to_tf()),
        Discretisation::Zoh => {
            let (num_d, poles_d) = zoh_parts(h, fs, None)?;
            Tf::new(num_d, poly_from_roots(&poles_d), Domain::discrete(fs))
        }
    }
}

/// ZOH numerator (descending powers of z) and discrete poles of a proper model.
fn zoh_parts(h: &Tf, fs: f64, poles_c: Option<&[C64]>) -> Result<(Vec<f64>, Vec<C64>)> {
    let n = h.den.len() - 1;
    let t = 1.0 / fs;
    if n == 0 {
        return Ok((h.num.iter().map(|v| v / h.den[0]).collect(), Vec::new()));
    }
    // Numerator padded to n + 1 coefficients (den is monic).
    let mut b = vec![0.0; n + 1 - h.num.len()];
    b.extend_from_slice(&h.num);
    let a = &h.den;
    let d = b[0];
    let c: Vec<f64> = (1..=n).map(|i| b[i] - a[i] * d).collect();
    let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
    for j in 0..n {
        m[(0, j)] = -a[j + 1] * t;
    }
    for i in 1..n {
        m[(i, i - 1)] = t;
    }
    m[(0, n)] = t;
    let e = m.exp();
    let ad = e.view((0, 0), (n, n)).clone_owned();
    let bd = DVector::from_iterator(n, (0..n).map(|i| e[(i, n)]));
    let poles_c = match poles_c {
        Some(p) => p.to_vec(),
        None => crate::poly::roots(a),
    };
    let poles_d: Vec<C64> = poles_c.iter().map(|p| (p * t).exp()).collect();
    let den_d = poly_from_roots(&poles_d);

    let npts = n + 1;
    let rho = 1.5;
    // Any angle that keeps the sampling points off the real axis works.
    let theta0 = 0.3;
    let adc = ad.map(|v| C64::new(v, 0.0));
    let bdc = bd.map(|v| C64::new(v, 0.0));
    let mut samples = Vec::with_capacity(npts);
    for k in 0..npts {
        let zk = C64::from_polar(rho, 2.0 * PI * k as f64 / npts as f64 + theta0);
        let mut lhs = -adc.clone();
        for i in 0..n {
            lhs[(i, i)] += zk;
        }
        let x = lhs.lu().solve(&bdc).ok_or_else(|| Error::NoConvergence {
            what: "ZOH discretisation",
            reason: "singular resolvent at a sampling point".into(),
        })?;
        let hz: C64 = (0..n).map(|i| x[i] * c[i]).sum::<C64>() + d;
        samples.push(polyval_c(&den_d, zk) * hz);
    }
    // samples[k] = Σ_i d_i e^{j2πki/m}, d_i = c_{n-i} ρ^i e^{jθ0 i}.
    let mut num_d = vec![0.0; n + 1];
    for i in 0..=n {
        let mut acc = C64::new(0.0, 0.0);
        for (k, s) in samples.iter().enumerate() {
            acc += s * C64::from_polar(1.0, -2.0 * PI * (k * i) as f64 / npts as f64);
        }
        let di = acc / npts as f64;
        num_d[n - i] = (di / C64::from_polar(rho.powi(i as i32), theta0 * i as f64)).re;
    }
    if d == 0.0 {
        // A strictly proper model has no direct feedthrough, so no z^n term.
        num_d[0] = 0.0;
    }
    Ok((num_d, poles_d))
}
