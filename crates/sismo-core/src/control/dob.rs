//! Inverse-model disturbance observer with the inverse's delay modelled.
//!
//! The paper's Fig. 3 and eq. 16–24, with the delay the causal inverse cannot undo:
//!
//! ```text
//! d̂ = Q(z) · [F(z)·y − z^{-q}·u],     u = u_ff − d̂,     y = P'·(u + d_in) + d_out
//! ```
//!
//! * `F` is the causal part of a stable inverse of the nominal model `P_n`, so that
//!   `F·P'_n ≈ z^{-q}`; `P' = z^{-io}·P` is the plant as the loop sees it, including
//!   the `io` samples of computation delay between reading `y` and applying `u`.
//! * `q` = the inverse's preview + the rounded low-frequency delay of its tracking
//!   function + `io` (3 + 1 for ZMETC of eq. 25 with one sample of computation delay).
//! * With `M = F·P' − z^{-q}` and `den = 1 + Q·M`:
//!   `y/u_ff = P'/den`, `y/d_in = P'(1 − z^{-q}Q)/den`, `y/d_out = (1 − z^{-q}Q)/den`,
//!   `y/n = −P'·Q·F/den` (eq. 16–18 when `q = 0`, `io = 0`).
//! * Robust stability: with `P = P_n(1 + Δ)` and a matched delay, `M = z^{-q}Δ`
//!   (up to the nominal mismatch), and the small-gain test is the paper's eq. 24,
//!   `‖Q·Δ‖∞ < 1`. In general the exact SISO small-gain condition on the mismatch is
//!   `|Δ|·|Q·F·P'_n| / |1 + Q·M_n| < 1`, `M_n = F·P'_n − z^{-q}`; both are reported.
//! * `Q` is eq. 23, `1/(s²/ωb² + 2ξb·s/ωb + 1)`, discretised by Tustin prewarped at
//!   `f_b`. A low-pass Q has `Q(1) = 1`; when the true plant has no DC gain (an
//!   acceleration loop), `1 + Q(1)(F(1)·0 − 1) = 0` puts a closed-loop pole at z = 1
//!   and the table drifts. The band-pass option multiplies Q by `s/(s + ω_hp)`, so
//!   `Q(1) = 0` and that pole is gone.

use crate::filter::{DelayLine, SosCoeffs, SosFilter};
use crate::inverse::CausalInverse;
use crate::inverse::StableInverse;
use crate::tf::{Discretisation, Domain, Zpk, c2d_zpk};
use crate::{C64, Error, Result};
use std::f64::consts::PI;

/// The observer's filter Q. In files: `{"kind": "low-pass" | "band-pass", "fb_hz",
/// "xi"[, "hp_hz"]}`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum QFilter {
    /// Paper eq. 23: 2nd-order low-pass, bandwidth `fb_hz`, damping `xi`.
    LowPass {
        /// Bandwidth f_b, Hz.
        fb_hz: f64,
        /// Damping ξ_b.
        xi: f64,
    },
    /// Eq. 23 times a first-order high-pass `s/(s + 2π·hp_hz)`: no DC path.
    BandPass {
        /// Bandwidth f_b, Hz.
        fb_hz: f64,
        /// Damping ξ_b.
        xi: f64,
        /// High-pass corner, Hz (below the test band).
        hp_hz: f64,
    },
}

impl QFilter {
    /// The bandwidth f_b.
    pub fn fb_hz(&self) -> f64 {
        match self {
            QFilter::LowPass { fb_hz, .. } | QFilter::BandPass { fb_hz, .. } => *fb_hz,
        }
    }

    /// The same shape with another bandwidth.
    pub fn with_fb(&self, fb: f64) -> QFilter {
        match *self {
            QFilter::LowPass { xi, .. } => QFilter::LowPass { fb_hz: fb, xi },
            QFilter::BandPass { xi, hp_hz, .. } => QFilter::BandPass {
                fb_hz: fb,
                xi,
                hp_hz,
            },
        }
    }

