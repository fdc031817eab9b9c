//! `Datagram::decode` on arbitrary bytes and on mutations of valid datagrams:
//! never a panic, and only an intact datagram decodes (to what was sent).

use proptest::prelude::*;
use sismo_rt::udp::protocol::{Datagram, FLAG_MAC, HEADER, Key, Kind, MAX_LEN};

fn valid(values: &[f64], seq: u64, key: Option<&Key>) -> Vec<u8> {
    let mut buf = [0u8; MAX_LEN];
    let n = Datagram::new(Kind::Sensors, 0x5151, seq, 7, seq.saturating_sub(1), values)
        .encode(&mut buf, key);
    buf[..n].to_vec()
}

fn key() -> Key {
    Key::new(&[
        3, 1, 4, 1, 5, 9, 2, 6, 5, 3, 5, 8, 9, 7, 9, 3, 2, 3, 8, 4, 6, 2, 6, 4, 3, 3, 8, 3, 2, 7,
        9, 5,
    ])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = Datagram::decode(&bytes, None);
        let _ = Datagram::decode(&bytes, Some(&key()));
    }

    /// A datagram made up without the key never passes a keyed side, however
    /// well-formed its header (the MAC flag set, the length right for its count).
    #[test]
    fn a_forgery_never_passes_a_keyed_side(
        n in 0usize..=16,
        head in proptest::collection::vec(any::<u8>(), HEADER),
        rest in proptest::collection::vec(any::<u8>(), 8 * 16 + 16),
    ) {
        let mut b = head.clone();
        b[0..4].copy_from_slice(b"SSMO");
        b[4..6].copy_from_slice(&1u16.to_le_bytes());
        b[6..8].copy_from_slice(&4u16.to_le_bytes());
        b[40..42].copy_from_slice(&(n as u16).to_le_bytes());
        b[42..44].copy_from_slice(&FLAG_MAC.to_le_bytes());
        b.extend_from_slice(&rest[..8 * n + 16]);
        prop_assert!(Datagram::decode(&b, Some(&key())).is_err());
    }

    #[test]
    fn a_mutated_datagram_is_refused_or_is_the_one_sent(
        values in proptest::collection::vec(-1e6f64..1e6, 1..8),
        seq in 1u64..1_000_000,
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
        cut in any::<usize>(),
        keyed in any::<bool>(),
    ) {
        let k = key();
        let key = keyed.then_some(&k);
        let good = valid(&values, seq, key);
        let d = Datagram::decode(&good, key).expect("an intact datagram decodes");
        prop_assert_eq!(&d.values[..d.n], &values[..]);
        let mut bad = good.clone();
        for (i, x) in &flips {
            let i = i % bad.len();
            bad[i] ^= x;
        }
        if cut % 3 == 0 {
            bad.truncate(cut % (good.len() + 1));
        }
        match Datagram::decode(&bad, key) {
            // A checksum- or MAC-protected datagram that still decodes carries what
            // was sent (the flips cancelled out, or there were none); under a key it
            // is the very bytes sent.
            Ok(d2) => {
                prop_assert_eq!(&d2.values[..d2.n], &values[..]);
                if keyed {
                    prop_assert_eq!(&bad, &good);
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
