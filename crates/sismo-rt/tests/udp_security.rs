//! The twin server accepts only its session's peer; everything else is counted and
//! ignored, and the controller side ignores datagrams from anyone but its rig.

use sismo_core::plant::RigParams;
use sismo_rt::io::Io;
use sismo_rt::udp::protocol::{Datagram, Kind, MAX_LEN};
use sismo_rt::udp::{Faults, Key, LinkBudget, ServerStats, TwinServer, UdpIo};
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

/// The tests here time their links to the millisecond (a 5 ms answer timeout)
/// while some spray a port as fast as they can: on two cores, side by side, they
/// made each other's answers late. One at a time.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding the lock must not fail the others.
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Serves `sessions` sessions of `server` on a fresh loopback port, in a thread;
/// returns the address and the thread, which gives each session's statistics.
fn serving(
    mut server: TwinServer,
    sessions: usize,
) -> (SocketAddr, std::thread::JoinHandle<Vec<ServerStats>>) {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        (0..sessions)
            .map(|_| server.serve(&sock).unwrap())
            .collect()
    });
    (addr, handle)
}

#[test]
fn foreign_and_malformed_datagrams_are_ignored_and_counted() {
    let _one = one_at_a_time();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7).idle(Duration::from_millis(500)),
        1,
    );
    let mut io = UdpIo::connect(addr, 42, Some(1000.0), LinkBudget::default(), None).unwrap();
    // sismo twin says in its Welcome that it is a twin.
    assert!(io.is_twin());
    for _ in 0..50 {
        io.exchange(0.01).unwrap();
    }
    // An intruder: another socket, another session, plus plain garbage.
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut buf = [0u8; MAX_LEN];
    let n = Datagram::new(Kind::Command, 99, 1000, 0, 0, &[1.0]).encode(&mut buf, None);
    intruder.send_to(&buf[..n], addr).unwrap();
    let n = Datagram::new(Kind::Command, 42, 1000, 0, 0, &[1.0]).encode(&mut buf, None);
    intruder.send_to(&buf[..n], addr).unwrap();
    intruder.send_to(b"not a sismo datagram", addr).unwrap();
    // The session goes on untouched: the next command is still number 51.
    for _ in 0..50 {
        io.exchange(0.01).unwrap();
    }
    io.bye();
    let st = handle.join().unwrap()[0];
    assert_eq!(
        st.commands, 100,
        "the intruder's commands were applied: {st:?}"
    );
    assert_eq!(st.foreign, 2);
    assert_eq!(st.malformed, 1);
    assert_eq!(io.stats.lost, 0);
}

#[test]
fn a_rig_at_another_sample_rate_is_refused() {
    let _one = one_at_a_time();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7).idle(Duration::from_millis(300)),
        1,
    );
    let err = UdpIo::connect(addr, 1, Some(5000.0), LinkBudget::default(), None).unwrap_err();
    assert!(err.to_string().contains("1000 Hz"), "{err}");
    let _ = handle.join();
}

#[test]
fn strays_sent_to_the_controller_never_reach_its_loop() {
    let _one = one_at_a_time();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7).idle(Duration::from_millis(500)),
        1,
    );
    let mut io = UdpIo::connect(addr, 42, Some(1000.0), LinkBudget::default(), None).unwrap();
    let me = io.local_addr().unwrap();
    assert!(me.ip().is_loopback(), "bound to {me} for a rig on loopback");
    let stray = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut buf = [0u8; MAX_LEN];
    for k in 0..300u64 {
        // Garbage, and well-formed sensor datagrams of the right session and echo
        // from another socket, before every exchange.
        stray.send_to(b"not a sismo datagram", me).unwrap();
        let n =
            Datagram::new(Kind::Sensors, 42, k + 1, 0, k + 1, &[9.0, 9.0]).encode(&mut buf, None);
        stray.send_to(&buf[..n], me).unwrap();
        let m = io.exchange(0.0).unwrap();
        assert!(m.accel.abs() < 1.0, "a stray's sensors were taken: {m:?}");
    }
    io.bye();
    handle.join().unwrap();
    assert_eq!(io.stats.received, 300);
    assert_eq!(io.stats.lost, 0);
    assert_eq!(io.stats.foreign + io.stats.malformed, 0, "{:?}", io.stats);
}

fn lab_key() -> Key {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(37).wrapping_add(11);
    }
    Key::new(&k)
}

