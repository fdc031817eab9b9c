//! `sismo study`: a controller's robustness before the table moves.

use crate::cli::error::{lab, user};
use crate::cli::prepare::{checked_reference, rig_for};
use crate::cli::prepare::{design_on_twin, load_design};
use crate::reference_io::RefArgs;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde::Deserialize;
use sismo_lab::controllers::{ControllerKind, available, commanded_generator};
use sismo_lab::documents::{
    CaseRow, NamedReference, StudyDocument, StudyHeader, UnstableWhen, parameter_docs, write_json,
    write_text,
};
use sismo_lab::procedure::DesignSettings;
use sismo_lab::study::{
    Variant, apply, default_ranges, draw_variants, grid_variants, matrix, run_cases,
};
use std::collections::BTreeMap;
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
/// rig (variant 0) and --variants variants drawn uniformly (seed 1) over
/// payload_kg 0–300, specimen_mass_kg 0–200, bulk_modulus_scale 0.7–1.1,
/// friction_scale 0.5–2, valve_bandwidth_scale 0.7–1.3, sensor_noise_scale 0.5–3.
///
/// A study file (TOML) sets any of: `controllers = ["tvc", …]`, `variants = N`,
/// `seed = S`, `noise_seed = S`, `[[reference]]` tables (`name`, and the reference
/// options of `sismo run`: `reference`, `band`, `peak`, `rms`, `duration`,
/// `frequency`, `time_scale`, `seed`; a file is found beside the study file), and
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
    /// The nominal rig [default: the design's twin, else the embedded one].
    #[arg(long, value_name = "FILE.toml")]
    rig: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// A study file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    controllers: Option<Vec<String>>,
    variants: Option<usize>,
    seed: Option<u64>,
    noise_seed: Option<u64>,
    #[serde(default)]
    reference: Vec<RefSpec>,
    ranges: Option<BTreeMap<String, [f64; 2]>>,
    grid: Option<BTreeMap<String, Vec<f64>>>,
}

/// A reference of a study file: a name and `sismo run`'s options.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RefSpec {
    name: String,
    reference: String,
    band: Option<String>,
    peak: Option<f64>,
    rms: Option<f64>,
    duration: Option<f64>,
    frequency: Option<f64>,
    time_scale: Option<f64>,
    seed: Option<u64>,
}

impl RefSpec {
    /// `sismo run`'s options, a file found beside the study file.
    fn args(&self, dir: &Path) -> RefArgs {
        let beside = dir.join(&self.reference);
        RefArgs {
            reference: if beside.is_file() {
                beside.display().to_string()
            } else {
                self.reference.clone()
            },
            band: self.band.clone().unwrap_or_else(|| "2,45".into()),
            peak: self.peak,
            rms: self.rms,
            duration: self.duration.unwrap_or(10.0),
            frequency: self.frequency.unwrap_or(10.0),
            time_scale: self.time_scale.unwrap_or(1.0),
            seed: self.seed.unwrap_or(1),
        }
    }
}

