//! Ground motions of chosen shapes, made here: what drive iteration (and anything
//! that must work on records the repository does not hold) is tried on.
//!
//! Every record is in g every `dt` seconds, deterministic for its seed, with a
//! peak of 0.3 g (scale it with the reference's level).
//!
//! * [`MotionShape::Stochastic`]: white noise through a Kanai–Tajimi ground filter
//!   (`ẍ + 2ζ_g·ω_g·ẋ + ω_g²·x = −w`, the ground's absolute acceleration
//!   `2ζ_g·ω_g·ẋ + ω_g²·x`) and a Clough–Penzien high-pass (ω_f = ω_g/10,
//!   ζ_f = ζ_g) that keeps its displacement bounded, under a Saragoni–Hart
//!   envelope `(t/t_p)²·e^{2(1 − t/t_p)}` peaking at a quarter of the record.
//! * [`MotionShape::Pulse`]: a near-fault velocity pulse (Mavroeidis &
//!   Papageorgiou 2003, γ = 2, ν = 0: `v(t) = ½·(1 + cos(2πf·τ/γ))·cos(2πf·τ)`
//!   for |τ| ≤ γ/(2f)) on a stochastic background of a third of its peak.
//! * [`MotionShape::Fling`]: one full sine period of acceleration of period
//!   `period_s` (velocity up and back to zero, the ground left displaced by
//!   `A·T²/2π`), on the same background: a record with a large residual
//!   displacement.

use crate::error::{Error, Result};
use crate::noise::Gaussian;

/// The shape of a made ground motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionShape {
    /// Filtered noise under an envelope.
    Stochastic {
        /// Ground filter frequency, Hz (firm soil about 2.5, rock 5).
        ground_hz: f64,
        /// Ground filter damping ratio.
        damping: f64,
    },
    /// A near-fault velocity pulse on a background.
    Pulse {
        /// Pulse period, s.
        period_s: f64,
    },
    /// A fling step (residual displacement) on a background.
    Fling {
        /// Period of the acceleration pulse, s.
        period_s: f64,
    },
}

/// Peak of every made record, g.
pub const PEAK_G: f64 = 0.3;

/// Makes a record of `shape`, `seconds` long every `dt` s, seeded `seed`: values
/// in g, peak [`PEAK_G`]. Refused for a step outside (0, 0.1] s, a length
/// outside [1, 600] s, or shape parameters that are not finite and positive.
pub fn ground_motion(shape: MotionShape, dt: f64, seconds: f64, seed: u64) -> Result<Vec<f64>> {
    if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
        return Err(Error::invalid(
            "dt",
            format!("must be in (0, 0.1] s, got {dt}"),
        ));
    }
    if !(seconds.is_finite() && (1.0..=600.0).contains(&seconds)) {
        return Err(Error::invalid(
            "duration",
            format!("must be in [1, 600] s, got {seconds}"),
        ));
    }
    let n = (seconds / dt).round() as usize;
    let mut a = match shape {
        MotionShape::Stochastic { ground_hz, damping } => {
            positive("ground_hz", ground_hz)?;
            positive("damping", damping)?;
            stochastic(n, dt, ground_hz, damping, seed)
        }
        MotionShape::Pulse { period_s } => {
            positive("period_s", period_s)?;
            let t0 = 0.35 * seconds;
            let f = 1.0 / period_s;
            let gamma = 2.0;
            let w = 2.0 * std::f64::consts::PI * f;
            // dv/dt of the pulse, analytic.
            let pulse: Vec<f64> = (0..n)
                .map(|k| {
                    let tau = k as f64 * dt - t0;
                    if tau.abs() > gamma / (2.0 * f) {
                        return 0.0;
                    }
                    let env = 0.5 * (1.0 + (w * tau / gamma).cos());
                    let denv = -0.5 * (w / gamma) * (w * tau / gamma).sin();
                    denv * (w * tau).cos() - env * w * (w * tau).sin()
                })
                .collect();
            with_background(pulse, n, dt, seed)
        }
        MotionShape::Fling { period_s } => {
            positive("period_s", period_s)?;
            let t0 = 0.3 * seconds;
            let w = 2.0 * std::f64::consts::PI / period_s;
            let step: Vec<f64> = (0..n)
                .map(|k| {
                    let tau = k as f64 * dt - t0;
                    if (0.0..period_s).contains(&tau) {
                        (w * tau).sin()
                    } else {
                        0.0
                    }
                })
                .collect();
            with_background(step, n, dt, seed)
        }
    };
    let peak = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(peak.is_finite() && peak > 0.0) {
        return Err(Error::invalid("ground motion", "came out empty"));
    }
    a.iter_mut().for_each(|v| *v *= PEAK_G / peak);
    Ok(a)
}

