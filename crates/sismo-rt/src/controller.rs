//! The controllers every path runs: one interface for the offline lock-step run, the
//! real-time loop on the twin and the real-time loop over UDP on a rig.
//!
//! A controller is built once from a design (see `sismo-lab`) and a reference known
//! in advance, then stepped once per tick. Its `step` reads this tick's measurement
//! and returns the valve command; it allocates nothing and never panics (bad numbers
//! give a zero or held command and are left to the safety supervisor).
//!
//! **Time base.** A feedforward inverse needs `lead()` samples of the reference
//! ahead (its preview). The run therefore starts `lead()` ticks before the
//! reference's time 0 (pre-actuation): at tick `k` the inverse is fed reference
//! sample `k`, and the motion it asks for belongs to reference sample `k − lead()`,
//! which the tick reports as [`Tick::reference`]. A run lasts
//! `lead() + reference.len()` ticks. This is causal in the measurements — only the
//! reference, which is a file, is read ahead.
//!
//! **Feedforward known in advance.** The reference is a file, so whatever the
//! controller does to it alone — a feedforward inverse, precision's friction
//! correction — is computed once, when the controller is built, into a [`Drive`]:
//! the acceleration reference the TVC would be fed with no observer, one value per
//! tick. The tick then only reads it, and runs what depends on the measurement (an
//! observer) and the TVC law. Past the run's end (a ramp-down after the last tick)
//! the inverse goes on from its state there, fed zeros, as it would online.
//!
//! **Reference scale.** `set_reference_scale` multiplies the drive from the next
//! tick on (the feedforward's output, not its input): the supervisor's soft start
//! ramps it from 0 to 1, and its controlled abort ramps it back to 0 while the loop
//! stays closed. At a constant scale the two are the same; on a ramp, scaling the
//! output spares the inverse the ramp's corners, which it would amplify as it
//! amplifies any high frequency. Every implementor honours it (it is a required
//! method, not a default).

use sismo_core::control::{DisturbanceObserver, ObserverStep, Tvc, TvcOutput};
use sismo_core::inverse::CausalInverse;
use sismo_core::plant::Measurement;
use std::borrow::Cow;

/// What a controller returns each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tick {
    /// Valve command, normalised ±1.
    pub command: f64,
    /// The reference sample this tick's motion should match (full scale), m/s²;
    /// zero during the pre-actuation and after the end.
    pub reference: f64,
    /// The acceleration reference after the outer loop (feedforward, observer,
    /// generator inverse), fed to the TVC, m/s².
    pub shaped: f64,
    /// The TVC generator's displacement reference, m.
    pub x_ref: f64,
    /// The TVC generator's acceleration a_g = s²·x_r, m/s² (known exactly).
    pub a_gen: f64,
    /// The TVC's synthesised table velocity, m/s.
    pub v_hat: f64,
    /// True if the command was clamped.
    pub saturated: bool,
}

/// A controller: reads this tick's measurement, returns the command.
pub trait Controller {
    /// Ticks of pre-actuation before the reference's time 0 (the feedforward's
    /// preview); the run lasts `lead() + reference length` ticks.
    fn lead(&self) -> usize;
    /// Ticks of the whole run.
    fn ticks(&self) -> usize;
    /// One tick. Must not allocate or panic.
    fn step(&mut self, k: usize, m: &Measurement) -> Tick;
    /// Scales the reference from the next tick on (soft start, controlled abort).
    fn set_reference_scale(&mut self, scale: f64);
}

/// The acceleration reference a controller's feedforward gives on each tick of a
/// run, computed when the controller is built (module docs): the fed sequence
/// itself for TVC alone, or the sequence through a causal inverse read
/// `lead` samples ahead.
#[derive(Debug, Clone)]
pub struct Drive<'a> {
    samples: Cow<'a, [f64]>,
    lead: usize,
    /// The inverse with its state after the last sample, run on zeros past them;
    /// `None`: the drive is zero past its end.
    tail: Option<CausalInverse>,
}

impl<'a> Drive<'a> {
    /// The sequence itself, one sample per tick from tick 0, zero after it.
    pub fn direct(fed: impl Into<Cow<'a, [f64]>>) -> Self {
        Drive {
            samples: fed.into(),
            lead: 0,
            tail: None,
        }
    }

    /// `fed` through `inverse`, whose preview is `lead` samples: at tick `k` the
    /// inverse reads `fed[k]` (zero past the end), and the drive covers the
    /// `lead + fed.len()` ticks of the run.
    ///
    /// ```
    /// use sismo_core::inverse::{CausalInverse, InverseMethod, StableInverse};
    /// use sismo_core::tf::{Domain, Zpk};
    /// use sismo_rt::controller::Drive;
    /// // A gain of 2 with one sample of preview.
    /// let inv = StableInverse { method: InverseMethod::Zmetc, preview: 1, fir: vec![1.0], nmp_zeros: vec![],
    ///     filter: Zpk::new(vec![], vec![], 2.0, Domain::Discrete { fs: 1000.0 }).unwrap() };
    /// let mut d = Drive::through(CausalInverse::new(&inv).unwrap(), 1, &[1.0, 0.5]);
    /// assert_eq!((d.lead(), d.len()), (1, 3));
    /// assert_eq!([d.at(0), d.at(1), d.at(2), d.at(3)], [2.0, 1.0, 0.0, 0.0]);
    /// ```
    pub fn through(mut inverse: CausalInverse, lead: usize, fed: &[f64]) -> Self {
        let samples: Vec<f64> = (0..lead + fed.len())
            .map(|k| inverse.step(fed.get(k).copied().unwrap_or(0.0)))
            .collect();
        Drive {
            samples: Cow::Owned(samples),
            lead,
            tail: Some(inverse),
        }
    }

