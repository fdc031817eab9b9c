//! The paper's §4 procedure on any [`Table`]: tune TVC, identify the TVC-controlled
//! table, design the inverses and the observer — and compare controllers.
//!
//! Each step is a typed function: settings in, results out. [`design`] runs them
//! in order and returns the [`Design`] (saved as `design.json`) together with the
//! evidence behind it (the FRFs and fits) for reports and figures.

use crate::LabError;
use crate::controllers::ControllerKind;
use crate::design::{
    Design, FORMAT, FORMAT_VERSION, FrictionFile, IdentificationFile, InverseFile, ModelFileEntry,
    ObserverFile, PrecisionChoice, SensingFile, Track, TuningSummary, TvcFile, ValidationRun,
    ZpkFile,
};
use crate::summary::{RunSummary, summarise};
use crate::table::Table;
use crate::tuning::tune_measured;
use rayon::prelude::*;
use sismo_core::C64;
use sismo_core::control::tvc_tune::tune_rig;
use sismo_core::control::{DobConfig, DobDesign, Gsig, Tvc, TvcConfig, preview_limits};
use sismo_core::friction::{
    FrictionPath, fit_friction, measured_friction, velocity_from_displacement,
};
use sismo_core::ident::{FitOptions, FitReport, FrfData, fit_frf};
use sismo_core::inverse::{InverseMethod, StableInverse, design as design_inverse};
use sismo_core::plant::LimitParams;
use sismo_core::signal::{G, Level, random};
use sismo_core::spectral::{FrfEstimate, WelchConfig, WelchPlan};
use sismo_core::tf::Zpk;
use sismo_rt::controller::TvcController;
use sismo_rt::offline::RunRecord;

pub use crate::settings::{DesignSettings, Tuned, segment_length};

/// Step 1: tune TVC. On the twin, the paper's procedure on its linearised model; on
/// a rig, from responses measured on it ([`crate::tuning`]).
pub fn tune(table: &mut dyn Table, s: &DesignSettings) -> Result<Tuned, LabError> {
    if let Some(params) = table.twin_params().filter(|_| !s.measured_tuning) {
        let (config, report) = tune_rig(params, s.gsig, s.tune)
            .map_err(|e| LabError::Refused(format!("tuning: {e}")))?;
        let summary =
            TuningSummary::from_report("twin-model", &report, Some(report.analytic), None);
        return Ok(Tuned {
            config,
            report,
            summary,
        });
    }
    tune_measured(table, s)
}

/// Step 2's result: the identification test and its FRFs and fits.
#[derive(Debug, Clone)]
pub struct Identified {
    /// The test's record.
    pub record: RunRecord,
    /// H1 from the generator's acceleration a_g to the measured acceleration.
    pub frf: FrfEstimate,
    /// H1 from the acceleration reference to the measured acceleration.
    pub frf_full: FrfEstimate,
    /// The (6,6) fit (the paper's model).
    pub fit66: FitReport,
    /// The best (3,6) fit with an explicit delay, if one is stable.
    pub fit_delay: Option<FitReport>,
    /// For the design file.
    pub file: IdentificationFile,
}

fn estimate_frf(r: &[f64], y: &[f64], fs: f64, nperseg: usize) -> Result<FrfEstimate, LabError> {
    let mut plan = WelchPlan::new(WelchConfig::new(fs, nperseg)).map_err(LabError::core("H1"))?;
    Ok(plan
        .cross_spectra(r, y)
        .map_err(LabError::core("H1"))?
        .frf(fs))
}

/// The curve fit of the procedure over `band` (the identification's band): equation
/// error (Levy) refined by Sanathanan–Koerner iterations and Levenberg–Marquardt on
/// the output error, each bin weighted by 1/|H|² (relative error, what an inverse
/// needs) times n_d·γ²/(1 − γ²) of its coherence (γ² capped at 0.99; bins below
/// γ² = 0.5 left out), so the bins the test measured well steer the fit
/// (`sismo_core::ident`).
fn fit(
    est: &FrfEstimate,
    nb: usize,
    na: usize,
    delay: usize,
    band: (f64, f64),
) -> Result<FitReport, LabError> {
    let mut o = FitOptions::new(nb, na);
    o.delay = delay;
    o.band_hz = Some(band);
    o.min_coherence = 0.5;
    fit_frf(
        &FrfData {
            freqs_hz: &est.freqs,
            h: &est.h1,
            coherence: Some(&est.coherence),
            segments: est.segments,
            fs: est.fs,
        },
        &o,
    )
    .map_err(LabError::core(format!(
        "curve fit ({nb},{na}) with delay {delay}"
    )))
}

