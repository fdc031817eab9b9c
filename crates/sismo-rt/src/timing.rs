//! Time for the real-time loop: absolute-deadline periodic wake-ups, real-time
//! scheduling when permitted, and jitter statistics that cost no allocation.

use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};
use std::time::Duration;

const NANOS: i64 = 1_000_000_000;

fn now() -> TimeSpec {
    // CLOCK_MONOTONIC cannot fail on Linux; fall back to zero rather than panic.
    clock_gettime(ClockId::CLOCK_MONOTONIC).unwrap_or(TimeSpec::new(0, 0))
}

fn add_ns(t: TimeSpec, ns: i64) -> TimeSpec {
    let total = t.tv_sec() as i128 * NANOS as i128 + t.tv_nsec() as i128 + ns as i128;
    TimeSpec::new(
        (total / NANOS as i128) as i64,
        (total % NANOS as i128) as i64,
    )
}

fn diff_ns(a: TimeSpec, b: TimeSpec) -> i64 {
    (a.tv_sec() - b.tv_sec()) * NANOS + (a.tv_nsec() - b.tv_nsec())
}

/// How the loop waits for its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep to the deadline (`clock_nanosleep`, absolute): no CPU while waiting,
    /// wake-ups as late as the kernel's timer slack and the scheduler make them.
    Sleep,
    /// Sleep to `spin` before the deadline, then spin on the clock to it; the
    /// thread's timer slack is set to 1 ns. Costs `spin` of CPU per tick, buys
    /// wake-ups within microseconds of the deadline when the CPU is free.
    Hybrid {
        /// How long before the deadline the sleep ends.
        spin: Duration,
    },
}

impl WaitMode {
    /// The hybrid wait with the default spin for `period`: 300 µs, at most half a
    /// period. On the project's 2-core VM a sleep overshoots by more than 100 µs on
    /// about 1 % of ticks at 1 kHz (an idle vCPU wakes slowly), so a 100 µs spin left
    /// p99 at 70 µs; 300 µs brought it to 0 (BENCHMARKS.md).
    pub fn hybrid_for(period: Duration) -> Self {
        WaitMode::Hybrid {
            spin: Duration::from_micros(300).min(period / 2),
        }
    }

    /// `sleep` or `hybrid`.
    pub fn name(self) -> &'static str {
        match self {
            WaitMode::Sleep => "sleep",
            WaitMode::Hybrid { .. } => "hybrid",
        }
    }
}

/// A periodic timer on absolute deadlines (`clock_nanosleep(TIMER_ABSTIME)` on
/// CLOCK_MONOTONIC): lateness does not accumulate into drift.
#[derive(Debug)]
pub struct Periodic {
    period_ns: i64,
    next: TimeSpec,
    start: TimeSpec,
    spin_ns: i64,
}

/// Sets the calling thread's timer slack to 1 ns (the kernel's default is 50 µs,
/// which it may add to every sleep). Returns whether it took.
pub fn minimal_timer_slack() -> bool {
    nix::sys::prctl::set_timerslack(1).is_ok()
}

/// What one wake-up looked like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wake {
    /// How late the wake-up was against its deadline, ns (≥ 0).
    pub late_ns: i64,
    /// True if a whole period was missed (the deadline is then moved on, not queued).
    pub overrun: bool,
}

impl Periodic {
    /// A timer whose first deadline is one period from now, sleeping to each.
    pub fn new(period: Duration) -> Self {
        Self::with_wait(period, WaitMode::Sleep)
    }

    /// A timer whose first deadline is one period from now, waiting as `mode` says
    /// (the hybrid wait also sets the calling thread's timer slack to 1 ns).
    pub fn with_wait(period: Duration, mode: WaitMode) -> Self {
        let start = now();
        let period_ns = period.as_nanos().clamp(1, i64::MAX as u128) as i64;
        let spin_ns = match mode {
            WaitMode::Sleep => 0,
            WaitMode::Hybrid { spin } => {
                minimal_timer_slack();
                (spin.as_nanos() as i64).clamp(0, period_ns)
            }
        };
        Periodic {
            period_ns,
            next: add_ns(start, period_ns),
            start,
            spin_ns,
        }
    }

    /// Waits until the next deadline and reports the lateness. Allocation-free.
    #[inline]
    pub fn wait(&mut self) -> Wake {
        // Absolute deadline: a signal only interrupts the sleep, so sleep again.
        let wake = add_ns(self.next, -self.spin_ns);
        while let Err(nix::errno::Errno::EINTR) = clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &wake,
        ) {}
        if self.spin_ns > 0 {
            while diff_ns(now(), self.next) < 0 {
                std::hint::spin_loop();
            }
        }
        let t = now();
        let late = diff_ns(t, self.next).max(0);
        let overrun = late >= self.period_ns;
        self.next = add_ns(self.next, self.period_ns);
        if overrun {
            // Skip the missed deadlines instead of bursting through them.
            let missed = late / self.period_ns;
            self.next = add_ns(self.next, missed * self.period_ns);
        }
        Wake {
            late_ns: late,
            overrun,
        }
    }

    /// Time since the timer was made, s.
    pub fn elapsed_s(&self) -> f64 {
        diff_ns(now(), self.start) as f64 / NANOS as f64
    }
}

/// Histogram of durations with 1 µs bins up to 50 ms (and an overflow bin), made
/// once: wake-up lateness, or the work done per tick.
#[derive(Debug, Clone)]
pub struct JitterStats {
    bins: Vec<u32>,
    max_ns: i64,
    count: u64,
    overruns: u64,
}

