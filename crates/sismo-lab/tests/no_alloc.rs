//! Allocation-freedom of what runs each tick: every controller's step, and the real
//! loop `sismo_rt::rt::run` itself — with the in-process twin and with the UDP
//! boundary — not a copy of its body.
//!
//! The rows go through `sismo_lab::realtime::Sinks`, the fan-out of every real-time
//! play.
//!
//! The checking allocator counts allocations made on this thread inside
//! `assert_no_alloc`. `rt::run` allocates while it sets up (statistics, the
//! real-time request), so its test compares a run of N ticks with one of 2N: any
//! allocation per tick makes the second count larger.

mod common;

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use sismo_core::plant::{RigParams, Twin};
use sismo_lab::controllers::{ControllerKind, available, build};
use sismo_lab::realtime::Sinks;
use sismo_rt::controller::Controller;
use sismo_rt::io::{Io, TwinIo};
use sismo_rt::live::live_feed;
use sismo_rt::rt::{MemorySink, RtConfig, run};
use sismo_rt::safety::{OverrunPolicy, SafetyLimits};
use sismo_rt::udp::{Key, LinkBudget, TwinServer, UdpIo};
use std::net::UdpSocket;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[global_allocator]
static ALLOC: AllocDisabler = AllocDisabler;

fn reference(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 2.0 * (0.05 * k as f64).sin() + (0.31 * k as f64).cos())
        .collect()
}

fn allocations_of_rt_run(
    io: &mut dyn Io,
    ctrl: &mut dyn Controller,
    params: &RigParams,
    ticks: usize,
) -> u32 {
    let mut memory = MemorySink::with_capacity(ticks + 2000);
    // The dashboard's live feed too, with no viewer draining it: its queue fills up
    // within the run and the rows past that are lost for the viewer, without an
    // allocation.
    let (mut live, feed) = live_feed(64);
    // The fan-out every real-time play uses (memory, recorder, view), here with the
    // memory and the view.
    let mut sink = Sinks {
        memory: &mut memory,
        recorder: None,
        view: Some(&mut live),
    };
    let stop = AtomicBool::new(false);
    let cfg = RtConfig {
        period: Duration::from_secs_f64(1.0 / params.simulation.sample_rate_hz),
        realtime: false,
        priority: 80,
        wait: sismo_rt::timing::WaitMode::Sleep,
    };
    let mut limits = SafetyLimits::for_rig(params);
    // No soft start: the test is about allocations, and short runs.
    limits.ramp_in_ticks = 0;
    // A busy machine may make ticks late; that must not end the run early.
    limits.overruns = OverrunPolicy::Record;
    reset_violation_count();
    let report = assert_no_alloc(|| run(io, ctrl, cfg, &mut sink, limits, &stop));
    assert!(report.abort.is_none(), "{:?}", report.abort_text());
    assert_eq!(report.ticks, ticks);
    assert_eq!(
        report.dropped, 0,
        "a full live feed counted as dropped rows"
    );
    assert_eq!(feed.lost() as usize, ticks - 64);
    violation_count()
}

#[test]
fn every_controller_step_and_the_real_loop_allocate_nothing() {
    let (params, design) = common::quick_design();
    let r = reference(3000);
    let kinds = available(&design);
    assert_eq!(kinds.len(), ControllerKind::ALL.len(), "{kinds:?}");

    // Each controller's step against the twin.
    for kind in &kinds {
        let mut ctrl = build(&design, *kind, &r).unwrap();
        let mut twin = Twin::new(&params, 3).unwrap();
        let mut m = twin.step(0.0);
        let mut acc = 0.0;
        reset_violation_count();
        assert_no_alloc(|| {
            // Past the run's end too, where a feedforward steps its inverse online.
            for k in 0..ctrl.ticks() + 200 {
                ctrl.set_reference_scale((k as f64 / 500.0).min(1.0));
                let t = ctrl.step(k, &m);
                acc += t.command;
                m = twin.step(t.command);
            }
            // Bad numbers neither panic nor allocate.
            let bad = sismo_core::plant::Measurement {
                accel: f64::NAN,
                disp: f64::INFINITY,
                ..m
            };
            acc += ctrl.step(0, &bad).command;
        });
        assert_eq!(violation_count(), 0, "{kind} allocated in its step");
        assert!(acc.is_finite(), "{kind}");
    }

    // rt::run itself with the in-process twin, for the paper's proposed controller
    // and for TVC.
    for kind in [ControllerKind::Proposed, ControllerKind::Tvc] {
        let count = |n: usize| {
            let rr = reference(n);
            let mut ctrl = build(&design, kind, &rr).unwrap();
            let ticks = ctrl.ticks();
            let mut io = TwinIo {
                twin: Twin::new(&params, 3).unwrap(),
            };
            allocations_of_rt_run(&mut io, ctrl.as_mut(), &params, ticks)
        };
        let (short, long) = (count(300), count(600));
        assert_eq!(
            short, long,
            "rt::run with {kind} on the twin allocates per tick ({short} allocations for 300 ticks, {long} for 600)"
        );
    }

    // rt::run over the UDP boundary against the twin served on loopback, with and
    // without a key (every datagram's MAC computed and checked in the loop).
    let count_udp = |n: usize, key: Option<Key>| {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = sock.local_addr().unwrap();
        let p2 = params.clone();
        let k2 = key.clone();
        let server = std::thread::spawn(move || {
            TwinServer::new(&p2, 3)
                .idle(Duration::from_secs(2))
                .key(k2)
                .serve(&sock)
                .unwrap()
        });
        let mut io = UdpIo::connect(addr, 7, Some(1000.0), LinkBudget::default(), key).unwrap();
        let rr = reference(n);
        let mut ctrl = build(&design, ControllerKind::Proposed, &rr).unwrap();
        let ticks = ctrl.ticks();
        let c = allocations_of_rt_run(&mut io, ctrl.as_mut(), &params, ticks);
        io.bye();
        server.join().unwrap();
        c
    };
    for key in [None, Some(Key::new(&[0x5a; 32]))] {
        let keyed = key.is_some();
        let (short, long) = (count_udp(300, key.clone()), count_udp(600, key));
        assert_eq!(
            short, long,
            "rt::run over UDP (keyed: {keyed}) allocates per tick ({short} for 300 ticks, {long} for 600)"
        );
    }
}
