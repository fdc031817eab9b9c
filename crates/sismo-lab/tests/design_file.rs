//! The design file: a saved design replays bit for bit, a bad one is refused with
//! the reason, and the measured tuning finds the twin's oil column without reading
//! its parameters.

#[macro_use]
mod common;

use sismo_core::plant::linearise;
use sismo_lab::LabError;
use sismo_lab::controllers::{ControllerKind, available, build};
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignSettings, FRICTION_SUFFIX, compare, design, run_controller};
use sismo_lab::table::{Table, TwinTable};

fn reference() -> Vec<f64> {
    (0..4000)
        .map(|k| {
            let t = k as f64 / 1000.0;
            let env = (t / 0.5).min(1.0) * ((4.0 - t) / 0.5).clamp(0.0, 1.0);
            env * (3.0 * (2.0 * std::f64::consts::PI * 7.0 * t).sin()
                + 2.0 * (2.0 * std::f64::consts::PI * 23.0 * t).sin())
        })
        .collect()
}

#[test]
fn a_saved_design_replays_bit_for_bit_on_every_controller() {
    let (params, d) = common::quick_design();
    let dir = tempfile_dir("replay");
    let path = dir.join("design.json");
    d.save(&path).unwrap();
    let back = Design::load(&path).unwrap();
    assert_eq!(back, d, "the file must read back to the same numbers");
    let r = reference();
    let mut table = TwinTable {
        params,
        ..common::default_table()
    };
    for kind in available(&d) {
        let a = run_controller(&mut table, &d, kind, &r, 7).unwrap();
        let b = run_controller(&mut table, &back, kind, &r, 7).unwrap();
        assert_eq!(a.record, b.record, "{kind}");
        assert!(a.summary.rms_index.unwrap().is_finite());
        // The feedforward's preview is the pre-actuation of the run.
        let friction = kind == ControllerKind::Precision && d.precision.as_ref().unwrap().friction;
        let want = kind
            .inverse_in(&d)
            .map(|i| match friction {
                true => {
                    d.friction
                        .as_ref()
                        .unwrap()
                        .inverse(&i, d.fs)
                        .unwrap()
                        .preview
                }
                false => d.inverse(&i).unwrap().preview,
            })
            .unwrap_or(0);
        assert_eq!(a.record.lead, want, "{kind}");
        assert_eq!(a.record.t.len(), r.len() + want);
    }
    let _ = std::fs::remove_dir_all(dir);
}

fn tempfile_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sismo-lab-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn precision_runs_the_candidate_that_measured_best() {
    let (_, d) = common::quick_design();
    let p = d
        .precision
        .as_ref()
        .expect("the design validated its feedforwards");
    // Every candidate twice: as identified, and friction compensated; when a friction
    // candidate wins, its correction is also tried a sample early and one or two late;
    // then the best again at ¾ and ½ of the sensing path (track auto).
    assert!(d.friction.is_some());
    let n = ControllerKind::PRECISION_CANDIDATES.len();
    assert_eq!(
        p.runs.len(),
        (if p.friction { 2 * n + 3 } else { 2 * n }) + 2
    );
    let best = p
        .runs
        .iter()
        .filter(|r| r.share.is_none())
        .min_by(|a, b| a.rms_index.total_cmp(&b.rms_index))
        .unwrap();
    // The share kept is the one whose larger index (measured, or the platform's
    // estimated through the inverse path) is the lowest of the three.
    let worst = |r: &sismo_lab::design::ValidationRun| {
        r.rms_index
            .max(r.rms_index_platform_estimate.unwrap_or(f64::INFINITY))
    };
    let at = |s: f64| {
        if s == 1.0 {
            best
        } else {
            p.runs.iter().find(|r| r.share == Some(s)).unwrap()
        }
    };
    let share = d.sensing.share.expect("track auto chose a share");
    for s in [1.0, 0.75, 0.5] {
        assert!(
            worst(at(share)) <= worst(at(s)),
            "kept {share}, {s} is better"
        );
        assert!(at(s).controller.starts_with(&best.controller));
    }
    let (name, delay) = best
        .controller
        .split_once('@')
        .unwrap_or((best.controller.as_str(), "+0"));
    assert_eq!(delay.parse::<i32>().unwrap(), p.friction_delay_samples);
    let kind = ControllerKind::parse(name.trim_end_matches(FRICTION_SUFFIX)).unwrap();
    assert_eq!(Some(p.inverse.as_str()), kind.inverse());
    assert_eq!(p.friction, name.ends_with(FRICTION_SUFFIX));
    assert!(kind.inverts_generator());
    assert!(d.notes.iter().any(|n| n.starts_with("precision runs the")));
    // On the twin every candidate's true index is known too, and finite.
    assert!(
        p.runs
            .iter()
            .all(|v| v.rms_index_true.is_some_and(f64::is_finite))
    );
    assert!(available(&d).contains(&ControllerKind::Precision));
    // Without validation runs there is no precision.
    let mut table = common::default_table();
    let settings = DesignSettings {
        validation_duration_s: 0.0,
        ..common::quick_settings()
    };
    let none = design(&mut table, &settings, &mut |_| {}).unwrap().design;
    assert_eq!(none.precision, None);
    assert!(
        none.notes
            .iter()
            .any(|n| n.contains("precision is not offered"))
    );
    assert!(!available(&none).contains(&ControllerKind::Precision));
    match build(&none, ControllerKind::Precision, &[0.0; 10]) {
        Err(e) => assert!(e.to_string().contains("not chosen a feedforward"), "{e}"),
        Ok(_) => panic!("precision was built without a choice"),
    }
}

