//! The learning law of drive iteration: how much of a run's error the next drive
//! corrects, frequency by frequency, and why it corrects no more.
//!
//! ## The law and its convergence condition
//!
//! With the motion asked `v_k` and the measured response `y_k = T·v_k + n_k`
//! (`T` the table's response, `n_k` what is not repeatable from run to run: sensor
//! noise the loop feeds to the platform, the DAC's and the valve's dead band
//! re-randomised by any change of drive, friction's stick–slip), a correction
//! `v_{k+1} = v_k + IFFT(g·E_k/T̂)` leaves in each bin
//!
//! ```text
//! E_{k+1} = (1 − g·T/T̂)·R_k  +  n_{k+1} − g·(T/T̂)·n_k
//! ```
//!
//! where `R_k` is the repeatable part of the error. With `T/T̂ = 1 + δ`, |δ| ≤ Δ,
//! the repeatable part contracts, whatever the phase of δ, when
//! `|1 − g| + g·Δ < 1`, i.e. for 0 < g ≤ 1 exactly when Δ < 1; the noise adds
//! `g²·σ²`. The gain that minimises the expected error power of the next run is
//!
//! ```text
//! g = G · (1 − Δ)·R / ((1 − Δ)²·R + σ²)      (Δ < 1; 0 otherwise)
//! ```
//!
//! with `R = max(G_ee − σ², 0)`, `G_ee` the error's power spectral density and
//! `σ²` that of the part that is not repeatable: 1 where the error is repeatable
//! and the model exact, small where the error is noise (there a full correction
//! would double the error's power: what made the first correction worse on
//! records whose reference has little energy above 16 Hz, docs/drive-iteration.md).
//!
//! The quantities come from the iterations themselves:
//!
//! * `T̂` and its coherence γ² from the pooled cross-spectra of every played pair
//!   (H1); where γ² < 0.6 the design's model `P·C` is used inside the identified
//!   band, a blend up to 0.8.
//! * `σ² = (1 − γ²)·G_yy`: the output power that is not coherent with the drive.
//! * `Δ`: the random error of H1, `√((1 − γ²)/(2·n_d·γ²))`, where it is measured;
//!   where the model stands in, its spread from the measurement where that is
//!   good enough to tell (ε < 0.3), else an assumed 30 %; from the second run on,
//!   at least the deviation of the secant response `ΔY/ΔV` of the last step from
//!   `T̂` where that step was coherent (γ² ≥ 0.5).
//!
//! Before a drive is played, the law predicts the next run's error power
//! `(1 − g)²·R + (1 + g²)·σ²` per bin (nominal model), hence its index.

use crate::LabError;
use crate::controllers::ControllerKind;
use crate::design::Design;
use sismo_core::C64;
use sismo_core::filter::{apply_response, band_weight};
use sismo_core::spectral::{CrossSpectra, WelchConfig, WelchPlan};

/// Why a band's correction was smaller than the gain asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Limiter {
    /// Outside the learning band: nothing learnt there.
    Band,
    /// The error there is mostly not repeatable (not coherent with the drive):
    /// distortion and noise beyond the sensor's own.
    Coherence,
    /// The response there is too uncertain for a full step.
    ModelError,
    /// The whole step was scaled to keep the drive inside the rig's limits.
    Limits,
    /// The error there is the sensor's noise (what the still test measured).
    Noise,
}

impl Limiter {
    /// The name used in iterations.json.
    pub fn name(self) -> &'static str {
        match self {
            Limiter::Band => "band",
            Limiter::Coherence => "coherence",
            Limiter::ModelError => "model_error",
            Limiter::Limits => "limits",
            Limiter::Noise => "noise",
        }
    }
}

/// The correction's gain over one octave, and what limited it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BandGain {
    /// Lower edge, Hz.
    pub lo_hz: f64,
    /// Upper edge, Hz.
    pub hi_hz: f64,
    /// The gain applied, weighted by the error's power across the band
    /// (G where every bin got the full gain, 0 where none learnt).
    pub gain: f64,
    /// What held it below `G`, when it is below 0.9·G: `None` otherwise.
    pub limited_by: Option<Limiter>,
}