/// The default study's references and ranges.
fn default_study() -> StudyFile {
    let r = |name: &str, reference: &str, time_scale: f64| RefSpec {
        name: name.into(),
        reference: reference.into(),
        band: Some("2,45".into()),
        peak: Some(0.5),
        rms: None,
        duration: Some(10.0),
        frequency: None,
        time_scale: Some(time_scale),
        seed: Some(1),
    };
    StudyFile {
        controllers: Some(
            ["tvc", "ffinv", "proposed", "precision"]
                .map(String::from)
                .to_vec(),
        ),
        variants: Some(16),
        seed: Some(1),
        noise_seed: Some(7),
        reference: vec![r("random", "random", 1.0), r("elcentro", "elcentro", 0.5)],
        ranges: Some(default_ranges()),
        grid: None,
    }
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

/// What a study file (or the default study) asks: the controllers, the
/// references and the variants, checked.
struct Plan {
    controllers: Vec<ControllerKind>,
    refs: Vec<RefSpec>,
    variants: Vec<Variant>,
}

/// The study's plan from its file and `--variants`.
fn plan(file: &StudyFile, variants_asked: Option<usize>) -> Result<Plan> {
    let defaults = default_study();
    let controllers: Vec<ControllerKind> = file
        .controllers
        .clone()
        .or(defaults.controllers)
        .unwrap_or_default()
        .iter()
        .map(|c| {
            ControllerKind::parse(c).map_err(|e| user(format!("study: controller '{c}': {e}")))
        })
        .collect::<Result<_>>()?;
    if controllers.is_empty() {
        return Err(user("study: no controllers"));
    }
    let refs = if file.reference.is_empty() {
        defaults.reference
    } else {
        file.reference.clone()
    };
    for (i, r) in refs.iter().enumerate() {
        if refs[..i].iter().any(|o| o.name == r.name) || r.name.is_empty() {
            return Err(user(format!(
                "study: the reference name '{}' is empty or given twice; name each [[reference]] once",
                r.name
            )));
        }
    }
    let n = variants_asked.or(file.variants).unwrap_or(16);
    if n > 10_000 {
        return Err(user(format!("--variants: at most 10000, got {n}")));
    }
    let variants = match (&file.ranges, &file.grid) {
        (Some(_), Some(_)) => {
            return Err(user("study: give [ranges] or [grid], not both"));
        }
        (_, Some(g)) => grid_variants(g).map_err(lab)?,
        (Some(r), None) => draw_variants(r, n, file.seed.unwrap_or(1)).map_err(lab)?,
        (None, None) => draw_variants(
            defaults
                .ranges
                .as_ref()
                .expect("the default study has ranges"),
            n,
            file.seed.unwrap_or(1),
        )
        .map_err(lab)?,
    };
    if variants.len() > 10_001 {
        return Err(user(format!(
            "study: the grid makes {} variants; at most 10000",
            variants.len() - 1
        )));
    }
    Ok(Plan {
        controllers,
        refs,
        variants,
    })
}

pub fn run(a: Args) -> Result<()> {
    if !a.merge.is_empty() {
        return merge(&a.merge, &a.out);
    }
    let t0 = Instant::now();
    let (file, dir) = match &a.study {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| user(format!("cannot read {}: {e}", p.display())))?;
            let f: StudyFile =
                toml::from_str(&text).map_err(|e| user(format!("{}: {e}", p.display())))?;
            (f, p.parent().map(Path::to_path_buf).unwrap_or_default())
        }
        None => (default_study(), PathBuf::new()),
    };
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let Plan {
        controllers,
        refs,
        variants,
    } = plan(&file, a.variants)?;
    // The nominal rig and its design.
    let loaded = a.design.as_deref().map(load_design).transpose()?;
    let (nominal, rig_desc) = rig_for(a.rig.as_deref(), loaded.as_ref())?;
    let rigs: Vec<_> = variants
        .iter()
        .map(|v| apply(&nominal, v))
        .collect::<Result<_, _>>()
        .map_err(lab)?;
    let settings = DesignSettings::default();
    let mut references = Vec::new();
    let mut ref_docs = Vec::new();
    for r in &refs {
        let gens: Vec<_> = controllers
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
        let (built, _) = checked_reference(&nominal, &r.args(&dir), &gens)
            .map_err(|e| user(format!("study: reference '{}': {e}", r.name)))?;
        ref_docs.push(NamedReference {
            name: r.name.clone(),
            description: built.description,
        });
        references.push(built.values);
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
    let offered = available(&design);
    if let Some(k) = controllers.iter().find(|k| !offered.contains(k)) {
        return Err(user(format!(
            "study: the design offers no {} (it offers {})",
            k.name(),
            offered
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let fs = nominal.simulation.sample_rate_hz;
    if (design.fs - fs).abs() > 1e-9 * fs {
        return Err(user(format!(
            "the design is for {} Hz but the rig runs at {fs} Hz; make a design for this rig",
            design.fs
        )));
    }
    let all = matrix(variants.len(), references.len(), &controllers);
    let total = all.len();
    let cases: Vec<_> = match shard {
        Some((k, n)) => all.into_iter().filter(|c| c.index % n == k - 1).collect(),
        None => all,
    };
    let noise_seed = file.noise_seed.unwrap_or(7);
    let bar = indicatif::ProgressBar::new(cases.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} cases, {elapsed} (about {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix("study");
    let results = run_cases(
        &design,
        &rigs,
        &references,
        &cases,
        a.threads,
        noise_seed,
        &|| bar.inc(1),
    )
    .map_err(lab)?;
    bar.finish_and_clear();
    let names: Vec<String> = refs.iter().map(|r| r.name.clone()).collect();
    let study = StudyHeader {
        rig: rig_desc,
        design: design_desc,
        controllers: controllers.iter().map(|k| k.name().to_string()).collect(),
        references: ref_docs,
        parameters: parameter_docs(),
        variants,
        noise_seed,
        cases: total,
        unstable_when: UnstableWhen::library(),
    };
    let rows: Vec<CaseRow> = results.iter().map(|r| CaseRow::of(r, &names)).collect();
    let n_variants = study.variants.len();
    write_study(&a.out, &StudyDocument::new(study, rows, a.shard.clone()))?;
    println!(
        "{} of {total} cases ({} variants × {} references × {} controllers) in {:.1} s on {} threads; wrote {}/study.json, study.csv, study_*.png|svg",
        cases.len(),
        n_variants,
        references.len(),
        controllers.len(),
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

    #[test]
    fn the_default_study_names_only_known_parameters() {
        let d = default_study();
        let v = draw_variants(d.ranges.as_ref().unwrap(), 3, 1).unwrap();
        assert_eq!(v.len(), 4);
        assert!(v[0].values.is_empty());
        for (k, [lo, hi]) in d.ranges.unwrap() {
            for x in &v[1..] {
                assert!((lo..=hi).contains(&x.values[&k]), "{k}");
            }
        }
    }
}
