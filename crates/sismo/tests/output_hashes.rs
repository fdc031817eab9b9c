//! The outputs of `sismo design`, `run`, `iterate`, `study`, `rt --io twin` and
//! `experiment` on fixed seeds, held to the hashes recorded in
//! `tests/golden/output-hashes.txt`: a change of the code's structure must leave
//! every figure, recording and document as it was. A change that is meant to move a
//! figure updates the file in a commit of its own that says why
//! (`SISMO_UPDATE_HASHES=1 cargo test --release -p sismo --test output_hashes`).
//!
//! What is hashed: every SVG byte for byte, every CSV without the real-time loop's
//! timing columns (`late_us`, `work_us`), and every JSON document with the
//! fields that depend on the clock or the machine left out (the loop's lateness, the
//! real-time grants, the recorder's flush count, timings, the version). The
//! real-time run is compared only when its loop never overran: an overrun moves the
//! soft start on the clock, so that run would differ by design.

mod common;

use common::{ok, sismo};
use std::collections::BTreeMap;
use std::path::Path;

/// Fields that depend on the clock or the machine, at any depth.
const VOLATILE: &[&str] = &[
    "jitter_us",
    "realtime",
    "recorder",
    "timings_s",
    "sismo_version",
    "elapsed_s",
    "started_utc",
    "date",
    "command_line",
    "wait",
    "work_us",
    "start_unix_s",
];

/// Columns of a real-time recording that hold the loop's timing.
const TIMING_COLUMNS: &[&str] = &["late_us", "work_us"];

/// A CSV without its timing columns.
fn without_timing(text: &str) -> Vec<u8> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let keep: Vec<bool> = header.iter().map(|h| !TIMING_COLUMNS.contains(h)).collect();
    let mut out = Vec::with_capacity(text.len());
    for line in std::iter::once(header.join(",")).chain(lines.map(String::from)) {
        let cells: Vec<&str> = line
            .split(',')
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(c, _)| c)
            .collect();
        out.extend_from_slice(cells.join(",").as_bytes());
        out.push(b'\n');
    }
    out
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn strip(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            for k in VOLATILE {
                m.remove(*k);
            }
            m.values_mut().for_each(strip);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

/// Hashes of every CSV, SVG and JSON file under `dir`, keyed by `label/relative path`.
fn hash_folder(dir: &Path, label: &str, out: &mut BTreeMap<String, String>) {
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
            let bytes = match ext {
                "csv" => without_timing(&std::fs::read_to_string(&p).unwrap()),
                "svg" => std::fs::read(&p).unwrap(),
                "json" => {
                    let mut v: serde_json::Value =
                        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                    strip(&mut v);
                    serde_json::to_vec(&v).unwrap()
                }
                _ => continue,
            };
            let rel = p.strip_prefix(dir).unwrap().display().to_string();
            out.insert(format!("{label}/{rel}"), format!("{:016x}", fnv1a(&bytes)));
        }
    }
}

#[test]
fn outputs_on_fixed_seeds_are_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut hashes = BTreeMap::new();
    let o = sismo(&["design", "--out", "design/design.json"], d);
    ok(&o, "design");
    hash_folder(&d.join("design"), "design", &mut hashes);
    let runs: &[(&str, &[&str])] = &[
        (
            "run",
            &[
                "run",
                "--design",
                "design/design.json",
                "--controller",
                "precision",
                "--reference",
                "elcentro",
                "--time-scale",
                "0.5",
                "--peak",
                "0.3",
                "--out",
                "run",
            ],
        ),
        (
            "run-designed",
            &[
                "run",
                "--controller",
                "proposed",
                "--reference",
                "random",
                "--duration",
                "4",
                "--seed",
                "3",
                "--noise-seed",
                "11",
                "--out",
                "run-designed",
            ],
        ),
        (
            "iterate",
            &[
                "iterate",
                "--design",
                "design/design.json",
                "--iterations",
                "2",
                "--reference",
                "northridge",
                "--time-scale",
                "0.5",
                "--peak",
                "0.4",
                "--out",
                "iterate",
            ],
        ),
        (
            "study",
            &[
                "study",
                "--design",
                "design/design.json",
                "--variants",
                "3",
                "--threads",
                "2",
                "--out",
                "study",
            ],
        ),
        ("experiment", &["experiment", "--out", "experiment"]),
    ];
    for (label, args) in runs {
        let o = sismo(args, d);
        ok(&o, label);
        hash_folder(&d.join(label), label, &mut hashes);
    }
    // Real time on the in-process twin: compared when no tick overran.
    let o = sismo(
        &[
            "rt",
            "--io",
            "twin",
            "--design",
            "design/design.json",
            "--controller",
            "proposed",
            "--reference",
            "random",
            "--duration",
            "2",
            "--overruns",
            "record",
            "--out",
            "rt",
        ],
        d,
    );
    ok(&o, "rt");
    let rt = common::json(&d.join("rt/summary.json"));
    let overruns = rt["jitter_us"]["overruns"].as_u64().unwrap();
    let golden_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/output-hashes.txt");
    let golden: BTreeMap<String, String> = std::fs::read_to_string(&golden_path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| l.split_once(' '))
        .map(|(k, v)| (k.to_string(), v.trim().to_string()))
        .collect();
    if overruns == 0 {
        hash_folder(&d.join("rt"), "rt", &mut hashes);
    } else {
        eprintln!("rt overran {overruns} times on this machine: its outputs are not compared");
        for (k, v) in &golden {
            if k.starts_with("rt/") {
                hashes.insert(k.clone(), v.clone());
            }
        }
    }
    if std::env::var_os("SISMO_UPDATE_HASHES").is_some() {
        assert_eq!(
            overruns, 0,
            "the real-time run overran: record the hashes on a quiet machine"
        );
        let mut text = String::from(
            "# Output hashes of tests/output_hashes.rs (FNV-1a 64 of the bytes; JSON without its clock fields).\n",
        );
        for (k, v) in &hashes {
            text.push_str(&format!("{k} {v}\n"));
        }
        std::fs::write(&golden_path, text).unwrap();
        return;
    }
    let mut diffs = Vec::new();
    for (k, v) in &hashes {
        match golden.get(k) {
            Some(g) if g == v => {}
            Some(g) => diffs.push(format!("{k}: {v}, recorded {g}")),
            None => diffs.push(format!("{k}: {v}, not recorded")),
        }
    }
    for k in golden.keys().filter(|k| !hashes.contains_key(*k)) {
        diffs.push(format!("{k}: recorded but no longer written"));
    }
    assert!(
        diffs.is_empty(),
        "{} outputs changed:\n{}",
        diffs.len(),
        diffs.join("\n")
    );
    assert!(hashes.len() > 50, "only {} files hashed", hashes.len());
}