#[test]
fn a_bad_design_file_is_refused_with_the_reason() {
    let (_, d) = common::quick_design();
    let dir = tempfile_dir("bad");
    let good = serde_json::to_value(&d).unwrap();
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "format",
            Box::new(|v| v["format"] = "something-else".into()),
            "not a Sismo design file",
        ),
        (
            "version",
            Box::new(|v| v["format_version"] = 99.into()),
            "format_version 99",
        ),
        ("fs", Box::new(|v| v["fs"] = (-1.0).into()), "fs must lie"),
        (
            "gain",
            Box::new(|v| v["tvc"]["gains"]["kfd"] = (-5.0).into()),
            "kfd",
        ),
        (
            "unstable inverse",
            Box::new(|v| v["inverses"][0]["filter"]["poles"][0] = serde_json::json!([1.5, 0.0])),
            "outside the unit circle",
        ),
        (
            "generator corner",
            Box::new(|v| v["generator_inverse"]["corner_hz"] = 0.0.into()),
            "generator_inverse.corner_hz",
        ),
        (
            "precision inverse",
            Box::new(|v| v["precision"]["inverse"] = "nope".into()),
            "precision.inverse 'nope'",
        ),
        (
            "friction law",
            Box::new(|v| v["friction"]["fit"]["model"]["static_n"] = (-1.0).into()),
            "friction.static_n",
        ),
        (
            "friction path",
            Box::new(|v| v["friction"]["path"][1][0] = 1e6.into()),
            "friction.path",
        ),
        (
            "precision friction without identification",
            Box::new(|v| {
                v["precision"]["friction"] = true.into();
                v["friction"] = serde_json::Value::Null;
            }),
            "friction-conditioned inverses",
        ),
        (
            "sensing",
            Box::new(|v| v["sensing"]["path"]["anti_alias_hz"] = (-3.0).into()),
            "sensing.anti_alias_hz",
        ),
        (
            "track",
            Box::new(|v| v["sensing"]["track"] = "both".into()),
            "unknown variant `both`",
        ),
        (
            "missing key",
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("tvc");
            }),
            "missing field `tvc`",
        ),
    ];
    for (name, edit, needle) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let p = dir.join(format!("{}.json", name.replace(' ', "_")));
        std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
        match Design::load(&p) {
            Err(e @ LabError::Design(_)) => {
                let msg = e.to_string();
                assert!(msg.contains(needle), "{name}: {msg}");
                assert!(msg.contains(&p.display().to_string()), "{name}: {msg}");
            }
            other => panic!("{name}: expected a design error, got {other:?}"),
        }
    }
    // A controller the design cannot offer is refused, not run.
    let mut v = good.clone();
    for o in v["observers"].as_array_mut().unwrap() {
        o["passes"] = false.into();
    }
    let no_dob: Design = serde_json::from_value(v).unwrap();
    let r = reference();
    match sismo_lab::controllers::build(&no_dob, ControllerKind::Proposed, &r) {
        Err(LabError::Refused(m)) => assert!(m.contains("robustly stable observer"), "{m}"),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("a proposed controller without an observer was built"),
    }
    // A comparison skips what the design cannot offer, and says why.
    let mut table = common::default_table();
    let (runs, skipped) = compare(
        &mut table,
        &no_dob,
        &[("short", &r)],
        &ControllerKind::ALL,
        7,
    )
    .unwrap();
    let ran: Vec<_> = runs.iter().map(|c| c.outcome.controller).collect();
    assert_eq!(ran.len(), 6, "{ran:?}");
    assert!(!ran.iter().any(|k| k.has_observer()));
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(skipped.iter().all(|s| s.starts_with("short: proposed")));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn measured_tuning_finds_the_oil_column_and_a_stable_loop() {
    // The table is the twin, but the tuning is told to measure: it only plays tests.
    let mut table = common::default_table();
    let params = table.params.clone();
    let s = DesignSettings {
        measured_tuning: true,
        ..common::quick_settings()
    };
    let out = design(&mut table, &s, &mut |_| {}).unwrap();
    let m = out
        .design
        .tvc
        .tuning
        .measured
        .expect("measured plant figures");
    assert_eq!(out.design.tvc.tuning.method, "measured");
    let lin = linearise(&params, 0.0, 0.0, false).unwrap();
    let fh = lin.omega_h / (2.0 * std::f64::consts::PI);
    // Seen: 31.04 Hz against the Jacobian's 30.94 Hz.
    assert!(
        (m.fh_hz - fh).abs() < 0.03 * fh,
        "fitted oil column {:.2} Hz vs the twin's {fh:.2} Hz",
        m.fh_hz
    );
    // Seen: 0.489 against 0.617 m/s per unit command — the friction the
    // linearisation leaves out lowers the small-signal gain of the real twin.
    assert!(
        (m.kv - lin.kv).abs() < 0.25 * lin.kv,
        "Kv {} vs {}",
        m.kv,
        lin.kv
    );
    assert!(out.design.tvc.tuning.modulus_margin >= 0.5);
    // The loop it chose runs, and the feedforward built on it beats TVC alone.
    let r = reference();
    let tvc = run_controller(&mut table, &out.design, ControllerKind::Tvc, &r, 7).unwrap();
    let ff = run_controller(&mut table, &out.design, ControllerKind::FfinvZpetc, &r, 7).unwrap();
    let (it, iff) = (
        tvc.summary.rms_index.unwrap(),
        ff.summary.rms_index.unwrap(),
    );
    assert!(it < 2.0 && iff < it, "tvc {it}, ffinv-zpetc {iff}");
    assert!(table.fs() == 1000.0);
}

