//! End-to-end test of `sismo experiment --quick` through the real binary.

mod common;

use std::path::Path;
use std::process::Command;

fn is_png(p: &Path) -> bool {
    let b = std::fs::read(p).unwrap();
    b.len() > 1000 && b.starts_with(&[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a])
}

fn is_svg(p: &Path) -> bool {
    let t = std::fs::read_to_string(p).unwrap();
    t.contains("<svg") && t.trim_end().ends_with("</svg>") && t.contains("<path")
        || t.contains("<polyline")
}

#[test]
fn quick_experiment_writes_a_complete_report() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args(["experiment", "--quick", "--out", "exp"])
        .current_dir(d)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("RMS index (eq. 27)"), "{stdout}");
    let exp = d.join("exp");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exp.join("report.json")).unwrap()).unwrap();
    // Structure.
    let runs = r["runs"].as_array().unwrap();
    for reference in ["random", "earthquake"] {
        for controller in ["tvc", "ffinv"] {
            assert!(
                runs.iter()
                    .any(|x| x["reference"] == reference && x["controller"] == controller),
                "missing {reference}/{controller}"
            );
        }
    }
    for x in runs {
        let idx = x["rms_index"].as_f64().unwrap();
        assert!(idx.is_finite() && idx > 0.0);
        assert!(exp.join(x["csv"].as_str().unwrap()).exists());
    }
    let id = &r["design"]["model"];
    assert_eq!(id["num"].as_array().unwrap().len(), 7);
    assert_eq!(id["den"].as_array().unwrap().len(), 7);
    assert!(id["nmp_zeros"].is_array());
    assert!(r["design"]["tvc"]["gains"]["kfd"].as_f64().unwrap() > 0.0);
    assert!(r["design"]["observers"][0]["small_gain"].is_number());
    // The design it used is written beside the report, and is the same.
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exp.join("design.json")).unwrap()).unwrap();
    assert_eq!(saved, r["design"]);
    // The paper's published indices (Tang et al. 2014, Table 2), carried as printed.
    let paper = &r["paper"]["rms_index"];
    for (reference, tvc, ffinv, proposed) in [
        ("random", 1.4492, 0.9087, 0.7212),
        ("earthquake", 1.0037, 0.5924, 0.4082),
    ] {
        assert_eq!(paper[reference]["tvc"], tvc, "{reference}");
        assert_eq!(paper[reference]["ffinv"], ffinv, "{reference}");
        assert_eq!(paper[reference]["proposed"], proposed, "{reference}");
    }
    assert_eq!(r["format"], "sismo-experiment-report");
    // TVC + feedforward inverse beats TVC alone on both references.
    let index = |reference: &str, controller: &str| {
        runs.iter()
            .find(|x| x["reference"] == reference && x["controller"] == controller)
            .and_then(|x| x["rms_index"].as_f64())
            .unwrap()
    };
    for reference in ["random", "earthquake"] {
        assert!(
            index(reference, "ffinv") < index(reference, "tvc"),
            "{reference}: ffinv {} vs tvc {}",
            index(reference, "ffinv"),
            index(reference, "tvc")
        );
    }
    assert_eq!(r["checks"]["ffinv_beats_tvc_on_both"], true);
    // precision's drive iterated: a row per reference, right after precision's, no
    // worse on the platform, and the friction and iteration figures.
    for reference in ["random", "earthquake"] {
        let pos = |name: &str| {
            runs.iter().position(|x| {
                x["reference"] == reference && x["controller"].as_str().unwrap().starts_with(name)
            })
        };
        let (p, it) = (pos("precision").unwrap(), pos("precision-it").unwrap());
        assert_eq!(
            it,
            p + 1,
            "{reference}: the iterated row follows precision's"
        );
        let t = |i: usize| runs[i]["rms_index_true_accel"].as_f64().unwrap();
        assert!(t(it) <= t(p), "{reference}: iterated {} vs {}", t(it), t(p));
    }
    // Every figure exists as a valid PNG and SVG.
    // The record's unit is stated.
    assert_eq!(r["references"]["earthquake_unit"], "g (PEER AT2)");
    let figs = r["figures"].as_array().unwrap();
    assert!(figs.len() >= 8);
    for f in figs {
        let png = exp.join(f["png"].as_str().unwrap());
        let svg = exp.join(f["svg"].as_str().unwrap());
        assert!(is_png(&png), "{}", png.display());
        assert!(is_svg(&svg), "{}", svg.display());
    }
    let html = std::fs::read_to_string(exp.join("report.html")).unwrap();
    assert!(
        html.contains("<table")
            && html.contains("144.92")
            && html.contains("_identification.png")
            && html.contains("_friction.png")
            && html.contains("_iteration.png")
    );
    // Figure N of the report is the file figNN_….
    for f in figs {
        let n = f["number"].as_u64().unwrap();
        let png = f["png"].as_str().unwrap();
        assert!(
            png.starts_with(&format!("figures/fig{n:02}_")),
            "figure {n} is {png}"
        );
    }
    // The headline says which controller tracks best and by how much.
    assert!(html.contains("tracks best"), "no headline");
    // The chosen precision candidate is the one in bold in its table.
    let design = common::json(&exp.join("design.json"));
    let chosen = design["precision"]["chosen"].as_str().unwrap();
    assert!(
        html.contains(&format!(
            "<td class=\"l\"><b>{}</b></td>",
            chosen.replace('&', "&amp;")
        )),
        "{chosen} is not in bold"
    );
    assert!(!html.contains("NaN"));
    // The design is a short table with a link to the file, not a JSON dump, and it
    // comes after the figures.
    assert!(html.contains("href=\"design.json\"") && !html.contains("<pre>"));
    assert!(html.find("<figure").unwrap() < html.find("<h2>Design</h2>").unwrap());
    common::report_is_readable(&exp);
    // Every run's CSV is linked from the table; the unstable displacement-only loop
    // of Fig. 6 is not drawn as if it had a frequency response.
    assert!(html.contains("href=\"runs/earthquake-tvc.csv\""));
    let fig6 = figs
        .iter()
        .find(|f| f["png"].as_str().unwrap().contains("displacement_frf"))
        .unwrap();
    let cap = fig6["caption"].as_str().unwrap();
    assert!(
        cap.contains("unstable") && cap.contains("not drawn") || cap.contains("damps"),
        "{cap}"
    );
}

