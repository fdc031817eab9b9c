//! `sismo rt`: the real-time loop against a rig behind the `Io` boundary.

use crate::cli::error::{lab, user};
use crate::cli::link::parse_overruns;
use crate::cli::link::{Backend, DashboardArgs, WaitArgs, connect_udp, parse_io, stop_flag};
use crate::cli::prepare::{PrepareArgs, Prepared, prepare, warn_limits};
use crate::reference_io::RefArgs;
use crate::reference_io::Reference;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::plant::Twin;
use sismo_lab::controllers::ControllerKind;
use sismo_lab::controllers::build_driven;
use sismo_lab::design::Design;
use sismo_lab::documents::{
    DocFormat, LinkDoc, Percentiles, RealtimeDoc, RecorderDoc, RtDocument, RtMeta, WaitDoc,
    write_json,
};
use sismo_lab::realtime::{Played, RtPlay, play_realtime};
use sismo_lab::summary::RunSummary;
use sismo_lab::summary::summarise;
use sismo_rt::io::{Io, TwinIo};
use sismo_rt::live::LiveView;
use sismo_rt::recorder::Recorder;
use sismo_rt::recorder::RecorderStats;
use sismo_rt::rt::{CHANNELS, RtConfig, RtReport};
use sismo_rt::safety::{OverrunPolicy, SafetyLimits};
use sismo_rt::timing::WaitMode;
use sismo_rt::udp::UdpIo;
use std::path::PathBuf;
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
/// Every controller of a design runs here as in `sismo run`; summary.json carries
/// the same tracking figures (rms_index as a fraction; the true index where the io
/// reports the platform's motion) beside the loop's timing.
///
/// Examples: sismo rt --io twin --reference random --duration 10 --out runs/rt1;
/// sismo twin --listen 127.0.0.1:47000 & sismo rt --design d.json --controller proposed
/// --io udp://127.0.0.1:47000 --reference elcentro --time-scale 0.5 --out runs/hil
#[derive(ClapArgs, Debug)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// I/O backend: twin (in-process digital twin) or udp://HOST:PORT.
    #[arg(long, value_name = "SCHEME", default_value = "twin")]
    io: String,
    /// Controller: tvc, ffinv, ffinv-zpetc, ffinv-npzi, ffinv-preview, proposed,
    /// proposed-zpetc, precision (see `sismo run --help`) [default: precision, or
    /// the best the design offers].
    #[arg(long, value_name = "NAME")]
    controller: Option<String>,
    /// Play a design made on another table (moving mass, valve or oil-column
    /// frequency more than 10 % away from this rig's), with a warning in the
    /// console and in summary.json [default: refused].
    #[arg(long)]
    allow_other_rig: bool,

    /// Design file from `sismo design` [default: design on the rig's twin first and
    /// save it in the output folder].
    #[arg(long, value_name = "FILE.json")]
    design: Option<PathBuf>,
    #[command(flatten)]
    reference: RefArgs,
    /// Rig file: the twin of --io twin, and the limits and sensor ranges the safety
    /// supervisor enforces [default: the design's own twin, else the embedded one].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// TVC reference generator, only when designing (no --design; see `sismo run --help`).
    #[arg(long, value_name = "KIND")]
    gsig: Option<String>,
    /// Seed of the in-process twin's sensor noise.
    #[arg(long, default_value_t = sismo_lab::settings::defaults::NOISE_SEED)]
    noise_seed: u64,
    /// Ask for SCHED_FIFO, locked memory and a pinned CPU (falls back with a warning).
    #[arg(long)]
    realtime: bool,
    /// What a loop overrun (a tick that misses its period) does: abort, as a real
    /// table needs, or record (count it in the summary and go on), only for a twin,
    /// which steps once per command whatever the clock says [default: record on a
    /// twin (in process, or a `sismo twin` that says so when it welcomes the
    /// controller), abort on a rig].
    #[arg(long, value_name = "POLICY", value_parser = parse_overruns)]
    overruns: Option<OverrunPolicy>,
    /// Replay a drive saved by `sismo iterate` (its DIR/drive.csv): the reference and
    /// the drive come from the file; give the design and controller it was iterated
    /// with.
    #[arg(long, value_name = "drive.csv")]
    drive: Option<PathBuf>,
    #[command(flatten)]
    wait: WaitArgs,
    /// Tracking-error envelope: abort when the error's RMS over the last 0.5 s
    /// exceeds F times the reference's RMS over the same time plus 0.02 g (a run gone
    /// wrong while every absolute limit still holds). Off by default; TVC alone
    /// scores about 1.0 on a random test, the feedforwards 0.1–0.5.
    #[arg(long, value_name = "F", value_parser = parse_error_band)]
    error_band: Option<f64>,
    #[command(flatten)]
    dashboard: DashboardArgs,
    #[command(flatten)]
    link: crate::cli::link::LinkArgs,
    /// Write over an earlier run's results in the output folder (refused without it).
    #[arg(long)]
    force: bool,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// meta.json: what is about to run, written before the first tick.
