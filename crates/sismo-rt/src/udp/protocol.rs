//! The Sismo UDP datagram (see docs/udp-protocol.md): fixed little-endian header,
//! channel values, and a trailer: a 16-byte HMAC-SHA256 tag (truncated) when both
//! sides share a [`Key`], else a 4-byte FNV-1a checksum (loopback only). Encoding
//! writes into a caller's buffer and decoding reads from one: nothing allocates.

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// `b"SSMO"` read as a little-endian u32.
pub const MAGIC: u32 = u32::from_le_bytes(*b"SSMO");
/// Protocol version.
pub const VERSION: u16 = 1;
/// Header bytes before the values.
pub const HEADER: usize = 4 + 2 + 2 + 8 + 8 + 8 + 8 + 2 + 2;
/// Most channel values in one datagram.
pub const MAX_VALUES: usize = 16;
/// Trailer of an unauthenticated datagram: FNV-1a, 32 bits.
pub const CHECKSUM_LEN: usize = 4;
/// Trailer of an authenticated datagram: HMAC-SHA256 truncated to its first 16 bytes.
pub const TAG_LEN: usize = 16;
/// Largest datagram.
pub const MAX_LEN: usize = HEADER + 8 * MAX_VALUES + TAG_LEN;
/// Bit 0 of the flags field (bytes 42–43): the datagram ends in a MAC, not a checksum.
pub const FLAG_MAC: u16 = 1;
/// Bytes of a shared key.
pub const KEY_LEN: usize = 32;

/// A shared session key: 32 secret bytes on both sides of the link. It keys
/// HMAC-SHA256 over every datagram's header and values; the key itself is never
/// printed (its `Debug` shows nothing of it).
#[derive(Clone)]
pub struct Key {
    mac: Hmac<Sha256>,
    id: u32,
}

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Key(id {:08x})", self.id)
    }
}

/// Why a key file's text is not a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// No key line.
    #[error("no key in it: expected one line of 64 hexadecimal digits (made by `sismo key`)")]
    Missing,
    /// A line that is not 64 hex digits.
    #[error("line {line}: expected 64 hexadecimal digits (32 bytes), found {found}")]
    Malformed {
        /// 1-based line.
        line: usize,
        /// What was there instead.
        found: String,
    },
    /// A key of all zeros, or of one repeated byte: not a secret.
    #[error("line {line}: the key is one byte repeated, not a secret (make one with `sismo key`)")]
    Weak {
        /// 1-based line.
        line: usize,
    },
    /// More than one key line.
    #[error("line {line}: a second key; a key file holds one")]
    Second {
        /// 1-based line.
        line: usize,
    },
}

impl Key {
    /// The key of 32 secret bytes.
    pub fn new(secret: &[u8; KEY_LEN]) -> Key {
        // HMAC accepts a key of any length; 32 bytes never fail.
        let mac = <Hmac<Sha256> as Mac>::new_from_slice(secret).unwrap_or_else(|_| {
            unreachable!("HMAC takes keys of every length");
        });
        // A public fingerprint for logs: the tag of an empty message, first 4 bytes.
        let t = mac.clone().finalize().into_bytes();
        Key {
            mac,
            id: u32::from_be_bytes([t[0], t[1], t[2], t[3]]),
        }
    }

    /// Parses a key file: one line of 64 hexadecimal digits; blank lines and lines
    /// starting with `#` are ignored.
    pub fn parse(text: &str) -> Result<Key, KeyError> {
        let mut key: Option<([u8; KEY_LEN], usize)> = None;
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            if key.is_some() {
                return Err(KeyError::Second { line: i + 1 });
            }
            let b = l.as_bytes();
            let bad = || KeyError::Malformed {
                line: i + 1,
                found: if l.len() == 2 * KEY_LEN {
                    "a character that is not a hex digit".into()
                } else {
                    format!("{} characters", l.chars().count())
                },
            };
            if b.len() != 2 * KEY_LEN {
                return Err(bad());
            }
            let mut k = [0u8; KEY_LEN];
            for (j, byte) in k.iter_mut().enumerate() {
                let hi = (b[2 * j] as char).to_digit(16).ok_or_else(bad)?;
                let lo = (b[2 * j + 1] as char).to_digit(16).ok_or_else(bad)?;
                *byte = (hi * 16 + lo) as u8;
            }
            if k.iter().all(|&x| x == k[0]) {
                return Err(KeyError::Weak { line: i + 1 });
            }
            key = Some((k, i + 1));
        }
        key.map(|(k, _)| Key::new(&k)).ok_or(KeyError::Missing)
    }

    /// A public fingerprint of the key (to check both sides hold the same one
    /// without showing it): the first 4 bytes of its tag over an empty message.
    pub fn id(&self) -> u32 {
        self.id
    }

    fn tag(&self, bytes: &[u8]) -> [u8; TAG_LEN] {
        let mut m = self.mac.clone();
        m.update(bytes);
        let full = m.finalize().into_bytes();
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(bytes);
        // Constant time: a forger learns nothing from how fast a guess fails.
        m.verify_truncated_left(tag).is_ok()
    }
}

