//! The live dashboard of `sismo rt`, end to end: the token, the websocket's frames
//! against the recording, the operator's Stop, and a client that stalls.

mod common;

use common::*;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `sismo rt ARGS --dashboard 127.0.0.1:0 --out rt` in `dir`; returns the process
/// (its stderr piped), the dashboard's address and its token.
fn rt_with_dashboard(dir: &Path, args: &[&str]) -> (Child, SocketAddr, String) {
    let mut child = Command::new(bin())
        .args([
            "rt",
            "--dashboard",
            "127.0.0.1:0",
            "--overruns",
            "record",
            "--out",
            "rt",
        ])
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (addr, token) = dashboard_of(&mut child);
    (child, addr, token)
}

/// The status code (and body) of a plain HTTP request.
fn http(addr: SocketAddr, method: &str, target: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "{method} {target} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let code = text.split(' ').nth(1).unwrap().parse().unwrap();
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (code, body)
}

/// run.csv as rows of numbers, and its header.
fn run_csv(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(dir.join("rt/run.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_dashboard_streams_the_recording_needs_its_token_and_stops_the_run() {
    let _g = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    design_on_twin(tmp.path(), "30", "d.json");
    let (child, addr, token) = rt_with_dashboard(
        tmp.path(),
        &[
            "--design",
            "d.json",
            "--reference",
            "elcentro",
            "--time-scale",
            "0.5",
            "--duration",
            "20",
        ],
    );

    // Without the token 401, with a wrong one 403: the page, the stream and Stop.
    let wrong = "0".repeat(32);
    assert_eq!(http(addr, "GET", "/").0, 401);
    assert_eq!(http(addr, "GET", &format!("/?token={wrong}")).0, 403);
    assert_eq!(http(addr, "POST", "/stop").0, 401);
    assert_eq!(http(addr, "POST", &format!("/stop?token={wrong}")).0, 403);
    assert_eq!(websocket(addr, "", None).err(), Some(401));
    assert_eq!(websocket(addr, &wrong, None).err(), Some(403));
    // The page, with its plotting library inside: nothing is fetched from elsewhere.
    let (code, page) = http(addr, "GET", &format!("/?token={token}"));
    assert_eq!(code, 200);
    assert!(
        page.contains("Sismo live") && page.contains("uPlot"),
        "{}",
        &page[..200]
    );
    assert!(!page.contains("src=\"http") && !page.contains("href=\"http"));

    // Frames for about three seconds of the run, then the operator's Stop.
    let mut ws = websocket(addr, &token, None).unwrap();
    let hello = next(&mut ws).unwrap();
    assert_eq!(hello["type"], "hello");
    // The run may have begun before the page connected: then the greeting names it.
    let mut fs = hello["run"]["fs"].as_f64().unwrap_or(0.0);
    let keys = ["t", "ref", "acc", "disp", "valve", "pa", "pb"];
    let mut samples: Vec<Vec<f64>> = Vec::new();
    let mut last_status = serde_json::Value::Null;
    let mut stopped = false;
    let mut end = None;
    while let Some(m) = next(&mut ws) {
        match m["type"].as_str().unwrap() {
            "run" => {
                fs = m["fs"].as_f64().unwrap();
                assert_eq!(m["what"], "tvc");
                assert!(m["limits"]["stroke_m"].as_f64().unwrap() > 0.0);
            }
            "frame" => {
                let n = m["t"].as_array().unwrap().len();
                for i in 0..n {
                    samples.push(
                        keys.iter()
                            .map(|k| m[*k][i].as_f64().unwrap_or(f64::NAN))
                            .collect(),
                    );
                }
                last_status = m["status"].clone();
                let t = samples.last().map(|s| s[0]).unwrap_or(0.0);
                if t > 3.0 && !stopped {
                    let (code, body) = http(addr, "POST", &format!("/stop?token={token}"));
                    assert_eq!(code, 200, "{body}");
                    stopped = true;
                }
            }
            "end" => {
                end = Some(m);
                break;
            }
            other => panic!("unexpected message {other}"),
        }
    }
    let end = end.expect("the end of the run is streamed");
    assert!(
        end["result"].as_str().unwrap().contains("operator stop"),
        "{end}"
    );
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("operator stop"), "{}", stderr(&out));

    // Every streamed value is the recorded one, at the same tick.
    let (header, rows) = run_csv(tmp.path());
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let cols = [
        "time_s",
        "reference_m_s2",
        "accel_measured_m_s2",
        "disp_measured_m",
        "valve_command",
        "pressure_a_pa",
        "pressure_b_pa",
    ]
    .map(col);
    assert_eq!(fs, 1000.0);
    assert!(samples.len() > 700, "{} samples streamed", samples.len());
    for s in &samples {
        let k = (s[0] * fs).round() as usize;
        for (j, c) in cols.iter().enumerate() {
            let (a, b) = (s[j], rows[k][*c]);
            assert!(
                a == b || (a - b).abs() <= 1e-12 * b.abs().max(1e-300),
                "tick {k}, {}: streamed {a}, recorded {b}",
                keys[j]
            );
        }
    }
    // The stream ended with the run: its last status covers every recorded row, and
    // its running RMS index is the summary's.
    let summary = json(&tmp.path().join("rt/summary.json"));
    assert!(summary["abort"].as_str().unwrap().contains("operator stop"));
    assert_eq!(
        summary["recorder"]["written"].as_u64().unwrap() as usize,
        rows.len()
    );
    assert_eq!(summary["recorder"]["dropped"], 0);
    assert_eq!(last_status["tick"].as_u64().unwrap() as usize, rows.len());
    let (live, done) = (
        last_status["rms_index"].as_f64().unwrap(),
        summary["rms_index"].as_f64().unwrap(),
    );
    assert!(
        (live - done).abs() <= 1e-9 * done,
        "live {live}, summary {done}"
    );
    // The recording shows the controlled stop: ramp-down, hold, then stopped.
    let phase = col("safety_phase");
    assert_eq!(rows[0][phase], 0.0);
    assert!(rows.iter().any(|r| r[phase] == 1.0) && rows.iter().any(|r| r[phase] == 2.0));
}

#[test]
fn a_stalled_page_loses_frames_never_ticks() {
    let _g = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    design_on_twin(tmp.path(), "30", "d.json");
    let t0 = Instant::now();
    let (child, addr, token) = rt_with_dashboard(
        tmp.path(),
        &[
            "--design",
            "d.json",
            "--reference",
            "random",
            "--duration",
            "14",
        ],
    );
    // A page that reads its greeting, then nothing for 9 s, on a 4 KiB buffer.
    let mut ws = websocket(addr, &token, Some(4096)).unwrap();
    assert_eq!(next(&mut ws).unwrap()["type"], "hello");
    std::thread::sleep(Duration::from_secs(9));
    let mut lost = 0;
    let mut frames = 0;
    while let Some(m) = next(&mut ws) {
        match m["type"].as_str().unwrap() {
            "lost" => lost = m["frames"].as_u64().unwrap(),
            "frame" => frames += 1,
            _ => {}
        }
    }
    let out = child.wait_with_output().unwrap();
    let elapsed = t0.elapsed().as_secs_f64();
    ok(&out, "rt with a stalled page");
    // The loop went on at its pace: every tick ran and was recorded.
    let summary = json(&tmp.path().join("rt/summary.json"));
    let (_, rows) = run_csv(tmp.path());
    let ticks = summary["ticks"].as_u64().unwrap() as usize;
    assert_eq!(rows.len(), ticks);
    assert_eq!(summary["recorder"]["dropped"], 0);
    assert_eq!(summary["rows_dropped"], 0);
    assert!(summary["aborted"] == false && summary["abort"].is_null());
    // Not slowed down: the run took its own length plus start-up, not the page's
    // 9 s stall on top.
    let run_s = ticks as f64 / 1000.0;
    assert!(
        elapsed < run_s + 5.0,
        "{elapsed:.1} s for a {run_s:.1} s run"
    );
    // And the page was told what it missed.
    assert!(
        lost > 0,
        "the stalled page was never told it lost frames ({frames} frames came)"
    );
}
