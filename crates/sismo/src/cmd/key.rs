//! `sismo key`: a shared session key for the UDP link.

use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_rt::udp::Key;
use sismo_rt::udp::protocol::{KEY_LEN, key_file_text};
use std::io::Write as _;
use std::path::PathBuf;

/// Make a session key for the UDP link between a controller and a rig: 32 bytes
/// from the operating system's random source, written as one line of hex to a file
/// that only its owner may read (mode 600).
///
/// Copy the same file to the controller's and the rig's machine and give it to both
/// with --key-file FILE (`sismo rt`, `design`, `iterate`; `sismo twin --listen`).
/// Every datagram then carries an HMAC-SHA256 tag (16 bytes), so that nobody
/// without the key can open a session, send a command or fake a sensor reading;
/// sequence numbers and session ids refuse replays. Without a key the link is
/// unauthenticated and Sismo keeps it to loopback. The key id printed (also printed
/// by both sides when they start) tells whether two files hold the same key
/// without showing it.
///
/// Example: sismo key --out lab.key
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Where to write the key (refused if the file exists, unless --force).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Replace an existing key file (the controllers and rigs holding the old key
    /// will no longer talk to one holding the new one).
    #[arg(long)]
    force: bool,
}

pub fn run(a: Args) -> Result<()> {
    let shown = a.out.display();
    if a.out.exists() && !a.force {
        return Err(user(format!(
            "{shown} exists; a key is replaced only with --force (every side holding the \
             old key must then get the new file)"
        )));
    }
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        return Err(user(format!(
            "cannot write {shown}: the folder {} does not exist",
            dir.display()
        )));
    }
    let secret = crate::cli::error::random_bytes::<KEY_LEN>("the key")?;
    let text = key_file_text(&secret);
    // Written to a private temporary file first, then renamed: the key is never
    // readable by others, not even for a moment, and an old key is replaced whole.
    let tmp = a.out.with_extension("key-tmp");
    // A leftover of a write that was cut short.
    let _ = std::fs::remove_file(&tmp);
    let write = || -> std::io::Result<()> {
        use std::os::unix::fs::OpenOptionsExt as _;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, &a.out)
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        return Err(user(format!("cannot write {shown}: {e}")));
    }
    let id = Key::new(&secret).id();
    println!("wrote {shown} (key id {id:08x}); give it to both sides with --key-file {shown}");
    Ok(())
}
