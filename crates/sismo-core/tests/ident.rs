//! Identification acceptance: eq. 25 of the founding paper recovered from its FRF,
//! noise-free and from a simulated noisy test, and a property test on random models.

use proptest::prelude::*;
use sismo_core::C64;
use sismo_core::filter::{SosCoeffs, SosFilter};
use sismo_core::ident::{FitOptions, FrfData, fit_frf};
use sismo_core::paper;
use sismo_core::signal::{Gaussian, band_limited_noise};
use sismo_core::spectral::{WelchConfig, WelchPlan};
use sismo_core::tf::{Domain, Zpk};

/// Matches each wanted root to its nearest unused found root; returns the worst
/// relative distance.
fn worst_root_error(found: &[C64], want: &[C64]) -> f64 {
    assert_eq!(found.len(), want.len(), "root counts differ");
    let mut used = vec![false; found.len()];
    let mut worst: f64 = 0.0;
    for w in want {
        let (j, d) = found
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, f)| (j, (f - w).norm() / w.norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        used[j] = true;
        worst = worst.max(d);
    }
    worst
}

fn band(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step).round() as usize;
    (0..=n).map(|k| lo + k as f64 * step).collect()
}

#[test]
fn noise_free_eq25_is_recovered() {
    let truth = paper::eq25();
    let zpk = truth.to_zpk();
    let f = band(2.0, 100.0, 0.5);
    let h = truth.freq_response(&f);
    let data = FrfData {
        freqs_hz: &f,
        h: &h,
        coherence: None,
        segments: 1,
        fs: paper::FS,
    };
    let r = fit_frf(&data, &FitOptions::new(6, 6)).unwrap();
    let pole_err = worst_root_error(&r.poles, &zpk.poles);
    let zero_err = worst_root_error(&r.zeros, &zpk.zeros);
    assert!(pole_err < 1e-8, "poles off by {pole_err:e}");
    assert!(zero_err < 1e-8, "zeros off by {zero_err:e}");
    assert!(r.max_rel_error < 1e-9, "FRF off by {:e}", r.max_rel_error);
    // Independent check of the FRF on a finer grid than the fit saw.
    let fine = band(2.0, 100.0, 0.01);
    let fitted = r.model.to_tf();
    for (a, b) in fitted
        .freq_response(&fine)
        .iter()
        .zip(truth.freq_response(&fine))
    {
        assert!((a - b).norm() <= 1e-9 * b.norm());
    }
    // The paper's three NMP zeros: 7.337 and 1.0395 ± 2.0714i.
    assert_eq!(r.nmp_zeros.len(), 3);
    assert!(
        r.nmp_zeros
            .iter()
            .any(|z| (z - C64::new(7.3371, 0.0)).norm() < 1e-3)
    );
    assert!(
        r.nmp_zeros
            .iter()
            .any(|z| (z - C64::new(1.0395, 2.0714)).norm() < 1e-3)
    );
    assert!(r.stable);
}

