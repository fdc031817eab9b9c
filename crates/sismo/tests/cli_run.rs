//! End-to-end tests of `sismo run` and `sismo rig` in temporary folders.

mod common;
use common::*;

use std::path::Path;
use std::process::Output;

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn refused(dir: &Path, args: &[&str], needle: &str) {
    let o = sismo(args, dir);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", err(&o));
    assert!(
        err(&o).contains(needle),
        "{args:?}: expected '{needle}' in {}",
        err(&o)
    );
    assert!(!err(&o).contains("panicked"));
}

#[test]
fn run_tvc_on_a_random_reference_writes_csv_and_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = sismo(
        &[
            "run",
            "--controller",
            "tvc",
            "--reference",
            "random",
            "--band",
            "2,45",
            "--peak",
            "0.5",
            "--duration",
            "3",
            "--out",
            "r",
        ],
        d,
    );
    assert!(o.status.success(), "{}", err(&o));
    let csv = std::fs::read_to_string(d.join("r/run.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "time_s",
        "reference_m_s2",
        "shaped_reference_m_s2",
        "accel_measured_m_s2",
        "disp_measured_m",
        "valve_command",
    ] {
        assert!(header.contains(col), "{col} missing in {header}");
    }
    assert_eq!(csv.lines().count(), 1 + 3000);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("r/summary.json")).unwrap()).unwrap();
    for k in [
        "rms_index",
        "peak_error",
        "delay_samples",
        "rms_index_true_accel",
        "rms_index_in_band_60hz",
    ] {
        assert!(!s[k].is_null(), "{k} missing");
    }
    // TVC alone on a 2–45 Hz random reference: an error about the reference's size
    // (1.038 measured here; the paper's TVC scores 1.45 on its own table).
    let idx = s["rms_index"].as_f64().unwrap();
    assert!((0.97..1.11).contains(&idx), "rms_index {idx}");
    assert_eq!(s["format"], "sismo-run-summary");
    assert!(s["tvc"]["tuning"]["modulus_margin"].as_f64().unwrap() >= 0.5);
    // No NaN anywhere in the record.
    assert!(!csv.contains("NaN") && !csv.contains("nan"));
}

#[test]
fn run_an_earthquake_time_compressed_and_a_record_from_files() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = sismo(
        &[
            "run",
            // TVC: no pre-actuation, so the run is the record's own length.
            "--controller",
            "tvc",
            "--reference",
            "northridge",
            "--time-scale",
            "0.5",
            "--peak",
            "0.3",
            "--out",
            "n",
        ],
        d,
    );
    assert!(o.status.success(), "{}", err(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("n/summary.json")).unwrap()).unwrap();
    assert!(s["reference"].as_str().unwrap().contains("time scale 0.5"));
    assert_eq!(s["samples"], 10_000);
    // Two-column CSV record in g.
    let mut text = String::from("time_s,accel_g\n");
    for k in 0..400 {
        let t = k as f64 * 0.005;
        text.push_str(&format!(
            "{t},{}\n",
            0.2 * (2.0 * std::f64::consts::PI * 4.0 * t).sin()
        ));
    }
    std::fs::write(d.join("rec.csv"), text).unwrap();
    let o = sismo(&["run", "--reference", "rec.csv", "--out", "c"], d);
    assert!(o.status.success(), "{}", err(&o));
}

#[test]
fn rig_prints_its_default_and_reports_the_linearisation() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = sismo(&["rig", "--print-default"], d);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains("platform_kg") && text.contains("payload_kg"));
    std::fs::write(
        d.join("rig.toml"),
        text.replace("payload_kg = 150.0", "payload_kg = 300.0"),
    )
    .unwrap();
    let o = sismo(&["rig", "--rig", "rig.toml"], d);
    assert!(o.status.success(), "{}", err(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("moving mass 690 kg"), "{out}");
    // The root at the origin (the table's position) has no damping ratio, and says
    // why; every other line has one in [0, 1].
    assert!(out.contains("integrator: the table's position"), "{out}");
    for l in out
        .lines()
        .filter(|l| l.contains("ζ ") && !l.contains("integrator"))
    {
        let z: f64 = l.rsplit("ζ ").next().unwrap().trim().parse().unwrap();
        assert!((0.0..=1.0).contains(&z), "{l}");
    }
    let o = sismo(
        &[
            "run",
            "--rig",
            "rig.toml",
            "--duration",
            "2",
            "--out",
            "heavy",
        ],
        d,
    );
    assert!(o.status.success(), "{}", err(&o));
}

