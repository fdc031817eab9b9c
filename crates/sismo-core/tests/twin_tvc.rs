//! The digital twin of the paper's table and its three-variable control.

use sismo_core::control::tvc_tune::{TuneMode, tune_rig};
use sismo_core::control::{Gsig, Tvc, TvcConfig, TvcGains, preview_limits};
use sismo_core::plant::{RigParams, Twin, linearise, merritt};
use sismo_core::signal::{Level, band_limited_noise, random, sine};
use sismo_core::spectral::{WelchConfig, WelchPlan};

const G: f64 = 9.80665;

fn hz(w: f64) -> f64 {
    w / (2.0 * std::f64::consts::PI)
}

#[test]
fn oil_column_resonance_is_32_hz_from_the_linearisation() {
    let p = RigParams::default();
    let m = merritt(&p, 0.0).unwrap();
    let l = linearise(&p, 0.0, 0.0, false).unwrap();
    println!(
        "Merritt {:.2} Hz, Jacobian {:.2} Hz, ξh {:.3}",
        hz(m.omega_h),
        hz(l.omega_h),
        l.xi_h
    );
    assert!((hz(m.omega_h) - 32.0).abs() <= 1.5);
    assert!((hz(l.omega_h) - 32.0).abs() <= 1.5);
    assert!(l.xi_h > 0.02 && l.xi_h < 0.2);
    // Moving at 0.1 m/s with friction in the model gives the same mode.
    let moving = linearise(&p, 0.0, 0.1, true).unwrap();
    assert!((hz(moving.omega_h) - hz(l.omega_h)).abs() < 0.5);
    // Stiffer towards the ends (smaller chamber on one side).
    let off = linearise(&p, 0.05, 0.0, false).unwrap();
    assert!(off.omega_h > l.omega_h);
}

#[test]
fn oil_column_resonance_is_32_hz_in_an_open_loop_frf_of_the_twin() {
    // A weak displacement loop (crossover about 0.3 Hz) keeps the table centred;
    // above a few Hz the twin is in open loop. H1 from command to table velocity.
    let p = RigParams::default();
    let mut twin = Twin::new(&p, 3).unwrap();
    let n = 60_000;
    let exc = band_limited_noise(n, 1000.0, 5.0, 80.0, 5).unwrap();
    let mut u = vec![0.0; n];
    let mut v = vec![0.0; n];
    let mut m = twin.step(0.0);
    for k in 0..n {
        u[k] = 0.1 * exc[k] - 3.0 * m.disp;
        m = twin.step(u[k]);
        v[k] = m.table_vel;
    }
    let mut plan = WelchPlan::new(WelchConfig::new(1000.0, 2048)).unwrap();
    let est = plan.cross_spectra(&u, &v).unwrap().frf(1000.0);
    let (f, mag) = est
        .freqs
        .iter()
        .zip(&est.h1)
        .filter(|(f, _)| **f >= 15.0 && **f <= 50.0)
        .map(|(f, h)| (*f, h.norm()))
        .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    println!("open-loop velocity FRF peak at {f:.2} Hz (|H| {mag:.3})");
    assert!((f - 32.0).abs() <= 1.5, "peak at {f} Hz");
}

#[test]
fn valve_delivers_the_spec_velocity_at_two_thirds_of_supply() {
    // Q = K·x·sqrt((Ps − PL)/2) per land at full opening, PL = 2/3 Ps.
    let p = RigParams::default();
    let ps = p.hydraulics.supply_pa;
    let pl = 2.0 / 3.0 * ps;
    let q = p.land_coefficient() * (1.0 + p.valve.underlap) * ((ps - pl) / 2.0).sqrt();
    let v = q / p.piston_area();
    println!("velocity at full opening, PL = 2/3 Ps: {v:.4} m/s");
    assert!((v - 0.34).abs() < 0.34 * 0.03);
    // Force for 2 g on the moving mass needs far less than the stall force.
    assert!(2.0 * G * p.moving_mass() < 0.5 * p.piston_area() * ps);
}

fn tuned(p: &RigParams) -> TvcConfig {
    tune_rig(p, Gsig::DAMPED, TuneMode::Auto).unwrap().0
}

