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
        // Paced by the clock on a machine that may be busy: overruns are counted,
        // not acted on, so the only abort is the operator's (the twin steps once
        // per command, so timing cannot change what it does).
        let limits = SafetyLimits {
            overruns: OverrunPolicy::Record,
            ..SafetyLimits::for_rig(&params)
        };
        let mut sink = MemorySink::with_capacity(limits.max_run_ticks(ctrl.ticks()));
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = Arc::clone(&stop);
        // The operator stops the run after 1.5 s.
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1500));
            s2.store(true, Ordering::Relaxed);
        });
        let report = run(
            &mut io,
            ctrl.as_mut(),
            RtConfig {
                period: Duration::from_millis(1),
                realtime: false,
                priority: 80,
                wait: sismo_rt::timing::WaitMode::Sleep,
            },
            &mut sink,
            limits,
            &stop,
        );
        t.join().unwrap();
        let (cause, k_stop) = report.abort.expect("the stop must abort the run");
        assert_eq!(cause, Abort::Operator, "{kind}");
        let acc = sink.column(ch::TABLE_ACCEL);
        let shaped = sink.column(ch::SHAPED);
        let n = acc.len();
        assert!(
            n >= k_stop + limits.ramp_out_ticks + limits.hold_ticks,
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
        let h0 = k_stop + limits.ramp_out_ticks + 100;
        let hold = rms(&acc[h0..(h0 + 300).min(n)]);
        assert!(
            hold < 0.1 * full,
            "{kind}: motion in the hold {hold:.3} vs full {full:.3} m/s²"
        );
        // The last command sent is zero.
        assert_eq!(*sink.column(ch::COMMAND).last().unwrap(), 0.0);
    }
}