    /// Discrete Q at `fs` Hz (Tustin prewarped at f_b).
    pub fn design(&self, fs: f64) -> Result<Zpk> {
        let nyq = fs / 2.0;
        let (fb, xi, hp) = match *self {
            QFilter::LowPass { fb_hz, xi } => (fb_hz, xi, None),
            QFilter::BandPass { fb_hz, xi, hp_hz } => (fb_hz, xi, Some(hp_hz)),
        };
        if !(fb.is_finite() && fb > 0.0 && fb < nyq) {
            return Err(Error::invalid(
                "fb",
                format!("the Q bandwidth must lie in (0, {nyq}) Hz, got {fb}"),
            ));
        }
        if !(xi.is_finite() && xi > 0.0 && xi <= 5.0) {
            return Err(Error::invalid(
                "xi",
                format!("the Q damping must lie in (0, 5], got {xi} (0.7 is usual)"),
            ));
        }
        let wb = 2.0 * PI * fb;
        let disc = xi * xi - 1.0;
        let mut poles = if disc < 0.0 {
            let wd = wb * (-disc).sqrt();
            vec![C64::new(-xi * wb, wd), C64::new(-xi * wb, -wd)]
        } else {
            let s = disc.sqrt();
            vec![C64::new(-wb * (xi - s), 0.0), C64::new(-wb * (xi + s), 0.0)]
        };
        let mut zeros = Vec::new();
        let gain = wb * wb;
        if let Some(h) = hp {
            if !(h.is_finite() && h > 0.0 && h < fb) {
                return Err(Error::invalid(
                    "band-pass",
                    format!("the high-pass corner must lie in (0, f_b = {fb}) Hz, got {h}"),
                ));
            }
            zeros.push(C64::new(0.0, 0.0));
            poles.push(C64::new(-2.0 * PI * h, 0.0));
        }
        let qc = Zpk::new(zeros, poles, gain, Domain::Continuous)?;
        c2d_zpk(
            &qc,
            fs,
            Discretisation::Tustin {
                prewarp_hz: Some(fb),
            },
        )
    }
}

/// How to build the observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DobConfig {
    /// The filter Q.
    pub q: QFilter,
    /// Samples between reading y and applying u that the model does not contain.
    pub io_delay: usize,
    /// Override of the delay q on u (None: preview + rounded tracking delay + io).
    pub q_delay: Option<usize>,
}

/// A designed observer: Q, F, q and the nominal loop analysis.
#[derive(Debug, Clone)]
pub struct DobDesign {
    /// Discrete Q.
    pub q: Zpk,
    /// The inverse whose causal part is F.
    pub inverse: StableInverse,
    /// The nominal model P_n (without the io delay).
    pub model: Zpk,
    /// Computation delay in samples.
    pub io_delay: usize,
    /// Delay q on u.
    pub q_delay: usize,
    /// The configuration used.
    pub config: DobConfig,
}

/// Closed-loop responses at one frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopResponses {
    /// y / u_ff.
    pub from_feedforward: C64,
    /// y / d at the plant input.
    pub from_input_disturbance: C64,
    /// y / d at the output.
    pub from_output_disturbance: C64,
    /// y / measurement noise.
    pub from_noise: C64,
}

/// Robust-stability figures against a measured FRF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustReport {
    /// The paper's eq. 24 value `max |Q·Δ|`.
    pub paper_norm: f64,
    /// Where it peaks, Hz.
    pub paper_at_hz: f64,
    /// `max |Δ|·|Q·F·P'_n| / |1 + Q·M_n|` (the exact small-gain test; < 1 passes).
    pub small_gain: f64,
    /// Where it peaks, Hz.
    pub small_gain_at_hz: f64,
    /// True when the nominal loop is stable and `small_gain < 1`.
    pub passes: bool,
}

