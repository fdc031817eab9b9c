//! `sismo design`: the paper's §4 procedure on a table, saved as a design file.

use super::run::{parse_gsig, parse_tune};
use crate::dashboard::Dashboard;
use crate::reference_io::G;
use crate::rig_io::load_rig;
use crate::{lab, user};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::control::{GeneratorInverseSpec, QFilter};
use sismo_core::plant::RigParams;
use sismo_lab::controllers::available;
use sismo_lab::design::{Design, Track};
use sismo_lab::procedure::{DesignOutcome, DesignSettings, design};
use sismo_lab::table::{RtTable, Table, TwinTable};
use sismo_rt::safety::OverrunPolicy;
use sismo_rt::timing::WaitMode;
use sismo_rt::udp::{Key, LinkBudget, UdpIo};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Design every controller for a table and save it as a design file.
///
/// Runs the founding paper's §4 on the table it is given: tune three-variable
/// control (on the twin from its linearised model; on a rig from responses measured
/// on it, with a conservative displacement loop and a valve dither), run the
/// identification test through the same loop that later runs the tests (random,
/// 2–100 Hz), estimate H1 and fit a (6,6) model (and a (3,6) model with a delay),
/// design every stable inverse (zmetc, zpetc, npzi, preview) and the disturbance
/// observers with their robust margin against the measured FRF.
///
/// The design file (JSON, documented in the sismo-lab crate's `design` module)
/// holds everything a controller needs; `sismo run`, `sismo rt` and the
/// experiment replay it:
///
///   sismo design --out design.json
///   sismo run --design design.json --controller proposed --reference elcentro --time-scale 0.5 --out runs/p
///   sismo rt --design design.json --controller ffinv-zpetc --io udp://192.0.2.10:47000 --reference elcentro --out runs/rig
///
/// Over UDP every test runs in real time on the rig (the identification takes
/// --ident-duration seconds, with a progress line); the rig file then supplies only
/// the table's limits and sensor ranges.
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The table: twin (the digital twin, offline) or udp://HOST:PORT (a rig, or
    /// `sismo twin --listen`, in real time).
    #[arg(long, value_name = "SCHEME", default_value = "twin")]
    pub io: String,
    /// Rig file [default: the embedded twin of the paper's table]. Over UDP only its
    /// limits and sensor ranges are used.
    #[arg(long, value_name = "FILE.toml")]
    pub rig: Option<PathBuf>,
    /// Seed of the identification excitation (and of the twin's noise during it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of the identification test, s.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub ident_duration: f64,
    /// Peak of the identification test, g.
    #[arg(long, value_name = "G", default_value_t = 0.5)]
    pub ident_peak: f64,
    /// TVC reference generator: damped, paper or VG,DG (see `sismo run --help`).
    #[arg(long, value_name = "KIND", default_value = "damped")]
    pub gsig: String,
    /// TVC gains on the twin: auto (the paper's procedure on the linearised twin) or
    /// analytic (eq. 6–7).
    #[arg(long, value_name = "MODE", default_value = "auto")]
    pub tvc: String,
    /// Tune TVC from measured responses even on the twin (a rig always is).
    #[arg(long)]
    pub measured_tuning: bool,
    /// Bandwidth f_b of the observer's Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    pub fb: f64,
    /// High-pass corner of the observer's band-pass Q, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 1.0)]
    pub hp: f64,
    /// Corner of the regularised generator inverse that follows the feedforwards
    /// beyond the paper's (ffinv-zpetc, ffinv-npzi, ffinv-preview, precision), Hz:
    /// below it the drive stops restoring the reference's long-period motion. Lower
    /// tracks records' low frequencies better and needs more stroke.
    #[arg(long, value_name = "HZ", default_value_t = 0.1)]
    pub generator_corner: f64,
    /// Length of each validation run that picks precision's feedforward, s (0: none,
    /// and precision is not offered).
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub validation_duration: f64,
    /// Band of the identification test, Hz: LO,HI. Cover the band of the references
    /// you will play (the fit and every inverse are only as good as the identified
    /// band; below LO the model extrapolates). HI is capped at 0.45·fs.
    #[arg(long, value_name = "LO,HI", default_value = "2,100")]
    pub ident_band: String,
    /// What precision makes follow the reference: auto (the design plays precision
    /// at 1, ¾ and ½ of the sensing path and keeps the share whose larger index —
    /// measured, or the platform's estimated through the inverse path — is lowest),
    /// platform (its feedforward is fed
    /// the reference through the rig file's sensing path: anti-alias filter, and the
    /// rod–platform joint when the accelerometer is on the rod) or sensor (the
    /// measured acceleration follows it; the platform then leads and overshoots) or
    /// balanced (fed through the square root of the path: platform and sensor each
    /// off by about half the path's difference).
    #[arg(long, value_name = "WHAT", default_value = "auto")]
    pub track: String,
    /// Length of the friction test, s: slow 1 Hz sines at five velocity amplitudes
    /// through the TVC, fitted to Coulomb, Stribeck and viscous friction from the
    /// chamber pressures (a table without pressure transducers skips it). 0 skips it;
    /// precision then runs without friction compensation.
    #[arg(long, value_name = "S", default_value_t = 40.0)]
    pub friction_duration: f64,
    /// Over UDP: ask for SCHED_FIFO, locked memory and a pinned CPU.
    #[arg(long)]
    pub realtime: bool,
    /// Over UDP: what a loop overrun (a tick that misses its period) does: abort, as a real
    /// table needs, or record (count it in the summary and go on), only for a twin,
    /// which steps once per command whatever the clock says.
    #[arg(long, value_name = "POLICY", default_value = "abort", value_parser = parse_overruns)]
    pub overruns: OverrunPolicy,
    #[command(flatten)]
    pub wait: super::design::WaitArgs,
    /// Live view of every run on the rig (only with --io udp://…; see `sismo rt
    /// --help`).
    #[command(flatten)]
    pub dashboard: super::design::DashboardArgs,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Where to write the design.
    #[arg(long, value_name = "FILE.json", default_value = "design.json")]
    pub out: PathBuf,
}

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

