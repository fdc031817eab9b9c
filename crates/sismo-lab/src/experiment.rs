//! The founding paper's experiment (Tang et al. 2014, §4) on a twin, as one
//! library call's parts: [`design_step`] (tune, identify, invert, observers, the
//! design's own checks) and [`run_and_compare`] (every controller the design
//! offers on a random and an earthquake reference, and `precision`'s drive
//! iterated on both), the independent runs of the second spread over the machine's
//! cores. The outcome is typed; a front end draws the figures and writes the
//! report from it.

use crate::LabError;
use crate::controllers::{ControllerKind, available};
use crate::iterate::{IterateSettings, iterate};
use crate::procedure::{DesignOutcome, RunOutcome, compare, design};
use crate::reference::Reference;
use crate::settings::DesignSettings;
use crate::summary::RunSummary;
use crate::table::TwinTable;
use sismo_rt::offline::RunRecord;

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
    let iterate_on = |name: &'static str, r: &[f64]| {
        let mut t = table.clone();
        iterate(
            &mut t,
            d,
            ControllerKind::Precision,
            r,
            &IterateSettings {
                noise_seed,
                ..IterateSettings::default()
            },
            &mut |_| {},
        )
        .map(|it| (name, it))
    };
    let (compared, iterations) = rayon::join(
        || {
            let mut t = table.clone();
            compare(
                &mut t,
                d,
                &[(refs[0].0, refs[0].1), (refs[1].0, refs[1].1)],
                &ControllerKind::ALL,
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
    let mut runs: Vec<ExperimentRun> = compared
        .into_iter()
        .map(|c| {
            let RunOutcome {
                controller,
                record,
                summary,
            } = c.outcome;
            ExperimentRun {
                reference: if c.reference == "random" {
                    "random"
                } else {
                    "earthquake"
                },
                controller: controller.name().to_string(),
                record,
                summary,
            }
        })
        .collect();
    let mut convergence = Vec::new();
    for (name, it) in iterations? {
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
