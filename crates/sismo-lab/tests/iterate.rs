//! Drive iteration on the twin: it converges, it reverts when a run diverges, it
//! stops by its rules, and it never plays a drive beyond the rig's limits.

mod common;

use sismo_core::plant::LimitParams;
use sismo_core::signal::{G, Level, random};
use sismo_lab::LabError;
use sismo_lab::controllers::{ControllerKind, initial_drive};
use sismo_lab::iterate::{IterateSettings, Limiter, Step, Target, check_drive, iterate};
use sismo_lab::table::{Table, TwinTable};
use sismo_rt::controller::Controller;
use sismo_rt::offline::RunRecord;

fn random_reference(seconds: f64) -> Vec<f64> {
    random(1000.0, seconds, 2.0, 45.0, Level::Peak(0.5 * G), 0.5, 1).unwrap()
}

/// The twin, with what it reports changed from the `after`-th play on (up to,
/// not including, the `until`-th).
struct Altered {
    twin: TwinTable,
    plays: usize,
    after: usize,
    until: usize,
    accel_gain: f64,
    limits_scale: f64,
}

impl Altered {
    fn new(twin: TwinTable) -> Self {
        Altered {
            twin,
            plays: 0,
            after: usize::MAX,
            until: usize::MAX,
            accel_gain: 1.0,
            limits_scale: 1.0,
        }
    }
}

impl Table for Altered {
    fn fs(&self) -> f64 {
        self.twin.fs()
    }
    fn limits(&self) -> LimitParams {
        let l = self.twin.limits();
        LimitParams {
            stroke_m: l.stroke_m * self.limits_scale,
            velocity_m_per_s: l.velocity_m_per_s * self.limits_scale,
            accel_m_s2: l.accel_m_s2 * self.limits_scale,
        }
    }
    fn source(&self) -> sismo_lab::design::RigSource {
        self.twin.source()
    }
    fn twin_params(&self) -> Option<&sismo_core::plant::RigParams> {
        self.twin.twin_params()
    }
    fn piston_area_m2(&self) -> f64 {
        self.twin.piston_area_m2()
    }
    fn sensing_path(&self) -> sismo_core::sensing::SensingPath {
        self.twin.sensing_path()
    }
    fn offline_twin(&self) -> Option<sismo_lab::table::TwinTable> {
        None
    }
    fn play(
        &mut self,
        ctrl: &mut dyn Controller,
        noise_seed: u64,
        what: &str,
    ) -> Result<RunRecord, LabError> {
        let mut r = self.twin.play(ctrl, noise_seed, what)?;
        if (self.after..self.until).contains(&self.plays) {
            r.accel.iter_mut().for_each(|a| *a *= self.accel_gain);
        }
        self.plays += 1;
        Ok(r)
    }
}