/// Another local socket sends a Hello before the controller's and sprays the
/// controller's port all through the run; the run still completes. With keys the
/// intruder's Hello is refused outright (no MAC), and so are its commands.
#[test]
fn an_early_hello_and_a_spray_do_not_stop_a_run() {
    let _one = one_at_a_time();
    for key in [None, Some(lab_key())] {
        let keyed = key.is_some();
        let (addr, handle) = serving(
            TwinServer::new(&RigParams::default(), 7)
                .idle(Duration::from_millis(500))
                .key(key.clone()),
            1,
        );
        let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut buf = [0u8; MAX_LEN];
        // The intruder has no key: its datagrams are unkeyed.
        let n = Datagram::new(Kind::Hello, 666, 0, 0, 0, &[]).encode(&mut buf, None);
        intruder.send_to(&buf[..n], addr).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let mut io = UdpIo::connect(addr, 42, Some(1000.0), LinkBudget::default(), key).unwrap();
        let me = io.local_addr().unwrap();
        for k in 0..500u64 {
            // The controller's port, the rig's port, garbage and well-formed
            // commands of either session.
            let n = Datagram::new(Kind::Sensors, 42, k + 1, 0, k + 1, &[9.0, 9.0])
                .encode(&mut buf, None);
            intruder.send_to(&buf[..n], me).unwrap();
            let n =
                Datagram::new(Kind::Command, 42, 10_000 + k, 0, 0, &[1.0]).encode(&mut buf, None);
            intruder.send_to(&buf[..n], addr).unwrap();
            intruder.send_to(b"spray", addr).unwrap();
            let m = io.exchange(0.0).unwrap();
            assert!(
                m.accel.abs() < 1.0,
                "keyed {keyed}: a stray's sensors were taken"
            );
        }
        io.bye();
        let st = handle.join().unwrap()[0];
        assert_eq!(st.commands, 500, "keyed {keyed}: {st:?}");
        assert_eq!(io.stats.received, 500, "keyed {keyed}: {:?}", io.stats);
        assert_eq!(io.stats.lost, 0);
        if keyed {
            // The Hello and every command carried no MAC.
            assert_eq!(st.unauthenticated, 1 + 500, "{st:?}");
            assert_eq!(st.foreign, 0, "{st:?}");
        } else {
            // The early Hello held the twin only until the controller's Hello; the
            // commands, from another address, are foreign.
            assert_eq!(st.foreign, 1 + 500, "{st:?}");
        }
    }
}

/// A Hello captured from an earlier session and replayed is refused; a new
/// session under the same key is served.
#[test]
fn a_replayed_hello_is_refused() {
    let _one = one_at_a_time();
    let key = lab_key();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7)
            .idle(Duration::from_millis(400))
            .key(Some(key.clone())),
        2,
    );
    let mut io = UdpIo::connect(
        addr,
        1234,
        Some(1000.0),
        LinkBudget::default(),
        Some(key.clone()),
    )
    .unwrap();
    for _ in 0..10 {
        io.exchange(0.0).unwrap();
    }
    io.bye();
    std::thread::sleep(Duration::from_millis(50));
    // What an eavesdropper recorded: the first session's Hello, MAC and all.
    let replayer = UdpSocket::bind("127.0.0.1:0").unwrap();
    replayer
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buf = [0u8; MAX_LEN];
    let n = Datagram::new(Kind::Hello, 1234, 0, 5, 0, &[]).encode(&mut buf, Some(&key));
    replayer.send_to(&buf[..n], addr).unwrap();
    let mut rx = [0u8; 2048];
    assert!(
        replayer.recv_from(&mut rx).is_err(),
        "the replayed Hello was welcomed"
    );
    // A fresh session is served.
    let mut io =
        UdpIo::connect(addr, 5678, Some(1000.0), LinkBudget::default(), Some(key)).unwrap();
    for _ in 0..10 {
        io.exchange(0.0).unwrap();
    }
    io.bye();
    let [first, second] = handle.join().unwrap()[..] else {
        panic!("two sessions")
    };
    assert_eq!(first.commands, 10);
    assert_eq!(second.replayed, 1, "{second:?}");
    assert_eq!(second.commands, 10, "{second:?}");
}

