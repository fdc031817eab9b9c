//! The documents Sismo writes, as types: what each holds is its fields, named and
//! with their units here, and the JSON file is these structs serialised
//! (`docs/documents.md` lists them for a reader who does not read Rust).

use crate::LabError;
use crate::design::Design;
use crate::experiment::{Checks, Timing};
use crate::iterate::{IterateOutcome, IterateSettings, Iteration, NoiseFloor, Residual};
use crate::summary::LimitExcess;
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
use sismo_core::metrics::LabMetrics;
use std::path::Path;

/// Writes a text file with a final newline, creating its folder; errors name the
/// path.
pub fn write_text(path: &Path, text: &str) -> Result<(), LabError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| LabError::Input(format!("cannot create folder {}: {e}", dir.display())))?;
    }
    std::fs::write(path, format!("{text}\n"))
        .map_err(|e| LabError::Input(format!("cannot write {}: {e}", path.display())))
}

/// Writes `doc` as pretty JSON to `path` (see [`write_text`]).
pub fn write_json<T: Serialize>(path: &Path, doc: &T) -> Result<(), LabError> {
    let text = serde_json::to_string_pretty(doc)
        .map_err(|e| LabError::Internal(format!("serialising {}: {e}", path.display())))?;
    write_text(path, &text)
}

/// The founding paper's published figures (Tang et al. 2014), carried into the
/// experiment's report for comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperNumbers {
    /// The paper's TVC gains in its own units.
    pub tvc_gains_paper_units: PaperGains,
    /// The oil-column resonance of the paper's table, Hz.
    pub oil_column_hz: f64,
    /// The acceleration bandwidth of the paper's TVC loop, Hz.
    pub tvc_bandwidth_hz: f64,
    /// The non-minimum-phase zeros of the paper's eq. 25, as [re, im] in the z plane.
    pub eq25_nmp_zeros: Vec<[f64; 2]>,
    /// The paper's RMS indices (eq. 27, fraction) per reference.
    pub rms_index: PaperIndices,
    /// The paper's earthquake record, and ours.
    pub earthquake_record: String,
}

/// The paper's TVC gains (its Table 1), in its units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperGains {
    /// Displacement feedback.
    pub kfd: f64,
    /// Acceleration feedback.
    pub kfa: f64,
    /// Velocity feedback.
    pub kfv: f64,
    /// Displacement feedforward.
    pub krd: f64,
    /// Velocity feedforward.
    pub krv: f64,
    /// Acceleration feedforward.
    pub kra: f64,
}

/// The paper's RMS indices on its two references.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperIndices {
    /// The random test.
    pub random: PaperRow,
    /// The earthquake test.
    pub earthquake: PaperRow,
}

/// The paper's three controllers' RMS indices on one reference (fraction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperRow {
    /// TVC alone.
    pub tvc: f64,
    /// TVC with the feedforward inverse.
    pub ffinv: f64,
    /// The feedforward inverse with the disturbance observer.
    pub proposed: f64,
}

impl PaperNumbers {
    /// The numbers as published.
    pub fn published() -> PaperNumbers {
        PaperNumbers {
            tvc_gains_paper_units: PaperGains {
                kfd: 22.5,
                kfa: 0.025,
                kfv: 0.0,
                krd: 1.0,
                krv: 0.84,
                kra: 0.00053,
            },
            oil_column_hz: 32.0,
            tvc_bandwidth_hz: 60.0,
            eq25_nmp_zeros: vec![[7.337, 0.0], [1.0395, 2.0714], [1.0395, -2.0714]],
            rms_index: PaperIndices {
                random: PaperRow {
                    tvc: 1.4492,
                    ffinv: 0.9087,
                    proposed: 0.7212,
                },
                earthquake: PaperRow {
                    tvc: 1.0037,
                    ffinv: 0.5924,
                    proposed: 0.4082,
                },
            },
            earthquake_record: "1987 Baja California, duration compressed by half (ours: El Centro 1940, same treatment)".into(),
        }
    }

    /// The paper's index of `controller` on `reference` (`random` or
    /// `earthquake`), if the paper ran it.
    pub fn index(&self, reference: &str, controller: &str) -> Option<f64> {
        let row = match reference {
            "random" => &self.rms_index.random,
            "earthquake" => &self.rms_index.earthquake,
            _ => return None,
        };
        match controller {
            "tvc" => Some(row.tvc),
            "ffinv" => Some(row.ffinv),
            "proposed" => Some(row.proposed),
            _ => None,
        }
    }
}

