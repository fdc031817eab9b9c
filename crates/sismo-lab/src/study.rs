//! Robustness studies: one design, made on the nominal rig, played on many variants
//! of it — "does my design survive a heavier specimen or warm oil?" — before the
//! table moves.
//!
//! A study is a matrix of cases (variant × controller × reference). Each case is a
//! pure function of its inputs (the noise seed comes from the variant, so every
//! controller meets the same noise on a variant), so the cases run in any order on
//! any number of threads and give the same numbers; [`run_cases`] returns them in
//! the matrix's order.

use crate::LabError;
use crate::controllers::ControllerKind;
use crate::design::Design;
use crate::procedure::run_controller;
use crate::summary::RunSummary;
use crate::table::TwinTable;
use rayon::iter::{ParallelBridge, ParallelIterator};
use serde::{Deserialize, Serialize};
use sismo_core::noise::Gaussian;
use sismo_core::plant::RigParams;
use std::collections::BTreeMap;

/// A parameter a variant may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Parameter {
    /// The payload on the platform, kg (replaces the rig's).
    PayloadKg,
    /// The specimen's mass, kg, on its own spring.
    SpecimenMassKg,
    /// × the oil's bulk modulus.
    BulkModulusScale,
    /// × the actuator's friction.
    FrictionScale,
    /// × the servo-valve's natural frequency.
    ValveBandwidthScale,
    /// × the sensors' noise.
    SensorNoiseScale,
}

impl Parameter {
    /// Every parameter, in the order study.csv lists them.
    pub const ALL: [Parameter; 6] = [
        Parameter::PayloadKg,
        Parameter::SpecimenMassKg,
        Parameter::BulkModulusScale,
        Parameter::FrictionScale,
        Parameter::ValveBandwidthScale,
        Parameter::SensorNoiseScale,
    ];

    /// Its name in a study file and in study.json.
    pub fn name(self) -> &'static str {
        match self {
            Parameter::PayloadKg => "payload_kg",
            Parameter::SpecimenMassKg => "specimen_mass_kg",
            Parameter::BulkModulusScale => "bulk_modulus_scale",
            Parameter::FrictionScale => "friction_scale",
            Parameter::ValveBandwidthScale => "valve_bandwidth_scale",
            Parameter::SensorNoiseScale => "sensor_noise_scale",
        }
    }

    /// What it does to the nominal rig.
    pub fn what(self) -> &'static str {
        match self {
            Parameter::PayloadKg => "the payload on the platform, kg (replaces the rig's)",
            Parameter::SpecimenMassKg => {
                "the specimen's mass, kg, on its own spring (0: none); a rig without a specimen gets one at 8 Hz, ζ 0.05"
            }
            Parameter::BulkModulusScale => {
                "× the oil's bulk modulus (warm or aerated oil: below 1)"
            }
            Parameter::FrictionScale => "× the actuator's friction (Coulomb, static and viscous)",
            Parameter::ValveBandwidthScale => "× the servo-valve's natural frequency",
            Parameter::SensorNoiseScale => {
                "× the accelerometer's and the displacement sensor's noise"
            }
        }
    }

    /// Applies `x` to `p` (`nominal` is the rig before any change).
    fn apply(self, p: &mut RigParams, nominal: &RigParams, x: f64) {
        match self {
            Parameter::PayloadKg => p.mass.payload_kg = x,
            Parameter::SpecimenMassKg => {
                p.specimen.mass_kg = x;
                if nominal.specimen.mass_kg <= 0.0 {
                    p.specimen.frequency_hz = 8.0;
                    p.specimen.damping_ratio = 0.05;
                }
            }
            Parameter::BulkModulusScale => p.hydraulics.bulk_modulus_pa *= x,
            Parameter::FrictionScale => {
                p.friction.coulomb_n *= x;
                p.friction.static_n *= x;
                p.friction.viscous_n_s_per_m *= x;
            }
            Parameter::ValveBandwidthScale => p.valve.natural_freq_hz *= x,
            Parameter::SensorNoiseScale => {
                p.sensors.accel_noise_rms_m_s2 *= x;
                p.sensors.disp_noise_rms_m *= x;
            }
        }
    }
}