#[test]
fn mismatched_keys_and_unkeyed_links_off_loopback_are_refused() {
    let _one = one_at_a_time();
    // Another key: the rig ignores the Hello, and the controller says why it may be.
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7)
            .idle(Duration::from_millis(1500))
            .key(Some(lab_key())),
        1,
    );
    let other = Key::new(&[0x42; 32]);
    let err = UdpIo::connect(addr, 9, Some(1000.0), LinkBudget::default(), Some(other))
        .unwrap_err()
        .to_string();
    assert!(err.contains("same key"), "{err}");
    let st = handle.join().unwrap()[0];
    assert_eq!(st.unauthenticated, 5, "five Hellos tried: {st:?}");
    assert!(!st.session);

    // A keyed rig answering an unkeyed controller's Hello never happens (it drops
    // it); an unkeyed rig answering a keyed controller is named.
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        let mut rx = [0u8; 2048];
        let (_, src) = server.recv_from(&mut rx).unwrap();
        let mut tx = [0u8; MAX_LEN];
        let n = Datagram::new(Kind::Welcome, 9, 0, 0, 0, &[1000.0]).encode(&mut tx, None);
        server.send_to(&tx[..n], src).unwrap();
    });
    let err = UdpIo::connect(
        addr,
        9,
        Some(1000.0),
        LinkBudget::default(),
        Some(lab_key()),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("without a MAC"), "{err}");
    handle.join().unwrap();

    // Off this machine without a key: refused before anything is sent.
    let err = UdpIo::connect(
        "192.0.2.1:47000".parse().unwrap(),
        9,
        Some(1000.0),
        LinkBudget::default(),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("loopback only") && err.contains("sismo key"),
        "{err}"
    );
    let wide = UdpSocket::bind("0.0.0.0:0").unwrap();
    let err = TwinServer::new(&RigParams::default(), 7)
        .serve(&wide)
        .unwrap_err()
        .to_string();
    assert!(err.contains("loopback only"), "{err}");
}

/// A controller that dies without Bye: a new controller's Hello takes the twin
/// over once the old session has been silent for half a second, and the new session
/// starts from the table at rest.
#[test]
fn a_restarted_controller_takes_over_a_silent_session() {
    let _one = one_at_a_time();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7).idle(Duration::from_secs(5)),
        2,
    );
    let mut dead = UdpIo::connect(addr, 1, Some(1000.0), LinkBudget::default(), None).unwrap();
    for _ in 0..200 {
        dead.exchange(0.3).unwrap();
    }
    drop(dead); // no Bye
    let t0 = std::time::Instant::now();
    let mut io = UdpIo::connect(addr, 2, Some(1000.0), LinkBudget::default(), None).unwrap();
    let waited = t0.elapsed();
    assert!(
        waited >= Duration::from_millis(400) && waited < Duration::from_millis(1100),
        "took over after {waited:?}"
    );
    let m = io.exchange(0.0).unwrap();
    assert!(
        m.disp.abs() < 1e-4,
        "the new session did not start at rest: {m:?}"
    );
    io.bye();
    let [old, new] = handle.join().unwrap()[..] else {
        panic!("two sessions")
    };
    assert_eq!(old.commands, 200);
    assert_eq!(new.commands, 1);
}

/// The timeout is enforced: an answer 6 ms late against a 5 ms timeout is lost
/// (bridged with the last sensors, counted), and the fourth in a row aborts naming
/// the consecutive rule; 2 ms late against the same timeout is on time (nearly
/// always: the machine's own stalls aside).
#[test]
fn answers_later_than_the_timeout_are_lost() {
    let _one = one_at_a_time();
    use sismo_rt::io::IoFault;
    for (delay_ms, lost) in [(6u64, true), (2, false)] {
        let (addr, handle) = serving(
            TwinServer::new(&RigParams::default(), 7)
                .faults(Faults {
                    delay: Duration::from_millis(delay_ms),
                    ..Faults::default()
                })
                .idle(Duration::from_millis(300)),
            1,
        );
        let budget = LinkBudget {
            timeout: Duration::from_millis(5),
            // On time, the run goes on whatever a stall of the machine loses.
            max_consecutive_lost: if lost { 3 } else { 20 },
            ..LinkBudget::default()
        };
        let mut io = UdpIo::connect(addr, 77, Some(1000.0), budget, None).unwrap();
        if lost {
            for n in 1..=3 {
                io.exchange(0.0).unwrap();
                assert_eq!(io.stats.lost, n);
            }
            let e = io.exchange(0.0).unwrap_err();
            assert_eq!(
                e,
                IoFault::Timeout {
                    consecutive: 4,
                    allowed: 3
                }
            );
            assert!(e.to_string().contains("4 consecutive answers lost"), "{e}");
        } else {
            for _ in 0..20 {
                io.exchange(0.0).unwrap();
            }
            // A timeout cut short (a rounding of the wait down to a coarser clock)
            // would lose every answer; a stall of two shared cores may lose a few
            // (3 of 20 seen once with the other tests of this binary running).
            assert!(io.stats.lost <= 5, "{:?}", io.stats);
        }
        io.bye();
        handle.join().unwrap();
    }
}

