//! The command line's errors and exit codes: 0 success, 2 bad input or a refused
//! request (the message says what, where and what to do), 1 anything else (a
//! controlled abort, a numerical step that did not converge, an I/O failure of the
//! machine).

/// `N` bytes from the operating system's random source (for `what`: a token, a
/// key, a session id).
pub fn random_bytes<const N: usize>(what: &str) -> anyhow::Result<[u8; N]> {
    sismo_rt::entropy::random_bytes::<N>(what).map_err(anyhow::Error::msg)
}

/// Standard output failed: a reader that went away (broken pipe) ends the program
/// with the shell's status for SIGPIPE (141) and no message; anything else is an
/// error of the machine (exit 1).
pub fn stdout_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(141);
    }
    eprintln!("error: cannot write to standard output: {e}");
    std::process::exit(1);
}

/// An error caused by what the user asked for (exit code 2).
#[derive(Debug)]
pub struct UserError(pub String);

impl std::fmt::Display for UserError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UserError {}

/// Shorthand for a [`UserError`] wrapped in `anyhow`.
pub fn user(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UserError(msg.into()))
}

/// A library procedure's error: the user's to fix (exit 2) or not (exit 1). A
/// setting the library names is shown as the flag that sets it (`time_scale` →
/// `--time-scale`), and a limits refusal suggests `--peak`.
pub fn lab(e: sismo_lab::LabError) -> anyhow::Error {
    use sismo_lab::LabError;
    match &e {
        LabError::Setting {
            name,
            allowed,
            value,
        } => user(format!(
            "--{} must lie in {allowed}, got {value}",
            name.replace('_', "-")
        )),
        LabError::Limits(r) => user(r.message("--peak")),
        LabError::OtherRig { rig, .. } => {
            let make = if rig == "embedded default" {
                "sismo design --out design.json".to_string()
            } else {
                format!("sismo design --rig {rig} --out design.json")
            };
            user(format!(
                "{e} (`{make}` makes one; --allow-other-rig plays this one anyway)"
            ))
        }
        LabError::UnknownUnit { .. } => user(format!(
            "{e} with --units g|m/s2|cm/s2 (it overrides the header)"
        )),
        _ if e.is_user_error() => user(e.to_string()),
        _ => anyhow::Error::new(e),
    }
}

/// 2 when the user can fix the cause (a [`UserError`], or a core error caused by
/// the input), 1 otherwise (a controlled abort, non-convergence, the machine).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let is_user = e.chain().any(|c| {
        c.downcast_ref::<UserError>().is_some()
            || c.downcast_ref::<sismo_core::Error>()
                .is_some_and(|e| e.is_user_error())
            || c.downcast_ref::<sismo_lab::LabError>()
                .is_some_and(|e| e.is_user_error())
            || c.downcast_ref::<sismo_report::ReportError>()
                .is_some_and(|e| e.is_user_error())
    });
    if is_user { 2 } else { 1 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sismo_lab::LabError;

    #[test]
    fn user_errors_exit_2_and_internal_failures_exit_1() {
        assert_eq!(exit_code(&lab(LabError::Settings("x".into()))), 2);
        assert_eq!(exit_code(&lab(LabError::Refused("x".into()))), 2);
        assert_eq!(exit_code(&lab(LabError::Internal("fit".into()))), 1);
        assert_eq!(exit_code(&lab(LabError::Aborted("stop".into()))), 1);
        let core_bad = sismo_core::Error::invalid("fs", "must be positive");
        assert_eq!(exit_code(&anyhow::Error::new(core_bad)), 2);
        let no_conv = sismo_core::Error::NoConvergence {
            what: "Aberth",
            reason: "200 iterations".into(),
        };
        assert_eq!(exit_code(&anyhow::Error::new(no_conv)), 1);
        // Context on top keeps the class.
        let wrapped = anyhow::Error::new(UserError("bad".into())).context("while reading");
        assert_eq!(exit_code(&wrapped), 2);
    }
}
