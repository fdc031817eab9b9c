//! Helpers shared by the end-to-end tests: the real binary in a temporary folder,
//! the twin served over UDP on loopback, and reading what a run wrote.
// Each test binary uses the part it needs.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;
use tungstenite::Message;

/// The binary under test.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_sismo")
}

/// Runs `sismo ARGS` in `dir`.
pub fn sismo(args: &[&str], dir: &Path) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

/// Its standard error.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts success, showing both streams otherwise.
pub fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(o)
    );
}

/// A JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `sismo twin --listen` on a free loopback port for one session (idle timeout 5 s,
/// then `extra`); returns the server and its address.
pub fn twin(dir: &Path, extra: &[&str]) -> (Child, String) {
    twin_serving(dir, 1, extra)
}

/// [`twin`] serving `sessions` sessions; its stderr (a line per session) is piped.
pub fn twin_serving(dir: &Path, sessions: u32, extra: &[&str]) -> (Child, String) {
    let sessions = sessions.to_string();
    let mut args = vec![
        "twin",
        "--listen",
        "127.0.0.1:0",
        // The controller designs on its own twin first (3 s, more on a loaded
        // machine) while the twin waits for its Hello: 5 s was too close.
        "--idle-timeout",
        "30",
        "--sessions",
        &sessions,
    ];
    args.extend_from_slice(extra);
    let mut child = Command::new(bin())
        .args(&args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let addr = listening(&mut child);
    (child, addr)
}

/// The address a started `sismo twin --listen` prints on its first line.
pub fn listening(child: &mut Child) -> String {
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    line.trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("the twin printed '{line}'"))
        .to_string()
}

/// Column `name` of `dir/out/run.csv`.
pub fn column(dir: &Path, out: &str, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join(out).join("run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

/// Holds the machine for one test at a time. A run paced by the clock (`sismo rt`,
/// the twin served over UDP) counts a tick that misses its period as an overrun and
/// aborts at 1 %; a design or another paced run on the same two cores is enough to
/// cause that. Every test of a binary that paces runs takes this first, so its
/// tests run one by one while the test binaries stay as they are.
pub fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding the lock must not fail the others.
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The experiment's earthquake options: El Centro 1940, ×0.5 time, 0.5 g.
pub const EL_CENTRO: [&str; 6] = [
    "--reference",
    "elcentro",
    "--time-scale",
    "0.5",
    "--peak",
    "0.5",
];

/// `sismo design` on the embedded twin with an identification of `seconds`, saved
/// as `dir/out`.
pub fn design_on_twin(dir: &Path, seconds: &str, out: &str) {
    ok(
        &sismo(&["design", "--ident-duration", seconds, "--out", out], dir),
        "design",
    );
}

/// The random reference options of the README's accuracy tables: 0.5 g, 2–45 Hz,
/// `seconds` long.
pub fn random_reference(seconds: &str) -> [&str; 8] {
    [
        "--reference",
        "random",
        "--band",
        "2,45",
        "--peak",
        "0.5",
        "--duration",
        seconds,
    ]
}

/// The dashboard's address and token from a `dashboard: http://…/?token=…` line
/// of the child's standard output (read on a thread; the rest is drained).
pub fn dashboard_of(child: &mut Child) -> (SocketAddr, String) {
    let (tx, rx) = std::sync::mpsc::channel();
    let out = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if let Some(url) = line.strip_prefix("dashboard: ") {
                let _ = tx.send(url.to_string());
            }
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the dashboard's address is printed");
    let rest = url.strip_prefix("http://").unwrap();
    let (addr, token) = rest.split_once("/?token=").unwrap();
    assert_eq!(token.len(), 32, "{url}");
    (addr.parse().unwrap(), token.to_string())
}

/// Checks `dir/report.html` as a reader would: a header saying when, which
/// version, which command, seeds and rig; the first figure right after the first
/// table (no section between them); every figure numbered 1, 2, … with a caption
/// that says more than its title; every link and image resolving to a file in the
/// folder (or an anchor on the page); no NaN.
pub fn report_is_readable(dir: &Path) {
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    for needle in [
        "<td>date</td>",
        "<td>Sismo</td>",
        "<td>command</td>",
        "<td>seeds</td>",
        "<td>rig</td>",
    ] {
        assert!(html.contains(needle), "the header has no {needle}");
    }
    assert!(html.contains(&format!("version {}", env!("CARGO_PKG_VERSION"))));
    assert!(html.contains("<code>sismo "), "the command line is missing");
    assert!(!html.contains("NaN"));
    let table_end = html.find("</table>\n").expect("a results table");
    let table_end = html[table_end + 9..]
        .find("</table>")
        .map(|i| i + table_end + 9)
        .unwrap_or(table_end);
    let first_fig = html.find("<figure").expect("a figure");
    assert!(first_fig > table_end, "a figure before the results table");
    assert!(
        !html[table_end..first_fig].contains("<h2"),
        "a section between the results table and the first figure"
    );
    let mut n = 0;
    for part in html.split("<figure").skip(1) {
        n += 1;
        let cap = &part
            [part.find("<figcaption>").expect("a caption")..part.find("</figcaption>").unwrap()];
        assert!(
            cap.contains(&format!("<b>Figure {n}. ")),
            "figure {n} is not numbered {n}: {cap}"
        );
        let after = &cap[cap.find("</b>").unwrap() + 4..];
        assert!(
            after.trim().len() > 40,
            "figure {n} has no caption beyond its title: {cap}"
        );
    }
    assert!(n >= 1);
    for attr in ["href=\"", "src=\""] {
        for part in html.split(attr).skip(1) {
            let target = &part[..part.find('"').unwrap()];
            if let Some(anchor) = target.strip_prefix('#') {
                assert!(
                    html.contains(&format!("id=\"{anchor}\"")),
                    "no anchor {target}"
                );
            } else {
                assert!(
                    !target.contains("://"),
                    "a link leaves the folder: {target}"
                );
                assert!(dir.join(target).is_file(), "{target} does not resolve");
            }
        }
    }
}

/// A websocket client of the dashboard.
pub type Ws = tungstenite::WebSocket<TcpStream>;

/// A websocket to `/ws?token=…`, over a socket whose receive buffer is
/// `rcvbuf` bytes if given (a small one makes a stalled reader fall behind soon).
pub fn websocket(addr: SocketAddr, token: &str, rcvbuf: Option<usize>) -> Result<Ws, u16> {
    let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).unwrap();
    if let Some(n) = rcvbuf {
        sock.set_recv_buffer_size(n).unwrap();
    }
    sock.connect(&addr.into()).unwrap();
    let stream: TcpStream = sock.into();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    match tungstenite::client::client(format!("ws://{addr}/ws?token={token}"), stream) {
        Ok((ws, _)) => Ok(ws),
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
            Err(r.status().as_u16())
        }
        Err(e) => panic!("websocket handshake: {e}"),
    }
}

/// The next JSON message, or None when the connection ends.
pub fn next(ws: &mut Ws) -> Option<serde_json::Value> {
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => return Some(serde_json::from_str(&t).unwrap()),
            Ok(Message::Close(_)) | Err(_) => return None,
            Ok(_) => {}
        }
    }
}