    /// Ticks of pre-actuation (the inverse's preview).
    pub fn lead(&self) -> usize {
        self.lead
    }

    /// Samples computed in advance.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when no sample was computed in advance.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    #[cold]
    #[inline(never)]
    fn past_end(&mut self) -> f64 {
        self.tail.as_mut().map_or(0.0, |t| t.step(0.0))
    }

    /// The drive at tick `k`. Past the samples computed in advance, each call
    /// steps the inverse once more on a zero (ticks are asked in order there).
    #[inline]
    pub fn at(&mut self, k: usize) -> f64 {
        match self.samples.get(k) {
            Some(&v) => v,
            None => self.past_end(),
        }
    }
}

/// What a controller adds, online, in front of the TVC: turns this tick's drive
/// (already scaled) and measurement into the TVC's acceleration reference.
/// Allocation-free; a non-finite input must give a finite or zero output.
pub trait OuterLoop {
    /// One tick.
    fn shape(&mut self, drive: f64, m: &Measurement) -> f64;
}

/// Nothing online: the drive goes straight to the TVC (TVC alone, or a
/// feedforward inverse computed in advance).
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl OuterLoop for Direct {
    #[inline]
    fn shape(&mut self, drive: f64, _m: &Measurement) -> f64 {
        drive
    }
}

/// The paper's disturbance observer behind its feedforward inverse (Fig. 3 with
/// C = F): `u = C·r − Q·(C·y − z^{-q}·u)`, `C·r` being the drive computed in
/// advance and y this tick's measured acceleration. `K` is the general
/// [`DisturbanceObserver`] or, for the common shapes, the same arithmetic inline
/// (`sismo_core::control::InlineObserver`).
#[derive(Debug, Clone)]
pub struct Observer<K: ObserverStep = DisturbanceObserver> {
    /// The observer on the measurement.
    pub dob: K,
}

impl<K: ObserverStep> OuterLoop for Observer<K> {
    #[inline]
    fn shape(&mut self, drive: f64, m: &Measurement) -> f64 {
        self.dob.step(drive, m.accel)
    }
}

/// Three-variable control behind a drive and an outer loop, on a reference known
/// in advance: TVC alone (`Drive::direct`, [`Direct`]), a feedforward inverse
/// (`Drive::through`, [`Direct`]), the paper's proposed scheme (`Drive::through`,
/// [`Observer`]).
#[derive(Debug, Clone)]
pub struct TvcController<'a, O: OuterLoop = Direct> {
    tvc: Tvc,
    drive: Drive<'a>,
    outer: O,
    reference: &'a [f64],
    scale: f64,
}

impl<'a> TvcController<'a, Direct> {
    /// TVC alone on `reference` (m/s² per tick) at full scale.
    ///
    /// ```
    /// use sismo_core::control::{Gsig, Tvc, TvcConfig, TvcGains};
    /// use sismo_rt::controller::{Controller, TvcController};
    /// let tvc = Tvc::new(TvcConfig { gains: TvcGains::displacement_loop(50.0), gsig: Gsig::DAMPED,
    ///     velocity_crossover_hz: 5.0, fs: 1000.0 }).unwrap();
    /// let c = TvcController::new(tvc, &[0.0; 100]);
    /// assert_eq!((c.lead(), c.ticks()), (0, 100));
    /// ```
    pub fn new(tvc: Tvc, reference: &'a [f64]) -> Self {
        TvcController {
            tvc,
            drive: Drive::direct(reference),
            outer: Direct,
            reference,
            scale: 1.0,
        }
    }
}

impl<'a, O: OuterLoop> TvcController<'a, O> {
    /// `drive` and `outer` in front of the TVC, the motion judged against
    /// `reference`. The drive must cover the run: its lead plus the reference's
    /// length.
    pub fn with(
        tvc: Tvc,
        drive: Drive<'a>,
        outer: O,
        reference: &'a [f64],
    ) -> Result<Self, String> {
        if drive.len() != drive.lead() + reference.len() {
            return Err(format!(
                "the drive has {} samples, the run {} ({} of lead and the reference's {})",
                drive.len(),
                drive.lead() + reference.len(),
                drive.lead(),
                reference.len()
            ));
        }
        if let Some(k) = drive.samples.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "the feedforward is not finite at tick {k} ({}): the sequence it was fed holds \
                 a value its inverse cannot carry; check the reference's scale",
                drive.samples[k]
            ));
        }
        Ok(TvcController {
            tvc,
            drive,
            outer,
            reference,
            scale: 1.0,
        })
    }
}