impl std::str::FromStr for Parameter {
    type Err = LabError;

    fn from_str(name: &str) -> Result<Parameter, LabError> {
        Parameter::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| {
                LabError::Settings(format!(
                    "study: '{name}' is not a parameter a variant can change; use {}",
                    Parameter::ALL.map(Parameter::name).join(", ")
                ))
            })
    }
}

/// The default study's ranges, relative to the nominal rig `nominal`: the
/// payload its own ± half the moving mass (never below 0 kg), a specimen of up to
/// 0.4 of the moving mass, the oil's bulk modulus × 0.7–1.1, friction × 0.5–2,
/// the valve's bandwidth × 0.7–1.3 and the sensors' noise × 0.5–3. Every range
/// holds the nominal rig.
pub fn default_ranges_for(nominal: &RigParams) -> BTreeMap<String, [f64; 2]> {
    let moving = nominal.moving_mass() + nominal.specimen.mass_kg;
    let payload = nominal.mass.payload_kg;
    [
        (
            "payload_kg",
            [(payload - 0.5 * moving).max(0.0), payload + 0.5 * moving],
        ),
        (
            "specimen_mass_kg",
            [0.0, (0.4 * moving).max(nominal.specimen.mass_kg)],
        ),
        ("bulk_modulus_scale", [0.7, 1.1]),
        ("friction_scale", [0.5, 2.0]),
        ("valve_bandwidth_scale", [0.7, 1.3]),
        ("sensor_noise_scale", [0.5, 3.0]),
    ]
    .into_iter()
    .map(|(k, r)| (k.to_string(), r))
    .collect()
}

/// The nominal rig's value of a parameter (a scale's is 1).
pub fn nominal_value(p: Parameter, nominal: &RigParams) -> f64 {
    match p {
        Parameter::PayloadKg => nominal.mass.payload_kg,
        Parameter::SpecimenMassKg => nominal.specimen.mass_kg,
        _ => 1.0,
    }
}

/// One rig variant: the parameters it changes (names of [`Parameter`]) and
/// their values; the rest is the nominal rig. Variant 0 of a study is the nominal
/// rig itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// Its number in the study (0 = nominal).
    pub id: usize,
    /// Changed parameters and their values.
    pub values: BTreeMap<String, f64>,
}

/// Checks that every name is a known parameter.
fn known(name: &str) -> Result<(), LabError> {
    name.parse::<Parameter>().map(|_| ())
}

/// The nominal rig changed as `v` says, checked as a rig file is.
pub fn apply(nominal: &RigParams, v: &Variant) -> Result<RigParams, LabError> {
    let mut p = nominal.clone();
    for (name, &x) in &v.values {
        if !x.is_finite() || x < 0.0 {
            return Err(LabError::Settings(format!(
                "study: variant {}: {name} = {x}; it must be a finite number ≥ 0",
                v.id
            )));
        }
        name.parse::<Parameter>()?.apply(&mut p, nominal, x);
    }
    p.validate().map_err(|e| {
        LabError::Settings(format!("study: variant {} makes an invalid rig: {e}", v.id))
    })?;
    Ok(p)
}

/// The nominal rig and `n` variants drawn uniformly over `ranges` (name → [lo,
/// hi]) with `seed`: the same seed gives the same variants.
pub fn draw_variants(
    ranges: &BTreeMap<String, [f64; 2]>,
    n: usize,
    seed: u64,
) -> Result<Vec<Variant>, LabError> {
    for (name, [lo, hi]) in ranges {
        known(name)?;
        if !(lo.is_finite() && hi.is_finite() && *lo >= 0.0 && lo <= hi) {
            return Err(LabError::Settings(format!(
                "study: the range of {name} is [{lo}, {hi}]; give [lo, hi] with 0 ≤ lo ≤ hi"
            )));
        }
    }
    let mut g = Gaussian::new(seed);
    let mut out = vec![Variant {
        id: 0,
        values: BTreeMap::new(),
    }];
    for id in 1..=n {
        let values = ranges
            .iter()
            .map(|(k, [lo, hi])| (k.clone(), lo + (hi - lo) * (1.0 - g.uniform())))
            .collect();
        out.push(Variant { id, values });
    }
    Ok(out)
}

