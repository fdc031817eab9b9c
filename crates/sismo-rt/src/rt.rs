//! The real-time loop: a periodic tick that reads the rig, runs the controller,
//! writes the command and records, on absolute deadlines.

use crate::offline::Controller;
use crate::recorder::Recorder;
use crate::timing::{JitterStats, JitterSummary, Periodic, RtSetup, Wake, try_realtime};
use sismo_core::plant::{Measurement, Twin};
use std::time::{Duration, Instant};

/// Why an exchange with the rig failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IoFault {
    /// No answer within the timeout.
    #[error("I/O timeout")]
    Timeout,
    /// The rig side is gone.
    #[error("the rig disconnected")]
    Disconnected,
}

/// The boundary to a rig: one exchange per tick (command out, sensors in).
pub trait Io {
    /// Applies `command` (normalised valve command) and returns this tick's sensors.
    fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault>;
    /// A short name for logs.
    fn name(&self) -> &'static str;
}

/// The in-process twin, in lock-step with the loop.
#[derive(Debug)]
pub struct TwinIo {
    /// The twin.
    pub twin: Twin,
}

impl Io for TwinIo {
    #[inline]
    fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault> {
        Ok(self.twin.step(command))
    }
    fn name(&self) -> &'static str {
        "twin"
    }
}

/// Loop settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtConfig {
    /// Tick period.
    pub period: Duration,
    /// Ticks to run.
    pub ticks: usize,
    /// Ask for SCHED_FIFO, mlockall and pinning.
    pub realtime: bool,
    /// SCHED_FIFO priority (1–99).
    pub priority: u8,
}

/// What the loop measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RtReport {
    /// Wake-up lateness against the deadlines.
    pub jitter: JitterSummary,
    /// Controller + I/O + recording work per tick.
    pub work: JitterSummary,
    /// What real-time set-up was granted.
    pub setup: RtSetup,
    /// Ticks completed.
    pub ticks: usize,
    /// Samples the recorder had to drop.
    pub dropped: u64,
    /// Why the run stopped early, if it did.
    pub aborted: Option<String>,
}

/// Channels the loop records, in this order.
pub const CHANNELS: [&str; 8] = [
    "time_s",
    "reference_m_s2",
    "shaped_reference_m_s2",
    "accel_measured_m_s2",
    "disp_measured_m",
    "valve_command",
    "late_us",
    "work_us",
];

/// Runs the loop; `reference` is recorded beside each tick. Runs on the calling
/// thread (which it tries to make real-time).
pub fn run(
    io: &mut dyn Io,
    ctrl: &mut dyn Controller,
    reference: &[f64],
    cfg: RtConfig,
    rec: &mut Recorder,
) -> RtReport {
    let setup = try_realtime(cfg.priority, cfg.realtime);
    let mut jitter = JitterStats::new();
    let mut work = JitterStats::new();
    let dt = cfg.period.as_secs_f64();
    let mut aborted = None;
    let mut done = 0;
    let mut dropped = 0u64;
    let mut m = match io.exchange(0.0) {
        Ok(m) => m,
        Err(e) => {
            return RtReport {
                jitter: jitter.summary(),
                work: work.summary(),
                setup,
                ticks: 0,
                dropped: 0,
                aborted: Some(format!("{} before the first tick: {e}", io.name())),
            };
        }
    };
    let mut timer = Periodic::new(cfg.period);
    for k in 0..cfg.ticks {
        let w = timer.wait();
        jitter.record(w);
        let t0 = Instant::now();
        let tick = ctrl.step(k, &m);
        let next = io.exchange(tick.command);
        let r = reference.get(k).copied().unwrap_or(0.0);
        let work_ns = t0.elapsed().as_nanos() as i64;
        work.record(Wake {
            late_ns: work_ns,
            overrun: false,
        });
        if !rec.push(&[
            k as f64 * dt,
            r,
            tick.shaped,
            m.accel,
            m.disp,
            tick.command,
            w.late_ns as f64 / 1000.0,
            work_ns as f64 / 1000.0,
        ]) {
            dropped += 1;
        }
        done = k + 1;
        match next {
            Ok(n) => m = n,
            Err(e) => {
                aborted = Some(format!("{} at tick {k}: {e}", io.name()));
                break;
            }
        }
    }
    RtReport {
        jitter: jitter.summary(),
        work: work.summary(),
        setup,
        ticks: done,
        dropped,
        aborted,
    }
}
