//! Stable inverses of eq. 25 against the paper's eq. 26, tracking of each method,
//! and the delay-consistent disturbance observer on linear plants.

use sismo_core::C64;
use sismo_core::control::{
    DisturbanceObserver, DobConfig, DobDesign, FeedforwardInverse, InlineObserver, ObserverStep,
    QFilter,
};
use sismo_core::filter::{SosCoeffs, SosFilter};
use sismo_core::inverse::{InverseMethod, StableInverse, design};
use sismo_core::metrics::{rms_index, rms_index_delay_removed};
use sismo_core::paper;
use sismo_core::signal::{band_limited_noise, cosine_taper};
use sismo_core::tf::Zpk;
use std::f64::consts::PI;

// Without the checking allocator installed, `assert_no_alloc` sees nothing and the
// allocation tests below could not fail.
#[global_allocator]
static ALLOC: assert_no_alloc::AllocDisabler = assert_no_alloc::AllocDisabler;

fn eq25() -> Zpk {
    paper::eq25().to_zpk()
}

fn sig4(a: f64, b: f64) -> bool {
    // Equal to 4 significant figures: within half a unit of the 4th digit of b.
    let mag = 10f64.powf(b.abs().log10().floor());
    (a - b).abs() <= 0.5e-3 * mag * 1.0001
}

#[test]
fn zmetc_of_eq25_reproduces_eq26() {
    let p = eq25();
    let inv = design(&p, InverseMethod::Zmetc).unwrap();
    assert_eq!(
        inv.preview, 0,
        "eq. 25 has relative degree 0: ZMETC is causal"
    );
    assert_eq!(inv.nmp_zeros.len(), 3);
    // The paper's denominator factors, rebuilt from our roots:
    // (7.337z − 1)(z − 0.9219), z² − 1.804z + 0.9337 and |zc|²(z − 1/zc)(z − 1/zc̄).
    let zr = inv.nmp_zeros.iter().find(|z| z.im == 0.0).unwrap().re;
    let zc = *inv.nmp_zeros.iter().find(|z| z.im > 0.0).unwrap();
    let s = p
        .zeros
        .iter()
        .find(|z| z.im == 0.0 && z.norm() < 1.0)
        .unwrap()
        .re;
    let f1 = [zr, -(1.0 + zr * s), s];
    let f3 = [zc.norm_sqr(), -2.0 * zc.re, 1.0];
    for (got, want) in f1
        .iter()
        .zip(paper::EQ26_DEN[0])
        .chain(f3.iter().zip(paper::EQ26_DEN[2]))
    {
        assert!(sig4(*got, want), "factor coefficient {got} vs paper {want}");
    }
    // Whole model: coefficients of the normalised polynomials and the response.
    let ours = inv.filter.to_tf();
    let paper26 = paper::eq26();
    for (a, b) in ours
        .num
        .iter()
        .zip(&paper26.num)
        .chain(ours.den.iter().zip(&paper26.den))
    {
        assert!(sig4(*a, *b) || (a - b).abs() < 1e-3, "{a} vs {b}");
    }
    let f: Vec<f64> = (0..=1000)
        .map(|k| 0.1 * (5000f64).powf(k as f64 / 1000.0))
        .collect();
    for (&fr, (a, b)) in f
        .iter()
        .zip(ours.freq_response(&f).iter().zip(paper26.freq_response(&f)))
    {
        assert!((a - b).norm() <= 1e-3 * b.norm(), "{fr} Hz: {a} vs {b}");
    }
    // The all-pass's low-frequency delay: Σ Re[(z+1)/(z−1)] over the NMP zeros.
    let tau0: f64 = inv
        .nmp_zeros
        .iter()
        .map(|z| ((z + 1.0) / (z - 1.0)).re)
        .sum();
    assert!((tau0 - 3.352).abs() < 2e-3, "{tau0}");
    assert!((inv.low_frequency_delay(&p) - tau0).abs() < 1e-3);
}

#[test]
fn every_method_tracks_dc_with_plus_one_despite_the_negative_gain() {
    let p = eq25();
    assert!(p.gain < 0.0);
    for m in [
        InverseMethod::Zmetc,
        InverseMethod::Zpetc,
        InverseMethod::NpzIgnore,
        InverseMethod::Exact { n: 20 },
    ] {
        let inv = design(&p, m).unwrap();
        let t = p.eval(C64::new(1.0, 0.0)) * inv.eval(C64::new(1.0, 0.0));
        assert!((t - 1.0).norm() < 1e-9, "{m:?}: T(1) = {t}");
        let t = inv.clone().with_extra_preview(3).tracking(&p, &[0.0])[0];
        assert!((t - 1.0).norm() < 1e-9, "{m:?} with preview: T(1) = {t}");
    }
}

