//! The documents Sismo writes, as types: what each holds is its fields, named and
//! with their units here, and the JSON file is these structs serialised
//! (`docs/documents.md` lists them for a reader who does not read Rust).

use crate::LabError;
use crate::design::Design;
use crate::experiment::{Checks, Timing};
use crate::iterate::{IterateOutcome, IterateSettings, Iteration, NoiseFloor, Residual};
use crate::study::{CaseResult, Variant};
use crate::summary::LimitExcess;
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
use sismo_core::metrics::LabMetrics;
use std::path::Path;

/// The version of the layout of every document here (a field renamed, moved
/// or with another unit makes it the next).
pub const DOCUMENT_VERSION: u32 = 1;

/// What a document is and the version of its layout: the first two fields of
/// every JSON document Sismo writes (`"format": "sismo-run-summary",
/// "format_version": 1`), so that a reader can refuse what it does not know.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DocFormat {
    /// The document's kind (`sismo-experiment-report`, `sismo-run-summary`,
    /// `sismo-rt-summary`, `sismo-rt-meta`, `sismo-iterate-summary`,
    /// `sismo-iterations`, `sismo-study`).
    pub format: String,
    /// The layout's version ([`DOCUMENT_VERSION`]).
    pub format_version: u32,
}

impl DocFormat {
    /// `kind` at this Sismo's layout.
    pub fn of(kind: &str) -> DocFormat {
        DocFormat {
            format: kind.into(),
            format_version: DOCUMENT_VERSION,
        }
    }

    /// Refuses a document that is not a `kind` of this layout; `path` names it.
    pub fn check(&self, kind: &str, path: &Path) -> Result<(), LabError> {
        if self.format != kind || self.format_version != DOCUMENT_VERSION {
            return Err(LabError::Input(format!(
                "{}: is a {} of layout {}, not a {kind} of layout {DOCUMENT_VERSION}, which this Sismo reads",
                path.display(),
                self.format,
                self.format_version
            )));
        }
        Ok(())
    }
}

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
    /// The unit the earthquake record was read in, and from where.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub earthquake_unit: Option<String>,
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
    /// `sismo-experiment-report`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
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

/// `iterations.json` of `sismo iterate`: every iteration's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationsDocument {
    /// `sismo-iterations`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
    /// One row per played iteration, the first run (iteration 0) first.
    pub iterations: Vec<IterationRow>,
}

impl IterationsDocument {
    /// The rows of `outcome`'s iterations.
    pub fn of(outcome: &IterateOutcome) -> IterationsDocument {
        IterationsDocument {
            format: DocFormat::of("sismo-iterations"),
            iterations: outcome.iterations.iter().map(IterationRow::of).collect(),
        }
    }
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
    /// The sensed (and, on a twin, true) index per octave: 0–1, 1–2, 2–4 … Hz,
    /// the last ending at fs/2 (the squares add up to the square of the index).
    pub rms_index_sensed_by_octave: Vec<crate::iterate::BandShare>,
    /// How its motion was made: `first`, `correction` (the last run's plus a
    /// correction) or `halved` (half way back from a worse run to the best).
    pub step: crate::iterate::Step,
    /// Its sensed index as the learning law predicted it before it was played.
    pub predicted_rms_index_sensed: Option<f64>,
    /// The correction planned from it: its gain, the share played, the gain per
    /// octave and why it was held back (`coherence`, `model_error`, `limits`,
    /// `noise`, `band`), and the next run's predicted sensed index.
    pub correction: Option<crate::iterate::Correction>,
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
            rms_index_sensed_by_octave: it
                .residual
                .as_ref()
                .map(|r| r.octaves.clone())
                .unwrap_or_default(),
            step: it.step,
            predicted_rms_index_sensed: it.predicted_rms_index_sensed,
            correction: it.correction.clone(),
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
    /// What was let through that a lab must know (a design of another table).
    pub warnings: &'a [String],
    /// The unit a record reference was read in.
    pub reference_unit: Option<&'a str>,
}

