//! The UDP boundary: a documented datagram protocol between the controller and a
//! rig (docs/udp-protocol.md), the twin served as a rig, and the controller-side
//! `Io` backend.
//!
//! Security: with a shared [`Key`] every datagram carries an HMAC-SHA256 tag and
//! anything without a valid one is ignored and counted; without a key both sides
//! keep to loopback. Each side accepts datagrams only from its peer and session;
//! malformed, foreign, duplicate, out-of-order and replayed datagrams are ignored
//! and counted.

pub mod protocol;

use crate::io::{Io, IoFault};
use nix::poll::{PollFd, PollFlags, ppoll};
use nix::sys::time::TimeSpec;
pub use protocol::Key;
use protocol::{Datagram, DecodeError, Kind, MAX_LEN};
use sismo_core::plant::{Measurement, RigParams, Twin};
use sismo_core::signal::Gaussian;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

fn mono_ns(origin: Instant) -> u64 {
    origin.elapsed().as_nanos() as u64
}

/// Faults the twin server can inject (for tests of the controller side).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Probability of not answering a command.
    pub drop: f64,
    /// Probability of answering twice.
    pub duplicate: f64,
    /// Probability of also sending a garbage datagram.
    pub garbage: f64,
    /// Delay before each answer.
    pub delay: Duration,
    /// Exit the process after this many commands (a rig that dies).
    pub die_after: Option<u64>,
}

/// What the server saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerStats {
    /// Commands applied.
    pub commands: u64,
    /// Datagrams that failed to decode.
    pub malformed: u64,
    /// Datagrams from another address or session.
    pub foreign: u64,
    /// Commands with a sequence number not above the last one.
    pub stale: u64,
    /// Datagrams without a valid MAC on a keyed link (or with one on an unkeyed link).
    pub unauthenticated: u64,
    /// Hellos for a session this server has already served (a replay).
    pub replayed: u64,
    /// A controller opened a session (a Hello was welcomed).
    pub session: bool,
}

fn is_auth_error(e: DecodeError) -> bool {
    matches!(
        e,
        DecodeError::Unauthenticated | DecodeError::UnexpectedMac | DecodeError::Mac
    )
}

/// Refuses an unauthenticated link off this machine.
fn loopback_unless_keyed(addr: SocketAddr, key: Option<&Key>, role: &str) -> std::io::Result<()> {
    if key.is_none() && !addr.ip().is_loopback() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::PermissionDenied,
            format!(
                "{role} {addr} is not on this machine, and without a key the link is \
                 unauthenticated, so it is loopback only: make a key with `sismo key --out \
                 FILE`, copy it to both sides and give both --key-file FILE"
            ),
        ));
    }
    Ok(())
}

/// Sessions a server remembers having served, to refuse a replayed Hello.
const SERVED_MEMORY: usize = 64;

/// The twin served as a rig: one session at a time, any number one after another.
/// Remembers the sessions it served, so that a Hello replayed from an earlier
/// session is refused.
#[derive(Debug)]
pub struct TwinServer {
    params: RigParams,
    seed: u64,
    faults: Faults,
    idle: Duration,
    key: Option<Key>,
    served: [u64; SERVED_MEMORY],
    n_served: usize,
    pending: Option<(SocketAddr, u64)>,
}

impl TwinServer {
    /// A server of the twin of `params` (sensor-noise seed `seed`), no faults, no
    /// key, 10 s idle timeout.
    pub fn new(params: &RigParams, seed: u64) -> Self {
        TwinServer {
            params: params.clone(),
            seed,
            faults: Faults::default(),
            idle: Duration::from_secs(10),
            key: None,
            served: [0; SERVED_MEMORY],
            n_served: 0,
            pending: None,
        }
    }

    /// Injects these faults.
    pub fn faults(mut self, faults: Faults) -> Self {
        self.faults = faults;
        self
    }

    /// Ends a session after `idle` without a datagram of it (and the wait for one
    /// after `idle` without a Hello).
    pub fn idle(mut self, idle: Duration) -> Self {
        self.idle = idle;
        self
    }

