//! The first hour at a real table, through the binary: a record's unit read from
//! its header or refused, a design played only on the table it was made on (or
//! with `--allow-other-rig`), `precision` by default, `sismo twin --listen` that
//! stays up, and `rt` over UDP that never plays a twin's design on a rig.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// A 20 s record CSV under `header`: 2 Hz under a sin² envelope, peak 0.49 in
/// the column's own unit.
fn record(dir: &Path, name: &str, header: &str) {
    let mut text = format!("{header}\n");
    for k in 0..4000 {
        let t = k as f64 * 0.005;
        let env = (std::f64::consts::PI * t / 20.0).sin().powi(2);
        let a = 0.49 * (2.0 * std::f64::consts::PI * 2.0 * t).sin() * env;
        text.push_str(&format!("{t},{a}\n"));
    }
    std::fs::write(dir.join(name), text).unwrap();
}

/// The newcomer's rig: the default with a 400 kg payload and an 80 Hz valve.
fn other_rig(dir: &Path) {
    let o = sismo(&["rig", "--print-default"], dir);
    ok(&o, "rig --print-default");
    let text: String = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            if l.starts_with("payload_kg") {
                "payload_kg = 400.0".to_string()
            } else if l.starts_with("natural_freq_hz") {
                "natural_freq_hz = 80.0".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("my-rig.toml"), text).unwrap();
}

#[test]
fn a_record_plays_in_the_unit_its_header_names_and_a_column_without_one_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "20", "d.json");
    record(d, "ms2.csv", "Time (s),Acceleration (m/s^2)");
    record(d, "plain.csv", "time,accel");
    let run = |reference: &str, out: &str, extra: &[&str]| {
        let mut args = vec![
            "run",
            "--design",
            "d.json",
            "--controller",
            "tvc",
            "--reference",
            reference,
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        sismo(&args, d)
    };
    let o = run("ms2.csv", "ms2", &[]);
    ok(&o, "m/s² record");
    let s = json(&d.join("ms2/summary.json"));
    let peak_m_s2 = s["peak_reference_g"].as_f64().unwrap() * 9.80665;
    assert!((peak_m_s2 - 0.49).abs() < 0.01, "{peak_m_s2}");
    assert_eq!(s["reference_unit"], "m/s² (column 'Acceleration (m/s^2)')");
    let o = run("plain.csv", "plain", &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("'accel' names no unit"), "{err}");
    assert!(err.contains("--units g|m/s2|cm/s2"), "{err}");
    assert!(!d.join("plain").exists(), "a refusal left a folder behind");
    let o = run("plain.csv", "given", &["--units", "m/s2"]);
    ok(&o, "--units m/s2");
    let s = json(&d.join("given/summary.json"));
    let peak_m_s2 = s["peak_reference_g"].as_f64().unwrap() * 9.80665;
    assert!((peak_m_s2 - 0.49).abs() < 0.01, "{peak_m_s2}");
    let o = run("plain.csv", "x", &["--units", "ft/s2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--units"), "{}", stderr(&o));
}

#[test]
fn a_design_plays_on_its_own_table_and_another_only_when_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "20", "d.json");
    other_rig(d);
    let run = |out: &str, extra: &[&str]| {
        let mut args = vec!["run", "--design", "d.json", "--duration", "4", "--out", out];
        args.extend_from_slice(extra);
        sismo(&args, d)
    };
    // Its own table (the design's twin, or the same rig named again) plays, and
    // with no controller named the design's best, precision, is the one played.
    let o = run("own", &[]);
    ok(&o, "own table");
    let s = json(&d.join("own/summary.json"));
    assert_eq!(s["controller"], "precision");
    assert!(s.get("warnings").is_none(), "{s}");
    // Another table is refused, naming each difference with both values.
    let o = run("other", &["--rig", "my-rig.toml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    for needle in [
        "moving mass 540.0 kg in the design, 790.0 kg on this rig",
        "valve natural frequency 120.0 Hz in the design, 80.0 Hz on this rig",
        "oil-column frequency",
        "--allow-other-rig",
        "sismo design --rig my-rig.toml",
    ] {
        assert!(err.contains(needle), "{needle}: {err}");
    }
    assert!(!d.join("other/summary.json").exists());
    // Allowed, it plays with the warning in the console and in summary.json.
    let o = run("allowed", &["--rig", "my-rig.toml", "--allow-other-rig"]);
    ok(&o, "--allow-other-rig");
    assert!(stderr(&o).contains("warning: the design was made on another table"));
    let s = json(&d.join("allowed/summary.json"));
    let w = s["warnings"][0].as_str().unwrap();
    assert!(w.contains("790.0 kg on this rig"), "{w}");
    // The same refusal for iterate and the study.
    for args in [
        vec![
            "iterate",
            "--design",
            "d.json",
            "--rig",
            "my-rig.toml",
            "--out",
            "it",
        ],
        vec![
            "study",
            "--design",
            "d.json",
            "--rig",
            "my-rig.toml",
            "--out",
            "st",
        ],
    ] {
        let o = sismo(&args, d);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("790.0 kg on this rig"),
            "{}",
            stderr(&o)
        );
    }
}