/// `summary.json` of `sismo iterate`: the best iteration's run summary, with
/// what ran and how the iteration went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterateSummary {
    /// `sismo-iterate-summary`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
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
    /// The unit a record reference was read in (absent for a synthetic one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_unit: Option<String>,
    /// What was let through that a lab must know; absent when nothing was.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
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
            format: DocFormat::of("sismo-iterate-summary"),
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
            reference_unit: ctx.reference_unit.map(String::from),
            warnings: ctx.warnings.to_vec(),
            sismo_version: env!("CARGO_PKG_VERSION").into(),
            summary: best.summary.clone(),
        }
    }
}

/// `study.json` of `sismo study`: what was studied, each controller's spread
/// over the variants, and every case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyDocument {
    /// `sismo-study`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
    /// The Sismo that wrote it.
    pub sismo_version: String,
    /// What was studied (the same in every shard of one study).
    pub study: StudyHeader,
    /// The shard (`K/N`) this document holds, none for a whole study.
    pub shard: Option<String>,
    /// Each controller on each reference over the variants it ran on.
    pub summary: Vec<StudySummary>,
    /// Every case, in the matrix's order.
    pub cases: Vec<CaseRow>,
}

/// What a study studied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyHeader {
    /// The nominal rig, as described.
    pub rig: String,
    /// The design, as described.
    pub design: String,
    /// The controllers, by name.
    pub controllers: Vec<String>,
    /// The references, by the study's names.
    pub references: Vec<NamedReference>,
    /// The parameters a variant may change, and what each does.
    pub parameters: Vec<ParameterDoc>,
    /// The variants (0 is the nominal rig).
    pub variants: Vec<Variant>,
    /// Seed of the sensors' noise (a variant adds its number).
    pub noise_seed: u64,
    /// Cases of the whole study (every shard's).
    pub cases: usize,
    /// When a case counts as unstable.
    pub unstable_when: UnstableWhen,
    /// What was let through that a lab must know (a design of another table,
    /// a range that leaves the nominal value out); absent when nothing was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A reference of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedReference {
    /// The study's name for it.
    pub name: String,
    /// What it is.
    pub description: String,
}

/// A parameter a variant may change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterDoc {
    /// Its name in a study file.
    pub name: String,
    /// What it does to the nominal rig.
    pub what: String,
}

/// The thresholds past which a case counts as unstable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnstableWhen {
    /// The response's peak over the reference's.
    pub peak_over_reference_peak: f64,
    /// The RMS index (fraction).
    pub rms_index_over: f64,
}

impl UnstableWhen {
    /// The library's thresholds.
    pub fn library() -> UnstableWhen {
        UnstableWhen {
            peak_over_reference_peak: crate::study::UNSTABLE_GROWTH,
            rms_index_over: crate::study::UNSTABLE_INDEX,
        }
    }
}

/// The parameters a variant may change ([`crate::study::Parameter`]).
pub fn parameter_docs() -> Vec<ParameterDoc> {
    crate::study::Parameter::ALL
        .iter()
        .map(|p| ParameterDoc {
            name: p.name().to_string(),
            what: p.what().to_string(),
        })
        .collect()
}

/// One case of a study, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseRow {
    /// Its place in the matrix.
    pub index: usize,
    /// The variant's number.
    pub variant: usize,
    /// The reference's name.
    pub reference: String,
    /// The controller.
    pub controller: String,
    /// RMS index on the measured acceleration, fraction.
    pub rms_index: Option<f64>,
    /// RMS index on the platform's true acceleration, fraction.
    pub rms_index_true: Option<f64>,
    /// Signed error of the peak, fraction.
    pub peak_error: Option<f64>,
    /// Share of response-spectrum ordinates within ±10 %.
    pub srs_within_10pct: Option<f64>,
    /// Share of PSD lines within ±3 dB.
    pub psd_within_3db: Option<f64>,
    /// The limits the run went beyond, as sentences.
    pub limits_exceeded: Vec<String>,
    /// Why the case failed (diverged, unstable, refused), none when it ran.
    pub failure: Option<String>,
}