#[test]
fn a_custom_generator_is_used_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = sismo(
        &[
            "run",
            "--gsig",
            "3.77,9.86",
            "--duration",
            "2",
            "--out",
            "g",
        ],
        d,
    );
    assert!(o.status.success(), "{}", err(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("g/summary.json")).unwrap()).unwrap();
    assert_eq!(s["tvc"]["gsig"]["vg"], 3.77);
    assert_eq!(s["tvc"]["gsig"]["dg"], 9.86);
}

#[test]
fn bad_input_is_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let default =
        String::from_utf8_lossy(&sismo(&["rig", "--print-default"], d).stdout).into_owned();
    std::fs::write(
        d.join("unknown.toml"),
        default.replace("[mass]", "[mass]\nplatfrom_kg = 1.0"),
    )
    .unwrap();
    refused(
        d,
        &["run", "--rig", "unknown.toml", "--out", "x"],
        "platfrom_kg",
    );
    std::fs::write(
        d.join("neg.toml"),
        default.replace("platform_kg = 380.0", "platform_kg = -380.0"),
    )
    .unwrap();
    refused(
        d,
        &["run", "--rig", "neg.toml", "--out", "x"],
        "mass.platform_kg",
    );
    std::fs::write(
        d.join("vol.toml"),
        default.replace("dead_volume_m3 = 4.37e-5", "dead_volume_m3 = 0.0"),
    )
    .unwrap();
    refused(d, &["rig", "--rig", "vol.toml"], "cylinder.dead_volume_m3");
    // Values that parse but no table has: every problem named at once, no hang, no
    // panic in the twin.
    let many = default
        .replace("min_pa = 0.0", "min_pa = 3e7")
        .replace("bulk_modulus_pa = 700000000.0", "bulk_modulus_pa = 1e300")
        .replace("accel_range_m_s2 = 49.03325", "accel_range_m_s2 = 5e-324");
    assert_ne!(many, default, "the edits must apply");
    std::fs::write(d.join("many.toml"), many).unwrap();
    for args in [
        &["rig", "--rig", "many.toml"][..],
        &["run", "--rig", "many.toml", "--out", "x"][..],
    ] {
        let o = sismo(args, d);
        assert_eq!(o.status.code(), Some(2), "{}", err(&o));
        for needle in [
            "3 problems",
            "hydraulics.min_pa",
            "hydraulics.bulk_modulus_pa",
            "sensors.accel_range_m_s2",
        ] {
            assert!(err(&o).contains(needle), "{needle}: {}", err(&o));
        }
    }
    std::fs::write(
        d.join("relief.toml"),
        default.replace("relief_pa = 23000000.0", "relief_pa = inf"),
    )
    .unwrap();
    refused(d, &["rig", "--rig", "relief.toml"], "hydraulics.relief_pa");
    // Limits beyond what the hydraulics can do.
    std::fs::write(
        d.join("fastlim.toml"),
        default.replace("velocity_m_per_s = 0.34", "velocity_m_per_s = 0.9"),
    )
    .unwrap();
    refused(d, &["rig", "--rig", "fastlim.toml"], "the valve can drive");
    // A reference beyond the rig's limits: refused with the scale that fits.
    refused(
        d,
        &[
            "run",
            "--reference",
            "sine",
            "--frequency",
            "0.5",
            "--peak",
            "1.0",
            "--out",
            "x",
        ],
        "scale it by",
    );
    let too_fast = [
        "run",
        "--controller",
        "tvc",
        "--reference",
        "random",
        "--peak",
        "3",
        "--out",
        "x",
    ];
    refused(d, &too_fast, "velocity limit");
    // Every limit it goes beyond is named, with its factor.
    let o = sismo(&too_fast, d);
    assert!(
        err(&o).contains("beyond the limits: velocity"),
        "{}",
        err(&o)
    );
    // A negative number is a value, refused as one (not taken for a flag).
    refused(
        d,
        &["run", "--reference", "random", "--peak", "-1", "--out", "x"],
        "--peak must lie in (0, 20] g, got -1",
    );
    refused(
        d,
        &[
            "run",
            "--reference",
            "sine",
            "--frequency",
            "40",
            "--peak",
            "2.5",
            "--out",
            "x",
        ],
        "acceleration limit",
    );
    // Records: one-column CSV, empty CSV, malformed AT2, missing file.
    std::fs::write(d.join("one.csv"), "accel\n0.1\n0.2\n").unwrap();
    refused(
        d,
        &["run", "--reference", "one.csv", "--out", "x"],
        "two columns",
    );
    std::fs::write(d.join("empty.csv"), "").unwrap();
    refused(
        d,
        &["run", "--reference", "empty.csv", "--out", "x"],
        "empty or has no header",
    );
    // Files whose shape would be misread: refused, the reason named.
    std::fs::write(d.join("dup.csv"), "t,t\n0,0.1\n0.01,0.2\n").unwrap();
    refused(
        d,
        &["run", "--reference", "dup.csv", "--out", "x"],
        "two columns are named 't'",
    );
    std::fs::write(d.join("nohead.csv"), "0,0.1\n0.01,0.2\n0.02,0.1\n").unwrap();
    refused(
        d,
        &["run", "--reference", "nohead.csv", "--out", "x"],
        "not column names",
    );
    let short: String = std::iter::once("time_s,accel_g\n".to_string())
        .chain((0..5).map(|k| format!("{},{}\n", k as f64 * 0.01, 0.1 * (k % 2) as f64)))
        .collect();
    std::fs::write(d.join("short.csv"), short).unwrap();
    refused(
        d,
        &["run", "--reference", "short.csv", "--out", "x"],
        "at least 0.5 s",
    );
    let flat: String = std::iter::once("time_s,accel_g\n".to_string())
        .chain((0..200).map(|k| format!("{},0.3\n", k as f64 * 0.01)))
        .collect();
    std::fs::write(d.join("flat.csv"), flat).unwrap();
    refused(
        d,
        &["run", "--reference", "flat.csv", "--out", "x"],
        "nothing to play",
    );
    std::fs::write(
        d.join("bad.AT2"),
        "PEER\nEv\nUNITS OF G\nNPTS=  4, DT= .01 SEC\n .1 .2 .3\n",
    )
    .unwrap();
    refused(
        d,
        &["run", "--reference", "bad.AT2", "--out", "x"],
        "NPTS = 4",
    );
    // Sizes that come from a file are bounded before anything is allocated.
    std::fs::write(
        d.join("huge.AT2"),
        "PEER\nEv\nUNITS OF G\nNPTS= 1000000000000, DT= .01 SEC\n .1 .2 .3\n",
    )
    .unwrap();
    refused(
        d,
        &["run", "--reference", "huge.AT2", "--out", "x"],
        "beyond the 10000000 samples",
    );
    std::fs::write(
        d.join("slow.AT2"),
        "PEER\nEv\nUNITS OF G\nNPTS= 4, DT= 1000.0 SEC\n .1 .2 -.3 .1\n",
    )
    .unwrap();
    refused(
        d,
        &["run", "--reference", "slow.AT2", "--out", "x"],
        "at most 3600 s",
    );
    std::fs::write(
        d.join("slow.csv"),
        "time_s,accel_g\n0,0.1\n5000,-0.2\n10000,0.1\n",
    )
    .unwrap();
    refused(
        d,
        &["run", "--reference", "slow.csv", "--out", "x"],
        "at most 3600 s",
    );
    std::fs::write(
        d.join("fast.toml"),
        default.replace("sample_rate_hz = 1000.0", "sample_rate_hz = 1e9"),
    )
    .unwrap();
    refused(
        d,
        &["run", "--rig", "fast.toml", "--out", "x"],
        "simulation.sample_rate_hz",
    );
    for (name, body, needle) in [
        (
            "delay.json",
            r#"{"fs": 1000, "num": [1.0], "den": [1.0, -0.5], "delay": 10000000000}"#,
            "delay",
        ),
        (
            "order.json",
            &format!(
                r#"{{"fs": 1000, "num": [1.0], "den": [{}]}}"#,
                vec!["0.001"; 1001].join(",")
            ),
            "at most 101",
        ),
    ] {
        std::fs::write(d.join(name), body).unwrap();
        refused(
            d,
            &["inverse", "--model", name, "--out", "inv.json"],
            needle,
        );
    }
    // A refused run leaves no output folder behind.
    assert!(!d.join("x").exists());
    refused(
        d,
        &["run", "--reference", "nothing-here.at2", "--out", "x"],
        "no such file",
    );
    refused(
        d,
        &["run", "--controller", "magic", "--out", "x"],
        "--controller 'magic'",
    );
    refused(
        d,
        &["run", "--gsig", "wobbly", "--out", "x"],
        "--gsig 'wobbly'",
    );
    // An output folder that cannot be written.
    std::fs::write(d.join("file"), "").unwrap();
    refused(
        d,
        &["run", "--out", "file/sub"],
        "cannot create output folder",
    );
    assert!(!d.join("x/run.csv").exists());
}