#[test]
fn the_twin_server_stays_up_while_nobody_talks_to_it() {
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(bin())
        .args(["twin", "--listen", "127.0.0.1:0"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    listening(&mut child);
    std::thread::sleep(Duration::from_secs(15));
    let still_up = child.try_wait().unwrap().is_none();
    child.kill().unwrap();
    let _ = child.wait();
    assert!(
        still_up,
        "sismo twin --listen exited after 15 s without a controller"
    );
    // With --idle-timeout it leaves when asked to.
    let o = sismo(
        &["twin", "--listen", "127.0.0.1:0", "--idle-timeout", "1"],
        tmp.path(),
    );
    ok(&o, "twin --idle-timeout 1");
    assert!(
        stderr(&o).contains("no controller for 1 s"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn rt_over_udp_without_a_design_never_plays_a_twin_s_design() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    other_rig(d);
    let (mut server, addr) = twin(d, &["--rig", "my-rig.toml"]);
    let io = format!("udp://{addr}");
    // A short random test on this rig over the link, with what a case adds.
    let hil = |lead: &[&'static str], tail: &[&'static str]| -> Vec<String> {
        let mut v: Vec<String> = lead.iter().map(|s| s.to_string()).collect();
        v.extend(
            [
                "--io",
                io.as_str(),
                "--rig",
                "my-rig.toml",
                "--reference",
                "random",
                "--duration",
                "2",
            ]
            .map(String::from),
        );
        v.extend(tail.iter().map(|s| s.to_string()));
        v.extend(["--out".to_string(), "hil".to_string()]);
        v
    };
    for cmd in ["rt", "iterate"] {
        let args = hil(&[cmd], &[]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = sismo(&args, d);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(&format!("sismo design --io {io}")),
            "{cmd}: {err}"
        );
        assert!(!err.contains("designing on the twin"), "{cmd}: {err}");
        assert!(!d.join("hil").exists(), "{cmd} left a folder");
    }
    // Given a design made on a twin, rt plays and says it was not measured on
    // this rig; that rig says it is a twin, so its overruns are recorded.
    design_on_twin(d, "20", "d.json");
    let args = hil(&["rt", "--design", "d.json"], &["--timeout-ms", "100"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = sismo(&args, d);
    ok(&o, "rt over UDP with a twin's design");
    let s = json(&d.join("hil/summary.json"));
    let w = s["warnings"].as_array().unwrap();
    assert!(
        w.iter()
            .any(|w| w.as_str().unwrap().contains("not measured on this rig")),
        "{w:?}"
    );
    assert_eq!(s["on_overrun"], "record");
    server.kill().unwrap();
    let _ = server.wait();
}

/// rt on the in-process twin: overruns recorded by default, the run's metrics
/// and the files written said as `sismo run` says them, `aborted` false.
#[test]
fn rt_on_the_twin_records_overruns_and_prints_what_run_prints() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "20", "d.json");
    let o = sismo(
        &["rt", "--design", "d.json", "--duration", "2", "--out", "rt"],
        d,
    );
    ok(&o, "rt --io twin");
    let out = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "precision: RMS index (eq. 27)",
        "lab metrics: peak error",
        "wrote rt/run.csv, meta.json and summary.json",
    ] {
        assert!(out.contains(needle), "{needle}: {out}");
    }
    let s = json(&d.join("rt/summary.json"));
    assert_eq!(s["on_overrun"], "record");
    assert_eq!(s["aborted"], false);
    assert!(s["abort"].is_null());
}
