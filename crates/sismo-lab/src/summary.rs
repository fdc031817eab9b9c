//! What a run scored: the paper's RMS index (eq. 27) and the figures beside it.
//!
//! Every index is a fraction (1.0 = 100 %) of the reference recorded beside each
//! tick, over the whole run (pre-actuation included: the reference is zero there).
//! A figure that cannot be computed — the true platform motion of a real rig, a
//! reference that is all zero — is absent (`null`), never NaN.

use serde::Serialize;
use sismo_core::control::Limit;
use sismo_core::metrics::{
    LabMetrics, best_shift, lab_metrics, peak_error, rms_index, rms_index_in_band,
};
use sismo_core::plant::LimitParams;
use sismo_core::signal::G;
use sismo_rt::offline::RunRecord;
use sismo_rt::safety::ABORT_BAND;

/// A rig limit the motion went beyond.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LimitExcess {
    /// Which limit.
    pub limit: Limit,
    /// The peak reached (m, m/s or m/s²).
    pub peak: f64,
    /// The rig's limit, same unit.
    pub limit_value: f64,
    /// `peak / limit_value`.
    pub factor: f64,
    /// True when the peak is beyond the safety supervisor's abort band
    /// ([`ABORT_BAND`]): the real-time loop would have aborted the run.
    pub beyond_abort_band: bool,
}

impl std::fmt::Display for LimitExcess {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let u = self.limit.unit();
        write!(
            f,
            "the table's {} reached {:.3} {u}, {:.3}× the rig's limit of {} {u}",
            self.limit, self.peak, self.factor, self.limit_value
        )?;
        if self.beyond_abort_band {
            f.write_str(
                " — beyond the safety supervisor's abort band: sismo rt would abort this run",
            )?;
        }
        Ok(())
    }
}

/// The peaks of a run against the rig's limits.
pub fn limits_exceeded(
    peak_disp_m: Option<f64>,
    peak_vel_m_s: Option<f64>,
    peak_accel_m_s2: Option<f64>,
    lim: &LimitParams,
) -> Vec<LimitExcess> {
    [
        (Limit::Stroke, peak_disp_m, lim.stroke_m, ABORT_BAND.stroke),
        (
            Limit::Velocity,
            peak_vel_m_s,
            lim.velocity_m_per_s,
            ABORT_BAND.velocity,
        ),
        (
            Limit::Acceleration,
            peak_accel_m_s2,
            lim.accel_m_s2,
            ABORT_BAND.accel,
        ),
    ]
    .into_iter()
    .filter_map(|(limit, peak, value, band)| {
        let p = peak?;
        (p > value).then_some(LimitExcess {
            limit,
            peak: p,
            limit_value: value,
            factor: p / value,
            beyond_abort_band: p > band * value,
        })
    })
    .collect()
}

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
    /// Whole-sample shift (−50…50) that minimises the index of the platform (or,
    /// on a rig, of the measured) acceleration: positive when the table lags the
    /// reference, negative when it leads.
    pub delay_samples: Option<i64>,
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
    /// The rig limits the platform's motion went beyond (empty when it stayed inside).
    pub limits_exceeded: Vec<LimitExcess>,
    /// Ticks of pre-actuation (the feedforward's preview) before the reference's time 0.
    pub pre_actuation_samples: usize,
    /// Ticks.
    pub samples: usize,
    /// Sample rate, Hz.
    pub fs: f64,
    /// The figures labs judge a test by (RMS, peak, correlation, response spectrum,
    /// PSD).
    pub metrics: LabMetrics,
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
    let lag = best_shift(r, motion, 50);
    let pressures: Vec<f64> = rec.pa.iter().chain(&rec.pb).copied().collect();
    let pe = ok(peak_error(r, &rec.accel));
    let peak_disp = max_abs(disp);
    let peak_vel = max_abs(&rec.table_vel);
    let peak_acc = max_abs(motion);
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
        peak_table_accel_g: peak_acc.map(|v| v / G),
        peak_displacement_m: peak_disp,
        peak_velocity_m_per_s: peak_vel,
        stroke_used: peak_disp.map(|d| d / limits.stroke_m),
        pressure_min_pa: finite(&pressures)
            .then(|| pressures.iter().copied().fold(f64::INFINITY, f64::min)),
        pressure_max_pa: finite(&pressures)
            .then(|| pressures.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
        saturated_ticks: rec.saturated_ticks,
        limits_exceeded: limits_exceeded(peak_disp, peak_vel, peak_acc, limits),
        pre_actuation_samples: rec.lead,
        samples: r.len(),
        fs,
        metrics: lab_metrics(r, &rec.accel, truth.then_some(&rec.table_accel[..]), fs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_are_named_with_their_factor_and_the_abort_band() {
        let lim = LimitParams {
            stroke_m: 0.1,
            velocity_m_per_s: 0.34,
            accel_m_s2: 19.6,
        };
        assert!(limits_exceeded(Some(0.1), Some(0.34), Some(19.6), &lim).is_empty());
        let e = limits_exceeded(Some(0.104), Some(0.43), None, &lim);
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].limit, Limit::Stroke);
        assert!(!e[0].beyond_abort_band, "4 % over the stroke is inside 5 %");
        assert_eq!(e[1].limit, Limit::Velocity);
        assert!((e[1].factor - 0.43 / 0.34).abs() < 1e-15);
        assert!(e[1].beyond_abort_band, "1.26× is beyond 1.25×");
        assert_eq!(
            e[1].to_string(),
            "the table's velocity reached 0.430 m/s, 1.265× the rig's limit of 0.34 m/s — \
             beyond the safety supervisor's abort band: sismo rt would abort this run"
        );
    }
}
