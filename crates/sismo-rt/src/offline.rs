//! Offline runs: a controller and the in-process twin in lock-step, as fast as the
//! machine goes (no clock). The same controller objects run in the real-time loop.

use sismo_core::control::{DisturbanceObserver, Tvc, TvcOutput};
use sismo_core::plant::{Measurement, Twin};

/// What a controller returns each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tick {
    /// Valve command, normalised ±1.
    pub command: f64,
    /// The acceleration reference after any outer-loop shaping, m/s².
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
    /// One tick. Must not allocate.
    fn step(&mut self, k: usize, m: &Measurement) -> Tick;
    /// Scales the reference from now on (soft start, controlled abort). Default: ignored.
    fn set_reference_scale(&mut self, _scale: f64) {}
}

/// TVC driven by a precomputed acceleration reference (zero after its end).
#[derive(Debug)]
pub struct TvcController<'a> {
    /// The TVC.
    pub tvc: Tvc,
    /// Acceleration reference per tick, m/s².
    pub reference: &'a [f64],
    /// Scale applied to the reference (1 unless safety ramps it).
    pub scale: f64,
}

impl<'a> TvcController<'a> {
    /// TVC on `reference` at full scale.
    pub fn new(tvc: Tvc, reference: &'a [f64]) -> Self {
        TvcController {
            tvc,
            reference,
            scale: 1.0,
        }
    }
}

impl Controller for TvcController<'_> {
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let r = self.scale * self.reference.get(k).copied().unwrap_or(0.0);
        let o: TvcOutput = self.tvc.step(r, m.disp, m.accel);
        Tick {
            command: o.command,
            shaped: r,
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

/// TVC behind the disturbance observer: `u = u_ff − Q·(F·y − z^{-q}·u)` becomes the
/// TVC's acceleration reference each tick, with y the measured acceleration. The
/// feedforward `u_ff` is precomputed (the feedforward inverse of the reference).
#[derive(Debug)]
pub struct DobTvcController<'a> {
    /// The TVC.
    pub tvc: Tvc,
    /// The observer.
    pub dob: DisturbanceObserver,
    /// Feedforward per tick, m/s².
    pub feedforward: &'a [f64],
}

impl Controller for DobTvcController<'_> {
    #[inline]
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let uff = self.feedforward.get(k).copied().unwrap_or(0.0);
        let u = self.dob.step(uff, m.accel);
        let o = self.tvc.step(u, m.disp, m.accel);
        Tick {
            command: o.command,
            shaped: u,
            x_ref: o.x_ref,
            a_gen: o.a_gen,
            v_hat: o.v_hat,
            saturated: o.saturated,
        }
    }
}

/// Every channel of a run, one value per tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunRecord {
    /// Time, s.
    pub t: Vec<f64>,
    /// Acceleration reference, m/s².
    pub reference: Vec<f64>,
    /// Shaped reference fed to the TVC, m/s².
    pub shaped: Vec<f64>,
    /// Measured acceleration, m/s².
    pub accel: Vec<f64>,
    /// Measured displacement, m.
    pub disp: Vec<f64>,
    /// True platform acceleration, m/s².
    pub table_accel: Vec<f64>,
    /// True platform displacement, m.
    pub table_disp: Vec<f64>,
    /// True platform velocity, m/s.
    pub table_vel: Vec<f64>,
    /// Valve command, normalised.
    pub command: Vec<f64>,
    /// TVC displacement reference, m.
    pub x_ref: Vec<f64>,
    /// TVC generator acceleration, m/s².
    pub a_gen: Vec<f64>,
    /// Chamber A pressure, Pa.
    pub pa: Vec<f64>,
    /// Chamber B pressure, Pa.
    pub pb: Vec<f64>,
    /// Spool position, normalised.
    pub spool: Vec<f64>,
    /// Ticks whose command was clamped.
    pub saturated_ticks: usize,
}

/// Runs `n` ticks. `reference[k]` is recorded beside each tick (zero past its end).
/// The measurement handed to the controller at tick k is the one sampled at the end
/// of tick k − 1 (the twin at rest before the first).
pub fn run_twin(
    twin: &mut Twin,
    ctrl: &mut dyn Controller,
    reference: &[f64],
    n: usize,
) -> RunRecord {
    let dt = twin.period();
    let mut rec = RunRecord::default();
    for v in [
        &mut rec.t,
        &mut rec.reference,
        &mut rec.shaped,
        &mut rec.accel,
        &mut rec.disp,
        &mut rec.table_accel,
        &mut rec.table_disp,
        &mut rec.table_vel,
        &mut rec.command,
        &mut rec.x_ref,
        &mut rec.a_gen,
        &mut rec.pa,
        &mut rec.pb,
        &mut rec.spool,
    ] {
        v.reserve(n);
    }
    let mut m = twin.step(0.0);
    for k in 0..n {
        let tick = ctrl.step(k, &m);
        rec.t.push(k as f64 * dt);
        rec.reference.push(reference.get(k).copied().unwrap_or(0.0));
        rec.shaped.push(tick.shaped);
        rec.accel.push(m.accel);
        rec.disp.push(m.disp);
        rec.table_accel.push(m.table_accel);
        rec.table_disp.push(m.table_disp);
        rec.table_vel.push(m.table_vel);
        rec.command.push(tick.command);
        rec.x_ref.push(tick.x_ref);
        rec.a_gen.push(tick.a_gen);
        rec.pa.push(m.pa);
        rec.pb.push(m.pb);
        rec.spool.push(m.spool);
        if tick.saturated {
            rec.saturated_ticks += 1;
        }
        m = twin.step(tick.command);
    }
    rec
}
