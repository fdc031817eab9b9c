//! What a run scored: the paper's RMS index (eq. 27) and the figures beside it.
//!
//! Every index is a fraction (1.0 = 100 %) of the reference recorded beside each
//! tick, over the whole run (pre-actuation included: the reference is zero there).
//! A figure that cannot be computed — the true platform motion of a real rig, a
//! reference that is all zero — is absent (`null`), never NaN.

use serde::Serialize;
use sismo_core::metrics::{best_lag, peak_error, rms_index, rms_index_in_band};
use sismo_core::plant::LimitParams;
use sismo_core::signal::G;
use sismo_rt::offline::RunRecord;

/// The figures of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Eq. 27 on the measured acceleration (the paper's index).
    pub rms_index: Option<f64>,
    /// Eq. 27 on the true platform acceleration, where the table reports it.
    pub rms_index_true_accel: Option<f64>,
    /// Eq. 27 on the true platform acceleration low-passed at 60 Hz.
    pub rms_index_in_band_60hz: Option<f64>,
    /// Largest |reference − measured|, m/s².
    pub peak_error: Option<f64>,
    /// The same in g.
    pub peak_error_g: Option<f64>,
    /// Whole-sample lag (0–50) that minimises the index of the platform (or, on a
    /// rig, of the measured) acceleration.
    pub delay_samples: Option<usize>,
    /// The index at that lag.
    pub rms_index_delay_removed: Option<f64>,
    /// Peak reference, g.
    pub peak_reference_g: f64,
    /// Peak platform (or measured) acceleration, g.
    pub peak_table_accel_g: Option<f64>,
    /// Peak platform (or measured) displacement, m.
    pub peak_displacement_m: Option<f64>,
    /// Peak platform velocity, m/s, where known.
    pub peak_velocity_m_per_s: Option<f64>,
    /// Peak displacement over the stroke limit.
    pub stroke_used: Option<f64>,
    /// Lowest chamber pressure, Pa, where known.
    pub pressure_min_pa: Option<f64>,
    /// Highest chamber pressure, Pa, where known.
    pub pressure_max_pa: Option<f64>,
    /// Ticks whose valve command was clamped.
    pub saturated_ticks: usize,
    /// Ticks of pre-actuation (the feedforward's preview) before the reference's time 0.
    pub pre_actuation_samples: usize,
    /// Ticks.
    pub samples: usize,
    /// Sample rate, Hz.
    pub fs: f64,
}

fn finite(v: &[f64]) -> bool {
    !v.is_empty() && v.iter().all(|x| x.is_finite())
}

fn max_abs(v: &[f64]) -> Option<f64> {
    finite(v).then(|| v.iter().map(|x| x.abs()).fold(0.0, f64::max))
}

/// Summarises a recorded run against the rig's limits.
pub fn summarise(rec: &RunRecord, fs: f64, limits: &LimitParams) -> RunSummary {
    let r = &rec.reference;
    let ok = |v: Option<f64>| v.filter(|x| x.is_finite());
    let truth = finite(&rec.table_accel);
    let motion = if truth { &rec.table_accel } else { &rec.accel };
    let disp = if finite(&rec.table_disp) {
        &rec.table_disp
    } else {
        &rec.disp
    };
    let lag = best_lag(r, motion, 50);
    let pressures: Vec<f64> = rec.pa.iter().chain(&rec.pb).copied().collect();
    let pe = ok(peak_error(r, &rec.accel));
    let peak_disp = max_abs(disp);
    RunSummary {
        rms_index: ok(rms_index(r, &rec.accel)),
        rms_index_true_accel: if truth {
            ok(rms_index(r, &rec.table_accel))
        } else {
            None
        },
        rms_index_in_band_60hz: if truth {
            ok(rms_index_in_band(r, &rec.table_accel, fs, 60.0))
        } else {
            None
        },
        peak_error: pe,
        peak_error_g: pe.map(|v| v / G),
        delay_samples: lag.map(|l| l.0),
        rms_index_delay_removed: lag.map(|l| l.1).filter(|x| x.is_finite()),
        peak_reference_g: max_abs(r).unwrap_or(0.0) / G,
        peak_table_accel_g: max_abs(motion).map(|v| v / G),
        peak_displacement_m: peak_disp,
        peak_velocity_m_per_s: max_abs(&rec.table_vel),
        stroke_used: peak_disp.map(|d| d / limits.stroke_m),
        pressure_min_pa: finite(&pressures)
            .then(|| pressures.iter().copied().fold(f64::INFINITY, f64::min)),
        pressure_max_pa: finite(&pressures)
            .then(|| pressures.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
        saturated_ticks: rec.saturated_ticks,
        pre_actuation_samples: rec.lead,
        samples: r.len(),
        fs,
    }
}