impl CaseRow {
    /// The row of `r`, `names` the references' names.
    pub fn of(r: &CaseResult, names: &[String]) -> CaseRow {
        let s = r.summary.as_ref();
        CaseRow {
            index: r.case.index,
            variant: r.case.variant,
            reference: names[r.case.reference].clone(),
            controller: r.case.controller.name().to_string(),
            rms_index: s.and_then(|s| s.rms_index),
            rms_index_true: s.and_then(|s| s.rms_index_true_accel),
            peak_error: s.and_then(|s| s.metrics.peak_error),
            srs_within_10pct: s.and_then(|s| s.metrics.srs_within_10pct),
            psd_within_3db: s.and_then(|s| s.metrics.psd_within_3db),
            limits_exceeded: r.limits(),
            failure: r.failure.clone(),
        }
    }
}

/// One controller on one reference over the variants it ran on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudySummary {
    /// The reference's name.
    pub reference: String,
    /// The controller.
    pub controller: String,
    /// Cases (variants) it ran on.
    pub cases: usize,
    /// RMS index on the nominal rig, fraction.
    pub nominal: Option<f64>,
    /// The median RMS index of the cases that ran, fraction.
    pub median: Option<f64>,
    /// The worst RMS index, fraction.
    pub worst: Option<f64>,
    /// The variant of the worst.
    pub worst_variant: Option<usize>,
    /// The variants where it was unstable or failed, and what happened.
    pub unstable_or_failed: Vec<VariantFailure>,
    /// The variants where a limit was hit, and which.
    pub limits_hit: Vec<VariantLimits>,
}

/// A variant on which a case failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantFailure {
    /// The variant.
    pub variant: usize,
    /// What happened.
    pub what: String,
}

/// A variant on which a case went beyond a limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantLimits {
    /// The variant.
    pub variant: usize,
    /// The limits, as sentences.
    pub limits: Vec<String>,
}

/// Each controller's spread over the variants, reference by reference.
pub fn summarise_study(study: &StudyHeader, cases: &[CaseRow]) -> Vec<StudySummary> {
    let mut out = Vec::new();
    for r in &study.references {
        for c in &study.controllers {
            let mine: Vec<&CaseRow> = cases
                .iter()
                .filter(|x| x.reference == r.name && x.controller == *c)
                .collect();
            if mine.is_empty() {
                continue;
            }
            let mut idx: Vec<(f64, usize)> = mine
                .iter()
                .filter(|x| x.failure.is_none())
                .filter_map(|x| Some((x.rms_index?, x.variant)))
                .collect();
            idx.sort_by(|a, b| a.0.total_cmp(&b.0));
            out.push(StudySummary {
                reference: r.name.clone(),
                controller: c.clone(),
                cases: mine.len(),
                nominal: mine
                    .iter()
                    .find(|x| x.variant == 0)
                    .and_then(|x| x.rms_index),
                median: idx.get(idx.len() / 2).map(|v| v.0),
                worst: idx.last().map(|v| v.0),
                worst_variant: idx.last().map(|v| v.1),
                unstable_or_failed: mine
                    .iter()
                    .filter_map(|x| {
                        x.failure.as_ref().map(|f| VariantFailure {
                            variant: x.variant,
                            what: f.clone(),
                        })
                    })
                    .collect(),
                limits_hit: mine
                    .iter()
                    .filter(|x| !x.limits_exceeded.is_empty())
                    .map(|x| VariantLimits {
                        variant: x.variant,
                        limits: x.limits_exceeded.clone(),
                    })
                    .collect(),
            });
        }
    }
    out
}

impl StudyDocument {
    /// The document of `cases` of `study` (a shard's when `shard` is given).
    pub fn new(study: StudyHeader, cases: Vec<CaseRow>, shard: Option<String>) -> StudyDocument {
        StudyDocument {
            format: DocFormat::of("sismo-study"),
            sismo_version: env!("CARGO_PKG_VERSION").into(),
            summary: summarise_study(&study, &cases),
            study,
            shard,
            cases,
        }
    }