/// The references of the experiment, as described.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferencePair {
    /// The random reference.
    pub random: String,
    /// The earthquake reference.
    pub earthquake: String,
}

/// The twin's linearisation at rest, as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearisationSummary {
    /// Oil-column (hydraulic) natural frequency, Hz.
    pub omega_h_hz: f64,
    /// Its damping ratio.
    pub xi_h: f64,
    /// The velocity gain of the valve and actuator, m/s per unit command.
    pub kv: f64,
}

/// One run of the experiment: the run's summary with where it ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportRun {
    /// `random` or `earthquake`.
    pub reference: String,
    /// The controller (`precision-itN` for the iterated drive).
    pub controller: String,
    /// The run's CSV, relative to the report (none with `--no-run-csv`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub csv: Option<String>,
    /// What the run scored.
    #[serde(flatten)]
    pub summary: RunSummary,
}

/// A numbered figure of a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureEntry {
    /// Its number in the report, from 1.
    pub number: usize,
    /// Its title.
    pub title: String,
    /// Its caption.
    pub caption: String,
    /// The PNG, relative to the report.
    pub png: String,
    /// The SVG, relative to the report.
    pub svg: String,
}

/// `report.json` of `sismo experiment`: every number of its report.html.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentReport {
    /// The Sismo that wrote it.
    pub sismo_version: String,
    /// The rig, as described.
    pub rig: String,
    /// Shorter identification and references (`--quick`).
    pub quick: bool,
    /// Seed of the design's tests and of the random reference.
    pub seed: u64,
    /// Seed of the sensors' noise in every run.
    pub noise_seed: u64,
    /// The two references.
    pub references: ReferencePair,
    /// How to replay one run.
    pub reproduce: String,
    /// The twin's linearisation at rest.
    pub linearisation: LinearisationSummary,
    /// The design (as in design.json).
    pub design: Design,
    /// Every run, the random reference's first.
    pub runs: Vec<ReportRun>,
    /// The paper's checks as they came out.
    pub checks: Checks,
    /// The design's notes, controllers left out, limits a run went beyond.
    pub notes: Vec<String>,
    /// The paper's numbers, for comparison.
    pub paper: PaperNumbers,
    /// The report's figures, in their order.
    pub figures: Vec<FigureEntry>,
    /// Each step's time, s.
    pub timings_s: Vec<Timing>,
}

/// One row of `iterations.json` of `sismo iterate`: what an iteration scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationRow {
    /// 0 for the first run.
    pub iteration: usize,
    /// RMS index against the reference seen through the sensing path (what the
    /// iteration minimises), fraction.
    pub rms_index_sensed: f64,
    /// Level of the run, fraction of the reference.
    pub level: f64,
    /// The learning gain after this iteration.
    pub gain_after: f64,
    /// RMS index within 0–60 Hz, fraction.
    pub rms_index_in_band_60hz: Option<f64>,
    /// Every limit the run went beyond.
    pub limits_exceeded: Vec<LimitExcess>,
    /// The sensed index below, inside and above the learning band.
    pub residual: Option<ResidualParts>,
    /// The lab's figures of the run (RMS index, peak error, SRS, PSD …).
    #[serde(flatten)]
    pub metrics: LabMetrics,
}

/// The parts of a run's sensed RMS index below, inside and above the learning
/// band (the squares add up to the square of the index).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualParts {
    /// Below the learning band.
    pub below: crate::iterate::BandShare,
    /// Inside it.
    pub learned: crate::iterate::BandShare,
    /// Above it.
    pub above: crate::iterate::BandShare,
}

impl IterationRow {
    /// The row of `it`.
    pub fn of(it: &Iteration) -> IterationRow {
        IterationRow {
            iteration: it.iteration,
            rms_index_sensed: it.rms_index_sensed,
            level: it.level,
            gain_after: it.gain,
            rms_index_in_band_60hz: it.summary.rms_index_in_band_60hz,
            limits_exceeded: it.summary.limits_exceeded.clone(),
            residual: it.residual.as_ref().map(|r| ResidualParts {
                below: r.below,
                learned: r.learned,
                above: r.above,
            }),
            metrics: it.summary.metrics,
        }
    }
}

/// How the noise floor of `sismo iterate` was found, with its parts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoiseFloorHow {
    /// The method, in words.
    pub method: &'static str,
    /// The sensing path's part, fraction.
    pub sensing: f64,
    /// The sensor noise's part, fraction.
    pub noise: f64,
    /// RMS of the measured acceleration on the still test, m/s².
    pub still_rms_m_s2: f64,
    /// Length of the still test, s.
    pub still_s: f64,
}

