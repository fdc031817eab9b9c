//! Frequency-domain model of the TVC loop on the linearised twin, and automatic
//! tuning following the paper's procedure.
//!
//! The plant responses come from the twin's Jacobian ([`crate::plant::linearise`]);
//! the loop adds what the real loop has: zero-order hold, the computation delay,
//! the anti-alias filters, the displacement sensor's latency and the exact discrete
//! generator and velocity synthesis of [`super::Tvc`]. Aliasing is neglected.
//!
//! Automatic tuning: Kfv = 0 (as the paper found); Kfd and Kfa are raised on a grid
//! among the pairs whose loop is stable (Nyquist), keeps a modulus margin
//! `min |1 + L| ≥ target` and has no displacement-loop peak above +1 dB; for each,
//! Krd = 1 and Krv, Kra are set for the flattest acceleration magnitude over the band
//! (phase is left to the outer loop, as in the paper, whose TVC lags 152° at 45 Hz),
//! and the pair with the flattest result wins.

use super::tvc::{Gsig, TvcGains};
use crate::plant::{AccelLocation, Linearisation, RigParams};
use crate::{C64, Error, Result};
use std::f64::consts::PI;

/// The TVC loop's frequency responses on a fixed grid.
#[derive(Debug, Clone)]
pub struct TvcLoopModel {
    /// Grid, Hz.
    pub freqs: Vec<f64>,
    fs: f64,
    gsig: Gsig,
    wc: f64,
    // Per grid point: measured displacement, measured acceleration, true table
    // displacement per unit command (all with ZOH and delays), and discrete factors.
    gxm: Vec<C64>,
    gam: Vec<C64>,
    gxt: Vec<C64>,
    hxi: Vec<C64>,
    gen_x: Vec<C64>,
    gen_v: Vec<C64>,
    gen_a: Vec<C64>,
    jw: Vec<C64>,
}

/// What the tuning chose and what the model predicts for it.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneReport {
    /// Chosen gains.
    pub gains: TvcGains,
    /// Eq. 6–7 gains from the linearisation (ωr = 2π·60 Hz, ωnc = 1.1ωh, ξnc = 0.7).
    pub analytic: TvcGains,
    /// Modulus margin min |1 + L| of the chosen gains.
    pub modulus_margin: f64,
    /// Nyquist verdict on the closed loop.
    pub stable: bool,
    /// Where it is smallest, Hz.
    pub margin_at_hz: f64,
    /// −3 dB bandwidth of the displacement loop x/x_c, Hz.
    pub displacement_bandwidth_hz: f64,
    /// −3 dB bandwidth of the acceleration response a/a_ref (relative to its 5–10 Hz level), Hz.
    pub accel_bandwidth_hz: f64,
    /// Largest gain of a/a_ref above 2 Hz relative to the 5–10 Hz level, dB.
    pub accel_peak_db: f64,
    /// RMS of |a/a_ref − 1| over 2–60 Hz (magnitude and phase: what is left for the
    /// outer loop to correct).
    pub tracking_error_2_60hz: f64,
}

fn tustin(z: C64, h: f64) -> C64 {
    (2.0 / h) * (z - 1.0) / (z + 1.0)
}

impl TvcLoopModel {
    /// Builds the model of `params`' rig from its linearisation: the Jacobian's
    /// responses with the hold, the computation delay, the dead zone's gain, the
    /// anti-alias filters and the displacement sensor's latency.
    pub fn new(
        params: &RigParams,
        lin: &Linearisation,
        gsig: Gsig,
        velocity_crossover_hz: f64,
    ) -> Result<Self> {
        let fs = params.simulation.sample_rate_hz;
        let h = 1.0 / fs;
        let fa = params.sensors.anti_alias_hz;
        let d = params.simulation.computation_delay_samples as i32;
        let lat = params.sensors.disp_latency_samples as i32;
        let dz_gain = 1.0 / (1.0 - params.valve.dead_zone);
        TvcLoopModel::from_responses(fs, gsig, velocity_crossover_hz, |f| {
            let w = 2.0 * PI * f;
            let jw = C64::new(0.0, w);
            let z = C64::from_polar(1.0, w * h);
            let zoh = (1.0 - z.inv()) / (jw * h);
            let delay = zoh * z.powi(-d) * dz_gain;
            let r = f / fa;
            let aa = 1.0 / C64::new(1.0 - r * r, std::f64::consts::SQRT_2 * r);
            let x_rod = lin.state_response(0, f)?;
            let x_tab = lin.state_response(2, f)?;
            let x_acc = match params.sensors.accelerometer {
                AccelLocation::Rod => x_rod,
                AccelLocation::Table => x_tab,
            };
            Ok((
                x_rod * delay * aa * z.powi(-lat),
                jw * jw * x_acc * delay * aa,
                x_tab * delay,
            ))
        })
    }

