//! # sismo-bench
//!
//! Sismo's benchmarks as a library: each [`Item`] times one unit of work it
//! defines (one H1 estimate, one fit, one control step, the whole experiment …)
//! through the shipping code, and [`measure`] gives its median, minimum and
//! maximum. `sismo bench` prints them; nothing here asserts a time.
//!
//! Work that can be prepared once (FFT plans, buffers, designs) is prepared
//! outside the timed region, as a real pipeline would.

use sismo_core::C64;
use sismo_core::control::tvc_tune::{TuneMode, tune_rig};
use sismo_core::control::{Gsig, Tvc};
use sismo_core::filter::{SosCoeffs, SosFilter};
use sismo_core::ident::{FitOptions, FrfData, fit_frf};
use sismo_core::paper;
use sismo_core::plant::{Measurement, RigParams, Twin};
use sismo_core::signal::{Gaussian, Level, band_limited_noise, random};
use sismo_core::spectral::{WelchConfig, WelchPlan};
use sismo_lab::controllers::{ControllerKind, build};
use sismo_lab::iterate::{ModelTracking, PooledFrf, learning_band};
use sismo_lab::learning::{LawInputs, plan_step};
use sismo_lab::procedure::{DesignSettings, design};
use sismo_lab::table::TwinTable;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What a benchmark's set-up may need from its caller.
#[derive(Debug, Clone)]
pub struct Context {
    /// The `sismo` binary, for the items that time a whole command.
    pub sismo_exe: PathBuf,
}

/// One benchmark.
pub struct Item {
    /// Its name (`sismo bench --only NAME`).
    pub name: &'static str,
    /// The unit of work it times, in words.
    pub what: String,
    /// Units of work one call of the closure performs (the figure is per unit).
    pub per_call: u64,
    /// Prepares the work and returns it as a closure.
    pub setup: fn(&Context) -> Box<dyn FnMut()>,
}

/// Every benchmark, in the order `sismo bench` runs them.
pub fn items() -> Vec<Item> {
    vec![
        Item {
            name: "experiment_default",
            what: "`sismo experiment` with its defaults, end to end in a process of its own (design, eight controllers on two references, precision iterated on both, figures, report, run CSVs), written over one temporary folder".into(),
            per_call: 1,
            setup: setup_experiment,
        },
        Item {
            name: "h1_120s_2ch",
            what: "H1 + coherence, 120 s x 2 channels at 1 kHz, nperseg 2048, Hann, 50 %".into(),
            per_call: 1,
            setup: setup_h1,
        },
        Item {
            name: "fit_levy_sk_6_6_200",
            what: "Levy + 5 SK iterations, (6,6), 200 frequency points".into(),
            per_call: 1,
            setup: setup_fit,
        },
        Item {
            name: "twin_tvc_10s",
            what: format!(
                "10 s of simulated time: the default twin (exponential RK4, {} sub-steps) + TVC at 1 kHz, no file output",
                RigParams::default().simulation.substeps
            ),
            per_call: 1,
            setup: setup_twin,
        },
        Item {
            name: "run_csv_20s",
            what: "one run CSV written (Sismo's 13 columns, a 20 s TVC run of the default twin at 1 kHz: 20,000 rows, every number as Rust's {:e} writes it) to a temporary file".into(),
            per_call: 1,
            setup: setup_run_csv,
        },
        Item {
            name: "ctrl_step_proposed",
            what: "one tick of the proposed controller built from the default design, through the Controller interface: the ZMETC feedforward computed when it was built, read; the DOB on the measurement (inverse + Q); the TVC law".into(),
            per_call: CTRL_STEPS,
            setup: setup_ctrl_proposed,
        },
        Item {
            name: "ctrl_step_precision",
            what: "one tick of precision built from the default design, through the Controller interface: its feedforward (friction-conditioned inverse + generator inverse) computed when it was built, read; the TVC law".into(),
            per_call: CTRL_STEPS,
            setup: setup_ctrl_precision,
        },
        Item {
            name: "iterate_correction_60s",
            what: "one iteration's learning step on a 60 s record at 1 kHz: the pair's cross-spectra added to the pooled FRF, the correction W·E/T̂ (FFT of the error, 2^17 points, measured and model FRF blended) and the update".into(),
            per_call: 1,
            setup: setup_iterate_correction,
        },
        Item {
            name: "study_8x_twin",
            what: "a robustness study of 8 rig variants (the default study's ranges, seed 1) x one 10 s random run of TVC, offline twins on every core through sismo study's engine".into(),
            per_call: 1,
            setup: setup_study,
        },
        Item {
            name: "ctrl_step_tvc",
            what: "one tick of TVC built from the default design, through the Controller interface".into(),
            per_call: CTRL_STEPS,
            setup: setup_ctrl_tvc,
        },
        Item {
            name: "udp_datagram_keyed",
            what: "one tick's datagrams on a keyed link: a Command and an 8-value Sensors answer encoded and decoded with their HMAC-SHA256 tags".into(),
            per_call: DATAGRAMS,
            setup: setup_datagrams_keyed,
        },
    ]
}