    /// Authenticates every datagram with `key`.
    pub fn key(mut self, key: Option<Key>) -> Self {
        self.key = key;
        self
    }

    fn was_served(&self, session: u64) -> bool {
        self.served[..self.n_served.min(SERVED_MEMORY)].contains(&session)
    }

    fn remember(&mut self, session: u64) {
        if !self.was_served(session) {
            self.served[self.n_served % SERVED_MEMORY] = session;
            self.n_served += 1;
        }
    }

    /// Serves one session on `sock`: Hello → Welcome, then one Sensors answer per
    /// Command (the twin, at rest when the session opens, steps once per new
    /// command), until Bye, or the idle time without a datagram of the session.
    ///
    /// Who holds the twin: a session that has applied no Command yet yields to a
    /// newer Hello (an early Hello from another socket cannot hold the twin); once a
    /// Command is applied the session is locked to its address and id, until it has
    /// been silent for [`TAKEOVER_SILENCE`] — a controller that died without Bye —
    /// when a new session's Hello ends it and opens the next one at once. A Hello
    /// for a session served before (the last 64) is a replay and is refused.
    pub fn serve(&mut self, sock: &UdpSocket) -> std::io::Result<ServerStats> {
        loopback_unless_keyed(
            sock.local_addr()?,
            self.key.as_ref(),
            "the listening address",
        )?;
        let key = self.key.clone();
        let key = key.as_ref();
        let faults = self.faults;
        let mut st = ServerStats::default();
        let mut twin =
            Twin::new(&self.params, self.seed).map_err(|e| std::io::Error::other(e.to_string()))?;
        let mut dice = Gaussian::new(self.seed ^ 0x5eed);
        let mut coin = move |p: f64| p > 0.0 && dice.uniform() <= p;
        let origin = Instant::now();
        let mut last_seq = 0u64;
        let mut rx = [0u8; 2048];
        let mut tx = [0u8; MAX_LEN];
        let fs = self.params.simulation.sample_rate_hz;
        let welcome = |tx: &mut [u8; MAX_LEN], to: SocketAddr, session: u64| {
            let n = Datagram::new(Kind::Welcome, session, 0, mono_ns(origin), 0, &[fs, 1.0])
                .encode(tx, key);
            sock.send_to(&tx[..n], to)
        };
        // A Hello that ended the previous session opens this one.
        let mut peer: Option<(SocketAddr, u64)> = self.pending.take();
        if let Some((a, s)) = peer {
            st.session = true;
            welcome(&mut tx, a, s)?;
        }
        // The session's (or, before one, any Hello's) last sign of life.
        let mut heard = Instant::now();
        loop {
            let left = self.idle.saturating_sub(heard.elapsed());
            if left.is_zero() {
                break;
            }
            sock.set_read_timeout(Some(left))?;
            let (len, src) = match sock.recv_from(&mut rx) {
                Ok(v) => v,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    break;
                }
                Err(e) => return Err(e),
            };
            let d = match Datagram::decode(&rx[..len], key) {
                Ok(d) => d,
                Err(e) if is_auth_error(e) => {
                    st.unauthenticated += 1;
                    continue;
                }
                Err(_) => {
                    st.malformed += 1;
                    continue;
                }
            };
            let ours = peer.is_some_and(|(a, s)| a == src && s == d.session);
            match (d.kind, peer) {
                (Kind::Hello, _) if ours => {
                    heard = Instant::now();
                    welcome(&mut tx, src, d.session)?;
                }
                (Kind::Hello, _) if self.was_served(d.session) => st.replayed += 1,
                // A new session, or a newer Hello before any Command was applied.
                (Kind::Hello, _) if st.commands == 0 => {
                    if peer.is_some() {
                        // The earlier Hello never started its session.
                        st.foreign += 1;
                    }
                    peer = Some((src, d.session));
                    st.session = true;
                    heard = Instant::now();
                    welcome(&mut tx, src, d.session)?;
                }
                // A controller that went silent without Bye, replaced by a new one.
                (Kind::Hello, Some((_, s))) if heard.elapsed() >= TAKEOVER_SILENCE => {
                    self.remember(s);
                    self.pending = Some((src, d.session));
                    return Ok(st);
                }
                (_, Some(_)) if !ours => st.foreign += 1,
                (_, None) => st.foreign += 1,
                (Kind::Command, Some((a, s))) => {
                    heard = Instant::now();
                    if d.seq <= last_seq || d.n < 1 {
                        st.stale += 1;
                        continue;
                    }
                    last_seq = d.seq;
                    let m = twin.step(d.values[0]);
                    st.commands += 1;
                    if faults.die_after.is_some_and(|n| st.commands >= n) {
                        // A rig that dies mid-run: no goodbye.
                        std::process::exit(3);
                    }
                    if coin(faults.drop) {
                        continue;
                    }
                    if !faults.delay.is_zero() {
                        std::thread::sleep(faults.delay);
                    }
                    let vals = [
                        m.accel,
                        m.disp,
                        m.table_accel,
                        m.table_disp,
                        m.table_vel,
                        m.pa,
                        m.pb,
                        m.spool,
                    ];
                    let n = Datagram::new(Kind::Sensors, s, d.seq, mono_ns(origin), d.seq, &vals)
                        .encode(&mut tx, key);
                    sock.send_to(&tx[..n], a)?;
                    if coin(faults.duplicate) {
                        sock.send_to(&tx[..n], a)?;
                    }
                    if coin(faults.garbage) {
                        let mut g = tx;
                        g[10] ^= 0xff;
                        sock.send_to(&g[..n], a)?;
                    }
                }
                (Kind::Bye, Some((_, s))) => {
                    self.remember(s);
                    return Ok(st);
                }
                _ => st.malformed += 1,
            }
        }
        if let Some((_, s)) = peer {
            self.remember(s);
        }
        Ok(st)
    }
}

