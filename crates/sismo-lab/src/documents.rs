//! The documents Sismo writes, as types: what each holds is its fields, named and
//! with their units here, and the JSON file is these structs serialised
//! (`docs/documents.md` lists them for a reader who does not read Rust).

use crate::LabError;
use crate::design::Design;
use crate::experiment::{Checks, Timing};
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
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
