//! `sismo study`: a controller's robustness before the table moves.

use crate::cli::error::{lab, user};
use crate::cli::prepare::rig_for;
use crate::cli::prepare::{design_on_twin, load_design};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_lab::controllers::commanded_generator;
use sismo_lab::documents::{StudyDocument, write_json, write_text};
use sismo_lab::procedure::DesignSettings;
use sismo_lab::reference::{build, check_against};
use sismo_lab::study_file::{StudyFile, StudyRun};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A matrix of controllers × references × rig variants, where the design is made
/// once on the nominal rig and played on every variant: "does my design survive a
/// heavier specimen or warm oil?". Each case is an offline run on the variant's
/// twin; the cases run on every core (--threads) and give the same study.json
/// whatever the thread count.
///
/// Without --study it runs the default study: the design of the nominal rig
/// (--design, else one made on the rig's twin); tvc, ffinv, proposed and
/// precision; random 2–45 Hz 0.5 g 10 s and El Centro ×0.5 at 0.5 g; the nominal
/// rig (variant 0) and --variants variants drawn uniformly (seed 1) over ranges
/// around the nominal rig: payload_kg its own ± half the moving mass (not below
/// 0), specimen_mass_kg 0 to 0.4 of the moving mass, bulk_modulus_scale 0.7–1.1,
/// friction_scale 0.5–2, valve_bandwidth_scale 0.7–1.3, sensor_noise_scale 0.5–3.
/// A study file's range that leaves the nominal value out is warned about.
///
/// A study file (TOML) sets any of: `controllers = ["tvc", …]`, `variants = N`,
/// `seed = S`, `noise_seed = S`, `[[reference]]` tables (`name`, and the reference
/// options of `sismo run`: `reference`, `band`, `peak`, `rms`, `duration`,
/// `frequency`, `time_scale`, `seed`, `units`; a file is found beside the study file), and
/// either `[ranges]` (parameter = [lo, hi], drawn) or `[grid]` (parameter = [v1,
/// v2, …], every combination). Parameters: payload_kg, specimen_mass_kg,
/// bulk_modulus_scale, friction_scale, valve_bandwidth_scale, sensor_noise_scale.
///
/// Writes DIR/study.json (every case, and per controller and reference the
/// nominal, median and worst index and the variants where it went unstable or hit
/// a limit), DIR/study.csv (one row per case) and DIR/study_<reference>.png|svg
/// (each controller's index across the variants).
///
/// On a cluster: --shard K/N runs every N-th case (a Slurm job array, GNU parallel
/// run one shard each), and `sismo study --merge DIR1 DIR2 … --out DIR` joins the
/// shards into the study one machine would have written.
///
/// Examples: sismo study --variants 16 --out runs/study;
/// sismo study --study heavy.toml --design design.json --threads 2 --out runs/heavy;
/// sismo study --shard 1/4 --out s1 … then sismo study --merge s1 s2 s3 s4 --out all
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Study file (TOML, see above) [default: the default study].
    #[arg(long, value_name = "FILE.toml")]
    study: Option<PathBuf>,
    /// Variants drawn over the ranges, beside the nominal rig (the study file's
    /// `variants` if it sets one).
    #[arg(long, value_name = "N")]
    variants: Option<usize>,
    /// Threads (0: every core).
    #[arg(long, value_name = "N", default_value_t = 0)]
    threads: usize,
    /// Run only shard K of N (every N-th case from the K-th, K from 1).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Join the study.json of shard folders into one study (nothing is run).
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with_all = ["study", "shard", "design", "rig", "variants"])]
    merge: Vec<PathBuf>,
    /// Design file of the nominal rig [default: design on the nominal twin first].
    #[arg(long, value_name = "FILE.json")]
    design: Option<PathBuf>,
    /// Play a design made on another table than the nominal rig (moving mass,
    /// valve or oil-column frequency more than 10 % away), with a warning in the
    /// console and in study.json [default: refused].
    #[arg(long)]
    allow_other_rig: bool,
    /// The nominal rig [default: the design's twin, else the embedded one].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// `K/N` with 1 ≤ K ≤ N.
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || user(format!("--shard '{s}': give K/N with 1 ≤ K ≤ N, e.g. 2/8"));
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