/// How long a session that has applied commands must have been silent before a
/// new controller's Hello replaces it (a controller that died without Bye).
pub const TAKEOVER_SILENCE: Duration = Duration::from_millis(500);

/// The sliding window of the loss-rate rule, ticks (about 1 s at 1 kHz).
pub const LOSS_WINDOW: u32 = 1024;

/// Which of the last [`LOSS_WINDOW`] ticks lost their answer, allocation-free.
#[derive(Debug, Clone, Copy, Default)]
struct LossWindow {
    bits: [u64; (LOSS_WINDOW / 64) as usize],
    pos: u32,
    count: u32,
}

impl LossWindow {
    /// Records one tick (lost or not); returns the losses in the window.
    #[inline]
    fn push(&mut self, lost: bool) -> u32 {
        let (w, b) = ((self.pos / 64) as usize, self.pos % 64);
        let old = (self.bits[w] >> b) & 1 == 1;
        if old {
            self.count -= 1;
        }
        if lost {
            self.bits[w] |= 1 << b;
            self.count += 1;
        } else {
            self.bits[w] &= !(1 << b);
        }
        self.pos = (self.pos + 1) % LOSS_WINDOW;
        self.count
    }
}

/// Link quality the controller side tolerates before it aborts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkBudget {
    /// Wait for each answer.
    pub timeout: Duration,
    /// Consecutive lost answers that abort the run (more than this many).
    pub max_consecutive_lost: u64,
    /// Answers lost within the last [`LOSS_WINDOW`] ticks that abort the run (more
    /// than this many). A lost answer within the budget is bridged: the tick holds the
    /// last sensors, and the loss is counted.
    pub max_lost_in_window: u32,
    /// Fraction of duplicate, malformed, foreign or unauthenticated datagrams (after
    /// 200 ticks) that aborts the run. A late answer is not among them: its tick was
    /// already lost and counted against the loss rules above.
    pub max_bad_fraction: f64,
}

impl Default for LinkBudget {
    fn default() -> Self {
        LinkBudget {
            timeout: Duration::from_millis(5),
            max_consecutive_lost: 3,
            max_lost_in_window: 20,
            max_bad_fraction: 0.005,
        }
    }
}