fn positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(name, format!("must be positive, got {v}")))
    }
}

/// A main pulse plus a stochastic background of a third of its peak.
fn with_background(main: Vec<f64>, n: usize, dt: f64, seed: u64) -> Vec<f64> {
    let bg = stochastic(n, dt, 4.0, 0.6, seed);
    let pm = main.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let pb = bg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let s = if pb > 0.0 { pm / (3.0 * pb) } else { 0.0 };
    main.iter().zip(&bg).map(|(m, b)| m + s * b).collect()
}

/// Kanai–Tajimi and Clough–Penzien filtered white noise under a Saragoni–Hart
/// envelope, integrated with ten semi-implicit Euler substeps per sample.
fn stochastic(n: usize, dt: f64, ground_hz: f64, zeta: f64, seed: u64) -> Vec<f64> {
    let mut g = Gaussian::new(seed);
    let wg = 2.0 * std::f64::consts::PI * ground_hz;
    let wf = 0.1 * wg;
    let sub = 10;
    let h = dt / sub as f64;
    let (mut x, mut v, mut xf, mut vf) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let tp = 0.25 * n as f64 * dt;
    (0..n)
        .map(|k| {
            let w = g.sample() / h.sqrt();
            let mut out = 0.0;
            for _ in 0..sub {
                let acc = -w - 2.0 * zeta * wg * v - wg * wg * x;
                v += h * acc;
                x += h * v;
                let ag = 2.0 * zeta * wg * v + wg * wg * x;
                // High-pass: the displacement-like filter driven by the ground.
                let accf = ag - 2.0 * zeta * wf * vf - wf * wf * xf;
                vf += h * accf;
                xf += h * vf;
                out = accf;
            }
            let t = k as f64 * dt / tp;
            out * t * t * (2.0 * (1.0 - t)).exp()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn made_records_have_their_peak_their_length_and_their_seed() {
        for shape in [
            MotionShape::Stochastic {
                ground_hz: 2.5,
                damping: 0.6,
            },
            MotionShape::Pulse { period_s: 1.5 },
            MotionShape::Fling { period_s: 2.0 },
        ] {
            let a = ground_motion(shape, 0.01, 20.0, 3).unwrap();
            assert_eq!(a.len(), 2000);
            let peak = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!((peak - PEAK_G).abs() < 1e-12, "{shape:?}: {peak}");
            assert_eq!(a, ground_motion(shape, 0.01, 20.0, 3).unwrap());
            assert_ne!(a, ground_motion(shape, 0.01, 20.0, 4).unwrap());
        }
    }

    #[test]
    fn a_fling_leaves_the_ground_displaced_and_a_pulse_does_not() {
        let disp = |a: &[f64], dt: f64| {
            let (mut v, mut d) = (0.0, 0.0);
            for x in a {
                v += x * dt;
                d += v * dt;
            }
            (v, d)
        };
        let dt = 0.005;
        let f = ground_motion(MotionShape::Fling { period_s: 2.0 }, dt, 20.0, 1).unwrap();
        let p = ground_motion(MotionShape::Pulse { period_s: 2.0 }, dt, 20.0, 1).unwrap();
        let (_, df) = disp(&f, dt);
        let (vp, _) = disp(&p, dt);
        // The fling's pulse alone: A·T²/(2π) at its peak A = 0.3 g … less the
        // background's share.
        assert!(
            df.abs() > 0.5 * 0.3 * 4.0 / (2.0 * std::f64::consts::PI),
            "{df}"
        );
        assert!(vp.abs() < 0.05, "{vp}");
    }

    #[test]
    fn the_ground_filter_puts_the_energy_near_its_frequency() {
        let a = ground_motion(
            MotionShape::Stochastic {
                ground_hz: 5.0,
                damping: 0.4,
            },
            0.005,
            60.0,
            9,
        )
        .unwrap();
        // The PSD's peak lies near the ground filter's frequency.
        let mut plan =
            crate::spectral::WelchPlan::new(crate::spectral::WelchConfig::new(200.0, 1024))
                .unwrap();
        let p = plan.psd(&a).unwrap();
        let df = 200.0 / 1024.0;
        let k = (1..p.len()).max_by(|i, j| p[*i].total_cmp(&p[*j])).unwrap();
        let f = k as f64 * df;
        assert!((3.5..6.5).contains(&f), "{f} Hz");
    }

    #[test]
    fn bad_settings_are_refused() {
        let s = MotionShape::Pulse { period_s: 1.0 };
        assert!(ground_motion(s, 0.0, 10.0, 1).is_err());
        assert!(ground_motion(s, 0.01, 0.5, 1).is_err());
        assert!(ground_motion(MotionShape::Pulse { period_s: -1.0 }, 0.01, 10.0, 1).is_err());
    }
}
