//! How a command reaches a table in real time: `--io`, the UDP link and its key,
//! the loop's wait, the dashboard, the operator's stop, and a procedure's session
//! on a rig.

use crate::cli::error::{random_bytes, user};
use anyhow::Result;
use sismo_core::plant::RigParams;
use sismo_dashboard::{Dashboard, DashboardError};
use sismo_lab::table::{RtTable, Table};
use sismo_rt::safety::OverrunPolicy;
use sismo_rt::timing::WaitMode;
use sismo_rt::udp::{Key, LinkBudget, UdpIo};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The backend of `--io`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The twin.
    Twin,
    /// A rig over UDP.
    Udp(std::net::SocketAddr),
}

/// Parses `--io`.
pub fn parse_io(s: &str) -> Result<Backend> {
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
        "--io '{s}' is not available: use twin or udp://HOST:PORT"
    )))
}

/// Parses `--overruns` (a clap value parser: clap reports the error as a usage error).
pub fn parse_overruns(s: &str) -> std::result::Result<OverrunPolicy, String> {
    OverrunPolicy::parse(s).ok_or_else(|| format!("'{s}' is not a policy: use abort or record"))
}

/// `--wait`: how the loop waits for each tick's deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitArg {
    /// Sleep to the deadline: no CPU while waiting; wake-ups as late as the
    /// kernel's timer slack and the scheduler make them.
    Sleep,
    /// Sleep to --spin-us before the deadline, then spin on the clock; the timer
    /// slack set to 1 ns. Tighter wake-ups for that much CPU per tick.
    Hybrid,
}

/// `--wait` and `--spin-us`, for every command that runs the loop in real time.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct WaitArgs {
    /// How each tick waits for its deadline: sleep (no CPU while waiting) or hybrid
    /// (sleep to --spin-us before the deadline, then spin on the clock, with the
    /// timer slack at 1 ns: tighter wake-ups for that much CPU per tick).
    /// summary.json says which, beside the lateness it measured.
    #[arg(long, value_enum, default_value = "sleep")]
    pub wait: WaitArg,
    /// With --wait hybrid: how long before each deadline the sleep ends and the spin
    /// begins, µs, up to the whole period (a pure spin) [default: 300, at most half
    /// a period]. A sleep that wakes later than this is late by the difference.
    #[arg(long, value_name = "US")]
    pub spin_us: Option<f64>,
}

impl WaitArgs {
    /// The loop's wait for ticks of `period`.
    pub fn mode(self, period: std::time::Duration) -> Result<WaitMode> {
        match (self.wait, self.spin_us) {
            (WaitArg::Sleep, None) => Ok(WaitMode::Sleep),
            (WaitArg::Sleep, Some(_)) => Err(user("--spin-us goes with --wait hybrid")),
            (WaitArg::Hybrid, None) => Ok(WaitMode::hybrid_for(period)),
            (WaitArg::Hybrid, Some(us)) => {
                let max = period.as_secs_f64() * 1e6;
                if !(us.is_finite() && us > 0.0 && us <= max) {
                    return Err(user(format!(
                        "--spin-us must lie in (0, {max}] µs (the period), got {us}"
                    )));
                }
                Ok(WaitMode::Hybrid {
                    spin: std::time::Duration::from_secs_f64(us * 1e-6),
                })
            }
        }
    }
}

/// A fresh session id for a UDP link: 64 bits from the operating system's random
/// source (a rig refuses a session id it has served, so ids must not repeat).
pub fn session_id() -> Result<u64> {
    Ok(u64::from_le_bytes(random_bytes::<8>("the UDP session id")?))
}

/// How a command talks to a rig over UDP: the shared key and the link budget, for
/// every command that runs with `--io udp://…`.
#[derive(clap::Args, Debug, Clone)]
pub struct LinkArgs {
    /// Over UDP: the session key shared with the rig, made by `sismo key --out
    /// FILE` and copied to both sides (mode 600). Every datagram then carries an
    /// HMAC-SHA256 tag and anything without a valid one is ignored. Without a key
    /// the link is unauthenticated and kept to this machine (loopback).
    #[arg(long, value_name = "FILE")]
    pub key_file: Option<PathBuf>,
    /// Over UDP: how long each tick waits for the rig's answer, ms (enforced to the
    /// timer's slack). A later answer is lost and bridged with the last sensors.
    #[arg(long, value_name = "MS", default_value_t = 5.0)]
    pub timeout_ms: f64,
    /// Over UDP: consecutive lost answers that abort the run (more than this many;
    /// the rig's watchdog must outlast them).
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub max_lost: u64,
}

impl LinkArgs {
    /// The link budget of these options.
    pub fn budget(&self) -> Result<LinkBudget> {
        if !(self.timeout_ms.is_finite() && self.timeout_ms > 0.0 && self.timeout_ms <= 1000.0) {
            return Err(user(format!(
                "--timeout-ms must lie in (0, 1000], got {}",
                self.timeout_ms
            )));
        }
        if self.max_lost > 1000 {
            return Err(user(format!(
                "--max-lost must lie in 0..=1000, got {}",
                self.max_lost
            )));
        }
        Ok(LinkBudget {
            timeout: std::time::Duration::from_secs_f64(self.timeout_ms / 1000.0),
            max_consecutive_lost: self.max_lost,
            ..LinkBudget::default()
        })
    }

    /// The key, if a file was given: refused when others may read it, or when its
    /// text is not a key.
    pub fn load(&self) -> Result<Option<Key>> {
        self.key_file.as_deref().map(load_key).transpose()
    }

