//! `sismo study`: a controller's robustness before the table moves.

use crate::cli::error::{lab, user};
use crate::cli::prepare::{checked_reference, rig_for};
use crate::cli::prepare::{design_on_twin, load_design};
use crate::model_io::write_text;
use crate::reference_io::RefArgs;
use anyhow::Result;
use clap::Args as ClapArgs;
use serde::Deserialize;
use serde_json::{Value, json};
use sismo_lab::controllers::{ControllerKind, available, commanded_generator};
use sismo_lab::procedure::DesignSettings;
use sismo_lab::study::{
    PARAMETERS, apply, default_ranges, draw_variants, grid_variants, matrix, run_cases,
};
use sismo_report::figures::{self as plots, Line};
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
    let defaults = default_study();
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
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
    let n = a.variants.or(file.variants).unwrap_or(16);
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
    let mut ref_json = Vec::new();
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
        ref_json.push(json!({"name": r.name, "description": built.description}));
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
    let study = json!({
        "rig": rig_desc,
        "design": design_desc,
        "controllers": controllers.iter().map(|k| k.name()).collect::<Vec<_>>(),
        "references": ref_json,
        "parameters": PARAMETERS.iter().map(|(n, w)| json!({"name": n, "what": w})).collect::<Vec<_>>(),
        "variants": variants,
        "noise_seed": noise_seed,
        "cases": total,
        "unstable_when": {"peak_over_reference_peak": sismo_lab::study::UNSTABLE_GROWTH, "rms_index_over": sismo_lab::study::UNSTABLE_INDEX},
    });
    let names: Vec<String> = refs.iter().map(|r| r.name.clone()).collect();
    let case_json: Vec<Value> = results
        .iter()
        .map(|r| {
            let s = r.summary.as_ref();
            json!({
                "index": r.case.index,
                "variant": r.case.variant,
                "reference": names[r.case.reference],
                "controller": r.case.controller.name(),
                "rms_index": s.and_then(|s| s.rms_index),
                "rms_index_true": s.and_then(|s| s.rms_index_true_accel),
                "peak_error": s.and_then(|s| s.metrics.peak_error),
                "srs_within_10pct": s.and_then(|s| s.metrics.srs_within_10pct),
                "psd_within_3db": s.and_then(|s| s.metrics.psd_within_3db),
                "limits_exceeded": r.limits(),
                "failure": r.failure,
            })
        })
        .collect();
    write_study(&a.out, &study, case_json, a.shard.as_deref())?;
    println!(
        "{} of {total} cases ({} variants × {} references × {} controllers) in {:.1} s on {} threads; wrote {}/study.json, study.csv, study_*.png|svg",
        cases.len(),
        variants.len(),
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

/// The summary of one controller on one reference over the variants it ran on.
fn summarise(study: &Value, cases: &[Value]) -> Vec<Value> {
    let mut out = Vec::new();
    let controllers = study["controllers"].as_array().cloned().unwrap_or_default();
    let references = study["references"].as_array().cloned().unwrap_or_default();
    for r in &references {
        for c in &controllers {
            let mine: Vec<&Value> = cases
                .iter()
                .filter(|x| x["reference"] == r["name"] && x["controller"] == *c)
                .collect();
            if mine.is_empty() {
                continue;
            }
            let mut idx: Vec<(f64, u64)> = mine
                .iter()
                .filter(|x| x["failure"].is_null())
                .filter_map(|x| Some((x["rms_index"].as_f64()?, x["variant"].as_u64()?)))
                .collect();
            idx.sort_by(|a, b| a.0.total_cmp(&b.0));
            let nominal = mine
                .iter()
                .find(|x| x["variant"] == 0)
                .and_then(|x| x["rms_index"].as_f64());
            let failures: Vec<Value> = mine
                .iter()
                .filter(|x| !x["failure"].is_null())
                .map(|x| json!({"variant": x["variant"], "what": x["failure"]}))
                .collect();
            let limits: Vec<Value> = mine
                .iter()
                .filter(|x| {
                    x["limits_exceeded"]
                        .as_array()
                        .is_some_and(|l| !l.is_empty())
                })
                .map(|x| json!({"variant": x["variant"], "limits": x["limits_exceeded"]}))
                .collect();
            out.push(json!({
                "reference": r["name"],
                "controller": c,
                "cases": mine.len(),
                "nominal": nominal,
                "median": idx.get(idx.len() / 2).map(|v| v.0),
                "worst": idx.last().map(|v| v.0),
                "worst_variant": idx.last().map(|v| v.1),
                "unstable_or_failed": failures,
                "limits_hit": limits,
            }));
        }
    }
    out
}

/// Writes study.json, study.csv and one figure per reference.
fn write_study(out: &Path, study: &Value, cases: Vec<Value>, shard: Option<&str>) -> Result<()> {
    let summary = summarise(study, &cases);
    let doc = json!({
        "sismo_version": env!("CARGO_PKG_VERSION"),
        "study": study,
        "shard": shard,
        "summary": summary,
        "cases": cases,
    });
    write_text(
        &out.join("study.json"),
        &serde_json::to_string_pretty(&doc)?,
    )?;
    // One row per case, the variant's parameters spelled out.
    let params: Vec<&str> = PARAMETERS.iter().map(|(n, _)| *n).collect();
    let variants = study["variants"].as_array().cloned().unwrap_or_default();
    let mut csv = String::from("index,variant,reference,controller");
    for p in &params {
        csv.push(',');
        csv.push_str(p);
    }
    csv.push_str(",rms_index,rms_index_true,peak_error,srs_within_10pct,psd_within_3db,limits_exceeded,failure\n");
    let cell = |v: &Value| match v {
        Value::Null => String::new(),
        Value::String(s) => format!("\"{}\"", s.replace('"', "\"\"")),
        other => other.to_string(),
    };
    for c in &cases {
        let v = c["variant"].as_u64().unwrap_or(0) as usize;
        let values = variants.get(v).map(|x| &x["values"]);
        csv.push_str(&format!(
            "{},{},{},{}",
            c["index"],
            v,
            cell(&c["reference"]),
            cell(&c["controller"])
        ));
        for p in &params {
            csv.push(',');
            csv.push_str(&values.map(|x| cell(&x[*p])).unwrap_or_default());
        }
        let limits: Vec<String> = c["limits_exceeded"]
            .as_array()
            .map(|l| {
                l.iter()
                    .filter_map(|x| x.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        csv.push_str(&format!(
            ",{},{},{},{},{},{},{}\n",
            cell(&c["rms_index"]),
            cell(&c["rms_index_true"]),
            cell(&c["peak_error"]),
            cell(&c["srs_within_10pct"]),
            cell(&c["psd_within_3db"]),
            cell(&json!(limits.join("; "))),
            cell(&c["failure"]),
        ));
    }
    write_text(&out.join("study.csv"), csv.trim_end_matches('\n'))?;
    // Each controller's index across the variants, one figure per reference.
    for r in study["references"].as_array().into_iter().flatten() {
        let name = r["name"].as_str().unwrap_or("reference");
        let mut series: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        let left_out = cases
            .iter()
            .filter(|x| x["reference"] == r["name"] && !x["failure"].is_null())
            .count();
        for c in study["controllers"].as_array().into_iter().flatten() {
            let (x, y): (Vec<f64>, Vec<f64>) = cases
                .iter()
                .filter(|x| {
                    x["reference"] == r["name"] && x["controller"] == *c && x["failure"].is_null()
                })
                .filter_map(|x| Some((x["variant"].as_f64()?, 100.0 * x["rms_index"].as_f64()?)))
                .unzip();
            if !x.is_empty() {
                series.push((c.as_str().unwrap_or("").to_string(), x, y));
            }
        }
        if series.is_empty() {
            continue;
        }
        let lines: Vec<Line> = series
            .iter()
            .map(|(n, x, y)| Line { name: n, x, y })
            .collect();
        let stem: String = name
            .chars()
            .map(|ch| {
                if ch.is_ascii_alphanumeric() || ch == '-' {
                    ch
                } else {
                    '_'
                }
            })
            .collect();
        plots::lines(
            &out.join(format!("study_{stem}")),
            &if left_out == 0 {
                format!("{name}: RMS index on each rig variant (0 = nominal)")
            } else {
                format!(
                    "{name}: RMS index per rig variant (0 = nominal; {left_out} unstable left out)"
                )
            },
            "variant",
            "RMS index (eq. 27, measured), %",
            &lines,
        )?;
    }
    // What a reader needs at once: each controller's spread, and what broke.
    let describe = |v: &Value| -> String {
        let id = v.as_u64().unwrap_or(0) as usize;
        let vals = variants
            .get(id)
            .map(|x| x["values"].clone())
            .unwrap_or(Value::Null);
        let parts: Vec<String> = vals
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, x)| format!("{k} {:.3}", x.as_f64().unwrap_or(f64::NAN)))
                    .collect()
            })
            .unwrap_or_default();
        if parts.is_empty() {
            format!("variant {id}, nominal")
        } else {
            format!("variant {id}: {}", parts.join(", "))
        }
    };
    for s in &summary {
        let p = |v: &Value| {
            v.as_f64()
                .map(|x| format!("{:.2} %", 100.0 * x))
                .unwrap_or_else(|| "–".into())
        };
        println!(
            "{} / {}: nominal {}, median {}, worst {} ({}){}{}",
            s["reference"].as_str().unwrap_or(""),
            s["controller"].as_str().unwrap_or(""),
            p(&s["nominal"]),
            p(&s["median"]),
            p(&s["worst"]),
            describe(&s["worst_variant"]),
            match s["unstable_or_failed"].as_array().map(Vec::len) {
                Some(0) | None => String::new(),
                Some(n) => format!("; {n} unstable or failed"),
            },
            match s["limits_hit"].as_array().map(Vec::len) {
                Some(0) | None => String::new(),
                Some(n) => format!("; a limit hit on {n} variants"),
            },
        );
        for f in s["unstable_or_failed"].as_array().into_iter().flatten() {
            println!(
                "    {} — {}",
                describe(&f["variant"]),
                f["what"].as_str().unwrap_or("")
            );
        }
    }
    Ok(())
}