/// Step 2: the identification test through the same loop that later runs the
/// tests (TVC alone on a random excitation), H1 and the curve fits.
pub fn identify(
    table: &mut dyn Table,
    tvc: &TvcConfig,
    s: &DesignSettings,
) -> Result<Identified, LabError> {
    let fs = table.fs();
    let hi = s.ident_band_hz.1.min(0.45 * fs);
    let lo = s.ident_band_hz.0;
    if !(s.ident_duration_s.is_finite()
        && s.ident_duration_s >= 10.0
        && s.ident_duration_s <= 3600.0)
    {
        return Err(LabError::Settings(format!(
            "the identification test must last 10–3600 s, got {} s",
            s.ident_duration_s
        )));
    }
    if !(s.ident_peak_m_s2.is_finite() && s.ident_peak_m_s2 > 0.0) {
        return Err(LabError::Settings(format!(
            "the identification peak must be positive, got {} m/s²",
            s.ident_peak_m_s2
        )));
    }
    let excitation = random(
        fs,
        s.ident_duration_s,
        lo,
        hi,
        Level::Peak(s.ident_peak_m_s2),
        0.5,
        s.seed,
    )
    .map_err(|e| LabError::Settings(format!("identification excitation: {e}")))?;
    let lim = table.limits();
    let pv = preview_limits(
        &excitation,
        fs,
        tvc.gsig,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .map_err(LabError::core("limits preview"))?;
    if !pv.fits() {
        // The setting by name: a front end shows its own option for it.
        return Err(LabError::Setting {
            name: "ident_peak",
            allowed: format!(
                "(0, {:.3}] g on this rig (at {:.2} g the identification excitation exceeds its {} limit; {:.3} g leaves a margin)",
                pv.scale_to_fit * s.ident_peak_m_s2 / G,
                s.ident_peak_m_s2 / G,
                pv.binding,
                0.95 * pv.scale_to_fit * s.ident_peak_m_s2 / G
            ),
            value: format!("{}", s.ident_peak_m_s2 / G),
        });
    }
    let tvc_run = Tvc::new(*tvc).map_err(|e| LabError::Design(format!("tvc: {e}")))?;
    let mut ctrl = TvcController::new(tvc_run, &excitation);
    let record = table.play(&mut ctrl, s.seed.wrapping_add(100), "identification")?;
    let nperseg = segment_length(fs, s.ident_duration_s);
    // The loop seen from a_ref contains the generator's s²·Gsig, known exactly, with a
    // double zero at DC that a 2–100 Hz fit cannot place (it lands a zero near z = 1
    // and the inverse gets a pole there). So identify the rest: from the generator's
    // own acceleration a_g to the measured acceleration.
    let (frf, frf_full) = rayon::join(
        || estimate_frf(&record.a_gen, &record.accel, fs, nperseg),
        || estimate_frf(&record.reference, &record.accel, fs, nperseg),
    );
    let (frf, frf_full) = (frf?, frf_full?);
    // The (6,6) fit and the ten delayed (3,6) ones are independent: side by side,
    // the best delayed one then chosen in delay order (the first of equals).
    let fits: Vec<Result<FitReport, LabError>> = (0..=10usize)
        .into_par_iter()
        .map(|d| {
            if d == 0 {
                fit(&frf, 6, 6, 0, (lo, hi))
            } else {
                fit(&frf, 3, 6, d, (lo, hi))
            }
        })
        .collect();
    let mut fits = fits.into_iter();
    let fit66 = fits
        .next()
        .ok_or_else(|| LabError::Internal("no (6,6) fit".into()))??;
    let mut fit_delay: Option<FitReport> = None;
    for r in fits {
        if let Ok(r) = r
            && r.stable
            && fit_delay
                .as_ref()
                .is_none_or(|b| r.rms_rel_error < b.rms_rel_error)
        {
            fit_delay = Some(r);
        }
    }
    let mut coh: Vec<f64> = frf
        .freqs
        .iter()
        .zip(&frf.coherence)
        .filter(|(f, _)| **f >= lo && **f <= hi)
        .map(|(_, c)| *c)
        .collect();
    coh.sort_by(f64::total_cmp);
    let median_coherence = coh.get(coh.len() / 2).copied().unwrap_or(0.0);
    let file = IdentificationFile {
        excitation: format!(
            "random {lo}–{hi} Hz, {:.3} g peak, {} s, seed {}",
            s.ident_peak_m_s2 / G,
            s.ident_duration_s,
            s.seed
        ),
        duration_s: s.ident_duration_s,
        peak_m_s2: s.ident_peak_m_s2,
        band_hz: [lo, hi],
        path: "input: the TVC generator's acceleration a_g (s²·Gsig of the reference, known exactly); output: the measured acceleration".into(),
        nperseg,
        averages: frf.segments,
        median_coherence,
    };
    Ok(Identified {
        record,
        frf,
        frf_full,
        fit66,
        fit_delay,
        file,
    })
}

/// Velocity amplitudes of the friction test's segments, as fractions of its largest:
/// dense near zero velocity, where the Stribeck term lives.
const FRICTION_LEVELS: [f64; 5] = [1.0 / 80.0, 1.0 / 40.0, 1.0 / 20.0, 0.25, 1.0];
/// Frequency of the friction test's sines, Hz.
const FRICTION_TEST_HZ: f64 = 1.0;

/// The friction test's reference, `duration` s long: one sine segment per level of
/// [`FRICTION_LEVELS`], each under a sin² envelope, at [`FRICTION_TEST_HZ`]. The
/// largest velocity amplitude is 0.12 m/s or less if the rig's velocity (35 %) or
/// stroke (a quarter) needs it. Returns the reference and that amplitude.
pub fn friction_test_reference(fs: f64, lim: &LimitParams, duration: f64) -> (Vec<f64>, f64) {
    let w = 2.0 * std::f64::consts::PI * FRICTION_TEST_HZ;
    let vmax = 0.12_f64
        .min(0.35 * lim.velocity_m_per_s)
        .min(0.25 * lim.stroke_m * w);
    let segment = duration / FRICTION_LEVELS.len() as f64;
    let n = (segment * fs).round() as usize;
    let mut r = Vec::with_capacity(n * FRICTION_LEVELS.len());
    for level in FRICTION_LEVELS {
        let a = level * vmax * w;
        for k in 0..n {
            let t = k as f64 / fs;
            let env = (std::f64::consts::PI * t / segment).sin().powi(2);
            r.push(a * env * (w * t).cos());
        }
    }
    (r, vmax)
}

/// The friction identification's result.
#[derive(Debug, Clone)]
pub struct FrictionIdentified {
    /// The friction test's record.
    pub record: RunRecord,
    /// For the design file.
    pub file: FrictionFile,
}

impl FrictionIdentified {
    /// The friction force the test measured against the velocity, through the fit's
    /// own filters (`sismo_core::friction::measured_friction`), for figures: (m/s, N).
    pub fn measured(&self, fs: f64) -> (Vec<f64>, Vec<f64>) {
        let force = cylinder_force(&self.record, self.file.piston_area_m2);
        measured_friction(
            &force,
            &self.record.accel,
            &self.record.disp,
            fs,
            &self.file.fit,
        )
    }
}

/// The cylinder's force `A·(pa − pb)` along a record, N.
fn cylinder_force(rec: &RunRecord, area: f64) -> Vec<f64> {
    rec.pa
        .iter()
        .zip(&rec.pb)
        .map(|(a, b)| area * (a - b))
        .collect()
}

/// Low-pass of the velocity that predicts friction along the identification
/// record, Hz.
const PATH_VELOCITY_HZ: f64 = 50.0;

/// Step 2b: the friction test (TVC alone, slow sines at several velocity
/// amplitudes), the friction law fitted to the cylinder force `A·(pa − pb)` it
/// measured, and the friction path measured on the identification record by two-input
/// H1 (`sismo_core::friction`). `Ok(None)` with the reason when the table reports no
/// chamber pressures. Nothing of the twin's friction is read: only the rig file's
/// piston area.
pub fn identify_friction(
    table: &mut dyn Table,
    tvc: &TvcConfig,
    identified: &Identified,
    s: &DesignSettings,
) -> Result<Result<FrictionIdentified, String>, LabError> {
    match friction_test(table, tvc, s)? {
        Ok(t) => friction_from_test(t, table.fs(), identified, s),
        Err(why) => Ok(Err(why)),
    }
}

/// The friction test played and its law fitted: what needs the table but not
/// the identification (so it may run beside it).
pub struct FrictionTest {
    record: RunRecord,
    test: String,
    area: f64,
    law: sismo_core::friction::FrictionFit,
}

/// Plays the friction test on `table` and fits the friction law to it;
/// `Ok(Err(why))` when the table cannot give one.
pub fn friction_test(
    table: &mut dyn Table,
    tvc: &TvcConfig,
    s: &DesignSettings,
) -> Result<Result<FrictionTest, String>, LabError> {
    let fs = table.fs();
    let lim = table.limits();
    if !(s.friction_duration_s.is_finite() && (10.0..=600.0).contains(&s.friction_duration_s)) {
        return Err(LabError::Settings(format!(
            "the friction test must last 10–600 s, got {} s",
            s.friction_duration_s
        )));
    }
    let (r, vmax) = friction_test_reference(fs, &lim, s.friction_duration_s);
    let pv = preview_limits(
        &r,
        fs,
        tvc.gsig,
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .map_err(LabError::core("limits preview"))?;
    if !pv.fits() {
        return Ok(Err(format!(
            "the friction test would exceed the rig's {} limit; friction is not identified",
            pv.binding
        )));
    }
    let area = table.piston_area_m2();
    if !(area.is_finite() && area > 0.0) {
        return Ok(Err(format!(
            "the rig file's piston area is {area} m²; friction is not identified"
        )));
    }
    let tvc_run = Tvc::new(*tvc).map_err(|e| LabError::Design(format!("tvc: {e}")))?;
    let mut ctrl = TvcController::new(tvc_run, &r);
    let record = table.play(&mut ctrl, s.seed.wrapping_add(400), "friction test")?;
    if record.pa.iter().chain(&record.pb).any(|p| !p.is_finite()) {
        return Ok(Err(
            "the table reports no chamber pressures: friction is not identified, and precision \
             runs without friction compensation"
                .into(),
        ));
    }
    let force = cylinder_force(&record, area);
    let test = format!(
        "TVC alone, {FRICTION_TEST_HZ} Hz sines under sin² envelopes of {:.1} s at velocity \
         amplitudes {} mm/s, seed {}",
        s.friction_duration_s / FRICTION_LEVELS.len() as f64,
        FRICTION_LEVELS
            .iter()
            .map(|l| format!("{:.1}", 1e3 * l * vmax))
            .collect::<Vec<_>>()
            .join(", "),
        s.seed.wrapping_add(400)
    );
    let law = match fit_friction(&force, &record.accel, &record.disp, fs, fs as usize) {
        Ok(f) => f,
        Err(e) => {
            return Ok(Err(format!(
                "the friction fit failed ({e}); friction is not compensated"
            )));
        }
    };
    Ok(Ok(FrictionTest {
        record,
        test,
        area,
        law,
    }))
}

/// The friction path on the identification record, the model with friction
/// conditioned out and its inverses, from a friction test.
fn friction_from_test(
    t: FrictionTest,
    fs: f64,
    identified: &Identified,
    s: &DesignSettings,
) -> Result<Result<FrictionIdentified, String>, LabError> {
    let FrictionTest {
        record,
        test,
        area,
        law,
    } = t;
    // The friction path on the identification record.
    let rec = &identified.record;
    let v = velocity_from_displacement(
        &rec.disp,
        fs,
        PATH_VELOCITY_HZ.min(0.4 * fs),
        law.disp_shift_samples,
    );
    let fr: Vec<f64> = v.iter().map(|&x| law.model.force(x)).collect();
    let nperseg = identified.file.nperseg;
    let path = FrictionPath::estimate(&rec.a_gen, &fr, &rec.accel, fs, nperseg)
        .map_err(LabError::core("friction path"))?;
    let [lo, hi] = identified.file.band_hz;
    let est = FrfEstimate {
        freqs: path.freqs.clone(),
        h1: path.h_linear.clone(),
        h2: path.h_linear.clone(),
        coherence: path.coherence.clone(),
        segments: path.segments,
        fs,
    };
    let fitted = fit(&est, 6, 6, 0, (lo, hi))?;
    let model = fitted.model.to_zpk();
    if !model.is_stable() {
        return Ok(Err(
            "the (6,6) model with friction conditioned out is unstable; friction is not compensated"
                .into(),
        ));
    }
    let mut inverses = Vec::new();
    for m in [
        InverseMethod::Zpetc,
        InverseMethod::NpzIgnore,
        InverseMethod::Exact { n: s.exact_preview },
    ] {
        match design_inverse(&model, m) {
            Ok(i) => inverses.push(InverseFile::new(&i, &model)),
            Err(e) => {
                return Ok(Err(format!(
                    "the {} inverse of the friction-conditioned model failed ({e}); friction is not compensated",
                    m.name()
                )));
            }
        }
    }
    let rows: Vec<[f64; 3]> = path
        .freqs
        .iter()
        .zip(&path.h_friction)
        .filter(|(f, _)| **f >= 0.5 * lo && **f <= (1.25 * hi).min(0.5 * fs))
        .map(|(f, h)| [*f, h.re, h.im])
        .collect();
    Ok(Ok(FrictionIdentified {
        record,
        file: FrictionFile {
            test,
            piston_area_m2: area,
            fit: law,
            path_band_hz: [lo, hi],
            path: rows,
            model: ModelFileEntry::from_fit(&fitted, 6, 6),
            inverses,
        },
    }))
}

/// Step 3's result: the inverses and observers, with what was decided.
#[derive(Debug, Clone)]
pub struct Inverses {
    /// Every inverse, named by its method.
    pub inverses: Vec<StableInverse>,
    /// Every observer tried, with its figures.
    pub observers: Vec<ObserverFile>,
    /// What was decided and why.
    pub notes: Vec<String>,
}

/// Step 3: the stable inverses of `model` and the observers around ZMETC and ZPETC,
/// each tested for robust stability against the measured FRF a_meas/a_ref where its
/// coherence is good. An observer that fails at the requested f_b is redesigned at
/// 90 % of the largest passing f_b; one that cannot pass is recorded and not used.
pub fn design_inverses(
    model: &Zpk,
    gsig: Gsig,
    frf_full: &FrfEstimate,
    s: &DesignSettings,
) -> Result<Inverses, LabError> {
    let fs = frf_full.fs;
    let inv = |m: InverseMethod| {
        design_inverse(model, m)
            .map_err(|e| LabError::Refused(format!("{} inverse: {e}", m.name())))
    };
    let zmetc = inv(InverseMethod::Zmetc)?;
    let zpetc = inv(InverseMethod::Zpetc)?;
    let npzi = inv(InverseMethod::NpzIgnore)?;
    let exact = inv(InverseMethod::Exact { n: s.exact_preview })?;
    // The observer sees the whole loop from a_ref: P = P_rest · s²Gsig (exact), and
    // is tested against the measured a_meas/a_ref where the coherence is good.
    let p_full = model
        .series(
            &gsig
                .acceleration_tf(fs)
                .map_err(LabError::core("generator"))?,
        )
        .map_err(LabError::core("loop model"))?;
    let (lo, hi) = (s.ident_band_hz.0, s.ident_band_hz.1.min(0.45 * fs));
    let good: Vec<usize> = (0..frf_full.freqs.len())
        .filter(|&k| {
            let f = frf_full.freqs[k];
            (lo..=hi).contains(&f) && frf_full.coherence[k] >= 0.8
        })
        .collect();
    let gf: Vec<f64> = good.iter().map(|&k| frf_full.freqs[k]).collect();
    let gh: Vec<C64> = good.iter().map(|&k| frf_full.h1[k]).collect();
    let mut notes = Vec::new();
    let mut observers = Vec::new();
    if gf.is_empty() {
        notes.push(
            "no FRF bin has coherence ≥ 0.8: the observers' robust test cannot be made, so none is used"
                .to_string(),
        );
    }
    // The two observers are designed side by side (each its own notes, kept in
    // zmetc-then-zpetc order).
    let observe = |base: &StableInverse| -> Result<(Vec<String>, ObserverFile), LabError> {
        let mut notes = Vec::new();
        let name = base.method.name();
        // q from the rest of the loop (the generator's phase lead at 1 Hz is not a delay).
        let tau = base.low_frequency_delay(model);
        let q_delay = (base.preview as f64 + tau).round().max(1.0) as usize;
        let cfg = DobConfig {
            q: s.q,
            io_delay: 0,
            q_delay: Some(q_delay),
        };
        let err = |source: sismo_core::Error| LabError::Core {
            context: format!("observer around {name}"),
            source,
        };
        let mut d = DobDesign::new(&p_full, base, cfg).map_err(err)?;
        let mut rep = d.robust_stability(&gf, &gh).map_err(err)?;
        if !rep.passes
            && let Some(best) = d.largest_passing_fb(&gf, &gh).map_err(err)?
        {
            let fb = 0.9 * best;
            d = DobDesign::new(
                &p_full,
                base,
                DobConfig {
                    q: s.q.with_fb(fb),
                    ..cfg
                },
            )
            .map_err(err)?;
            rep = d.robust_stability(&gf, &gh).map_err(err)?;
            notes.push(format!(
                "{name}: f_b = {} Hz failed the robust test; used {fb:.1} Hz (90 % of the largest passing)",
                s.q.fb_hz()
            ));
        }
        if !rep.passes {
            notes.push(format!(
                "{name}: no robustly stable observer; the proposed controller on {name} is not offered"
            ));
        }
        let (winding, rd_min, _) = d.nominal_loop();
        Ok((
            notes,
            ObserverFile {
                inverse: name.into(),
                q: d.config.q,
                q_zpk: ZpkFile::from_zpk(&d.q),
                q_delay: d.q_delay,
                io_delay: d.io_delay,
                plant: ZpkFile::from_zpk(&d.model),
                nominal_winding: winding,
                nominal_return_difference_min: rd_min,
                paper_norm: rep.paper_norm,
                paper_at_hz: rep.paper_at_hz,
                small_gain: rep.small_gain,
                small_gain_at_hz: rep.small_gain_at_hz,
                robust_test_band_hz: [lo, hi],
                robust_test_bins: gf.len(),
                passes: rep.passes,
            },
        ))
    };
    if !gf.is_empty() {
        let (a, b) = rayon::join(|| observe(&zmetc), || observe(&zpetc));
        for (n, o) in [a?, b?] {
            notes.extend(n);
            observers.push(o);
        }
    }
    Ok(Inverses {
        inverses: vec![zmetc, zpetc, npzi, exact],
        observers,
        notes,
    })
}

/// The design and the evidence behind it.
#[derive(Debug, Clone)]
pub struct DesignOutcome {
    /// The design (save it with [`Design::save`]).
    pub design: Design,
    /// The tuning.
    pub tuned: Tuned,
    /// The identification.
    pub identified: Identified,
    /// The friction identification, if it was made.
    pub friction: Option<FrictionIdentified>,
}

/// Identifies the TVC-controlled table, refuses an unstable model, and designs
/// the inverses and the observers.
fn identify_and_invert(
    table: &mut dyn Table,
    cfg: &TvcConfig,
    s: &DesignSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<(Identified, Zpk, Inverses), LabError> {
    progress("identify the TVC-controlled table");
    let identified = identify(table, cfg, s)?;
    let model = identified.fit66.model.to_zpk();
    if !model.is_stable() {
        return Err(LabError::Refused(
            "the identified (6,6) model is unstable; the TVC loop of this table is not identifiable as is \
             (check the identification level and the TVC gains)"
                .into(),
        ));
    }
    progress("design the inverses and the observers");
    let inv = design_inverses(&model, cfg.gsig, &identified.frf_full, s)?;
    Ok((identified, model, inv))
}

/// The whole procedure: tune, identify, design. `progress` is told each step.
pub fn design(
    table: &mut dyn Table,
    s: &DesignSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<DesignOutcome, LabError> {
    // The design file must carry a valid sensing path: refuse one before the
    // table moves rather than after every test has been played.
    table
        .sensing_path()
        .validate()
        .map_err(|e| LabError::Design(format!("{e}")))?;
    progress("tune TVC");
    let tuned = tune(table, s)?;
    // On an offline twin the friction test (a test of its own, and a fit) runs
    // beside the identification and the inverses' design: it needs neither.
    let early_twin = (s.friction_duration_s > 0.0)
        .then(|| table.offline_twin())
        .flatten();
    let cfg = tuned.config;
    let (designed, early) = std::thread::scope(|sc| {
        let early = early_twin.map(|mut twin| sc.spawn(move || friction_test(&mut twin, &cfg, s)));
        let designed = identify_and_invert(table, &cfg, s, progress);
        let early = early.map(|h| {
            h.join()
                .map_err(|_| LabError::Internal("the friction test's thread panicked".into()))
        });
        (designed, early)
    });
    let (identified, model, inv) = designed?;
    let fs = table.fs();
    let mut design = Design {
        format: FORMAT.into(),
        format_version: FORMAT_VERSION,
        sismo_version: env!("CARGO_PKG_VERSION").into(),
        seed: s.seed,
        fs,
        rig: table.source(),
        tvc: TvcFile::new(&tuned.config, tuned.summary.clone()),
        identification: identified.file.clone(),
        model: ModelFileEntry::from_fit(&identified.fit66, 6, 6),
        model_with_delay: identified
            .fit_delay
            .as_ref()
            .map(|f| ModelFileEntry::from_fit(f, 3, 6)),
        inverses: inv
            .inverses
            .iter()
            .map(|i| InverseFile::new(i, &model))
            .collect(),
        observers: inv.observers,
        notes: inv.notes,
        generator_inverse: s.generator_inverse,
        precision: None,
        friction: None,
        sensing: SensingFile {
            share: None,
            path: table.sensing_path(),
            track: s.track,
        },
    };
    let mut friction = None;
    if s.friction_duration_s > 0.0 {
        progress("identify friction");
        let test = match early {
            Some(played) => played??,
            None => friction_test(table, &tuned.config, s)?,
        };
        let found = match test {
            Ok(t) => friction_from_test(t, table.fs(), &identified, s)?,
            Err(why) => Err(why),
        };
        match found {
            Ok(f) => {
                let m = &f.file.fit.model;
                design.notes.push(format!(
                    "friction identified on the friction test: Coulomb {:.1} N, static {:.1} N, \
                     Stribeck velocity {:.2} mm/s, viscous {:.0} N·s/m (moving mass {:.1} kg, \
                     force residual {:.1} N RMS)",
                    m.coulomb_n,
                    m.static_n,
                    1e3 * m.stribeck_velocity_m_per_s,
                    m.viscous_n_s_per_m,
                    f.file.fit.mass_kg,
                    f.file.fit.residual_rms_n
                ));
                design.friction = Some(f.file.clone());
                friction = Some(f);
            }
            Err(why) => design.notes.push(why),
        }
    }
    let sp = &design.sensing.path;
    design.notes.push(format!(
        "precision tracks {}: the rig file's sensing path is {}{}",
        match design.sensing.track {
            Track::Platform => "the platform",
            Track::Sensor => "the sensor",
            Track::Balanced => "half way between platform and sensor",
            Track::Auto => "the share of the sensing path its validation runs choose",
        },
        sp.anti_alias_hz
            .map(|f| format!("a {f} Hz anti-alias filter"))
            .unwrap_or_else(|| "no anti-alias filter".into()),
        sp.joint
            .map(|j| format!(
                " and the rod–platform joint (accelerometer on the rod, {:.0} Hz)",
                (j.stiffness_n_per_m / j.platform_kg).sqrt() / (2.0 * std::f64::consts::PI)
            ))
            .unwrap_or_else(|| " (accelerometer on the platform)".into())
    ));
    design.validate()?;
    if s.validation_duration_s > 0.0 {
        progress("validate the feedforwards for precision");
        choose_precision(table, &mut design, s)?;
    } else {
        design
            .notes
            .push("no validation runs: precision is not offered".into());
    }
    Ok(DesignOutcome {
        design,
        tuned,
        identified,
        friction,
    })
}

/// One controller's run on one reference.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The controller.
    pub controller: ControllerKind,
    /// The record (pre-actuation included).
    pub record: RunRecord,
    /// Its figures.
    pub summary: RunSummary,
}

/// Plays `kind` from `design` on `reference` (m/s² per tick).
pub fn run_controller(
    table: &mut dyn Table,
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
    noise_seed: u64,
) -> Result<RunOutcome, LabError> {
    run_driven(table, design, kind, reference, None, noise_seed)
}

/// [`run_controller`] with the controller fed `drive` (a drive from
/// `crate::iterate`) instead of what it computes from the reference; the run is
/// judged against `reference`.
pub fn run_driven(
    table: &mut dyn Table,
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
    drive: Option<Vec<f64>>,
    noise_seed: u64,
) -> Result<RunOutcome, LabError> {
    let fs = table.fs();
    if (fs - design.fs).abs() > 1e-9 * fs {
        return Err(LabError::Refused(format!(
            "the design is for {} Hz but the table runs at {fs} Hz; redo the design on this table",
            design.fs
        )));
    }
    let mut ctrl = crate::controllers::build_driven(design, kind, reference, drive)?;
    let record = table.play(ctrl.as_mut(), noise_seed, kind.name())?;
    let summary = summarise(&record, fs, &table.limits());
    Ok(RunOutcome {
        controller: kind,
        record,
        summary,
    })
}

/// Plays every candidate of `precision` ([`ControllerKind::PRECISION_CANDIDATES`])
/// on a validation test — random, 1 Hz to min(45 Hz, the identification band), at
/// the identification's peak or less if the commanded motion needs it, a seed of
/// its own — and records the one with the lowest measured RMS index (what every
/// table can measure) as `precision`'s feedforward, with every result.
pub fn choose_precision(
    table: &mut dyn Table,
    design: &mut Design,
    s: &DesignSettings,
) -> Result<(), LabError> {
    let fs = table.fs();
    let hi = 45.0_f64.min(s.ident_band_hz.1).min(0.45 * fs);
    let lo = 1.0_f64.min(0.5 * hi);
    let mut r = random(
        fs,
        s.validation_duration_s.max(2.0),
        lo,
        hi,
        Level::Peak(s.ident_peak_m_s2),
        0.5,
        s.seed.wrapping_add(200),
    )
    .map_err(|e| LabError::Settings(format!("validation test: {e}")))?;
    let lim = table.limits();
    let pv = preview_limits(
        &r,
        fs,
        design.generator_inverse.effective(),
        lim.stroke_m,
        lim.velocity_m_per_s,
        lim.accel_m_s2,
    )
    .map_err(LabError::core("limits preview"))?;
    let scale = (0.9 * pv.scale_to_fit).min(1.0);
    r.iter_mut().for_each(|v| *v *= scale);
    let validation = format!(
        "random {lo}–{hi} Hz, {:.3} g peak, {} s, seed {}",
        s.ident_peak_m_s2 * scale / G,
        s.validation_duration_s.max(2.0),
        s.seed.wrapping_add(200)
    );
    let mut runs: Vec<ValidationRun> = Vec::new();
    let mut tried: Vec<PrecisionChoice> = Vec::new();
    let mut candidates: Vec<(ControllerKind, bool)> = ControllerKind::PRECISION_CANDIDATES
        .iter()
        .map(|k| (*k, false))
        .collect();
    if design.friction.is_some() {
        candidates.extend(
            ControllerKind::PRECISION_CANDIDATES
                .iter()
                .map(|k| (*k, true)),
        );
    }
    let noise_seed = s.seed.wrapping_add(300);
    // Plays a batch of candidates (each with the design it is built from), side
    // by side on the cores when the table is an offline twin, else one after the
    // other; the outcomes are taken in the batch's order. A failure that is
    // evidence against a candidate (refused before the table moved, or the twin
    // diverged) is noted and the batch goes on. Anything else — the supervisor's
    // abort (a limit, the link, the operator's stop), a file, a numerical failure
    // — ends the design: on a rig no further test is played after the table was
    // stopped.
    let mut play_batch = |batch: Vec<(PrecisionChoice, String, Design)>,
                          design: &mut Design,
                          runs: &mut Vec<ValidationRun>,
                          tried: &mut Vec<PrecisionChoice>|
     -> Result<(), LabError> {
        // A candidate played and scored (the summary, and the sensing path's
        // platform estimate's index), on the core that played it.
        let attempt = |t: &mut dyn Table, d: &Design, choice: &PrecisionChoice, label: &str| {
            let record = crate::controllers::build_precision(d, choice, &r)
                .and_then(|mut c| t.play(c.as_mut(), noise_seed, label))?;
            let summary = summarise(&record, fs, &lim);
            let est = d.sensing.path.platform_estimate(&record.accel, fs);
            let est_index =
                sismo_core::metrics::rms_index(&record.reference, &est).filter(|v| v.is_finite());
            Ok::<_, LabError>((summary, est_index))
        };
        let mut outcomes: Vec<Result<(RunSummary, Option<f64>), LabError>> =
            Vec::with_capacity(batch.len());
        match table.offline_twin() {
            Some(twin) => {
                use rayon::prelude::*;
                batch
                    .par_iter()
                    .map(|(choice, label, d)| attempt(&mut twin.clone(), d, choice, label))
                    .collect_into_vec(&mut outcomes);
            }
            None => {
                for (choice, label, d) in &batch {
                    let o = attempt(&mut *table, d, choice, label);
                    let stop = matches!(&o, Err(e) if !matches!(e, LabError::Refused(_) | LabError::Table(_)));
                    outcomes.push(o);
                    if stop {
                        break;
                    }
                }
            }
        }
        for ((choice, label, d), played) in batch.into_iter().zip(outcomes) {
            match played {
                Ok((summary, est_index)) => {
                    if let Some(idx) = summary.rms_index {
                        let share = d.sensing.share();
                        runs.push(ValidationRun {
                            controller: label,
                            rms_index: idx,
                            rms_index_true: summary.rms_index_true_accel,
                            rms_index_platform_estimate: est_index,
                            share: (share != 1.0).then_some(share),
                        });
                        tried.push(choice);
                    }
                }
                Err(e @ (LabError::Refused(_) | LabError::Table(_))) => {
                    design
                        .notes
                        .push(format!("precision: {label} failed validation: {e}"));
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    };
    let mut batch = Vec::new();
    for (kind, friction) in candidates {
        let Some(inverse) = kind.inverse() else {
            continue;
        };
        let offered = if friction {
            design
                .friction
                .as_ref()
                .is_some_and(|f| f.inverses.iter().any(|x| x.name == inverse))
        } else {
            design.inverses.iter().any(|x| x.name == inverse)
        };
        if !offered {
            continue;
        }
        let choice = PrecisionChoice {
            inverse: inverse.into(),
            friction,
            friction_delay_samples: 0,
            validation: validation.clone(),
            runs: Vec::new(),
            chosen: None,
        };
        batch.push((choice, candidate_label(kind, friction), design.clone()));
    }
    play_batch(batch, design, &mut runs, &mut tried)?;
    // A candidate is judged on what the track makes follow the reference: the
    // sensor's measured index, the platform's estimated through the inverse path,
    // or the larger of the two half way (auto judges on the measured index at the
    // whole path, then chooses the share below). The twin's truth is never looked at.
    let track = design.sensing.track;
    let best_of = |runs: &[ValidationRun]| {
        runs.iter()
            .enumerate()
            .map(|(i, v)| (i, track_score(track, v)))
            .filter(|(_, v)| v.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    };
    // The friction correction's timing: the platform meets friction a little after
    // the reference's velocity says (stiction at reversals); the best friction
    // candidate is tried with its correction a sample earlier and one or two later.
    if let Some(i) = best_of(&runs)
        && tried[i].friction
    {
        let base = tried[i].clone();
        let kind = ControllerKind::PRECISION_CANDIDATES
            .iter()
            .copied()
            .find(|k| k.inverse() == Some(base.inverse.as_str()));
        let batch = [-1, 1, 2]
            .into_iter()
            .map(|d| {
                let choice = PrecisionChoice {
                    friction_delay_samples: d,
                    ..base.clone()
                };
                let label = format!(
                    "{}@{d:+}",
                    kind.map(|k| candidate_label(k, true)).unwrap_or_default()
                );
                (choice, label, design.clone())
            })
            .collect();
        play_batch(batch, design, &mut runs, &mut tried)?;
    }
    // Track auto: the best candidate again at ¾ and ½ of the sensing path; the share
    // whose larger index (measured, or the platform's estimated through the inverse
    // path) is the lowest wins. The twin's truth is never looked at.
    let mut auto_pick = None;
    if design.sensing.track == Track::Auto
        && let Some(i) = best_of(&runs)
    {
        let base = tried[i].clone();
        let label = runs[i].controller.clone();
        let mut scored = vec![(1.0, i)];
        let batch = [0.75, 0.5]
            .into_iter()
            .map(|share| {
                let mut d = design.clone();
                d.sensing.share = Some(share);
                (
                    base.clone(),
                    format!("{label} at {share} of the sensing path"),
                    d,
                )
            })
            .collect();
        let before = runs.len();
        play_batch(batch, design, &mut runs, &mut tried)?;
        // The runs that finished, each with its share (a failed one is noted).
        for (j, v) in runs.iter().enumerate().skip(before) {
            if let Some(sh) = v.share {
                scored.push((sh, j));
            }
        }
        let worst = |j: usize| {
            let v = &runs[j];
            v.rms_index
                .max(v.rms_index_platform_estimate.unwrap_or(f64::INFINITY))
        };
        let (share, j) = scored
            .iter()
            .copied()
            .min_by(|a, b| worst(a.1).total_cmp(&worst(b.1)))
            .unwrap_or((1.0, i));
        design.sensing.share = Some(share);
        design.notes.push(format!(
            "precision tracks {share} of the sensing path (track auto): {}",
            scored
                .iter()
                .map(|&(s, k)| format!(
                    "at {s}: measured {:.2} %, platform estimated {:.2} %",
                    100.0 * runs[k].rms_index,
                    100.0 * runs[k].rms_index_platform_estimate.unwrap_or(f64::NAN)
                ))
                .collect::<Vec<_>>()
                .join("; ")
        ));
        auto_pick = Some(j);
    }
    match auto_pick.or_else(|| best_of(&runs)) {
        Some(i) => {
            let b = runs[i].clone();
            let choice = tried[i].clone();
            design.notes.push(format!(
                "precision runs the {} feedforward{} with the generator inverted: {} scored \
                 {:.2} % ({}) on the validation test ({validation}), the lowest of {}; the observer is not \
                 used (its nominal plant keeps the generator in the loop)",
                choice.inverse,
                if choice.friction {
                    format!(
                        " of the friction-conditioned model, friction compensated (correction {:+} samples),",
                        choice.friction_delay_samples
                    )
                } else {
                    String::new()
                },
                b.controller,
                100.0 * track_score(track, &b),
                score_name(track),
                runs.iter()
                    .map(|v| format!("{} {:.2} %", v.controller, 100.0 * track_score(track, v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            design.precision = Some(PrecisionChoice {
                validation,
                chosen: Some(b.controller.clone()),
                runs,
                ..choice
            });
        }
        None => design.notes.push(
            "precision: no candidate finished its validation run; precision is not offered".into(),
        ),
    }
    Ok(())
}

/// What a validation run scores for a track (lower is better; not finite when it
/// cannot be judged): the measured index for the sensor (and for auto, which
/// judges the candidates at the whole path), the platform's index estimated
/// through the inverse sensing path for the platform, the larger of the two half
/// way.
fn track_score(track: Track, v: &ValidationRun) -> f64 {
    let platform = v.rms_index_platform_estimate.unwrap_or(f64::INFINITY);
    match track {
        Track::Sensor | Track::Auto => v.rms_index,
        Track::Platform => platform,
        Track::Balanced => v.rms_index.max(platform),
    }
}

/// What [`track_score`] scores, for the design's notes.
fn score_name(track: Track) -> &'static str {
    match track {
        Track::Sensor | Track::Auto => "measured",
        Track::Platform => "platform estimated through the inverse sensing path",
        Track::Balanced => "the larger of measured and platform estimated",
    }
}

/// How a friction-compensated candidate is named in the validation runs.
pub const FRICTION_SUFFIX: &str = "+friction";

/// The name of a candidate of `precision` in the validation runs and progress lines:
/// `ffinv-zpetc`, or `ffinv-zpetc+friction` when friction is compensated.
pub fn candidate_label(kind: ControllerKind, friction: bool) -> String {
    if friction {
        format!("{}{FRICTION_SUFFIX}", kind.name())
    } else {
        kind.name().to_string()
    }
}

/// One run of a comparison.
#[derive(Debug, Clone)]
pub struct ComparedRun {
    /// The reference's name in the comparison.
    pub reference: String,
    /// The run.
    pub outcome: RunOutcome,
}

/// Step 4: every controller of `controllers` that the design offers, on every
/// reference (name, m/s² per tick), each with the twin's noise seeded by
/// `noise_seed`. Controllers the design does not offer are listed in `skipped`
/// with the reason instead of failing the comparison.
pub fn compare(
    table: &mut dyn Table,
    design: &Design,
    references: &[(&str, &[f64])],
    controllers: &[ControllerKind],
    noise_seed: u64,
) -> Result<(Vec<ComparedRun>, Vec<String>), LabError> {
    let offered = crate::controllers::available(design);
    let mut jobs = Vec::new();
    let mut skipped = Vec::new();
    for (name, r) in references {
        for &c in controllers {
            if !offered.contains(&c) {
                skipped.push(format!(
                    "{name}: {c} is not offered by the design (no robustly stable observer; see its notes)"
                ));
                continue;
            }
            jobs.push((*name, *r, c));
        }
    }
    // On an offline twin the runs are independent and seeded: side by side on the
    // cores, in the same order and to the same bits; a rig plays one after another.
    let runs = match table.offline_twin() {
        Some(twin) => {
            use rayon::prelude::*;
            jobs.par_iter()
                .map(|&(name, r, c)| {
                    let mut t = twin.clone();
                    Ok(ComparedRun {
                        reference: name.to_string(),
                        outcome: run_controller(&mut t, design, c, r, noise_seed)?,
                    })
                })
                .collect::<Result<Vec<_>, LabError>>()?
        }
        None => jobs
            .iter()
            .map(|&(name, r, c)| {
                Ok(ComparedRun {
                    reference: name.to_string(),
                    outcome: run_controller(table, design, c, r, noise_seed)?,
                })
            })
            .collect::<Result<Vec<_>, LabError>>()?,
    };
    Ok((runs, skipped))
}

#[cfg(test)]
mod tests {
    use super::segment_length;

    #[test]
    fn segments_are_about_two_seconds_with_at_least_50_averages() {
        assert_eq!(segment_length(1000.0, 120.0), 2048);
        assert_eq!(segment_length(1000.0, 30.0), 1024);
        assert_eq!(segment_length(5000.0, 120.0), 8192);
        for (fs, t) in [(1000.0, 20.0), (1000.0, 40.0), (2000.0, 25.0)] {
            let n = segment_length(fs, t);
            assert!(2.0 * t * fs / n as f64 >= 50.0, "{fs} Hz, {t} s: {n}");
            assert!(n.is_power_of_two());
        }
        assert_eq!(segment_length(1000.0, 1.0), 256);
    }
}