/// A session whose controller went silent ends after the idle time even while
/// another socket keeps spraying the port: only the session's own datagrams keep
/// it alive.
#[test]
fn a_spray_does_not_keep_a_silent_session_alive() {
    let _one = one_at_a_time();
    let (addr, handle) = serving(
        TwinServer::new(&RigParams::default(), 7).idle(Duration::from_millis(300)),
        1,
    );
    let mut io = UdpIo::connect(addr, 5, Some(1000.0), LinkBudget::default(), None).unwrap();
    for _ in 0..10 {
        io.exchange(0.0).unwrap();
    }
    let t0 = std::time::Instant::now();
    let sprayer = UdpSocket::bind("127.0.0.1:0").unwrap();
    while !handle.is_finished() && t0.elapsed() < Duration::from_secs(3) {
        sprayer.send_to(b"spray", addr).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    let ended = t0.elapsed();
    assert!(handle.is_finished(), "the session outlived 3 s of spray");
    assert!(ended < Duration::from_millis(800), "ended after {ended:?}");
    let st = handle.join().unwrap()[0];
    assert_eq!(st.commands, 10);
    assert!(st.malformed > 10, "{st:?}");
}

/// A rig (here a hand-made one) whose answers carry no MAC on a keyed link: the
/// controller ignores them, counts them as unauthenticated and loses the tick.
#[test]
fn the_controller_counts_unauthenticated_answers() {
    let _one = one_at_a_time();
    let key = lab_key();
    let rig = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = rig.local_addr().unwrap();
    let k2 = key.clone();
    let handle = std::thread::spawn(move || {
        let mut rx = [0u8; 2048];
        let mut tx = [0u8; MAX_LEN];
        // Welcome under the key, then one unkeyed and one keyed answer to Command 1.
        let (len, src) = rig.recv_from(&mut rx).unwrap();
        let hello = Datagram::decode(&rx[..len], Some(&k2)).unwrap();
        let n = Datagram::new(Kind::Welcome, hello.session, 0, 0, 0, &[1000.0])
            .encode(&mut tx, Some(&k2));
        rig.send_to(&tx[..n], src).unwrap();
        for keyed in [false, true] {
            let (len, _) = rig.recv_from(&mut rx).unwrap();
            let c = Datagram::decode(&rx[..len], Some(&k2)).unwrap();
            let n = Datagram::new(Kind::Sensors, c.session, c.seq, 0, c.seq, &[0.5, 0.001])
                .encode(&mut tx, if keyed { Some(&k2) } else { None });
            rig.send_to(&tx[..n], src).unwrap();
        }
    });
    let mut io = UdpIo::connect(addr, 9, Some(1000.0), LinkBudget::default(), Some(key)).unwrap();
    // A rig whose Welcome carries only its rate is a rig, not a twin.
    assert!(!io.is_twin());
    // Command 1: only an unkeyed answer, which is not taken: lost, bridged.
    let m = io.exchange(0.0).unwrap();
    assert_eq!(m.accel, 0.0, "an unauthenticated answer was taken");
    assert_eq!((io.stats.unauthenticated, io.stats.lost), (1, 1));
    // Command 2: the keyed answer is.
    let m = io.exchange(0.0).unwrap();
    assert_eq!(m.accel, 0.5);
    assert_eq!(io.stats.received, 1);
    handle.join().unwrap();
}

/// How a hand-made rig answers one command.
#[derive(Clone, Copy, PartialEq)]
enum Answer {
    /// At once.
    OnTime,
    /// Only when the next command has come (after the controller's wait timed out).
    Late,
    /// At once, and the same answer again.
    Twice,
}

/// A hand-made rig on a fresh loopback port that answers command `n` as `how(n)`
/// until the controller's Bye; the answers carry the command's seq as acceleration.
fn scripted_rig(
    how: impl Fn(u64) -> Answer + Send + 'static,
) -> (SocketAddr, std::thread::JoinHandle<()>) {
    let rig = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = rig.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        let mut rx = [0u8; 2048];
        let mut tx = [0u8; MAX_LEN];
        let (len, src) = rig.recv_from(&mut rx).unwrap();
        let hello = Datagram::decode(&rx[..len], None).unwrap();
        let n =
            Datagram::new(Kind::Welcome, hello.session, 0, 0, 0, &[1000.0]).encode(&mut tx, None);
        rig.send_to(&tx[..n], src).unwrap();
        let mut held: Option<u64> = None;
        loop {
            let (len, _) = rig.recv_from(&mut rx).unwrap();
            let c = Datagram::decode(&rx[..len], None).unwrap();
            if c.kind == Kind::Bye {
                return;
            }
            let answer = |seq: u64, tx: &mut [u8; MAX_LEN]| {
                let n = Datagram::new(Kind::Sensors, c.session, seq, 0, seq, &[seq as f64, 0.0])
                    .encode(tx, None);
                rig.send_to(&tx[..n], src).unwrap();
            };
            if let Some(seq) = held.take() {
                answer(seq, &mut tx);
            }
            match how(c.seq) {
                Answer::OnTime => answer(c.seq, &mut tx),
                Answer::Late => held = Some(c.seq),
                Answer::Twice => {
                    answer(c.seq, &mut tx);
                    answer(c.seq, &mut tx);
                }
            }
        }
    });
    (addr, handle)
}

