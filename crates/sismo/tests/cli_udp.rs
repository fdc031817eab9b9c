//! Hardware-in-the-loop over UDP through the real binaries: `sismo twin --listen`
//! in one process, `sismo rt --io udp://` in another; faults end in a controlled
//! abort with the cause recorded; an operator stop ramps down and holds.

mod common;
use common::*;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// `sismo rt` on a random reference; `overruns` is the overrun policy (the tests
/// record them: the twin steps once per command, so a loaded machine changes nothing
/// but the timing figures; the overrun rule has its own tests in `sismo_rt::safety`).
fn rt(dir: &Path, io: &str, overruns: &str, out: &str, seconds: &str) -> Output {
    rt_with(dir, io, overruns, out, seconds, &[])
}

/// [`rt`] with more options.
fn rt_with(
    dir: &Path,
    io: &str,
    overruns: &str,
    out: &str,
    seconds: &str,
    extra: &[&str],
) -> Output {
    // Over UDP rt needs a design (it never designs on a twin for a rig): one made
    // on the embedded twin, as a lab would bring one to a hardware-in-the-loop
    // test of that twin.
    let design = dir.join("rt-design.json");
    if !design.exists() {
        design_on_twin(dir, "20", "rt-design.json");
    }
    Command::new(bin())
        .args([
            "rt",
            "--design",
            "rt-design.json",
            "--io",
            io,
            "--overruns",
            overruns,
            "--reference",
            "random",
            "--duration",
            seconds,
            "--out",
            out,
        ])
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap()
}

/// A 100 ms answer timeout, for the runs that must lose no answer: the losses a
/// stall of two shared cores would cause are not what those tests are about.
const PATIENT: &[&str] = &["--timeout-ms", "100"];

fn summary(dir: &Path, out: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(out).join("summary.json")).unwrap())
        .unwrap()
}

#[test]
fn udp_and_in_process_runs_track_the_same() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (mut server, addr) = twin(d, &[]);
    let o = rt_with(d, &format!("udp://{addr}"), "record", "udp", "2", PATIENT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    server.wait().unwrap();
    let o = rt(d, "twin", "record", "local", "2");
    assert!(o.status.success());
    let a = column(d, "udp", "accel_measured_m_s2");
    let b = column(d, "local", "accel_measured_m_s2");
    assert_eq!(a.len(), b.len());
    // Lock-step, the same seed, values sent as exact f64: the runs agree to rounding
    // of the CSV text (shortest round-trip), i.e. exactly.
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-12, "worst difference {worst}");
    let s = summary(d, "udp");
    assert_eq!(s["link"]["lost"], 0);
    assert!(s["aborted"] == false && s["abort"].is_null());
    assert_eq!(s["on_overrun"], "record");
}

/// A run against a faulty twin ends in a controlled abort whose cause contains one
/// of `needles`. Overruns are recorded, so that the fault under test, not the load
/// of the machine, ends the run. Returns the run's summary.
fn expect_abort(extra: &[&str], needles: &[&str]) -> serde_json::Value {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (mut server, addr) = twin(d, extra);
    let o = rt(d, &format!("udp://{addr}"), "record", "f", "3");
    let _ = server.kill();
    let _ = server.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{extra:?}: {err}");
    assert!(
        err.contains("controlled abort") && !err.contains("panicked"),
        "{err}"
    );
    let s = summary(d, "f");
    let why = s["abort"].as_str().unwrap_or("");
    assert!(
        needles.iter().any(|n| why.contains(n)),
        "{extra:?}: aborted = {why}"
    );
    // The record is complete up to the abort: every line whole.
    let cmd = column(d, "f", "valve_command");
    assert!(!cmd.is_empty());
    s
}

#[test]
fn packet_loss_beyond_the_budget_aborts() {
    let _machine = one_at_a_time();
    // 5 % and 10 % of answers lost: more than 20 in a window of 1024 ticks.
    expect_abort(
        &["--drop", "0.05", "--seed", "3"],
        &["link loss", "I/O timeout"],
    );
    expect_abort(
        &["--drop", "0.10", "--seed", "4"],
        &["link loss", "I/O timeout"],
    );
}

