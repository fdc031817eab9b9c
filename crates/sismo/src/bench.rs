//! `sismo bench`: benchmarks that print figures (no timed assertions anywhere).
//!
//! The items and the measuring are the library's (`sismo-bench`); this module
//! parses the options and prints.

use crate::cli::error::user;
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_bench::{Context, Item, items, measure};
use std::time::Duration;

/// Run the benchmarks and print median, min and max time per item of work.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Print one JSON object per line: {"name", "median_s", "min_s", "max_s", "runs"}.
    #[arg(long)]
    json: bool,
    /// Run only the named item.
    #[arg(long, value_name = "NAME")]
    only: Option<String>,
    /// Approximate measuring time per item, in seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    seconds: f64,
}

fn human(s: f64) -> String {
    if s < 1e-6 {
        format!("{:.1} ns", s * 1e9)
    } else if s < 1e-3 {
        format!("{:.2} µs", s * 1e6)
    } else {
        format!("{:.3} ms", s * 1e3)
    }
}

pub fn run(a: Args) -> Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 600.0) {
        return Err(user(format!(
            "--seconds must lie in (0, 600], got {}",
            a.seconds
        )));
    }
    let ctx = Context {
        sismo_exe: std::env::current_exe()
            .map_err(|e| anyhow::anyhow!("cannot find the running sismo binary: {e}"))?,
    };
    let all = items();
    let chosen: Vec<&Item> = match &a.only {
        Some(name) => {
            let it: Vec<&Item> = all.iter().filter(|i| i.name == name).collect();
            if it.is_empty() {
                return Err(user(format!(
                    "--only {name}: no such benchmark; the items are {}",
                    all.iter().map(|i| i.name).collect::<Vec<_>>().join(", ")
                )));
            }
            it
        }
        None => all.iter().collect(),
    };
    if !a.json {
        println!(
            "{:<24} {:>12} {:>12} {:>12} {:>10}  work",
            "item", "median", "min", "max", "runs"
        );
    }
    for item in chosen {
        let mut work = (item.setup)(&ctx);
        let s = measure(
            &mut *work,
            item.per_call,
            Duration::from_secs_f64(a.seconds),
        );
        if a.json {
            println!(
                "{}",
                serde_json::json!({
                    "name": item.name,
                    "median_s": s.median,
                    "min_s": s.min,
                    "max_s": s.max,
                    "runs": s.runs,
                })
            );
        } else {
            println!(
                "{:<24} {:>12} {:>12} {:>12} {:>10}  {}",
                item.name,
                human(s.median),
                human(s.min),
                human(s.max),
                s.runs,
                item.what
            );
        }
    }
    Ok(())
}
