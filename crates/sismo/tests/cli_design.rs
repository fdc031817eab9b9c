//! The lab workflow through the real binary: `sismo design` → `sismo run` /
//! `sismo rt` with every controller, offline, in real time on the twin and over UDP
//! against `sismo twin --listen`; a design made over UDP.

mod common;
use common::*;

#[test]
fn run_from_a_design_reproduces_the_experiment_for_every_controller() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    ok(&sismo(&["experiment", "--out", "exp"], d), "experiment");
    ok(&sismo(&["design", "--out", "d.json"], d), "design");
    // The experiment's design is the one `sismo design` makes.
    assert_eq!(json(&d.join("d.json")), json(&d.join("exp/design.json")));
    let report = json(&d.join("exp/report.json"));
    let runs = report["runs"].as_array().unwrap();
    let controllers = [
        "tvc",
        "ffinv",
        "ffinv-zpetc",
        "ffinv-preview",
        "proposed",
        "proposed-zpetc",
    ];
    for c in controllers {
        let want = runs
            .iter()
            .find(|r| r["reference"] == "earthquake" && r["controller"] == c)
            .and_then(|r| r["rms_index"].as_f64())
            .unwrap_or_else(|| panic!("the experiment has no earthquake/{c} row"));
        let out = format!("run-{c}");
        let mut args = vec!["run", "--design", "d.json", "--controller", c];
        args.extend_from_slice(&EL_CENTRO);
        args.extend_from_slice(&["--out", &out]);
        ok(&sismo(&args, d), c);
        let s = json(&d.join(&out).join("summary.json"));
        let got = s["rms_index"].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-9,
            "{c}: sismo run {got} vs experiment {want}"
        );
        assert_eq!(s["controller"], c);
        assert_eq!(s["design"], "d.json");
        // TVC alone stays inside the rig's limits; the observers' low-frequency drift
        // takes the proposed schemes beyond the velocity limit and the supervisor's
        // abort band, and the summary says so.
        let exceeded = s["limits_exceeded"].as_array().unwrap();
        if c == "tvc" || c.starts_with("ffinv") {
            assert!(exceeded.is_empty(), "{c}: {exceeded:?}");
        } else {
            assert!(
                exceeded
                    .iter()
                    .any(|e| e["limit"] == "velocity" && e["beyond_abort_band"] == true),
                "{c}: {exceeded:?}"
            );
        }
    }
    // Without --design, run designs on the twin first and keeps the design.
    let mut args = vec!["run", "--controller", "proposed"];
    args.extend_from_slice(&EL_CENTRO);
    args.extend_from_slice(&["--out", "auto"]);
    let o = sismo(&args, d);
    ok(&o, "run without a design");
    assert!(String::from_utf8_lossy(&o.stderr).contains("designing on the twin"));
    assert_eq!(json(&d.join("auto/design.json")), json(&d.join("d.json")));
    // A design fixes the generator: --gsig with --design is refused.
    let o = sismo(
        &["run", "--design", "d.json", "--gsig", "paper", "--out", "g"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--gsig"));
    // A design file that is not one: exit 2, the file named.
    std::fs::write(d.join("bad.json"), "{\"format\": \"sismo-design\"}").unwrap();
    let o = sismo(&["run", "--design", "bad.json", "--out", "b"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.json"));
    // Bad design settings: exit 2 before any test is played, the flag named.
    for (flag, value) in [
        ("--track", "both"),
        ("--friction-duration", "5"),
        ("--ident-band", "50,20"),
        ("--ident-band", "2"),
    ] {
        let o = sismo(&["design", flag, value, "--out", "never.json"], d);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        assert!(stderr(&o).contains(flag), "{flag} {value}: {}", stderr(&o));
        assert!(!d.join("never.json").exists());
    }
}

/// El Centro at 0.4 g: at 0.5 g the proposed controller's observer drives this twin
/// to 0.43 m/s, beyond its 0.34 m/s limit and the supervisor's 1.25× abort band
/// (the offline run reports it under `limits_exceeded`).
const EQ04: [&str; 6] = [
    "--reference",
    "elcentro",
    "--time-scale",
    "0.5",
    "--peak",
    "0.4",
];

#[test]
fn rt_runs_the_proposed_controller_over_udp_close_to_the_offline_run() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "40", "d.json");
    let mut args = vec!["run", "--design", "d.json", "--controller", "proposed"];
    args.extend_from_slice(&EQ04);
    args.extend_from_slice(&["--out", "offline"]);
    ok(&sismo(&args, d), "offline run");
    let offline = json(&d.join("offline/summary.json"))["rms_index"]
        .as_f64()
        .unwrap();
    let (mut server, addr) = twin(d, &[]);
    let io = format!("udp://{addr}");
    let mut args = vec![
        "rt",
        "--design",
        "d.json",
        "--controller",
        "proposed",
        "--io",
        &io,
        // The twin shares the two cores: a stall of the machine, not the link,
        // must not abort the run (the budget is tested in cli_udp).
        "--timeout-ms",
        "20",
        "--overruns",
        "record",
    ];
    args.extend_from_slice(&EQ04);
    args.extend_from_slice(&["--out", "hil"]);
    ok(&sismo(&args, d), "rt over udp");
    server.wait().unwrap();
    let s = json(&d.join("hil/summary.json"));
    let online = s["rms_index"].as_f64().unwrap();
    // The issue asks for 25 %; seen: 0.3724 against 0.3729 (the twin steps once
    // per command, so only the soft start differs). 5 % still catches a loop that
    // loses or reorders ticks.
    assert!(
        (online - offline).abs() <= 0.05 * offline,
        "rt over UDP {online} vs offline {offline}"
    );
    // The twin over UDP reports the platform's motion: the true index is there.
    assert!(s["rms_index_true_accel"].as_f64().unwrap() > 0.0);
    assert!(s["aborted"] == false && s["abort"].is_null());
    assert_eq!(s["controller"], "proposed");
    assert_eq!(s["link"]["lost"], 0);
    // The twin sends its pressures too; the rig is stored as JSON in meta.json.
    let pa = column(d, "hil", "pressure_a_pa");
    assert!(pa.iter().all(|p| p.is_finite() && *p > 0.0));
    let meta = json(&d.join("hil/meta.json"));
    assert!(meta["rig_params"]["mass"]["platform_kg"].as_f64().unwrap() > 0.0);
    // The same controller in real time on the in-process twin.
    let args = [
        "rt",
        "--design",
        "d.json",
        "--controller",
        "ffinv-zpetc",
        "--io",
        "twin",
        "--overruns",
        "record",
        "--reference",
        "random",
        "--duration",
        "3",
        "--out",
        "local",
    ];
    ok(&sismo(&args, d), "rt on the twin");
    let s = json(&d.join("local/summary.json"));
    // 0.21 here (0.15 offline: the soft start ramps over the first 0.5 s); TVC alone 1.0.
    assert!(s["rms_index"].as_f64().unwrap() < 0.3);
    assert!(s["pre_actuation_samples"].as_u64().unwrap() > 0);
}

#[test]
fn a_design_made_over_udp_gives_a_feedforward_that_beats_tvc() {
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (mut server, addr) = twin(d, &[]);
    let io = format!("udp://{addr}");
    let o = sismo(
        &[
            "design",
            "--io",
            &io,
            // The twin shares the two cores: a stall of the machine, not the
            // link, must not abort the design (the budget is tested in cli_udp).
            "--timeout-ms",
            "20",
            "--overruns",
            "record",
            "--ident-duration",
            "30",
            "--validation-duration",
            "6",
            "--friction-duration",
            "10",
            "--out",
            "d2.json",
        ],
        d,
    );
    ok(&o, "design over udp");
    server.wait().unwrap();
    // A real-time test says how far it is.
    let err = stderr(&o);
    assert!(err.contains("[identification] 5 s of 30 s"), "{err}");
    let design = json(&d.join("d2.json"));
    // Tuned from measurements: the rig's physics were never used; the design
    // records what the rig file declares (here the embedded default), so that a
    // later play on another table is checked against it.
    assert_eq!(design["tvc"]["tuning"]["method"], "measured");
    assert_eq!(design["rig"]["params"]["mass"]["payload_kg"], 150.0);
    assert_eq!(design["rig"]["io"], io.as_str());
    // precision's candidates were validated one after another on the same table,
    // each starting where the previous one left it (off centre: the generator
    // inverse restores long-period motion) without a jolt the supervisor aborts.
    assert!(design["precision"]["runs"].as_array().unwrap().len() >= 6);
    assert!(err.contains("[ffinv-npzi] 5 s of 6 s"), "{err}");
    // The chamber pressures cross the boundary: friction is identified on the rig,
    // the rig file's friction never read.
    assert!(err.contains("[friction test] 5 s of 10 s"), "{err}");
    let coulomb = design["friction"]["fit"]["model"]["coulomb_n"]
        .as_f64()
        .unwrap();
    assert!((coulomb - 150.0).abs() < 15.0, "{coulomb}");
    let mut idx = std::collections::HashMap::new();
    for c in ["tvc", "ffinv"] {
        let out = format!("r-{c}");
        let mut args = vec!["run", "--design", "d2.json", "--controller", c];
        args.extend_from_slice(&EL_CENTRO);
        args.extend_from_slice(&["--out", &out]);
        ok(&sismo(&args, d), c);
        idx.insert(
            c,
            json(&d.join(&out).join("summary.json"))["rms_index"]
                .as_f64()
                .unwrap(),
        );
    }
    assert!(idx["ffinv"] < idx["tvc"], "{idx:?}");
}
