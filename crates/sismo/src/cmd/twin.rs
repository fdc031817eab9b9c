//! `sismo twin --listen`: the digital twin served as a rig over UDP.

use crate::cli::error::user;
use crate::cli::link::load_key;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_lab::rig_file::load_rig;
use sismo_rt::udp::{Faults, TwinServer};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::time::Duration;

/// A session whose controller sends nothing for this long ends, s.
const SESSION_SILENCE_S: f64 = 10.0;

/// Serve the digital twin as a rig over the Sismo UDP protocol (docs/udp-protocol.md),
/// for hardware-in-the-loop simulation in a second process. It serves one session
/// at a time (the first controller that says Hello), ignoring and counting datagrams
/// from anyone else; after a Bye it waits for the next controller, each session
/// starting the twin at rest. It stays up until stopped (Ctrl-C), --sessions have
/// been served, or --idle-timeout (if given) passes without a controller. A
/// session whose controller falls silent for 10 s ends, and the next is awaited.
///
/// Without --key-file it listens on loopback only; with one (the same file as the
/// controller's, from `sismo key`) every datagram is authenticated and it may listen
/// on any address.
///
/// Example: sismo twin --listen 127.0.0.1:47000   (then: sismo rt --io udp://127.0.0.1:47000 ...)
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Address to listen on; port 0 picks a free port (printed). Another address
    /// than loopback needs --key-file.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:47000")]
    listen: String,
    /// The session key shared with the controller (made by `sismo key --out FILE`,
    /// mode 600): every datagram is authenticated with HMAC-SHA256 and anything
    /// without a valid tag is ignored and counted.
    #[arg(long, value_name = "FILE")]
    key_file: Option<PathBuf>,
    /// Rig file [default: the embedded twin].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Seed of the twin's sensor noise.
    #[arg(long, default_value_t = sismo_lab::settings::defaults::NOISE_SEED)]
    seed: u64,
    /// Exit after this many seconds without a controller [default: stay up until
    /// stopped].
    #[arg(long, value_name = "S")]
    idle_timeout: Option<f64>,
    /// Exit after serving this many sessions [default: no limit].
    #[arg(long, value_name = "N")]
    sessions: Option<u64>,
    /// Fault injection: probability of not answering a command.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    drop: f64,
    /// Fault injection: probability of answering twice.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    duplicate: f64,
    /// Fault injection: probability of also sending a corrupted datagram.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    garbage: f64,
    /// Fault injection: delay before each answer, ms.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    delay_ms: f64,
    /// Fault injection: die (exit 3, no goodbye) after this many commands.
    #[arg(long, value_name = "N")]
    die_after: Option<u64>,
}

pub fn run(a: Args) -> Result<()> {
    let addr: SocketAddr = a.listen.parse().map_err(|_| {
        user(format!(
            "--listen '{}' is not an address such as 127.0.0.1:47000",
            a.listen
        ))
    })?;
    for (name, p) in [
        ("--drop", a.drop),
        ("--duplicate", a.duplicate),
        ("--garbage", a.garbage),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(user(format!("{name} is a probability in [0, 1], got {p}")));
        }
    }
    if !(a.delay_ms.is_finite() && (0.0..=10_000.0).contains(&a.delay_ms)) {
        return Err(user(format!(
            "--delay-ms must lie in [0, 10000], got {}",
            a.delay_ms
        )));
    }
    if a.idle_timeout.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
        return Err(user("--idle-timeout must be a positive number of seconds"));
    }
    let params = load_rig(a.rig.as_deref())?;
    let key = a.key_file.as_deref().map(load_key).transpose()?;
    if key.is_none() && !addr.ip().is_loopback() {
        return Err(user(format!(
            "--listen {addr}: without a key the link is unauthenticated, so the twin listens \
             on loopback only; make a key with `sismo key --out FILE`, give it here and to \
             the controller with --key-file FILE"
        )));
    }
    let sock = UdpSocket::bind(addr).map_err(|e| user(format!("cannot listen on {addr}: {e}")))?;
    let local = sock.local_addr()?;
    println!("listening on {local}");
    match &key {
        Some(k) => eprintln!("authenticated: HMAC-SHA256, key id {:08x}", k.id()),
        None => eprintln!("unauthenticated (no --key-file): loopback only"),
    }
    std::io::stdout().flush()?;
    let faults = Faults {
        drop: a.drop,
        duplicate: a.duplicate,
        garbage: a.garbage,
        delay: Duration::from_secs_f64(a.delay_ms / 1000.0),
        die_after: a.die_after,
    };
    if a.sessions == Some(0) {
        return Err(user("--sessions must be at least 1"));
    }
    let mut server = TwinServer::new(&params, a.seed)
        .faults(faults)
        .idle(Duration::from_secs_f64(
            a.idle_timeout
                .map_or(SESSION_SILENCE_S, |t| t.min(SESSION_SILENCE_S)),
        ))
        .key(key);
    let mut served = 0u64;
    let mut last = std::time::Instant::now();
    while a.sessions.is_none_or(|n| served < n) {
        let st = server.serve(&sock)?;
        if !st.session {
            match a.idle_timeout {
                Some(t) if last.elapsed().as_secs_f64() >= t => {
                    eprintln!(
                        "no controller for {t} s: {served} session{} served",
                        if served == 1 { "" } else { "s" }
                    );
                    break;
                }
                _ => continue,
            }
        }
        last = std::time::Instant::now();
        served += 1;
        eprintln!(
            "session {served} over: {} commands; ignored: {} malformed, {} foreign, {} stale, \
             {} unauthenticated datagrams, {} replayed Hellos",
            st.commands, st.malformed, st.foreign, st.stale, st.unauthenticated, st.replayed
        );
    }
    Ok(())
}
