//! One real-time play for every front end: the loop paced by the clock under the
//! safety supervisor, its rows kept in memory (for the summary) and handed, when
//! given, to the crash-safe recorder and to a live view (the dashboard). The
//! library's [`RtTable`](crate::table::RtTable) plays each of its procedure's tests
//! through it, and `sismo rt` its one run with the recorder.

use sismo_rt::controller::Controller;
use sismo_rt::io::Io;
use sismo_rt::live::LiveView;
use sismo_rt::rt::{MemorySink, RtConfig, RtReport, Sink, run};
use sismo_rt::safety::SafetyLimits;
use std::sync::atomic::AtomicBool;

/// Where each row goes: memory always, then the recorder and the view when
/// given. A row counts as taken when every sink took it. Allocation-free.
pub struct Sinks<'a> {
    /// The in-memory copy.
    pub memory: &'a mut MemorySink,
    /// The crash-safe recorder, if the run is recorded to disk.
    pub recorder: Option<&'a mut dyn Sink>,
    /// A live view's feed, if one is open.
    pub view: Option<&'a mut dyn Sink>,
}

impl Sink for Sinks<'_> {
    #[inline]
    fn push(&mut self, row: &[f64]) -> bool {
        let mut taken = self.memory.push(row);
        if let Some(r) = self.recorder.as_deref_mut() {
            taken &= r.push(row);
        }
        if let Some(v) = self.view.as_deref_mut() {
            taken &= v.push(row);
        }
        taken
    }
}

/// How to play: the loop's timing, the supervisor's limits, the operator's stop.
pub struct RtPlay<'a> {
    /// Period, real-time requests and waiting.
    pub cfg: RtConfig,
    /// The safety supervisor's limits.
    pub limits: SafetyLimits,
    /// Set by the operator (Ctrl-C, the dashboard's Stop): a controlled abort at
    /// the next tick.
    pub stop: &'a AtomicBool,
}

/// What a play gave: the loop's report and every row it kept in memory.
pub struct Played {
    /// Timing, set-up, ticks, the abort if any.
    pub report: RtReport,
    /// The rows, in [`CHANNELS`](sismo_rt::rt::CHANNELS) order.
    pub memory: MemorySink,
}

/// Plays `ctrl` on `io` in real time. A view is told the run's start and end
/// (`what` names it); the recorder, if given, gets every row as the memory does.
pub fn play_realtime(
    io: &mut dyn Io,
    ctrl: &mut dyn Controller,
    what: &str,
    p: RtPlay<'_>,
    view: Option<&mut dyn LiveView>,
    recorder: Option<&mut dyn Sink>,
) -> Played {
    let fs = 1.0 / p.cfg.period.as_secs_f64();
    let mut memory = MemorySink::with_capacity(p.limits.max_run_ticks(ctrl.ticks()));
    let report = match view {
        Some(view) => {
            view.begin(what, fs, ctrl.ticks(), &p.limits);
            let report = {
                let mut sinks = Sinks {
                    memory: &mut memory,
                    recorder: recorder.map(|r| r as &mut dyn Sink),
                    view: Some(view.sink()),
                };
                run(io, ctrl, p.cfg, &mut sinks, p.limits, p.stop)
            };
            view.end(&report.abort_text().unwrap_or_else(|| "completed".into()));
            report
        }
        None => {
            let mut sinks = Sinks {
                memory: &mut memory,
                recorder: recorder.map(|r| r as &mut dyn Sink),
                view: None,
            };
            run(io, ctrl, p.cfg, &mut sinks, p.limits, p.stop)
        }
    };
    Played { report, memory }
}
