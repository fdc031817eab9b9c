//! Random bytes from the operating system, for what must not repeat or be guessed:
//! a UDP session id, a shared key, the dashboard's token.

/// `N` bytes from the operating system's random source (`/dev/urandom`); `what`
/// names them in the error.
pub fn random_bytes<const N: usize>(what: &str) -> Result<[u8; N], String> {
    use std::io::Read as _;
    let mut b = [0u8; N];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .map_err(|e| format!("cannot draw {what} from /dev/urandom: {e}"))?;
    Ok(b)
}

#[cfg(test)]
mod tests {
    #[test]
    fn two_draws_differ() {
        let a = super::random_bytes::<16>("a").unwrap();
        let b = super::random_bytes::<16>("b").unwrap();
        assert_ne!(a, b);
    }
}