#[allow(clippy::too_many_arguments)]
fn rt_meta(
    a: &Args,
    kind: ControllerKind,
    design: &Design,
    design_desc: &str,
    reference: &Reference,
    rig_desc: &str,
    params: &sismo_core::plant::RigParams,
    lead: usize,
) -> RtMeta {
    let start = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    RtMeta {
        format: DocFormat::of("sismo-rt-meta"),
        sismo_version: env!("CARGO_PKG_VERSION").into(),
        start_unix_s: start,
        io: a.io.clone(),
        controller: kind.name().into(),
        design: design_desc.to_string(),
        reference: reference.description.clone(),
        rig: rig_desc.to_string(),
        rig_params: params.clone(),
        tvc: design.tvc.clone(),
        fs: design.fs,
        pre_actuation_ticks: lead,
        channels: CHANNELS.iter().map(|c| c.to_string()).collect(),
    }
}

/// What rt asks of the preparation (over UDP: the rig's address, see [`PrepareArgs::udp`]).
fn prepare_args<'a>(a: &'a Args, backend: &Backend) -> PrepareArgs<'a> {
    PrepareArgs {
        controller: a.controller.as_deref(),
        allow_other_rig: a.allow_other_rig,
        udp: matches!(backend, Backend::Udp(_)).then_some(a.io.as_str()),
        design: a.design.as_deref(),
        rig: a.rig.as_deref(),
        gsig: a.gsig.as_deref(),
        tvc: None,
        reference: &a.reference,
        out: &a.out,
        force: a.force,
    }
}

/// `--error-band F` with F in (0, 100].
fn parse_error_band(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 && f <= 100.0 => Ok(f),
        _ => Err(format!("must be a number in (0, 100], got '{s}'")),
    }
}

pub fn run_cmd(a: Args) -> Result<()> {
    let backend = parse_io(&a.io)?;
    a.link.only_on_a_rig(&backend)?;
    a.link.budget()?;
    let Prepared {
        kind,
        params,
        rig_desc,
        mut reference,
        design,
        design_desc,
        warnings,
        ..
    } = prepare(&prepare_args(&a, &backend))?;
    let fs = design.fs;
    let wait = a.wait.mode(Duration::from_secs_f64(1.0 / fs))?;
    let drive = crate::cli::prepare::replayed_drive(
        a.drive.as_deref(),
        &design,
        kind,
        &params,
        &mut reference,
    )?;
    let mut ctrl = build_driven(&design, kind, &reference.values, drive).map_err(lab)?;
    // Open the I/O before the recording starts: a rig that is not there is refused
    // before meta.json and run.csv exist.
    let mut udp: Option<UdpIo> = None;
    let mut twin_io;
    let mut on_a_twin = true;
    let io: &mut dyn Io = match backend {
        Backend::Twin => {
            twin_io = TwinIo {
                twin: Twin::new(&params, a.noise_seed)?,
            };
            &mut twin_io
        }
        Backend::Udp(addr) => {
            let link = connect_udp(addr, Some(fs), &format!("--io {}", a.io), &a.link)?;
            on_a_twin = link.is_twin();
            udp.insert(link)
        }
    };
    // A twin steps once per command whatever the clock says: a late tick is
    // counted, not a reason to stop. A rig aborts.
    let overruns = a.overruns.unwrap_or(if on_a_twin {
        OverrunPolicy::Record
    } else {
        OverrunPolicy::Abort
    });
    if (io.fs() - fs).abs() > 1e-9 * fs {
        return Err(user(format!(
            "the design is for {fs} Hz but the twin runs at {} Hz; make a design for this rig",
            io.fs()
        )));
    }
    let meta = rt_meta(
        &a,
        kind,
        &design,
        &design_desc,
        &reference,
        &rig_desc,
        &params,
        ctrl.lead(),
    );
    write_json(&a.out.join("meta.json"), &meta).map_err(lab)?;
    let mut rec = Recorder::start(
        &a.out.join("run.csv"),
        &CHANNELS,
        1 << 16,
        Duration::from_millis(100),
    )
    .map_err(|e| user(e.to_string()))?;
    let limits = SafetyLimits {
        overruns,
        error_band: a.error_band,
        ..SafetyLimits::for_rig_at(&params, fs)
    };
    // Operator stop: SIGINT (Ctrl-C), SIGTERM or the dashboard's Stop sets the flag;
    // the loop aborts in a controlled way at the next tick.
    let stop = stop_flag()?;
    let mut dashboard = a.dashboard.open(
        &stop,
        &format!("sismo rt · {} · {}", kind.name(), reference.description),
    )?;
    println!(
        "{}: recording {} ticks at {fs} Hz to {}",
        kind.name(),
        ctrl.ticks(),
        a.out.join("run.csv").display()
    );
    let cfg = RtConfig {
        period: Duration::from_secs_f64(1.0 / fs),
        realtime: a.realtime,
        priority: 80,
        wait,
    };
    let Played { report, memory } = play_realtime(
        io,
        ctrl.as_mut(),
        kind.name(),
        RtPlay {
            cfg,
            limits,
            stop: &stop,
        },
        dashboard.as_mut().map(|d| d as &mut dyn LiveView),
        Some(&mut rec),
    );
    let stats = rec.finish().map_err(|e| user(e.to_string()))?;
    let link = udp.as_mut().map(link_doc);
    for w in &report.setup.warnings {
        eprintln!("warning: {w}");
    }
    let tracking = summarise(&memory.to_record(ctrl.lead()), fs, &params.limits);
    warn_limits(&tracking);
    let summary = rt_document(
        &a,
        &report,
        RtRun {
            kind,
            design: &design,
            design_desc,
            reference: &reference,
            wait: cfg.wait,
            recorder: stats,
            link,
            tracking: tracking.clone(),
            warnings,
            overruns,
        },
    );
    write_json(&a.out.join("summary.json"), &summary).map_err(lab)?;
    print_outcome(&report, &summary, kind);
    println!(
        "wrote {}/run.csv, meta.json and summary.json",
        a.out.display()
    );
    if let Some(d) = &dashboard {
        d.finish();
    }
    if let Some(why) = report.abort_text() {
        // A controlled abort: the record and the summary are complete; exit code 1.
        return Err(anyhow::anyhow!("controlled abort: {why}"));
    }
    Ok(())
}