/// A temporary folder removed when the benchmark's closure is dropped.
struct TempOut(std::path::PathBuf);

impl Drop for TempOut {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn setup_experiment(ctx: &Context) -> Box<dyn FnMut()> {
    let exe = ctx.sismo_exe.clone();
    let out = TempOut(
        std::env::temp_dir().join(format!("sismo-bench-experiment-{}", std::process::id())),
    );
    Box::new(move || {
        let status = std::process::Command::new(&exe)
            .args(["experiment", "--force", "--out"])
            .arg(&out.0)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .expect("sismo experiment starts");
        assert!(status.success(), "sismo experiment failed: {status}");
    })
}

fn setup_h1(_: &Context) -> Box<dyn FnMut()> {
    let fs = 1000.0;
    let n = 120_000;
    let u = band_limited_noise(n, fs, 1.0, 150.0, 3).expect("valid band");
    let sos = paper::eq25().to_zpk().to_sos().expect("proper model");
    let c = SosCoeffs::new(&sos).expect("finite");
    let mut f = SosFilter::new(&c);
    let mut y = vec![0.0; n];
    f.process(&c, &u, &mut y);
    let mut plan = WelchPlan::new(WelchConfig::new(fs, 2048)).expect("valid plan");
    Box::new(move || {
        let cs = plan
            .cross_spectra(black_box(&u), black_box(&y))
            .expect("valid input");
        black_box((cs.h1(), cs.coherence()));
    })
}

fn setup_fit(_: &Context) -> Box<dyn FnMut()> {
    let truth = paper::eq25();
    let f: Vec<f64> = (0..200).map(|k| 0.5 + k as f64 * 0.5).collect();
    let mut g = Gaussian::new(5);
    let h: Vec<C64> = truth
        .freq_response(&f)
        .into_iter()
        .map(|v| v * C64::new(1.0 + 0.01 * g.sample(), 0.01 * g.sample()))
        .collect();
    let mut o = FitOptions::new(6, 6);
    o.sk_iterations = 5;
    o.refine_iterations = 0;
    o.enforce_stability = false;
    Box::new(move || {
        let data = FrfData {
            freqs_hz: black_box(&f),
            h: black_box(&h),
            coherence: None,
            segments: 1,
            fs: 1000.0,
        };
        black_box(fit_frf(&data, &o).expect("fit"));
    })
}

fn setup_twin(_: &Context) -> Box<dyn FnMut()> {
    let p = RigParams::default();
    let (cfg, _) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).expect("the default rig tunes");
    let r = random(1000.0, 10.0, 2.0, 45.0, Level::Peak(0.5 * 9.80665), 0.25, 1).expect("valid");
    Box::new(move || {
        let mut twin = Twin::new(&p, 1).expect("valid rig");
        let mut tvc = Tvc::new(cfg).expect("valid TVC");
        let mut m = twin.step(0.0);
        for &rk in &r {
            let o = tvc.step(black_box(rk), m.disp, m.accel);
            m = twin.step(o.command);
        }
        black_box(m);
    })
}

