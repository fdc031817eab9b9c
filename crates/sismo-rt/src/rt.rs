//! The real-time loop: a periodic tick that reads the rig, runs the controller,
//! writes the command and records, on absolute deadlines.

use crate::controller::Controller;
use crate::io::Io;
use crate::offline::RunRecord;
use crate::recorder::Recorder;
use crate::safety::{Abort, Observed, Phase, SafetyLimits, Supervisor};
use crate::timing::{JitterStats, JitterSummary, Periodic, RtSetup, WaitMode, Wake, try_realtime};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Loop settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtConfig {
    /// Tick period.
    pub period: Duration,
    /// Ask for SCHED_FIFO, mlockall and pinning.
    pub realtime: bool,
    /// SCHED_FIFO priority (1–99).
    pub priority: u8,
    /// How each tick waits for its deadline.
    pub wait: WaitMode,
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
    /// Rows a sink refused (a full queue or memory); the recorder also counts its own.
    pub dropped: u64,
    /// Why the run stopped early, if it did, and at which tick.
    pub abort: Option<(Abort, usize)>,
    /// Tick period, s.
    pub period_s: f64,
}

impl RtReport {
    /// The abort as a sentence with its tick and time, if the run was aborted.
    pub fn abort_text(&self) -> Option<String> {
        self.abort
            .map(|(a, t)| format!("{a} (tick {t}, {:.3} s)", t as f64 * self.period_s))
    }
}

/// Where the loop puts its rows: the crash-safe [`Recorder`], a [`MemorySink`], or
/// both through a [`Tee`]. `push` must not allocate; `false` means the row was
/// dropped (and is counted).
pub trait Sink {
    /// Hands one row over (channels in [`CHANNELS`] order).
    fn push(&mut self, row: &[f64]) -> bool;
}

impl Sink for Recorder {
    #[inline]
    fn push(&mut self, row: &[f64]) -> bool {
        Recorder::push(self, row)
    }
}

/// Rows kept in memory, in storage reserved up front: a full sink drops rows (and
/// says so) instead of reallocating inside the loop.
#[derive(Debug, Clone)]
pub struct MemorySink {
    data: Vec<f64>,
    cols: usize,
    capacity_rows: usize,
}

impl MemorySink {
    /// Room for `rows` rows of [`CHANNELS`]; for a whole run, `rows` =
    /// [`SafetyLimits::max_run_ticks`] of the controller's ticks.
    ///
    /// ```
    /// use sismo_rt::rt::{MemorySink, Sink, ch};
    /// let mut m = MemorySink::with_capacity(1);
    /// assert!(m.push(&[0.5; ch::COUNT]) && !m.push(&[0.5; ch::COUNT]));
    /// assert_eq!(m.column(ch::COMMAND), vec![0.5]);
    /// ```
    pub fn with_capacity(rows: usize) -> Self {
        let cols = ch::COUNT;
        MemorySink {
            data: Vec::with_capacity(rows.saturating_mul(cols)),
            cols,
            capacity_rows: rows,
        }
    }

    /// Rows held.
    pub fn rows(&self) -> usize {
        self.data.len() / self.cols
    }

    /// Column `c` (index into [`CHANNELS`]).
    pub fn column(&self, c: usize) -> Vec<f64> {
        self.data.chunks_exact(self.cols).map(|r| r[c]).collect()
    }

    /// The rows as a run record (channels the rig did not report stay NaN).
    pub fn to_record(&self, lead: usize) -> RunRecord {
        let command = self.column(ch::COMMAND);
        let saturated_ticks = self
            .column(ch::SATURATED)
            .iter()
            .filter(|s| **s != 0.0)
            .count();
        RunRecord {
            t: self.column(ch::TIME),
            reference: self.column(ch::REFERENCE),
            shaped: self.column(ch::SHAPED),
            accel: self.column(ch::ACCEL),
            disp: self.column(ch::DISP),
            table_accel: self.column(ch::TABLE_ACCEL),
            table_disp: self.column(ch::TABLE_DISP),
            table_vel: self.column(ch::TABLE_VEL),
            command,
            x_ref: self.column(ch::X_REF),
            a_gen: self.column(ch::A_GEN),
            pa: self.column(ch::PA),
            pb: self.column(ch::PB),
            spool: self.column(ch::SPOOL),
            saturated_ticks,
            lead,
        }
    }
}

impl Sink for MemorySink {
    #[inline]
    fn push(&mut self, row: &[f64]) -> bool {
        if row.len() != self.cols || self.rows() >= self.capacity_rows {
            return false;
        }
        self.data.extend_from_slice(row);
        true
    }
}

/// Both sinks get every row; `push` is true only if both took it.
pub struct Tee<'a>(pub &'a mut dyn Sink, pub &'a mut dyn Sink);

impl Sink for Tee<'_> {
    #[inline]
    fn push(&mut self, row: &[f64]) -> bool {
        let a = self.0.push(row);
        let b = self.1.push(row);
        a && b
    }
}

