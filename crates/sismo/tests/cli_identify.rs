//! End-to-end tests of `sismo identify`, `sismo frf`, `sismo demo` and `sismo bench`
//! through the real binary in temporary folders.

mod common;
use common::*;

use sismo_core::filter::{SosCoeffs, SosFilter};
use sismo_core::paper;
use sismo_core::signal::{Gaussian, band_limited_noise};
use std::path::{Path, PathBuf};
use std::process::Output;

/// A 60 s record of eq. 25 with 2 % output noise: columns t, cmd, acc.
fn write_record(dir: &Path, seconds: f64) -> PathBuf {
    let fs = 1000.0;
    let n = (seconds * fs) as usize;
    let u = band_limited_noise(n, fs, 1.0, 150.0, 4).unwrap();
    let sos = paper::eq25().to_zpk().to_sos().unwrap();
    let c = SosCoeffs::new(&sos).unwrap();
    let mut f = SosFilter::new(&c);
    let mut y = vec![0.0; n];
    f.process(&c, &u, &mut y);
    let mut g = Gaussian::new(8);
    let mut s = String::from("t,cmd,acc\n");
    for k in 0..n {
        s.push_str(&format!(
            "{},{},{}\n",
            k as f64 / fs,
            u[k],
            y[k] + 0.01 * g.sample()
        ));
    }
    let p = dir.join("record.csv");
    std::fs::write(&p, s).unwrap();
    p
}

const BASE: [&str; 8] = [
    "identify",
    "--input",
    "record.csv",
    "--fs",
    "1000",
    "--input-col",
    "cmd",
    "--output-col",
];

fn identify(dir: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&str> = BASE.to_vec();
    args.push("acc");
    args.extend_from_slice(extra);
    sismo(&args, dir)
}

#[test]
fn identify_writes_a_scipy_readable_model_and_the_frf() {
    let tmp = tempfile::tempdir().unwrap();
    write_record(tmp.path(), 60.0);
    let o = identify(
        tmp.path(),
        &[
            "--orders",
            "6,6",
            "--band",
            "2,100",
            "--out",
            "out/model.json",
            "--frf-out",
            "out/frf.csv",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("fitted (6,6) model"), "{stdout}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out/model.json")).unwrap())
            .unwrap();
    assert_eq!(m["fs"], 1000.0);
    let num: Vec<f64> = serde_json::from_value(m["num"].clone()).unwrap();
    let den: Vec<f64> = serde_json::from_value(m["den"].clone()).unwrap();
    assert_eq!((num.len(), den.len()), (7, 7));
    assert_eq!(den[0], 1.0);
    assert_eq!(m["nmp_zeros"].as_array().unwrap().len(), 3);
    assert!(m["fit"]["max_rel_error"].as_f64().unwrap() < 0.05);
    assert_eq!(m["fit"]["stable"], true);
    // The model reproduces eq. 25 (what the record came from).
    let tf = sismo_core::tf::Tf::new(num, den, sismo_core::tf::Domain::discrete(1000.0)).unwrap();
    let f: Vec<f64> = (0..99).map(|k| 2.0 + k as f64).collect();
    for (a, b) in tf
        .freq_response(&f)
        .iter()
        .zip(paper::eq25().freq_response(&f))
    {
        assert!((a - b).norm() < 0.01 * b.norm());
    }
    let frf = std::fs::read_to_string(tmp.path().join("out/frf.csv")).unwrap();
    let header = frf.lines().next().unwrap();
    assert!(header.starts_with("freq_hz,h1_re,h1_im"), "{header}");
    assert!(header.contains("coherence") && header.contains("model_re"));
    assert_eq!(frf.lines().count(), 1 + 1025);
}

