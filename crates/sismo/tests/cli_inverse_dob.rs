//! End-to-end tests of `sismo inverse` and `sismo dob` in temporary folders.

mod common;
use common::*;

use sismo_core::paper;
use std::path::Path;
use std::process::Output;

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn write_eq25(dir: &Path) {
    let tf = paper::eq25();
    let doc = serde_json::json!({"fs": 1000.0, "num": tf.num, "den": tf.den});
    std::fs::write(dir.join("eq25.json"), doc.to_string()).unwrap();
}

fn refused(dir: &Path, args: &[&str], needle: &str) {
    let o = sismo(args, dir);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected '{needle}' in {err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn inverse_of_eq25_is_written_and_reads_back_as_eq26() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_eq25(d);
    let o = sismo(
        &[
            "inverse",
            "--model",
            "eq25.json",
            "--method",
            "zmetc",
            "--out",
            "inv.json",
        ],
        d,
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("3 NMP zero(s)") && out.contains("residual lag 3 samples"),
        "{out}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("inv.json")).unwrap()).unwrap();
    assert_eq!(v["preview"], 0);
    let num: Vec<f64> = serde_json::from_value(v["num"].clone()).unwrap();
    let den: Vec<f64> = serde_json::from_value(v["den"].clone()).unwrap();
    let ours = sismo_core::tf::Tf::new(num, den, sismo_core::tf::Domain::discrete(1000.0)).unwrap();
    let f: Vec<f64> = (1..500).map(|k| k as f64).collect();
    for (a, b) in ours
        .freq_response(&f)
        .iter()
        .zip(paper::eq26().freq_response(&f))
    {
        assert!((a - b).norm() <= 1e-3 * b.norm());
    }
    // ZPETC needs 3 samples of preview and says so in the file.
    let o = sismo(
        &[
            "inverse",
            "--model",
            "eq25.json",
            "--method",
            "zpetc",
            "--out",
            "zp.json",
        ],
        d,
    );
    assert!(o.status.success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("zp.json")).unwrap()).unwrap();
    assert_eq!(v["preview"], 3);
    assert!(v["tracking"]["max_phase_error_deg"].as_f64().unwrap() < 1e-6);
}

#[test]
fn inverse_shapes_a_reference_with_pre_actuation() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_eq25(d);
    let mut s = String::from("t,acc\n");
    for k in 0..2000 {
        let t = k as f64 / 1000.0;
        s.push_str(&format!(
            "{t},{}\n",
            (2.0 * std::f64::consts::PI * 5.0 * t).sin() * (t * 3.0).min(1.0)
        ));
    }
    std::fs::write(d.join("ref.csv"), s).unwrap();
    let o = sismo(
        &[
            "inverse",
            "--model",
            "eq25.json",
            "--method",
            "preview",
            "--preview",
            "20",
            "--apply",
            "ref.csv",
            "--column",
            "acc",
            "--drive-out",
            "drive.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", text(&o).1);
    let drive = std::fs::read_to_string(d.join("drive.csv")).unwrap();
    let lines: Vec<&str> = drive.lines().collect();
    assert_eq!(lines[0], "time_s,drive_m_s2");
    // 2000 reference samples plus the preview: eq. 25 has relative degree 0, so the
    // exact inverse needs just its N = 20 samples of anticausal expansion.
    assert_eq!(lines.len() - 1, 2020);
    let t0: f64 = lines[1].split(',').next().unwrap().parse().unwrap();
    assert!((t0 + 0.020).abs() < 1e-12, "first drive sample at {t0} s");
    // A preview longer than the reference is refused.
    std::fs::write(d.join("short.csv"), "t,acc\n0,0\n0.001,1\n").unwrap();
    refused(
        d,
        &[
            "inverse",
            "--model",
            "eq25.json",
            "--method",
            "preview",
            "--apply",
            "short.csv",
            "--column",
            "acc",
            "--drive-out",
            "x.csv",
        ],
        "needs 20 samples of preview",
    );
}

#[test]
fn dob_reports_margins_and_refuses_a_failing_design() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_eq25(d);
    // A measured FRF: eq. 25 with two extra samples of delay (a large Δ at high frequency).
    let p = paper::eq25();
    let mut s = String::from("freq_hz,h1_re,h1_im,coherence\n");
    for k in 1..=400 {
        let f = k as f64;
        let z = p.domain.point(f);
        let h = p.eval(z) / (z * z);
        s.push_str(&format!("{f},{},{},0.99\n", h.re, h.im));
    }
    std::fs::write(d.join("frf.csv"), s).unwrap();
    let o = sismo(
        &[
            "dob",
            "--model",
            "eq25.json",
            "--frf",
            "frf.csv",
            "--fb",
            "20",
            "--band-pass",
            "0.5",
            "--out",
            "dob.json",
        ],
        d,
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("q = 4 samples") && out.contains("margin"),
        "{out}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("dob.json")).unwrap()).unwrap();
    assert_eq!(v["robust"]["passes"], true);
    assert_eq!(v["nominally_stable"], true);
    let o = sismo(
        &[
            "dob",
            "--model",
            "eq25.json",
            "--frf",
            "frf.csv",
            "--fb",
            "250",
        ],
        d,
    );
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("refused") && err.contains("largest f_b that passes is"),
        "{err}"
    );
}

