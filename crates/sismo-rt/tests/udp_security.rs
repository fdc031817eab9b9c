//! The twin server accepts only its session's peer; everything else is counted and
//! ignored, and the controller side ignores datagrams from anyone but its rig.

use sismo_core::plant::RigParams;
use sismo_rt::io::Io;
use sismo_rt::udp::protocol::{Datagram, Kind, MAX_LEN};
use sismo_rt::udp::{Faults, LinkBudget, UdpIo, serve_twin};
use std::net::UdpSocket;
use std::time::Duration;

#[test]
fn foreign_and_malformed_datagrams_are_ignored_and_counted() {
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let params = RigParams::default();
    let handle = std::thread::spawn(move || {
        serve_twin(
            &server,
            &params,
            7,
            Faults::default(),
            Duration::from_millis(500),
        )
        .unwrap()
    });
    let mut io = UdpIo::connect(addr, 42, Some(1000.0), LinkBudget::default()).unwrap();
    for _ in 0..50 {
        io.exchange(0.01).unwrap();
    }
    // An intruder: another socket, another session, plus plain garbage.
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut buf = [0u8; MAX_LEN];
    let n = Datagram::new(Kind::Command, 99, 1000, 0, 0, &[1.0]).encode(&mut buf);
    intruder.send_to(&buf[..n], addr).unwrap();
    let n = Datagram::new(Kind::Command, 42, 1000, 0, 0, &[1.0]).encode(&mut buf);
    intruder.send_to(&buf[..n], addr).unwrap();
    intruder.send_to(b"not a sismo datagram", addr).unwrap();
    // The session goes on untouched: the next command is still number 51.
    for _ in 0..50 {
        io.exchange(0.01).unwrap();
    }
    io.bye();
    let st = handle.join().unwrap();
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
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        serve_twin(
            &server,
            &RigParams::default(),
            7,
            Faults::default(),
            Duration::from_millis(300),
        )
    });
    let err = UdpIo::connect(addr, 1, Some(5000.0), LinkBudget::default()).unwrap_err();
    assert!(err.to_string().contains("1000 Hz"), "{err}");
    let _ = handle.join();
}

#[test]
fn strays_sent_to_the_controller_never_reach_its_loop() {
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        serve_twin(
            &server,
            &RigParams::default(),
            7,
            Faults::default(),
            Duration::from_millis(500),
        )
        .unwrap()
    });
    let mut io = UdpIo::connect(addr, 42, Some(1000.0), LinkBudget::default()).unwrap();
    let me = io.local_addr().unwrap();
    assert!(me.ip().is_loopback(), "bound to {me} for a rig on loopback");
    let stray = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut buf = [0u8; MAX_LEN];
    for k in 0..300u64 {
        // Garbage, and well-formed sensor datagrams of the right session and echo
        // from another socket, before every exchange.
        stray.send_to(b"not a sismo datagram", me).unwrap();
        let n = Datagram::new(Kind::Sensors, 42, k + 1, 0, k + 1, &[9.0, 9.0]).encode(&mut buf);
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
