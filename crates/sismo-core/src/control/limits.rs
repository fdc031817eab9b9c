//! The limits preview: what a reference asks of the table, before anything moves.

use super::Gsig;
use crate::{Error, Result};

/// A limit of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    /// Stroke (displacement).
    Stroke,
    /// Velocity.
    Velocity,
    /// Acceleration.
    Acceleration,
    /// No limit binds (every limit infinite).
    None,
}

impl Limit {
    /// The word reports use.
    pub fn name(&self) -> &'static str {
        match self {
            Limit::Stroke => "stroke",
            Limit::Velocity => "velocity",
            Limit::Acceleration => "acceleration",
            Limit::None => "none",
        }
    }
}

impl Limit {
    /// The SI unit of the limited quantity.
    pub fn unit(&self) -> &'static str {
        match self {
            Limit::Stroke => "m",
            Limit::Velocity => "m/s",
            Limit::Acceleration => "m/s²",
            Limit::None => "",
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Peak displacement, velocity and acceleration a reference needs through the
/// TVC reference generator, against the rig's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitsPreview {
    /// Peak |x_r|, m.
    pub peak_disp_m: f64,
    /// Peak |v_r|, m/s.
    pub peak_vel_m_s: f64,
    /// Peak |a_ref|, m/s².
    pub peak_accel_m_s2: f64,
    /// Largest factor the reference may be scaled by and still fit (≥ 1: fits).
    pub scale_to_fit: f64,
    /// Which limit binds.
    pub binding: Limit,
}

impl LimitsPreview {
    /// True if every peak is inside its limit.
    pub fn fits(&self) -> bool {
        self.scale_to_fit >= 1.0 - 1e-9
    }
}

/// Runs the reference through the generator `gsig` (the same discretisation as the
/// controller) and compares the peaks with the limits.
pub fn preview_limits(
    a_ref: &[f64],
    fs: f64,
    gsig: Gsig,
    stroke_m: f64,
    velocity_m_s: f64,
    accel_m_s2: f64,
) -> Result<LimitsPreview> {
    crate::error::ensure_finite("reference", a_ref)?;
    use super::{Tvc, TvcConfig, TvcGains};
    let mut t = Tvc::new(TvcConfig {
        gains: TvcGains::displacement_loop(1.0),
        gsig,
        velocity_crossover_hz: (fs / 100.0).min(5.0),
        fs,
    })?;
    let (mut px, mut pv, mut pa) = (0.0f64, 0.0f64, 0.0f64);
    for &a in a_ref {
        let o = t.step(a, 0.0, 0.0);
        px = px.max(o.x_ref.abs());
        pv = pv.max(o.v_ref.abs());
        pa = pa.max(a.abs());
    }
    if pa == 0.0 {
        return Err(Error::invalid("reference", "is identically zero"));
    }
    let ratios = [
        (stroke_m / px, Limit::Stroke),
        (velocity_m_s / pv, Limit::Velocity),
        (accel_m_s2 / pa, Limit::Acceleration),
    ];
    let (scale_to_fit, binding) = ratios
        .iter()
        .copied()
        .filter(|(r, _)| r.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::INFINITY, Limit::None));
    Ok(LimitsPreview {
        peak_disp_m: px,
        peak_vel_m_s: pv,
        peak_accel_m_s2: pa,
        scale_to_fit,
        binding,
    })
}
