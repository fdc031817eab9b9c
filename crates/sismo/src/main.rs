//! `sismo`: acceleration-tracking control for electro-hydraulic shake tables.
//!
//! The command line over the libraries: `sismo-lab` (the procedures), `sismo-rt`
//! (time and I/O), `sismo-report` (figures, report pieces) and `sismo-dashboard`
//! (the live view). Some commands still assemble their reports and documents here
//! (docs/architecture.md says where each part belongs). Exit codes: 0
//! success, 2 bad input or a refused request (the message says what, where and
//! what to do), 1 anything else (a controlled abort, a numerical step that did not
//! converge, an I/O failure of the machine).

/// `println!` that ends the program quietly when its reader has gone
/// (`sismo … | head`): a closed pipe is the reader's choice, never a panic.
macro_rules! println {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*) {
            $crate::cli::error::stdout_failed(e);
        }
    }};
}

/// `print!`, the same way.
macro_rules! print {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout(), $($t)*) {
            $crate::cli::error::stdout_failed(e);
        }
    }};
}

mod bench;
mod cli;
mod cmd;
mod fit_io;
mod frf_io;
mod reference_io;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Sismo: an open acceleration-tracking controller for electro-hydraulic shake
/// tables, with a nonlinear digital twin of the table.
///
/// Start with `sismo experiment`, which reproduces the founding paper's experiment
/// (Tang et al. 2014, §4) on the embedded digital twin of its table and writes a
/// report; `sismo run` runs one test, `sismo rt` runs in real time (in-process twin or
/// a rig over UDP, `sismo twin --listen` serving the twin as one).
/// Units are SI; frequencies are in Hz; models are JSON files
/// `{"fs": ..., "num": [...], "den": [...]}` in descending powers of z, readable by
/// `scipy.signal.dlti(num, den, dt=1/fs)`.
#[derive(Parser, Debug)]
#[command(name = "sismo", version, about, long_about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    #[command(
        about = "The founding paper's experiment on the twin: tune TVC, identify, design the ZMETC inverse and the observer, compare the controllers, write a report"
    )]
    Experiment(cmd::experiment::Args),
    #[command(
        about = "Tour of the toolbox: simulate an identification test on the paper's eq. 25, estimate H1, fit a (6,6) model and compare it with the truth"
    )]
    Demo(cmd::demo::Args),
    #[command(
        about = "Design every controller for a table (tune, identify, invert, observer) and save it as a design file"
    )]
    Design(cmd::design::Args),
    #[command(about = "Run one acceleration-tracking test on the digital twin and record it")]
    Run(cmd::run::Args),
    #[command(about = "Run the controller in real time against a rig behind the I/O boundary")]
    Rt(cmd::rt::Args),
    #[command(
        about = "Iterate a controller's drive until the table replicates the reference (time waveform replication), on the twin or a rig"
    )]
    Iterate(cmd::iterate::Args),
    #[command(
        about = "A design's robustness: controllers × references × rig variants (payload, specimen, oil, friction, valve, noise), on every core"
    )]
    Study(cmd::study::Args),
    #[command(about = "Serve the digital twin as a rig over UDP (hardware-in-the-loop simulation)")]
    Twin(cmd::twin::Args),
    #[command(about = "Make a shared session key for the UDP link (--key-file on both sides)")]
    Key(cmd::key::Args),
    #[command(about = "Print the default rig file, or check one and report ωh, ξh and Kv")]
    Rig(cmd::rig::Args),
    #[command(about = "Estimate an FRF (H1) from a test record and fit a discrete model to it")]
    Identify(cmd::identify::Args),
    #[command(about = "Estimate an FRF (H1, H2, coherence) from a test record and write it as CSV")]
    Frf(cmd::frf::Args),
    #[command(
        about = "Design a stable inverse (ZMETC, ZPETC, NPZ-ignore, exact with preview) of a model"
    )]
    Inverse(cmd::inverse::Args),
    #[command(about = "Design the disturbance observer and test its robust stability")]
    Dob(cmd::dob::Args),
    #[command(about = "Run the benchmarks and print their figures")]
    Bench(bench::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Experiment(a) => cmd::experiment::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Design(a) => cmd::design::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Rig(a) => cmd::rig::run(a),
        Command::Rt(a) => cmd::rt::run_cmd(a),
        Command::Iterate(a) => cmd::iterate::run(a),
        Command::Study(a) => cmd::study::run(a),
        Command::Twin(a) => cmd::twin::run(a),
        Command::Key(a) => cmd::key::run(a),
        Command::Identify(a) => cmd::identify::run(a),
        Command::Frf(a) => cmd::frf::run(a),
        Command::Inverse(a) => cmd::inverse::run(a),
        Command::Dob(a) => cmd::dob::run(a),
        Command::Bench(a) => bench::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(cli::error::exit_code(&e))
        }
    }
}
