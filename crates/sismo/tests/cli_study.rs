//! `sismo study` through the real binary: the same study.json on one thread or two,
//! shards that merge into the whole, and study files that are refused clearly.

mod common;
use common::*;

const STUDY: &str = r#"
controllers = ["tvc", "ffinv"]
variants = 3
seed = 5

[[reference]]
name = "random"
reference = "random"
band = "2,45"
peak = 0.4
duration = 3

[[reference]]
name = "sine"
reference = "sine"
frequency = 5
peak = 0.3
duration = 2

[ranges]
payload_kg = [0, 300]
friction_scale = [0.5, 2]
"#;

#[test]
fn a_study_is_the_same_on_one_thread_or_two_and_its_shards_merge_into_it() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "30", "d.json");
    std::fs::write(d.join("s.toml"), STUDY).unwrap();
    let study = |extra: &[&str], out: &str| {
        let mut args = vec![
            "study", "--study", "s.toml", "--design", "d.json", "--out", out,
        ];
        args.extend_from_slice(extra);
        let o = sismo(&args, d);
        ok(&o, out);
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let said = study(&["--threads", "1"], "one");
    study(&["--threads", "2"], "two");
    let read = |dir: &str| std::fs::read(d.join(dir).join("study.json")).unwrap();
    // assert! rather than assert_eq!: a failure names the files, not 30 kB of bytes.
    assert!(
        read("one") == read("two"),
        "one/study.json (1 thread) and two/study.json (2 threads) differ"
    );
    // 4 variants (nominal + 3) × 2 references × 2 controllers.
    let s = json(&d.join("one").join("study.json"));
    let cases = s["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 16);
    assert_eq!(s["study"]["variants"].as_array().unwrap().len(), 4);
    assert!(
        s["study"]["variants"][0]["values"]
            .as_object()
            .unwrap()
            .is_empty()
    );
    for c in cases {
        let idx = c["rms_index"].as_f64().unwrap();
        assert!(idx.is_finite() && idx > 0.0, "{c}");
    }
    assert_eq!(s["summary"].as_array().unwrap().len(), 4);
    assert!(said.contains("random / tvc: nominal"), "{said}");
    let csv = std::fs::read_to_string(d.join("one").join("study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 17);
    assert!(csv.lines().next().unwrap().contains("payload_kg"));
    for r in ["random", "sine"] {
        let png = d.join("one").join(format!("study_{r}.png"));
        assert!(
            std::fs::metadata(&png).unwrap().len() > 10_000,
            "{}",
            png.display()
        );
    }
    // Three shards, merged: the study one run wrote, to the byte.
    for k in 1..=3 {
        study(&["--shard", &format!("{k}/3")], &format!("shard{k}"));
    }
    let shard1 = json(&d.join("shard1").join("study.json"));
    assert_eq!(shard1["shard"], "1/3");
    assert_eq!(shard1["cases"].as_array().unwrap().len(), 6);
    let o = sismo(
        &[
            "study", "--merge", "shard1", "shard2", "shard3", "--out", "merged",
        ],
        d,
    );
    ok(&o, "merge");
    assert!(
        read("one") == read("merged"),
        "merged/study.json differs from one/study.json"
    );
    // A missing shard is named, not papered over.
    let o = sismo(
        &["study", "--merge", "shard1", "shard3", "--out", "half"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing"), "{}", stderr(&o));
}

#[test]
fn bad_study_files_are_refused_naming_what_to_fix() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    for (text, needle) in [
        ("[ranges]\noil_temperature = [20, 60]\n", "oil_temperature"),
        ("[ranges]\npayload_kg = [300, 0]\n", "payload_kg"),
        ("controllers = [\"pid\"]\n", "pid"),
        ("colour = 3\n", "colour"),
        (
            "[ranges]\npayload_kg = [0, 1]\n[grid]\npayload_kg = [1]\n",
            "not both",
        ),
    ] {
        std::fs::write(d.join("bad.toml"), text).unwrap();
        let o = sismo(&["study", "--study", "bad.toml", "--out", "x"], d);
        assert_eq!(o.status.code(), Some(2), "{text}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{text}: {}", stderr(&o));
        assert!(!d.join("x").join("study.json").exists());
    }
    let o = sismo(&["study", "--shard", "4/3", "--out", "x"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("K/N"), "{}", stderr(&o));
}
