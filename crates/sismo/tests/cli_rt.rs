//! The real-time loop through the real binary: a normal run, a SIGKILL in the middle
//! (the recorder loses at most its flush interval), and refused configuration.

mod common;
use common::{one_at_a_time, sismo};

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn rt_run_records_every_tick_with_timing() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let o = sismo(
        &[
            "rt",
            // The recording and the clock are tested on TVC (no pre-actuation).
            "--controller",
            "tvc",
            "--io",
            "twin",
            "--overruns",
            "record",
            "--reference",
            "random",
            "--duration",
            "1",
            "--out",
            "rt",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(tmp.path().join("rt/run.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1000);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("rt/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["ticks"], 1000);
    assert!(s["jitter_us"]["p99"].as_f64().unwrap() >= s["jitter_us"]["p50"].as_f64().unwrap());
    assert_eq!(s["recorder"]["dropped"], 0);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("rt/meta.json")).unwrap())
            .unwrap();
    assert!(meta["tvc"]["gains"]["kfd"].as_f64().unwrap() > 0.0);
    assert_eq!(meta["sismo_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(meta["format"], "sismo-rt-meta");
    assert_eq!(s["format"], "sismo-rt-summary");
    // Without --design it designed on the twin first, said so, and kept the design.
    assert!(String::from_utf8_lossy(&o.stderr).contains("designing on the twin"));
    assert!(tmp.path().join("rt/design.json").exists());
    assert_eq!(meta["design"], "rt/design.json");
    // The tracking figures of `sismo run`, as fractions: TVC alone leaves an error
    // about as large as this random reference (1.0015 measured, 0.962 on the
    // platform, here; the paper's TVC scores 1.45 on its own table).
    let idx = s["rms_index"].as_f64().unwrap();
    assert!((0.93..1.07).contains(&idx), "{idx}");
    let truth = s["rms_index_true_accel"].as_f64().unwrap();
    assert!((0.89..1.03).contains(&truth), "{truth}");
    assert_eq!(s["wait"]["mode"], "sleep");
}

#[test]
fn the_hybrid_wait_is_chosen_and_reported() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let o = sismo(
        &[
            "rt",
            "--controller",
            "tvc",
            "--overruns",
            "record",
            "--reference",
            "random",
            "--duration",
            "1",
            "--wait",
            "hybrid",
            "--out",
            "rt",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("rt/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["wait"]["mode"], "hybrid");
    assert_eq!(s["wait"]["spin_us"], 300.0);
    assert_eq!(s["ticks"], 1000);
    let o = sismo(&["rt", "--wait", "busy", "--out", "rt2"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("hybrid"));
}

#[test]
fn recording_survives_sigkill_up_to_the_last_flush() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_sismo"))
        .args([
            "rt",
            // The recording and the clock are tested on TVC (no pre-actuation).
            "--controller",
            "tvc",
            "--io",
            "twin",
            "--overruns",
            "record",
            "--reference",
            "random",
            "--duration",
            "20",
            "--out",
            "rt",
        ])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert!(line.starts_with("tvc: recording"), "{line}");
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap(); // SIGKILL on Unix
    let waited = t0.elapsed().as_secs_f64();
    child.wait().unwrap();
    let text = std::fs::read_to_string(tmp.path().join("rt/run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut rows = 0usize;
    let mut last_t = -1.0f64;
    for l in lines {
        let cells: Vec<f64> = l.split(',').map(|c| c.parse::<f64>().unwrap()).collect();
        assert_eq!(cells.len(), header.len(), "incomplete line {l:?}");
        assert!(cells[0] > last_t);
        last_t = cells[0];
        rows += 1;
    }
    // Everything up to the last flush is there: the loop ran for about `waited`
    // seconds; the flush interval is 0.1 s (allow another 0.25 s for start-up and
    // scheduling on a loaded machine).
    println!("killed after {waited:.2} s; {rows} complete rows, last at {last_t:.3} s");
    assert!(text.ends_with('\n'));
    assert!(
        last_t >= waited - 0.45,
        "only {last_t} s of data after {waited} s"
    );
    assert!(!tmp.path().join("rt/summary.json").exists());
}

#[test]
fn unknown_io_scheme_is_refused_before_start() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    // Only loopback addresses ever appear in tests.
    for (io, needle) in [
        ("serial", "not available"),
        ("udp://localhost", "not an address"),
    ] {
        let o = sismo(&["rt", "--io", io, "--out", "rt"], tmp.path());
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains(needle));
        assert!(!tmp.path().join("rt/run.csv").exists());
    }
}

#[test]
fn the_tracking_envelope_stops_a_run_that_tracks_worse_than_it_allows() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    common::design_on_twin(d, "30", "d.json");
    let rt = |band: &str, out: &str| {
        sismo(
            &[
                "rt",
                "--design",
                "d.json",
                "--controller",
                "tvc",
                "--overruns",
                "record",
                "--reference",
                "random",
                "--duration",
                "3",
                "--error-band",
                band,
                "--out",
                out,
            ],
            d,
        )
    };
    // TVC alone leaves an error about as large as the reference on this test: an
    // envelope of half the reference stops it, one of three times lets it run.
    let o = rt("0.5", "tight");
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("tight/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["abort_cause"], "tracking_error", "{}", s["abort"]);
    assert_eq!(s["error_band"], 0.5);
    let o = rt("3", "loose");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = rt("-1", "bad");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--error-band"));
}