/// `--merge`: the shards' cases joined into the study one run would have written.
fn merge(dirs: &[PathBuf], out: &Path) -> Result<()> {
    let mut study: Option<Value> = None;
    let mut cases: Vec<Value> = Vec::new();
    for d in dirs {
        let p = d.join("study.json");
        let text = std::fs::read_to_string(&p)
            .map_err(|e| user(format!("--merge: cannot read {}: {e}", p.display())))?;
        let doc: Value = serde_json::from_str(&text)
            .map_err(|e| user(format!("--merge: {}: {e}", p.display())))?;
        match &study {
            None => study = Some(doc["study"].clone()),
            Some(s) if *s != doc["study"] => {
                return Err(user(format!(
                    "--merge: {} is a shard of another study (its rig, design, references, controllers or variants differ)",
                    p.display()
                )));
            }
            Some(_) => {}
        }
        cases.extend(doc["cases"].as_array().cloned().unwrap_or_default());
    }
    let study = study.ok_or_else(|| user("--merge: no folders given"))?;
    cases.sort_by_key(|c| c["index"].as_u64().unwrap_or(u64::MAX));
    let total = study["cases"].as_u64().unwrap_or(0) as usize;
    for (i, c) in cases.iter().enumerate() {
        if c["index"].as_u64() != Some(i as u64) {
            return Err(user(format!(
                "--merge: case {i} is {} (a shard is missing or given twice); merge every shard once",
                if c["index"].as_u64().is_some_and(|x| (x as usize) < i) {
                    "given twice"
                } else {
                    "missing"
                }
            )));
        }
    }
    if cases.len() != total {
        return Err(user(format!(
            "--merge: {} of the study's {total} cases; a shard is missing",
            cases.len()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| {
        user(format!(
            "cannot create output folder {}: {e}",
            out.display()
        ))
    })?;
    write_study(out, &study, cases, None)?;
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