    /// Reads a `study.json`; errors name the file.
    pub fn read(path: &Path) -> Result<StudyDocument, LabError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LabError::Input(format!("cannot read {}: {e}", path.display())))?;
        let doc: StudyDocument = serde_json::from_str(&text).map_err(|e| {
            LabError::Input(format!(
                "{}: not a study.json of this Sismo ({e})",
                path.display()
            ))
        })?;
        doc.format.check("sismo-study", path)?;
        Ok(doc)
    }

    /// The shards' cases joined into the study one run would have written;
    /// refuses shards of different studies, and a case missing or given twice.
    pub fn merge(shards: Vec<(String, StudyDocument)>) -> Result<StudyDocument, LabError> {
        let mut study: Option<StudyHeader> = None;
        let mut cases: Vec<CaseRow> = Vec::new();
        for (name, doc) in shards {
            match &study {
                None => study = Some(doc.study),
                Some(s) if *s != doc.study => {
                    return Err(LabError::Input(format!(
                        "{name} is a shard of another study (its rig, design, references, controllers or variants differ)"
                    )));
                }
                Some(_) => {}
            }
            cases.extend(doc.cases);
        }
        let study = study.ok_or_else(|| LabError::Input("no shards given".into()))?;
        cases.sort_by_key(|c| c.index);
        for (i, c) in cases.iter().enumerate() {
            if c.index != i {
                return Err(LabError::Input(format!(
                    "case {i} is {} (a shard is missing or given twice); merge every shard once",
                    if c.index < i {
                        "given twice"
                    } else {
                        "missing"
                    }
                )));
            }
        }
        if cases.len() != study.cases {
            return Err(LabError::Input(format!(
                "{} of the study's {} cases; a shard is missing",
                cases.len(),
                study.cases
            )));
        }
        Ok(StudyDocument::new(study, cases, None))
    }

    /// `study.csv`: one row per case, the variant's parameters spelled out (an
    /// empty cell where a variant keeps the nominal value or a figure is missing).
    pub fn csv(&self) -> String {
        let params: Vec<&str> = crate::study::Parameter::ALL.map(|p| p.name()).to_vec();
        let mut csv = String::from("index,variant,reference,controller");
        for p in &params {
            csv.push(',');
            csv.push_str(p);
        }
        csv.push_str(",rms_index,rms_index_true,peak_error,srs_within_10pct,psd_within_3db,limits_exceeded,failure\n");
        let text = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
        let num = |v: Option<f64>| v.map(json_number).unwrap_or_default();
        for c in &self.cases {
            let values = self.study.variants.get(c.variant).map(|x| &x.values);
            csv.push_str(&format!(
                "{},{},{},{}",
                c.index,
                c.variant,
                text(&c.reference),
                text(&c.controller)
            ));
            for p in &params {
                csv.push(',');
                csv.push_str(&num(values.and_then(|x| x.get(*p).copied())));
            }
            csv.push_str(&format!(
                ",{},{},{},{},{},{},{}\n",
                num(c.rms_index),
                num(c.rms_index_true),
                num(c.peak_error),
                num(c.srs_within_10pct),
                num(c.psd_within_3db),
                text(&c.limits_exceeded.join("; ")),
                c.failure.as_deref().map(text).unwrap_or_default(),
            ));
        }
        csv.trim_end_matches('\n').to_string()
    }
}

/// A number as JSON writes it (shortest round-trip form, `null` never: a
/// non-finite number is left empty).
fn json_number(x: f64) -> String {
    serde_json::Number::from_f64(x)
        .map(|n| n.to_string())
        .unwrap_or_default()
}

/// The limits preview of a reference, as a run's summary holds it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitsPreviewDoc {
    /// Peak displacement the reference asks, m.
    pub peak_disp_m: f64,
    /// Peak velocity, m/s.
    pub peak_vel_m_s: f64,
    /// Peak acceleration, m/s².
    pub peak_accel_m_s2: f64,
    /// The scale that would make it fit every limit (1 or more when it fits).
    pub scale_to_fit: f64,
    /// The limit that binds.
    pub binding: sismo_core::control::Limit,
}