/// What one real-time run was, for its summary.
struct RtRun<'a> {
    kind: ControllerKind,
    design: &'a Design,
    design_desc: String,
    reference: &'a Reference,
    wait: WaitMode,
    recorder: RecorderStats,
    link: Option<LinkDoc>,
    tracking: RunSummary,
    warnings: Vec<String>,
    overruns: OverrunPolicy,
}

/// summary.json of the run: the tracking, the loop's timing, the supervisor's
/// verdict, the recorder's and the link's counts.
fn rt_document(a: &Args, report: &RtReport, r: RtRun<'_>) -> RtDocument {
    let j = report.jitter;
    let w = report.work;
    RtDocument {
        format: DocFormat::of("sismo-rt-summary"),
        controller: r.kind.name().into(),
        design: r.design_desc,
        reference: r.reference.description.clone(),
        io: a.io.clone(),
        ticks: report.ticks,
        aborted: report.abort.is_some(),
        abort: report.abort_text(),
        abort_cause: report.abort.map(|(c, _)| c.kind().to_string()),
        abort_tick: report.abort.map(|(_, t)| t),
        on_overrun: r.overruns.name().into(),
        wait: WaitDoc::of(r.wait),
        error_band: a.error_band,
        sensing: sismo_lab::controllers::sensing_summary(r.design, r.kind, &r.reference.values),
        jitter_us: Percentiles {
            p50: j.p50_us,
            p99: j.p99_us,
            p99_9: j.p999_us,
            max: j.max_us,
            overruns: Some(j.overruns),
        },
        work_us: Percentiles {
            p50: w.p50_us,
            p99: w.p99_us,
            p99_9: w.p999_us,
            max: w.max_us,
            overruns: None,
        },
        realtime: RealtimeDoc {
            fifo: report.setup.fifo,
            memory_locked: report.setup.memory_locked,
            pinned_cpu: report.setup.pinned_cpu,
            warnings: report.setup.warnings.clone(),
        },
        recorder: RecorderDoc {
            written: r.recorder.written,
            dropped: r.recorder.dropped,
            flushes: r.recorder.flushes,
        },
        link: r.link,
        // Rows the recorder or the in-memory copy (which the figures above come
        // from) could not take; the recorder's own count is under "recorder".
        reference_unit: r.reference.unit.clone(),
        warnings: r.warnings,
        rows_dropped: report.dropped,
        summary: r.tracking,
    }
}

/// Says goodbye to the rig and returns the link's counts.
fn link_doc(u: &mut UdpIo) -> LinkDoc {
    u.bye();
    let s = u.stats;
    LinkDoc {
        authenticated: u.keyed(),
        sent: s.sent,
        received: s.received,
        lost: s.lost,
        late: s.late,
        duplicate: s.duplicate,
        malformed: s.malformed,
        foreign: s.foreign,
        unauthenticated: s.unauthenticated,
    }
}

/// The console's lines: the loop's timing, then the tracking as `sismo run`
/// prints it.
fn print_outcome(report: &RtReport, summary: &RtDocument, kind: ControllerKind) {
    let (j, w) = (report.jitter, report.work);
    println!(
        "{} ticks; wake-up lateness p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs, {} overruns; work p99 {:.1} µs",
        report.ticks, j.p50_us, j.p99_us, j.p999_us, j.max_us, j.overruns, w.p99_us
    );
    crate::cli::prepare::print_run(kind, &summary.summary, &summary.sensing);
}
