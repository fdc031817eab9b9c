//! Rig files (TOML) and the embedded default rig.

use crate::user;
use anyhow::Result;
use sismo_core::plant::RigParams;
use std::path::Path;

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