/// The wait as summary.json reports it.
pub fn wait_json(w: WaitMode) -> serde_json::Value {
    match w {
        WaitMode::Sleep => serde_json::json!({"mode": "sleep"}),
        WaitMode::Hybrid { spin } => serde_json::json!({
            "mode": "hybrid",
            "spin_us": spin.as_secs_f64() * 1e6,
            "timer_slack_ns": 1,
        }),
    }
}

/// A fresh session id for a UDP link: 64 bits from the operating system's random
/// source (a rig refuses a session id it has served, so ids must not repeat).
pub fn session_id() -> Result<u64> {
    Ok(u64::from_le_bytes(crate::random_bytes::<8>(
        "the UDP session id",
    )?))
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

/// Reads a key file (`--key-file`): refused when others may read it, or when its
/// text is not a key.
pub fn load_key(path: &Path) -> Result<Key> {
    let shown = path.display();
    let meta = std::fs::metadata(path)
        .map_err(|e| user(format!("--key-file {shown}: cannot read it: {e}")))?;
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(user(format!(
                "--key-file {shown}: others may read it (mode {mode:03o}); a key anyone \
                 can read lets them drive the table: chmod 600 {shown}"
            )));
        }
    }
    if meta.len() > 4096 {
        return Err(user(format!(
            "--key-file {shown}: {} bytes is not a key file (one line of 64 hex digits)",
            meta.len()
        )));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| user(format!("--key-file {shown}: cannot read it: {e}")))?;
    Key::parse(&text).map_err(|e| user(format!("--key-file {shown}: {e}")))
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

/// Settings from the command line.
pub fn settings(a: &Args) -> Result<DesignSettings> {
    if !(a.ident_peak.is_finite() && a.ident_peak > 0.0 && a.ident_peak <= 5.0) {
        return Err(user(format!(
            "--ident-peak must lie in (0, 5] g, got {}",
            a.ident_peak
        )));
    }
    if !(a.ident_duration.is_finite() && (10.0..=3600.0).contains(&a.ident_duration)) {
        return Err(user(format!(
            "--ident-duration must lie in [10, 3600] s, got {}",
            a.ident_duration
        )));
    }
    if !(a.generator_corner.is_finite() && a.generator_corner > 0.0 && a.generator_corner <= 5.0) {
        return Err(user(format!(
            "--generator-corner must lie in (0, 5] Hz (0.05–0.3 Hz is usual), got {}",
            a.generator_corner
        )));
    }
    let gi = GeneratorInverseSpec {
        corner_hz: a.generator_corner,
        ..GeneratorInverseSpec::default()
    };
    if !(a.validation_duration.is_finite() && (0.0..=600.0).contains(&a.validation_duration)) {
        return Err(user(format!(
            "--validation-duration must lie in [0, 600] s, got {}",
            a.validation_duration
        )));
    }
    if !(a.friction_duration.is_finite()
        && (a.friction_duration == 0.0 || (10.0..=600.0).contains(&a.friction_duration)))
    {
        return Err(user(format!(
            "--friction-duration must be 0 (no friction test) or lie in [10, 600] s, got {}",
            a.friction_duration
        )));
    }
    let (lo, hi): (f64, f64) = super::identify::parse_pair(
        "--ident-band",
        &a.ident_band,
        "LO,HI in Hz, for example 1,100",
    )?;
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.1 && hi > 2.0 * lo && hi <= 1e5) {
        return Err(user(format!(
            "--ident-band needs 0.1 ≤ LO and HI > 2·LO (Hz), got {lo},{hi}"
        )));
    }
    let track = match a.track.as_str() {
        "platform" => Track::Platform,
        "sensor" => Track::Sensor,
        "balanced" => Track::Balanced,
        "auto" => Track::Auto,
        other => {
            return Err(user(format!(
                "--track is platform, sensor, balanced or auto, got '{other}'"
            )));
        }
    };
    Ok(DesignSettings {
        seed: a.seed,
        ident_band_hz: (lo, hi),
        track,
        friction_duration_s: a.friction_duration,
        generator_inverse: gi,
        validation_duration_s: a.validation_duration,
        gsig: parse_gsig(&a.gsig)?,
        tune: parse_tune(&a.tvc)?,
        ident_duration_s: a.ident_duration,
        ident_peak_m_s2: a.ident_peak * G,
        q: QFilter::BandPass {
            fb_hz: a.fb,
            xi: 0.7,
            hp_hz: a.hp,
        },
        measured_tuning: a.measured_tuning,
        ..DesignSettings::default()
    })
}