/// Column of each channel in a row of the loop (an index into [`CHANNELS`]).
pub mod ch {
    /// `time_s`.
    pub const TIME: usize = 0;
    /// `reference_m_s2`.
    pub const REFERENCE: usize = 1;
    /// `shaped_reference_m_s2`.
    pub const SHAPED: usize = 2;
    /// `accel_measured_m_s2`.
    pub const ACCEL: usize = 3;
    /// `disp_measured_m`.
    pub const DISP: usize = 4;
    /// `accel_table_m_s2`.
    pub const TABLE_ACCEL: usize = 5;
    /// `disp_table_m`.
    pub const TABLE_DISP: usize = 6;
    /// `vel_table_m_per_s`.
    pub const TABLE_VEL: usize = 7;
    /// `valve_command`.
    pub const COMMAND: usize = 8;
    /// `disp_reference_m`.
    pub const X_REF: usize = 9;
    /// `accel_generator_m_s2`.
    pub const A_GEN: usize = 10;
    /// `vel_synthesised_m_per_s`.
    pub const V_HAT: usize = 11;
    /// `pressure_a_pa`.
    pub const PA: usize = 12;
    /// `pressure_b_pa`.
    pub const PB: usize = 13;
    /// `spool`.
    pub const SPOOL: usize = 14;
    /// `late_us`.
    pub const LATE_US: usize = 15;
    /// `work_us`.
    pub const WORK_US: usize = 16;
    /// `saturated` (1 when the TVC clamped the valve command this tick, else 0).
    pub const SATURATED: usize = 17;
    /// `safety_phase` (the supervisor's phase after this tick's check, as
    /// [`crate::safety::Phase::code`]: 0 running, 1 ramp-down, 2 hold, 3 stopped).
    pub const PHASE: usize = 18;
    /// `link_lost` (answers lost on the link so far; 0 for the in-process twin).
    pub const LINK_LOST: usize = 19;
    /// Channels in a row.
    pub const COUNT: usize = 20;
}

/// Channels the loop records, in this order (a channel the rig does not report,
/// such as the true platform motion of a real table, is NaN).
pub const CHANNELS: [&str; ch::COUNT] = [
    "time_s",
    "reference_m_s2",
    "shaped_reference_m_s2",
    "accel_measured_m_s2",
    "disp_measured_m",
    "accel_table_m_s2",
    "disp_table_m",
    "vel_table_m_per_s",
    "valve_command",
    "disp_reference_m",
    "accel_generator_m_s2",
    "vel_synthesised_m_per_s",
    "pressure_a_pa",
    "pressure_b_pa",
    "spool",
    "late_us",
    "work_us",
    "saturated",
    "safety_phase",
    "link_lost",
];

/// Runs the controller's whole run (`ctrl.ticks()` ticks) under the safety
/// supervisor, on the calling thread (which it tries to make real-time). `stop` is
/// the operator's stop request (set by a signal handler). The run ends after the
/// last tick, or after a controlled abort (ramp-down and hold), or at once on an I/O
/// fault. Set-up (real-time request, statistics) allocates; the ticks do not.
pub fn run(
    io: &mut dyn Io,
    ctrl: &mut dyn Controller,
    cfg: RtConfig,
    sink: &mut dyn Sink,
    limits: SafetyLimits,
    stop: &AtomicBool,
) -> RtReport {
    let setup = try_realtime(cfg.priority, cfg.realtime);
    let mut jitter = JitterStats::new();
    let mut work = JitterStats::new();
    let mut sup = Supervisor::new(limits);
    let dt = cfg.period.as_secs_f64();
    let ticks = ctrl.ticks();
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
                abort: Some((Abort::Io(e), 0)),
                period_s: dt,
            };
        }
    };
    let mut timer = Periodic::with_wait(cfg.period, cfg.wait);
    let mut k = 0usize;
    // After an abort the loop runs on past the reference for the ramp-down and hold.
    while k < ticks || sup.phase() != Phase::Running {
        if sup.phase() == Phase::Stopped {
            break;
        }
        let w = timer.wait();
        jitter.record(w);
        let t0 = Instant::now();
        let scale = sup.reference_scale(k);
        ctrl.set_reference_scale(scale);
        let tick = ctrl.step(k, &m);
        let phase = sup.check(
            k,
            &m,
            Observed::of(&tick, scale),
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
        let mut row = [0.0; ch::COUNT];
        row[ch::TIME] = k as f64 * dt;
        row[ch::REFERENCE] = tick.reference;
        row[ch::SHAPED] = tick.shaped;
        row[ch::ACCEL] = m.accel;
        row[ch::DISP] = m.disp;
        row[ch::TABLE_ACCEL] = m.table_accel;
        row[ch::TABLE_DISP] = m.table_disp;
        row[ch::TABLE_VEL] = m.table_vel;
        row[ch::COMMAND] = command;
        row[ch::X_REF] = tick.x_ref;
        row[ch::A_GEN] = tick.a_gen;
        row[ch::V_HAT] = tick.v_hat;
        row[ch::PA] = m.pa;
        row[ch::PB] = m.pb;
        row[ch::SPOOL] = m.spool;
        row[ch::LATE_US] = w.late_ns as f64 / 1000.0;
        row[ch::WORK_US] = work_ns as f64 / 1000.0;
        row[ch::SATURATED] = if tick.saturated { 1.0 } else { 0.0 };
        row[ch::PHASE] = f64::from(phase.code());
        row[ch::LINK_LOST] = io.lost() as f64;
        if !sink.push(&row) {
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
    RtReport {
        jitter: jitter.summary(),
        work: work.summary(),
        setup,
        ticks: done,
        dropped,
        abort: sup.abort(),
        period_s: dt,
    }
}