#[test]
fn a_reader_that_goes_away_ends_the_program_quietly() {
    // `sismo demo | head -1`: the pipe closes while sismo still prints.
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(bin())
        .args(["demo", "--out", "demo"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(!first.is_empty());
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!e.contains("panicked"), "{e}");
    assert_eq!(out.status.code(), Some(141), "{e}");
}

#[test]
fn a_record_s_unit_comes_from_its_column_name_and_any_line_ending_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let g = 9.80665;
    let a = |k: usize| 0.2 * (0.05 * k as f64).sin() * (0.001 * k as f64).cos();
    // In g, LF endings.
    let in_g: String = std::iter::once("time_s,accel_g\n".to_string())
        .chain((0..2000).map(|k| format!("{},{}\n", k as f64 * 0.005, a(k))))
        .collect();
    std::fs::write(d.join("g.csv"), in_g).unwrap();
    // The same record in m/s², with a byte-order mark and CR-only endings.
    let mut in_si = vec![0xEF, 0xBB, 0xBF];
    in_si.extend_from_slice(b"time_s,accel_m_s2\r");
    for k in 0..2000 {
        in_si.extend_from_slice(format!("{},{}\r", k as f64 * 0.005, a(k) * g).as_bytes());
    }
    std::fs::write(d.join("si.csv"), in_si).unwrap();
    for (f, out) in [("g.csv", "g"), ("si.csv", "si")] {
        ok(
            &sismo(
                &["run", "--controller", "tvc", "--reference", f, "--out", out],
                d,
            ),
            f,
        );
    }
    let (rg, rs) = (
        column(d, "g", "reference_m_s2"),
        column(d, "si", "reference_m_s2"),
    );
    assert_eq!(rg.len(), rs.len());
    let peak = rg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 1.0, "{peak}");
    for (x, y) in rg.iter().zip(&rs) {
        assert!((x - y).abs() <= 1e-9 * peak, "{x} vs {y}");
    }
}

#[test]
fn an_earlier_run_is_not_overwritten_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let args = [
        "run",
        "--reference",
        "sine",
        "--duration",
        "1",
        "--out",
        "r",
    ];
    let o = sismo(&args, d);
    assert!(o.status.success(), "{}", err(&o));
    let before = std::fs::read(d.join("r/run.csv")).unwrap();
    let o = sismo(
        &[
            "run",
            "--reference",
            "random",
            "--duration",
            "1",
            "--out",
            "r",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err(&o).contains("--force") && err(&o).contains("earlier run"),
        "{}",
        err(&o)
    );
    assert_eq!(
        std::fs::read(d.join("r/run.csv")).unwrap(),
        before,
        "the earlier run was touched"
    );
    let mut forced = args.to_vec();
    forced.push("--force");
    assert!(sismo(&forced, d).status.success());
}
