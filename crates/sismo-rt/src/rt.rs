//! The real-time loop: a periodic tick that reads the rig, runs the controller,
//! writes the command and records, on absolute deadlines.

use crate::offline::Controller;
use crate::recorder::Recorder;
use crate::safety::{Abort, Phase, SafetyLimits, Supervisor};
use crate::timing::{JitterStats, JitterSummary, Periodic, RtSetup, Wake, try_realtime};
use sismo_core::plant::{Measurement, Twin};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why an exchange with the rig failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IoFault {
    /// Answers lost beyond the link budget (consecutive or overall).
    #[error("I/O timeout: more answers lost than the link budget allows")]
    Timeout,
    /// The rig side is gone.
    #[error("the rig disconnected")]
    Disconnected,
    /// Duplicate, late, malformed or foreign datagrams beyond the link budget.
    #[error("link quality: more duplicate, late or malformed datagrams than the budget allows")]
    LinkQuality,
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
    /// Why the run stopped early, if it did, and at which tick.
    pub aborted: Option<String>,
    /// Tick of the abort.
    pub abort_tick: Option<usize>,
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

/// Runs the loop under the safety supervisor; `reference` is recorded beside each
/// tick. Runs on the calling thread (which it tries to make real-time). `stop` is the
/// operator's stop request (set by a signal handler). The run ends after the last
/// tick, or after a controlled abort (ramp-down and hold), or at once on an I/O fault.
pub fn run(
    io: &mut dyn Io,
    ctrl: &mut dyn Controller,
    reference: &[f64],
    cfg: RtConfig,
    rec: &mut Recorder,
    limits: SafetyLimits,
    stop: &AtomicBool,
) -> RtReport {
    let setup = try_realtime(cfg.priority, cfg.realtime);
    let mut jitter = JitterStats::new();
    let mut work = JitterStats::new();
    let mut sup = Supervisor::new(limits);
    let dt = cfg.period.as_secs_f64();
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
                abort_tick: Some(0),
            };
        }
    };
    let mut timer = Periodic::new(cfg.period);
    let mut k = 0usize;
    // After an abort the loop runs on past the reference for the ramp-down and hold.
    while k < cfg.ticks || sup.phase() != Phase::Running {
        if sup.phase() == Phase::Stopped {
            break;
        }
        let w = timer.wait();
        jitter.record(w);
        let t0 = Instant::now();
        let r = reference.get(k).copied().unwrap_or(0.0);
        ctrl.set_reference_scale(sup.reference_scale(k));
        let tick = ctrl.step(k, &m);
        let phase = sup.check(
            k,
            &m,
            tick.v_hat,
            r,
            tick.saturated,
            w,
            stop.load(Ordering::Relaxed),
        );
        let command = if phase == Phase::Stopped {
            0.0
        } else {
            tick.command
        };
        let next = io.exchange(command);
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
            command,
            w.late_ns as f64 / 1000.0,
            work_ns as f64 / 1000.0,
        ]) {
            dropped += 1;
        }
        k += 1;
        done = k;
        match next {
            Ok(n) => m = n,
            Err(e) => {
                sup.trip(Abort::Io(e), k);
                break;
            }
        }
    }
    let (aborted, abort_tick) = match sup.abort() {
        Some((a, t)) => (
            Some(format!("{a} (tick {t}, {:.3} s)", t as f64 * dt)),
            Some(t),
        ),
        None => (None, None),
    };
    RtReport {
        jitter: jitter.summary(),
        work: work.summary(),
        setup,
        ticks: done,
        dropped,
        aborted,
        abort_tick,
    }
}