impl BandGain {
    /// `8–16 Hz at 0.10 (coherence)` when something other than the learning
    /// band's edge held the band's gain back; `None` otherwise.
    pub fn held_back(&self) -> Option<String> {
        match self.limited_by {
            Some(l) if l != Limiter::Band && self.hi_hz > 1.0 => Some(format!(
                "{} at {:.2} ({})",
                hz_band(self.lo_hz, self.hi_hz),
                self.gain,
                l.name()
            )),
            _ => None,
        }
    }
}

/// `8–16 Hz`, `0.7–1.4 Hz`: a band's edges, whole numbers without decimals.
pub fn hz_band(lo: f64, hi: f64) -> String {
    let e = |x: f64| {
        if (x - x.round()).abs() < 1e-9 {
            format!("{}", x.round())
        } else {
            format!("{x:.1}")
        }
    };
    format!("{}–{} Hz", e(lo), e(hi))
}

/// Pooled cross-spectra of the iterations' motion/response pairs.
pub struct PooledFrf {
    plan: WelchPlan,
    /// The pairs' cross-spectra summed (`segments` counts every pair's).
    pooled: Option<CrossSpectra>,
    pairs: usize,
}

/// The pooled estimate at every Welch bin: H1, its coherence, and the output
/// power per pair that is not coherent with the input.
struct Estimate {
    t: Vec<C64>,
    coh: Vec<f64>,
    noise_psd: Vec<f64>,
    /// Averaged segments over every pair.
    segments: f64,
}

impl PooledFrf {
    /// For records of `n` samples at `fs`.
    pub fn new(fs: f64, n: usize) -> Result<Self, LabError> {
        // About 2 s segments, fewer for short records (at least 8 averages).
        let mut nper = ((2.048 * fs).log2().round().exp2() as usize).max(256);
        while nper > 256 && 2 * n / nper < 16 {
            nper /= 2;
        }
        let plan =
            WelchPlan::new(WelchConfig::new(fs, nper)).map_err(LabError::core("iteration FRF"))?;
        Ok(PooledFrf {
            plan,
            pooled: None,
            pairs: 0,
        })
    }

    /// Adds one pair.
    pub fn add(&mut self, u: &[f64], y: &[f64]) -> Result<(), LabError> {
        let cs = self
            .plan
            .cross_spectra(u, y)
            .map_err(LabError::core("iteration FRF"))?;
        match &mut self.pooled {
            None => self.pooled = Some(cs),
            Some(p) => {
                p.guu.iter_mut().zip(&cs.guu).for_each(|(a, b)| *a += b);
                p.gyy.iter_mut().zip(&cs.gyy).for_each(|(a, b)| *a += b);
                p.guy.iter_mut().zip(&cs.guy).for_each(|(a, b)| *a += b);
                p.segments += cs.segments;
            }
        }
        self.pairs += 1;
        Ok(())
    }

    /// Frequency step of the estimates, Hz.
    pub fn df(&self) -> f64 {
        self.plan.config().fs / self.plan.config().nperseg as f64
    }

    /// Welch power spectral density of `x` on the estimates' grid.
    pub fn psd(&mut self, x: &[f64]) -> Result<Vec<f64>, LabError> {
        self.plan.psd(x).map_err(LabError::core("iteration PSD"))
    }

    /// The secant response of a step and its coherence: `(ΔY/ΔV, γ²)` per bin.
    fn secant(&mut self, dv: &[f64], dy: &[f64]) -> Result<Vec<(C64, f64)>, LabError> {
        let cs = self
            .plan
            .cross_spectra(dv, dy)
            .map_err(LabError::core("iteration secant"))?;
        Ok(cs.h1().into_iter().zip(cs.coherence()).collect())
    }

    fn estimate(&self) -> Estimate {
        let bins = self.plan.bins();
        match &self.pooled {
            None => Estimate {
                t: vec![C64::new(0.0, 0.0); bins],
                coh: vec![0.0; bins],
                noise_psd: vec![0.0; bins],
                segments: 1.0,
            },
            Some(p) => {
                let coh = p.coherence();
                let pairs = self.pairs.max(1) as f64;
                let noise_psd = coh
                    .iter()
                    .zip(&p.gyy)
                    .map(|(c, yy)| (1.0 - c) * yy / pairs)
                    .collect();
                Estimate {
                    t: p.h1(),
                    coh,
                    noise_psd,
                    segments: p.segments.max(1) as f64,
                }
            }
        }
    }
}

