//! A lab's first program: design every controller on the twin of a rig file, play
//! `precision` on an earthquake record, and print what labs judge a test by.
//!
//! ```sh
//! cargo run --release -p sismo-lab --example design_and_run -- [RIG.toml] [RECORD.AT2|elcentro]
//! ```
//!
//! Without arguments: the embedded default rig and El Centro 1940, time-compressed
//! by half, at 0.3 g. The design takes about 2 s.

use sismo_core::signal::{G, Level};
use sismo_lab::LabError;
use sismo_lab::controllers::{ControllerKind, commanded_generator};
use sismo_lab::procedure::run_controller;
use sismo_lab::reference::{Record, ReferenceSpec, Shape, build, check_against};
use sismo_lab::rig_file::load_rig;
use sismo_lab::session::design_on_twin;
use sismo_lab::settings::DesignSettings;
use sismo_lab::table::TwinTable;
use std::path::PathBuf;

fn main() -> Result<(), LabError> {
    let mut args = std::env::args().skip(1);
    let rig_path = args.next().map(PathBuf::from);
    let record = args.next().unwrap_or_else(|| "elcentro".into());

    // The rig: its twin stands in for the table.
    let params = load_rig(rig_path.as_deref())?;
    let rig_name = rig_path.map_or("embedded default".into(), |p| p.display().to_string());
    let fs = params.simulation.sample_rate_hz;

    // The design: tune TVC, identify, invert, observers, precision's choice.
    let outcome = design_on_twin(
        &params,
        &rig_name,
        &DesignSettings::default(),
        &mut |step| eprintln!("design: {step}"),
    )?;
    let design = outcome.design;

    // The reference, checked against the rig's limits before anything moves.
    let spec = ReferenceSpec {
        level: Some(Level::Peak(0.3 * G)),
        time_scale: 0.5,
        ..ReferenceSpec::new(Shape::Record(Record::from_name(&record)))
    };
    let reference = build(&spec, fs)?;
    // Through the generator precision commands (it inverts the TVC's own).
    let kind = ControllerKind::Precision;
    let generator = commanded_generator(design.tvc.gsig, design.generator_inverse, kind);
    let preview = check_against(&params.limits, fs, &reference, &[generator])?;
    println!(
        "reference: {} (needs {:.1} mm of stroke)",
        reference.description,
        1e3 * preview.peak_disp_m
    );

    // Play precision on the twin, offline.
    let mut table = TwinTable {
        params,
        description: rig_name,
    };
    let run = run_controller(&mut table, &design, kind, &reference.values, 7)?;
    let s = &run.summary;
    let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.2} %", 100.0 * x));
    println!(
        "precision: RMS index (eq. 27) {} measured, {} true",
        pct(s.rms_index),
        pct(s.rms_index_true_accel)
    );
    println!(
        "peak error {}, response spectrum within ±10 % at {} of its ordinates",
        pct(s.metrics.peak_error),
        pct(s.metrics.srs_within_10pct)
    );
    Ok(())
}
