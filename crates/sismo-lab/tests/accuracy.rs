//! Accuracy without iteration, through the library: the generator-inverting
//! `precision` controller against the paper's feedforward on El Centro (×0.5 time,
//! 0.5 g) and on a random reference, with the lab metrics every summary carries,
//! and what the design's choice of tracked share does. (The command line's own
//! part, a refused reference leaving no file behind, is in the binary's tests.)

use sismo_core::signal::{G, Level};
use sismo_lab::controllers::{ControllerKind, sensing_summary};
use sismo_lab::design::{Design, Track, ValidationRun};
use sismo_lab::procedure::{DesignSettings, design, run_controller};
use sismo_lab::reference::{Record, ReferenceSpec, Shape, build};
use sismo_lab::rig_file::load_rig;
use sismo_lab::summary::RunSummary;
use sismo_lab::table::TwinTable;

/// The twin of the embedded default rig, as `sismo design` and `sismo run` use it.
fn table() -> TwinTable {
    TwinTable {
        params: load_rig(None).unwrap(),
        description: "embedded default".into(),
    }
}

fn designed(track: Track) -> Design {
    let s = DesignSettings {
        track,
        ..DesignSettings::default()
    };
    design(&mut table(), &s, &mut |_| {}).unwrap().design
}

/// El Centro ×0.5 at 0.5 g, and 30 s of 2–45 Hz random at 0.5 g (seed 1).
fn references(fs: f64) -> (Vec<f64>, Vec<f64>) {
    let peak = Some(Level::Peak(0.5 * G));
    let record = ReferenceSpec {
        shape: Shape::Record(Record::ElCentro),
        level: peak,
        duration_s: 10.0,
        time_scale: 0.5,
        units: None,
    };
    let random = ReferenceSpec {
        shape: Shape::Random {
            band_hz: (2.0, 45.0),
            seed: 1,
        },
        level: peak,
        duration_s: 30.0,
        time_scale: 1.0,
        units: None,
    };
    (
        build(&record, fs).unwrap().values,
        build(&random, fs).unwrap().values,
    )
}

/// A run with `sismo run`'s noise seed.
fn run(d: &Design, kind: ControllerKind, r: &[f64]) -> RunSummary {
    run_controller(&mut table(), d, kind, r, 7).unwrap().summary
}

