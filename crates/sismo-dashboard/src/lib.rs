//! # sismo-dashboard
//!
//! The live dashboard: a page in the browser that shows a run while the loop runs.
//!
//! The loop hands every row to a [`LiveSink`] (a lock-free queue; a full queue loses
//! the row for the viewer, never a tick). A server thread of its own drains the
//! queue 20 times a second, keeps one row in `step` (at most [`DISPLAY_RATE_HZ`]
//! rows a second reach the browser), computes the running RMS index, the margins to
//! the limits and the loop's lateness from every row, and broadcasts JSON frames
//! to the connected pages over websockets. A page that does not keep up loses
//! frames (it is told how many), never slows the others or the loop.
//!
//! Interface (the protocol is in `docs/dashboard.md`): `GET /?token=T` the page,
//! `GET /ws?token=T` the websocket of frames, `POST /stop?token=T` the operator's
//! stop (the same controlled ramp-down as SIGINT). A request without the token gets
//! 401, with a wrong one 403. The token is drawn from the operating system's random
//! source for each run and printed with the address.

use axum::Router;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::serve::ListenerExt as _;
use serde_json::{Value, json};
use sismo_rt::live::{LiveFeed, LiveSink, LiveView, live_feed};
use sismo_rt::recorder::MAX_CHANNELS;
use sismo_rt::rt::ch;
use sismo_rt::safety::{Phase, SafetyLimits};
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::broadcast;

/// Why the dashboard could not start.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    /// An address other than loopback without `remote`.
    #[error(
        "{0}: the dashboard serves loopback addresses (127.0.0.1, [::1]) unless remote serving is allowed; \
         its page and its Stop travel in plain HTTP, guarded only by the token"
    )]
    NotLoopback(SocketAddr),
    /// The address cannot be listened on.
    #[error("{addr}: cannot listen there: {message}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// What the system said.
        message: String,
    },
    /// The machine failed (no random source, a socket option).
    #[error("{0}")]
    System(String),
}

type Result<T, E = DashboardError> = std::result::Result<T, E>;

/// Rows a second the browser gets at most (one row in `ceil(fs / DISPLAY_RATE_HZ)`).
pub const DISPLAY_RATE_HZ: f64 = 250.0;
/// How often the server drains the queue and sends a frame, s.
const FRAME_INTERVAL: Duration = Duration::from_millis(50);
/// Rows the live queue holds (at 5 kHz, over 6 s: the server drains it 20 times a
/// second).
const QUEUE_ROWS: usize = 1 << 15;
/// Frames a page may fall behind before it loses some (about 3 s of frames).
const FRAMES_BEHIND: usize = 64;
/// The kernel's send buffer for each page, bytes (about 15 frames).
const SEND_BUFFER_BYTES: usize = 32 * 1024;
/// Seconds of decimated history a page that joins late is sent.
const HISTORY_S: f64 = 60.0;

const PAGE: &str = include_str!("dashboard.html");
const UPLOT_JS: &str = include_str!("../../../assets/uplot/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../../../assets/uplot/uPlot.min.css");

/// What the main thread tells the server between runs, in the order of the
/// markers it puts in the row queue (so a run's rows are never counted in another).
enum Note {
    Begin(RunInfo),
    End(String),
}

#[derive(Clone)]
struct RunInfo {
    what: String,
    fs: f64,
    ticks: usize,
    limits: SafetyLimits,
}

/// A marker row: `time` is −∞ (no real row has it); the note waits in the queue of
/// notes.
const MARKER: f64 = f64::NEG_INFINITY;

/// A dashboard served while the command runs; the server thread ends with the
/// process.
pub struct Dashboard {
    sink: LiveSink,
    shared: Arc<Shared>,
    url: String,
    /// Runs whose end has been handed to the server.
    ends: u64,
}

