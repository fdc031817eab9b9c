//! Offline runs: a controller and the in-process twin in lock-step, as fast as the
//! machine goes (no clock). The same controller objects run in the real-time loop.

use crate::controller::Controller;
use sismo_core::plant::Twin;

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
    /// Ticks of pre-actuation before the reference's time 0.
    pub lead: usize,
}

/// Runs the controller's whole run (`ctrl.ticks()` ticks, pre-actuation included).
/// The reference recorded beside each tick is the one the controller says the
/// motion should match ([`crate::controller::Tick::reference`]). The measurement
/// handed to the controller at tick k is the one sampled at the end of tick k − 1
/// (the twin at rest before the first).
pub fn run_twin(twin: &mut Twin, ctrl: &mut dyn Controller) -> RunRecord {
    let n = ctrl.ticks();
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
    rec.lead = ctrl.lead();
    let mut m = twin.step(0.0);
    for k in 0..n {
        let tick = ctrl.step(k, &m);
        rec.t.push(k as f64 * dt);
        rec.reference.push(tick.reference);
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
