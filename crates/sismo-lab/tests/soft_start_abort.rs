//! Soft start and controlled abort for every controller, through the real loop
//! (`rt::run`, paced by the clock, the twin in-process): the supervisor's reference
//! scale reaches each controller, so the motion ramps in at the start and really
//! ramps down after an operator stop.

mod common;

use sismo_core::plant::Twin;
use sismo_lab::controllers::{available, build};
use sismo_rt::io::TwinIo;
use sismo_rt::rt::{MemorySink, RtConfig, ch, run};
use sismo_rt::safety::{Abort, OverrunPolicy, SafetyLimits};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// `rt::run` at 1 kHz, paced by the clock on a machine that may be busy: overruns are
/// counted, not acted on (the twin steps once per command, so timing cannot change
/// what it does). Returns the report, the recorded rows and the limits used.
fn paced_run(
    io: &mut dyn sismo_rt::io::Io,
    ctrl: &mut dyn sismo_rt::controller::Controller,
    params: &sismo_core::plant::RigParams,
    stop: &AtomicBool,
) -> (sismo_rt::rt::RtReport, MemorySink, SafetyLimits) {
    let limits = SafetyLimits {
        overruns: OverrunPolicy::Record,
        ..SafetyLimits::for_rig(params)
    };
    let mut sink = MemorySink::with_capacity(limits.max_run_ticks(ctrl.ticks()));
    let report = run(
        io,
        ctrl,
        RtConfig {
            period: Duration::from_millis(1),
            realtime: false,
            priority: 80,
            wait: sismo_rt::timing::WaitMode::Sleep,
        },
        &mut sink,
        limits,
        stop,
    );
    (report, sink, limits)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn every_controller_ramps_in_and_ramps_down_on_a_stop() {
    let (params, design) = common::quick_design();
    let fs = 1000.0;
    // 10 Hz sine of 0.3 g from the first sample: no taper, so only the soft start
    // can make the motion small at first.
    let r: Vec<f64> = (0..3000)
        .map(|k| 0.3 * 9.80665 * (2.0 * std::f64::consts::PI * 10.0 * k as f64 / fs).sin())
        .collect();
    for kind in available(&design) {
        let mut ctrl = build(&design, kind, &r).unwrap();
        let lead = ctrl.lead();
        let mut io = TwinIo {
            twin: Twin::new(&params, 5).unwrap(),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = Arc::clone(&stop);
        // The operator stops the run after 1.5 s (the only abort: overruns are
        // recorded).
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1500));
            s2.store(true, Ordering::Relaxed);
        });
        let (report, sink, limits) = paced_run(&mut io, ctrl.as_mut(), &params, &stop);
        t.join().unwrap();
        let (cause, k_stop) = report.abort.expect("the stop must abort the run");
        assert_eq!(cause, Abort::Operator, "{kind}");
        let acc = sink.column(ch::TABLE_ACCEL);
        let shaped = sink.column(ch::SHAPED);
        let n = acc.len();
        // After the stop: ramp-down, then hold, then the end (the phases last their
        // time on the clock; a tick that overran on a busy machine counts the
        // deadlines it skipped, so the tick counts may be a little short).
        let phase = sink.column(ch::PHASE);
        let first = |code: f64| phase.iter().position(|p| *p == code);
        let (Some(r0), Some(h_start)) = (first(1.0), first(2.0)) else {
            panic!("{kind}: no ramp-down and hold after the stop: phases {phase:?}");
        };
        assert!(r0 >= k_stop && h_start > r0, "{kind}");
        assert!(
            n - r0 >= (limits.ramp_out_ticks + limits.hold_ticks) / 2,
            "{kind}: the loop stopped before ramping down and holding ({n} ticks)"
        );
        // Soft start: the first 50 ms after the pre-actuation move far less than
        // the full-scale motion before the stop.
        let full = rms(&acc[lead + 700..k_stop.min(lead + 1400)]);
        let start = rms(&acc[lead..lead + 50]);
        assert!(
            start < 0.2 * full,
            "{kind}: soft start {start:.3} vs full {full:.3} m/s²"
        );
        let shaped_full = rms(&shaped[lead + 700..k_stop.min(lead + 1400)]);
        assert!(rms(&shaped[lead..lead + 50]) < 0.2 * shaped_full, "{kind}");
        // Ramp-down: in the hold after the ramp the table is nearly still.
        let h0 = h_start + 100;
        let hold = rms(&acc[h0..(h0 + 300).min(n)]);
        assert!(
            hold < 0.1 * full,
            "{kind}: motion in the hold {hold:.3} vs full {full:.3} m/s²"
        );
        // The last command sent is zero.
        assert_eq!(*sink.column(ch::COMMAND).last().unwrap(), 0.0);
    }
}

/// The displacement sensor freezes in the middle of a run: the supervisor names it
/// within its persistence time and the run ramps down, holds and stops.
#[test]
fn a_frozen_displacement_sensor_aborts_the_run() {
    use sismo_core::plant::Measurement;
    use sismo_rt::io::{Io, IoFault};
    struct Freezing {
        inner: TwinIo,
        k: usize,
        at: usize,
        held: f64,
    }
    impl Io for Freezing {
        fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault> {
            let mut m = self.inner.exchange(command)?;
            self.k += 1;
            if self.k == self.at {
                self.held = m.disp;
            }
            if self.k >= self.at {
                m.disp = self.held;
            }
            Ok(m)
        }
        fn name(&self) -> &'static str {
            "freezing twin"
        }
        fn fs(&self) -> f64 {
            self.inner.fs()
        }
    }
    let (params, design) = common::quick_design();
    let fs = 1000.0;
    // 2 Hz, 0.3 g: a displacement reference of about 19 mm amplitude.
    let r: Vec<f64> = (0..4000)
        .map(|k| 0.3 * 9.80665 * (2.0 * std::f64::consts::PI * 2.0 * k as f64 / fs).sin())
        .collect();
    let mut ctrl = build(&design, sismo_lab::controllers::ControllerKind::Tvc, &r).unwrap();
    let at = 1500;
    let mut io = Freezing {
        inner: TwinIo {
            twin: Twin::new(&params, 5).unwrap(),
        },
        k: 0,
        at,
        held: 0.0,
    };
    let (report, sink, limits) =
        paced_run(&mut io, ctrl.as_mut(), &params, &AtomicBool::new(false));
    let (cause, k) = report.abort.expect("a frozen sensor must abort the run");
    assert!(
        matches!(cause, Abort::SensorStuck("displacement sensor", _, _)),
        "{cause}"
    );
    let persistence = limits.still_ticks as usize;
    assert!(
        k >= at + persistence - 5 && k <= at + persistence + 5,
        "named at tick {k}, frozen at {at}"
    );
    let phase = sink.column(ch::PHASE);
    assert!(phase.contains(&1.0) && phase.contains(&2.0));
    assert_eq!(*sink.column(ch::COMMAND).last().unwrap(), 0.0);
}