struct Shared {
    token: String,
    title: String,
    stop: Arc<AtomicBool>,
    frames: broadcast::Sender<Arc<str>>,
    notes: Mutex<VecDeque<Note>>,
    /// What a page that joins now is sent first.
    live: Mutex<LiveState>,
    /// Runs whose end has been broadcast, for [`Dashboard::finish`].
    ends_sent: AtomicU64,
    clients: AtomicU64,
}

#[derive(Default)]
struct LiveState {
    run: Option<Value>,
    history: History,
    status: Value,
    end: Option<Value>,
}

/// The decimated traces, one column per trace (names as in the frames).
#[derive(Default)]
struct History {
    cols: [VecDeque<f64>; TRACES.len()],
}

/// Traces sent to the page: frame key and channel.
const TRACES: [(&str, usize); 7] = [
    ("t", ch::TIME),
    ("ref", ch::REFERENCE),
    ("acc", ch::ACCEL),
    ("disp", ch::DISP),
    ("valve", ch::COMMAND),
    ("pa", ch::PA),
    ("pb", ch::PB),
];

impl Dashboard {
    /// Serves the dashboard on `addr` (loopback unless `remote`), its Stop setting
    /// `stop`. `title` heads the page (the command and reference).
    pub fn start(
        addr: SocketAddr,
        remote: bool,
        stop: Arc<AtomicBool>,
        title: &str,
    ) -> Result<Self> {
        if !addr.ip().is_loopback() && !remote {
            return Err(DashboardError::NotLoopback(addr));
        }
        let listener = std::net::TcpListener::bind(addr).map_err(|e| DashboardError::Listen {
            addr,
            message: e.to_string(),
        })?;
        let system = |e: std::io::Error| DashboardError::System(e.to_string());
        listener.set_nonblocking(true).map_err(system)?;
        let local = listener.local_addr().map_err(system)?;
        let token = token()?;
        let (frames, _) = broadcast::channel(FRAMES_BEHIND);
        let shared = Arc::new(Shared {
            token: token.clone(),
            title: title.to_string(),
            stop,
            frames,
            notes: Mutex::new(VecDeque::new()),
            live: Mutex::new(LiveState::default()),
            ends_sent: AtomicU64::new(0),
            clients: AtomicU64::new(0),
        });
        let (sink, feed) = live_feed(QUEUE_ROWS);
        let server = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("sismo-dashboard".into())
            .spawn(move || serve(listener, server, feed))
            .map_err(system)?;
        Ok(Dashboard {
            sink,
            shared,
            url: format!("http://{local}/?token={token}"),
            ends: 0,
        })
    }

