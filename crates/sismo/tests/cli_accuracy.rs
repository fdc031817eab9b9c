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
    // Every candidate twice (friction compensated or not), then the best at ¾ and
    // ½ of the sensing path.
    let runs = design["precision"]["runs"].as_array().unwrap();
    assert!(runs.len() >= 8);
    assert!(design["friction"]["fit"]["model"]["coulomb_n"].is_f64());
    assert_eq!(design["sensing"]["track"], "auto");
    // The platform index each validation run estimates from its measurement through
    // the inverse sensing path (what a real table can know) is within a point of
    // the twin's truth (seen: 0.1–0.4 points above it).
    for r in runs {
        let (est, truth) = (
            r["rms_index_platform_estimate"].as_f64().unwrap(),
            r["rms_index_true"].as_f64().unwrap(),
        );
        assert!((est - truth).abs() < 0.01, "{r}");
    }
    // The share kept is the one whose larger index (measured, estimated platform)
    // is lowest among the three played.
    let share = design["sensing"]["share"].as_f64().unwrap();
    let worst = |r: &serde_json::Value| {
        r["rms_index"]
            .as_f64()
            .unwrap()
            .max(r["rms_index_platform_estimate"].as_f64().unwrap())
    };
    // At 1: the best candidate (lowest measured index); at ¾ and ½: its replays.
    let at = |s: f64| {
        runs.iter()
            .filter(|r| r["share"].as_f64().unwrap_or(1.0) == s)
            .min_by(|a, b| {
                let m = |r: &serde_json::Value| r["rms_index"].as_f64().unwrap();
                m(a).total_cmp(&m(b))
            })
            .unwrap()
    };
    let (kept, others) = (worst(at(share)), [1.0, 0.75, 0.5].map(|s| worst(at(s))));
    assert!(
        others.iter().all(|o| kept <= *o),
        "{share}: {kept} vs {others:?}"
    );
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
    // The sensing floors are reported: what a table whose sensor read its target
    // exactly would score on this record, measured and on the platform.
    let floor = p["sensing"]["floor"].as_f64().unwrap();
    assert!(floor > 0.0 && floor < 0.05, "{floor}");
    assert!(
        p["sensing"]["floor_true"].as_f64().unwrap() < 0.05,
        "{}",
        p["sensing"]
    );
    assert_eq!(p["sensing"]["share"].as_f64(), Some(share));

    // Random 0.5 g, 2–45 Hz: both indices within 12 % (seen: 0.108 measured, 0.109
    // true). Tracking the platform alone leaves this broadband reference's whole
    // sensing path on the measured index (a platform that tracked exactly would
    // measure 11.3 % through the anti-alias filter and the joint).
    let random = random_reference("30");
    let r = run("precision", &random, "random");
    let (rm, rt) = (
        r["metrics"]["rms_index"].as_f64().unwrap(),
        r["metrics"]["rms_index_true"].as_f64().unwrap(),
    );
    assert!(rm <= 0.12 && rt <= 0.12, "random {rm} / {rt}");

    // Tracking the sensor or the platform instead trades the two (seen: sensor
    // 0.098 / 0.176, platform 0.122 / 0.097). Red if the sensing path were ignored
    // (the designs would then run alike).
    let mut by = Vec::new();
    for track in ["sensor", "platform"] {
        let file = format!("d-{track}.json");
        ok(
            &sismo(&["design", "--track", track, "--out", &file], d),
            "design --track",
        );
        let mut args = vec!["run", "--design", &file, "--controller", "precision"];
        args.extend_from_slice(&random);
        let out = format!("random-{track}");
        args.extend_from_slice(&["--out", &out]);
        ok(&sismo(&args, d), "precision with another track");
        let s = json(&d.join(&out).join("summary.json"));
        by.push((
            s["metrics"]["rms_index"].as_f64().unwrap(),
            s["metrics"]["rms_index_true"].as_f64().unwrap(),
            s,
        ));
    }
    let ((sm, st, s), (pm, pt, pl)) = (&by[0], &by[1]);
    assert!(
        *sm < pm - 0.01 && *st > pt + 0.04,
        "sensor {sm}/{st}, platform {pm}/{pt}"
    );
    // The balance lies between: measured below the platform's, true below the
    // sensor's, and its larger index below both of theirs.
    assert!(rm < *pm && rt < *st, "auto {rm}/{rt}");
    assert!(rm.max(rt) < pm.max(*pt) && rm.max(rt) < sm.max(*st));
    assert!(s["sensing"]["floor"].is_null());
    let pf = pl["sensing"]["floor"].as_f64().unwrap();
    assert!(pf > 0.09 && pf < 0.13 && *pm > pf, "{pf}");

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
