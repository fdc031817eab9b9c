//! `sismo rt`: the real-time loop against a rig behind the `Io` boundary.

use super::run::{checked_reference, parse_gsig, prepare_out_dir, tune_json};
use crate::model_io::write_text;
use crate::reference_io::{G, RefArgs};
use crate::rig_io::load_rig;
use crate::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde_json::json;
use sismo_core::control::Tvc;
use sismo_core::control::tvc_tune::{TuneMode, tune_rig};
use sismo_core::plant::Twin;
use sismo_rt::offline::TvcController;
use sismo_rt::recorder::Recorder;
use sismo_rt::rt::{CHANNELS, RtConfig, TwinIo, run};
use sismo_rt::safety::SafetyLimits;
use sismo_rt::udp::{LinkBudget, UdpIo};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Run the controller in real time, paced by the clock, against a rig behind the I/O
/// boundary, recording every tick crash-safely (run.csv is flushed at least every
/// 100 ms; after a crash everything up to the last flush is readable).
///
/// --io twin runs the digital twin in-process, in lock-step with the loop;
/// --io udp://HOST:PORT talks to a rig (or `sismo twin --listen`) over the Sismo UDP
/// protocol, one command and one sensor datagram per tick, and aborts when more
/// answers are lost than the link budget allows.
///
/// Examples: sismo rt --io twin --reference random --duration 10 --out runs/rt1;
/// sismo twin --listen 127.0.0.1:47000 & sismo rt --io udp://127.0.0.1:47000 --out runs/hil
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// I/O backend: twin (in-process digital twin) or udp://HOST:PORT.
    #[arg(long, value_name = "SCHEME", default_value = "twin")]
    io: String,
    /// Controller: tvc.
    #[arg(long, value_name = "NAME", default_value = "tvc")]
    controller: String,
    #[command(flatten)]
    reference: RefArgs,
    /// Rig file [default: the embedded twin of the paper's table].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// TVC reference generator (see `sismo run --help`).
    #[arg(long, value_name = "KIND", default_value = "damped")]
    gsig: String,
    /// Ask for SCHED_FIFO, locked memory and a pinned CPU (falls back with a warning).
    #[arg(long)]
    realtime: bool,
    /// Wait for each answer over UDP, ms.
    #[arg(long, value_name = "MS", default_value_t = 5.0)]
    timeout_ms: f64,
    /// Consecutive lost UDP answers that abort the run.
    #[arg(long, value_name = "N", default_value_t = 3)]
    max_lost: u64,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

enum Backend {
    Twin,
    Udp(std::net::SocketAddr),
}

fn parse_io(s: &str) -> Result<Backend> {
    if s == "twin" {
        return Ok(Backend::Twin);
    }
    if let Some(rest) = s.strip_prefix("udp://") {
        let addr = rest.parse().map_err(|_| {
            user(format!(
                "--io '{s}': '{rest}' is not an address such as 127.0.0.1:47000"
            ))
        })?;
        return Ok(Backend::Udp(addr));
    }
    Err(user(format!(
        "--io '{s}' is not available: use twin (in-process) or udp://HOST:PORT"
    )))
}