fn setup_run_csv(_: &Context) -> Box<dyn FnMut()> {
    let p = RigParams::default();
    let (cfg, _) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).expect("the default rig tunes");
    let r = random(1000.0, 20.0, 2.0, 45.0, Level::Peak(0.5 * 9.80665), 0.25, 1).expect("valid");
    let mut twin = Twin::new(&p, 1).expect("valid rig");
    let mut ctrl = sismo_rt::controller::TvcController::new(Tvc::new(cfg).expect("valid TVC"), &r);
    let record = sismo_rt::offline::run_twin(&mut twin, &mut ctrl);
    let out =
        TempOut(std::env::temp_dir().join(format!("sismo-bench-run-csv-{}", std::process::id())));
    Box::new(move || {
        sismo_lab::columns::write_run_csv(&out.0.join("run.csv"), &record)
            .expect("the run CSV is written");
    })
}

const CTRL_STEPS: u64 = 1000;

const DATAGRAMS: u64 = 1000;

/// What the UDP link adds to a tick when keyed: both datagrams through the MAC.
fn setup_datagrams_keyed(_: &Context) -> Box<dyn FnMut()> {
    use sismo_rt::udp::protocol::{Datagram, Key, Kind, MAX_LEN};
    let key = Key::new(&[0x3c; 32]);
    Box::new(move || {
        let mut buf = [0u8; MAX_LEN];
        let mut acc = 0.0;
        for k in 0..DATAGRAMS {
            let c = Datagram::new(Kind::Command, 7, k + 1, k, 0, &[black_box(0.25)]);
            let n = c.encode(&mut buf, Some(&key));
            acc += Datagram::decode(&buf[..n], Some(&key)).map_or(0.0, |d| d.values[0]);
            let s = Datagram::new(Kind::Sensors, 7, k + 1, k, k + 1, &[black_box(1.0); 8]);
            let n = s.encode(&mut buf, Some(&key));
            acc += Datagram::decode(&buf[..n], Some(&key)).map_or(0.0, |d| d.values[7]);
        }
        black_box(acc);
    })
}

/// A controller of the default design (`sismo design` on the embedded twin), stepped
/// through `dyn Controller` on recorded-like measurements.
fn setup_ctrl_kind(kind: ControllerKind) -> Box<dyn FnMut()> {
    let d = default_design();
    let r = band_limited_noise(CTRL_STEPS as usize, 1000.0, 2.0, 45.0, 9).expect("valid band");
    let m: Vec<Measurement> = r
        .iter()
        .map(|v| Measurement {
            accel: 0.9 * v,
            disp: -1e-3 * v,
            ..Measurement::default()
        })
        .collect();
    // The controller borrows its reference for the whole benchmark.
    let r: &'static [f64] = Box::leak(r.into_boxed_slice());
    let mut ctrl = build(&d, kind, r).expect("the default design offers it");
    Box::new(move || {
        let mut acc = 0.0;
        for (k, mk) in m.iter().enumerate() {
            acc += ctrl.step(black_box(k), black_box(mk)).command;
        }
        black_box(acc);
    })
}

fn setup_ctrl_proposed(_: &Context) -> Box<dyn FnMut()> {
    setup_ctrl_kind(ControllerKind::Proposed)
}

fn setup_ctrl_precision(_: &Context) -> Box<dyn FnMut()> {
    setup_ctrl_kind(ControllerKind::Precision)
}