fn through_eq25(u: &[f64]) -> Vec<f64> {
    let sos = eq25().to_sos().unwrap();
    let c = SosCoeffs::new(&sos).unwrap();
    let mut f = SosFilter::new(&c);
    u.iter().map(|&v| f.step(&c, v)).collect()
}

/// Prints and checks the RMS tracking error through eq. 25 of each inverse on a
/// 10 s, 2–45 Hz random reference (the memo expects, on a 60 Hz band: ZMETC 0.78,
/// ZMETC + 3 samples of preview 0.10, NPZ-ignore 0.05, ZPETC 0.02).
#[test]
fn tracking_error_of_each_inverse_on_a_random_reference() {
    let p = eq25();
    let mut r = band_limited_noise(10_000, 1000.0, 2.0, 45.0, 21).unwrap();
    cosine_taper(&mut r, 200);
    let mut results = Vec::new();
    for (name, inv) in [
        ("zmetc", design(&p, InverseMethod::Zmetc).unwrap()),
        (
            "zmetc+3",
            design(&p, InverseMethod::Zmetc)
                .unwrap()
                .with_extra_preview(3),
        ),
        ("npzi", design(&p, InverseMethod::NpzIgnore).unwrap()),
        ("zpetc", design(&p, InverseMethod::Zpetc).unwrap()),
        (
            "preview20",
            design(&p, InverseMethod::Exact { n: 20 }).unwrap(),
        ),
    ] {
        let ff = FeedforwardInverse::new(inv, &p).unwrap();
        let shaped = ff.shape(&r).unwrap();
        assert_eq!(shaped.drive.len(), r.len() + shaped.lead);
        // The table runs the whole drive; the reference's time 0 is `lead` samples in.
        let y = through_eq25(&shaped.drive)[shaped.lead..].to_vec();
        let raw = rms_index(&r, &y).unwrap();
        let aligned = rms_index_delay_removed(&r, &y, shaped.residual_delay).unwrap();
        println!(
            "{name:>10}: preview {:>2}, residual delay {}, rms error {raw:.4} (delay removed {aligned:.4})",
            shaped.preview_used, shaped.residual_delay
        );
        results.push((name, raw, aligned, shaped.residual_delay));
    }
    let get = |n: &str| results.iter().find(|r| r.0 == n).unwrap();
    // ZMETC without preview is about a 3.4-sample delay: large raw error, small once
    // the known delay is removed.
    assert!(get("zmetc").1 > 0.5 && get("zmetc").1 < 1.0);
    assert_eq!(get("zmetc").3, 3);
    assert!(get("zmetc").2 < 0.1);
    assert!(get("zmetc+3").1 < 0.1);
    assert!(get("npzi").1 < get("zmetc+3").1);
    assert!(get("zpetc").1 < get("npzi").1 && get("zpetc").1 < 0.02);
    assert!(get("preview20").1 < 1e-4);
}

/// The linear plant. The loops below call it with the command of the previous
/// tick, which is the one sample of computation delay (P' = z^-1·P).
struct Plant {
    c: SosCoeffs,
    s: SosFilter,
}

impl Plant {
    fn new(p: &Zpk) -> Self {
        let c = SosCoeffs::new(&p.to_sos().unwrap()).unwrap();
        Plant {
            s: SosFilter::new(&c),
            c,
        }
    }
    fn step(&mut self, u: f64) -> f64 {
        self.s.step(&self.c, u)
    }
}

struct Inputs<'a> {
    uff: &'a [f64],
    d_in: &'a [f64],
    d_out: &'a [f64],
    noise: &'a [f64],
}

fn run_loop(design: &DobDesign, plant: &Zpk, x: Inputs<'_>) -> Vec<f64> {
    let mut dob = DisturbanceObserver::new(design).unwrap();
    let mut p = Plant::new(plant);
    let n = x.uff.len();
    let mut y = vec![0.0; n];
    let mut u = 0.0;
    let mut d_prev = 0.0;
    for k in 0..n {
        // y[k] responds to u[k-1] + d_in[k-1].
        let yk = p.step(u + d_prev) + x.d_out[k];
        y[k] = yk;
        u = dob.step(x.uff[k], yk + x.noise[k]);
        d_prev = x.d_in[k];
    }
    y
}

fn dft(x: &[f64], f: f64, fs: f64) -> C64 {
    x.iter()
        .enumerate()
        .map(|(k, v)| C64::from_polar(*v, -2.0 * PI * f / fs * k as f64))
        .sum()
}