pub fn run_cmd(a: Args) -> Result<()> {
    let backend = parse_io(&a.io)?;
    if !(a.timeout_ms.is_finite() && a.timeout_ms > 0.0 && a.timeout_ms <= 1000.0) {
        return Err(user(format!(
            "--timeout-ms must lie in (0, 1000], got {}",
            a.timeout_ms
        )));
    }
    if a.controller != "tvc" {
        return Err(user(format!(
            "--controller '{}' is not available in `sismo rt`; use tvc",
            a.controller
        )));
    }
    let gsig = parse_gsig(&a.gsig)?;
    prepare_out_dir(&a.out)?;
    let params = load_rig(a.rig.as_deref())?;
    let fs = params.simulation.sample_rate_hz;
    let (reference, _) = checked_reference(&params, &a.reference, gsig)?;
    let (cfg, rep) = tune_rig(&params, gsig, TuneMode::Auto)?;
    // Open the I/O before any file is written: a rig that is not there is refused
    // before start.
    let mut udp: Option<UdpIo> = None;
    let mut twin_io;
    let io: &mut dyn sismo_rt::rt::Io = match backend {
        Backend::Twin => {
            twin_io = TwinIo {
                twin: Twin::new(&params, 7)?,
            };
            &mut twin_io
        }
        Backend::Udp(addr) => {
            let session = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(1)
                ^ ((std::process::id() as u64) << 32);
            let link = UdpIo::connect(
                addr,
                session,
                fs,
                LinkBudget {
                    timeout: Duration::from_secs_f64(a.timeout_ms / 1000.0),
                    max_consecutive_lost: a.max_lost,
                    ..LinkBudget::default()
                },
            )
            .map_err(|e| user(format!("--io {}: {e}", a.io)))?;
            udp.insert(link)
        }
    };
    let start = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    let meta = json!({
        "sismo_version": env!("CARGO_PKG_VERSION"),
        "start_unix_s": start,
        "io": a.io,
        "controller": a.controller,
        "reference": reference.description,
        "rig": a.rig.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "embedded default".into()),
        "rig_params": format!("{params:?}"),
        "tvc": tune_json(&cfg, &rep),
        "fs": fs,
        "channels": CHANNELS,
    });
    write_text(
        &a.out.join("meta.json"),
        &serde_json::to_string_pretty(&meta)?,
    )?;
    let mut rec = Recorder::start(
        &a.out.join("run.csv"),
        &CHANNELS,
        1 << 16,
        Duration::from_millis(100),
    )
    .map_err(|e| user(e.to_string()))?;
    let mut ctrl = TvcController::new(Tvc::new(cfg)?, &reference.values);
    println!(
        "recording {} ticks at {fs} Hz to {}",
        reference.values.len(),
        a.out.join("run.csv").display()
    );
    // Operator stop: SIGINT (Ctrl-C) or SIGTERM sets the flag; the loop aborts in a
    // controlled way at the next tick.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| anyhow::anyhow!("cannot install the stop handler: {e}"))?;
    }
    let limits = SafetyLimits::for_rig(&params);
    let report = run(
        io,
        &mut ctrl,
        &reference.values,
        RtConfig {
            period: Duration::from_secs_f64(1.0 / fs),
            ticks: reference.values.len(),
            realtime: a.realtime,
            priority: 80,
        },
        &mut rec,
        limits,
        &stop,
    );
    let stats = rec.finish().map_err(|e| user(e.to_string()))?;
    let link = udp.as_mut().map(|u| {
        u.bye();
        let s = u.stats;
        json!({"sent": s.sent, "received": s.received, "lost": s.lost,
               "late_or_duplicate": s.late_or_duplicate, "malformed": s.malformed, "foreign": s.foreign})
    });
    for w in &report.setup.warnings {
        eprintln!("warning: {w}");
    }
    let j = report.jitter;
    let w = report.work;
    let summary = json!({
        "ticks": report.ticks,
        "aborted": report.aborted,
        "abort_tick": report.abort_tick,
        "jitter_us": {"p50": j.p50_us, "p99": j.p99_us, "p99_9": j.p999_us, "max": j.max_us, "overruns": j.overruns},
        "work_us": {"p50": w.p50_us, "p99": w.p99_us, "p99_9": w.p999_us, "max": w.max_us},
        "realtime": {"fifo": report.setup.fifo, "memory_locked": report.setup.memory_locked,
                      "pinned_cpu": report.setup.pinned_cpu, "warnings": report.setup.warnings},
        "recorder": {"written": stats.written, "dropped": stats.dropped + report.dropped, "flushes": stats.flushes},
        "link": link,
        "peak_reference_g": reference.values.iter().map(|v| v.abs()).fold(0.0, f64::max) / G,
    });
    write_text(
        &a.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "{} ticks; wake-up lateness p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs, {} overruns; work p99 {:.1} µs",
        report.ticks, j.p50_us, j.p99_us, j.p999_us, j.max_us, j.overruns, w.p99_us
    );
    if let Some(why) = report.aborted {
        // A controlled abort: the record and the summary are complete; exit code 1.
        return Err(anyhow::anyhow!("controlled abort: {why}"));
    }
    Ok(())
}