/// Writes a key file's text for 32 secret bytes.
pub fn key_file_text(secret: &[u8; KEY_LEN]) -> String {
    let mut s = String::from(
        "# Sismo UDP session key: the same file on the controller and the rig.\n\
         # Keep it secret (mode 600); anyone who has it can drive the table.\n",
    );
    for b in secret {
        s.push_str(&format!("{b:02x}"));
    }
    s.push('\n');
    s
}

/// What a datagram carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Controller → rig: open a session (values: none).
    Hello = 1,
    /// Rig → controller: session accepted (values: the rig's sample rate).
    Welcome = 2,
    /// Controller → rig: the valve command for this tick (values: [command]).
    Command = 3,
    /// Rig → controller: sensors after applying a command (values: [accel m/s², disp m]
    /// and optionally [table accel m/s², table disp m, table velocity m/s, pressure A
    /// Pa, pressure B Pa, spool], in that order; the twin sends all eight).
    Sensors = 4,
    /// Either side: end of session.
    Bye = 5,
}

impl Kind {
    fn from_u16(v: u16) -> Option<Kind> {
        Some(match v {
            1 => Kind::Hello,
            2 => Kind::Welcome,
            3 => Kind::Command,
            4 => Kind::Sensors,
            5 => Kind::Bye,
            _ => return None,
        })
    }
}

/// A decoded datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datagram {
    /// Kind.
    pub kind: Kind,
    /// Session id chosen by the controller in its Hello.
    pub session: u64,
    /// Sender's sequence number (commands count from 1).
    pub seq: u64,
    /// Sender's monotonic clock when sent, ns.
    pub sent_ns: u64,
    /// For Sensors: the seq of the command answered; otherwise 0.
    pub echo: u64,
    /// Number of valid entries in `values`.
    pub n: usize,
    /// Channel values.
    pub values: [f64; MAX_VALUES],
}

/// Why a datagram was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than a header, or the length does not match its value count.
    #[error("bad length")]
    Length,
    /// Not a Sismo datagram.
    #[error("bad magic")]
    Magic,
    /// Another protocol version.
    #[error("unsupported version")]
    Version,
    /// Unknown kind.
    #[error("unknown kind")]
    Kind,
    /// Checksum mismatch.
    #[error("checksum mismatch")]
    Checksum,
    /// Flags this version does not know.
    #[error("unknown flags")]
    Flags,
    /// This side holds a key and the datagram carries no MAC.
    #[error("no MAC, but the link is keyed")]
    Unauthenticated,
    /// The datagram carries a MAC and this side holds no key.
    #[error("a MAC, but this side has no key")]
    UnexpectedMac,
    /// The MAC does not match: another key, or an altered datagram.
    #[error("MAC mismatch")]
    Mac,
    /// A value is NaN or infinite.
    #[error("non-finite value")]
    NonFinite,
}

/// FNV-1a, 32 bits.
pub fn fnv1a(bytes: &[u8]) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    for &b in bytes {
        h ^= b as u32;
        h = h.wrapping_mul(0x0100_0193);
    }
    h
}

impl Datagram {
    /// A datagram with the given values (at most [`MAX_VALUES`]; extra are dropped).
    pub fn new(
        kind: Kind,
        session: u64,
        seq: u64,
        sent_ns: u64,
        echo: u64,
        values: &[f64],
    ) -> Self {
        let n = values.len().min(MAX_VALUES);
        let mut v = [0.0; MAX_VALUES];
        v[..n].copy_from_slice(&values[..n]);
        Datagram {
            kind,
            session,
            seq,
            sent_ns,
            echo,
            n,
            values: v,
        }
    }

    /// Encodes into `buf` and returns the length used: with a key, ending in the
    /// MAC; without, in the checksum.
    pub fn encode(&self, buf: &mut [u8; MAX_LEN], key: Option<&Key>) -> usize {
        let mut p = 0;
        let mut put = |b: &[u8]| {
            buf[p..p + b.len()].copy_from_slice(b);
            p += b.len();
        };
        put(&MAGIC.to_le_bytes());
        put(&VERSION.to_le_bytes());
        put(&(self.kind as u16).to_le_bytes());
        put(&self.session.to_le_bytes());
        put(&self.seq.to_le_bytes());
        put(&self.sent_ns.to_le_bytes());
        put(&self.echo.to_le_bytes());
        put(&(self.n as u16).to_le_bytes());
        put(&(if key.is_some() { FLAG_MAC } else { 0 }).to_le_bytes());
        for v in &self.values[..self.n] {
            put(&v.to_le_bytes());
        }
        let end = HEADER + 8 * self.n;
        match key {
            Some(k) => {
                let t = k.tag(&buf[..end]);
                buf[end..end + TAG_LEN].copy_from_slice(&t);
                end + TAG_LEN
            }
            None => {
                let c = fnv1a(&buf[..end]);
                buf[end..end + CHECKSUM_LEN].copy_from_slice(&c.to_le_bytes());
                end + CHECKSUM_LEN
            }
        }
    }