/// An answer that comes after its tick timed out is late: the tick was lost (and
/// bridged), and the late answer is counted as such, not as a bad datagram. A second
/// answer to a command already answered is a duplicate.
#[test]
fn late_answers_and_duplicates_are_told_apart() {
    let _one = one_at_a_time();
    let (addr, handle) = scripted_rig(|n| match n {
        1 => Answer::Late,
        3 => Answer::Twice,
        _ => Answer::OnTime,
    });
    let mut io = UdpIo::connect(addr, 21, Some(1000.0), LinkBudget::default(), None).unwrap();
    let accel: Vec<f64> = (0..5).map(|_| io.exchange(0.0).unwrap().accel).collect();
    io.bye();
    handle.join().unwrap();
    // Command 1 lost (held at rest), then each tick its own answer: the late answer
    // to 1 and the duplicate of 3 are never taken for a later tick.
    assert_eq!(accel, [0.0, 2.0, 3.0, 4.0, 5.0]);
    let s = io.stats;
    assert_eq!(
        (s.sent, s.received, s.lost, s.late, s.duplicate),
        (5, 4, 1, 1, 1),
        "{s:?}"
    );
}

/// Over 400 ticks, a rig late on every 25th command (4 %: 16 losses, within the
/// loss budget of 20 in 1024) runs on, its late answers counted; a rig that
/// duplicates every 25th answer is beyond the 0.5 % budget of bad datagrams and
/// ends the run naming the duplicates.
#[test]
fn late_answers_spend_the_loss_budget_and_duplicates_the_quality_budget() {
    let _one = one_at_a_time();
    use sismo_rt::io::IoFault;
    // Every 25th command answered as `a`, the others on time.
    let every_25th = |a: Answer| {
        move |n: u64| {
            if n.is_multiple_of(25) {
                a
            } else {
                Answer::OnTime
            }
        }
    };
    let (addr, handle) = scripted_rig(every_25th(Answer::Late));
    let mut io = UdpIo::connect(addr, 22, Some(1000.0), LinkBudget::default(), None).unwrap();
    for _ in 0..400 {
        io.exchange(0.0).unwrap();
    }
    io.bye();
    handle.join().unwrap();
    // The 400th command's answer was still held when the run ended.
    assert_eq!((io.stats.lost, io.stats.late), (16, 15), "{:?}", io.stats);

    let (addr, handle) = scripted_rig(every_25th(Answer::Twice));
    let mut io = UdpIo::connect(addr, 23, Some(1000.0), LinkBudget::default(), None).unwrap();
    let e = (0..400).find_map(|_| io.exchange(0.0).err());
    io.bye();
    handle.join().unwrap();
    let e = e.expect("duplicates beyond the budget must end the run");
    assert!(
        matches!(
            e,
            IoFault::LinkQuality {
                class: "duplicate",
                sent: 200,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("duplicate datagrams in 200 ticks"),
        "{e}"
    );
}