/// Runs TVC on the twin with a reference; returns (table accel, table vel, table disp,
/// max pressure, min pressure, saturated ticks).
fn run(
    p: &RigParams,
    cfg: TvcConfig,
    r: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>, f64, f64, usize) {
    let mut twin = Twin::new(p, 11).unwrap();
    let mut tvc = Tvc::new(cfg).unwrap();
    let mut m = twin.step(0.0);
    let (mut a, mut v, mut x) = (Vec::new(), Vec::new(), Vec::new());
    let (mut pmax, mut pmin, mut sat) = (0.0f64, f64::INFINITY, 0);
    for &rk in r {
        let o = tvc.step(rk, m.disp, m.accel);
        if o.saturated {
            sat += 1;
        }
        m = twin.step(o.command);
        a.push(m.table_accel);
        v.push(m.table_vel);
        x.push(m.table_disp);
        pmax = pmax.max(m.pa).max(m.pb);
        pmin = pmin.min(m.pa).min(m.pb);
    }
    assert!(!twin.diverged());
    (a, v, x, pmax, pmin, sat)
}

fn peak(x: &[f64]) -> f64 {
    x.iter().map(|v| v.abs()).fold(0.0, f64::max)
}

#[test]
fn sine_envelope_meets_stroke_velocity_and_acceleration() {
    let p = RigParams::default();
    let cfg = tuned(&p);
    let lim = &p.limits;
    // Corners: 0.35 Hz stroke-limited, 1 Hz velocity-limited, 10 Hz at 2 g.
    for (f, what) in [(0.35, "stroke"), (1.0, "velocity"), (10.0, "acceleration")] {
        let unit = sine(1000.0, 12.0, f, 1.0, 2.0).unwrap();
        let pv = preview_limits(
            &unit,
            1000.0,
            Gsig::DAMPED,
            lim.stroke_m,
            lim.velocity_m_per_s,
            lim.accel_m_s2,
        )
        .unwrap();
        // Scale to 95 % of the binding limit.
        let k = 0.95 * pv.scale_to_fit;
        let r: Vec<f64> = unit.iter().map(|v| v * k).collect();
        let (a, v, x, pmax, pmin, sat) = run(&p, cfg, &r);
        let (px, pvel, pa) = (peak(&x), peak(&v), peak(&a));
        println!(
            "{f} Hz ({what}): binding {}, table peaks {:.1} mm, {:.3} m/s, {:.2} g; pressures {:.1}–{:.1} MPa; saturated {sat}",
            pv.binding,
            px * 1e3,
            pvel,
            pa / G,
            pmin / 1e6,
            pmax / 1e6
        );
        assert_eq!(pv.binding.name(), what);
        let (got, want) = match what {
            "stroke" => (px, 0.95 * lim.stroke_m),
            "velocity" => (pvel, 0.95 * lim.velocity_m_per_s),
            _ => (pa, 0.95 * lim.accel_m_s2),
        };
        // Capability: the twin reaches the corner (TVC gain errors may overshoot it).
        assert!(
            got >= 0.9 * want && got <= 1.5 * want,
            "{what}: {got} vs {want}"
        );
        assert!(pmax <= p.hydraulics.relief_pa && pmin >= p.hydraulics.min_pa);
        assert!(sat < r.len() / 100, "{sat} saturated ticks");
    }
}

#[test]
fn bang_bang_drive_keeps_pressures_in_limits_and_the_end_stops_hold() {
    let p = RigParams::default();
    let mut twin = Twin::new(&p, 1).unwrap();
    let (mut pmax, mut pmin, mut xmax) = (0.0f64, f64::INFINITY, 0.0f64);
    for k in 0..10_000 {
        let u = if (k / 700) % 2 == 0 { 1.0 } else { -1.0 };
        let m = twin.step(u);
        for v in [m.pa, m.pb, m.table_disp, m.accel, m.disp] {
            assert!(v.is_finite());
        }
        pmax = pmax.max(m.pa).max(m.pb);
        pmin = pmin.min(m.pa).min(m.pb);
        xmax = xmax.max(twin.state()[0].abs());
    }
    println!("bang-bang: pressures {pmin:.3e}–{pmax:.3e} Pa, rod travel {xmax:.4} m");
    assert!(pmax <= p.hydraulics.relief_pa && pmin >= p.hydraulics.min_pa);
    assert!(
        xmax > p.cylinder.half_stroke_m,
        "the drive should reach the end stops"
    );
    assert!(
        xmax < p.cylinder.half_stroke_m + 0.002,
        "end stops must hold ({xmax})"
    );
    assert!(!twin.diverged());
}