/// The twin, except that playing the controller named `fail_on` ends with `error`.
struct FailingTable {
    twin: TwinTable,
    fail_on: &'static str,
    error: fn(String) -> LabError,
}

impl Table for FailingTable {
    forward_table!(twin);
    fn play(
        &mut self,
        ctrl: &mut dyn sismo_rt::controller::Controller,
        noise_seed: u64,
        what: &str,
    ) -> Result<sismo_rt::offline::RunRecord, LabError> {
        if what == self.fail_on {
            return Err((self.error)(format!(
                "{what}: controlled abort: operator stop"
            )));
        }
        self.twin.play(ctrl, noise_seed, what)
    }
}

#[test]
fn a_validation_run_the_supervisor_stops_ends_the_design_and_a_diverged_one_is_evidence() {
    // An abort (the operator, a limit, the link) stops the design: nothing more is
    // played once the table was stopped.
    let mut t = FailingTable {
        twin: common::default_table(),
        fail_on: "ffinv-preview",
        error: LabError::Aborted,
    };
    match design(&mut t, &common::quick_settings(), &mut |_| {}) {
        Err(LabError::Aborted(m)) => assert!(m.contains("ffinv-preview"), "{m}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("the design went on after an abort"),
    }
    // A candidate that makes the twin diverge is recorded against it, and precision
    // chooses among the others.
    let mut t = FailingTable {
        twin: common::default_table(),
        fail_on: "ffinv-zpetc",
        error: LabError::Table,
    };
    let d = design(&mut t, &common::quick_settings(), &mut |_| {})
        .unwrap()
        .design;
    let p = d.precision.as_ref().unwrap();
    // (+2: the best again at ¾ and ½ of the sensing path.)
    assert_eq!(p.runs.len(), (if p.friction { 8 } else { 5 }) + 2);
    assert!(p.runs.iter().all(|r| r.controller != "ffinv-zpetc"));
    assert!(p.inverse != "zpetc" || p.friction);
    assert!(
        d.notes
            .iter()
            .any(|n| n.starts_with("precision: ffinv-zpetc failed validation"))
    );
}

/// The twin with other friction than the rig file says: `twin_params` and `source`
/// tell the default rig (as a lab's rig file would, friction unknown), `play` runs a
/// twin whose friction is `hidden`. A design that read friction from the rig file
/// would find the default's 150/200 N instead of the hidden law.
struct HiddenFriction {
    declared: TwinTable,
    hidden: TwinTable,
}

impl Table for HiddenFriction {
    forward_table!(declared);
    fn play(
        &mut self,
        ctrl: &mut dyn sismo_rt::controller::Controller,
        noise_seed: u64,
        what: &str,
    ) -> Result<sismo_rt::offline::RunRecord, LabError> {
        self.hidden.play(ctrl, noise_seed, what)
    }
}

#[test]
fn friction_is_identified_on_the_table_within_its_stated_error_never_read_from_the_rig_file() {
    let mut hidden = common::default_table();
    let f = &mut hidden.params.friction;
    f.coulomb_n = 90.0;
    f.static_n = 140.0;
    f.stribeck_velocity_m_per_s = 0.008;
    f.viscous_n_s_per_m = 3000.0;
    let mut table = HiddenFriction {
        declared: common::default_table(),
        hidden,
    };
    let settings = DesignSettings {
        validation_duration_s: 0.0,
        ..common::quick_settings()
    };
    let d = design(&mut table, &settings, &mut |_| {}).unwrap().design;
    let fr = d.friction.as_ref().expect("the twin reports its pressures");
    let m = fr.fit.model;
    // The stated error (sismo_core::friction): Coulomb and viscous within 5 %, the
    // static level within 10 %, the Stribeck velocity within a factor 1.5, the
    // moving mass within 2 %.
    let rel = |got: f64, want: f64| (got - want).abs() / want;
    assert!(rel(m.coulomb_n, 90.0) < 0.05, "{m:?}");
    assert!(rel(m.static_n, 140.0) < 0.10, "{m:?}");
    assert!(
        (m.stribeck_velocity_m_per_s / 0.008).ln().abs() < 1.5f64.ln(),
        "{m:?}"
    );
    assert!(rel(m.viscous_n_s_per_m, 3000.0) < 0.05, "{m:?}");
    assert!(rel(fr.fit.mass_kg, 540.0) < 0.02, "{:?}", fr.fit);
    // The displacement sensor's latency relative to the pressures, a sample or two.
    assert!((1..=2).contains(&fr.fit.disp_shift_samples), "{:?}", fr.fit);
    assert_eq!(fr.inverses.len(), 3);
    assert!(!fr.path.is_empty());
    // The design file carries it and reads back.
    let dir = tempfile_dir("friction");
    let path = dir.join("design.json");
    d.save(&path).unwrap();
    assert_eq!(Design::load(&path).unwrap(), d);
}

#[test]
fn a_table_without_pressures_gets_no_friction_compensation() {
    /// The twin, its chamber pressures hidden as a rig without transducers reports them.
    struct NoPressures(TwinTable);
    impl Table for NoPressures {
        forward_table!(0);
        fn play(
            &mut self,
            ctrl: &mut dyn sismo_rt::controller::Controller,
            noise_seed: u64,
            what: &str,
        ) -> Result<sismo_rt::offline::RunRecord, LabError> {
            let mut r = self.0.play(ctrl, noise_seed, what)?;
            r.pa.iter_mut()
                .chain(r.pb.iter_mut())
                .for_each(|p| *p = f64::NAN);
            Ok(r)
        }
    }
    let mut t = NoPressures(common::default_table());
    let d = design(&mut t, &common::quick_settings(), &mut |_| {})
        .unwrap()
        .design;
    assert_eq!(d.friction, None);
    assert!(d.notes.iter().any(|n| n.contains("no chamber pressures")));
    let p = d.precision.as_ref().unwrap();
    assert!(!p.friction);
    assert_eq!(p.runs.len(), ControllerKind::PRECISION_CANDIDATES.len() + 2);
}

/// A rig whose joint has free play and no preload, read through a rod
/// accelerometer, has no sensing path a design can carry: the design refuses it
/// before the table plays anything, naming the rig file's key.
#[test]
fn a_design_refuses_a_rig_without_a_sensing_path_before_the_table_moves() {
    let mut table = common::default_table();
    table.params.joint.preload_stiffness_n_per_m = 0.0;
    let mut steps = Vec::new();
    let e = design(&mut table, &common::quick_settings(), &mut |s| {
        steps.push(s.to_string())
    })
    .expect_err("refused");
    assert!(matches!(e, LabError::Design(_)), "{e}");
    assert!(
        e.to_string().contains("joint.preload_stiffness_n_per_m"),
        "{e}"
    );
    assert!(steps.is_empty(), "the table was played first: {steps:?}");
}
