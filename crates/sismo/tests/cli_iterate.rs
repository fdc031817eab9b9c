//! `sismo iterate` through the binary: on the twin offline (its files, a replay of
//! the saved drive to the last digit, bad options refused) and over UDP against
//! `sismo twin --listen` in real time.

mod common;
use common::*;

#[test]
fn iterate_on_the_twin_writes_its_files_and_the_drive_replays_exactly() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "40", "d.json");
    let mut args = vec!["iterate", "--design", "d.json", "--iterations", "2"];
    args.extend_from_slice(&random_reference("8"));
    args.extend_from_slice(&["--out", "it"]);
    let o = sismo(&args, d);
    ok(&o, "iterate");
    let it = d.join("it");
    let rows = json(&it.join("iterations.json"))["iterations"].clone();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r["iteration"], k);
        for key in [
            "rms_index",
            "rms_index_true",
            "rms_index_sensed",
            "srs_within_10pct",
            "psd_within_3db",
            "correlation",
        ] {
            assert!(r[key].as_f64().is_some_and(f64::is_finite), "{key}: {r}");
        }
        assert!(it.join(format!("iter_{k}")).join("run.csv").exists());
    }
    let sensed = |k: usize| rows[k]["rms_index_sensed"].as_f64().unwrap();
    assert!(sensed(2) < sensed(0), "{rows:?}");
    // How each run was made and what the law said of it: the step, the octave
    // budget (its squares add up to the sensed index), and, after every run
    // learnt from, the correction's gain per octave with why it was held back and
    // the next run's prediction, which that run then carries.
    assert_eq!(rows[0]["step"], "first");
    for (k, r) in rows.iter().enumerate() {
        let oct = r["rms_index_sensed_by_octave"].as_array().unwrap();
        let whole: f64 = oct
            .iter()
            .map(|o| o["sensed"].as_f64().unwrap().powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            (whole - sensed(k)).abs() < 1e-9,
            "{k}: {whole} vs {}",
            sensed(k)
        );
        if k < 2 {
            let c = &r["correction"];
            let bands = c["bands"].as_array().unwrap();
            assert!(!bands.is_empty());
            for b in bands {
                let g = b["gain"].as_f64().unwrap();
                assert!((0.0..=1.0).contains(&g), "{b}");
                let why = &b["limited_by"];
                assert!(
                    why.is_null()
                        || ["coherence", "model_error", "limits", "noise", "band"]
                            .contains(&why.as_str().unwrap()),
                    "{b}"
                );
            }
            let p = c["predicted_rms_index_sensed"].as_f64().unwrap();
            assert_eq!(rows[k + 1]["predicted_rms_index_sensed"].as_f64(), Some(p));
            assert_eq!(rows[k + 1]["step"], "correction");
        }
    }
    assert!(
        rows[2]["correction"].is_null(),
        "nothing is learnt from the last run"
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("correction after iteration 0: gain"), "{err}");
    let s = json(&it.join("summary.json"));
    let best = s["best_iteration"].as_u64().unwrap() as usize;
    assert_eq!(s["rms_index"], rows[best]["rms_index"]);
    let floor = s["noise_floor"].as_f64().unwrap();
    assert!(floor > 0.05 && floor < 0.2, "{s}");
    assert!(
        s["noise_floor_how"]["method"]
            .as_str()
            .unwrap()
            .contains("still test")
    );
    assert!(it.join("convergence.png").exists() && it.join("convergence.svg").exists());
    // The report: what ran, the iterations, the convergence and the comparisons,
    // every link resolving.
    common::report_is_readable(&it);
    let html = std::fs::read_to_string(it.join("report.html")).unwrap();
    assert!(html.contains("convergence.png") && html.contains("figures/psd.png"));
    // Where the error is left: the best run's budget in summary.json (its three
    // parts add up to the sensed index), each iteration's in iterations.json, one
    // line on the terminal and a figure and table in the report.
    let band = s["learning_band_hz"].as_array().unwrap();
    let (lo, hi) = (band[0].as_f64().unwrap(), band[1].as_f64().unwrap());
    assert!(lo > 0.0 && lo < hi, "{band:?}");
    let res = &s["residual"];
    let part = |k: &str| res[k]["sensed"].as_f64().unwrap();
    let whole = (part("below").powi(2) + part("learned").powi(2) + part("above").powi(2)).sqrt();
    let sensed_best = s["rms_index_sensed"].as_f64().unwrap();
    assert!(
        (whole - sensed_best).abs() < 1e-9,
        "{whole} vs {sensed_best}"
    );
    assert_eq!(res["learned"]["lo_hz"].as_f64(), Some(lo));
    assert_eq!(res["above"]["hi_hz"].as_f64(), Some(500.0));
    assert!(res["octaves"].as_array().unwrap().len() >= 9);
    assert!(
        rows.iter()
            .all(|r| r["residual"]["learned"]["sensed"].is_f64())
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("inside the learning band") && out.contains("above it"),
        "{out}"
    );
    assert!(html.contains("Where the error is left") && html.contains("figures/residual.png"));
    // The saved drive replays the best run exactly (same noise seed).
    let seed = s["noise_seed"].as_u64().unwrap().to_string();
    let o = sismo(
        &[
            "run",
            "--design",
            "d.json",
            "--controller",
            "precision",
            "--drive",
            "it/drive.csv",
            "--noise-seed",
            &seed,
            "--out",
            "replay",
        ],
        d,
    );
    ok(&o, "run --drive");
    let r = json(&d.join("replay").join("summary.json"));
    assert_eq!(r["rms_index"], s["rms_index"]);
    assert_eq!(r["rms_index_true_accel"], s["rms_index_true_accel"]);
    // Bad options and files: exit 2, nothing played.
    for (flag, value) in [
        ("--target", "abc"),
        ("--target", "srs:2"),
        ("--gain", "0"),
        ("--start-level", "0"),
        ("--iterations", "99"),
    ] {
        let mut args = vec!["iterate", "--design", "d.json", flag, value];
        args.extend_from_slice(&random_reference("8"));
        args.extend_from_slice(&["--out", "never"]);
        let o = sismo(&args, d);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{flag}: {}", stderr(&o));
        assert!(!d.join("never").join("summary.json").exists());
    }
    std::fs::write(
        d.join("bad_drive.csv"),
        "time_s,reference_m_s2,drive_m_s2\n0,0,0\n0.002,0,0\n0.004,0,0\n",
    )
    .unwrap();
    let o = sismo(
        &[
            "run",
            "--design",
            "d.json",
            "--controller",
            "precision",
            "--drive",
            "bad_drive.csv",
            "--out",
            "bad",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("bad_drive.csv"), "{}", stderr(&o));
}