#[test]
fn tvc_reaches_50_hz_without_hand_set_gains_and_suppresses_the_32_hz_peak() {
    let p = RigParams::default();
    let (cfg, rep) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).unwrap();
    assert!(rep.stable && rep.modulus_margin >= 0.5);
    // FRF of the twin from the acceleration reference to the table acceleration,
    // 0.5 g RMS random 2–100 Hz, 60 s.
    let r = random(1000.0, 60.0, 1.0, 100.0, Level::Rms(0.5 * G), 0.5, 2).unwrap();
    let mut rr = r.clone();
    rr.extend(std::iter::repeat_n(0.0, 3000));
    let (a, _, x, _, _, _) = run(&p, cfg, &rr);
    let mut plan = WelchPlan::new(WelchConfig::new(1000.0, 2048)).unwrap();
    let n = r.len();
    let est = plan.cross_spectra(&r, &a[..n]).unwrap().frf(1000.0);
    let level: f64 = {
        let v: Vec<f64> = est
            .freqs
            .iter()
            .zip(&est.h1)
            .filter(|(f, _)| **f >= 5.0 && **f <= 10.0)
            .map(|(_, h)| h.norm())
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let bw = est
        .freqs
        .iter()
        .zip(&est.h1)
        .find(|(f, h)| **f > 10.0 && h.norm() < level / std::f64::consts::SQRT_2)
        .map(|(f, _)| *f)
        .unwrap_or(500.0);
    let peak_db = est
        .freqs
        .iter()
        .zip(&est.h1)
        .filter(|(f, _)| **f >= 20.0 && **f <= 45.0)
        .map(|(_, h)| 20.0 * (h.norm() / level).log10())
        .fold(f64::NEG_INFINITY, f64::max);
    println!(
        "auto TVC: Kfd {:.1}, Kfa {:.5}, Krv {:.5}, Kra {:.3e}; twin bandwidth {bw:.1} Hz, 20–45 Hz peak {peak_db:+.2} dB (model {:.1} Hz)",
        cfg.gains.kfd, cfg.gains.kfa, cfg.gains.krv, cfg.gains.kra, rep.accel_bandwidth_hz
    );
    assert!(bw >= 50.0, "bandwidth {bw} Hz");
    assert!(peak_db <= 3.0, "32 Hz region peaks at {peak_db} dB");
    // Displacement loop stable: the table comes back to rest after the reference.
    let tail = &a[n + 1500..];
    let rms = (tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rms < 0.01 * G, "residual motion {rms} m/s²");
    assert!(x[n + 2999].abs() < 0.005);
}

#[test]
fn analytic_gains_that_ignore_the_valve_are_refused() {
    // Eq. 6 with ωr = 2π·60 Hz ignores the 120 Hz valve and the 2 ms of delays: the
    // Nyquist test of the loop model rejects it with a message naming the gains.
    let p = RigParams::default();
    let err = tune_rig(&p, Gsig::DAMPED, TuneMode::Analytic).unwrap_err();
    assert!(err.to_string().contains("unstable"), "{err}");
    // And hand-set gains from the automatic tuning pass.
    let (cfg, _) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).unwrap();
    let g: TvcGains = cfg.gains;
    assert!(tune_rig(&p, Gsig::DAMPED, TuneMode::Manual(g)).is_ok());
}

#[test]
fn twin_is_deterministic_for_a_seed() {
    let p = RigParams::default();
    let cfg = tuned(&p);
    let r = random(1000.0, 2.0, 2.0, 45.0, Level::Peak(0.5 * G), 0.2, 4).unwrap();
    let a1 = run(&p, cfg, &r).0;
    let a2 = run(&p, cfg, &r).0;
    assert_eq!(a1, a2);
}