impl LimitsPreviewDoc {
    /// The document of `pv`.
    pub fn of(pv: &sismo_core::control::LimitsPreview) -> LimitsPreviewDoc {
        LimitsPreviewDoc {
            peak_disp_m: pv.peak_disp_m,
            peak_vel_m_s: pv.peak_vel_m_s,
            peak_accel_m_s2: pv.peak_accel_m_s2,
            scale_to_fit: pv.scale_to_fit,
            binding: pv.binding,
        }
    }
}

/// `summary.json` of `sismo run`: the run's summary with what ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunDocument {
    /// `sismo-run-summary`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
    /// The controller.
    pub controller: String,
    /// The reference, as described.
    pub reference: String,
    /// The design, as described.
    pub design: String,
    /// The design's TVC.
    pub tvc: crate::design::TvcFile,
    /// What the reference asks of the table.
    pub limits_preview: LimitsPreviewDoc,
    /// The rig, as described.
    pub rig: String,
    /// Seed of the twin's sensor noise.
    pub noise_seed: u64,
    /// The sensing path's part of the measured index, when the controller tracks
    /// the platform.
    pub sensing: serde_json::Value,
    /// The unit a record reference was read in, and from where (absent for a
    /// synthetic reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_unit: Option<String>,
    /// What was let through that a lab must know (a design played on the twin of
    /// another rig); absent when nothing was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The Sismo that wrote it.
    pub sismo_version: String,
    /// What the run scored.
    #[serde(flatten)]
    pub summary: RunSummary,
}

/// How the real-time loop waited for each deadline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaitDoc {
    /// `sleep` or `hybrid` (sleep, then spin).
    pub mode: String,
    /// Hybrid: the spin before each deadline, µs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spin_us: Option<f64>,
    /// Hybrid: the timer slack asked, ns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timer_slack_ns: Option<u64>,
}

impl WaitDoc {
    /// The document of `w`.
    pub fn of(w: sismo_rt::timing::WaitMode) -> WaitDoc {
        match w {
            sismo_rt::timing::WaitMode::Sleep => WaitDoc {
                mode: "sleep".into(),
                spin_us: None,
                timer_slack_ns: None,
            },
            sismo_rt::timing::WaitMode::Hybrid { spin } => WaitDoc {
                mode: "hybrid".into(),
                spin_us: Some(spin.as_secs_f64() * 1e6),
                timer_slack_ns: Some(1),
            },
        }
    }
}

/// Percentiles of a per-tick time, µs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p99_9: f64,
    /// Largest.
    pub max: f64,
    /// Ticks that overran their period (lateness only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overruns: Option<u64>,
}

/// What real-time set-up the system granted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealtimeDoc {
    /// SCHED_FIFO granted.
    pub fifo: bool,
    /// Memory locked.
    pub memory_locked: bool,
    /// The CPU the loop was pinned to, if any.
    pub pinned_cpu: Option<usize>,
    /// What was asked and not granted.
    pub warnings: Vec<String>,
}

/// The recorder's counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecorderDoc {
    /// Rows written to run.csv.
    pub written: u64,
    /// Rows it could not take (its queue full).
    pub dropped: u64,
    /// Flushes to disk.
    pub flushes: u64,
}

/// The UDP link's counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkDoc {
    /// Every datagram carried a valid tag.
    pub authenticated: bool,
    /// Datagrams sent.
    pub sent: u64,
    /// Received.
    pub received: u64,
    /// Lost.
    pub lost: u64,
    /// Late.
    pub late: u64,
    /// Duplicates.
    pub duplicate: u64,
    /// Malformed.
    pub malformed: u64,
    /// From another session or sender.
    pub foreign: u64,
    /// Without a valid tag.
    pub unauthenticated: u64,
}

