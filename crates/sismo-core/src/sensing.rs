//! The sensing path: what the accelerometer reads of the platform's acceleration.
//!
//! A feedforward identified from the measured acceleration learns the sensor, not
//! the platform. Two known elements sit between them on a typical table:
//!
//! * the **anti-alias filter** in front of the ADC, a second-order Butterworth at
//!   `fc` (`ωc²/(s² + √2·ωc·s + ωc²)`, about 0.64 ms of lag at 350 Hz);
//! * with the accelerometer on the **drive rod** (as in the founding paper), the
//!   joint between rod and platform: the platform of mass `m` hangs on the joint's
//!   spring `k` and damper `c`, so
//!   `a_rod/a_platform = (m·s² + c·s + k)/(c·s + k) ≈ 1 − (f/f_j)²`,
//!   `f_j = √(k/m)/2π` (137 Hz on the default rig).
//!
//! `S(f) = a_measured/a_platform` is their product. Fed `S·r` instead of `r`, a
//! feedforward that makes the sensor follow its input makes the platform follow `r`
//! ([`SensingPath::sensor_target`]). Both elements come from the rig file (its
//! declared conditioning and geometry); the joint is linear here (the preload
//! spring), which is what the joint is inside its free play.

use crate::C64;
use crate::plant::{AccelLocation, RigParams};

/// The joint between drive rod and platform, as the rig file declares it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointShape {
    /// Stiffness inside the free play (preload springs), N/m.
    pub stiffness_n_per_m: f64,
    /// Damping, N·s/m.
    pub damping_n_s_per_m: f64,
    /// Mass carried by the joint (platform and payload), kg.
    pub platform_kg: f64,
}

/// The known path from the platform's acceleration to the measured one.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensingPath {
    /// Corner of the second-order Butterworth anti-alias filter, Hz (`None`: none).
    pub anti_alias_hz: Option<f64>,
    /// The joint, when the accelerometer is on the rod (`None`: on the platform).
    pub joint: Option<JointShape>,
}

impl SensingPath {
    /// The path a rig file declares: its anti-alias corner, and its joint when the
    /// accelerometer is on the rod.
    pub fn from_rig(p: &RigParams) -> SensingPath {
        let aa = p.sensors.anti_alias_hz;
        SensingPath {
            anti_alias_hz: (aa.is_finite() && aa > 0.0).then_some(aa),
            joint: match p.sensors.accelerometer {
                AccelLocation::Rod => Some(JointShape {
                    stiffness_n_per_m: p.joint.preload_stiffness_n_per_m,
                    damping_n_s_per_m: p.joint.damping_n_s_per_m,
                    platform_kg: p.table_mass(),
                }),
                AccelLocation::Table => None,
            },
        }
    }

    /// The path's factors at `f` Hz: the anti-alias filter's and the joint's (1 for
    /// a factor the rig does not have).
    fn factors(&self, f: f64) -> [C64; 2] {
        let s = C64::new(0.0, 2.0 * std::f64::consts::PI * f);
        let one = C64::new(1.0, 0.0);
        let filter = self.anti_alias_hz.map_or(one, |fc| {
            let wc = 2.0 * std::f64::consts::PI * fc;
            wc * wc / (s * s + s * (std::f64::consts::SQRT_2 * wc) + wc * wc)
        });
        let joint = self.joint.map_or(one, |j| {
            let num = s * s * j.platform_kg + s * j.damping_n_s_per_m + j.stiffness_n_per_m;
            let den = s * j.damping_n_s_per_m + j.stiffness_n_per_m;
            if den.norm() > 0.0 { num / den } else { one }
        });
        [filter, joint]
    }

    /// `a_measured/a_platform` at `f` Hz.
    pub fn response(&self, f: f64) -> C64 {
        let [filter, joint] = self.factors(f);
        filter * joint
    }