    /// Decodes and validates a received datagram. With a key, only a datagram
    /// whose MAC checks is accepted; without, only one with a checksum.
    pub fn decode(b: &[u8], key: Option<&Key>) -> Result<Datagram, DecodeError> {
        if b.len() < HEADER + CHECKSUM_LEN {
            return Err(DecodeError::Length);
        }
        let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u64_at = |i: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b[i..i + 8]);
            u64::from_le_bytes(a)
        };
        if u32_at(0) != MAGIC {
            return Err(DecodeError::Magic);
        }
        if u16_at(4) != VERSION {
            return Err(DecodeError::Version);
        }
        let kind = Kind::from_u16(u16_at(6)).ok_or(DecodeError::Kind)?;
        let n = u16_at(40) as usize;
        let flags = u16_at(42);
        if flags & !FLAG_MAC != 0 {
            return Err(DecodeError::Flags);
        }
        let keyed = flags & FLAG_MAC != 0;
        let trailer = if keyed { TAG_LEN } else { CHECKSUM_LEN };
        if n > MAX_VALUES || b.len() != HEADER + 8 * n + trailer {
            return Err(DecodeError::Length);
        }
        let end = HEADER + 8 * n;
        match (key, keyed) {
            (Some(_), false) => return Err(DecodeError::Unauthenticated),
            (None, true) => return Err(DecodeError::UnexpectedMac),
            (Some(k), true) => {
                if !k.verify(&b[..end], &b[end..]) {
                    return Err(DecodeError::Mac);
                }
            }
            (None, false) => {
                if fnv1a(&b[..end]) != u32_at(end) {
                    return Err(DecodeError::Checksum);
                }
            }
        }
        let mut values = [0.0; MAX_VALUES];
        for (i, v) in values.iter_mut().enumerate().take(n) {
            *v = f64::from_le_bytes({
                let mut a = [0u8; 8];
                a.copy_from_slice(&b[HEADER + 8 * i..HEADER + 8 * i + 8]);
                a
            });
            if !v.is_finite() {
                return Err(DecodeError::NonFinite);
            }
        }
        Ok(Datagram {
            kind,
            session: u64_at(8),
            seq: u64_at(16),
            sent_ns: u64_at(24),
            echo: u64_at(32),
            n,
            values,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The key of the example in docs/udp-protocol.md: bytes 0x00, 0x01, …, 0x1f.
    fn doc_key() -> Key {
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = i as u8;
        }
        Key::new(&k)
    }

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    #[test]
    fn round_trip_and_every_corruption_is_caught() {
        let d = Datagram::new(
            Kind::Sensors,
            0xdead_beef,
            42,
            123_456,
            41,
            &[1.5, -2.25, 3.0, 0.0],
        );
        let mut buf = [0u8; MAX_LEN];
        let n = d.encode(&mut buf, None);
        assert_eq!(n, HEADER + 32 + 4);
        assert_eq!(Datagram::decode(&buf[..n], None).unwrap(), d);
        // Any single flipped byte is rejected (checksum, or a header check first).
        for i in 0..n {
            let mut c = buf;
            c[i] ^= 0x5a;
            assert!(Datagram::decode(&c[..n], None).is_err(), "byte {i}");
        }
        assert_eq!(
            Datagram::decode(&buf[..n - 1], None),
            Err(DecodeError::Length)
        );
        assert_eq!(Datagram::decode(b"hello", None), Err(DecodeError::Length));
        let mut nan = Datagram::new(Kind::Command, 1, 1, 0, 0, &[0.0]);
        nan.values[0] = f64::NAN;
        let k = nan.encode(&mut buf, None);
        assert_eq!(
            Datagram::decode(&buf[..k], None),
            Err(DecodeError::NonFinite)
        );
    }

    #[test]
    fn a_keyed_datagram_checks_only_under_its_own_key() {
        let key = doc_key();
        let other = Key::new(&[7u8; KEY_LEN]);
        let d = Datagram::new(Kind::Command, 9, 3, 1000, 0, &[0.25]);
        let mut buf = [0u8; MAX_LEN];
        let n = d.encode(&mut buf, Some(&key));
        assert_eq!(n, HEADER + 8 + TAG_LEN);
        assert_eq!(Datagram::decode(&buf[..n], Some(&key)).unwrap(), d);
        assert_eq!(
            Datagram::decode(&buf[..n], Some(&other)),
            Err(DecodeError::Mac)
        );
        assert_eq!(
            Datagram::decode(&buf[..n], None),
            Err(DecodeError::UnexpectedMac)
        );
        // Every flipped bit of the MAC'd bytes or the tag is caught.
        for i in 0..n {
            for bit in 0..8 {
                let mut c = buf;
                c[i] ^= 1 << bit;
                assert!(
                    Datagram::decode(&c[..n], Some(&key)).is_err(),
                    "byte {i} bit {bit}"
                );
            }
        }
        // An unkeyed datagram is refused by a keyed side, whatever its checksum.
        let m = d.encode(&mut buf, None);
        assert_eq!(
            Datagram::decode(&buf[..m], Some(&key)),
            Err(DecodeError::Unauthenticated)
        );
        // Unknown flags are refused.
        let mut c = buf;
        c[42] |= 0x02;
        assert_eq!(Datagram::decode(&c[..m], None), Err(DecodeError::Flags));
    }

    #[test]
    fn the_tag_is_hmac_sha256_of_header_and_values_truncated_to_16_bytes() {
        // RFC 4231 test case 2: key "Jefe", data "what do ya want for nothing?".
        let mut m = <Hmac<Sha256> as Mac>::new_from_slice(b"Jefe").unwrap();
        m.update(b"what do ya want for nothing?");
        assert_eq!(
            hex(&m.finalize().into_bytes()),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
        // And the datagram's tag is that function over bytes 0 … 43 + 8n.
        let key = doc_key();
        let d = Datagram::new(Kind::Command, 1, 1, 0, 0, &[0.5]);
        let mut buf = [0u8; MAX_LEN];
        let n = d.encode(&mut buf, Some(&key));
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = i as u8;
        }
        let mut m = <Hmac<Sha256> as Mac>::new_from_slice(&k).unwrap();
        m.update(&buf[..n - TAG_LEN]);
        assert_eq!(&m.finalize().into_bytes()[..TAG_LEN], &buf[n - TAG_LEN..n]);
    }

    #[test]
    fn the_documented_example_datagram_is_what_the_code_sends() {
        // docs/udp-protocol.md shows this Command, keyed with bytes 00 01 … 1f.
        let d = Datagram::new(
            Kind::Command,
            0x0123_4567_89ab_cdef,
            1,
            1_000_000,
            0,
            &[0.25],
        );
        let mut buf = [0u8; MAX_LEN];
        let n = d.encode(&mut buf, Some(&doc_key()));
        let got = hex(&buf[..n]);
        let doc = include_str!("../../../../docs/udp-protocol.md");
        let shown: String = doc
            .split("```text")
            .nth(1)
            .and_then(|s| s.split("```").next())
            .unwrap_or("")
            .lines()
            .filter_map(|l| l.split('|').next())
            .flat_map(|l| l.split_whitespace())
            .filter(|w| w.len() == 2 && w.chars().all(|c| c.is_ascii_hexdigit()))
            .collect();
        assert_eq!(shown, got, "the example in docs/udp-protocol.md is stale");
    }

    #[test]
    fn key_files_parse_and_bad_ones_say_what_is_wrong() {
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = (i * 7 + 3) as u8;
        }
        let text = key_file_text(&k);
        let parsed = Key::parse(&text).unwrap();
        assert_eq!(parsed.id(), Key::new(&k).id());
        assert!(!format!("{parsed:?}").contains(&hex(&k)[..8]));
        let line = text.lines().last().unwrap();
        assert_eq!(
            Key::parse("# only a comment\n").unwrap_err(),
            KeyError::Missing
        );
        let e = Key::parse(&format!("{}\n", &line[..60])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 1: expected 64 hexadecimal digits (32 bytes), found 60 characters"
        );
        let e = Key::parse(&format!("\n{}zz\n", &line[..62])).unwrap_err();
        assert!(e.to_string().starts_with("line 2:"), "{e}");
        let e = Key::parse(&format!("{line}\n{line}\n")).unwrap_err();
        assert_eq!(e, KeyError::Second { line: 2 });
        let e = Key::parse(&"0".repeat(64)).unwrap_err();
        assert_eq!(e, KeyError::Weak { line: 1 });
        // Upper-case hex and surrounding blanks are fine.
        assert_eq!(
            Key::parse(&format!("  {}  ", line.to_uppercase()))
                .unwrap()
                .id(),
            parsed.id()
        );
    }
}