/// `summary.json` of `sismo rt`: the run's summary with the loop's timing,
/// the supervisor's verdict, the recorder's and the link's counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtDocument {
    /// `sismo-rt-summary`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
    /// The controller.
    pub controller: String,
    /// The design, as described.
    pub design: String,
    /// The reference, as described.
    pub reference: String,
    /// The I/O (`twin`, `udp://…`).
    pub io: String,
    /// Ticks played.
    pub ticks: usize,
    /// True when the run ended in a controlled abort.
    pub aborted: bool,
    /// The controlled abort in words, with its tick and time (none when the run
    /// completed).
    pub abort: Option<String>,
    /// The abort's kind.
    pub abort_cause: Option<String>,
    /// The tick of the abort.
    pub abort_tick: Option<usize>,
    /// What a loop overrun did.
    pub on_overrun: String,
    /// How each tick waited.
    pub wait: WaitDoc,
    /// The supervisor's tracking-error envelope, if set (× the reference's RMS).
    pub error_band: Option<f64>,
    /// The sensing path's part of the measured index.
    pub sensing: serde_json::Value,
    /// Wake-up lateness against the deadlines, µs.
    pub jitter_us: Percentiles,
    /// Work per tick (controller, I/O, recording), µs.
    pub work_us: Percentiles,
    /// The real-time set-up granted.
    pub realtime: RealtimeDoc,
    /// The recorder's counts.
    pub recorder: RecorderDoc,
    /// The UDP link's counts (none on the twin).
    pub link: Option<LinkDoc>,
    /// The unit a record reference was read in, and from where (absent for a
    /// synthetic reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_unit: Option<String>,
    /// What was let through that a lab must know (a design played on the twin of
    /// another rig); absent when nothing was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Rows the recorder or the in-memory copy could not take.
    pub rows_dropped: u64,
    /// What the run scored.
    #[serde(flatten)]
    pub summary: RunSummary,
}