#[test]
fn a_rig_killed_mid_run_ends_in_a_controlled_abort_within_100_ms() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().to_path_buf();
    let (mut server, addr) = twin(&d, &[]);
    let dd = d.clone();
    let run = std::thread::spawn(move || rt(&dd, &format!("udp://{addr}"), "record", "k", "5"));
    // `sismo rt` designs on the twin first (a few seconds, more on a busy machine);
    // the rig dies a second into the real-time run, whose recording starts once the
    // link is open.
    let started = std::time::Instant::now();
    while !d.join("k/run.csv").exists() && started.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1000));
    // SIGKILL: no Bye, the answers just stop.
    server.kill().unwrap();
    let _ = server.wait();
    let o = run.join().unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&d, "k");
    // On loopback the kernel reports the closed port (disconnected, at once);
    // across a network the answers stop (timeout after the consecutive losses).
    let cause = s["abort_cause"].as_str().unwrap_or("");
    assert!(
        cause == "io_disconnected" || cause == "io_timeout",
        "{}",
        s["abort"]
    );
    let lost = column(&d, "k", "link_lost");
    let tick = s["abort_tick"].as_u64().unwrap() as usize;
    let first_lost = lost.iter().position(|x| *x > 0.0).unwrap_or(tick);
    assert!(
        tick >= first_lost && tick - first_lost <= 100,
        "first loss at tick {first_lost}, abort at {tick}"
    );
}

#[test]
fn the_twin_serves_one_controller_after_another() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (server, addr) = twin_serving(d, 2, &[]);
    for out in ["first", "second"] {
        let o = rt_with(d, &format!("udp://{addr}"), "record", out, "1", PATIENT);
        assert!(
            o.status.success(),
            "{out}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // Each session started the twin at rest: the two runs are the same run.
    assert_eq!(
        column(d, "first", "accel_measured_m_s2"),
        column(d, "second", "accel_measured_m_s2")
    );
    let o = server.wait_with_output().unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("session 1 over") && err.contains("session 2 over"),
        "{err}"
    );
}

#[test]
fn occasional_loss_is_bridged_and_counted_over_a_long_run() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // 0.3 % of answers lost at random over 60 s: each lost answer holds the last
    // sensors for its tick; the run completes and says how many it bridged.
    let (mut server, addr) = twin(d, &["--drop", "0.003", "--seed", "11"]);
    // A 10 ms timeout and 10 consecutive losses allowed: over 60 s on two shared
    // cores the machine itself may stall the twin for tens of milliseconds; the
    // losses under test are the injected ones.
    let o = rt_with(
        d,
        &format!("udp://{addr}"),
        "record",
        "lossy",
        "60",
        &["--timeout-ms", "10", "--max-lost", "10"],
    );
    let _ = server.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(d, "lossy");
    let lost = s["link"]["lost"].as_u64().unwrap();
    assert!(lost > 60 && lost < 400, "{lost} answers lost of 60 000");
    assert!(s["aborted"] == false && s["abort"].is_null());
    // run.csv's link_lost channel counts them as they happen.
    let ll = column(d, "lossy", "link_lost");
    assert_eq!(*ll.last().unwrap() as u64, lost);
}

#[test]
fn late_answers_abort() {
    let _machine = one_at_a_time();
    let s = expect_abort(&["--delay-ms", "8"], &["I/O timeout"]);
    // Each answer came in the next tick's wait: late, not a bad datagram.
    let link = &s["link"];
    assert!(link["late"].as_u64().unwrap() >= 1, "{link}");
    assert_eq!(link["duplicate"], 0, "{link}");
}

