//! The Sismo UDP datagram (see docs/udp-protocol.md): fixed little-endian header,
//! channel values, FNV-1a checksum. Encoding writes into a caller's buffer and
//! decoding reads from one: nothing allocates.

/// `b"SSMO"` read as a little-endian u32.
pub const MAGIC: u32 = u32::from_le_bytes(*b"SSMO");
/// Protocol version.
pub const VERSION: u16 = 1;
/// Header bytes before the values.
pub const HEADER: usize = 4 + 2 + 2 + 8 + 8 + 8 + 8 + 2 + 2;
/// Most channel values in one datagram.
pub const MAX_VALUES: usize = 16;
/// Largest datagram.
pub const MAX_LEN: usize = HEADER + 8 * MAX_VALUES + 4;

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

    /// Encodes into `buf` and returns the length used.
    pub fn encode(&self, buf: &mut [u8; MAX_LEN]) -> usize {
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
        put(&0u16.to_le_bytes());
        for v in &self.values[..self.n] {
            put(&v.to_le_bytes());
        }
        let end = HEADER + 8 * self.n;
        let c = fnv1a(&buf[..end]);
        buf[end..end + 4].copy_from_slice(&c.to_le_bytes());
        end + 4
    }

    /// Decodes and validates a received datagram.
    pub fn decode(b: &[u8]) -> Result<Datagram, DecodeError> {
        if b.len() < HEADER + 4 {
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
        if n > MAX_VALUES || b.len() != HEADER + 8 * n + 4 {
            return Err(DecodeError::Length);
        }
        let end = HEADER + 8 * n;
        if fnv1a(&b[..end]) != u32_at(end) {
            return Err(DecodeError::Checksum);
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
        let n = d.encode(&mut buf);
        assert_eq!(n, HEADER + 32 + 4);
        assert_eq!(Datagram::decode(&buf[..n]).unwrap(), d);
        // Any single flipped byte is rejected (checksum, or a header check first).
        for i in 0..n {
            let mut c = buf;
            c[i] ^= 0x5a;
            assert!(Datagram::decode(&c[..n]).is_err(), "byte {i}");
        }
        assert_eq!(Datagram::decode(&buf[..n - 1]), Err(DecodeError::Length));
        assert_eq!(Datagram::decode(b"hello"), Err(DecodeError::Length));
        let mut nan = Datagram::new(Kind::Command, 1, 1, 0, 0, &[0.0]);
        nan.values[0] = f64::NAN;
        let k = nan.encode(&mut buf);
        assert_eq!(Datagram::decode(&buf[..k]), Err(DecodeError::NonFinite));
    }
}