#[test]
fn bad_rig_values_are_refused_naming_the_key() {
    // The rig `change` makes of the default one is refused with a message holding
    // `what`; returns the rig.
    fn refused(change: impl FnOnce(&mut RigParams), what: &str) -> RigParams {
        let mut p = RigParams::default();
        change(&mut p);
        let e = p.validate().expect_err(what).to_string();
        assert!(e.contains(what), "{e}");
        p
    }
    refused(|p| p.mass.platform_kg = -1.0, "mass.platform_kg");
    refused(
        |p| p.cylinder.dead_volume_m3 = 0.0,
        "cylinder.dead_volume_m3",
    );
    refused(
        |p| p.friction.smoothing_velocity_m_per_s = 1e-7,
        "too stiff",
    );
    // The joint mode's turn per step: 4.76 rad (2e9 N/m at 3 sub-steps) is
    // accepted; 5.32 (2.5e9 N/m) is refused, and accepted at 4 sub-steps.
    let mut p = RigParams::default();
    p.joint.stiffness_n_per_m = 2e9;
    assert!(p.validate().is_ok());
    let mut p = refused(
        |p| p.joint.stiffness_n_per_m = 2.5e9,
        "joint.stiffness_n_per_m",
    );
    p.simulation.substeps = 4;
    assert!(p.validate().is_ok());
    let p = refused(|p| p.limits.stroke_m = 0.2, "limits.stroke_m");
    assert!(Twin::new(&p, 0).is_err());
}