#[test]
fn duplicates_and_garbage_beyond_the_budget_abort() {
    let _machine = one_at_a_time();
    let s = expect_abort(&["--duplicate", "0.05"], &["link quality"]);
    assert!(
        s["link"]["duplicate"].as_u64().unwrap() > 0,
        "{}",
        s["link"]
    );
    expect_abort(&["--garbage", "0.05"], &["link quality"]);
}

#[test]
fn a_twin_that_dies_mid_run_aborts() {
    let _machine = one_at_a_time();
    expect_abort(&["--die-after", "800"], &["I/O fault"]);
    // Within 100 ms of the rig's last answer (tick 800 of 1 kHz).
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (mut server, addr) = twin(d, &["--die-after", "800"]);
    let _ = rt(d, &format!("udp://{addr}"), "record", "f", "3");
    let _ = server.kill();
    let _ = server.wait();
    let s = summary(d, "f");
    let tick = s["abort_tick"].as_u64().unwrap();
    assert!((800..=900).contains(&tick), "aborted at tick {tick}");
    let cause = s["abort_cause"].as_str().unwrap_or("");
    assert!(
        cause == "io_disconnected" || cause == "io_timeout",
        "{}",
        s["abort"]
    );
}

#[test]
fn bad_io_configuration_is_refused_before_start() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // The link options are checked by every command that talks to a rig.
    for (args, needle) in [
        (
            vec!["design", "--io", "udp://127.0.0.1:9", "--timeout-ms", "0"],
            "--timeout-ms must lie in (0, 1000]",
        ),
        (
            vec![
                "iterate",
                "--io",
                "udp://127.0.0.1:9",
                "--max-lost",
                "5000",
                "--reference",
                "random",
                "--out",
                "it",
            ],
            "--max-lost must lie in 0..=1000",
        ),
        (
            vec!["design", "--key-file", "k", "--out", "x.json"],
            "--key-file goes with --io udp://",
        ),
    ] {
        let o = sismo(&args, d);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
    for (io, needle) in [
        ("udp://not-an-address", "not an address"),
        ("tcp://127.0.0.1:5", "not available"),
        ("udp://127.0.0.1:9", "no rig answered"),
    ] {
        let o = rt(d, io, "abort", "x", "1");
        assert_eq!(o.status.code(), Some(2), "{io}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{io}: {err}");
        assert!(!d.join("x/run.csv").exists());
    }
    let o = rt(d, "twin", "sometimes", "x", "1");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("use abort or record"));
    assert!(!d.join("x/run.csv").exists());
}

#[test]
fn operator_stop_ramps_down_holds_and_records_the_cause() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut child = Command::new(bin())
        .args([
            "rt",
            "--io",
            "twin",
            "--overruns",
            "record",
            "--reference",
            "random",
            "--duration",
            "20",
            "--out",
            "s",
        ])
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Keep reading stdout until the end, so the child never writes into a closed pipe.
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let reader = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut rest);
        rest
    });
    std::thread::sleep(Duration::from_millis(1200));
    let pid = child.id().to_string();
    let asked = std::time::Instant::now();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let status = child.wait().unwrap();
    let took = asked.elapsed();
    let _ = reader.join();
    assert_eq!(status.code(), Some(1));
    let s = summary(d, "s");
    assert!(
        s["abort"].as_str().unwrap().contains("operator stop"),
        "{}",
        s["abort"]
    );
    let cmd = column(d, "s", "valve_command");
    let phase = column(d, "s", "safety_phase");
    let abort = s["abort_tick"].as_u64().unwrap() as usize;
    // The loop ran on for the ramp-down and hold (0.2 s + 0.5 s on the clock: on a
    // busy machine fewer ticks, each standing for the periods it overran), and
    // stopped at zero command.
    assert!(
        took >= Duration::from_millis(650),
        "exited {took:?} after the stop"
    );
    let after = &phase[abort..];
    let first_hold = after.iter().position(|p| *p == 2.0);
    assert!(
        after[0] == 1.0 && first_hold.is_some_and(|h| after[..h].iter().all(|p| *p == 1.0)),
        "phases after the stop: {:?}",
        &after[..after.len().min(20)]
    );
    assert_eq!(*cmd.last().unwrap(), 0.0);
}

