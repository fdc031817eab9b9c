//! `sismo demo`: the identification step of the founding paper on a simulated test.
//!
//! Until the digital twin exists, the "table" is the paper's own identified model
//! (eq. 25) driven by a band-limited random command with 5 % output noise. The demo
//! then runs exactly what `sismo identify` runs on a real record and compares the
//! result with the truth it knows.

use crate::cli::args::{DetrendArg, WeightArg, WindowArg};
use crate::cli::error::user;
use crate::fit_io::{FitArgs, fit_and_report};
use crate::frf_io::{FrfArgs, write_frf_csv};
use anyhow::Result;
use clap::Args as ClapArgs;
use sismo_core::C64;
use sismo_core::filter::{SosCoeffs, SosFilter};
use sismo_core::paper;
use sismo_core::signal::{Gaussian, band_limited_noise};
use sismo_lab::columns::write_csv;
use sismo_lab::model_io::write_identified;
use std::path::PathBuf;

const G: f64 = 9.80665;

/// Simulate the paper's identification test on eq. 25 and identify it back.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Output folder for test.csv, frf.csv and model.json.
    #[arg(long, value_name = "DIR", default_value = "sismo-out/demo")]
    out: PathBuf,
    /// Seed of the excitation and the measurement noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Test duration in seconds.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    duration: f64,
    /// Output noise, as a fraction of the response RMS.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.05)]
    noise: f64,
}

pub fn run(a: Args) -> Result<()> {
    let fs = paper::FS;
    if !(a.duration.is_finite() && a.duration >= 10.0 && a.duration <= 3600.0) {
        return Err(user(format!(
            "--duration must lie between 10 and 3600 s, got {}",
            a.duration
        )));
    }
    if !(a.noise.is_finite() && (0.0..=1.0).contains(&a.noise)) {
        return Err(user(format!("--noise must lie in [0, 1], got {}", a.noise)));
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| user(format!("cannot create {}: {e}", a.out.display())))?;
    let n = (a.duration * fs) as usize;
    println!(
        "1. simulating a {:.0} s identification test: 0.5 g RMS random command, 2–100 Hz band,\n   through the paper's eq. 25 with {:.0} % output noise",
        a.duration,
        100.0 * a.noise
    );
    let mut u = band_limited_noise(n, fs, 1.0, 150.0, a.seed)?;
    for v in &mut u {
        *v *= 0.5 * G;
    }
    let truth = paper::eq25();
    let sos = truth.to_zpk().to_sos()?;
    let c = SosCoeffs::new(&sos)?;
    let mut f = SosFilter::new(&c);
    let mut y = vec![0.0; n];
    f.process(&c, &u, &mut y);
    let rms = (y.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let mut g = Gaussian::new(a.seed.wrapping_add(1_000_003));
    for v in &mut y {
        *v += a.noise * rms * g.sample();
    }
    let test = a.out.join("test.csv");
    write_csv(
        &test,
        &["time_s", "command_m_s2", "accel_m_s2"],
        (0..n).map(|k| vec![k as f64 / fs, u[k], y[k]]),
    )?;
    println!("   wrote {}", test.display());

    println!("2. H1 and coherence (Hann, 2048-sample segments, 50 % overlap)");
    let frf = FrfArgs {
        input: test,
        fs,
        input_col: "command_m_s2".into(),
        output_col: "accel_m_s2".into(),
        nperseg: 2048,
        overlap: 0.5,
        window: WindowArg::Hann,
        detrend: DetrendArg::Constant,
    };
    let est = frf.estimate()?;
    println!("3. complex curve fit, (6,6) over 2–100 Hz");
    let fit = FitArgs {
        orders: "6,6".into(),
        delay: 0,
        band: Some("2,100".into()),
        weight: WeightArg::Both,
        min_coherence: 0.5,
        sk_iter: 20,
        refine_iter: 30,
        allow_unstable: false,
        allow_poor_fit: false,
    };
    let r = fit_and_report(&est, &fit)?;
    let model_path = a.out.join("model.json");
    write_identified(&model_path, &r, est.segments)?;
    let m: Vec<C64> = est.freqs.iter().map(|&f| r.model.eval_hz(f)).collect();
    let frf_path = a.out.join("frf.csv");
    write_frf_csv(&frf_path, &est, Some(&m))?;
    println!(
        "   wrote {} and {}",
        model_path.display(),
        frf_path.display()
    );

    println!("4. against the truth (eq. 25), which a real test never knows:");
    let fitted = r.model.to_tf();
    let grid: Vec<f64> = (0..=9800).map(|k| 2.0 + k as f64 * 0.01).collect();
    let worst = fitted
        .freq_response(&grid)
        .iter()
        .zip(truth.freq_response(&grid))
        .map(|(a, b)| (a - b).norm() / b.norm())
        .fold(0.0, f64::max);
    println!("   max FRF error 2–100 Hz: {:.3} %", 100.0 * worst);
    let tz = truth.to_zpk();
    println!(
        "   true NMP zeros  : {}",
        tz.nmp_zeros()
            .iter()
            .map(|z| format!("{:.4}{:+.4}j", z.re, z.im))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "   fitted NMP zeros: {}",
        r.nmp_zeros
            .iter()
            .map(|z| format!("{:.4}{:+.4}j", z.re, z.im))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "   (the far real zero is barely identifiable from noisy data: it moves between\n    records while the FRF error stays at the noise floor; try --delay with --orders 3,6)"
    );
    Ok(())
}
