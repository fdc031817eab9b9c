//! `Datagram::decode` on arbitrary bytes and on mutations of valid datagrams:
//! never a panic, and only an intact datagram decodes (to what was sent).

use proptest::prelude::*;
use sismo_rt::udp::protocol::{Datagram, Kind, MAX_LEN};

fn valid(values: &[f64], seq: u64) -> Vec<u8> {
    let mut buf = [0u8; MAX_LEN];
    let n = Datagram::new(Kind::Sensors, 0x5151, seq, 7, seq.saturating_sub(1), values)
        .encode(&mut buf);
    buf[..n].to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = Datagram::decode(&bytes);
    }

    #[test]
    fn a_mutated_datagram_is_refused_or_is_the_one_sent(
        values in proptest::collection::vec(-1e6f64..1e6, 1..8),
        seq in 1u64..1_000_000,
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
        cut in any::<usize>(),
    ) {
        let good = valid(&values, seq);
        let d = Datagram::decode(&good).expect("an intact datagram decodes");
        prop_assert_eq!(&d.values[..d.n], &values[..]);
        let mut bad = good.clone();
        for (i, x) in &flips {
            let i = i % bad.len();
            bad[i] ^= x;
        }
        if cut % 3 == 0 {
            bad.truncate(cut % (good.len() + 1));
        }
        match Datagram::decode(&bad) {
            // A checksum-protected datagram that still decodes carries what was sent
            // (the flips cancelled out, or there were none).
            Ok(d2) => prop_assert_eq!(&d2.values[..d2.n], &values[..]),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