fn step_printer() -> impl FnMut(&str) {
    let t0 = std::time::Instant::now();
    move |s: &str| eprintln!("[design {:5.1} s] {s}", t0.elapsed().as_secs_f64())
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
        let d = Dashboard::start(addr, self.dashboard_remote, Arc::clone(stop), title)?;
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

/// Designs on the twin of `params`.
pub fn design_on_twin(
    params: &RigParams,
    description: &str,
    s: &DesignSettings,
) -> Result<DesignOutcome> {
    let mut table = TwinTable {
        params: params.clone(),
        description: description.to_string(),
    };
    design(&mut table, s, &mut step_printer()).map_err(lab)
}

/// Reads `--design FILE`.
pub fn load_design(path: &Path) -> Result<Design> {
    Design::load(path).map_err(lab)
}

/// The rig's description for reports.
pub fn rig_description(rig: Option<&Path>) -> String {
    rig.map(|p| p.display().to_string())
        .unwrap_or_else(|| "embedded default".into())
}

/// Prints what a design holds, in a few lines.
pub fn print_design(d: &Design) {
    let g = &d.tvc.gains;
    println!(
        "TVC ({}): Kfd {:.1} 1/m, Kfa {:.5} s²/m, Krv {:.5} s, Kra {:.3e} s²; modulus margin {:.2}",
        d.tvc.tuning.method, g.kfd, g.kfa, g.krv, g.kra, d.tvc.tuning.modulus_margin
    );
    println!(
        "identified (6,6): FRF error {:.2} % rms over {:.0}–{:.0} Hz, {} averages",
        100.0 * d.model.rms_rel_error,
        d.model.band_used_hz[0],
        d.model.band_used_hz[1],
        d.identification.averages
    );
    for o in &d.observers {
        println!(
            "observer on {}: f_b {:.1} Hz, small gain {:.3} → {}",
            o.inverse,
            o.q.fb_hz(),
            o.small_gain,
            if o.passes {
                "robustly stable"
            } else {
                "refused"
            }
        );
    }
    for n in &d.notes {
        println!("note: {n}");
    }
    println!(
        "controllers: {}",
        available(d)
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
}

pub fn run(a: Args) -> Result<()> {
    let s = settings(&a)?;
    let backend = parse_io(&a.io)?;
    a.dashboard.only_on_a_rig(&backend)?;
    a.link.only_on_a_rig(&backend)?;
    let params = load_rig(a.rig.as_deref())?;
    if let Some(dir) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| user(format!("cannot create {}: {e}", dir.display())))?;
    }
    let outcome = match backend {
        Backend::Twin => design_on_twin(&params, &rig_description(a.rig.as_deref()), &s)?,
        Backend::Udp(addr) => {
            let mut io = connect_udp(addr, None, &format!("--io {}", a.io), &a.link)?;
            eprintln!(
                "designing on the rig at {addr} ({} Hz) in real time: about {:.0} s of tests",
                sismo_rt::io::Io::fs(&io),
                a.ident_duration + 30.0
            );
            let rig = RigSession {
                params: &params,
                io_name: &a.io,
                realtime: a.realtime,
                overruns: a.overruns,
                wait: a.wait,
            };
            let stop = stop_flag()?;
            let mut view = a
                .dashboard
                .open(&stop, &format!("sismo design · {}", a.io))?;
            let result = rig.run(&mut io, stop, view.as_mut(), |t| {
                design(t, &s, &mut step_printer()).map_err(lab)
            });
            if let Some(v) = &view {
                v.finish();
            }
            result?
        }
    };
    outcome.design.save(&a.out).map_err(lab)?;
    print_design(&outcome.design);
    println!("wrote {}", a.out.display());
    Ok(())
}
