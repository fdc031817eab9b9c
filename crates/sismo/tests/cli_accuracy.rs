//! Accuracy without iteration, through the binary: the generator-inverting
//! `precision` controller against the paper's feedforward on El Centro (×0.5 time,
//! 0.5 g), with the lab metrics every summary carries.

mod common;
use common::*;

#[test]
fn precision_tracks_el_centro_and_its_spectrum() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "60", "d.json");
    let design = json(&d.join("d.json"));
    let chosen = design["precision"]["inverse"].as_str().unwrap().to_string();
    assert_eq!(design["precision"]["runs"].as_array().unwrap().len(), 3);
    let run = |c: &str| {
        let mut args = vec!["run", "--design", "d.json", "--controller", c];
        args.extend_from_slice(&EL_CENTRO);
        args.extend_from_slice(&["--out", c]);
        ok(&sismo(&args, d), c);
        json(&d.join(c).join("summary.json"))
    };
    let p = run("precision");
    let f = run("ffinv");
    let m = &p["metrics"];
    let idx = m["rms_index"].as_f64().unwrap();
    // Seen: 0.172 (precision) against 0.293 (the paper's ffinv, generator in the loop).
    assert!(idx < 0.20, "precision {idx}");
    assert!(f["metrics"]["rms_index"].as_f64().unwrap() > idx + 0.08);
    assert_eq!(m["rms_index"], p["rms_index"]);
    assert!(m["rms_index_true"].as_f64().unwrap() < 0.21);
    assert!(m["srs_within_10pct"].as_f64().unwrap() >= 0.9, "{m}");
    assert!(m["psd_within_3db"].as_f64().unwrap() >= 0.9, "{m}");
    assert!(m["correlation"].as_f64().unwrap() > 0.97, "{m}");
    assert!(m["peak_error"].as_f64().unwrap().abs() < 0.1, "{m}");
    let band = m["srs_band_hz"].as_array().unwrap();
    assert!(band[0].as_f64().unwrap() >= 0.5 && band[1].as_f64().unwrap() <= 33.0);
    // precision is the design's choice, run with the generator inverted.
    let again = run(&format!("ffinv-{chosen}"));
    assert_eq!(again["rms_index"], p["rms_index"]);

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