/// Evidence for the default reference generator (DESIGN trap: eq. 5 as printed has
/// ζ = 0.096). El Centro time-compressed by half at 0.3 g, TVC on the twin, each
/// generator: stroke used, what is left ringing after the record, tracking.
#[test]
fn damped_generator_uses_less_stroke_and_rings_less_for_the_same_tracking() {
    let p = RigParams::default();
    let text = std::fs::read_to_string(format!(
        "{}/../../assets/ground-motions/RSN6_IMPVALL.I_I-ELC180-hor1.AT2",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let rec = sismo_core::signal::parse_at2(&text).unwrap();
    let mut r =
        sismo_core::signal::record_to_reference(&rec.values_g, rec.dt, 0.5, 1000.0).unwrap();
    sismo_core::signal::scale_to(&mut r, Level::Peak(0.3 * G)).unwrap();
    let n = r.len();
    let mut rr = r.clone();
    rr.extend(std::iter::repeat_n(0.0, 8000));
    let mut out = Vec::new();
    for (name, gsig) in [("damped", Gsig::DAMPED), ("paper", Gsig::PAPER)] {
        let (cfg, _) = tune_rig(&p, gsig, TuneMode::Auto).unwrap();
        let (a, _, x, _, _, _) = run(&p, cfg, &rr);
        let stroke = peak(&x[..n]);
        let ringing = peak(&x[n + 1000..]);
        let e: f64 = (0..n).map(|k| (a[k] - r[k]).powi(2)).sum::<f64>();
        let idx = (e / r.iter().map(|v| v * v).sum::<f64>()).sqrt();
        println!(
            "{name:>6}: ζ {:.3}, stroke used {:.1} mm, left ringing {:.2} mm after the record, RMS index {idx:.3}",
            gsig.damping(),
            stroke * 1e3,
            ringing * 1e3
        );
        out.push((stroke, ringing, idx));
    }
    let (d, pp) = (out[0], out[1]);
    assert!(d.0 < 0.7 * pp.0, "stroke: damped {} vs paper {}", d.0, pp.0);
    assert!(d.1 < pp.1, "ringing: damped {} vs paper {}", d.1, pp.1);
    assert!(
        d.2 <= pp.2 * 1.05,
        "tracking: damped {} vs paper {}",
        d.2,
        pp.2
    );
}

/// A specimen on the table (research memo §7): 150 kg at 5 Hz on the bare 380 kg
/// platform moves the oil-column mode from 32 Hz towards 38 Hz (above f_s the
/// specimen decouples) and adds a mode near its own frequency.
#[test]
fn specimen_moves_the_oil_column_mode_up_and_adds_its_own() {
    let mut p = RigParams::default();
    p.mass.payload_kg = 0.0;
    p.specimen.mass_kg = 150.0;
    p.specimen.frequency_hz = 5.0;
    p.specimen.damping_ratio = 0.02;
    let l = linearise(&p, 0.0, 0.0, false).unwrap();
    assert_eq!(l.n, 10);
    let freqs: Vec<f64> = l
        .eigenvalues
        .iter()
        .filter(|e| e.im > 0.0)
        .map(|e| hz(e.norm()))
        .collect();
    println!("modes with the specimen: {freqs:.2?} Hz");
    assert!(freqs.iter().any(|f| (f - 5.0).abs() < 0.5), "specimen mode");
    assert!(
        freqs.iter().any(|f| (36.0..=40.0).contains(f)),
        "oil column near 38 Hz"
    );
    // The twin runs with it, deterministic and bounded.
    let cfg = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).unwrap().0;
    let r = random(1000.0, 3.0, 2.0, 45.0, Level::Peak(0.3 * G), 0.2, 9).unwrap();
    let (a, _, _, _, _, _) = run(&p, cfg, &r);
    assert!(a.iter().all(|v| v.is_finite() && v.abs() < 5.0 * G));
}

/// The reference of the fine-step test: the benchmark's work (`twin_tvc_10s`: the
/// twin with TVC on a 0.5 g 2–45 Hz random reference, 10 s), or a 0.8 Hz sine of
/// 80 mm, most of the stroke (the chambers' volumes then swing far from the
/// mid-stroke ones the exponential step's linear part is built on).
#[derive(Clone, Copy)]
enum FineCase {
    Random,
    LongStroke,
    /// The random run on a joint of 2e9 N/m, whose mode turns 4.76 rad per
    /// default step (the rig check accepts up to 5; from 3e9 N/m on, runs at any
    /// step disagree with the fine one by more than they do with each other).
    StiffJoint,
    /// The random run on the harshest corner of the default study's box (`sismo
    /// study`): no payload, twice the friction, oil at 0.7 of its bulk modulus, a
    /// valve 1.3 times as fast.
    StudyCorner,
    /// The random run with the accelerometer on the platform instead of the rod.
    TableAccelerometer,
}

/// 10 s of a case at `substeps` sub-steps per tick; returns the true platform
/// acceleration and the measured (anti-aliased) one.
fn tvc_run_at(case: FineCase, substeps: usize, ideal_converters: bool) -> (Vec<f64>, Vec<f64>) {
    let mut p = RigParams::default();
    let (cfg, _) = tune_rig(&p, Gsig::DAMPED, TuneMode::Auto).unwrap();
    p.simulation.substeps = substeps;
    match case {
        FineCase::StiffJoint => p.joint.stiffness_n_per_m = 2e9,
        FineCase::StudyCorner => {
            p.mass.payload_kg = 0.0;
            p.friction.coulomb_n *= 2.0;
            p.friction.static_n *= 2.0;
            p.friction.viscous_n_s_per_m *= 2.0;
            p.hydraulics.bulk_modulus_pa *= 0.7;
            p.valve.natural_freq_hz *= 1.3;
        }
        FineCase::TableAccelerometer => {
            p.sensors.accelerometer = sismo_core::plant::AccelLocation::Table;
        }
        FineCase::Random | FineCase::LongStroke => {}
    }
    if ideal_converters {
        p.sensors.adc_bits = 31;
        p.sensors.dac_bits = 31;
    }
    let r = match case {
        FineCase::Random
        | FineCase::StiffJoint
        | FineCase::StudyCorner
        | FineCase::TableAccelerometer => {
            random(1000.0, 10.0, 2.0, 45.0, Level::Peak(0.5 * G), 0.25, 1).unwrap()
        }
        FineCase::LongStroke => {
            let w = 2.0 * std::f64::consts::PI * 0.8;
            (0..10_000)
                .map(|k| {
                    let t = k as f64 * 1e-3;
                    // Faded in over 2 s, then 80 mm of displacement.
                    -0.08 * w * w * (w * t).sin() * (t / 2.0).min(1.0)
                })
                .collect()
        }
    };
    let mut twin = Twin::new(&p, 1).unwrap();
    let mut tvc = Tvc::new(cfg).unwrap();
    let mut m = twin.step(0.0);
    let (mut truth, mut measured) = (Vec::new(), Vec::new());
    for &rk in &r {
        let o = tvc.step(rk, m.disp, m.accel);
        m = twin.step(o.command);
        truth.push(m.table_accel);
        measured.push(m.accel);
    }
    (truth, measured)
}

fn rel_rms(a: &[f64], b: &[f64]) -> f64 {
    let e: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let n: f64 = b.iter().map(|y| y * y).sum();
    (e / n).sqrt()
}

/// The twin's integration against the truth: its acceleration at the default
/// sub-steps that every run uses stays within 1e-3 (relative RMS) of a run at a
/// ten times finer step, and the error falls when the step halves. Measured at
/// the default 3 sub-steps (platform, then measured): on the benchmark's run
/// 5.8e-5 and 9.2e-5 (8.5e-6 at 6); on the long stroke 3.0e-5 and 3.6e-5; on the
/// stiff joint 7.2e-5 and 1.1e-4; on the study's corner 1.8e-4 and 1.0e-4; with
/// the accelerometer on the platform 5.9e-5 and 6.5e-5. The error falls 4.4–12
/// times at 6 sub-steps, not 16: what is left at this size comes from the
/// model's non-smooth parts and falls at about second order (4.4–5.6 times
/// measured with the friction and the play removed too). The previous schemes
/// for comparison, on the benchmark's run: with the anti-alias filter on RK4
/// stages, 3.9e-4 and 4.5e-4 at 5 sub-steps; with the filter exact and the
/// sub-steps where the friction reverses taken whole, 4.1e-4 and 6.1e-4 at 3
/// (2.4e-3 on the study's corner), 2.2e-4 and 3.2e-4 at 4. The converters
/// are ideal here: a 12-bit DAC level that flips on a difference of one ulp
/// turns any two runs 1 % apart whatever the step (measured: 1.0 %, 0.96 %,
/// 0.83 % at 10, 20 and 40 RK4 sub-steps), which says nothing about the
/// integrator.
#[test]
fn the_twin_at_its_step_stays_within_1e_3_of_a_ten_times_finer_step() {
    let n = RigParams::default().simulation.substeps;
    for case in [
        FineCase::Random,
        FineCase::LongStroke,
        FineCase::StiffJoint,
        FineCase::StudyCorner,
        FineCase::TableAccelerometer,
    ] {
        let (fine, fine_meas) = tvc_run_at(case, 10 * n, true);
        let (t1, m1) = tvc_run_at(case, n, true);
        let (t2, _) = tvc_run_at(case, 2 * n, true);
        let e1 = rel_rms(&t1, &fine);
        let e2 = rel_rms(&t2, &fine);
        let m = rel_rms(&m1, &fine_meas);
        println!(
            "platform acceleration: {n} sub-steps {e1:.2e}, {} sub-steps {e2:.2e}; measured (anti-aliased) at {n}: {m:.2e}",
            2 * n
        );
        assert!(e1 <= 1e-3, "{n} sub-steps: {e1:.3e} from the fine step");
        assert!(
            e2 < e1 / 3.0,
            "the error does not fall faster than at first order with the step: {e1:.2e} → {e2:.2e}"
        );
        // The measured channel too: the anti-alias filters are integrated with the plant.
        assert!(m <= 1e-3, "measured: {m:.3e}");
        // What the default scheme holds beyond the bound, so that losing a part of
        // it shows: with the friction's reversals taken whole the benchmark's run
        // leaves 4.1e-4 and 6.1e-4 at 3 sub-steps (seen red), in halves 5.8e-5 and
        // 9.2e-5; the largest of the cases is the study's corner, 1.8e-4.
        assert!(
            e1 <= 3e-4 && m <= 3e-4,
            "{n} sub-steps: {e1:.3e} / {m:.3e}, over what the scheme holds"
        );
    }
}