/// What the link looked like from the controller side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Commands sent.
    pub sent: u64,
    /// Answers received in time.
    pub received: u64,
    /// Answers that never came in time.
    pub lost: u64,
    /// Answers to earlier commands whose tick had been lost (they came after the
    /// timeout). The loss rules already counted that tick; these only say why.
    pub late: u64,
    /// Second answers to a command already answered (the link duplicated them).
    pub duplicate: u64,
    /// Datagrams that failed to decode.
    pub malformed: u64,
    /// Datagrams from another address or session.
    pub foreign: u64,
    /// Datagrams without a valid MAC on a keyed link.
    pub unauthenticated: u64,
}

/// The controller side of the UDP boundary.
#[derive(Debug)]
pub struct UdpIo {
    sock: UdpSocket,
    peer: SocketAddr,
    session: u64,
    seq: u64,
    origin: Instant,
    budget: LinkBudget,
    consecutive: u64,
    window: LossWindow,
    /// Which of the last 64 commands have had an answer: bit `i` is command
    /// `seq - i` (tells a late answer from a duplicate).
    answered: u64,
    last: Measurement,
    fs: f64,
    /// The rig said in its Welcome that it is a twin.
    twin: bool,
    key: Option<Key>,
    /// Link statistics.
    pub stats: LinkStats,
}

impl UdpIo {
    /// True when the rig said in its Welcome that it is a digital twin (`sismo
    /// twin --listen`): it steps once per command, so a late tick harms nothing.
    pub fn is_twin(&self) -> bool {
        self.twin
    }