impl NoiseFloorHow {
    /// The description of `floor`.
    pub fn of(floor: &NoiseFloor) -> NoiseFloorHow {
        NoiseFloorHow {
            method: "√(sensing² + noise²): sensing = RMS index of the reference through the design's sensing path (0 when the sensor is tracked); noise = RMS of the measured acceleration on a still test (the controller on a zero reference, first 0.5 s left out) over the reference's RMS",
            sensing: floor.sensing,
            noise: floor.noise,
            still_rms_m_s2: floor.still_rms_m_s2,
            still_s: floor.still_s,
        }
    }
}

/// The settings of `sismo iterate`, as given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterateSettingsDoc {
    /// Most iterations after the first run.
    pub iterations: usize,
    /// The target as given (`2.5` % RMS index, `srs:0.9`, `psd:0.9`), if any.
    pub target: Option<String>,
    /// Learning gain G.
    pub gain: f64,
    /// Level of the first run, fraction of the reference.
    pub start_level: f64,
    /// Seed of the sensor noise of iteration 0.
    pub noise_seed: u64,
}

/// What ran, for the summary of `sismo iterate`.
#[derive(Debug, Clone, PartialEq)]
pub struct IterateContext<'a> {
    /// The controller.
    pub controller: &'a str,
    /// The design, as described.
    pub design: &'a str,
    /// The reference, as described.
    pub reference: &'a str,
    /// The rig, as described.
    pub rig: &'a str,
    /// The I/O (`twin`, `udp://…`).
    pub io: &'a str,
    /// The target as the user gave it.
    pub target: Option<&'a str>,
}

/// `summary.json` of `sismo iterate`: the best iteration's run summary, with
/// what ran and how the iteration went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterateSummary {
    /// The controller whose drive was iterated.
    pub controller: String,
    /// The design, as described.
    pub design: String,
    /// The reference, as described.
    pub reference: String,
    /// The rig, as described.
    pub rig: String,
    /// The I/O.
    pub io: String,
    /// The best iteration (the one drive.csv holds).
    pub best_iteration: usize,
    /// The noise seed that replays the best run (`sismo run --drive drive.csv
    /// --noise-seed N`).
    pub noise_seed: u64,
    /// The best run's sensed RMS index, fraction.
    pub rms_index_sensed: f64,
    /// Iterations played, the first run included.
    pub iterations_played: usize,
    /// Why the iteration stopped.
    pub stopped: String,
    /// The learning band, Hz.
    pub learning_band_hz: [f64; 2],
    /// The best run's residual, by band and octave.
    pub residual: Option<Residual>,
    /// The measured RMS index of a perfect table with this sensor noise, fraction.
    pub noise_floor: f64,
    /// How the noise floor was found.
    pub noise_floor_how: NoiseFloorHow,
    /// The settings.
    pub settings: IterateSettingsDoc,
    /// The Sismo that wrote it.
    pub sismo_version: String,
    /// The best run's summary.
    #[serde(flatten)]
    pub summary: RunSummary,
}

impl IterateSummary {
    /// The summary of `outcome` under `settings`.
    pub fn of(
        outcome: &IterateOutcome,
        settings: &IterateSettings,
        ctx: &IterateContext<'_>,
    ) -> IterateSummary {
        let best = &outcome.iterations[outcome.best];
        IterateSummary {
            controller: ctx.controller.into(),
            design: ctx.design.into(),
            reference: ctx.reference.into(),
            rig: ctx.rig.into(),
            io: ctx.io.into(),
            best_iteration: best.iteration,
            noise_seed: settings.noise_seed.wrapping_add(best.iteration as u64),
            rms_index_sensed: best.rms_index_sensed,
            iterations_played: outcome.iterations.len(),
            stopped: outcome.stop.clone(),
            learning_band_hz: [outcome.learning_band_hz.0, outcome.learning_band_hz.1],
            residual: best.residual.clone(),
            noise_floor: outcome.floor.noise_floor,
            noise_floor_how: NoiseFloorHow::of(&outcome.floor),
            settings: IterateSettingsDoc {
                iterations: settings.iterations,
                target: ctx.target.map(String::from),
                gain: settings.gain,
                start_level: settings.start_level,
                noise_seed: settings.noise_seed,
            },
            sismo_version: env!("CARGO_PKG_VERSION").into(),
            summary: best.summary.clone(),
        }
    }
}