#[test]
fn bad_models_and_flags_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_eq25(d);
    std::fs::write(
        d.join("unstable.json"),
        r#"{"fs": 1000, "num": [1.0], "den": [1.0, -1.2]}"#,
    )
    .unwrap();
    refused(
        d,
        &["inverse", "--model", "unstable.json", "--out", "x.json"],
        "unstable",
    );
    std::fs::write(
        d.join("improper.json"),
        r#"{"fs": 1000, "num": [1.0, 0.5, 0.1], "den": [1.0, -0.5]}"#,
    )
    .unwrap();
    refused(
        d,
        &["inverse", "--model", "improper.json", "--out", "x.json"],
        "improper",
    );
    std::fs::write(
        d.join("empty.json"),
        r#"{"fs": 1000, "num": [], "den": [1.0]}"#,
    )
    .unwrap();
    refused(
        d,
        &["inverse", "--model", "empty.json", "--out", "x.json"],
        "empty",
    );
    std::fs::write(
        d.join("nan.json"),
        r#"{"fs": 1000, "num": [NaN], "den": [1.0]}"#,
    )
    .unwrap();
    refused(
        d,
        &["inverse", "--model", "nan.json", "--out", "x.json"],
        "not a model file",
    );
    std::fs::write(d.join("nofs.json"), r#"{"num": [1.0], "den": [1.0]}"#).unwrap();
    refused(
        d,
        &["inverse", "--model", "nofs.json", "--out", "x.json"],
        "missing field `fs`",
    );
    std::fs::write(
        d.join("badfs.json"),
        r#"{"fs": -3, "num": [1.0], "den": [1.0, 0.5]}"#,
    )
    .unwrap();
    refused(
        d,
        &["inverse", "--model", "badfs.json", "--out", "x.json"],
        "sample rate",
    );
    refused(
        d,
        &[
            "inverse",
            "--model",
            "eq25.json",
            "--method",
            "magic",
            "--out",
            "x.json",
        ],
        "--method 'magic'",
    );
    refused(d, &["inverse", "--model", "eq25.json"], "nothing to do");
    assert!(!d.join("x.json").exists());
    // An FRF sampled at another rate than the model.
    std::fs::write(
        d.join("fast.csv"),
        "freq_hz,h1_re,h1_im,coherence\n10,1,0,1\n2000,1,0,1\n",
    )
    .unwrap();
    refused(
        d,
        &[
            "dob",
            "--model",
            "eq25.json",
            "--frf",
            "fast.csv",
            "--fb",
            "20",
        ],
        "different rates",
    );
    refused(
        d,
        &["dob", "--model", "eq25.json", "--fb", "700"],
        "Q bandwidth",
    );
    refused(
        d,
        &[
            "dob",
            "--model",
            "eq25.json",
            "--fb",
            "20",
            "--band-pass",
            "30",
        ],
        "high-pass corner",
    );
    refused(
        d,
        &[
            "dob",
            "--model",
            "eq25.json",
            "--fb",
            "20",
            "--io-delay",
            "0",
            "--q-delay",
            "0",
        ],
        "algebraic loop",
    );
}