/// The model of the drive → measured response a controller gives: the identified
/// model times its inverse (preview included), for the controllers that invert the
/// TVC's generator (whose tracking function is then that product); `None` for the
/// others.
pub struct ModelTracking {
    model: sismo_core::tf::Zpk,
    inverse: sismo_core::inverse::StableInverse,
    /// The identification band the model holds over, Hz.
    pub band: (f64, f64),
}

impl ModelTracking {
    /// For `kind` of `design`.
    pub fn of(design: &Design, kind: ControllerKind) -> Result<Option<ModelTracking>, LabError> {
        if !kind.inverts_generator() {
            return Ok(None);
        }
        let band = (
            design.identification.band_hz[0],
            design.identification.band_hz[1],
        );
        let (model, inverse) = match (kind, &design.precision) {
            (ControllerKind::Precision, Some(p)) if p.friction => {
                let f = design.friction.as_ref().ok_or_else(|| {
                    LabError::Design(
                        "precision compensates friction without a friction identification".into(),
                    )
                })?;
                (
                    f.model.zpk.to_zpk(design.fs, "friction.model")?,
                    f.inverse(&p.inverse, design.fs)?,
                )
            }
            (ControllerKind::Precision, Some(p)) => (design.model()?, design.inverse(&p.inverse)?),
            (ControllerKind::Precision, None) => return Ok(None),
            (k, _) => match k.inverse() {
                Some(i) => (design.model()?, design.inverse(i)?),
                None => return Ok(None),
            },
        };
        Ok(Some(ModelTracking {
            model,
            inverse,
            band,
        }))
    }

    fn at(&self, f: f64) -> C64 {
        let z = self.model.domain.point(f);
        self.model.eval(z) * self.inverse.eval(z)
    }
}

/// What the law knows besides the pooled FRF.
pub struct LawInputs<'a> {
    /// The error to correct (what the sensor must read minus what it read), at
    /// full level.
    pub err: &'a [f64],
    /// Sample rate, Hz.
    pub fs: f64,
    /// The learning band, Hz.
    pub band: (f64, f64),
    /// The design's model of the response, where it has one.
    pub model: Option<&'a ModelTracking>,
    /// The sensor's noise PSD on the Welch grid (the still test), when measured.
    pub sensor_noise_psd: Option<&'a [f64]>,
    /// The last step: the change of motion asked and of response measured.
    pub last_step: Option<(&'a [f64], &'a [f64])>,
    /// The PSD of the error's part that did not repeat from the last run to this
    /// one (what the last step did not predict, halved), on the Welch grid; when
    /// given it stands for `σ²` instead of the incoherent output power.
    pub repeat_noise_psd: Option<&'a [f64]>,
    /// The learning gain G.
    pub gain: f64,
}

/// A correction ready to add to the motion, and what the law expects of it.
#[derive(Debug, Clone)]
pub struct Step {
    /// `IFFT(g·E/T̂)`, m/s² per tick, to add to the motion asked.
    pub correction: Vec<f64>,
    /// Gains per octave and what limited them.
    pub bands: Vec<BandGain>,
    bins: Vec<BinPlan>,
}

/// One Welch bin's plan.
#[derive(Debug, Clone, Copy)]
struct BinPlan {
    f: f64,
    /// The response divided into the error (measured, model or blend).
    t_used: C64,
    gain: f64,
    err_psd: f64,
    /// Repeatable and not repeatable parts of `err_psd`.
    r: f64,
    sigma2: f64,
    limiter: Option<Limiter>,
}