    /// Binds a local socket, opens a session with the rig at `peer` (Hello → Welcome,
    /// five tries) and checks that the rig runs at `fs` (`None`: take the rig's rate,
    /// see [`Io::fs`]). With a `key` every datagram is authenticated both ways;
    /// without one the rig must be on this machine (loopback). `session` must be
    /// fresh for every run (a rig refuses a Hello it has served before).
    pub fn connect(
        peer: SocketAddr,
        session: u64,
        fs: Option<f64>,
        budget: LinkBudget,
        key: Option<Key>,
    ) -> std::io::Result<Self> {
        loopback_unless_keyed(peer, key.as_ref(), "the rig at")?;
        // On the rig's own interface (loopback for a rig on this machine), and
        // connected to it: the kernel then delivers datagrams from the rig's address
        // only, so a stray sender on the network never reaches the loop or spends its
        // link budget.
        let local: SocketAddr = match peer {
            SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0",
            SocketAddr::V4(_) => "0.0.0.0:0",
            SocketAddr::V6(a) if a.ip().is_loopback() => "[::1]:0",
            SocketAddr::V6(_) => "[::]:0",
        }
        .parse()
        .map_err(std::io::Error::other)?;
        let sock = UdpSocket::bind(local)?;
        sock.connect(peer)?;
        sock.set_read_timeout(Some(Duration::from_millis(200)))?;
        let origin = Instant::now();
        let mut tx = [0u8; MAX_LEN];
        let mut rx = [0u8; 2048];
        for _ in 0..5 {
            let n = Datagram::new(Kind::Hello, session, 0, mono_ns(origin), 0, &[])
                .encode(&mut tx, key.as_ref());
            sock.send_to(&tx[..n], peer)?;
            if let Ok((len, src)) = sock.recv_from(&mut rx) {
                if src != peer {
                    continue;
                }
                let got = Datagram::decode(&rx[..len], key.as_ref());
                if let Err(e) = got
                    && is_auth_error(e)
                {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::PermissionDenied,
                        format!(
                            "the rig at {peer} answered, but {}: give both sides the same \
                             --key-file (or neither, on loopback)",
                            match e {
                                DecodeError::Unauthenticated =>
                                    "without a MAC while this side has a key",
                                DecodeError::UnexpectedMac =>
                                    "with a MAC while this side has no key",
                                _ => "under another key",
                            }
                        ),
                    ));
                }
                if let Ok(d) = got
                    && d.kind == Kind::Welcome
                    && d.session == session
                {
                    let rig_fs = if d.n >= 1 { d.values[0] } else { f64::NAN };
                    // A second value of 1 says the rig is a twin (`sismo twin`).
                    let twin = d.n >= 2 && d.values[1] == 1.0;
                    if !(rig_fs.is_finite() && rig_fs > 0.0) {
                        return Err(std::io::Error::other(format!(
                            "the rig at {peer} announced no valid sample rate ({rig_fs})"
                        )));
                    }
                    if let Some(fs) = fs
                        && (rig_fs - fs).abs() > 1e-6 * fs
                    {
                        return Err(std::io::Error::other(format!(
                            "the rig at {peer} runs at {rig_fs} Hz but the controller at {fs} Hz"
                        )));
                    }
                    // From here on the loop waits with ppoll (nanosecond timeouts);
                    // a socket's own read timeout is rounded up to the kernel's
                    // tick (4 ms at HZ=250), which would let a 5 ms timeout pass
                    // answers 8 ms late.
                    sock.set_nonblocking(true)?;
                    return Ok(UdpIo {
                        sock,
                        peer,
                        session,
                        seq: 0,
                        origin,
                        budget,
                        consecutive: 0,
                        window: LossWindow::default(),
                        answered: 0,
                        last: Measurement::default(),
                        fs: rig_fs,
                        twin,
                        key,
                        stats: LinkStats::default(),
                    });
                }
            }
        }
        Err(std::io::Error::new(
            std::io::ErrorKind::TimedOut,
            match key {
                None => {
                    format!("no rig answered at {peer} (is `sismo twin --listen {peer}` running?)")
                }
                Some(k) => format!(
                    "no rig answered at {peer} (is it running, and does it hold the same key? \
                     this side's key id is {:08x}; a rig ignores a Hello under another key)",
                    k.id()
                ),
            },
        ))
    }

    /// Whether the link is authenticated (a shared key).
    pub fn keyed(&self) -> bool {
        self.key.is_some()
    }

    /// The controller's own address (the rig's interface, an ephemeral port).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.sock.local_addr()
    }

    /// Ends the session (best effort).
    pub fn bye(&mut self) {
        let mut tx = [0u8; MAX_LEN];
        let n = Datagram::new(
            Kind::Bye,
            self.session,
            self.seq + 1,
            mono_ns(self.origin),
            0,
            &[],
        )
        .encode(&mut tx, self.key.as_ref());
        let _ = self.sock.send_to(&tx[..n], self.peer);
    }
}