impl DobDesign {
    /// Designs the observer around `model` with the inverse `inverse`.
    pub fn new(model: &Zpk, inverse: &StableInverse, config: DobConfig) -> Result<Self> {
        let fs = model.domain.fs().ok_or_else(|| {
            Error::invalid(
                "model",
                "is continuous; the observer needs a discrete model",
            )
        })?;
        if (inverse.fs() - fs).abs() > 1e-9 * fs {
            return Err(Error::invalid(
                "inverse",
                format!(
                    "is at {} Hz but the model is at {fs} Hz: design both at one sample rate",
                    inverse.fs()
                ),
            ));
        }
        let q = config.q.design(fs)?;
        let tau = inverse.low_frequency_delay(model);
        let auto_q = inverse.preview as isize + tau.round() as isize + config.io_delay as isize;
        let q_delay = match config.q_delay {
            Some(v) => v,
            None => auto_q.max(0) as usize,
        };
        if q_delay == 0 {
            return Err(Error::invalid(
                "q",
                "a delay of 0 samples on u makes the observer an algebraic loop (Q passes u \
                 straight back); use q ≥ 1 — the inverse's delay plus the computation delay",
            ));
        }
        Ok(DobDesign {
            q,
            inverse: inverse.clone(),
            model: model.clone(),
            io_delay: config.io_delay,
            q_delay,
            config,
        })
    }

    /// Sample rate, Hz.
    pub fn fs(&self) -> f64 {
        self.model.domain.fs().unwrap_or(1.0)
    }

    fn z_at(&self, f: f64) -> C64 {
        self.model.domain.point(f)
    }

    /// `P'_n(z) = z^{-io}·P_n(z)`.
    pub fn nominal_loop_plant(&self, z: C64) -> C64 {
        self.model.eval(z) * z.powi(-(self.io_delay as i32))
    }

    /// Nominal mismatch `M_n = F·P'_n − z^{-q}`.
    pub fn nominal_mismatch(&self, z: C64) -> C64 {
        self.inverse.eval_causal(z) * self.nominal_loop_plant(z) - z.powi(-(self.q_delay as i32))
    }

    /// Loop responses at `z` for an actual plant value `p` (same definition as the
    /// model: without the io delay).
    pub fn responses_at(&self, z: C64, p: C64) -> LoopResponses {
        let pl = p * z.powi(-(self.io_delay as i32));
        let f = self.inverse.eval_causal(z);
        let q = self.q.eval(z);
        let zq = z.powi(-(self.q_delay as i32));
        let den = 1.0 + q * (f * pl - zq);
        let s = 1.0 - zq * q;
        LoopResponses {
            from_feedforward: pl / den,
            from_input_disturbance: pl * s / den,
            from_output_disturbance: s / den,
            from_noise: -pl * q * f / den,
        }
    }

    /// Nominal responses (actual plant = model) at a frequency in Hz.
    pub fn nominal_responses(&self, f_hz: f64) -> LoopResponses {
        let z = self.z_at(f_hz);
        self.responses_at(z, self.model.eval(z))
    }

    /// The return difference `1 + Q·M_n` of the nominal loop at `z`.
    pub fn return_difference(&self, z: C64) -> C64 {
        1.0 + self.q.eval(z) * self.nominal_mismatch(z)
    }

    /// Nominal stability by the argument principle: Q, F and P' are stable, so the
    /// loop `1 + Q·M_n` is stable exactly when its plot over the unit circle winds
    /// zero times round the origin (and never touches it). Evaluated on the factored
    /// forms — expanded characteristic polynomials of this degree lose the roots
    /// near z = 1. Returns the winding number and min |1 + Q·M_n| with its frequency.
    pub fn nominal_loop(&self) -> (i64, f64, f64) {
        let fs = self.fs();
        let n = 20_000;
        let mut total = 0.0;
        let mut prev = self.return_difference(C64::new(1.0, 0.0));
        let mut min = (prev.norm(), 0.0);
        for k in 1..=n {
            let f = 0.5 * fs * k as f64 / n as f64;
            let v = self.return_difference(self.z_at(f));
            if v.norm() < min.0 {
                min = (v.norm(), f);
            }
            let mut d = (v / prev).arg();
            if !d.is_finite() {
                d = 0.0;
            }
            total += d;
            prev = v;
        }
        // Conjugate symmetry: the lower half adds the same phase change.
        let winding = (2.0 * total / (2.0 * PI)).round() as i64;
        (winding, min.0, min.1)
    }

