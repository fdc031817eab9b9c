//! Robustness studies: variants change what they say, draws are seeded, and the
//! matrix gives the same numbers on one thread or two.

mod common;

use sismo_core::plant::RigParams;
use sismo_lab::controllers::ControllerKind;
use sismo_lab::study::{Variant, apply, draw_variants, grid_variants, matrix, run_cases};
use std::collections::BTreeMap;

fn variant(pairs: &[(&str, f64)]) -> Variant {
    Variant {
        id: 1,
        values: pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

#[test]
fn each_parameter_changes_what_it_names_and_nothing_else() {
    let p = RigParams::default();
    let q = apply(
        &p,
        &variant(&[
            ("payload_kg", 275.0),
            ("bulk_modulus_scale", 0.8),
            ("friction_scale", 2.0),
            ("valve_bandwidth_scale", 0.5),
            ("sensor_noise_scale", 3.0),
            ("specimen_mass_kg", 120.0),
        ]),
    )
    .unwrap();
    assert_eq!(q.mass.payload_kg, 275.0);
    assert_eq!(
        q.hydraulics.bulk_modulus_pa,
        0.8 * p.hydraulics.bulk_modulus_pa
    );
    assert_eq!(q.friction.coulomb_n, 2.0 * p.friction.coulomb_n);
    assert_eq!(q.friction.static_n, 2.0 * p.friction.static_n);
    assert_eq!(
        q.friction.viscous_n_s_per_m,
        2.0 * p.friction.viscous_n_s_per_m
    );
    assert_eq!(
        q.friction.stribeck_velocity_m_per_s,
        p.friction.stribeck_velocity_m_per_s
    );
    assert_eq!(q.valve.natural_freq_hz, 0.5 * p.valve.natural_freq_hz);
    assert_eq!(
        q.sensors.accel_noise_rms_m_s2,
        3.0 * p.sensors.accel_noise_rms_m_s2
    );
    assert_eq!(q.specimen.mass_kg, 120.0);
    assert!(q.specimen.frequency_hz > 0.0);
    // Everything else is the nominal rig.
    let mut back = q.clone();
    back.mass = p.mass.clone();
    back.hydraulics = p.hydraulics.clone();
    back.friction = p.friction.clone();
    back.valve = p.valve.clone();
    back.sensors = p.sensors.clone();
    back.specimen = p.specimen.clone();
    assert_eq!(back, p);
    // Unknown names and bad values are refused, naming them.
    let e = apply(&p, &variant(&[("oil_temperature", 60.0)]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("oil_temperature") && e.contains("payload_kg"),
        "{e}"
    );
    let e = apply(&p, &variant(&[("payload_kg", -1.0)]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("payload_kg"), "{e}");
    assert!(apply(&p, &variant(&[("bulk_modulus_scale", 0.0)])).is_err());
}

#[test]
fn draws_are_seeded_and_grids_are_complete() {
    let ranges = BTreeMap::from([
        ("payload_kg".to_string(), [0.0, 300.0]),
        ("friction_scale".to_string(), [0.5, 2.0]),
    ]);
    let a = draw_variants(&ranges, 5, 3).unwrap();
    assert_eq!(a, draw_variants(&ranges, 5, 3).unwrap());
    assert_ne!(a, draw_variants(&ranges, 5, 4).unwrap());
    assert_eq!(a.len(), 6);
    assert!(a[0].values.is_empty());
    for v in &a[1..] {
        assert!((0.0..=300.0).contains(&v.values["payload_kg"]));
        assert!((0.5..=2.0).contains(&v.values["friction_scale"]));
    }
    assert!(
        draw_variants(
            &BTreeMap::from([("payload_kg".to_string(), [3.0, 1.0])]),
            2,
            1
        )
        .is_err()
    );
    let g = grid_variants(&BTreeMap::from([
        ("payload_kg".to_string(), vec![0.0, 150.0, 300.0]),
        ("bulk_modulus_scale".to_string(), vec![0.8, 1.0]),
    ]))
    .unwrap();
    assert_eq!(g.len(), 1 + 6);
    assert_eq!(g[6].values["payload_kg"], 300.0);
    assert_eq!(
        g.iter().map(|v| v.id).collect::<Vec<_>>(),
        (0..7).collect::<Vec<_>>()
    );
}

#[test]
fn the_matrix_gives_the_same_numbers_on_one_thread_or_two_and_names_what_broke() {
    let (nominal, design) = common::quick_design();
    let variants = [
        Variant {
            id: 0,
            values: BTreeMap::new(),
        },
        variant(&[("payload_kg", 300.0)]),
        // Oil this soft puts the oil column far below what the gains were tuned for.
        Variant {
            id: 2,
            values: BTreeMap::from([("bulk_modulus_scale".to_string(), 0.02)]),
        },
    ];
    let rigs: Vec<_> = variants
        .iter()
        .map(|v| apply(&nominal, v).unwrap())
        .collect();
    let r: Vec<f64> = (0..3000)
        .map(|k| 2.0 * (2.0 * std::f64::consts::PI * 5.0 * k as f64 / 1000.0).sin())
        .collect();
    let cases = matrix(3, 1, &[ControllerKind::Tvc, ControllerKind::Ffinv]);
    assert_eq!(cases.len(), 6);
    let one = run_cases(
        &design,
        &rigs,
        std::slice::from_ref(&r),
        &cases,
        1,
        7,
        &|| {},
    )
    .unwrap();
    let two = run_cases(
        &design,
        &rigs,
        std::slice::from_ref(&r),
        &cases,
        2,
        7,
        &|| {},
    )
    .unwrap();
    assert_eq!(one, two);
    assert_eq!(
        one.iter().map(|c| c.case.index).collect::<Vec<_>>(),
        (0..6).collect::<Vec<_>>()
    );
    // The nominal and the heavy rig run; the heavier one tracks differently.
    for c in &one[..4] {
        assert!(c.failure.is_none(), "{c:?}");
    }
    assert_ne!(one[0].summary, one[2].summary);
    // On the soft oil both controllers go unstable, and the case says so and names
    // the limits the table went past.
    for c in &one[4..] {
        let f = c.failure.as_deref().unwrap_or("");
        assert!(f.starts_with("unstable"), "{c:?}");
        assert!(
            c.limits().iter().any(|l| l.contains("velocity")),
            "{:?}",
            c.limits()
        );
    }
}

#[test]
fn a_plan_runs_whole_or_in_shards_that_merge_into_it_and_refuses_another_rate() {
    use sismo_lab::documents::StudyDocument;
    use sismo_lab::reference::build;
    use sismo_lab::study_file::{StudyFile, StudyRun};
    use std::path::Path;
    let (params, d) = common::quick_design();
    let file: StudyFile = toml::from_str(
        "controllers = [\"tvc\", \"ffinv\"]\n\
         [[reference]]\nname = \"short\"\nreference = \"random\"\nduration = 3\npeak = 0.3\n\
         [grid]\npayload_kg = [0, 250]\n",
    )
    .unwrap();
    let plan = file
        .plan(None, &sismo_core::plant::RigParams::default())
        .unwrap();
    assert_eq!(plan.cases(), 3 * 2);
    let fs = params.simulation.sample_rate_hz;
    let references = || {
        plan.references
            .iter()
            .map(|r| build(&r.spec(Path::new("")).unwrap(), fs).unwrap())
            .collect::<Vec<_>>()
    };
    let run = |shard: Option<(usize, usize)>| {
        plan.run(
            StudyRun {
                warnings: Vec::new(),
                nominal: &params,
                rig: "embedded default".into(),
                design: &d,
                design_desc: "quick".into(),
                references: references(),
                shard,
                threads: 2,
            },
            &|| {},
        )
        .unwrap()
    };
    let whole = run(None);
    assert_eq!(whole.cases.len(), 6);
    assert_eq!(whole.study.references[0].name, "short");
    assert!(
        whole
            .cases
            .iter()
            .all(|c| c.failure.is_none() && c.rms_index.is_some())
    );
    let shards: Vec<(String, StudyDocument)> = [(1, 2), (2, 2)]
        .map(|s| (format!("{}/{}", s.0, s.1), run(Some(s))))
        .into();
    assert_eq!(shards[0].1.shard.as_deref(), Some("1/2"));
    assert_eq!(StudyDocument::merge(shards).unwrap(), whole);
    // A design for another rate is refused before a case runs.
    let mut fast = params.clone();
    fast.simulation.sample_rate_hz = 2000.0;
    let e = plan
        .run(
            StudyRun {
                warnings: Vec::new(),
                nominal: &fast,
                rig: "fast".into(),
                design: &d,
                design_desc: "quick".into(),
                references: references(),
                shard: None,
                threads: 1,
            },
            &|| {},
        )
        .unwrap_err();
    assert!(e.to_string().contains("the design is for 1000 Hz"), "{e}");
}
