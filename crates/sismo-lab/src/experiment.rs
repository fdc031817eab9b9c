//! The founding paper's experiment (Tang et al. 2014, §4) on a twin, as one
//! library call's parts: [`design_step`] (tune, identify, invert, observers, the
//! design's own checks) and [`run_and_compare`] (every controller the design
//! offers on a random and an earthquake reference, and `precision`'s drive
//! iterated on both), the independent runs of the second spread over the machine's
//! cores. The outcome is typed; a front end draws the figures and writes the
//! report from it.

use crate::LabError;
use crate::controllers::{ControllerKind, available};
use crate::iterate::{IterateSettings, iterate_from};
use crate::procedure::{DesignOutcome, RunOutcome, compare, design, run_controller};
use crate::reference::{Reference, ReferenceSpec, build, check_against};
use crate::settings::DesignSettings;
use crate::summary::RunSummary;
use crate::table::TwinTable;
use serde::{Deserialize, Serialize};
use sismo_core::plant::{Linearisation, linearise};
use sismo_rt::offline::RunRecord;
use std::time::Instant;

/// The experiment's design step: the design procedure on the twin (`progress`
/// hears each step).
pub fn design_step(
    table: &mut TwinTable,
    settings: &DesignSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<DesignOutcome, LabError> {
    design(table, settings, progress)
}

/// One run of the comparison.
#[derive(Debug, Clone)]
pub struct ExperimentRun {
    /// `random` or `earthquake`.
    pub reference: &'static str,
    /// The controller's name (`precision-itN` for the iterated drive, N the best
    /// iteration).
    pub controller: String,
    /// The record (pre-actuation included).
    pub record: RunRecord,
    /// What it scored.
    pub summary: RunSummary,
}

/// The drive iteration's progress on one reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    /// `random` or `earthquake`.
    pub reference: &'static str,
    /// The sensed RMS index per iteration (what the iteration minimises), fraction.
    pub sensed: Vec<f64>,
    /// The platform's (true) RMS index per iteration, fraction (NaN where unknown).
    pub true_index: Vec<f64>,
}

/// What step 4 gave.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Every controller on both references, then the iterated drives; in that
    /// order, each reference's runs in [`ControllerKind::ALL`]'s order.
    pub runs: Vec<ExperimentRun>,
    /// The iterations' progress, random first.
    pub convergence: Vec<Convergence>,
    /// Controllers the design does not offer, with the reason.
    pub skipped: Vec<String>,
}