/// The nominal rig and every combination of the values in `grid` (name → values),
/// the last name varying fastest.
pub fn grid_variants(grid: &BTreeMap<String, Vec<f64>>) -> Result<Vec<Variant>, LabError> {
    let mut combos: Vec<BTreeMap<String, f64>> = vec![BTreeMap::new()];
    for (name, values) in grid {
        known(name)?;
        if values.is_empty() {
            return Err(LabError::Settings(format!(
                "study: the grid of {name} is empty"
            )));
        }
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.insert(name.clone(), *v);
                    c
                })
            })
            .collect();
    }
    let mut out = vec![Variant {
        id: 0,
        values: BTreeMap::new(),
    }];
    out.extend(
        combos
            .into_iter()
            .enumerate()
            .map(|(i, values)| Variant { id: i + 1, values }),
    );
    Ok(out)
}

/// One cell of the matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    /// Its place in the matrix (variant-major, then reference, then controller).
    pub index: usize,
    /// Index into the variants.
    pub variant: usize,
    /// Index into the references.
    pub reference: usize,
    /// The controller.
    pub controller: ControllerKind,
}

/// Every case of `variants` × `references` × `controllers`, in matrix order.
pub fn matrix(variants: usize, references: usize, controllers: &[ControllerKind]) -> Vec<Case> {
    let mut out = Vec::with_capacity(variants * references * controllers.len());
    for variant in 0..variants {
        for reference in 0..references {
            for &controller in controllers {
                out.push(Case {
                    index: out.len(),
                    variant,
                    reference,
                    controller,
                });
            }
        }
    }
    out
}

/// What a case gave.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// The run's figures, if it ran to the end.
    pub summary: Option<RunSummary>,
    /// Why the case failed or what went wrong in it: the twin diverged, the response
    /// grew far past the reference (unstable), or the run was refused.
    pub failure: Option<String>,
}

impl CaseResult {
    /// The limits the run went past, as sentences.
    pub fn limits(&self) -> Vec<String> {
        self.summary
            .as_ref()
            .map(|s| s.limits_exceeded.iter().map(|l| l.to_string()).collect())
            .unwrap_or_default()
    }
}

/// A response whose peak is this many times the reference's is called unstable.
pub const UNSTABLE_GROWTH: f64 = 10.0;
/// So is a run whose RMS index (eq. 27) is above this: an error five times the
/// reference (the paper's TVC alone scores 1.45 on its random test).
pub const UNSTABLE_INDEX: f64 = 5.0;

/// Plays one case on the twin of `rig`, with the variant's noise seed.
pub fn run_case(
    design: &Design,
    rig: &RigParams,
    reference: &[f64],
    case: Case,
    noise_seed: u64,
) -> CaseResult {
    let mut table = TwinTable {
        params: rig.clone(),
        description: format!("study variant {}", case.variant),
    };
    let seed = noise_seed.wrapping_add(case.variant as u64);
    match run_controller(&mut table, design, case.controller, reference, seed) {
        Ok(out) => {
            let r_peak = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let y = &out.record.accel[out.record.lead.min(out.record.accel.len())..];
            let y_peak = y.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let finite = out.summary.rms_index.is_some_and(f64::is_finite);
            let failure = if !finite || !y_peak.is_finite() {
                Some("unstable: the response is not finite".to_string())
            } else if let Some(i) = out.summary.rms_index.filter(|i| *i > UNSTABLE_INDEX) {
                Some(format!(
                    "unstable: the RMS index is {:.0} % (the error is {:.1}× the reference)",
                    100.0 * i,
                    i
                ))
            } else if y_peak > UNSTABLE_GROWTH * r_peak {
                Some(format!(
                    "unstable: the response's peak grew to {:.0}× the reference's",
                    y_peak / r_peak
                ))
            } else {
                None
            };
            CaseResult {
                case,
                summary: Some(out.summary),
                failure,
            }
        }
        Err(e) => CaseResult {
            case,
            summary: None,
            failure: Some(match e {
                // The table misbehaving is the twin diverging.
                LabError::Table(m) => format!("unstable: {m}"),
                other => other.to_string(),
            }),
        },
    }
}