#[test]
fn delay_model_has_no_far_zero() {
    let tmp = tempfile::tempdir().unwrap();
    write_record(tmp.path(), 60.0);
    let o = identify(
        tmp.path(),
        &[
            "--orders", "3,6", "--delay", "3", "--band", "2,100", "--out", "m.json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("m.json")).unwrap()).unwrap();
    assert_eq!(m["fit"]["input_delay_samples"], 3);
    // The delay is folded into num/den so that scipy reads the model unchanged.
    assert_eq!(
        m["num"].as_array().unwrap().len(),
        m["den"].as_array().unwrap().len()
    );
    assert!(m["fit"]["max_rel_error"].as_f64().unwrap() < 0.1);
}

#[test]
fn frf_command_writes_csv() {
    let tmp = tempfile::tempdir().unwrap();
    write_record(tmp.path(), 20.0);
    let o = sismo(
        &[
            "frf",
            "--input",
            "record.csv",
            "--fs",
            "1000",
            "--input-col",
            "cmd",
            "--output-col",
            "acc",
            "--nperseg",
            "1024",
            "--out",
            "f.csv",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(tmp.path().join("f.csv")).unwrap();
    assert_eq!(text.lines().count(), 1 + 513);
    // Every numeric cell parses (no NaN written).
    for line in text.lines().skip(1) {
        for cell in line.split(',') {
            let v: f64 = cell.parse().unwrap();
            assert!(!v.is_nan());
        }
    }
}

fn expect_refusal(dir: &Path, args: &[&str], needle: &str) {
    let o = sismo(args, dir);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "args {args:?}: {err}");
    assert!(
        err.contains(needle),
        "args {args:?}: expected '{needle}' in: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_refused_with_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_record(d, 10.0);
    let id = |extra: &[&str]| {
        let mut a: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
        a.push("acc".into());
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let run = |args: Vec<String>, needle: &str| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        expect_refusal(d, &refs, needle);
    };
    // Missing and unknown column.
    let mut a = id(&["--out", "m.json"]);
    a[8] = "accel".into();
    run(a, "no column named 'accel'");
    // Record too short for the segment length.
    run(
        id(&["--nperseg", "16384", "--out", "m.json"]),
        "one segment needs 16384",
    );
    // Band outside Nyquist.
    run(id(&["--band", "2,600", "--out", "m.json"]), "Nyquist");
    // Orders the data cannot support.
    run(
        id(&[
            "--orders",
            "12,12",
            "--band",
            "10,12",
            "--nperseg",
            "1024",
            "--out",
            "m.json",
        ]),
        "cannot support",
    );
    // Malformed flags.
    run(id(&["--orders", "6", "--out", "m.json"]), "--orders");
    run(
        id(&["--window", "kaiser", "--out", "m.json"]),
        "invalid value 'kaiser' for '--window",
    );
    run(id(&["--overlap", "1.5", "--out", "m.json"]), "--overlap");
    assert!(
        !d.join("m.json").exists(),
        "a refused run must not write a model"
    );

    // Non-numeric cell: the line and column are named.
    std::fs::write(d.join("bad.csv"), "t,cmd,acc\n0,1,2\n0.001,x1,3\n").unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "bad.csv".into();
    run(a, "line 3, column 'cmd': 'x1' is not a number");
    // NaN and infinity.
    std::fs::write(d.join("nan.csv"), "t,cmd,acc\n0,1,NaN\n").unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "nan.csv".into();
    run(a, "line 2, column 'acc': NaN is not a finite number");
    std::fs::write(d.join("inf.csv"), "t,cmd,acc\n0,inf,1\n").unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "inf.csv".into();
    run(a, "not a finite number");
    // Empty file, header only, missing file.
    std::fs::write(d.join("empty.csv"), "").unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "empty.csv".into();
    run(a, "empty");
    std::fs::write(d.join("header.csv"), "t,cmd,acc\n").unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "header.csv".into();
    run(a, "no data rows");
    let mut a = id(&["--out", "m.json"]);
    a[2] = "missing.csv".into();
    run(a, "cannot read missing.csv");
    // Bad sample rate.
    let mut a = id(&["--out", "m.json"]);
    a[4] = "-5".into();
    run(a, "--fs");
    let mut a = id(&["--out", "m.json"]);
    a[4] = "1e308".into();
    run(a, "--fs must be a sample rate in [1, 1e6] Hz");
    // Numerics that would emit garbage: a constant channel, a cell too large to
    // square, and a fit that does not describe the data.
    let mut rows = String::from("t,cmd,acc\n");
    for k in 0..4000 {
        rows.push_str(&format!(
            "{},{},0\n",
            k as f64 / 1000.0,
            ((k * 7919) % 13) as f64
        ));
    }
    std::fs::write(d.join("flat.csv"), &rows).unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "flat.csv".into();
    run(a, "column 'acc' is constant");
    let mut big = String::from("t,cmd,acc\n");
    for k in 0..4000 {
        let v = if k == 100 {
            1e308
        } else {
            ((k * 31) % 17) as f64
        };
        big.push_str(&format!(
            "{},{},{}\n",
            k as f64 / 1000.0,
            ((k * 7919) % 13) as f64,
            v
        ));
    }
    std::fs::write(d.join("big.csv"), &big).unwrap();
    let mut a = id(&["--out", "m.json"]);
    a[2] = "big.csv".into();
    run(a, "too large");
    let mut fa = vec![
        "frf",
        "--input",
        "big.csv",
        "--fs",
        "1000",
        "--input-col",
        "cmd",
    ];
    fa.extend_from_slice(&["--output-col", "acc", "--nperseg", "256", "--out", "f.csv"]);
    expect_refusal(d, &fa, "too large");
    assert!(!d.join("f.csv").exists());
    // Output unrelated to the input: nothing to identify.
    let mut g = Gaussian::new(3);
    let mut noise = String::from("t,cmd,acc\n");
    for k in 0..20000 {
        noise.push_str(&format!(
            "{},{},{}\n",
            k as f64 / 1000.0,
            g.sample(),
            g.sample()
        ));
    }
    std::fs::write(d.join("noise.csv"), &noise).unwrap();
    let mut a = id(&[
        "--nperseg",
        "512",
        "--min-coherence",
        "0",
        "--out",
        "m.json",
    ]);
    a[2] = "noise.csv".into();
    run(a, "does not describe the data");
    assert!(!d.join("m.json").exists());
}

#[test]
fn demo_runs_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let o = sismo(&["demo", "--duration", "30", "--out", "demo"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("max FRF error 2–100 Hz"), "{stdout}");
    for f in ["test.csv", "frf.csv", "model.json"] {
        assert!(tmp.path().join("demo").join(f).exists(), "{f}");
    }
}

#[test]
fn bench_prints_json_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let o = sismo(
        &[
            "bench",
            "--only",
            "fit_levy_sk_6_6_200",
            "--json",
            "--seconds",
            "0.05",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let line = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["name"], "fit_levy_sk_6_6_200");
    for k in ["median_s", "min_s", "max_s"] {
        assert!(v[k].as_f64().unwrap() > 0.0);
    }
    assert!(v["runs"].as_u64().unwrap() >= 5);
    expect_refusal(
        tmp.path(),
        &["bench", "--only", "nothing"],
        "no such benchmark",
    );
}