/// `meta.json` of `sismo rt`, written before the first tick: what is about to
/// run, so that a recording is readable however the run ends.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtMeta {
    /// `sismo-rt-meta`, layout [`DOCUMENT_VERSION`].
    #[serde(flatten)]
    pub format: DocFormat,
    /// The Sismo that wrote it.
    pub sismo_version: String,
    /// When the run started, s since the Unix epoch.
    pub start_unix_s: f64,
    /// The I/O.
    pub io: String,
    /// The controller.
    pub controller: String,
    /// The design, as described.
    pub design: String,
    /// The reference, as described.
    pub reference: String,
    /// The rig, as described.
    pub rig: String,
    /// The rig's parameters (limits, sensor ranges, the twin's physics).
    pub rig_params: sismo_core::plant::RigParams,
    /// The design's TVC.
    pub tvc: crate::design::TvcFile,
    /// Sample rate, Hz.
    pub fs: f64,
    /// Ticks the controller leads the reference (preview).
    pub pre_actuation_ticks: usize,
    /// The columns of run.csv.
    pub channels: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(cases: usize) -> StudyHeader {
        StudyHeader {
            rig: "twin".into(),
            design: "design.json".into(),
            controllers: vec!["tvc".into()],
            references: vec![NamedReference {
                name: "random".into(),
                description: "random 2–45 Hz".into(),
            }],
            parameters: parameter_docs(),
            variants: (0..cases)
                .map(|id| Variant {
                    id,
                    values: if id == 0 {
                        Default::default()
                    } else {
                        [("payload_kg".to_string(), 100.0 * id as f64)].into()
                    },
                })
                .collect(),
            noise_seed: 7,
            cases,
            unstable_when: UnstableWhen::library(),
            warnings: Vec::new(),
        }
    }

    fn row(index: usize, rms: Option<f64>, failure: Option<&str>) -> CaseRow {
        CaseRow {
            index,
            variant: index,
            reference: "random".into(),
            controller: "tvc".into(),
            rms_index: rms,
            rms_index_true: None,
            peak_error: Some(-0.25),
            srs_within_10pct: None,
            psd_within_3db: None,
            limits_exceeded: if index == 2 {
                vec!["velocity \"over\"".into()]
            } else {
                vec![]
            },
            failure: failure.map(String::from),
        }
    }

    #[test]
    fn shards_merge_into_the_whole_and_a_missing_or_doubled_case_is_refused() {
        let rows: Vec<CaseRow> = vec![
            row(0, Some(0.5), None),
            row(1, Some(0.9), None),
            row(2, None, Some("unstable")),
        ];
        let whole = StudyDocument::new(header(3), rows.clone(), None);
        let a = StudyDocument::new(
            header(3),
            vec![rows[0].clone(), rows[2].clone()],
            Some("1/2".into()),
        );
        let b = StudyDocument::new(header(3), vec![rows[1].clone()], Some("2/2".into()));
        let merged =
            StudyDocument::merge(vec![("a".into(), a.clone()), ("b".into(), b.clone())]).unwrap();
        assert_eq!(merged, whole);
        // The summary: nominal is variant 0, the worst of what ran, the failure named.
        let s = &whole.summary[0];
        assert_eq!(
            (s.cases, s.nominal, s.worst, s.worst_variant),
            (3, Some(0.5), Some(0.9), Some(1))
        );
        assert_eq!(
            s.unstable_or_failed,
            vec![VariantFailure {
                variant: 2,
                what: "unstable".into()
            }]
        );
        assert_eq!(s.limits_hit.len(), 1);
        let missing = StudyDocument::merge(vec![("a".into(), a.clone())]).unwrap_err();
        assert!(
            missing.to_string().contains("case 1 is missing"),
            "{missing}"
        );
        let twice = StudyDocument::merge(vec![
            ("a".into(), a.clone()),
            ("a".into(), a.clone()),
            ("b".into(), b),
        ])
        .unwrap_err();
        assert!(twice.to_string().contains("given twice"), "{twice}");
        let mut other = a.clone();
        other.study.noise_seed = 8;
        let e = StudyDocument::merge(vec![("a".into(), a), ("other".into(), other)]).unwrap_err();
        assert!(
            e.to_string().contains("other is a shard of another study"),
            "{e}"
        );
    }

    #[test]
    fn the_study_csv_spells_out_the_variants_and_leaves_missing_figures_empty() {
        let doc = StudyDocument::new(
            header(3),
            vec![
                row(0, Some(0.5), None),
                row(1, Some(0.1), None),
                row(2, None, Some("unstable")),
            ],
            None,
        );
        let csv = doc.csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[0].starts_with("index,variant,reference,controller,payload_kg,"));
        assert_eq!(lines[1], "0,0,\"random\",\"tvc\",,,,,,,0.5,,-0.25,,,\"\",");
        assert_eq!(
            lines[2],
            "1,1,\"random\",\"tvc\",100.0,,,,,,0.1,,-0.25,,,\"\","
        );
        assert_eq!(
            lines[3],
            "2,2,\"random\",\"tvc\",200.0,,,,,,,,-0.25,,,\"velocity \"\"over\"\"\",\"unstable\""
        );
    }

    #[test]
    fn a_study_document_reads_back_and_one_of_another_kind_is_refused() {
        let dir = std::env::temp_dir().join(format!("sismo-doc-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let doc = StudyDocument::new(
            header(2),
            vec![row(0, Some(0.5), None), row(1, Some(0.6), None)],
            None,
        );
        let p = dir.join("study.json");
        write_json(&p, &doc).unwrap();
        assert_eq!(StudyDocument::read(&p).unwrap(), doc);
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            text.trim_start()
                .starts_with("{\n  \"format\": \"sismo-study\",\n  \"format_version\": 1,"),
            "{}",
            &text[..80]
        );
        std::fs::write(
            &p,
            text.replace("\"format_version\": 1", "\"format_version\": 9"),
        )
        .unwrap();
        let e = StudyDocument::read(&p).unwrap_err().to_string();
        assert!(e.contains("layout 9, not a sismo-study of layout 1"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
