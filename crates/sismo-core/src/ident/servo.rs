//! The servo-hydraulic table's small-signal model fitted to measured responses per
//! unit valve command — what a rig's TVC is tuned on when its physics is unknown
//! (see `sismo_lab::tuning`).
//!
//! Frequencies in Hz; the fit minimises `Σ |ln(P_model/P_measured)|²` (log-magnitude
//! and wrapped phase) by Nelder–Mead on `ln Kv, ln ωh, ln ξh, τ`.

use crate::{C64, Error, Result};
use std::f64::consts::PI;

/// The servo-hydraulic table per unit valve command, as fitted:
/// `Kv/(s²/ωh² + 2ξh·s/ωh + 1)` in velocity, with a pure delay `tau` on the
/// acceleration channel and `tau_x` on the displacement channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoPlant {
    /// Velocity gain Kv, m/s per unit command.
    pub kv: f64,
    /// Oil-column natural frequency ωh, rad/s.
    pub wh: f64,
    /// Oil-column damping ξh.
    pub xi: f64,
    /// Delay of the acceleration channel, s.
    pub tau: f64,
    /// Delay of the displacement channel, s.
    pub tau_x: f64,
}

impl ServoPlant {
    fn core(&self, f: f64) -> C64 {
        let s = C64::new(0.0, 2.0 * PI * f);
        self.kv / (s * s / (self.wh * self.wh) + 2.0 * self.xi * s / self.wh + 1.0)
    }
    /// Acceleration per unit command at `f` Hz: `Kv·s·e^{−s·tau}/(…)`.
    pub fn accel(&self, f: f64) -> C64 {
        let s = C64::new(0.0, 2.0 * PI * f);
        self.core(f) * s * (-s * self.tau).exp()
    }
    /// Displacement per unit command at `f` Hz with the delay `tau`:
    /// `Kv·e^{−s·tau}/(s·(…))`.
    pub fn disp(&self, f: f64, tau: f64) -> C64 {
        let s = C64::new(0.0, 2.0 * PI * f);
        self.core(f) / s * (-s * tau).exp()
    }
}

fn log_error(model: C64, meas: C64) -> f64 {
    let r = (model / meas).ln();
    // Phase difference wrapped to (−π, π]: r.im already is, from the principal log.
    r.re * r.re + r.im * r.im
}

/// Nelder–Mead on `f` from `x0` with initial steps `step`.
fn nelder_mead(f: &dyn Fn(&[f64]) -> f64, x0: &[f64], step: &[f64], iters: usize) -> Vec<f64> {
    let n = x0.len();
    let mut pts: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut p = x0.to_vec();
        p[i] += step[i];
        pts.push(p);
    }
    let mut vals: Vec<f64> = pts.iter().map(|p| f(p)).collect();
    for _ in 0..iters {
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        pts = idx.iter().map(|&i| pts[i].clone()).collect();
        vals = idx.iter().map(|&i| vals[i]).collect();
        let centroid: Vec<f64> = (0..n)
            .map(|j| pts[..n].iter().map(|p| p[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (pts[n][j] - centroid[j]))
                .collect()
        };
        let xr = along(-1.0);
        let fr = f(&xr);
        if fr < vals[0] {
            let xe = along(-2.0);
            let fe = f(&xe);
            if fe < fr {
                pts[n] = xe;
                vals[n] = fe;
            } else {
                pts[n] = xr;
                vals[n] = fr;
            }
        } else if fr < vals[n - 1] {
            pts[n] = xr;
            vals[n] = fr;
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            if fc < vals[n] {
                pts[n] = xc;
                vals[n] = fc;
            } else {
                for i in 1..=n {
                    pts[i] = (0..n)
                        .map(|j| pts[0][j] + 0.5 * (pts[i][j] - pts[0][j]))
                        .collect();
                    vals[i] = f(&pts[i]);
                }
            }
        }
    }
    let best = (0..=n)
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    pts[best].clone()
}

