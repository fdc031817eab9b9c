//! Rig files (TOML) and the embedded default rig.
//!
//! A rig file holds the table's physics (the twin's parameters), its limits and
//! sensor ranges, with SI units in the key names; `assets/default-rig.toml` is the
//! paper's table with a comment on every key.

use crate::LabError;
use sismo_core::plant::RigParams;
use std::path::Path;

type Result<T> = std::result::Result<T, LabError>;

fn user(msg: String) -> LabError {
    LabError::Input(msg)
}

/// The embedded default rig file, with its comments.
pub const DEFAULT_RIG_TOML: &str = include_str!("../../../assets/default-rig.toml");

/// Parses rig TOML; errors name the key (unknown keys, wrong types, impossible values).
pub fn parse_rig(text: &str, origin: &str) -> Result<RigParams> {
    let p: RigParams = toml::from_str(text).map_err(|e| user(format!("{origin}: {e}")))?;
    p.validate()
        .map_err(|e| user(format!("{origin}: {e}; fix the value and run again")))?;
    Ok(p)
}

/// The rig of `--rig FILE`, or the embedded default.
pub fn load_rig(path: Option<&Path>) -> Result<RigParams> {
    match path {
        None => parse_rig(DEFAULT_RIG_TOML, "embedded default rig"),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| user(format!("cannot read rig file {}: {e}", p.display())))?;
            parse_rig(&text, &p.display().to_string())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_file_is_the_core_default() {
        let p = parse_rig(DEFAULT_RIG_TOML, "default").unwrap();
        assert_eq!(p, RigParams::default());
    }
}

#[cfg(test)]
mod fuzz {
    //! The rig file reader on mutations of the default rig (10,000 cases): one value
    //! replaced by an extreme, a wrong type or nothing. Never a panic; a refusal
    //! names the file; an accepted rig builds a twin that steps to finite values.

    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

        #[test]
        fn a_mutated_rig_is_refused_by_name_or_runs(
            line in any::<usize>(),
            rep in prop_oneof![
                Just("1e300"), Just("-1e300"), Just("0.0"), Just("-1.0"), Just("5e-324"),
                Just("1e-300"), Just("nan"), Just("inf"), Just("\"x\""), Just("[]"),
                Just("18446744073709551615"), Just("0"), Just("2"), Just("1000000"),
            ],
        ) {
            let lines: Vec<&str> = DEFAULT_RIG_TOML.lines().collect();
            let values: Vec<usize> = (0..lines.len())
                .filter(|&i| lines[i].contains(" = ") && !lines[i].trim_start().starts_with('#'))
                .collect();
            let i = values[line % values.len()];
            let (key, _) = lines[i].split_once(" = ").unwrap();
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            out[i] = format!("{key} = {rep}");
            match parse_rig(&out.join("\n"), "rig.toml") {
                Ok(p) => {
                    let mut twin = sismo_core::plant::Twin::new(&p, 1).expect("a valid rig builds a twin");
                    for k in 0..50 {
                        let m = twin.step(if k % 10 < 5 { 0.3 } else { -0.3 });
                        prop_assert!(m.accel.is_finite() && m.disp.is_finite());
                    }
                }
                Err(e) => prop_assert!(e.to_string().contains("rig.toml"), "{e}"),
            }
        }
    }
}

/// Reads the session key of a UDP link from its file: refused when others may
/// read it (a key anyone can read lets them drive the table), when it is larger
/// than a key file, or when its text is not a key (one line of 64 hex digits).
/// Messages start with the path.
pub fn load_key(path: &Path) -> Result<sismo_rt::udp::Key> {
    let shown = path.display();
    let bad = |m: String| LabError::Input(m);
    let meta = std::fs::metadata(path).map_err(|e| bad(format!("{shown}: cannot read it: {e}")))?;
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(bad(format!(
                "{shown}: others may read it (mode {mode:03o}); a key anyone \
                 can read lets them drive the table: chmod 600 {shown}"
            )));
        }
    }
    if meta.len() > 4096 {
        return Err(bad(format!(
            "{shown}: {} bytes is not a key file (one line of 64 hex digits)",
            meta.len()
        )));
    }
    let text =
        std::fs::read_to_string(path).map_err(|e| bad(format!("{shown}: cannot read it: {e}")))?;
    sismo_rt::udp::Key::parse(&text).map_err(|e| bad(format!("{shown}: {e}")))
}