pub fn run(a: Args) -> Result<()> {
    if !a.merge.is_empty() {
        return merge(&a.merge, &a.out);
    }
    let t0 = Instant::now();
    let (file, dir) = match &a.study {
        Some(p) => StudyFile::read(p).map_err(lab)?,
        None => (StudyFile::default_study(), PathBuf::new()),
    };
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    // The nominal rig and its design.
    let loaded = a.design.as_deref().map(load_design).transpose()?;
    let (nominal, rig_desc) = rig_for(a.rig.as_deref(), loaded.as_ref())?;
    let plan = file.plan(a.variants, &nominal).map_err(lab)?;
    let mut warnings = match &loaded {
        Some(d) => sismo_lab::session::check_rig(
            d,
            &nominal,
            &rig_desc,
            if a.allow_other_rig {
                sismo_lab::session::RigCheck::Warn
            } else {
                sismo_lab::session::RigCheck::Refuse
            },
        )
        .map_err(lab)?,
        None => Vec::new(),
    };
    warnings.extend(plan.warnings.iter().cloned());
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let settings = DesignSettings::default();
    let fs = nominal.simulation.sample_rate_hz;
    let mut references = Vec::new();
    for r in &plan.references {
        // Every controller's commanded motion must fit the rig.
        let gens: Vec<_> = plan
            .controllers
            .iter()
            .map(|k| {
                commanded_generator(
                    loaded.as_ref().map_or(settings.gsig, |d| d.tvc.gsig),
                    loaded
                        .as_ref()
                        .map_or(settings.generator_inverse, |d| d.generator_inverse),
                    *k,
                )
            })
            .collect();
        let built = r
            .spec(&dir)
            .and_then(|spec| build(&spec, fs))
            .and_then(|b| check_against(&nominal.limits, fs, &b, &gens).map(|_| b))
            .map_err(|e| user(format!("study: reference '{}': {}", r.name, lab(e))))?;
        for n in &built.notes {
            eprintln!("note: {n}");
        }
        references.push(built);
    }
    std::fs::create_dir_all(&a.out).map_err(|e| {
        user(format!(
            "cannot create output folder {}: {e}",
            a.out.display()
        ))
    })?;
    let (design, design_desc) = match (loaded, &a.design) {
        (Some(d), Some(p)) => (d, p.display().to_string()),
        _ => {
            eprintln!("no --design given: designing on the nominal twin of {rig_desc} first");
            let d = design_on_twin(&nominal, &rig_desc, &settings)?.design;
            let saved = a.out.join("design.json");
            d.save(&saved).map_err(lab)?;
            (d, saved.display().to_string())
        }
    };
    let total = plan.cases();
    let played = match shard {
        Some((k, n)) => (0..total).filter(|i| i % n == k - 1).count(),
        None => total,
    };
    let bar = indicatif::ProgressBar::new(played as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} cases, {elapsed} (about {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix("study");
    let doc = plan
        .run(
            StudyRun {
                nominal: &nominal,
                rig: rig_desc,
                design: &design,
                design_desc,
                references,
                shard,
                threads: a.threads,
                warnings,
            },
            &|| bar.inc(1),
        )
        .map_err(lab)?;
    bar.finish_and_clear();
    write_study(&a.out, &doc)?;
    println!(
        "{} of {total} cases ({} variants × {} references × {} controllers) in {:.1} s on {} threads; wrote {}/study.json, study.csv, study_*.png|svg",
        played,
        plan.variants.len(),
        plan.references.len(),
        plan.controllers.len(),
        t0.elapsed().as_secs_f64(),
        if a.threads == 0 {
            rayon::current_num_threads()
        } else {
            a.threads
        },
        a.out.display()
    );
    Ok(())
}

/// Writes study.json, study.csv and one figure per reference, and says each
/// controller's spread and what broke.
fn write_study(out: &Path, doc: &StudyDocument) -> Result<()> {
    write_json(&out.join("study.json"), doc).map_err(lab)?;
    write_text(&out.join("study.csv"), &doc.csv()).map_err(lab)?;
    sismo_report::study::figures(out, doc)?;
    // What a reader needs at once: each controller's spread, and what broke.
    let describe = |id: usize| -> String {
        let parts: Vec<String> = doc
            .study
            .variants
            .get(id)
            .map(|x| {
                x.values
                    .iter()
                    .map(|(k, x)| format!("{k} {x:.3}"))
                    .collect()
            })
            .unwrap_or_default();
        if parts.is_empty() {
            format!("variant {id}, nominal")
        } else {
            format!("variant {id}: {}", parts.join(", "))
        }
    };
    let p = |v: Option<f64>| {
        v.map(|x| format!("{:.2} %", 100.0 * x))
            .unwrap_or_else(|| "–".into())
    };
    for s in &doc.summary {
        println!(
            "{} / {}: nominal {}, median {}, worst {} ({}){}{}",
            s.reference,
            s.controller,
            p(s.nominal),
            p(s.median),
            p(s.worst),
            describe(s.worst_variant.unwrap_or(0)),
            match s.unstable_or_failed.len() {
                0 => String::new(),
                n => format!("; {n} unstable or failed"),
            },
            match s.limits_hit.len() {
                0 => String::new(),
                n => format!("; a limit hit on {n} variants"),
            },
        );
        for f in &s.unstable_or_failed {
            println!("    {} — {}", describe(f.variant), f.what);
        }
    }
    Ok(())
}

/// `--merge`: the shards' cases joined into the study one run would have written.
fn merge(dirs: &[PathBuf], out: &Path) -> Result<()> {
    let shards = dirs
        .iter()
        .map(|d| {
            let p = d.join("study.json");
            StudyDocument::read(&p).map(|doc| (p.display().to_string(), doc))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| user(format!("--merge: {e}")))?;
    let doc = StudyDocument::merge(shards).map_err(|e| user(format!("--merge: {e}")))?;
    std::fs::create_dir_all(out).map_err(|e| {
        user(format!(
            "cannot create output folder {}: {e}",
            out.display()
        ))
    })?;
    write_study(out, &doc)?;
    println!(
        "merged {} shards: wrote {}/study.json, study.csv, study_*.png|svg",
        dirs.len(),
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_parsed_and_checked() {
        assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
        for bad in ["0/4", "5/4", "a/b", "3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
