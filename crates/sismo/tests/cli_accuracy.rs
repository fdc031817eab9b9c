//! Accuracy without iteration, through the binary: the generator-inverting
//! `precision` controller against the paper's feedforward on El Centro (×0.5 time,
//! 0.5 g), with the lab metrics every summary carries.

mod common;
use common::*;

#[test]
fn precision_tracks_el_centro_and_its_spectrum() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // The default design (120 s identification), as the acceptance goals are stated.
    design_on_twin(d, "120", "d.json");
    let design = json(&d.join("d.json"));
    // Every candidate twice (friction compensated or not), the platform tracked.
    assert!(design["precision"]["runs"].as_array().unwrap().len() >= 6);
    assert!(design["friction"]["fit"]["model"]["coulomb_n"].is_f64());
    assert_eq!(design["sensing"]["track"], "platform");
    let chosen = design["precision"]["inverse"].as_str().unwrap().to_string();
    let run = |c: &str, reference: &[&str], out: &str| {
        let mut args = vec!["run", "--design", "d.json", "--controller", c];
        args.extend_from_slice(reference);
        args.extend_from_slice(&["--out", out]);
        ok(&sismo(&args, d), c);
        json(&d.join(out).join("summary.json"))
    };
    let p = run("precision", &EL_CENTRO, "precision");
    let f = run("ffinv", &EL_CENTRO, "ffinv");
    let m = &p["metrics"];
    let idx = m["rms_index"].as_f64().unwrap();
    let true_idx = m["rms_index_true"].as_f64().unwrap();
    // Seen: 0.113 measured, 0.102 true (precision) against 0.290 (the paper's
    // ffinv, generator in the loop); 0.17 before friction compensation and the
    // sensing path.
    assert!(
        idx <= 0.12 && true_idx <= 0.12,
        "precision {idx} / {true_idx}"
    );
    assert!(f["metrics"]["rms_index"].as_f64().unwrap() > idx + 0.12);
    assert_eq!(m["rms_index"], p["rms_index"]);
    assert!(m["srs_within_10pct"].as_f64().unwrap() >= 0.9, "{m}");
    assert!(m["psd_within_3db"].as_f64().unwrap() >= 0.9, "{m}");
    assert!(m["correlation"].as_f64().unwrap() > 0.99, "{m}");
    assert!(m["peak_error"].as_f64().unwrap().abs() < 0.1, "{m}");
    let band = m["srs_band_hz"].as_array().unwrap();
    assert!(band[0].as_f64().unwrap() >= 0.5 && band[1].as_f64().unwrap() <= 33.0);
    // The same inverse without friction compensation and the sensing path (the
    // generator still inverted) is clearly worse: both matter.
    let plain = run(&format!("ffinv-{chosen}"), &EL_CENTRO, "plain");
    assert!(
        plain["metrics"]["rms_index_true"].as_f64().unwrap() > true_idx + 0.04,
        "{plain}"
    );
    // The sensing floor is reported: what a platform that tracked exactly would
    // measure on this record through the anti-alias filter and the joint.
    let floor = p["sensing"]["floor"].as_f64().unwrap();
    assert!(floor > 0.01 && floor < 0.05, "{floor}");

    // Random 0.5 g, 2–45 Hz: the platform within 12 %; the measured index sits
    // above the sensing floor of this broadband reference (11.3 %: a platform that
    // tracked exactly would measure that much through the path). Seen: 0.127
    // measured, 0.097 true.
    let random = random_reference("30");
    let r = run("precision", &random, "random");
    let (rm, rt) = (
        r["metrics"]["rms_index"].as_f64().unwrap(),
        r["metrics"]["rms_index_true"].as_f64().unwrap(),
    );
    let floor = r["sensing"]["floor"].as_f64().unwrap();
    assert!(rt <= 0.12, "random true {rt}");
    assert!(floor > 0.09 && floor < 0.13, "{floor}");
    assert!(
        rm > floor && rm < floor + 0.03,
        "random measured {rm}, floor {floor}"
    );

    // Tracking the sensor instead trades the two: lower measured, higher true (seen
    // 0.098 and 0.176). Red if the sensing path were ignored (both designs would
    // then run alike).
    ok(
        &sismo(&["design", "--track", "sensor", "--out", "ds.json"], d),
        "design --track sensor",
    );
    let mut args = vec!["run", "--design", "ds.json", "--controller", "precision"];
    args.extend_from_slice(&random);
    args.extend_from_slice(&["--out", "random-sensor"]);
    ok(&sismo(&args, d), "precision tracking the sensor");
    let s = json(&d.join("random-sensor").join("summary.json"));
    let (sm, st) = (
        s["metrics"]["rms_index"].as_f64().unwrap(),
        s["metrics"]["rms_index_true"].as_f64().unwrap(),
    );
    assert!(
        sm < rm - 0.01 && st > rt + 0.04,
        "sensor {sm}/{st}, platform {rm}/{rt}"
    );
    assert!(s["sensing"]["floor"].is_null());

    // The limits preview checks the motion each controller commands: a 0.3 Hz sine
    // fits through the TVC's own generator (which cuts it to about a third) but not
    // once precision restores its displacement.
    let slow = |c: &str| {
        sismo(
            &[
                "run",
                "--design",
                "d.json",
                "--controller",
                c,
                "--reference",
                "sine",
                "--frequency",
                "0.3",
                "--peak",
                "0.051",
                "--duration",
                "20",
                "--out",
                &format!("slow-{c}"),
            ],
            d,
        )
    };
    let o = slow("precision");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("stroke limit"), "{}", stderr(&o));
    assert!(!d.join("slow-precision/run.csv").exists());
    ok(&slow("ffinv"), "ffinv on the slow sine");
}