    /// Checks the numbers (positive corner, positive joint stiffness and mass,
    /// non-negative damping).
    pub fn validate(&self) -> crate::Result<()> {
        if let Some(fc) = self.anti_alias_hz
            && !(fc.is_finite() && fc > 0.0)
        {
            return Err(crate::Error::invalid(
                "sensing.anti_alias_hz",
                format!("must be positive, got {fc}"),
            ));
        }
        if let Some(j) = self.joint {
            // From a rig file the stiffness is the preload's inside the free play:
            // its message names the key a lab can change, and the way round it.
            let stiffness_hint = "; it is the joint's stiffness inside its free play (the rig \
                 file's joint.preload_stiffness_n_per_m): without it an accelerometer on the \
                 rod has no small-signal path to the platform. Give the play a preload \
                 stiffness, or put the accelerometer on the platform \
                 (sensors.accelerometer = \"table\")";
            for (n, v, min_excl, hint) in [
                (
                    "sensing.joint.stiffness_n_per_m",
                    j.stiffness_n_per_m,
                    true,
                    stiffness_hint,
                ),
                ("sensing.joint.platform_kg", j.platform_kg, true, ""),
                (
                    "sensing.joint.damping_n_s_per_m",
                    j.damping_n_s_per_m,
                    false,
                    "",
                ),
            ] {
                let ok = v.is_finite() && if min_excl { v > 0.0 } else { v >= 0.0 };
                if !ok {
                    let bound = if min_excl { "above 0" } else { "0 or more" };
                    return Err(crate::Error::invalid(
                        n,
                        format!("must be {bound}, got {v}{hint}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// What the sensor must read for the platform to follow `reference`:
    /// `S·reference`, filtered offline at `fs`.
    pub fn sensor_target(&self, reference: &[f64], fs: f64) -> Vec<f64> {
        crate::filter::apply_response(reference, fs, |f| self.response(f))
    }

    /// `S^share` at `f`: the sensing path raised to a real power, factor by factor
    /// (the anti-alias filter's phase never reaches −π, so its principal power is
    /// continuous; the joint's factor is real and positive below its frequency,
    /// where references have their content). `share` in [0, 1] is a part of the
    /// path; `share − 1` the part left between the sensor's target and the platform.
    pub fn response_share(&self, f: f64, share: f64) -> C64 {
        self.factors(f)
            .iter()
            .map(|h| {
                if h.norm() == 0.0 {
                    C64::new(0.0, 0.0)
                } else {
                    C64::from_polar(h.norm().powf(share), share * h.arg())
                }
            })
            .product()
    }

    /// The frequency below which the sensor tells the platform's acceleration:
    /// 0.7 × the joint's frequency with the accelerometer on the rod (nearer the
    /// joint the rod's reading is mostly the joint's own deflection, and the
    /// path's inverse grows without bound), else 0.45·fs.
    pub fn observable_below_hz(&self, fs: f64) -> f64 {
        let mut cut = 0.45 * fs;
        if let Some(j) = self.joint
            && j.platform_kg > 0.0
        {
            cut = cut.min(
                0.7 * (j.stiffness_n_per_m / j.platform_kg).sqrt() / (2.0 * std::f64::consts::PI),
            );
        }
        cut
    }

    /// The platform's acceleration estimated from the sensor's, `S⁻¹·measured`,
    /// kept below the band where the path's inverse is well conditioned (0.7 × the
    /// joint's frequency with the accelerometer on the rod, and 0.45·fs): what a
    /// table without a platform accelerometer can say about its platform.
    pub fn platform_estimate(&self, measured: &[f64], fs: f64) -> Vec<f64> {
        let cut = self.observable_below_hz(fs);
        crate::filter::apply_response(measured, fs, |f| {
            let h = self.response(f);
            if f <= cut && h.norm() > 0.0 {
                C64::new(1.0, 0.0) / h
            } else {
                C64::new(0.0, 0.0)
            }
        })
    }

    /// What the sensor is made to read when the platform is corrected for `share`
    /// of the sensing path: `S^share·reference` (1: the platform follows the
    /// reference; 0: the sensor does; ½: each is off by about half the path).
    pub fn target_share(&self, reference: &[f64], fs: f64, share: f64) -> Vec<f64> {
        if share == 0.0 {
            return reference.to_vec();
        }
        if share == 1.0 {
            return self.sensor_target(reference, fs);
        }
        crate::filter::apply_response(reference, fs, |f| self.response_share(f, share))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_share_of_the_path_is_its_power_and_two_halves_make_the_whole() {
        let p = SensingPath::from_rig(&RigParams::default());
        for f in [0.5, 5.0, 20.0, 45.0, 100.0] {
            let whole = p.response(f);
            let half = p.response_share(f, 0.5);
            assert!(
                (half * half - whole).norm() < 1e-12 * whole.norm(),
                "{f} Hz"
            );
            assert!((p.response_share(f, 1.0) - whole).norm() < 1e-12, "{f} Hz");
            assert!((p.response_share(f, 0.0) - C64::new(1.0, 0.0)).norm() < 1e-12);
        }
        // Applied to a signal: half then half is the whole.
        let x: Vec<f64> = (0..4000)
            .map(|k| (k as f64 * 0.21).sin() + 0.3 * (k as f64 * 0.05).cos())
            .collect();
        let h = p.target_share(&x, 1000.0, 0.5);
        let hh = p.target_share(&h, 1000.0, 0.5);
        let w = p.target_share(&x, 1000.0, 1.0);
        // (Away from the ends, where each pass cuts its own transient.)
        let e = hh[500..3500]
            .iter()
            .zip(&w[500..3500])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Each pass is cut to the record's length, and the joint's near-zero at
        // 138 Hz gives the half path a long tail, so the two passes keep a little
        // less than the whole one: well under 0.2 % of the signal's peak.
        let peak = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(e < 2e-3 * peak, "{e} of {peak}");
    }

    #[test]
    fn the_default_rig_reads_the_platform_late_and_low() {
        let p = SensingPath::from_rig(&RigParams::default());
        assert_eq!(p.anti_alias_hz, Some(350.0));
        let j = p.joint.unwrap();
        let fj = (j.stiffness_n_per_m / j.platform_kg).sqrt() / (2.0 * std::f64::consts::PI);
        assert!((fj - 138.2).abs() < 0.5, "{fj}");
        // Low frequencies: unit gain, the Butterworth's lag √2/ωc.
        let f = 1.0;
        let h = p.response(f);
        let lag = -h.arg() / (2.0 * std::f64::consts::PI * f);
        let want = std::f64::consts::SQRT_2 / (2.0 * std::f64::consts::PI * 350.0);
        assert!((lag - want).abs() < 0.02 * want, "{lag} vs {want}");
        assert!((h.norm() - 1.0).abs() < 1e-4);
        // At 45 Hz the rod reads 1 − (45/f_j)² of the platform (the filter's gain
        // is 1 − 3e-4 there).
        let g = p.response(45.0).norm();
        let want = 1.0 - (45.0 / fj).powi(2);
        assert!((g - want).abs() < 2e-3, "{g} vs {want}");
        // On the platform, only the filter is left.
        let mut rig = RigParams::default();
        rig.sensors.accelerometer = AccelLocation::Table;
        assert_eq!(SensingPath::from_rig(&rig).joint, None);
        assert!(p.validate().is_ok());
        let bad = SensingPath {
            anti_alias_hz: Some(-1.0),
            joint: None,
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn a_joint_without_preload_is_refused_naming_the_rig_key_and_the_way_round() {
        let mut p = RigParams::default();
        p.joint.preload_stiffness_n_per_m = 0.0;
        let e = SensingPath::from_rig(&p)
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("joint.preload_stiffness_n_per_m"), "{e}");
        assert!(e.contains("sensors.accelerometer"), "{e}");
        assert!(e.contains("got 0"), "{e}");
        // With the accelerometer on the platform there is no joint in the path.
        p.sensors.accelerometer = AccelLocation::Table;
        assert!(SensingPath::from_rig(&p).validate().is_ok());
    }

    #[test]
    fn the_sensor_target_is_the_sensed_reference() {
        // Through the path, a 20 Hz sine comes out with the path's gain and phase.
        let fs = 1000.0;
        let p = SensingPath::from_rig(&RigParams::default());
        let w = 2.0 * std::f64::consts::PI * 20.0;
        let r: Vec<f64> = (0..4000).map(|k| (w * k as f64 / fs).sin()).collect();
        let t = p.sensor_target(&r, fs);
        let h = p.response(20.0);
        for k in 1000..3000 {
            let want = h.norm() * (w * k as f64 / fs + h.arg()).sin();
            assert!((t[k] - want).abs() < 1e-3, "{k}: {} vs {want}", t[k]);
        }
    }
}