#[test]
fn noisy_eq25_test_is_identified_within_one_percent() {
    let fs = paper::FS;
    let n = (120.0 * fs) as usize;
    // Noise-free command: band-limited noise 1-150 Hz (covering the 2-100 Hz band).
    let u = band_limited_noise(n, fs, 1.0, 150.0, 11).unwrap();
    let sos = paper::eq25().to_zpk().to_sos().unwrap();
    let c = SosCoeffs::new(&sos).unwrap();
    let mut filt = SosFilter::new(&c);
    let mut y = vec![0.0; n];
    filt.process(&c, &u, &mut y);
    let rms = (y.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let mut g = Gaussian::new(99);
    for v in &mut y {
        *v += 0.05 * rms * g.sample();
    }
    let mut plan = WelchPlan::new(WelchConfig::new(fs, 2048)).unwrap();
    let est = plan.cross_spectra(&u, &y).unwrap().frf(fs);
    assert!(est.segments >= 100);
    let mut opts = FitOptions::new(6, 6);
    opts.band_hz = Some((2.0, 100.0));
    let data = FrfData {
        freqs_hz: &est.freqs,
        h: &est.h1,
        coherence: Some(&est.coherence),
        segments: est.segments,
        fs,
    };
    let r = fit_frf(&data, &opts).unwrap();
    let truth = paper::eq25();
    let f = band(2.0, 100.0, 0.05);
    let fitted = r.model.to_tf();
    let worst = fitted
        .freq_response(&f)
        .iter()
        .zip(truth.freq_response(&f))
        .map(|(a, b)| (a - b).norm() / b.norm())
        .fold(0.0, f64::max);
    assert!(worst <= 0.01, "max FRF error {worst:.4} over 2-100 Hz");
    // SK improved on the plain Levy solve against the data.
    assert!(r.stages[1].rms_rel <= r.stages[0].rms_rel);
    assert!(r.stable);
}

#[test]
fn too_few_bins_for_the_orders_is_an_error() {
    let truth = paper::eq25();
    let f = band(10.0, 12.0, 0.5);
    let h = truth.freq_response(&f);
    let data = FrfData {
        freqs_hz: &f,
        h: &h,
        coherence: None,
        segments: 1,
        fs: paper::FS,
    };
    let err = fit_frf(&data, &FitOptions::new(6, 6)).unwrap_err();
    assert!(err.to_string().contains("cannot support"), "{err}");
    let mut o = FitOptions::new(2, 2);
    o.band_hz = Some((10.0, 600.0));
    assert!(
        fit_frf(&data, &o)
            .unwrap_err()
            .to_string()
            .contains("Nyquist")
    );
}

#[test]
fn explicit_delay_is_fitted() {
    // 3 samples of delay in front of a 2nd-order low-pass: (6,2,3) structure recovered.
    let fs = 1000.0;
    let lp = Zpk::new(
        vec![],
        vec![C64::from_polar(0.9, 0.2), C64::from_polar(0.9, -0.2)],
        0.1,
        Domain::discrete(fs),
    )
    .unwrap();
    let f = band(1.0, 300.0, 1.0);
    let h: Vec<C64> = f
        .iter()
        .map(|&fr| {
            lp.eval(Domain::discrete(fs).point(fr))
                * C64::from_polar(1.0, -2.0 * std::f64::consts::PI * fr / fs * 3.0)
        })
        .collect();
    let data = FrfData {
        freqs_hz: &f,
        h: &h,
        coherence: None,
        segments: 1,
        fs,
    };
    let mut o = FitOptions::new(0, 2);
    o.delay = 5; // lp itself is z^-2·0.1/(...): b0 z^-2 in z^-1 form, so nk = 2 + 3
    let r = fit_frf(&data, &o).unwrap();
    assert!(r.max_rel_error < 1e-10, "{}", r.max_rel_error);
    assert!((r.model.b[0] - 0.1).abs() < 1e-10);
}

fn stable_model(poles: Vec<(f64, f64)>, zeros: Vec<(f64, f64, bool)>, gain: f64) -> Zpk {
    // Poles: (radius, angle) pairs placed as conjugate pairs or reals (angle 0).
    let mut p = Vec::new();
    for (r, a) in poles {
        if a == 0.0 {
            p.push(C64::new(r, 0.0));
        } else {
            p.push(C64::from_polar(r, a));
            p.push(C64::from_polar(r, -a));
        }
    }
    let mut z = Vec::new();
    for (r, a, outside) in zeros {
        let r = if outside { 1.0 / r } else { r };
        // Whole conjugate groups only, and never more zeros than poles.
        if a == 0.0 && z.len() < p.len() {
            z.push(C64::new(-r, 0.0));
        } else if a != 0.0 && z.len() + 2 <= p.len() {
            z.push(C64::from_polar(r, a));
            z.push(C64::from_polar(r, -a));
        }
    }
    Zpk::new(z, p, gain, Domain::discrete(1000.0)).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random stable models of orders 2–8: FRF → fit → the same FRF.
    #[test]
    fn random_stable_models_round_trip(
        poles in prop::collection::vec((0.2f64..0.95, prop_oneof![Just(0.0), 0.05f64..2.8]), 1..=4),
        zeros in prop::collection::vec((0.2f64..0.85, prop_oneof![Just(0.0), 0.05f64..2.8], any::<bool>()), 0..=4),
        gain in prop_oneof![0.01f64..10.0, -10.0f64..-0.01],
    ) {
        let m = stable_model(poles, zeros, gain);
        let na = m.poles.len();
        prop_assume!((2..=8).contains(&na));
        let nz = m.zeros.len();
        // Distinct poles (a fit cannot tell a double pole from a near-double one).
        for i in 0..na {
            for j in 0..i {
                prop_assume!((m.poles[i] - m.poles[j]).norm() > 0.05);
            }
        }
        // No near pole/zero cancellation (the model would be of lower order).
        for p in &m.poles {
            for z in &m.zeros {
                prop_assume!((p - z).norm() > 0.05);
            }
        }
        let f: Vec<f64> = (1..=240).map(|k| k as f64 * 2.0).collect();
        let h = m.freq_response(&f);
        let data = FrfData { freqs_hz: &f, h: &h, coherence: None, segments: 1, fs: 1000.0 };
        // nb = na: the zpk has nz zeros, the rest are at the origin (B's trailing terms).
        let r = fit_frf(&data, &FitOptions::new(na, na)).unwrap();
        let fine: Vec<f64> = (0..1000).map(|k| 0.5 + k as f64 * 0.499).collect();
        let got = r.model.to_tf().freq_response(&fine);
        let want = m.freq_response(&fine);
        let worst = got.iter().zip(&want).map(|(a, b)| (a - b).norm() / b.norm()).fold(0.0, f64::max);
        prop_assert!(worst < 1e-6, "order {na} ({nz} zeros): worst FRF error {worst:e}");
    }
}