/// Percentiles of the lateness, µs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JitterSummary {
    /// Ticks measured.
    pub ticks: u64,
    /// Median lateness.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Wake-ups a whole period late or more.
    pub overruns: u64,
}

impl Default for JitterStats {
    fn default() -> Self {
        Self::new()
    }
}

impl JitterStats {
    const BINS: usize = 50_001;

    /// An empty histogram (the only allocation).
    pub fn new() -> Self {
        JitterStats {
            bins: vec![0; Self::BINS],
            max_ns: 0,
            count: 0,
            overruns: 0,
        }
    }

    /// Records one wake-up. Allocation-free.
    #[inline]
    pub fn record(&mut self, w: Wake) {
        let us = (w.late_ns / 1000).clamp(0, Self::BINS as i64 - 1) as usize;
        self.bins[us] = self.bins[us].saturating_add(1);
        self.max_ns = self.max_ns.max(w.late_ns);
        self.count += 1;
        if w.overrun {
            self.overruns += 1;
        }
    }

    /// Overruns so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    fn percentile(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = (p * self.count as f64).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            acc += c as u64;
            if acc >= target {
                return i as f64;
            }
        }
        (Self::BINS - 1) as f64
    }

    /// p50 / p99 / p99.9 / max and overruns.
    pub fn summary(&self) -> JitterSummary {
        JitterSummary {
            ticks: self.count,
            p50_us: self.percentile(0.5),
            p99_us: self.percentile(0.99),
            p999_us: self.percentile(0.999),
            max_us: self.max_ns as f64 / 1000.0,
            overruns: self.overruns,
        }
    }
}

/// What real-time set-up succeeded.
#[derive(Debug, Clone, PartialEq)]
pub struct RtSetup {
    /// SCHED_FIFO granted.
    pub fifo: bool,
    /// Memory locked (no page faults in the loop).
    pub memory_locked: bool,
    /// CPU the thread was pinned to.
    pub pinned_cpu: Option<usize>,
    /// Warnings for what could not be had (printed, and kept in the summary).
    pub warnings: Vec<String>,
}

/// Tries SCHED_FIFO at `priority` (1–99), mlockall and pinning to the last CPU, for
/// the calling thread; falls back to normal scheduling with a warning for each part
/// that is not permitted (no CAP_SYS_NICE / rtprio limit, no CAP_IPC_LOCK).
pub fn try_realtime(priority: u8, fifo: bool) -> RtSetup {
    let mut s = RtSetup {
        fifo: false,
        memory_locked: false,
        pinned_cpu: None,
        warnings: Vec::new(),
    };
    if fifo {
        use thread_priority::{
            RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
            set_thread_priority_and_policy, thread_native_id,
        };
        let p = ThreadPriority::Crossplatform(priority.clamp(1, 99).try_into().unwrap_or_default());
        match set_thread_priority_and_policy(
            thread_native_id(),
            p,
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        ) {
            Ok(()) => s.fifo = true,
            Err(e) => s.warnings.push(format!(
                "SCHED_FIFO not permitted ({e:?}); running at normal priority (grant CAP_SYS_NICE or an rtprio limit)"
            )),
        }
        match nix::sys::mman::mlockall(
            nix::sys::mman::MlockAllFlags::MCL_CURRENT | nix::sys::mman::MlockAllFlags::MCL_FUTURE,
        ) {
            Ok(()) => s.memory_locked = true,
            Err(e) => s.warnings.push(format!(
                "mlockall failed ({e}); page faults may add latency"
            )),
        }
        if let Some(ids) = core_affinity::get_core_ids()
            && let Some(last) = ids.last()
        {
            if core_affinity::set_for_current(*last) {
                s.pinned_cpu = Some(last.id);
            } else {
                s.warnings.push("could not pin the loop to a CPU".into());
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_histogram() {
        let mut j = JitterStats::new();
        for us in 0..1000 {
            j.record(Wake {
                late_ns: us * 1000,
                overrun: false,
            });
        }
        let s = j.summary();
        assert_eq!(s.ticks, 1000);
        assert_eq!(s.p50_us, 499.0);
        assert_eq!(s.p99_us, 989.0);
        assert_eq!(s.p999_us, 998.0);
        assert_eq!(s.max_us, 999.0);
    }

    #[test]
    fn the_hybrid_wait_keeps_its_deadlines_and_never_wakes_early() {
        // The k-th wake-up comes no earlier than k periods after the start: the
        // sleep ends a spin before the deadline and the spin must take it the rest of
        // the way (the lateness figure clamps at 0 and cannot show an early wake).
        let period = Duration::from_millis(1);
        let mut p = Periodic::with_wait(period, WaitMode::hybrid_for(period));
        for k in 1..=100 {
            p.wait();
            let e = p.elapsed_s();
            assert!(
                e >= k as f64 * 1e-3,
                "wake-up {k} at {e:.6} s, before its deadline"
            );
        }
        assert_eq!(
            WaitMode::hybrid_for(Duration::from_micros(100)),
            WaitMode::Hybrid {
                spin: Duration::from_micros(50)
            }
        );
    }

    #[test]
    fn periodic_timer_keeps_its_deadlines() {
        // 50 ticks of 2 ms: the total time is 100 ms plus at most one late wake-up,
        // however late single wake-ups are (absolute deadlines do not drift).
        let mut p = Periodic::new(Duration::from_millis(2));
        let mut j = JitterStats::new();
        for _ in 0..50 {
            j.record(p.wait());
        }
        let e = p.elapsed_s();
        assert!(e >= 0.1, "{e}");
        assert_eq!(j.summary().ticks, 50);
    }
}
