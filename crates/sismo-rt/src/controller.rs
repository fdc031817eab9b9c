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
    /// The acceleration reference after the outer loop (feedforward, observer),
    /// fed to the TVC, m/s².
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
    /// The controller's name as the CLI writes it (`tvc`, `ffinv`, `proposed`, …).
    fn name(&self) -> &str;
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

/// The reference the controller reads: the whole record, known in advance.
#[derive(Debug, Clone, Copy)]
struct Ahead<'a> {
    values: &'a [f64],
    lead: usize,
    scale: f64,
}

impl Ahead<'_> {
    /// Reference sample `k` (read ahead by the feedforward), scaled; zero past the end.
    #[inline]
    fn read(&self, k: usize) -> f64 {
        self.scale * self.values.get(k).copied().unwrap_or(0.0)
    }
    /// The full-scale reference the motion at tick `k` should match.
    #[inline]
    fn target(&self, k: usize) -> f64 {
        k.checked_sub(self.lead)
            .and_then(|j| self.values.get(j))
            .copied()
            .unwrap_or(0.0)
    }
    fn ticks(&self) -> usize {
        self.lead + self.values.len()
    }
}

#[inline]
fn tick(o: TvcOutput, reference: f64, shaped: f64) -> Tick {
    Tick {
        command: o.command,
        reference,
        shaped,
        x_ref: o.x_ref,
        a_gen: o.a_gen,
        v_hat: o.v_hat,
        saturated: o.saturated,
    }
}

/// Three-variable control alone: the reference goes straight to the TVC.
#[derive(Debug, Clone)]
pub struct TvcController<'a> {
    tvc: Tvc,
    r: Ahead<'a>,
}

impl<'a> TvcController<'a> {
    /// TVC on `reference` (m/s² per tick) at full scale.
    pub fn new(tvc: Tvc, reference: &'a [f64]) -> Self {
        TvcController {
            tvc,
            r: Ahead {
                values: reference,
                lead: 0,
                scale: 1.0,
            },
        }
    }
}

impl Controller for TvcController<'_> {
    fn name(&self) -> &str {
        "tvc"
    }
    fn lead(&self) -> usize {
        0
    }
    fn ticks(&self) -> usize {
        self.r.ticks()
    }
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let r = self.r.read(k);
        tick(self.tvc.step(r, m.disp, m.accel), self.r.target(k), r)
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.r.scale = scale;
    }
}

/// TVC behind a feedforward inverse: `a_ref = C·r`, C a stable inverse run causally
/// on the reference read `preview` samples ahead.
#[derive(Debug, Clone)]
pub struct FeedforwardController<'a> {
    name: &'static str,
    tvc: Tvc,
    inverse: CausalInverse,
    r: Ahead<'a>,
}

impl<'a> FeedforwardController<'a> {
    /// The inverse (with its `preview`) in front of the TVC, on `reference`.
    pub fn new(
        name: &'static str,
        tvc: Tvc,
        inverse: CausalInverse,
        preview: usize,
        reference: &'a [f64],
    ) -> Self {
        FeedforwardController {
            name,
            tvc,
            inverse,
            r: Ahead {
                values: reference,
                lead: preview,
                scale: 1.0,
            },
        }
    }
}

impl Controller for FeedforwardController<'_> {
    fn name(&self) -> &str {
        self.name
    }
    fn lead(&self) -> usize {
        self.r.lead
    }
    fn ticks(&self) -> usize {
        self.r.ticks()
    }
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let u = self.inverse.step(self.r.read(k));
        tick(self.tvc.step(u, m.disp, m.accel), self.r.target(k), u)
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.r.scale = scale;
    }
}

/// The paper's proposed scheme online: the fused feedforward inverse + disturbance
/// observer step (`u = C·r − Q·(C·y − z^{-q}·u)`, Fig. 3 with C = F) in front of the
/// TVC, with y this tick's measured acceleration.
#[derive(Debug, Clone)]
pub struct ProposedController<'a> {
    name: &'static str,
    tvc: Tvc,
    outer: FeedforwardDob,
    r: Ahead<'a>,
}

impl<'a> ProposedController<'a> {
    /// The fused step (its inverse has `preview` samples) in front of the TVC.
    pub fn new(
        name: &'static str,
        tvc: Tvc,
        outer: FeedforwardDob,
        preview: usize,
        reference: &'a [f64],
    ) -> Self {
        ProposedController {
            name,
            tvc,
            outer,
            r: Ahead {
                values: reference,
                lead: preview,
                scale: 1.0,
            },
        }
    }

    /// The observer's latest disturbance estimate, m/s².
    pub fn estimate(&self) -> f64 {
        self.outer.estimate()
    }
}

impl Controller for ProposedController<'_> {
    fn name(&self) -> &str {
        self.name
    }
    fn lead(&self) -> usize {
        self.r.lead
    }
    fn ticks(&self) -> usize {
        self.r.ticks()
    }
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let u = self.outer.step(self.r.read(k), m.accel);
        tick(self.tvc.step(u, m.disp, m.accel), self.r.target(k), u)
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.r.scale = scale;
    }
}