/// Plans every bin of the estimate grid: see the module docs.
fn plan_bins(
    frf: &mut PooledFrf,
    inp: &LawInputs,
    err_psd: &[f64],
    secant: Option<&[(C64, f64)]>,
) -> Vec<BinPlan> {
    let df = frf.df();
    let est = frf.estimate();
    let nd = est.segments;
    let nb = err_psd.len();
    (0..nb)
        .map(|k| {
            let f = k as f64 * df;
            let (bt, bcoh) = (est.t[k], est.coh[k]);
            let gee = err_psd[k];
            let w = band_weight(f, inp.band.0, inp.band.1);
            let none = BinPlan {
                f,
                t_used: C64::new(1.0, 0.0),
                gain: 0.0,
                err_psd: gee,
                r: 0.0,
                sigma2: gee,
                limiter: Some(Limiter::Band),
            };
            if w == 0.0 || k == 0 {
                return none;
            }
            let cm = ((bcoh - 0.6) / 0.2).clamp(0.0, 1.0);
            let eps = if bcoh > 0.0 {
                ((1.0 - bcoh) / (2.0 * nd * bcoh)).sqrt().min(1.0)
            } else {
                1.0
            };
            let (t_used, wm, delta_model) = match inp.model {
                Some(m) if f >= m.band.0 && f <= m.band.1 => {
                    let mf = m.at(f);
                    let spread = if eps < 0.3 && mf.norm() > 0.0 {
                        ((bt - mf).norm() / mf.norm() + eps).min(1.0)
                    } else {
                        0.3
                    };
                    (bt * cm + mf * (1.0 - cm), 1.0, spread)
                }
                _ => (bt, cm, 1.0),
            };
            if t_used.norm() < 0.1 || wm == 0.0 {
                return BinPlan {
                    limiter: Some(Limiter::Coherence),
                    ..none
                };
            }
            let mut delta = cm * eps + (1.0 - cm) * delta_model;
            if let Some(s) = secant
                && let Some(&(hs, cs)) = s.get(k)
                && cs >= 0.5
            {
                delta = delta.max((hs / t_used - 1.0).norm());
            }
            let sigma2 = match inp.repeat_noise_psd.and_then(|p| p.get(k)) {
                Some(&p) => p,
                None => est.noise_psd[k],
            }
            .min(gee);
            let r = (gee - sigma2).max(0.0);
            let g_full = inp.gain * w * wm;
            let (gain, limiter) = if delta >= 1.0 || r <= 0.0 {
                let why = if delta >= 1.0 {
                    Limiter::ModelError
                } else {
                    noise_or_coherence(inp.sensor_noise_psd, k, sigma2)
                };
                (0.0, Some(why))
            } else {
                let a = 1.0 - delta;
                let g = (g_full * a * r / (a * a * r + sigma2)).min(g_full);
                // What held it: the model's uncertainty or the error's noise.
                let noise_only = g_full * r / (r + sigma2);
                let model_only = g_full * a;
                let why = if g >= 0.9 * inp.gain {
                    None
                } else if w * wm < 0.9 {
                    Some(Limiter::Band)
                } else if model_only < noise_only {
                    Some(Limiter::ModelError)
                } else {
                    Some(noise_or_coherence(inp.sensor_noise_psd, k, sigma2))
                };
                (g, why)
            };
            BinPlan {
                f,
                t_used,
                gain,
                err_psd: gee,
                r,
                sigma2,
                limiter,
            }
        })
        .collect()
}

/// The sensor's own noise when the still test explains at least half of the
/// incoherent power, distortion beyond it otherwise.
fn noise_or_coherence(sensor: Option<&[f64]>, k: usize, sigma2: f64) -> Limiter {
    match sensor.and_then(|s| s.get(k)) {
        Some(&s) if s >= 0.5 * sigma2 => Limiter::Noise,
        _ => Limiter::Coherence,
    }
}

/// The octave edges 0, 1, 2, 4 … Hz up to fs/2.
pub fn octave_edges(fs: f64) -> Vec<f64> {
    let nyq = 0.5 * fs;
    let mut oct = vec![0.0];
    let mut edge = 1.0;
    while edge < nyq {
        oct.push(edge);
        edge *= 2.0;
    }
    oct.push(nyq);
    oct
}

fn band_gains(bins: &[BinPlan], fs: f64) -> Vec<BandGain> {
    let edges = octave_edges(fs);
    edges
        .windows(2)
        .map(|e| {
            let inside: Vec<&BinPlan> = bins.iter().filter(|b| b.f >= e[0] && b.f < e[1]).collect();
            let power: f64 = inside.iter().map(|b| b.err_psd).sum();
            let gain = if power > 0.0 {
                inside.iter().map(|b| b.gain * b.err_psd).sum::<f64>() / power
            } else {
                0.0
            };
            // The reason carrying most of the band's error power.
            let mut votes = [0.0f64; 5];
            let order = [
                Limiter::Band,
                Limiter::Coherence,
                Limiter::ModelError,
                Limiter::Limits,
                Limiter::Noise,
            ];
            for b in &inside {
                if let Some(l) = b.limiter {
                    votes[order.iter().position(|o| *o == l).unwrap_or(0)] += b.err_psd;
                }
            }
            let top = (0..5)
                .max_by(|a, b| votes[*a].total_cmp(&votes[*b]))
                .filter(|i| votes[*i] > 0.0)
                .map(|i| order[i]);
            BandGain {
                lo_hz: e[0],
                hi_hz: e[1],
                gain,
                limited_by: top,
            }
        })
        .collect()
}