    /// Builds the model from plant responses per unit valve command given by
    /// `plant(f)` = (measured displacement, measured acceleration, true table
    /// displacement), each including the hold, the delays and the sensors — as
    /// measured on a rig or fitted to such measurements. The generator and the
    /// velocity synthesis are added exactly. The grid is 500 log-spaced points from
    /// 0.05 Hz to 0.49·fs.
    pub fn from_responses(
        fs: f64,
        gsig: Gsig,
        velocity_crossover_hz: f64,
        mut plant: impl FnMut(f64) -> Result<(C64, C64, C64)>,
    ) -> Result<Self> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
        }
        let h = 1.0 / fs;
        let n = 500;
        let (lo, hi) = (0.05f64, 0.49 * fs);
        let freqs: Vec<f64> = (0..n)
            .map(|k| (lo.ln() + (hi.ln() - lo.ln()) * k as f64 / (n - 1) as f64).exp())
            .collect();
        let wc = 2.0 * PI * velocity_crossover_hz;
        let mut m = TvcLoopModel {
            freqs: freqs.clone(),
            fs,
            gsig,
            wc,
            gxm: Vec::with_capacity(n),
            gam: Vec::with_capacity(n),
            gxt: Vec::with_capacity(n),
            hxi: Vec::with_capacity(n),
            gen_x: Vec::with_capacity(n),
            gen_v: Vec::with_capacity(n),
            gen_a: Vec::with_capacity(n),
            jw: Vec::with_capacity(n),
        };
        for &f in &freqs {
            let w = 2.0 * PI * f;
            let z = C64::from_polar(1.0, w * h);
            let (xm, am, xt) = plant(f)?;
            m.gxm.push(xm);
            m.gam.push(am);
            m.gxt.push(xt);
            m.hxi
                .push((h / 2.0) * (z + 1.0) / ((1.0 + h * wc / 2.0) * z - (1.0 - h * wc / 2.0)));
            let s = tustin(z, h);
            let gx = gsig.kg / (s * s + gsig.vg * s + gsig.dg);
            let gv = s * gx;
            m.gen_x.push(gx);
            m.gen_v.push(gv);
            m.gen_a.push(gsig.kg - gsig.vg * gv - gsig.dg * gx);
            m.jw.push(C64::new(0.0, w));
        }
        Ok(m)
    }

    fn loop_gain_at(&self, g: &TvcGains, k: usize) -> C64 {
        let (x, a) = (self.gxm[k], self.gam[k]);
        let vhat = self.hxi[k] * (a - self.wc * self.wc * x) + self.wc * x;
        g.kfd * x + g.kfv * vhat + g.kfa * a
    }

    /// Loop gain L (broken at the valve command) at every grid point.
    pub fn loop_gain(&self, g: &TvcGains) -> Vec<C64> {
        (0..self.freqs.len())
            .map(|k| self.loop_gain_at(g, k))
            .collect()
    }

    /// min |1 + L| over the grid and where.
    pub fn modulus_margin(&self, g: &TvcGains) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for k in 0..self.freqs.len() {
            let v = (1.0 + self.loop_gain_at(g, k)).norm();
            if v < best.0 {
                best = (v, self.freqs[k]);
            }
        }
        best
    }

    /// Nyquist test of the closed loop: the loop is open-loop stable apart from the
    /// integrator (indented on the right), so the closed loop is stable when the
    /// plot of L over (−π/T, π/T) winds zero times around −1. Crossings of the real
    /// axis left of −1 are counted on the upper half (and doubled by symmetry), plus
    /// the crossing at Nyquist when L(π/T) < −1.
    pub fn is_stable(&self, g: &TvcGains) -> bool {
        let l = self.loop_gain(g);
        let mut wind = 0i32;
        for k in 1..l.len() {
            let (a, b) = (l[k - 1], l[k]);
            if (a.im > 0.0) != (b.im > 0.0) {
                let t = a.im / (a.im - b.im);
                let re = a.re + t * (b.re - a.re);
                if re < -1.0 {
                    wind += if a.im > 0.0 { 2 } else { -2 };
                }
            }
        }
        let last = l[l.len() - 1];
        if self.nyquist_loop_real(g) < -1.0 {
            wind += if last.im > 0.0 { 1 } else { -1 };
        }
        wind == 0
    }

    fn nyquist_loop_real(&self, g: &TvcGains) -> f64 {
        // The grid stops just below Nyquist; its last point stands for L(π/T).
        self.loop_gain_at(g, self.freqs.len() - 1).re
    }

    /// Displacement loop x_table/x_c at every grid point.
    pub fn displacement_loop(&self, g: &TvcGains) -> Vec<C64> {
        (0..self.freqs.len())
            .map(|k| g.kfd * self.gxt[k] / (1.0 + self.loop_gain_at(g, k)))
            .collect()
    }

    /// Acceleration response a_table/a_ref (generator and feedforward included).
    pub fn accel_response(&self, g: &TvcGains) -> Vec<C64> {
        (0..self.freqs.len())
            .map(|k| {
                let xc = g.krd * self.gen_x[k] + g.krv * self.gen_v[k] + g.kra * self.gen_a[k];
                let jw = self.jw[k];
                jw * jw * g.kfd * self.gxt[k] * xc / (1.0 + self.loop_gain_at(g, k))
            })
            .collect()
    }

    /// Sample rate, Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// The generator used.
    pub fn gsig(&self) -> Gsig {
        self.gsig
    }
}