#[test]
fn the_run_csvs_can_be_left_out() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args(["experiment", "--quick", "--no-run-csv", "--out", "exp"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let exp = tmp.path().join("exp");
    assert!(!exp.join("runs").exists());
    common::report_is_readable(&exp);
}

#[test]
fn an_unwritable_output_folder_is_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("file"), "").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args(["experiment", "--quick", "--out", "file/exp"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cannot create output folder"), "{err}");
    assert!(!err.contains("tune TVC"), "work started: {err}");
}

#[test]
fn gains_that_make_tvc_unstable_stop_the_experiment_at_the_tuning_step() {
    // The paper's analytic gains (eq. 6-7 with 60 Hz) ignore the 120 Hz valve and the
    // 2 ms of sampling delays of the default twin: the Nyquist test refuses them.
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args(["experiment", "--quick", "--tvc", "analytic", "--out", "exp"])
        .current_dir(d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("tuning") && err.contains("Kfd") && err.contains("modulus margin"),
        "{err}"
    );
    assert!(!d.join("exp/report.json").exists());
    assert!(!err.contains("identify the TVC-controlled table"), "{err}");
}

#[test]
fn the_comparison_runs_on_the_record_and_level_it_is_given() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args([
            "experiment",
            "--quick",
            "--reference",
            "northridge",
            "--peak",
            "0.3",
            "--time-scale",
            "0.5",
            "--out",
            "exp",
        ])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("exp/report.json")).unwrap())
            .unwrap();
    let eq = r["references"]["earthquake"].as_str().unwrap();
    assert!(
        eq.contains("Northridge") && eq.contains("time scale 0.5") && eq.contains("peak 0.300 g"),
        "{eq}"
    );
    let random = r["references"]["random"].as_str().unwrap();
    assert!(random.contains("peak 0.300 g"), "{random}");
    // Every earthquake row ran on that record: its peak reference is 0.3 g.
    for run in r["runs"].as_array().unwrap() {
        let p = run["peak_reference_g"].as_f64().unwrap();
        assert!((p - 0.3).abs() < 1e-9, "{p}");
    }
}
