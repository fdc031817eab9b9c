//! The controllers a design builds compute their feedforward before the run: what
//! they give each tick must be, to the bit, what the same inverse and observer give
//! run online on the reference (the arithmetic the paper's Fig. 3 describes).

mod common;

use sismo_core::control::DisturbanceObserver;
use sismo_core::inverse::CausalInverse;
use sismo_core::plant::Twin;
use sismo_core::signal::band_limited_noise;
use sismo_lab::controllers::{ControllerKind, build};

#[test]
fn the_feedforward_computed_in_advance_is_the_online_inverse_to_the_bit() {
    let (params, design) = common::quick_design();
    let r: Vec<f64> = band_limited_noise(3000, 1000.0, 2.0, 45.0, 8)
        .unwrap()
        .iter()
        .map(|v| 2.0 * v)
        .collect();
    let inv = design.inverse("zmetc").unwrap();
    let preview = inv.preview;
    let dob = design
        .observer("zmetc")
        .unwrap()
        .expect("the design has one");
    for kind in [ControllerKind::Ffinv, ControllerKind::Proposed] {
        let mut ctrl = build(&design, kind, &r).unwrap();
        assert_eq!((ctrl.lead(), ctrl.ticks()), (preview, preview + r.len()));
        let mut online = CausalInverse::new(&inv).unwrap();
        let mut observer = DisturbanceObserver::new(&dob).unwrap();
        let mut twin = Twin::new(&params, 3).unwrap();
        let mut m = twin.step(0.0);
        // Past the run's end as well: the inverse rings on from its state there.
        for k in 0..ctrl.ticks() + 300 {
            let t = ctrl.step(k, &m);
            let ff = online.step(r.get(k).copied().unwrap_or(0.0));
            let want = match kind {
                ControllerKind::Proposed => observer.step(ff, m.accel),
                _ => ff,
            };
            assert_eq!(t.shaped.to_bits(), want.to_bits(), "{kind} at tick {k}");
            let target = k.checked_sub(preview).and_then(|j| r.get(j)).copied();
            assert_eq!(t.reference, target.unwrap_or(0.0), "{kind} at tick {k}");
            m = twin.step(t.command);
        }
    }
}