/// Fits a [`ServoPlant`] to measured responses per unit command (frequencies in Hz,
/// acceleration, displacement, coherence) over the bins in `band` with coherence
/// ≥ 0.6: log-magnitude and phase, Nelder–Mead from ωh at the peak of |P_a/s| and
/// Kv at its low-frequency level; then the displacement channel's delay alone.
/// Returns the plant and the RMS relative error of the acceleration fit.
pub fn fit_servo_plant(
    freqs: &[f64],
    pa: &[C64],
    px: &[C64],
    coh: &[f64],
    band: (f64, f64),
) -> Result<(ServoPlant, f64)> {
    let bins: Vec<usize> = (0..freqs.len())
        .filter(|&k| {
            freqs[k] >= band.0
                && freqs[k] <= band.1
                && coh[k] >= 0.6
                && pa[k].norm() > 0.0
                && px[k].norm() > 0.0
                && pa[k].is_finite()
                && px[k].is_finite()
        })
        .collect();
    if bins.len() < 10 {
        return Err(Error::TooShort {
            what: "usable FRF bins (coherence ≥ 0.6 in the band)",
            needed: 10,
            got: bins.len(),
            hint: format!(
                "; between {:.0} and {:.0} Hz: raise the excitation or check the sensors",
                band.0, band.1
            ),
        });
    }
    // Start: ωh at the peak of |P_a/s| (= |Kv·H|), Kv from its low-frequency level.
    let core: Vec<(f64, f64)> = bins
        .iter()
        .map(|&k| {
            (
                freqs[k],
                (pa[k] / C64::new(0.0, 2.0 * PI * freqs[k])).norm(),
            )
        })
        .collect();
    let (fpk, _) = core
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((30.0, 1.0));
    let mut low: Vec<f64> = core
        .iter()
        .filter(|(f, _)| *f <= 0.3 * fpk)
        .map(|(_, v)| *v)
        .collect();
    if low.is_empty() {
        low.push(core[0].1);
    }
    low.sort_by(f64::total_cmp);
    let kv0 = low[low.len() / 2];
    let cost_a = |x: &[f64]| -> f64 {
        let p = ServoPlant {
            kv: x[0].exp(),
            wh: x[1].exp(),
            xi: x[2].exp(),
            tau: x[3],
            tau_x: 0.0,
        };
        bins.iter()
            .map(|&k| log_error(p.accel(freqs[k]), pa[k]))
            .sum::<f64>()
    };
    let x0 = [kv0.ln(), (2.0 * PI * fpk).ln(), 0.2f64.ln(), 2e-3];
    let mut x = nelder_mead(&cost_a, &x0, &[0.2, 0.2, 0.5, 1e-3], 600);
    x = nelder_mead(&cost_a, &x, &[0.05, 0.05, 0.2, 2e-4], 600);
    let mut p = ServoPlant {
        kv: x[0].exp(),
        wh: x[1].exp(),
        xi: x[2].exp(),
        tau: x[3],
        tau_x: 0.0,
    };
    let cost_x = |t: &[f64]| -> f64 {
        bins.iter()
            .map(|&k| log_error(p.disp(freqs[k], t[0]), px[k]))
            .sum::<f64>()
    };
    let tx = nelder_mead(&cost_x, &[p.tau], &[1e-3], 200);
    p.tau_x = tx[0];
    let rel: f64 = (bins
        .iter()
        .map(|&k| ((p.accel(freqs[k]) - pa[k]) / pa[k]).norm_sqr())
        .sum::<f64>()
        / bins.len() as f64)
        .sqrt();
    let plausible = p.kv.is_finite()
        && p.kv > 0.0
        && p.wh.is_finite()
        && p.wh > 0.0
        && p.xi.is_finite()
        && p.xi > 0.0
        && p.tau.is_finite()
        && p.tau_x.is_finite();
    if !plausible {
        return Err(Error::NoConvergence {
            what: "servo plant fit",
            reason: "the fit did not end at a physical model (Kv, ωh, ξh > 0, finite delays)"
                .into(),
        });
    }
    Ok((p, rel))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_plant_from_its_exact_responses() {
        let truth = ServoPlant {
            kv: 0.6,
            wh: 2.0 * PI * 31.0,
            xi: 0.07,
            tau: 3.1e-3,
            tau_x: 4.2e-3,
        };
        let freqs: Vec<f64> = (1..=300).map(|k| 0.5 * k as f64).collect();
        let pa: Vec<C64> = freqs.iter().map(|&f| truth.accel(f)).collect();
        let px: Vec<C64> = freqs.iter().map(|&f| truth.disp(f, truth.tau_x)).collect();
        let coh = vec![1.0; freqs.len()];
        let (p, rel) = fit_servo_plant(&freqs, &pa, &px, &coh, (1.0, 120.0)).unwrap();
        assert!(rel < 1e-3, "relative error {rel}");
        for (got, want, what) in [
            (p.kv, truth.kv, "kv"),
            (p.wh, truth.wh, "wh"),
            (p.xi, truth.xi, "xi"),
            (p.tau, truth.tau, "tau"),
            (p.tau_x, truth.tau_x, "tau_x"),
        ] {
            assert!((got - want).abs() < 1e-3 * want, "{what}: {got} vs {want}");
        }
    }

    #[test]
    fn too_few_coherent_bins_are_refused() {
        let f = [10.0, 20.0, 30.0];
        let h = [C64::new(1.0, 0.0); 3];
        let e = fit_servo_plant(&f, &h, &h, &[1.0; 3], (1.0, 100.0)).unwrap_err();
        assert!(e.to_string().contains("usable FRF bins"), "{e}");
    }
}