/// Plans the correction of `inp.err`: see the module docs.
pub fn plan_step(frf: &mut PooledFrf, inp: &LawInputs) -> Result<Step, LabError> {
    let err_psd = frf.psd(inp.err)?;
    let secant = match inp.last_step {
        Some((dv, dy)) => Some(frf.secant(dv, dy)?),
        None => None,
    };
    let bins = plan_bins(frf, inp, &err_psd, secant.as_deref());
    let df = frf.df();
    let nb = bins.len();
    let correction = apply_response(inp.err, inp.fs, |f| {
        if nb < 2 {
            return C64::new(0.0, 0.0);
        }
        let x = (f / df).min((nb - 1) as f64);
        let k = (x.floor() as usize).min(nb - 2);
        let a = x - k as f64;
        let g = bins[k].gain * (1.0 - a) + bins[k + 1].gain * a;
        if g <= 0.0 {
            return C64::new(0.0, 0.0);
        }
        let t = bins[k].t_used * (1.0 - a) + bins[k + 1].t_used * a;
        if t.norm() < 0.1 {
            return C64::new(0.0, 0.0);
        }
        C64::new(g, 0.0) / t
    });
    Ok(Step {
        correction,
        bands: band_gains(&bins, inp.fs),
        bins,
    })
}

impl Step {
    /// The gain planned at `f` Hz (interpolated between the estimate's bins).
    fn gain_at(&self, f: f64, df: f64) -> f64 {
        let nb = self.bins.len();
        if nb < 2 {
            return 0.0;
        }
        let x = (f / df).min((nb - 1) as f64);
        let k = (x.floor() as usize).min(nb - 2);
        let a = x - k as f64;
        self.bins[k].gain * (1.0 - a) + self.bins[k + 1].gain * a
    }

    /// The correction as played with `fit`: its octaves below the cut removed,
    /// the rest scaled.
    pub fn fitted_correction(&self, fit: Fit, fs: f64) -> Vec<f64> {
        if fit == Fit::WHOLE {
            return self.correction.clone();
        }
        apply_response(&self.correction, fs, |f| C64::new(fit.share(f), 0.0))
    }

    /// What the step is expected to remove from the error `err` it was planned
    /// on when played with `fit`: `IFFT(share·g·E)` (the nominal model's
    /// prediction).
    pub fn expected_removal(&self, err: &[f64], fs: f64, fit: Fit) -> Vec<f64> {
        let df = match self.bins.get(1) {
            Some(b) => b.f,
            None => return vec![0.0; err.len()],
        };
        apply_response(err, fs, |f| {
            C64::new(fit.share(f) * self.gain_at(f, df), 0.0)
        })
    }

    /// The next run's error power over this run's when the step is played with
    /// `fit`, for the nominal model: per bin `(1 − s·g)²·R + (1 + s²·g²)·σ²`
    /// where it learns (`s` the fit's share there), the error as it is elsewhere.
    pub fn predicted_power_ratio(&self, fit: Fit) -> Option<f64> {
        let before: f64 = self.bins.iter().map(|b| b.err_psd).sum();
        let after: f64 = self
            .bins
            .iter()
            .map(|b| {
                let g = fit.share(b.f) * b.gain;
                if g > 0.0 {
                    (1.0 - g).powi(2) * b.r + (1.0 + g * g) * b.sigma2
                } else {
                    b.err_psd
                }
            })
            .sum();
        (before > 0.0 && after.is_finite()).then(|| after / before)
    }