/// Step 4: every controller the design offers on `random` and `earthquake` (m/s²
/// per tick), and `precision`'s drive iterated three times on both; the
/// comparison and the two iterations run side by side. Each run is seeded, so the
/// outcome does not depend on how the work is spread.
pub fn run_and_compare(
    table: &TwinTable,
    design_outcome: &DesignOutcome,
    random: &Reference,
    earthquake: &Reference,
    noise_seed: u64,
) -> Result<Comparison, LabError> {
    let d = &design_outcome.design;
    let refs: [(&'static str, &[f64]); 2] = [
        ("random", &random.values),
        ("earthquake", &earthquake.values),
    ];
    let iterated = available(d).contains(&ControllerKind::Precision);
    // Precision's run on a reference is the iteration's iteration 0 (the same
    // drive, level and seed): each iteration plays it first and hands it to the
    // comparison, which plays the other controllers beside the two iterations.
    let iterate_on = |name: &'static str, r: &[f64]| {
        let mut t = table.clone();
        let played = run_controller(&mut t, d, ControllerKind::Precision, r, noise_seed)?;
        let it = iterate_from(
            &mut t,
            d,
            ControllerKind::Precision,
            r,
            &IterateSettings {
                noise_seed,
                ..IterateSettings::default()
            },
            Some(played.record.clone()),
            &mut |_| {},
        )?;
        Ok::<_, LabError>((name, played, it))
    };
    let others: Vec<ControllerKind> = ControllerKind::ALL
        .iter()
        .copied()
        .filter(|&k| !(iterated && k == ControllerKind::Precision))
        .collect();
    let (compared, iterations) = rayon::join(
        || {
            let mut t = table.clone();
            compare(
                &mut t,
                d,
                &[(refs[0].0, refs[0].1), (refs[1].0, refs[1].1)],
                &others,
                noise_seed,
            )
        },
        || {
            if !iterated {
                return Ok(Vec::new());
            }
            let (a, b) = rayon::join(
                || iterate_on(refs[0].0, refs[0].1),
                || iterate_on(refs[1].0, refs[1].1),
            );
            Ok::<_, LabError>(vec![a?, b?])
        },
    );
    let (compared, skipped) = compared?;
    let iterations = iterations?;
    let as_run = |reference: &str, outcome: RunOutcome| {
        let RunOutcome {
            controller,
            record,
            summary,
        } = outcome;
        ExperimentRun {
            reference: if reference == "random" {
                "random"
            } else {
                "earthquake"
            },
            controller: controller.name().to_string(),
            record,
            summary,
        }
    };
    // Each reference's runs in ControllerKind::ALL's order, precision's from its
    // iteration.
    let mut outcomes: Vec<(&str, RunOutcome)> = compared
        .into_iter()
        .map(|c| {
            let name = if c.reference == "random" {
                "random"
            } else {
                "earthquake"
            };
            (name, c.outcome)
        })
        .collect();
    let mut iterations_kept = Vec::new();
    for (name, played, it) in iterations {
        outcomes.push((name, played));
        iterations_kept.push((name, it));
    }
    let order = |(name, o): &(&str, RunOutcome)| {
        (
            *name != "random",
            ControllerKind::ALL.iter().position(|&k| k == o.controller),
        )
    };
    outcomes.sort_by_key(order);
    let mut runs: Vec<ExperimentRun> = outcomes
        .into_iter()
        .map(|(name, o)| as_run(name, o))
        .collect();
    let mut convergence = Vec::new();
    for (name, it) in iterations_kept {
        convergence.push(Convergence {
            reference: name,
            sensed: it.iterations.iter().map(|i| i.rms_index_sensed).collect(),
            true_index: it
                .iterations
                .iter()
                .map(|i| i.summary.rms_index_true_accel.unwrap_or(f64::NAN))
                .collect(),
        });
        let best = it
            .iterations
            .into_iter()
            .nth(it.best)
            .ok_or_else(|| LabError::Internal("the iteration kept no run".into()))?;
        runs.push(ExperimentRun {
            reference: name,
            controller: format!("precision-it{}", best.iteration),
            record: best.record,
            summary: best.summary,
        });
    }
    Ok(Comparison {
        runs,
        convergence,
        skipped,
    })
}

/// What the experiment is asked: the design's settings, the two references and
/// the seed of the sensors' noise in every run.
#[derive(Debug, Clone)]
pub struct ExperimentSpec {
    /// The design procedure's settings.
    pub settings: DesignSettings,
    /// The random reference (the paper's first test).
    pub random: ReferenceSpec,
    /// The earthquake record (the paper's second test).
    pub earthquake: ReferenceSpec,
    /// Seed of the sensors' noise in every run.
    pub noise_seed: u64,
}

/// The paper's two checks, as this experiment came out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checks {
    /// The feedforward inverse tracks better than TVC alone on both references.
    pub ffinv_beats_tvc_on_both: bool,
    /// What the disturbance observer adds to the feedforward inverse, per reference.
    pub dob_effect: Vec<DobEffect>,
}

/// The observer's effect on one reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DobEffect {
    /// `random` or `earthquake`.
    pub reference: String,
    /// RMS index of the feedforward inverse alone (fraction; none when not run).
    pub ffinv: Option<f64>,
    /// RMS index with the observer (fraction; none when not run).
    pub proposed: Option<f64>,
    /// The observer lowered the index.
    pub dob_helps: bool,
}

/// One step's wall-clock time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The step.
    pub step: String,
    /// How long it took, s.
    pub seconds: f64,
}