    /// The page's address, token included.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Puts a marker row in the queue (waiting for room: this runs between runs, off
    /// the real-time path, and the server drains the queue 20 times a second).
    fn mark(&mut self, note: Note) {
        self.shared.notes.lock().expect("notes").push_back(note);
        let mut row = [f64::NAN; MAX_CHANNELS];
        row[ch::TIME] = MARKER;
        for _ in 0..200 {
            let before = self.sink_lost();
            use sismo_rt::rt::Sink as _;
            self.sink.push(&row);
            if self.sink_lost() == before {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn sink_lost(&self) -> u64 {
        self.sink.lost()
    }

    /// Waits (at most a second) until the end of the last run has been broadcast, then
    /// a tenth of a second for the sockets to carry it, so that it reaches the pages
    /// before the process exits. Returns at once when no page is connected.
    pub fn finish(&self) {
        if self.shared.clients.load(Ordering::Relaxed) == 0 {
            return;
        }
        for _ in 0..100 {
            if self.shared.ends_sent.load(Ordering::Relaxed) >= self.ends {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

impl LiveView for Dashboard {
    fn begin(&mut self, what: &str, fs: f64, ticks: usize, limits: &SafetyLimits) {
        self.mark(Note::Begin(RunInfo {
            what: what.to_string(),
            fs,
            ticks,
            limits: *limits,
        }));
    }
    fn sink(&mut self) -> &mut LiveSink {
        &mut self.sink
    }
    fn end(&mut self, result: &str) {
        self.ends += 1;
        self.mark(Note::End(result.to_string()));
    }
}

/// 128 bits from the operating system's random source, as hex.
fn token() -> Result<String> {
    let b = sismo_rt::entropy::random_bytes::<16>("the dashboard's token")
        .map_err(DashboardError::System)?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// The server thread: an HTTP/websocket server and the task that turns rows into
/// frames, on one single-threaded runtime.
fn serve(listener: std::net::TcpListener, shared: Arc<Shared>, feed: LiveFeed) {
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("warning: the dashboard could not start: {e}");
            return;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::from_std(listener) {
            Ok(l) => l,
            Err(e) => {
                eprintln!("warning: the dashboard could not listen: {e}");
                return;
            }
        };
        tokio::spawn(frames_task(Arc::clone(&shared), feed));
        let app = Router::new()
            .route("/", get(page))
            .route("/ws", get(socket))
            .route("/stop", post(stop))
            .with_state(shared);
        // A small send buffer per page: a page that falls behind is a few frames
        // late, then loses frames, instead of seconds of stale ones piling up in the
        // kernel.
        let listener = listener.tap_io(|tcp| {
            let _ = socket2::SockRef::from(&*tcp).set_send_buffer_size(SEND_BUFFER_BYTES);
            let _ = tcp.set_nodelay(true);
        });
        if let Err(e) = axum::serve(listener, app).await {
            eprintln!("warning: the dashboard stopped serving: {e}");
        }
    });
}

type Params = Query<HashMap<String, String>>;

/// 401 without a token, 403 with a wrong one (compared in constant time).
fn authorise(shared: &Shared, q: &HashMap<String, String>) -> Result<(), Response> {
    let Some(t) = q.get("token").filter(|t| !t.is_empty()) else {
        return Err((
            StatusCode::UNAUTHORIZED,
            "this dashboard needs ?token=… (printed when the run started)\n",
        )
            .into_response());
    };
    let (a, b) = (t.as_bytes(), shared.token.as_bytes());
    let same = a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0;
    if same {
        Ok(())
    } else {
        Err((StatusCode::FORBIDDEN, "wrong token\n").into_response())
    }
}

async fn page(State(shared): State<Arc<Shared>>, Query(q): Params) -> Response {
    if let Err(r) = authorise(&shared, &q) {
        return r;
    }
    let html = PAGE
        .replace("/*UPLOT_CSS*/", UPLOT_CSS)
        .replace("/*UPLOT_JS*/", UPLOT_JS)
        .replace("{{TITLE}}", &html_escape(&shared.title));
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        html,
    )
        .into_response()
}

async fn stop(State(shared): State<Arc<Shared>>, Query(q): Params) -> Response {
    if let Err(r) = authorise(&shared, &q) {
        return r;
    }
    shared.stop.store(true, Ordering::Relaxed);
    (
        StatusCode::OK,
        "stopping: the reference ramps down, then the table holds and stops\n",
    )
        .into_response()
}

async fn socket(
    State(shared): State<Arc<Shared>>,
    Query(q): Params,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    // The token is checked before the upgrade request itself.
    if let Err(r) = authorise(&shared, &q) {
        return r;
    }
    match ws {
        Ok(ws) => ws.on_upgrade(move |s| client(s, shared)),
        Err(e) => e.into_response(),
    }
}

/// One page: the state so far, then every frame; a page that falls behind is told
/// how many frames it lost.
async fn client(mut ws: WebSocket, shared: Arc<Shared>) {
    let mut rx = shared.frames.subscribe();
    let hello = {
        let live = shared.live.lock().expect("live");
        let history: serde_json::Map<String, Value> = TRACES
            .iter()
            .zip(&live.history.cols)
            .map(|((k, _), c)| (k.to_string(), json!(c)))
            .collect();
        json!({
            "type": "hello",
            "sismo_version": env!("CARGO_PKG_VERSION"),
            "title": shared.title,
            "run": live.run,
            "history": history,
            "status": live.status,
            "end": live.end,
        })
    };
    if ws
        .send(Message::Text(hello.to_string().into()))
        .await
        .is_err()
    {
        return;
    }
    shared.clients.fetch_add(1, Ordering::Relaxed);
    let mut lost = 0u64;
    loop {
        tokio::select! {
            f = rx.recv() => match f {
                Ok(f) => {
                    if ws.send(Message::Text(f.as_ref().into())).await.is_err() {
                        break;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    lost += n;
                    let note = json!({"type": "lost", "frames": lost}).to_string();
                    if ws.send(Message::Text(note.into())).await.is_err() {
                        break;
                    }
                }
                Err(broadcast::error::RecvError::Closed) => break,
            },
            m = ws.recv() => match m {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
        }
    }
    shared.clients.fetch_sub(1, Ordering::Relaxed);
}

/// What the frames task keeps of the current run.
struct RunStats {
    info: RunInfo,
    number: u64,
    step: usize,
    rows: usize,
    err2: f64,
    ref2: f64,
    least: [f64; 3],
    late: VecDeque<f64>,
    /// Rows of lateness kept: one second.
    late_window: usize,
    phase: f64,
    link_lost: f64,
}

impl RunStats {
    fn new(info: RunInfo, number: u64) -> Self {
        let step = (info.fs / DISPLAY_RATE_HZ).ceil().max(1.0) as usize;
        let late_window = (info.fs.round() as usize).clamp(1, 100_000);
        RunStats {
            info,
            number,
            step,
            rows: 0,
            err2: 0.0,
            ref2: 0.0,
            least: [1.0; 3],
            late: VecDeque::with_capacity(late_window),
            late_window,
            phase: 0.0,
            link_lost: 0.0,
        }
    }

    /// The margins of this row: 1 − |x| / limit for stroke (measured displacement),
    /// velocity (the loop's synthesised velocity) and acceleration (measured).
    fn margins(&self, r: &[f64]) -> [f64; 3] {
        let l = &self.info.limits;
        let m = |x: f64, lim: f64| {
            if x.is_finite() && lim > 0.0 {
                1.0 - x.abs() / lim
            } else {
                f64::NAN
            }
        };
        [
            m(r[ch::DISP], l.stroke_m),
            m(r[ch::V_HAT], l.velocity_m_per_s),
            m(r[ch::ACCEL], l.accel_m_s2),
        ]
    }
}

fn finite(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn margins_json(m: [f64; 3]) -> Value {
    json!({"stroke": finite(m[0]), "velocity": finite(m[1]), "accel": finite(m[2])})
}

/// Drains the queue every [`FRAME_INTERVAL`] and broadcasts what came.
async fn frames_task(shared: Arc<Shared>, mut feed: LiveFeed) {
    let mut tick = tokio::time::interval(FRAME_INTERVAL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut run: Option<RunStats> = None;
    let mut number = 0u64;
    let mut batch: [Vec<f64>; TRACES.len()] = Default::default();
    loop {
        tick.tick().await;
        let mut current = [f64::INFINITY; 3];
        let mut any = false;
        while let Some(r) = feed.pop() {
            if r[ch::TIME] == MARKER {
                // Whatever this run sent before the marker goes out first.
                if let Some(s) = run.as_ref() {
                    send_frame(&shared, s, &mut batch, current, feed.lost());
                    current = [f64::INFINITY; 3];
                }
                let note = shared.notes.lock().expect("notes").pop_front();
                match note {
                    Some(Note::Begin(info)) => {
                        number += 1;
                        let s = RunStats::new(info, number);
                        let head = run_json(&s);
                        {
                            let mut live = shared.live.lock().expect("live");
                            live.run = Some(head.clone());
                            live.history = History::default();
                            live.end = None;
                        }
                        broadcast_value(&shared, head);
                        run = Some(s);
                    }
                    Some(Note::End(result)) => {
                        let end = json!({"type": "end", "run": number, "result": result});
                        shared.live.lock().expect("live").end = Some(end.clone());
                        broadcast_value(&shared, end);
                        shared.ends_sent.fetch_add(1, Ordering::Relaxed);
                        run = None;
                    }
                    None => {}
                }
                continue;
            }
            let Some(s) = run.as_mut() else { continue };
            any = true;
            let k = s.rows;
            s.rows += 1;
            let e = r[ch::REFERENCE] - r[ch::ACCEL];
            s.err2 += e * e;
            s.ref2 += r[ch::REFERENCE] * r[ch::REFERENCE];
            let m = s.margins(&r);
            for i in 0..3 {
                if m[i].is_finite() {
                    current[i] = current[i].min(m[i]);
                    s.least[i] = s.least[i].min(m[i]);
                }
            }
            if s.late.len() == s.late_window {
                s.late.pop_front();
            }
            s.late.push_back(r[ch::LATE_US]);
            s.phase = r[ch::PHASE];
            s.link_lost = r[ch::LINK_LOST];
            if k % s.step == 0 {
                for (b, (_, c)) in batch.iter_mut().zip(TRACES) {
                    b.push(r[c]);
                }
            }
        }
        if let Some(s) = run.as_ref()
            && (any || !batch[0].is_empty())
        {
            send_frame(&shared, s, &mut batch, current, feed.lost());
        }
    }
}

fn run_json(s: &RunStats) -> Value {
    let l = &s.info.limits;
    let iteration = s
        .info
        .what
        .strip_prefix("iteration ")
        .and_then(|n| n.parse::<u64>().ok());
    json!({
        "type": "run",
        "run": s.number,
        "what": s.info.what,
        "iteration": iteration,
        "fs": s.info.fs,
        "ticks": s.info.ticks,
        "display_step": s.step,
        "limits": {"stroke_m": l.stroke_m, "velocity_m_per_s": l.velocity_m_per_s, "accel_m_s2": l.accel_m_s2},
    })
}

fn broadcast_value(shared: &Shared, v: Value) {
    let _ = shared.frames.send(Arc::from(v.to_string()));
}

/// Sends the rows gathered in `batch` with the run's status, and keeps them in the
/// history for pages that join later.
fn send_frame(
    shared: &Shared,
    s: &RunStats,
    batch: &mut [Vec<f64>; TRACES.len()],
    current: [f64; 3],
    queue_lost: u64,
) {
    let mut late: Vec<f64> = s.late.iter().copied().filter(|x| x.is_finite()).collect();
    late.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        if late.is_empty() {
            Value::Null
        } else {
            json!(late[((p * (late.len() - 1) as f64).round() as usize).min(late.len() - 1)])
        }
    };
    let rms = if s.ref2 > 0.0 {
        finite((s.err2 / s.ref2).sqrt())
    } else {
        Value::Null
    };
    let current = current.map(|c| if c.is_finite() { c } else { f64::NAN });
    let status = json!({
        "tick": s.rows,
        "ticks": s.info.ticks,
        "phase": Phase::code_name(s.phase),
        "rms_index": rms,
        "margin": margins_json(current),
        "margin_least": margins_json(s.least),
        "late_us": {"p50": pct(0.5), "p99": pct(0.99), "max": late.last().copied().map(finite).unwrap_or(Value::Null)},
        "link_lost": finite(s.link_lost),
        "rows_lost": queue_lost,
    });
    let mut frame = json!({"type": "frame", "run": s.number});
    for ((k, _), b) in TRACES.iter().zip(batch.iter()) {
        frame[*k] = Value::Array(b.iter().map(|x| finite(*x)).collect());
    }
    frame["status"] = status.clone();
    {
        let mut live = shared.live.lock().expect("live");
        live.status = status;
        let keep = (HISTORY_S * s.info.fs / s.step as f64).ceil() as usize;
        for (h, b) in live.history.cols.iter_mut().zip(batch.iter()) {
            h.extend(b.iter().copied());
            while h.len() > keep {
                h.pop_front();
            }
        }
    }
    for b in batch.iter_mut() {
        b.clear();
    }
    broadcast_value(shared, frame);
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