#[test]
fn precision_tracks_el_centro_and_its_spectrum() {
    // The default design (120 s identification), as the acceptance goals are stated.
    let d = designed(Track::Auto);
    let precision = d.precision.as_ref().unwrap();
    // Every candidate twice (friction compensated or not), then the best at ¾ and
    // ½ of the sensing path.
    let runs = &precision.runs;
    assert!(runs.len() >= 8);
    assert!(d.friction.as_ref().unwrap().fit.model.coulomb_n > 0.0);
    assert_eq!(d.sensing.track, Track::Auto);
    // The platform index each validation run estimates from its measurement through
    // the inverse sensing path (what a real table can know) is within a point of
    // the twin's truth (seen: 0.1–0.4 points above it).
    for r in runs {
        let (est, truth) = (
            r.rms_index_platform_estimate.unwrap(),
            r.rms_index_true.unwrap(),
        );
        assert!((est - truth).abs() < 0.01, "{r:?}");
    }
    // The share kept is the one whose larger index (measured, estimated platform)
    // is lowest among the three played.
    let share = d.sensing.share.unwrap();
    let worst = |r: &ValidationRun| r.rms_index.max(r.rms_index_platform_estimate.unwrap());
    let at = |s: f64| {
        runs.iter()
            .filter(|r| r.share.unwrap_or(1.0) == s)
            .min_by(|a, b| a.rms_index.total_cmp(&b.rms_index))
            .unwrap()
    };
    let (kept, others) = (worst(at(share)), [1.0, 0.75, 0.5].map(|s| worst(at(s))));
    assert!(
        others.iter().all(|o| kept <= *o),
        "{share}: {kept} vs {others:?}"
    );

    let (el_centro, random) = references(d.fs);
    let p = run(&d, ControllerKind::Precision, &el_centro);
    let f = run(&d, ControllerKind::Ffinv, &el_centro);
    let m = &p.metrics;
    let idx = m.rms_index.unwrap();
    let true_idx = m.rms_index_true.unwrap();
    // Seen: 0.113 measured, 0.102 true (precision) against 0.290 (the paper's
    // ffinv, generator in the loop); 0.17 before friction compensation and the
    // sensing path.
    assert!(
        idx <= 0.12 && true_idx <= 0.12,
        "precision {idx} / {true_idx}"
    );
    assert!(f.metrics.rms_index.unwrap() > idx + 0.12);
    assert_eq!(m.rms_index, p.rms_index);
    assert!(m.srs_within_10pct.unwrap() >= 0.9, "{m:?}");
    assert!(m.psd_within_3db.unwrap() >= 0.9, "{m:?}");
    assert!(m.correlation.unwrap() > 0.99, "{m:?}");
    assert!(m.peak_error.unwrap().abs() < 0.1, "{m:?}");
    let [lo, hi] = m.srs_band_hz.unwrap();
    assert!(lo >= 0.5 && hi <= 33.0);
    // The same inverse without friction compensation and the sensing path (the
    // generator still inverted) is clearly worse: both matter.
    let plain_kind = ControllerKind::parse(&format!("ffinv-{}", precision.inverse)).unwrap();
    let plain = run(&d, plain_kind, &el_centro);
    assert!(
        plain.metrics.rms_index_true.unwrap() > true_idx + 0.04,
        "{plain:?}"
    );
    // The sensing floors are reported: what a table whose sensor read its target
    // exactly would score on this record, measured and on the platform.
    let sensing = sensing_summary(&d, ControllerKind::Precision, &el_centro);
    let floor = sensing["floor"].as_f64().unwrap();
    assert!(floor > 0.0 && floor < 0.05, "{floor}");
    assert!(sensing["floor_true"].as_f64().unwrap() < 0.05, "{sensing}");
    assert_eq!(sensing["share"].as_f64(), Some(share));

    // Random 0.5 g, 2–45 Hz: both indices within 12 % (seen: 0.108 measured, 0.109
    // true). Tracking the platform alone leaves this broadband reference's whole
    // sensing path on the measured index (a platform that tracked exactly would
    // measure 11.3 % through the anti-alias filter and the joint).
    let r = run(&d, ControllerKind::Precision, &random);
    let (rm, rt) = (
        r.metrics.rms_index.unwrap(),
        r.metrics.rms_index_true.unwrap(),
    );
    assert!(rm <= 0.12 && rt <= 0.12, "random {rm} / {rt}");

    // Tracking the sensor or the platform instead trades the two (seen: sensor
    // 0.098 / 0.176, platform 0.122 / 0.097). Red if the sensing path were ignored
    // (the designs would then run alike).
    let by: Vec<(f64, f64, serde_json::Value)> = [Track::Sensor, Track::Platform]
        .into_iter()
        .map(|track| {
            let dt = designed(track);
            let s = run(&dt, ControllerKind::Precision, &random);
            (
                s.metrics.rms_index.unwrap(),
                s.metrics.rms_index_true.unwrap(),
                sensing_summary(&dt, ControllerKind::Precision, &random),
            )
        })
        .collect();
    let ((sm, st, s), (pm, pt, pl)) = (&by[0], &by[1]);
    assert!(
        *sm < pm - 0.01 && *st > pt + 0.04,
        "sensor {sm}/{st}, platform {pm}/{pt}"
    );
    // The balance lies between: measured below the platform's, true below the
    // sensor's, and its larger index below both of theirs.
    assert!(rm < *pm && rt < *st, "auto {rm}/{rt}");
    assert!(rm.max(rt) < pm.max(*pt) && rm.max(rt) < sm.max(*st));
    assert!(s["floor"].is_null());
    let pf = pl["floor"].as_f64().unwrap();
    assert!(pf > 0.09 && pf < 0.13 && *pm > pf, "{pf}");
}