    /// True if the nominal loop is stable with some margin from the origin.
    pub fn nominally_stable(&self) -> bool {
        let (w, m, _) = self.nominal_loop();
        w == 0 && m > 1e-6
    }

    /// Robust stability against a measured FRF of the actual plant (same definition
    /// as the model). Bins outside (0, Nyquist) are ignored.
    pub fn robust_stability(&self, freqs_hz: &[f64], measured: &[C64]) -> Result<RobustReport> {
        if freqs_hz.len() != measured.len() || freqs_hz.is_empty() {
            return Err(Error::invalid(
                "frf",
                format!(
                    "needs as many response values as frequencies (got {} and {})",
                    measured.len(),
                    freqs_hz.len()
                ),
            ));
        }
        let nyq = self.fs() / 2.0;
        let mut rep = RobustReport {
            paper_norm: 0.0,
            paper_at_hz: 0.0,
            small_gain: 0.0,
            small_gain_at_hz: 0.0,
            passes: false,
        };
        let mut used = 0;
        for (k, (&f, &h)) in freqs_hz.iter().zip(measured).enumerate() {
            if !(f > 0.0 && f < nyq) {
                continue;
            }
            if !(h.re.is_finite() && h.im.is_finite()) {
                return Err(Error::NonFinite {
                    what: "measured FRF",
                    index: k,
                });
            }
            let z = self.z_at(f);
            let pn = self.model.eval(z);
            let delta = (h / pn - 1.0).norm();
            let q = self.q.eval(z);
            let a = (q * delta).norm();
            if a > rep.paper_norm {
                rep.paper_norm = a;
                rep.paper_at_hz = f;
            }
            let fpn = self.inverse.eval_causal(z) * self.nominal_loop_plant(z);
            let b = delta * (q * fpn).norm() / (1.0 + q * self.nominal_mismatch(z)).norm();
            if b > rep.small_gain {
                rep.small_gain = b;
                rep.small_gain_at_hz = f;
            }
            used += 1;
        }
        if used == 0 {
            return Err(Error::invalid(
                "frf",
                "has no frequency strictly between 0 and Nyquist",
            ));
        }
        rep.passes = self.nominally_stable() && rep.small_gain < 1.0;
        Ok(rep)
    }

    /// The largest f_b (same Q shape) whose design passes the robust test against
    /// the measured FRF, searched between 0.2 Hz and the current f_b; `None` if even
    /// the lowest fails.
    pub fn largest_passing_fb(&self, freqs_hz: &[f64], measured: &[C64]) -> Result<Option<f64>> {
        let passes = |fb: f64| -> Result<bool> {
            let cfg = DobConfig {
                q: self.config.q.with_fb(fb),
                q_delay: Some(self.q_delay),
                ..self.config
            };
            match DobDesign::new(&self.model, &self.inverse, cfg) {
                Ok(d) => Ok(d.robust_stability(freqs_hz, measured)?.passes),
                Err(_) => Ok(false),
            }
        };
        let lo = match self.config.q {
            QFilter::BandPass { hp_hz, .. } => (hp_hz * 1.05).max(0.2),
            QFilter::LowPass { .. } => 0.2,
        };
        let hi = self.config.q.fb_hz();
        if hi <= lo {
            return Ok(None);
        }
        // Log grid from lo to hi, then bisection between the last pass and the next fail.
        let n = 24;
        let mut last_pass: Option<f64> = None;
        let mut first_fail_after: Option<f64> = None;
        for k in 0..=n {
            let fb = lo * (hi / lo).powf(k as f64 / n as f64);
            if passes(fb)? {
                last_pass = Some(fb);
                first_fail_after = None;
            } else if last_pass.is_some() && first_fail_after.is_none() {
                first_fail_after = Some(fb);
            }
        }
        let (Some(mut a), Some(mut b)) = (last_pass, first_fail_after) else {
            return Ok(last_pass);
        };
        for _ in 0..16 {
            let m = 0.5 * (a + b);
            if passes(m)? {
                a = m;
            } else {
                b = m;
            }
        }
        Ok(Some(a))
    }
}