#[test]
fn iteration_brings_the_platform_closer_and_keeps_the_best_drive() {
    let (params, d) = common::quick_design();
    let mut table = TwinTable {
        params,
        ..common::default_table()
    };
    let r = random_reference(10.0);
    let out = iterate(
        &mut table,
        &d,
        ControllerKind::Precision,
        &r,
        &IterateSettings::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(out.iterations.len(), 4, "{}", out.stop);
    assert!(out.stop.contains("maximum of 3"), "{}", out.stop);
    let t = |i: usize| out.iterations[i].summary.rms_index_true_accel.unwrap();
    let best = &out.iterations[out.best];
    // Seen: true 9.6 % → 6.5 % after three iterations; sensed 9.8 % → 6.6 %.
    assert!(t(out.best) < 0.8 * t(0), "{} vs {}", t(out.best), t(0));
    assert!(best.rms_index_sensed < 0.8 * out.iterations[0].rms_index_sensed);
    assert!(
        out.iterations
            .iter()
            .all(|i| best.rms_index_sensed <= i.rms_index_sensed)
    );
    assert_eq!(out.drive.len(), r.len());
    assert_eq!(out.motion.len(), r.len());
    // The first drive is precision's own; the best one is not.
    let d0 = initial_drive(&d, ControllerKind::Precision, &r).unwrap();
    assert!(out.drive.iter().zip(&d0).any(|(a, b)| a != b));
    // The floor: the sensing path's 11 % on this reference, and 2 mg of noise.
    let f = out.floor;
    assert!(f.sensing > 0.09 && f.sensing < 0.13, "{f:?}");
    assert!(
        (f.still_rms_m_s2 - 0.002 * G).abs() < 0.3 * 0.002 * G,
        "{f:?}"
    );
    assert!((f.noise_floor - f.sensing.hypot(f.noise)).abs() < 1e-12);
    // Every run's error budget adds up to its indices (sensed, and true on the twin),
    // split at the learning band and by octave up to fs/2.
    let (lo, hi) = out.learning_band_hz;
    assert!(
        lo > 0.0 && lo < 2.0 && hi > 45.0 && hi <= 400.0,
        "{lo}–{hi}"
    );
    let rss = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
    for it in &out.iterations {
        let b = it.residual.as_ref().expect("a finite run has its budget");
        let parts = [b.below, b.learned, b.above];
        assert_eq!((b.below.hi_hz, b.learned.lo_hz), (lo, lo));
        assert_eq!(
            (b.learned.hi_hz, b.above.lo_hz, b.above.hi_hz),
            (hi, hi, 500.0)
        );
        let sensed = rss(&mut parts.iter().map(|p| p.sensed));
        assert!(
            (sensed - it.rms_index_sensed).abs() < 1e-9,
            "{sensed} vs {}",
            it.rms_index_sensed
        );
        let truth = rss(&mut parts.iter().map(|p| p.truth.unwrap()));
        // (The summary's index also counts the controller's lead-in ticks, whose
        // share depends on the run: 2.8e-6 of it seen.)
        let t = it.summary.rms_index_true_accel.unwrap();
        assert!((truth - t).abs() < 1e-5 * t, "{truth} vs {t}");
        let oct = rss(&mut b.octaves.iter().map(|p| p.sensed));
        assert!((oct - it.rms_index_sensed).abs() < 1e-9);
        let edges: Vec<f64> = b.octaves.iter().map(|o| o.lo_hz).collect();
        assert_eq!(
            edges,
            [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0]
        );
        assert_eq!(b.octaves.last().map(|o| o.hi_hz), Some(500.0));
    }
    // What the iterations correct is what falls: the part inside the learning band.
    let inside = |i: usize| out.iterations[i].residual.as_ref().unwrap().learned.sensed;
    assert!(
        inside(out.best) < 0.5 * inside(0),
        "{} vs {}",
        inside(out.best),
        inside(0)
    );
}

#[test]
fn a_run_that_diverges_reverts_to_the_best_drive_and_stops() {
    let (params, d) = common::quick_design();
    // From the third play (the still test and iteration 0 come first) the table
    // reports its acceleration upside down: the learned drive is then wrong.
    let mut table = Altered::new(TwinTable {
        params,
        ..common::default_table()
    });
    table.after = 2;
    table.accel_gain = -1.0;
    let r = random_reference(6.0);
    let out = iterate(
        &mut table,
        &d,
        ControllerKind::Precision,
        &r,
        &IterateSettings::default(),
        &mut |_| {},
    )
    .unwrap();
    assert!(out.stop.contains("diverged"), "{}", out.stop);
    assert_eq!(out.iterations.len(), 2);
    assert_eq!(out.best, 0);
    let d0 = initial_drive(&d, ControllerKind::Precision, &r).unwrap();
    assert_eq!(out.drive, d0, "the best drive is the first one");
}

#[test]
fn the_stop_rules_end_the_iteration() {
    let (params, d) = common::quick_design();
    let table = || TwinTable {
        params: params.clone(),
        ..common::default_table()
    };
    let r = random_reference(6.0);
    let run = |s: IterateSettings| {
        iterate(
            &mut table(),
            &d,
            ControllerKind::Precision,
            &r,
            &s,
            &mut |_| {},
        )
        .unwrap()
    };
    // A target already met by the first run.
    let o = run(IterateSettings {
        target: Some(Target::RmsIndex(0.5)),
        ..IterateSettings::default()
    });
    assert_eq!(o.iterations.len(), 1);
    assert!(o.stop.contains("target"), "{}", o.stop);
    let o = run(IterateSettings {
        target: Some(Target::Srs(0.5)),
        ..IterateSettings::default()
    });
    assert_eq!(o.iterations.len(), 1, "{}", o.stop);
    // The maximum count.
    let o = run(IterateSettings {
        iterations: 1,
        ..IterateSettings::default()
    });
    assert_eq!(o.iterations.len(), 2);
    assert!(o.stop.contains("maximum of 1"), "{}", o.stop);
    // No improvement: a gain too small to move the drive.
    let o = run(IterateSettings {
        gain: 1e-4,
        iterations: 10,
        ..IterateSettings::default()
    });
    assert_eq!(o.iterations.len(), 3, "{}", o.stop);
    assert!(o.stop.contains("no improvement"), "{}", o.stop);
    // Level scheduling: a quarter, a half, then full level; only full level counts.
    let o = run(IterateSettings {
        start_level: 0.25,
        iterations: 3,
        ..IterateSettings::default()
    });
    let levels: Vec<f64> = o.iterations.iter().map(|i| i.level).collect();
    assert_eq!(levels, vec![0.25, 0.5, 1.0, 1.0]);
    assert!(o.best >= 2);
    // Settings out of range are refused.
    for bad in [
        IterateSettings {
            gain: 0.0,
            ..IterateSettings::default()
        },
        IterateSettings {
            start_level: 1.5,
            ..IterateSettings::default()
        },
        IterateSettings {
            iterations: 51,
            ..IterateSettings::default()
        },
    ] {
        let e = iterate(
            &mut table(),
            &d,
            ControllerKind::Precision,
            &r,
            &bad,
            &mut |_| {},
        );
        // A named setting, which a front end shows as its own option.
        assert!(
            matches!(
                e,
                Err(LabError::Setting {
                    name: "gain" | "start_level" | "iterations",
                    ..
                })
            ),
            "{e:?}"
        );
    }
}

#[test]
fn a_drive_beyond_the_rig_s_limits_is_never_played() {
    let (params, d) = common::quick_design();
    let mut table = Altered::new(TwinTable {
        params,
        ..common::default_table()
    });
    // A rig with a tenth of the limits: the first drive already does not fit.
    table.limits_scale = 0.1;
    let r = random_reference(6.0);
    match iterate(
        &mut table,
        &d,
        ControllerKind::Precision,
        &r,
        &IterateSettings::default(),
        &mut |_| {},
    ) {
        Err(LabError::Refused(m)) => {
            assert!(
                m.contains("was not played") && m.contains("would fit"),
                "{m}"
            );
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // Only the still test moved the table.
    assert_eq!(table.plays, 1);
    let lim = table.limits();
    let e = check_drive(&d, ControllerKind::Precision, &r, &lim).unwrap_err();
    assert!(e.to_string().contains("scaled by 0."), "{e}");
}

#[test]
fn the_learning_band_stays_where_the_sensor_tells_the_platform() {
    // A design whose model holds to 400 Hz: the iteration would learn up to there.
    let (params, mut d) = common::quick_design();
    d.identification.band_hz = [2.0, 400.0];
    let r = random_reference(4.0);
    let band_of = |d: &sismo_lab::design::Design| {
        let mut table = TwinTable {
            params: params.clone(),
            ..common::default_table()
        };
        let s = IterateSettings {
            iterations: 0,
            ..IterateSettings::default()
        };
        let mut said = String::new();
        let out = iterate(&mut table, d, ControllerKind::Precision, &r, &s, &mut |m| {
            said.push_str(m)
        })
        .unwrap();
        (out.learning_band_hz, said)
    };
    // Accelerometer on the rod, platform aimed at: kept below 0.7 × the joint's
    // frequency (138 Hz on the default rig), and said so.
    let j = d
        .sensing
        .path
        .joint
        .expect("the default rig's accelerometer is on the rod");
    let fj = (j.stiffness_n_per_m / j.platform_kg).sqrt() / (2.0 * std::f64::consts::PI);
    let ((_, hi), said) = band_of(&d);
    assert!(
        (hi - 0.7 * fj).abs() < 1e-9,
        "{hi} Hz against the joint's {fj} Hz"
    );
    assert!(
        said.contains("kept below 0.7 × the joint's frequency"),
        "{said}"
    );
    // The sensor tracked instead: the platform is not aimed at, nothing is kept back.
    let mut sensor = d.clone();
    sensor.sensing.track = sismo_lab::design::Track::Sensor;
    assert_eq!(band_of(&sensor).0.1, 400.0);
    // An accelerometer on the platform tells its motion up to 0.45·fs.
    let mut platform = d.clone();
    platform.sensing.path.joint = None;
    let ((_, hi), said) = band_of(&platform);
    assert_eq!(hi, 400.0);
    assert!(!said.contains("kept below"), "{said}");
}

/// A correction whose drive would go beyond the learning limits (95 % of the
/// rig's) is scaled until it fits: on a rig whose limits leave the first drive
/// 0.3 % of room below that share, some step is played at a share below 1, its
/// octaves say `limits`, and the drive kept fits the learning limits.
#[test]
fn a_correction_that_does_not_fit_is_scaled_until_it_does() {
    let (params, d) = common::quick_design();
    let r = random_reference(6.0);
    let twin = || TwinTable {
        params: params.clone(),
        ..common::default_table()
    };
    let lim = twin().limits();
    let d0 = initial_drive(&d, ControllerKind::Precision, &r).unwrap();
    let g = sismo_lab::controllers::commanded_generator(
        d.tvc.gsig,
        d.generator_inverse,
        ControllerKind::Precision,
    );
    let room = sismo_core::control::preview_limits(
        &d0,
        d.fs,
        g,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .unwrap()
    .scale_to_fit;
    let mut table = Altered::new(twin());
    table.limits_scale = 1.0 / (0.947 * room);
    let out = iterate(
        &mut table,
        &d,
        ControllerKind::Precision,
        &r,
        &IterateSettings::default(),
        &mut |_| {},
    )
    .unwrap();
    let scaled: Vec<&sismo_lab::iterate::Correction> = out
        .iterations
        .iter()
        .filter_map(|i| i.correction.as_ref())
        .filter(|c| c.scale < 1.0)
        .collect();
    assert!(!scaled.is_empty(), "{}", out.stop);
    for c in &scaled {
        assert!(
            c.bands
                .iter()
                .any(|b| b.limited_by == Some(Limiter::Limits)),
            "{c:?}"
        );
        assert!(c.scale >= 1.0 / 16.0);
    }
    let lim = table.limits();
    let learn =
        sismo_lab::iterate::learning_limits(&d, ControllerKind::Precision, &d0, &lim).unwrap();
    assert!((learn.stroke_m / lim.stroke_m - 0.95).abs() < 1e-12);
    assert!(check_drive(&d, ControllerKind::Precision, &out.drive, &learn).is_ok());
}

/// After a run worse than the best the next motion is half way back toward the
/// best with the gain halved; two runs in a row no better than the best end the
/// iteration with the best drive kept.
#[test]
fn a_worse_run_is_answered_by_a_smaller_step_and_two_end_the_iteration() {
    let (params, d) = common::quick_design();
    let r = random_reference(6.0);
    let twin = || TwinTable {
        params: params.clone(),
        ..common::default_table()
    };
    let settings = IterateSettings {
        iterations: 8,
        ..IterateSettings::default()
    };
    // Iteration 1 (the third play: the still test and iteration 0 come first)
    // reads 10 % high: worse than iteration 0, not a divergence.
    let mut once = Altered::new(twin());
    once.after = 2;
    once.until = 3;
    once.accel_gain = 1.10;
    let out = iterate(
        &mut once,
        &d,
        ControllerKind::Precision,
        &r,
        &settings,
        &mut |_| {},
    )
    .unwrap();
    let it = &out.iterations;
    assert!(
        it[1].rms_index_sensed > it[0].rms_index_sensed,
        "{}",
        out.stop
    );
    assert!(it[1].correction.is_none(), "no correction learnt from it");
    assert_eq!(it[2].step, Step::Halved);
    let g1 = it[0].correction.as_ref().unwrap().gain;
    let g2 = it[2].correction.as_ref().map(|c| c.gain).unwrap_or(0.0);
    assert!(
        (g2 - 0.5 * g1).abs() < 1e-12 || g2 < 0.5 * g1,
        "{g1} then {g2}"
    );
    assert!(it[2].rms_index_sensed < it[1].rms_index_sensed);
    // Said in a sentence: which run, where the rise was, what followed.
    let why = sismo_lab::iterate::why_worse(&out);
    assert!(
        why.iter()
            .any(|w| w.starts_with("Iteration 1 was worse than iteration 0")
                && w.contains("most of the rise was in")
                && w.contains("half way back")),
        "{why:?}"
    );
    assert!(
        !why.iter().any(|w| w.starts_with("Iteration 2 was worse")),
        "{why:?}"
    );
    // Every run from iteration 1 on reads 10 % high: no run beats iteration 0.
    let mut always = Altered::new(twin());
    always.after = 2;
    always.accel_gain = 1.10;
    let out = iterate(
        &mut always,
        &d,
        ControllerKind::Precision,
        &r,
        &settings,
        &mut |_| {},
    )
    .unwrap();
    assert!(out.stop.contains("no improvement for two"), "{}", out.stop);
    assert_eq!(out.best, 0);
    assert_eq!(out.iterations.len(), 3, "{}", out.stop);
    assert_eq!(out.iterations[1].step, Step::Correction);
    assert_eq!(out.iterations[2].step, Step::Halved);
    let d0 = initial_drive(&d, ControllerKind::Precision, &r).unwrap();
    assert_eq!(out.drive, d0, "the best drive is the first one");
}