#[test]
fn limits_that_contradict_the_rig_are_refused_before_start() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let default = Command::new(bin())
        .args(["rig", "--print-default"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&default.stdout)
        .replace("\nstroke_m = 0.1\n", "\nstroke_m = 0.15\n");
    std::fs::write(d.join("bad.toml"), text).unwrap();
    let o = Command::new(bin())
        .args(["rt", "--io", "twin", "--rig", "bad.toml", "--out", "x"])
        .current_dir(d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("limits.stroke_m"));
    assert!(!d.join("x/run.csv").exists());
}

/// `sismo key` makes a private key file; with it on both sides the run is
/// authenticated end to end; a key others may read, a twin on another address
/// without a key, and a key with the in-process twin are refused with exit 2.
#[test]
fn a_keyed_link_runs_and_bad_keys_are_refused() {
    use std::os::unix::fs::PermissionsExt as _;
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = sismo(&["key", "--out", "lab.key"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let key = d.join("lab.key");
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let text = std::fs::read_to_string(&key).unwrap();
    let line = text.lines().find(|l| !l.starts_with('#')).unwrap();
    assert_eq!(line.len(), 64);
    let id = String::from_utf8_lossy(&o.stdout).to_string();
    // Not over an existing key without --force; with it, a new key.
    let o = sismo(&["key", "--out", "lab.key"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&key).unwrap(), text);

    design_on_twin(d, "20", "rt-design.json");
    let (mut server, addr) = twin(d, &["--key-file", "lab.key"]);
    let o = Command::new(bin())
        .args([
            "rt",
            "--design",
            "rt-design.json",
            "--io",
            &format!("udp://{addr}"),
            "--key-file",
            "lab.key",
            "--timeout-ms",
            "100",
            "--overruns",
            "record",
            "--reference",
            "random",
            "--duration",
            "2",
            "--out",
            "keyed",
        ])
        .current_dir(d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let key_id = id
        .split("key id ")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    assert!(stderr(&o).contains(&format!("authenticated (HMAC-SHA256, key id {key_id})")));
    let s = summary(d, "keyed");
    assert_eq!(s["link"]["authenticated"], true);
    assert_eq!(s["link"]["lost"], 0);
    assert_eq!(s["link"]["unauthenticated"], 0);
    assert!(s["rms_index"].as_f64().unwrap() < 1.5);
    server.wait().unwrap();

    // A controller without the key gets nowhere with a keyed twin.
    let (mut server, addr) = twin(d, &["--key-file", "lab.key"]);
    let o = rt(d, &format!("udp://{addr}"), "record", "nokey", "1");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no rig answered"), "{}", stderr(&o));
    let _ = server.kill();
    let _ = server.wait();

    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let o = sismo(
        &["twin", "--listen", "127.0.0.1:0", "--key-file", "lab.key"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("chmod 600"), "{}", stderr(&o));
    let o = sismo(&["twin", "--listen", "0.0.0.0:0"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("loopback only"), "{}", stderr(&o));
    let o = sismo(
        &[
            "rt",
            "--key-file",
            "lab.key",
            "--reference",
            "random",
            "--out",
            "x",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--key-file goes with --io udp://"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("x").exists());
}

/// `--help` teaches: each command's long description, not only its one-line summary.
#[test]
fn help_shows_each_command_s_long_description() {
    // Starting the binary once per command competes for the two cores with the
    // real-time loops of the other tests: one at a time here too.
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    for (cmd, needle) in [
        ("key", "HMAC-SHA256 tag (16 bytes)"),
        ("twin", "Without --key-file it listens on loopback only"),
        ("rt", "crash-safely"),
    ] {
        let o = sismo(&[cmd, "--help"], tmp.path());
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout).replace('\n', " ");
        let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(text.contains(needle), "sismo {cmd} --help: {text}");
    }
}