/// Plays `cases` on `threads` threads (0: every core), calling `progress` after
/// each; the results come in the order of `cases`, whatever the thread count.
pub fn run_cases(
    design: &Design,
    rigs: &[RigParams],
    references: &[Vec<f64>],
    cases: &[Case],
    threads: usize,
    noise_seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<CaseResult>, LabError> {
    for c in cases {
        if c.variant >= rigs.len() || c.reference >= references.len() {
            return Err(LabError::Settings(format!(
                "study: case {} names variant {} / reference {}, beyond the study",
                c.index, c.variant, c.reference
            )));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| LabError::Settings(format!("study: cannot start {threads} threads: {e}")))?;
    // The threads pull the cases from one queue (`par_bridge` hands out the
    // iterator's items in order, as threads ask), longest first: the last cases to
    // finish are then the shortest, where halving the matrix between the threads
    // left one of them idle for up to a whole long case.
    let order = longest_first(cases, references);
    let mut done: Vec<(usize, CaseResult)> = pool.install(|| {
        order
            .iter()
            .par_bridge()
            .map(|&i| {
                let c = cases[i];
                let r = run_case(
                    design,
                    &rigs[c.variant],
                    &references[c.reference],
                    c,
                    noise_seed,
                );
                progress();
                (i, r)
            })
            .collect()
    });
    done.sort_by_key(|&(i, _)| i);
    Ok(done.into_iter().map(|(_, r)| r).collect())
}

/// The indices of `cases`, longest first. A case costs about its reference's
/// length, and `precision`, which shapes its reference with FFTs first, about 1.4
/// times another controller on the same reference (measured on the default study,
/// one thread: 81 against 55–58 ms on El Centro, 25 against 20 ms on the random
/// test). Ties keep the matrix order.
fn longest_first(cases: &[Case], references: &[Vec<f64>]) -> Vec<usize> {
    let cost = |c: &Case| {
        let n = references[c.reference].len() as f64;
        if c.controller == ControllerKind::Precision {
            1.4 * n
        } else {
            n
        }
    };
    let mut order: Vec<usize> = (0..cases.len()).collect();
    order.sort_by(|&a, &b| cost(&cases[b]).total_cmp(&cost(&cases[a])));
    order
}

#[cfg(test)]
mod parameter_tests {
    use super::*;

    #[test]
    fn every_parameter_s_name_reads_back_and_an_unknown_one_is_refused() {
        for p in Parameter::ALL {
            assert_eq!(p.name().parse::<Parameter>().unwrap(), p);
            assert!(!p.what().is_empty());
        }
        let e = "mass".parse::<Parameter>().unwrap_err().to_string();
        assert!(
            e.contains("'mass' is not a parameter") && e.contains("payload_kg"),
            "{e}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The queue's order: the longer reference first, `precision` before the others
    /// on the same reference, and the matrix order among equals.
    #[test]
    fn the_queue_takes_the_longest_cases_first() {
        let kinds = [ControllerKind::Tvc, ControllerKind::Precision];
        let cases = matrix(2, 2, &kinds);
        let references = vec![vec![0.0; 100], vec![0.0; 300]];
        let order: Vec<(usize, usize, ControllerKind)> = longest_first(&cases, &references)
            .into_iter()
            .map(|i| (cases[i].variant, cases[i].reference, cases[i].controller))
            .collect();
        use ControllerKind::{Precision, Tvc};
        assert_eq!(
            order,
            [
                (0, 1, Precision),
                (1, 1, Precision),
                (0, 1, Tvc),
                (1, 1, Tvc),
                (0, 0, Precision),
                (1, 0, Precision),
                (0, 0, Tvc),
                (1, 0, Tvc),
            ]
        );
    }
}