    /// The bands' gains when the step is played with `fit` (a band whose gain
    /// it cut by a tenth or more is then limited by the limits).
    pub fn fitted_bands(&self, fit: Fit) -> Vec<BandGain> {
        self.bands
            .iter()
            .map(|b| {
                let share = fit.share(0.5 * (b.lo_hz + b.hi_hz).max(b.lo_hz * 1.5));
                BandGain {
                    gain: b.gain * share,
                    limited_by: if share < 0.9 && b.gain > 0.0 {
                        Some(Limiter::Limits)
                    } else {
                        b.limited_by
                    },
                    ..*b
                }
            })
            .collect()
    }
}

/// How much of a planned step is played, to keep its drive inside the limits:
/// nothing below `low_cut_hz` (raised-cosine edge a quarter of it wide: the
/// long-period part that takes stroke), `scale` of the rest.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fit {
    /// Share of the step played, (0, 1].
    pub scale: f64,
    /// Below this the step is left out, Hz (0: nothing left out).
    pub low_cut_hz: f64,
}

impl Fit {
    /// The whole step.
    pub const WHOLE: Fit = Fit {
        scale: 1.0,
        low_cut_hz: 0.0,
    };

    /// The share of the step played at `f` Hz.
    pub fn share(&self, f: f64) -> f64 {
        if self.low_cut_hz > 0.0 {
            self.scale * band_weight(f, self.low_cut_hz, f64::MAX)
        } else {
            self.scale
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sismo_core::signal::{G, Gaussian, Level, random};

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    fn inputs<'a>(err: &'a [f64], noise: Option<&'a [f64]>) -> LawInputs<'a> {
        LawInputs {
            err,
            fs: 1000.0,
            band: (2.0, 45.0),
            model: None,
            sensor_noise_psd: None,
            last_step: None,
            repeat_noise_psd: noise,
            gain: 1.0,
        }
    }

    #[test]
    fn a_repeatable_error_is_corrected_whole_and_noise_is_left_alone() {
        let fs = 1000.0;
        let u = random(fs, 20.0, 2.0, 45.0, Level::Peak(0.5 * G), 0.5, 1).unwrap();
        let mut g = Gaussian::new(5);
        let noise: Vec<f64> = (0..u.len()).map(|_| 0.05 * g.sample()).collect();
        // The table answers 0.9·u plus noise: the error t − y with t = u.
        let y: Vec<f64> = u.iter().zip(&noise).map(|(u, n)| 0.9 * u + n).collect();
        let mut frf = PooledFrf::new(fs, u.len()).unwrap();
        frf.add(&u, &y).unwrap();
        // A repeatable error (a tenth of the reference): the step asks for the
        // error divided by the response, 0.1·u/0.9, in band.
        let rep: Vec<f64> = u.iter().map(|u| 0.1 * u).collect();
        let step = plan_step(&mut frf, &inputs(&rep, None)).unwrap();
        let want: Vec<f64> = rep.iter().map(|e| e / 0.9).collect();
        let miss: Vec<f64> = step
            .correction
            .iter()
            .zip(&want)
            .map(|(c, w)| c - w)
            .collect();
        assert!(
            rms(&miss) < 0.15 * rms(&want),
            "{} of {}",
            rms(&miss),
            rms(&want)
        );
        let r = step.predicted_power_ratio(Fit::WHOLE).unwrap();
        assert!(r < 0.3, "predicted {r}");
        // An error that is only the noise, known not to repeat: nothing learnt
        // (a full step would double its power), and the prediction says so.
        let psd = frf.psd(&noise).unwrap();
        let step = plan_step(&mut frf, &inputs(&noise, Some(&psd))).unwrap();
        assert!(
            rms(&step.correction) < 0.1 * rms(&noise),
            "{} of {}",
            rms(&step.correction),
            rms(&noise)
        );
        let r = step.predicted_power_ratio(Fit::WHOLE).unwrap();
        assert!((0.9..1.2).contains(&r), "predicted {r}");
        // Playing none of it cannot be predicted worse.
        let none = Fit {
            scale: 1e-9,
            low_cut_hz: 0.0,
        };
        assert!(step.predicted_power_ratio(none).unwrap() <= r + 1e-6);
        for b in step
            .bands
            .iter()
            .filter(|b| b.lo_hz >= 4.0 && b.hi_hz <= 32.0)
        {
            assert_eq!(b.limited_by, Some(Limiter::Coherence), "{b:?}");
        }
    }
}