fn setup_iterate_correction(_: &Context) -> Box<dyn FnMut()> {
    let fs = 1000.0;
    let d = default_design();
    let r = random(fs, 60.0, 2.0, 45.0, Level::Peak(0.5 * 9.80665), 0.5, 1).expect("valid");
    let mut g = Gaussian::new(3);
    let y: Vec<f64> = r.iter().map(|v| 0.9 * v + 0.02 * g.sample()).collect();
    let model = ModelTracking::of(&d, ControllerKind::Precision).expect("a valid design");
    let band = learning_band(&r, fs);
    let mut virt = r.clone();
    let mut frf = PooledFrf::new(fs, r.len()).expect("valid");
    Box::new(move || {
        frf.add(black_box(&virt), black_box(&y))
            .expect("valid pair");
        let err: Vec<f64> = r.iter().zip(&y).map(|(a, b)| a - b).collect();
        let step = plan_step(
            &mut frf,
            &LawInputs {
                err: &err,
                fs,
                band,
                model: model.as_ref(),
                sensor_noise_psd: None,
                last_step: None,
                repeat_noise_psd: None,
                gain: 1.0,
            },
        )
        .expect("a valid error record");
        virt.iter_mut()
            .zip(&step.correction)
            .for_each(|(v, c)| *v += 0.5 * c);
        black_box(&virt);
    })
}

fn setup_study(_: &Context) -> Box<dyn FnMut()> {
    use sismo_lab::study::{apply, draw_variants, matrix, run_cases};
    let d = default_design();
    let p = RigParams::default();
    let ranges = sismo_lab::study::default_ranges_for(&p);
    // Variants 1–8 (the nominal, variant 0, is left out).
    let variants = draw_variants(&ranges, 8, 1).expect("valid ranges");
    let rigs: Vec<RigParams> = variants[1..]
        .iter()
        .map(|v| apply(&p, v).expect("valid variant"))
        .collect();
    let r = random(1000.0, 10.0, 2.0, 45.0, Level::Peak(0.5 * 9.80665), 0.25, 1).expect("valid");
    let refs = vec![r];
    let cases = matrix(rigs.len(), 1, &[ControllerKind::Tvc]);
    Box::new(move || {
        black_box(run_cases(&d, &rigs, &refs, &cases, 0, 7, &|| {}).expect("the study runs"));
    })
}

/// The default design (`sismo design` on the embedded twin).
fn default_design() -> sismo_lab::design::Design {
    let mut table = TwinTable {
        params: RigParams::default(),
        description: "embedded default".into(),
    };
    design(&mut table, &DesignSettings::default(), &mut |_| {})
        .expect("the default twin designs")
        .design
}

fn setup_ctrl_tvc(_: &Context) -> Box<dyn FnMut()> {
    setup_ctrl_kind(ControllerKind::Tvc)
}

/// What [`measure`] found, per unit of work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Median time, s.
    pub median: f64,
    /// Fastest, s.
    pub min: f64,
    /// Slowest, s.
    pub max: f64,
    /// Units of work timed.
    pub runs: u64,
}

/// Times `work` (after one warm-up call, batched so each sample lasts at least
/// 2 ms) for about `budget`, at least 5 samples and at most 1000; figures per unit
/// of work (`per_call` units per call).
pub fn measure(work: &mut dyn FnMut(), per_call: u64, budget: Duration) -> Stats {
    work();
    // Batch fast work so each sample lasts at least 2 ms.
    let mut batch = 1u64;
    loop {
        let t = Instant::now();
        for _ in 0..batch {
            work();
        }
        if t.elapsed() >= Duration::from_millis(2) || batch >= 1 << 24 {
            break;
        }
        batch *= 2;
    }
    let start = Instant::now();
    let mut samples = Vec::new();
    while samples.len() < 5 || (start.elapsed() < budget && samples.len() < 1000) {
        let t = Instant::now();
        for _ in 0..batch {
            work();
        }
        samples.push(t.elapsed().as_secs_f64() / (batch * per_call) as f64);
    }
    samples.sort_by(f64::total_cmp);
    Stats {
        median: samples[samples.len() / 2],
        min: samples[0],
        max: samples[samples.len() - 1],
        runs: samples.len() as u64 * batch * per_call,
    }
}