    /// Refuses a key with a backend that does not use one.
    pub fn only_on_a_rig(&self, backend: &Backend) -> Result<()> {
        if self.key_file.is_some() && *backend == Backend::Twin {
            return Err(user(
                "--key-file goes with --io udp://HOST:PORT (the in-process twin needs no key)",
            ));
        }
        Ok(())
    }
}

/// Reads a key file (`--key-file`; see [`sismo_lab::rig_file::load_key`]).
pub fn load_key(path: &Path) -> Result<Key> {
    sismo_lab::rig_file::load_key(path).map_err(|e| user(format!("--key-file {e}")))
}

/// Opens a UDP link to a rig with the budget of `link`, authenticated when it
/// names a key file.
pub fn connect_udp(
    addr: std::net::SocketAddr,
    fs: Option<f64>,
    what: &str,
    link: &LinkArgs,
) -> Result<UdpIo> {
    let budget = link.budget()?;
    let k = link.load()?;
    let keyed = k.as_ref().map(|k| k.id());
    let io = UdpIo::connect(addr, session_id()?, fs, budget, k)
        .map_err(|e| user(format!("{what}: {e}")))?;
    match keyed {
        Some(id) => eprintln!("link to {addr}: authenticated (HMAC-SHA256, key id {id:08x})"),
        None => eprintln!(
            "link to {addr}: unauthenticated (no --key-file), which Sismo allows on loopback only"
        ),
    }
    Ok(io)
}

/// How a procedure plays on a rig over UDP: the loop paced by the clock under the
/// supervisor, progress lines, and the operator's stop (SIGINT or SIGTERM: a
/// controlled abort at the next tick).
pub struct RigSession<'a> {
    /// The rig file (limits, sensor ranges).
    pub params: &'a RigParams,
    /// `--io` as given.
    pub io_name: &'a str,
    /// `--realtime`.
    pub realtime: bool,
    /// `--overruns`.
    pub overruns: OverrunPolicy,
    /// `--wait`, `--spin-us`.
    pub wait: WaitArgs,
}

/// The operator's stop request: SIGINT (Ctrl-C) and SIGTERM set it, as does the
/// dashboard's Stop; the loop then aborts in a controlled way at its next tick.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| anyhow::anyhow!("cannot install the stop handler: {e}"))?;
    }
    Ok(stop)
}

/// `--dashboard` and `--dashboard-remote`, for every command that runs the loop in
/// real time.
#[derive(clap::Args, Debug, Clone)]
pub struct DashboardArgs {
    /// Serve a live view of the run in the browser on ADDR (e.g. 127.0.0.1:8750; port
    /// 0 picks a free one): traces, the running RMS index, the supervisor's phase and
    /// margins, loop lateness, and an operator Stop (the same controlled ramp-down as
    /// Ctrl-C). The address with its per-run token is printed at the start; see
    /// docs/dashboard.md.
    #[arg(long, value_name = "ADDR")]
    pub dashboard: Option<std::net::SocketAddr>,
    /// Allow --dashboard on an address other than loopback (the page and its Stop
    /// travel in plain HTTP, guarded only by the token).
    #[arg(long)]
    pub dashboard_remote: bool,
}

impl DashboardArgs {
    /// Refuses --dashboard where nothing runs in real time (the in-process twin of
    /// `design` and `iterate` runs offline, faster than the clock).
    pub fn only_on_a_rig(&self, backend: &Backend) -> Result<()> {
        if self.dashboard.is_some() && matches!(backend, Backend::Twin) {
            return Err(user(
                "--dashboard shows runs as they happen, but with --io twin these runs are computed \
                 offline, faster than real time; serve the twin with `sismo twin --listen 127.0.0.1:47000` \
                 and give --io udp://127.0.0.1:47000 to watch them",
            ));
        }
        Ok(())
    }

    /// Starts the dashboard if asked for and prints its address.
    pub fn open(&self, stop: &Arc<AtomicBool>, title: &str) -> Result<Option<Dashboard>> {
        let Some(addr) = self.dashboard else {
            return Ok(None);
        };
        let d = Dashboard::start(addr, self.dashboard_remote, Arc::clone(stop), title).map_err(
            |e| match e {
                DashboardError::NotLoopback(_) => user(format!(
                    "--dashboard {e} (give --dashboard-remote to serve another address)"
                )),
                DashboardError::Listen { .. } => user(format!("--dashboard {e}")),
                DashboardError::System(_) => anyhow::Error::new(e),
            },
        )?;
        println!("dashboard: {}", d.url());
        Ok(Some(d))
    }
}

impl RigSession<'_> {
    /// Runs `f` on the rig behind `io` as a [`RtTable`], every run shown on `view`
    /// (the dashboard) if given, then ends the session (Bye) whatever `f` returned.
    pub fn run<T>(
        &self,
        io: &mut UdpIo,
        stop: Arc<AtomicBool>,
        view: Option<&mut Dashboard>,
        f: impl FnOnce(&mut dyn Table) -> Result<T>,
    ) -> Result<T> {
        let wait = self.wait.mode(std::time::Duration::from_secs_f64(
            1.0 / sismo_rt::io::Io::fs(&*io),
        ))?;
        let result = {
            let mut table = RtTable {
                io: &mut *io,
                params: self.params.clone(),
                io_name: self.io_name.to_string(),
                realtime: self.realtime,
                progress: true,
                stop,
                overruns: self.overruns,
                view: view.map(|d| d as &mut dyn sismo_rt::live::LiveView),
                wait,
            };
            f(&mut table)
        };
        io.bye();
        result
    }
}
