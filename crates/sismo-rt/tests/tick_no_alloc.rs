//! One tick of the real-time loop — controller, safety check, I/O with the twin,
//! recording, timing statistics — allocates nothing.

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use sismo_core::control::Gsig;
use sismo_core::control::Tvc;
use sismo_core::control::tvc_tune::{TuneMode, tune_rig};
use sismo_core::plant::{RigParams, Twin};
use sismo_rt::offline::{Controller, TvcController};
use sismo_rt::recorder::Recorder;
use sismo_rt::rt::{Io, TwinIo};
use sismo_rt::safety::{SafetyLimits, Supervisor};
use sismo_rt::timing::{JitterStats, Wake};
use std::time::Duration;

#[global_allocator]
static A: AllocDisabler = AllocDisabler;

#[test]
fn a_tick_allocates_nothing() {
    let p = RigParams::default();
    let (cfg, _) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).unwrap();
    let reference: Vec<f64> = (0..3000).map(|k| (0.03 * k as f64).sin()).collect();
    let mut ctrl = TvcController::new(Tvc::new(cfg).unwrap(), &reference);
    let mut io = TwinIo {
        twin: Twin::new(&p, 1).unwrap(),
    };
    let dir = std::env::temp_dir().join(format!("sismo-tick-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rec = Recorder::start(
        &dir.join("r.csv"),
        &["k", "u"],
        8192,
        Duration::from_millis(50),
    )
    .unwrap();
    let mut sup = Supervisor::new(SafetyLimits::for_rig(&p));
    let mut jitter = JitterStats::new();
    let mut m = io.exchange(0.0).unwrap();
    reset_violation_count();
    assert_no_alloc(|| {
        for k in 0..3000 {
            let w = Wake {
                late_ns: 1000,
                overrun: false,
            };
            jitter.record(w);
            ctrl.set_reference_scale(sup.reference_scale(k));
            let t = ctrl.step(k, &m);
            sup.check(k, &m, t.v_hat, reference[k], t.saturated, w, false);
            m = io.exchange(t.command).unwrap();
            rec.push(&[k as f64, t.command]);
        }
    });
    assert_eq!(violation_count(), 0);
    rec.finish().unwrap();
    let _ = std::fs::remove_dir_all(dir);
}