impl<O: OuterLoop> Controller for TvcController<'_, O> {
    fn lead(&self) -> usize {
        self.drive.lead()
    }
    fn ticks(&self) -> usize {
        self.drive.lead() + self.reference.len()
    }
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        // The drive of tick k was computed from reference sample k read ahead; the
        // motion belongs to sample k − lead.
        let target = k
            .checked_sub(self.drive.lead())
            .and_then(|j| self.reference.get(j))
            .copied()
            .unwrap_or(0.0);
        let r = self.scale * self.drive.at(k);
        let u = self.outer.shape(r, m);
        let o: TvcOutput = self.tvc.step(u, m.disp, m.accel);
        Tick {
            command: o.command,
            reference: target,
            shaped: u,
            x_ref: o.x_ref,
            a_gen: o.a_gen,
            v_hat: o.v_hat,
            saturated: o.saturated,
        }
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.scale = scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sismo_core::C64;
    use sismo_core::control::{Gsig, TvcConfig, TvcGains};
    use sismo_core::inverse::{InverseMethod, StableInverse};
    use sismo_core::signal::band_limited_noise;
    use sismo_core::tf::{Domain, Zpk};

    /// A stable, lightly damped second-order inverse with a FIR part and two
    /// samples of preview: enough memory that its tail outlasts a run's end.
    fn inverse() -> CausalInverse {
        let fs = 1000.0;
        let pole = C64::from_polar(0.97, 0.2);
        let inv = StableInverse {
            method: InverseMethod::Zmetc,
            filter: Zpk::new(
                vec![C64::new(0.5, 0.0), C64::new(-0.3, 0.0)],
                vec![pole, pole.conj()],
                1.7,
                Domain::Discrete { fs },
            )
            .unwrap(),
            fir: vec![0.6, 0.3, 0.1],
            preview: 2,
            nmp_zeros: vec![],
        };
        CausalInverse::new(&inv).unwrap()
    }

    fn tvc() -> Tvc {
        Tvc::new(TvcConfig {
            gains: TvcGains::displacement_loop(50.0),
            gsig: Gsig::DAMPED,
            velocity_crossover_hz: 5.0,
            fs: 1000.0,
        })
        .unwrap()
    }

    #[test]
    fn the_drive_is_the_inverse_run_online_to_the_bit_and_rings_on_past_the_end() {
        let fed = band_limited_noise(500, 1000.0, 2.0, 60.0, 4).unwrap();
        let mut drive = Drive::through(inverse(), 2, &fed);
        assert_eq!((drive.lead(), drive.len()), (2, 502));
        let mut online = inverse();
        for k in 0..800 {
            let want = online.step(fed.get(k).copied().unwrap_or(0.0));
            assert_eq!(drive.at(k).to_bits(), want.to_bits(), "tick {k}");
        }
        // The tail was still ringing at the end: a zero past it would have been a
        // step in the acceleration reference.
        let mut again = Drive::through(inverse(), 2, &fed);
        assert!(again.at(502).abs() > 1e-6, "{}", again.at(502));
    }

    #[test]
    fn the_scale_multiplies_the_drive_and_the_motion_is_judged_on_the_reference() {
        let reference = band_limited_noise(400, 1000.0, 2.0, 60.0, 5).unwrap();
        let mut expected = Drive::through(inverse(), 2, &reference);
        let drive = Drive::through(inverse(), 2, &reference);
        let mut c = TvcController::with(tvc(), drive, Direct, &reference).unwrap();
        assert_eq!((c.lead(), c.ticks()), (2, 402));
        let m = Measurement::default();
        for k in 0..c.ticks() + 50 {
            let s = (k as f64 / 100.0).min(1.0);
            c.set_reference_scale(s);
            let t = c.step(k, &m);
            assert_eq!(t.shaped.to_bits(), (s * expected.at(k)).to_bits(), "{k}");
            let target = if (2..402).contains(&k) {
                reference[k - 2]
            } else {
                0.0
            };
            assert_eq!(t.reference, target, "{k}");
        }
    }

    #[test]
    fn a_drive_that_does_not_cover_the_run_is_refused() {
        let reference = vec![0.0; 100];
        let short = Drive::through(inverse(), 2, &reference[..90]);
        let e = TvcController::with(tvc(), short, Direct, &reference).unwrap_err();
        assert!(e.contains("92 samples, the run 102"), "{e}");
        let direct = Drive::direct(&reference[..]);
        assert!(TvcController::with(tvc(), direct, Direct, &reference).is_ok());
    }

    #[test]
    fn a_feedforward_that_overflows_is_refused_before_the_run() {
        let mut reference = vec![0.0; 100];
        reference[40] = 1e308;
        let drive = Drive::through(inverse(), 2, &reference);
        let e = TvcController::with(tvc(), drive, Direct, &reference).unwrap_err();
        // 1e308 itself still passes the first tick (0.6 · 1.7 · 1e308); the next overflows.
        assert!(e.contains("not finite at tick 41 (inf)"), "{e}");
    }
}