#[test]
fn iterate_over_udp_plays_in_real_time_and_the_second_run_beats_the_first() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "40", "d.json");
    // An authenticated link, as a lab runs one.
    ok(&sismo(&["key", "--out", "lab.key"], d), "key");
    let (mut server, addr) = twin(d, &["--key-file", "lab.key"]);
    let io = format!("udp://{addr}");
    let mut args = vec![
        "iterate",
        "--design",
        "d.json",
        "--io",
        &io,
        "--key-file",
        "lab.key",
        // The twin shares the two cores: a stall of the machine, not the link,
        // must not abort the iteration (the budget is tested in cli_udp).
        "--timeout-ms",
        "20",
        "--overruns",
        "record",
        "--iterations",
        "1",
    ];
    args.extend_from_slice(&random_reference("6"));
    args.extend_from_slice(&["--out", "udp", "--dashboard", "127.0.0.1:0"]);
    // Watched on the dashboard: every run of the iteration is announced, with its
    // iteration number, and streams frames.
    let mut child = std::process::Command::new(bin())
        .args(&args)
        .current_dir(d)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (dash, token) = dashboard_of(&mut child);
    let mut ws = websocket(dash, &token, None).unwrap();
    let mut runs: Vec<(String, serde_json::Value)> = Vec::new();
    let mut frames = 0;
    while let Some(m) = next(&mut ws) {
        let run = match m["type"].as_str().unwrap() {
            "hello" => m["run"].clone(),
            "run" => m.clone(),
            "frame" => {
                frames += 1;
                continue;
            }
            _ => continue,
        };
        if !run.is_null() {
            runs.push((
                run["what"].as_str().unwrap().to_string(),
                run["iteration"].clone(),
            ));
        }
    }
    let o = child.wait_with_output().unwrap();
    ok(&o, "iterate over udp");
    assert!(frames > 20, "{frames} frames");
    let whats: Vec<&str> = runs.iter().map(|(w, _)| w.as_str()).collect();
    assert_eq!(
        whats,
        ["still test", "iteration 0", "iteration 1"],
        "{runs:?}"
    );
    assert_eq!(runs[2].1, 1);
    server.wait().unwrap();
    let err = stderr(&o);
    assert!(err.contains("[iteration 1]"), "{err}");
    let rows = json(&d.join("udp").join("iterations.json"))["iterations"].clone();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let sensed = |k: usize| rows[k]["rms_index_sensed"].as_f64().unwrap();
    assert!(sensed(1) < sensed(0), "{rows:?}");
    // The twin over UDP reports the platform: the true index is there too.
    assert!(rows[1]["rms_index_true"].as_f64().is_some());
}

/// Over UDP against `sismo twin --listen`, in real time: two iterations on
/// Northridge (×0.5, 0.5 g), each better than the one before (the record whose
/// first correction used to make it worse).
#[test]
fn iterate_over_udp_on_northridge_improves_twice() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "40", "d.json");
    let (mut server, addr) = twin(d, &[]);
    let io = format!("udp://{addr}");
    let o = sismo(
        &[
            "iterate",
            "--design",
            "d.json",
            "--io",
            &io,
            "--timeout-ms",
            "20",
            "--overruns",
            "record",
            "--iterations",
            "2",
            "--reference",
            "northridge",
            "--time-scale",
            "0.5",
            "--peak",
            "0.5",
            "--out",
            "nor",
        ],
        d,
    );
    ok(&o, "iterate over udp on Northridge");
    server.kill().unwrap();
    let _ = server.wait();
    let rows = json(&d.join("nor").join("iterations.json"))["iterations"].clone();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3, "{rows:?}");
    let sensed: Vec<f64> = rows
        .iter()
        .map(|r| r["rms_index_sensed"].as_f64().unwrap())
        .collect();
    eprintln!("Northridge over UDP, sensed: {sensed:?}");
    assert!(sensed[1] < sensed[0] && sensed[2] < sensed[1], "{sensed:?}");
}