impl Io for UdpIo {
    fn lost(&self) -> u64 {
        self.stats.lost
    }
    fn exchange(&mut self, command: f64) -> Result<Measurement, IoFault> {
        self.seq += 1;
        self.answered <<= 1;
        let mut tx = [0u8; MAX_LEN];
        let n = Datagram::new(
            Kind::Command,
            self.session,
            self.seq,
            mono_ns(self.origin),
            0,
            &[command],
        )
        .encode(&mut tx, self.key.as_ref());
        if self.sock.send_to(&tx[..n], self.peer).is_err() {
            return Err(IoFault::Disconnected);
        }
        self.stats.sent += 1;
        let deadline = Instant::now() + self.budget.timeout;
        let mut rx = [0u8; 2048];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            // Wait for a datagram until the deadline, to the nanosecond (within the
            // timer slack: 50 µs by default, 1 ns under --wait hybrid).
            let mut fds = [PollFd::new(self.sock.as_fd(), PollFlags::POLLIN)];
            match ppoll(&mut fds, Some(TimeSpec::from_duration(left)), None) {
                Ok(0) => break,
                Ok(_) => {}
                Err(nix::errno::Errno::EINTR) => continue,
                Err(_) => return Err(IoFault::Disconnected),
            }
            match self.sock.recv_from(&mut rx) {
                Ok((len, src)) => {
                    if src != self.peer {
                        self.stats.foreign += 1;
                        continue;
                    }
                    match Datagram::decode(&rx[..len], self.key.as_ref()) {
                        Err(e) if is_auth_error(e) => self.stats.unauthenticated += 1,
                        Err(_) => self.stats.malformed += 1,
                        Ok(d) if d.session != self.session => self.stats.foreign += 1,
                        Ok(d) if d.kind == Kind::Sensors && d.echo == self.seq && d.n >= 2 => {
                            self.stats.received += 1;
                            self.answered |= 1;
                            self.consecutive = 0;
                            self.window.push(false);
                            let st = self.stats;
                            let bad = st.duplicate + st.malformed + st.foreign + st.unauthenticated;
                            if st.sent >= 200
                                && bad as f64 / st.sent as f64 > self.budget.max_bad_fraction
                            {
                                let (class, count) = [
                                    ("duplicate", st.duplicate),
                                    ("malformed", st.malformed),
                                    ("foreign", st.foreign),
                                    ("unauthenticated", st.unauthenticated),
                                ]
                                .into_iter()
                                .max_by_key(|c| c.1)
                                .unwrap_or(("bad", bad));
                                return Err(IoFault::LinkQuality {
                                    class,
                                    count,
                                    sent: st.sent,
                                });
                            }
                            // The true platform motion only where the rig sends it.
                            let opt = |i: usize| if d.n > i { d.values[i] } else { f64::NAN };
                            self.last = Measurement {
                                accel: d.values[0],
                                disp: d.values[1],
                                table_accel: opt(2),
                                table_disp: opt(3),
                                table_vel: opt(4),
                                rod_accel: f64::NAN,
                                pa: opt(5),
                                pb: opt(6),
                                spool: opt(7),
                                applied_command: f64::NAN,
                            };
                            return Ok(self.last);
                        }
                        Ok(d) if d.kind == Kind::Sensors && d.echo < self.seq => {
                            let age = self.seq - d.echo;
                            let bit = if age < 64 { 1u64 << age } else { 0 };
                            if self.answered & bit != 0 {
                                self.stats.duplicate += 1;
                            } else {
                                // The first answer to a command that timed out. (One
                                // 64 commands old or more is counted here too,
                                // duplicate or not: the mask reaches no further.)
                                self.stats.late += 1;
                                self.answered |= bit;
                            }
                        }
                        Ok(d) if d.kind == Kind::Bye => return Err(IoFault::Disconnected),
                        Ok(_) => self.stats.malformed += 1,
                    }
                }
                // Readable but nothing to read (a datagram the kernel dropped on a
                // bad checksum): wait on.
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
                Err(_) => return Err(IoFault::Disconnected),
            }
        }
        self.stats.lost += 1;
        self.consecutive += 1;
        let in_window = self.window.push(true);
        if self.consecutive > self.budget.max_consecutive_lost {
            return Err(IoFault::Timeout {
                consecutive: self.consecutive.min(u32::MAX as u64) as u32,
                allowed: self.budget.max_consecutive_lost.min(u32::MAX as u64) as u32,
            });
        }
        if in_window > self.budget.max_lost_in_window {
            return Err(IoFault::LossRate {
                lost: in_window,
                window: LOSS_WINDOW,
                allowed: self.budget.max_lost_in_window,
            });
        }
        // Within budget: the lost answer is bridged, holding the last sensors.
        Ok(self.last)
    }

    fn name(&self) -> &'static str {
        "udp"
    }
    fn fs(&self) -> f64 {
        self.fs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loss_window_counts_the_last_1024_ticks_only() {
        let mut w = LossWindow::default();
        for _ in 0..10 {
            w.push(true);
        }
        assert_eq!(w.push(false), 10);
        for _ in 0..(LOSS_WINDOW - 11) {
            w.push(false);
        }
        // The first loss leaves the window on the next tick.
        assert_eq!(w.count, 10);
        assert_eq!(w.push(false), 9);
        for _ in 0..3000 {
            w.push(true);
        }
        assert_eq!(w.count, LOSS_WINDOW);
    }
}