fn zmetc_dob(q: QFilter) -> DobDesign {
    let p = eq25();
    let inv = design(&p, InverseMethod::Zmetc).unwrap();
    DobDesign::new(
        &p,
        &inv,
        DobConfig {
            q,
            io_delay: 1,
            q_delay: None,
        },
    )
    .unwrap()
}

#[test]
fn measured_loop_responses_match_the_analytic_ones() {
    let d = zmetc_dob(QFilter::LowPass {
        fb_hz: 30.0,
        xi: 0.7,
    });
    assert_eq!(
        d.q_delay, 4,
        "ZMETC's 3 samples plus 1 of computation delay"
    );
    assert!(d.nominally_stable(), "nominal loop {:?}", d.nominal_loop());
    let n = 1 << 15;
    let mut imp = vec![0.0; n];
    imp[0] = 1.0;
    let zero = vec![0.0; n];
    let p = eq25();
    let freqs = [0.5, 1.0, 3.0, 10.0, 25.0, 45.0, 60.0, 100.0, 200.0, 400.0];
    // The plant the observer runs on is P' = z^-1 eq. 25 (computation delay); an
    // input disturbance enters with u, an output disturbance with y.
    let cases: [(&str, Inputs<'_>); 4] = [
        (
            "u_ff",
            Inputs {
                uff: &imp,
                d_in: &zero,
                d_out: &zero,
                noise: &zero,
            },
        ),
        (
            "d_in",
            Inputs {
                uff: &zero,
                d_in: &imp,
                d_out: &zero,
                noise: &zero,
            },
        ),
        (
            "d_out",
            Inputs {
                uff: &zero,
                d_in: &zero,
                d_out: &imp,
                noise: &zero,
            },
        ),
        (
            "noise",
            Inputs {
                uff: &zero,
                d_in: &zero,
                d_out: &zero,
                noise: &imp,
            },
        ),
    ];
    for (name, inputs) in cases {
        let y = run_loop(&d, &p, inputs);
        for &f in &freqs {
            let got = dft(&y, f, 1000.0);
            let r = d.nominal_responses(f);
            let want = match name {
                "u_ff" => r.from_feedforward,
                "d_in" => r.from_input_disturbance,
                "d_out" => r.from_output_disturbance,
                _ => r.from_noise,
            };
            assert!(
                (got - want).norm() <= 1e-8 * want.norm().max(1e-6),
                "{name} at {f} Hz: measured {got} vs analytic {want}"
            );
        }
    }
}

#[test]
fn input_disturbance_inside_q_band_is_rejected_by_20_db() {
    let d = zmetc_dob(QFilter::LowPass {
        fb_hz: 30.0,
        xi: 0.7,
    });
    let fs = 1000.0;
    let f0 = 1.0;
    let n = 20_000;
    let dist: Vec<f64> = (0..n)
        .map(|k| (2.0 * PI * f0 * k as f64 / fs).sin())
        .collect();
    let zero = vec![0.0; n];
    let with = run_loop(
        &d,
        &eq25(),
        Inputs {
            uff: &zero,
            d_in: &dist,
            d_out: &zero,
            noise: &zero,
        },
    );
    // Without the observer: the plant alone sees the disturbance.
    let mut plain = Plant::new(&eq25());
    let mut prev = 0.0;
    let without: Vec<f64> = dist
        .iter()
        .map(|&dk| {
            let y = plain.step(prev);
            prev = dk;
            y
        })
        .collect();
    // Steady-state amplitudes over the last 10 whole periods.
    let tail = |y: &[f64]| dft(&y[n - 10_000..], f0, fs).norm();
    let rejection_db = 20.0 * (tail(&with) / tail(&without)).log10();
    let analytic = 20.0
        * (d.nominal_responses(f0).from_input_disturbance.norm()
            / eq25().freq_response(&[f0])[0].norm())
        .log10();
    println!("rejection at {f0} Hz: measured {rejection_db:.2} dB, analytic {analytic:.2} dB");
    assert!(rejection_db <= -20.0, "{rejection_db} dB");
    assert!((rejection_db - analytic).abs() < 0.05);
}

#[test]
fn band_pass_q_removes_the_drift_pole_of_a_dc_free_plant() {
    // An acceleration loop has no DC gain: eq. 25 times a DC-blocking factor.
    let p = eq25();
    let mut zeros = p.zeros.clone();
    zeros.push(C64::new(1.0, 0.0));
    let mut poles = p.poles.clone();
    poles.push(C64::new(0.995, 0.0));
    let dc_free = Zpk::new(zeros, poles, p.gain, p.domain).unwrap();
    let inv = design(&p, InverseMethod::Zmetc).unwrap();
    let make = |q| {
        // Design on the nominal eq. 25, but analyse the loop with the DC-free plant.
        DobDesign::new(
            &dc_free,
            &inv,
            DobConfig {
                q,
                io_delay: 1,
                q_delay: Some(4),
            },
        )
        .unwrap()
    };
    let lp = make(QFilter::LowPass {
        fb_hz: 30.0,
        xi: 0.7,
    });
    let bp = make(QFilter::BandPass {
        fb_hz: 30.0,
        xi: 0.7,
        hp_hz: 0.5,
    });
    // With a low-pass Q the loop has a pole at z = 1 (the table drifts): the
    // return difference vanishes there.
    let at_dc = lp.return_difference(C64::new(1.0, 0.0)).norm();
    assert!(at_dc < 1e-9, "low-pass: |1 + Q·M| at z = 1 is {at_dc}");
    assert!(!lp.nominally_stable());
    assert!(bp.nominally_stable(), "band-pass: {:?}", bp.nominal_loop());
    assert!(bp.q.eval(C64::new(1.0, 0.0)).norm() < 1e-12);
}

#[test]
fn robust_stability_is_measured_and_a_failing_design_names_the_largest_passing_fb() {
    let p = eq25();
    let f: Vec<f64> = (1..=490).map(|k| k as f64).collect();
    // "Measured" plant: the 58 Hz pole pair moved up 5 % and one extra sample of delay.
    let mut poles = p.poles.clone();
    for z in &mut poles {
        if (z.arg().abs() - 0.367).abs() < 0.02 {
            *z = C64::from_polar(z.norm(), z.arg() * 1.05);
        }
    }
    let actual = Zpk::new(p.zeros.clone(), poles, p.gain, p.domain).unwrap();
    let measured: Vec<C64> = f
        .iter()
        .map(|&fr| {
            let z = p.domain.point(fr);
            actual.eval(z) / z
        })
        .collect();
    let ok = zmetc_dob(QFilter::LowPass {
        fb_hz: 20.0,
        xi: 0.7,
    });
    let rep = ok.robust_stability(&f, &measured).unwrap();
    println!("fb 20 Hz: {rep:?}");
    assert!(rep.passes && rep.small_gain < 1.0 && rep.paper_norm < 1.0);
    let bad = zmetc_dob(QFilter::LowPass {
        fb_hz: 300.0,
        xi: 0.7,
    });
    let rep = bad.robust_stability(&f, &measured).unwrap();
    println!("fb 300 Hz: {rep:?}");
    assert!(!rep.passes);
    assert!(rep.small_gain_at_hz > 20.0);
    let best = bad.largest_passing_fb(&f, &measured).unwrap().unwrap();
    println!("largest passing fb {best:.2} Hz");
    assert!(best > 20.0 && best < 300.0);
    let at_best = zmetc_dob(QFilter::LowPass {
        fb_hz: best,
        xi: 0.7,
    });
    assert!(at_best.robust_stability(&f, &measured).unwrap().passes);
    let above = zmetc_dob(QFilter::LowPass {
        fb_hz: best * 1.02,
        xi: 0.7,
    });
    assert!(!above.robust_stability(&f, &measured).unwrap().passes);
}

#[test]
fn online_step_allocates_nothing() {
    let p = eq25();
    let inv = design(&p, InverseMethod::Zmetc).unwrap();
    let d = DobDesign::new(
        &p,
        &inv,
        DobConfig {
            q: QFilter::BandPass {
                fb_hz: 30.0,
                xi: 0.7,
                hp_hz: 0.5,
            },
            io_delay: 1,
            q_delay: None,
        },
    )
    .unwrap();
    let mut ff = FeedforwardInverse::new(inv, &p).unwrap();
    let mut dob = DisturbanceObserver::new(&d).unwrap();
    let mut plant = Plant::new(&p);
    let mut y = 0.0;
    let mut acc = 0.0;
    assert_no_alloc::reset_violation_count();
    assert_no_alloc::assert_no_alloc(|| {
        for k in 0..10_000 {
            let r = (0.05 * k as f64).sin();
            let u = dob.step(ff.step(r), y);
            y = plant.step(u);
            acc += u;
        }
        // Bad numbers do not panic either.
        let u = dob.step(f64::NAN, f64::INFINITY);
        acc += u;
    });
    assert_eq!(assert_no_alloc::violation_count(), 0);
    assert!(acc.is_finite());
    assert_eq!(dob.bad_inputs(), 1);
}

#[test]
fn exact_inverse_with_preview_tracks_eq25_offline() {
    let p = eq25();
    let inv: StableInverse = design(&p, InverseMethod::Exact { n: 30 }).unwrap();
    let mut r = band_limited_noise(4000, 1000.0, 2.0, 60.0, 3).unwrap();
    cosine_taper(&mut r, 200);
    let u = inv.apply_with_preactuation(&r).unwrap();
    let y = through_eq25(&u)[inv.preview..].to_vec();
    let e = rms_index(&r, &y).unwrap();
    assert!(e < 1e-8, "{e}");
    // Dropping the pre-actuation costs accuracy at the start.
    let y2 = through_eq25(&inv.apply_offline(&r).unwrap());
    assert!(rms_index(&r, &y2).unwrap() > e);
}

/// Steps `k` and the general observer on the same closed loop (the plant eq. 25 fed
/// what each observer commands), with bad numbers now and then; they must agree to
/// the bit, bad-input count included.
fn same_as_general<K: ObserverStep>(mut k: K, d: &DobDesign, bad: impl Fn(&K) -> u64) {
    let mut dob = DisturbanceObserver::new(d).unwrap();
    let (mut pa, mut pb) = (Plant::new(&eq25()), Plant::new(&eq25()));
    let (mut ya, mut yb) = (0.0, 0.0);
    for j in 0..4000 {
        let mut r = (0.05 * j as f64).sin() + 0.3 * (0.31 * j as f64).cos();
        let mut y_bad = None;
        if j % 997 == 500 {
            y_bad = Some(f64::NAN);
        }
        if j % 1301 == 700 {
            r = f64::INFINITY;
        }
        let ua = ObserverStep::step(&mut dob, r, y_bad.unwrap_or(ya));
        let ub = k.step(r, y_bad.unwrap_or(yb));
        assert_eq!(ua.to_bits(), ub.to_bits(), "tick {j}: {ua} against {ub}");
        ya = pa.step(ua) + 0.01;
        yb = pb.step(ub) + 0.01;
    }
    assert_eq!(bad(&k), dob.bad_inputs());
    assert!(dob.bad_inputs() >= 6);
}

#[test]
fn the_inline_observer_is_the_general_one_to_the_bit_for_its_shape_only() {
    let p = eq25();
    let qs = [
        QFilter::LowPass {
            fb_hz: 30.0,
            xi: 0.7,
        },
        QFilter::BandPass {
            fb_hz: 30.0,
            xi: 0.7,
            hp_hz: 0.5,
        },
    ];
    let mut matched = 0;
    for method in [
        InverseMethod::Zmetc,
        InverseMethod::NpzIgnore,
        InverseMethod::Zpetc,
    ] {
        let inv = design(&p, method).unwrap();
        for q in qs {
            let config = DobConfig {
                q,
                io_delay: 1,
                q_delay: None,
            };
            let d = DobDesign::new(&p, &inv, config).unwrap();
            let nf = SosCoeffs::new(&d.inverse.filter.to_sos().unwrap())
                .unwrap()
                .len();
            let nq = SosCoeffs::new(&d.q.to_sos().unwrap()).unwrap().len();
            let unit_fir = d.inverse.fir == [1.0];
            let mut found = 0;
            macro_rules! each_shape {
                ($(($a:literal, $b:literal)),*) => {$(
                    match InlineObserver::<$a, $b>::new(&d).unwrap() {
                        Some(k) => {
                            assert_eq!((nf, nq), ($a, $b), "{method:?} {q:?}");
                            found += 1;
                            same_as_general(k, &d, InlineObserver::bad_inputs);
                        }
                        None => assert!(!unit_fir || (nf, nq) != ($a, $b)),
                    }
                )*};
            }
            sismo_core::for_each_inline_shape!(each_shape);
            assert_eq!(
                found,
                usize::from(unit_fir && nf <= 5 && nq <= 3),
                "{method:?} {q:?}"
            );
            matched += found;
        }
    }
    assert!(matched >= 2, "the test must exercise the inline path");
    // A design the general observer refuses, the inline one refuses too.
    let inv = design(&p, InverseMethod::Zmetc).unwrap();
    let config = DobConfig {
        q: qs[1],
        io_delay: 1,
        q_delay: None,
    };
    let mut d = DobDesign::new(&p, &inv, config).unwrap();
    d.q_delay = 0;
    assert!(DisturbanceObserver::new(&d).is_err());
    assert!(InlineObserver::<3, 2>::new(&d).is_err());
}