/// The part of the observer after F: Q, the delay on u, the estimate and the
/// bad-input count.
#[derive(Debug, Clone)]
pub(crate) struct ObserverCore {
    q: SosCoeffs,
    q_state: SosFilter,
    u_delay: DelayLine,
    d_hat: f64,
    bad_inputs: u64,
}

impl ObserverCore {
    pub(crate) fn new(design: &DobDesign) -> Result<Self> {
        if design.q_delay == 0 {
            return Err(Error::invalid("q", "must be at least 1 sample"));
        }
        let q = SosCoeffs::new(&design.q.to_sos()?)?;
        Ok(ObserverCore {
            q_state: SosFilter::new(&q),
            q,
            u_delay: DelayLine::new(design.q_delay),
            d_hat: 0.0,
            bad_inputs: 0,
        })
    }

    /// `u = u_ff − Q·(F·y − u[k−q])` given `fy = F·y`.
    #[inline]
    pub(crate) fn update(&mut self, u_ff: f64, fy: f64) -> f64 {
        let u_old = self.u_delay.peek().unwrap_or(0.0);
        self.d_hat = self.q_state.step(&self.q, fy - u_old);
        let u = u_ff - self.d_hat;
        self.u_delay.step(u);
        u
    }

    /// A tick with a non-finite input: the estimate is frozen and the tick counted.
    #[inline]
    pub(crate) fn hold(&mut self, u_ff: f64) -> f64 {
        self.bad_inputs += 1;
        let u = if u_ff.is_finite() {
            u_ff - self.d_hat
        } else {
            0.0
        };
        self.u_delay.step(u);
        u
    }

    pub(crate) fn estimate(&self) -> f64 {
        self.d_hat
    }

    pub(crate) fn bad_inputs(&self) -> u64 {
        self.bad_inputs
    }

    pub(crate) fn reset(&mut self) {
        self.q_state.reset();
        self.u_delay.reset();
        self.d_hat = 0.0;
        self.bad_inputs = 0;
    }
}

/// The observer's per-tick state.
///
/// `step(u_ff, y)` reads the measurement of this tick and returns the command to
/// apply; it allocates nothing. A non-finite measurement or feedforward value
/// freezes the estimate for that tick (counted in [`DisturbanceObserver::bad_inputs`])
/// instead of poisoning the filters, so that the safety layer can act on the cause.
#[derive(Debug, Clone)]
pub struct DisturbanceObserver {
    f: CausalInverse,
    core: ObserverCore,
}

impl DisturbanceObserver {
    /// Prepares the filters of a design.
    pub fn new(design: &DobDesign) -> Result<Self> {
        Ok(DisturbanceObserver {
            f: CausalInverse::new(&design.inverse)?,
            core: ObserverCore::new(design)?,
        })
    }

    /// One tick: `u = u_ff − Q·(F·y − u[k−q])`. Allocation-free, never panics.
    #[inline]
    pub fn step(&mut self, u_ff: f64, y: f64) -> f64 {
        if !(y.is_finite() && u_ff.is_finite()) {
            return self.core.hold(u_ff);
        }
        let fy = self.f.step(y);
        self.core.update(u_ff, fy)
    }

    /// The latest disturbance estimate d̂.
    pub fn estimate(&self) -> f64 {
        self.core.estimate()
    }

    /// Ticks whose input was not finite.
    pub fn bad_inputs(&self) -> u64 {
        self.core.bad_inputs()
    }

    /// Clears every state.
    pub fn reset(&mut self) {
        self.f.reset();
        self.core.reset();
    }
}
