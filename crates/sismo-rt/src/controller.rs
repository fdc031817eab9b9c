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
//! **Reference scale.** `set_reference_scale` multiplies the reference the controller
//! reads from the next tick on: the supervisor's soft start ramps it from 0 to 1,
//! and its controlled abort ramps it back to 0 while the loop stays closed. Every
//! implementor honours it (it is a required method, not a default).

use sismo_core::control::{FeedforwardDob, Tvc, TvcOutput};
use sismo_core::inverse::CausalInverse;
use sismo_core::plant::Measurement;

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

/// The outer loop in front of the TVC: turns the reference sample read ahead (already
/// scaled) and this tick's measurement into the TVC's acceleration reference.
/// Allocation-free; a non-finite input must give a finite or zero output.
pub trait OuterLoop {
    /// Samples of the reference it reads ahead (its preview).
    fn preview(&self) -> usize;
    /// One tick.
    fn shape(&mut self, r: f64, m: &Measurement) -> f64;
}

/// No outer loop: the reference goes straight to the TVC.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl OuterLoop for Direct {
    fn preview(&self) -> usize {
        0
    }
    #[inline]
    fn shape(&mut self, r: f64, _m: &Measurement) -> f64 {
        r
    }
}

/// A feedforward inverse: `a_ref = C·r`, C a stable inverse run causally on the
/// reference read `preview` samples ahead.
#[derive(Debug, Clone)]
pub struct Feedforward {
    /// The causal part of the inverse.
    pub inverse: CausalInverse,
    /// Its preview, samples.
    pub preview: usize,
}

impl OuterLoop for Feedforward {
    fn preview(&self) -> usize {
        self.preview
    }
    #[inline]
    fn shape(&mut self, r: f64, _m: &Measurement) -> f64 {
        self.inverse.step(r)
    }
}

/// The paper's proposed scheme: the fused feedforward inverse + disturbance observer
/// step (`u = C·r − Q·(C·y − z^{-q}·u)`, Fig. 3 with C = F), y this tick's measured
/// acceleration.
#[derive(Debug, Clone)]
pub struct Proposed {
    /// The fused step.
    pub step: FeedforwardDob,
    /// The inverse's preview, samples.
    pub preview: usize,
}

impl OuterLoop for Proposed {
    fn preview(&self) -> usize {
        self.preview
    }
    #[inline]
    fn shape(&mut self, r: f64, m: &Measurement) -> f64 {
        self.step.step(r, m.accel)
    }
}

/// Three-variable control behind an outer loop, on a reference known in advance:
/// `TvcController<Direct>` is TVC alone, `<Feedforward>` the feedforward inverse,
/// `<Proposed>` the paper's proposed scheme.
#[derive(Debug, Clone)]
pub struct TvcController<'a, O: OuterLoop = Direct> {
    tvc: Tvc,
    outer: O,
    reference: &'a [f64],
    /// What the outer loop is fed instead of the reference, when a correction known
    /// in advance (friction's, say) was subtracted from it: same length.
    fed: Option<Vec<f64>>,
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
        TvcController::with_outer(tvc, Direct, reference)
    }
}

impl<'a, O: OuterLoop> TvcController<'a, O> {
    /// `outer` in front of the TVC, on `reference`.
    pub fn with_outer(tvc: Tvc, outer: O, reference: &'a [f64]) -> Self {
        TvcController {
            tvc,
            outer,
            reference,
            fed: None,
            scale: 1.0,
        }
    }

    /// `outer` in front of the TVC, fed `fed` (the reference with a correction known
    /// in advance taken off) while the motion is still judged against `reference`.
    /// `fed` must have the reference's length.
    pub fn with_outer_fed(
        tvc: Tvc,
        outer: O,
        reference: &'a [f64],
        fed: Vec<f64>,
    ) -> Result<Self, String> {
        if fed.len() != reference.len() {
            return Err(format!(
                "the corrected reference has {} samples, the reference {}",
                fed.len(),
                reference.len()
            ));
        }
        let mut c = TvcController::with_outer(tvc, outer, reference);
        c.fed = Some(fed);
        Ok(c)
    }
}

impl<O: OuterLoop> Controller for TvcController<'_, O> {
    fn lead(&self) -> usize {
        self.outer.preview()
    }
    fn ticks(&self) -> usize {
        self.outer.preview() + self.reference.len()
    }
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        // Reference sample k is read ahead; the motion belongs to sample k − lead.
        let fed = self.fed.as_deref().unwrap_or(self.reference);
        let r = self.scale * fed.get(k).copied().unwrap_or(0.0);
        let target = k
            .checked_sub(self.outer.preview())
            .and_then(|j| self.reference.get(j))
            .copied()
            .unwrap_or(0.0);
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
