//! The examples a lab would start from (`crates/sismo-lab/examples`) run and say
//! what they promise. `cargo test --release` builds them beside the tests
//! (`target/release/examples`); `cargo build --release --examples` does too.

use std::path::PathBuf;
use std::process::Command;

fn example(name: &str) -> PathBuf {
    // This test runs from target/<profile>/deps; the examples sit beside deps.
    let exe = std::env::current_exe().unwrap();
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .unwrap()
        .join("examples");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is not built: run `cargo build --release --examples` (cargo test builds it)",
        path.display()
    );
    path
}

/// The percentage after `label` on the line that starts with `line_start`.
fn percent(stdout: &str, line_start: &str, label: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with(line_start))
        .unwrap_or_else(|| panic!("no line '{line_start}' in:\n{stdout}"));
    let after = &line[line.find(label).unwrap() + label.len()..];
    after.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn design_and_run_plays_precision_on_el_centro() {
    let o = Command::new(example("design_and_run")).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("El Centro 1940"), "{stdout}");
    let measured = percent(&stdout, "precision:", "(eq. 27) ");
    // Measured 17.0 % on the default twin at 0.3 g (the sensor noise weighs more at
    // this level than at the experiment's 0.5 g).
    assert!((10.0..22.0).contains(&measured), "{measured}");
}

#[test]
fn design_and_run_refuses_a_missing_rig_file() {
    let o = Command::new(example("design_and_run"))
        .arg("no-such-rig.toml")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-rig.toml"));
}

#[test]
fn a_custom_controller_runs_on_the_twin_and_its_lead_helps() {
    let o = Command::new(example("custom_controller")).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let alone = percent(&stdout, "tvc alone", "(eq. 27) ");
    let lead = percent(&stdout, "tvc + lead", "(eq. 27) ");
    // 61.3 % and 43.1 % measured with a 3 ms lead.
    assert!(lead < 0.8 * alone, "lead {lead} vs alone {alone}");
    let bad = Command::new(example("custom_controller"))
        .arg("x")
        .output()
        .unwrap();
    assert!(!bad.status.success());
}