/// The −3 dB crossing (downwards) of |h| relative to `reference`, searching upwards
/// from `from_hz`; the grid's last frequency if it never falls that far.
pub fn bandwidth(freqs: &[f64], h: &[C64], reference: f64, from_hz: f64) -> f64 {
    let lim = reference / std::f64::consts::SQRT_2;
    for k in 1..freqs.len() {
        if freqs[k] < from_hz {
            continue;
        }
        if h[k].norm() < lim {
            // Linear interpolation in log frequency.
            let (a, b) = (h[k - 1].norm(), h[k].norm());
            let t = if a != b { (a - lim) / (a - b) } else { 0.0 };
            return (freqs[k - 1].ln() + t * (freqs[k].ln() - freqs[k - 1].ln())).exp();
        }
    }
    *freqs.last().unwrap_or(&0.0)
}

fn level(freqs: &[f64], h: &[C64], lo: f64, hi: f64) -> f64 {
    let v: Vec<f64> = freqs
        .iter()
        .zip(h)
        .filter(|(f, _)| **f >= lo && **f <= hi)
        .map(|(_, x)| x.norm())
        .collect();
    if v.is_empty() {
        1.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Krv, Kra (Krd = 1) minimising Σ |a/a_ref − 1|² over `[lo, hi]` Hz: linear in them.
pub fn flat_feedforward(model: &TvcLoopModel, g: &TvcGains, lo: f64, hi: f64) -> Result<TvcGains> {
    // a/a_ref = c_k·(x_c) with x_c = Krd·gx + Krv·gv + Kra·ga and c_k = (jω)² Kfd gxt/(1+L).
    let mut rows = Vec::new();
    for k in 0..model.freqs.len() {
        let f = model.freqs[k];
        if f < lo || f > hi {
            continue;
        }
        let jw = model.jw[k];
        let c = jw * jw * g.kfd * model.gxt[k] / (1.0 + model.loop_gain_at(g, k));
        rows.push((
            c * model.gen_v[k],
            c * model.gen_a[k],
            1.0 - c * model.gen_x[k],
        ));
    }
    let m = 2 * rows.len();
    if m < 4 {
        return Err(Error::invalid(
            "band",
            "too few frequencies to fit the feedforward",
        ));
    }
    let mut a = vec![0.0; m * 2];
    let mut b = vec![0.0; m];
    for (i, (p, q, r)) in rows.iter().enumerate() {
        a[i] = p.re;
        a[rows.len() + i] = p.im;
        a[m + i] = q.re;
        a[m + rows.len() + i] = q.im;
        b[i] = r.re;
        b[rows.len() + i] = r.im;
    }
    let mut x = vec![0.0; 2];
    crate::linalg::lstsq(&mut a, m, 2, &mut b, &mut x)?;
    Ok(TvcGains {
        krd: 1.0,
        krv: x[0],
        kra: x[1],
        ..*g
    })
}

/// RMS over the grid points in `[lo, hi]` Hz of `err(a/a_ref)`.
fn band_rms(model: &TvcLoopModel, g: &TvcGains, lo: f64, hi: f64, err: impl Fn(C64) -> f64) -> f64 {
    let acc = model.accel_response(g);
    let v: Vec<f64> = model
        .freqs
        .iter()
        .zip(&acc)
        .filter(|(f, _)| **f >= lo && **f <= hi)
        .map(|(_, a)| err(*a).powi(2))
        .collect();
    (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// RMS of ln|a/a_ref| over the grid points in `[lo, hi]` Hz (0 for a flat response).
pub fn log_magnitude_error(model: &TvcLoopModel, g: &TvcGains, lo: f64, hi: f64) -> f64 {
    band_rms(model, g, lo, hi, |a| a.norm().max(1e-12).ln())
}

/// RMS of |a/a_ref − 1| over the grid points in `[lo, hi]` Hz (magnitude and phase).
pub fn tracking_error(model: &TvcLoopModel, g: &TvcGains, lo: f64, hi: f64) -> f64 {
    band_rms(model, g, lo, hi, |a| (a - 1.0).norm())
}

/// Krv, Kra for the flattest |a/a_ref| over the band (the paper: "a flat
/// acceleration FRF"), phase left free: a pattern search on the log-magnitude error
/// from the complex least-squares solution.
pub fn flat_magnitude_feedforward(
    model: &TvcLoopModel,
    g: &TvcGains,
    lo: f64,
    hi: f64,
) -> Result<TvcGains> {
    let start = flat_feedforward(model, g, lo, hi)?;
    // Precompute the band's factors so each trial costs one pass over ~100 points.
    let mut pts = Vec::new();
    for k in 0..model.freqs.len() {
        let f = model.freqs[k];
        if f < lo || f > hi {
            continue;
        }
        let jw = model.jw[k];
        let c = jw * jw * g.kfd * model.gxt[k] / (1.0 + model.loop_gain_at(g, k));
        pts.push((c * model.gen_x[k], c * model.gen_v[k], c * model.gen_a[k]));
    }
    let cost = |krv: f64, kra: f64| -> f64 {
        pts.iter()
            .map(|(x, v, a)| (x + krv * v + kra * a).norm().max(1e-12).ln().powi(2))
            .sum()
    };
    let (mut krv, mut kra) = (start.krv, start.kra);
    let mut best = cost(krv, kra);
    let mut step = [(krv.abs() * 0.5).max(1e-4), (kra.abs() * 0.5).max(1e-6)];
    for _ in 0..200 {
        let mut moved = false;
        for (dv, da) in [
            (step[0], 0.0),
            (-step[0], 0.0),
            (0.0, step[1]),
            (0.0, -step[1]),
        ] {
            let c = cost(krv + dv, kra + da);
            if c < best {
                best = c;
                krv += dv;
                kra += da;
                moved = true;
            }
        }
        if !moved {
            step[0] *= 0.5;
            step[1] *= 0.5;
            if step[0] < 1e-9 && step[1] < 1e-12 {
                break;
            }
        }
    }
    Ok(TvcGains {
        krd: 1.0,
        krv,
        kra,
        ..*g
    })
}

/// Evaluates a gain set: (modulus margin, at Hz, displacement bandwidth, peak of x/x_c).
fn evaluate(model: &TvcLoopModel, g: &TvcGains) -> (f64, f64, f64, f64) {
    let (mm, at) = model.modulus_margin(g);
    let t = model.displacement_loop(g);
    let bw = bandwidth(&model.freqs, &t, 1.0, 0.5);
    let peak = t.iter().map(|v| v.norm()).fold(0.0, f64::max);
    (mm, at, bw, peak)
}

/// Automatic tuning (see the module docs). `target_margin` is the required
/// min |1 + L| (0.5 ≈ 6 dB gain margin); the flat band is `[2, flat_hz]` Hz.
pub fn auto_tune(
    model: &TvcLoopModel,
    lin: &Linearisation,
    target_margin: f64,
    flat_hz: f64,
) -> Result<TuneReport> {
    auto_tune_scaled(model, lin.omega_h, lin.xi_h, lin.kv, target_margin, flat_hz)
}

/// [`auto_tune`] with the plant's scales given directly: the oil-column frequency
/// `omega_h` (rad/s), its damping `xi_h` and the velocity gain `kv` (m/s per unit
/// command), as fitted from measured responses on a rig.
pub fn auto_tune_scaled(
    model: &TvcLoopModel,
    omega_h: f64,
    xi_h: f64,
    kv: f64,
    target_margin: f64,
    flat_hz: f64,
) -> Result<TuneReport> {
    let wh = omega_h;
    let analytic = TvcGains::analytic(wh, xi_h, kv, 2.0 * PI * 60.0, 1.1 * wh, 0.7);
    // Kfd on a log grid around the open-loop scale 1/Kv·ωh; Kfa in units of 1/(Kv·ωh).
    let kfd0 = wh / kv;
    let kfa0 = 1.0 / (kv * wh);
    let mut best: Option<(f64, TvcGains)> = None;
    let n = 24;
    for i in 0..=n {
        let kfd = kfd0 * 0.05 * (60.0f64).powf(i as f64 / n as f64);
        for j in 0..=n {
            let kfa = kfa0 * 4.0 * j as f64 / n as f64;
            let g = TvcGains {
                kfd,
                kfv: 0.0,
                kfa,
                krd: 1.0,
                krv: 0.0,
                kra: 0.0,
            };
            let (mm, _, _, peak) = evaluate(model, &g);
            if mm < target_margin || peak > 1.413 || !model.is_stable(&g) {
                continue;
            }
            let Ok(gf) = flat_magnitude_feedforward(model, &g, 2.0, flat_hz) else {
                continue;
            };
            let err = log_magnitude_error(model, &gf, 2.0, flat_hz);
            if best.as_ref().is_none_or(|(e, _)| err < *e) {
                best = Some((err, gf));
            }
        }
    }
    let (_, g) = best.ok_or_else(|| {
        Error::invalid(
            "tvc",
            format!(
                "no displacement/acceleration gain pair keeps a modulus margin of {target_margin} \
                 on this rig: the loop cannot be stabilised by TVC as modelled"
            ),
        )
    })?;
    report(model, g, analytic)
}

/// Model predictions for a given gain set (used for hand-set or analytic gains too).
pub fn report(model: &TvcLoopModel, gains: TvcGains, analytic: TvcGains) -> Result<TuneReport> {
    let (mm, at, dbw, _) = evaluate(model, &gains);
    let acc = model.accel_response(&gains);
    let lvl = level(&model.freqs, &acc, 5.0, 10.0);
    let abw = bandwidth(&model.freqs, &acc, lvl, 10.0);
    let peak = model
        .freqs
        .iter()
        .zip(&acc)
        .filter(|(f, _)| **f >= 2.0)
        .map(|(_, v)| v.norm() / lvl)
        .fold(0.0, f64::max);
    Ok(TuneReport {
        gains,
        analytic,
        modulus_margin: mm,
        stable: model.is_stable(&gains),
        margin_at_hz: at,
        displacement_bandwidth_hz: dbw,
        accel_bandwidth_hz: abw,
        accel_peak_db: 20.0 * peak.log10(),
        tracking_error_2_60hz: tracking_error(model, &gains, 2.0, 60.0),
    })
}

/// How to choose the TVC gains of a rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TuneMode {
    /// The paper's procedure on the linearised twin ([`auto_tune`]).
    Auto,
    /// Eq. 6–7 with ωr = 2π·60 Hz, ωnc = 1.1ωh, ξnc = 0.7 (ignores valve and delays).
    Analytic,
    /// Given gains.
    Manual(TvcGains),
}

/// Velocity-synthesis crossover used by Sismo's TVC, Hz.
pub const VELOCITY_CROSSOVER_HZ: f64 = 5.0;

/// Linearises `params` at mid-stroke, builds the loop model and chooses the gains.
/// Refuses gains whose modelled loop is unstable, naming the margin.
pub fn tune_rig(
    params: &RigParams,
    gsig: Gsig,
    mode: TuneMode,
) -> Result<(super::TvcConfig, TuneReport)> {
    let lin = crate::plant::linearise(params, 0.0, 0.0, false)?;
    let model = TvcLoopModel::new(params, &lin, gsig, VELOCITY_CROSSOVER_HZ)?;
    let analytic = TvcGains::analytic(
        lin.omega_h,
        lin.xi_h,
        lin.kv,
        2.0 * PI * 60.0,
        1.1 * lin.omega_h,
        0.7,
    );
    let rep = match mode {
        TuneMode::Auto => auto_tune(&model, &lin, 0.5, 60.0)?,
        TuneMode::Analytic => report(&model, analytic, analytic)?,
        TuneMode::Manual(g) => report(&model, g, analytic)?,
    };
    if !rep.stable {
        return Err(Error::invalid(
            "tvc",
            format!(
                "the gains Kfd = {:.4}, Kfv = {:.4}, Kfa = {:.5} give an unstable loop on this rig \
                 (Nyquist; modulus margin {:.3} at {:.1} Hz): lower Kfd or Kfa, or use the automatic tuning",
                rep.gains.kfd, rep.gains.kfv, rep.gains.kfa, rep.modulus_margin, rep.margin_at_hz
            ),
        ));
    }
    let cfg = super::TvcConfig {
        gains: rep.gains,
        gsig,
        velocity_crossover_hz: VELOCITY_CROSSOVER_HZ,
        fs: params.simulation.sample_rate_hz,
    };
    Ok((cfg, rep))
}