/// Everything the experiment gave, for a front end to draw and write.
#[derive(Debug, Clone)]
pub struct ExperimentOutcome {
    /// The design step's outcome (design, tuning, identification, friction).
    pub design: DesignOutcome,
    /// The twin's linearisation at rest (no Coulomb friction), for the loop figures.
    pub linearisation: Linearisation,
    /// The random reference as played.
    pub random: Reference,
    /// The earthquake reference as played.
    pub earthquake: Reference,
    /// Every run: the random reference's first, then the earthquake's; on each,
    /// the controllers in [`ControllerKind::ALL`]'s order, then the iterated drive.
    pub runs: Vec<ExperimentRun>,
    /// The drive iterations' progress, random first.
    pub convergence: Vec<Convergence>,
    /// The paper's checks.
    pub checks: Checks,
    /// The design's notes, the controllers left out and every limit a run went
    /// beyond.
    pub notes: Vec<String>,
    /// The steps' times.
    pub timings: Vec<Timing>,
}

impl ExperimentOutcome {
    /// The RMS index of `controller` on `reference`, if it ran and scored.
    pub fn index_of(&self, reference: &str, controller: &str) -> Option<f64> {
        self.runs
            .iter()
            .find(|r| r.reference == reference && r.controller == controller)
            .and_then(|r| r.summary.rms_index)
    }
}

/// The founding paper's experiment as one call: the design on `table`, the two
/// references built and checked against the rig's limits through every
/// generator a controller uses, every controller on both, and `precision`'s drive
/// iterated on both. `progress` hears each step.
pub fn experiment(
    table: &mut TwinTable,
    spec: &ExperimentSpec,
    progress: &mut dyn FnMut(&str),
) -> Result<ExperimentOutcome, LabError> {
    let mut timings = Vec::new();
    let mut timed = |step: &str, start: Instant| {
        timings.push(Timing {
            step: step.to_string(),
            seconds: start.elapsed().as_secs_f64(),
        })
    };
    let start = Instant::now();
    let outcome = design_step(table, &spec.settings, progress)?;
    timed("1–3 tune, identify, design", start);
    let params = &table.params;
    let fs = params.simulation.sample_rate_hz;
    let linearisation = linearise(params, 0.0, 0.0, false).map_err(|source| LabError::Core {
        context: "linearising the twin".into(),
        source,
    })?;
    let start = Instant::now();
    progress("run and compare");
    let d = &outcome.design;
    // Every controller must fit: the TVC's generator and the generator-inverting
    // feedforwards' effective one.
    let generators = [spec.settings.gsig, d.generator_inverse.effective()];
    let random = build(&spec.random, fs)?;
    check_against(&params.limits, fs, &random, &generators)?;
    let earthquake = build(&spec.earthquake, fs)?;
    check_against(&params.limits, fs, &earthquake, &generators)?;
    let comparison = run_and_compare(table, &outcome, &random, &earthquake, spec.noise_seed)?;
    let mut runs = comparison.runs;
    runs.sort_by_key(|r| r.reference != "random");
    let mut notes = d.notes.clone();
    notes.extend(comparison.skipped);
    for r in &runs {
        for e in &r.summary.limits_exceeded {
            notes.push(format!("{} / {}: {e}", r.reference, r.controller));
        }
    }
    timed("4 run and compare", start);
    let mut out = ExperimentOutcome {
        design: outcome,
        linearisation,
        random,
        earthquake,
        runs,
        convergence: comparison.convergence,
        checks: Checks {
            ffinv_beats_tvc_on_both: false,
            dob_effect: Vec::new(),
        },
        notes,
        timings,
    };
    let lower = |a: Option<f64>, b: Option<f64>| matches!((a, b), (Some(a), Some(b)) if a < b);
    out.checks = Checks {
        ffinv_beats_tvc_on_both: ["random", "earthquake"]
            .iter()
            .all(|r| lower(out.index_of(r, "ffinv"), out.index_of(r, "tvc"))),
        dob_effect: ["random", "earthquake"]
            .iter()
            .map(|r| DobEffect {
                reference: r.to_string(),
                ffinv: out.index_of(r, "ffinv"),
                proposed: out.index_of(r, "proposed"),
                dob_helps: lower(out.index_of(r, "proposed"), out.index_of(r, "ffinv")),
            })
            .collect(),
    };
    Ok(out)
}
