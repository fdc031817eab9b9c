//! Rig parameters (the twin's configuration), SI units throughout.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Masses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassParams {
    /// Moving platform, kg.
    pub platform_kg: f64,
    /// Rigid payload bolted to the platform, kg.
    pub payload_kg: f64,
    /// Piston and drive rod up to the spherical joint, kg.
    pub rod_kg: f64,
}

/// Double-rod cylinder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderParams {
    /// Bore diameter, m.
    pub bore_m: f64,
    /// Rod diameter, m (both sides).
    pub rod_m: f64,
    /// Travel from mid-stroke to either end stop, m.
    pub half_stroke_m: f64,
    /// Dead volume per chamber (hoses, manifold), m³.
    pub dead_volume_m3: f64,
}

/// Oil and supply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydraulicParams {
    /// Supply pressure, Pa.
    pub supply_pa: f64,
    /// Return (tank) pressure, Pa.
    pub tank_pa: f64,
    /// Effective bulk modulus (oil, hoses, air), Pa.
    pub bulk_modulus_pa: f64,
    /// Cross-piston leakage, m³/(s·Pa).
    pub internal_leakage_m3_per_s_pa: f64,
    /// Leakage of each chamber to the outside, m³/(s·Pa).
    pub external_leakage_m3_per_s_pa: f64,
    /// Relief setting: no chamber pressure rises above it, Pa.
    pub relief_pa: f64,
    /// Lowest chamber pressure (vapour), Pa.
    pub min_pa: f64,
}

/// Servo valve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Rated flow at the rated drop and full opening, m³/s.
    pub rated_flow_m3_per_s: f64,
    /// Rated valve drop (both lands), Pa.
    pub rated_drop_pa: f64,
    /// Rated current, A (the normalised command ±1 is ± this).
    pub rated_current_a: f64,
    /// Spool natural frequency, Hz.
    pub natural_freq_hz: f64,
    /// Spool damping ratio.
    pub damping: f64,
    /// Land underlap as a fraction of full opening.
    pub underlap: f64,
    /// Dead zone of the command as a fraction of rated (overlap, torque-motor dead band).
    pub dead_zone: f64,
    /// Mechanical spool stop as a fraction of full opening (≥ 1).
    pub spool_stop: f64,
    /// Pressure drop below which a land's flow turns laminar (regularisation), Pa.
    pub laminar_drop_pa: f64,
}

/// Friction of seals and guides (Stribeck + Coulomb + viscous), lumped on the
/// platform: with the light rod it would be a numerically stiff damper
/// (F_s/(v_ε·m_rod) far beyond what RK4 at 1e-4 s integrates).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    /// Coulomb level, N.
    pub coulomb_n: f64,
    /// Static (breakaway) level, N.
    pub static_n: f64,
    /// Stribeck velocity, m/s.
    pub stribeck_velocity_m_per_s: f64,
    /// Viscous coefficient, N·s/m.
    pub viscous_n_s_per_m: f64,
    /// Smoothing velocity of the sign function, m/s.
    pub smoothing_velocity_m_per_s: f64,
}

/// The spherical joint between drive rod and platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointParams {
    /// Contact stiffness once the play is taken up, N/m.
    pub stiffness_n_per_m: f64,
    /// Total free play, m.
    pub clearance_m: f64,
    /// Stiffness inside the play (preload springs), N/m.
    pub preload_stiffness_n_per_m: f64,
    /// Damping, N·s/m.
    pub damping_n_s_per_m: f64,
}

/// End stops at ± half stroke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndStopParams {
    /// Stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping while penetrating, N·s/m.
    pub damping_n_s_per_m: f64,
}

/// Optional single-degree-of-freedom specimen on the platform (mass 0: none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecimenParams {
    /// Modal mass, kg (0 disables the specimen).
    pub mass_kg: f64,
    /// Fixed-base natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
}

/// Where the accelerometer is mounted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AccelLocation {
    /// On the drive rod, as in the founding paper.
    Rod,
    /// On the platform.
    Table,
}

/// Sensors and converters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Accelerometer location.
    pub accelerometer: AccelLocation,
    /// Accelerometer noise, RMS over the sampled band, m/s².
    pub accel_noise_rms_m_s2: f64,
    /// Accelerometer and ADC full scale, ± m/s².
    pub accel_range_m_s2: f64,
    /// Displacement sensor noise, RMS, m.
    pub disp_noise_rms_m: f64,
    /// Displacement full scale, ± m.
    pub disp_range_m: f64,
    /// Displacement sensor latency (its measuring cycle), samples.
    pub disp_latency_samples: usize,
    /// ADC resolution, bits.
    pub adc_bits: u32,
    /// DAC resolution on the valve command, bits.
    pub dac_bits: u32,
    /// Second-order (Butterworth) anti-alias corner on both channels, Hz.
    pub anti_alias_hz: f64,
}

/// Software limits of the rig (the spec envelope), checked before a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitParams {
    /// Stroke, ± m.
    pub stroke_m: f64,
    /// Velocity, ± m/s.
    pub velocity_m_per_s: f64,
    /// Acceleration, ± m/s².
    pub accel_m_s2: f64,
}

/// Sampling and integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationParams {
    /// Controller sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Integration sub-steps per control period (3 at 1 kHz gives h = 3.33e-4 s; the
    /// twin's step is exponential RK4 (ETD4RK) with the joint mode and the
    /// accelerometer's anti-alias filter carried exactly, taken in halves where
    /// the platform's friction reverses).
    pub substeps: usize,
    /// Samples between reading the sensors and applying the command (0 or 1).
    pub computation_delay_samples: usize,
}

/// Every parameter of a rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigParams {
    /// Masses.
    pub mass: MassParams,
    /// Cylinder.
    pub cylinder: CylinderParams,
    /// Oil and supply.
    pub hydraulics: HydraulicParams,
    /// Servo valve.
    pub valve: ValveParams,
    /// Friction.
    pub friction: FrictionParams,
    /// Spherical joint.
    pub joint: JointParams,
    /// End stops.
    pub end_stops: EndStopParams,
    /// Specimen.
    pub specimen: SpecimenParams,
    /// Sensors and converters.
    pub sensors: SensorParams,
    /// Software limits.
    pub limits: LimitParams,
    /// Sampling and integration.
    pub simulation: SimulationParams,
}

impl Default for RigParams {
    /// The founding paper's table (DESIGN.md, research memo §6.3).
    fn default() -> Self {
        let g = 9.80665;
        RigParams {
            mass: MassParams {
                platform_kg: 380.0,
                payload_kg: 150.0,
                rod_kg: 10.0,
            },
            cylinder: CylinderParams {
                bore_m: 0.070,
                rod_m: 0.050,
                half_stroke_m: 0.100,
                dead_volume_m3: 43.7e-6,
            },
            hydraulics: HydraulicParams {
                supply_pa: 21e6,
                tank_pa: 0.0,
                bulk_modulus_pa: 700e6,
                internal_leakage_m3_per_s_pa: 3e-12,
                external_leakage_m3_per_s_pa: 1e-14,
                relief_pa: 23e6,
                min_pa: 0.0,
            },
            valve: ValveParams {
                rated_flow_m3_per_s: 38e-3 / 60.0,
                rated_drop_pa: 7e6,
                rated_current_a: 0.040,
                natural_freq_hz: 120.0,
                damping: 0.7,
                underlap: 0.003,
                dead_zone: 0.002,
                spool_stop: 1.05,
                laminar_drop_pa: 2e5,
            },
            friction: FrictionParams {
                coulomb_n: 150.0,
                static_n: 200.0,
                stribeck_velocity_m_per_s: 0.005,
                viscous_n_s_per_m: 2000.0,
                smoothing_velocity_m_per_s: 2e-4,
            },
            joint: JointParams {
                stiffness_n_per_m: 1e9,
                clearance_m: 5e-6,
                preload_stiffness_n_per_m: 4e8,
                damping_n_s_per_m: 2e4,
            },
            end_stops: EndStopParams {
                stiffness_n_per_m: 5e8,
                damping_n_s_per_m: 2e5,
            },
            specimen: SpecimenParams {
                mass_kg: 0.0,
                frequency_hz: 5.0,
                damping_ratio: 0.02,
            },
            sensors: SensorParams {
                accelerometer: AccelLocation::Rod,
                accel_noise_rms_m_s2: 0.002 * g,
                accel_range_m_s2: 49.03325, // 5 g
                disp_noise_rms_m: 1e-6,
                disp_range_m: 0.100,
                disp_latency_samples: 1,
                adc_bits: 16,
                dac_bits: 12,
                anti_alias_hz: 350.0,
            },
            limits: LimitParams {
                stroke_m: 0.100,
                velocity_m_per_s: 0.34,
                accel_m_s2: 2.0 * g,
            },
            simulation: SimulationParams {
                sample_rate_hz: 1000.0,
                substeps: 3,
                computation_delay_samples: 1,
            },
        }
    }
}

fn positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            format!("must be a positive number, got {v}"),
        ))
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            format!("must be zero or positive, got {v}"),
        ))
    }
}

impl RigParams {
    /// Piston area (annulus of a double-rod cylinder), m².
    pub fn piston_area(&self) -> f64 {
        std::f64::consts::PI / 4.0 * (self.cylinder.bore_m.powi(2) - self.cylinder.rod_m.powi(2))
    }

    /// Platform + payload, kg.
    pub fn table_mass(&self) -> f64 {
        self.mass.platform_kg + self.mass.payload_kg
    }

    /// Everything the oil column moves rigidly: rod + platform + payload, kg.
    pub fn moving_mass(&self) -> f64 {
        self.table_mass() + self.mass.rod_kg
    }

    /// Per-land orifice coefficient K so that q = K·a·sqrt(Δp): the rating is at
    /// half the rated drop per land.
    pub fn land_coefficient(&self) -> f64 {
        self.valve.rated_flow_m3_per_s / (self.valve.rated_drop_pa / 2.0).sqrt()
    }

    /// Chamber volume at mid-stroke (swept half plus dead volume), m³.
    pub fn mid_volume(&self) -> f64 {
        self.cylinder.dead_volume_m3 + self.piston_area() * self.cylinder.half_stroke_m
    }

    /// Checks every value; errors name the key as written in the rig file.
    pub fn validate(&self) -> Result<()> {
        let mut errs: Vec<Error> = Vec::new();
        errs.extend(positive("mass.platform_kg", self.mass.platform_kg).err());
        errs.extend(non_negative("mass.payload_kg", self.mass.payload_kg).err());
        errs.extend(positive("mass.rod_kg", self.mass.rod_kg).err());
        errs.extend(positive("cylinder.bore_m", self.cylinder.bore_m).err());
        errs.extend(positive("cylinder.rod_m", self.cylinder.rod_m).err());
        if self.cylinder.rod_m >= self.cylinder.bore_m {
            errs.push(Error::invalid(
                "cylinder.rod_m",
                format!(
                    "the rod ({} m) must be thinner than the bore ({} m)",
                    self.cylinder.rod_m, self.cylinder.bore_m
                ),
            ));
        }
        errs.extend(positive("cylinder.half_stroke_m", self.cylinder.half_stroke_m).err());
        errs.extend(positive("cylinder.dead_volume_m3", self.cylinder.dead_volume_m3).err());
        errs.extend(positive("hydraulics.supply_pa", self.hydraulics.supply_pa).err());
        errs.extend(non_negative("hydraulics.tank_pa", self.hydraulics.tank_pa).err());
        if self.hydraulics.tank_pa >= self.hydraulics.supply_pa {
            errs.push(Error::invalid(
                "hydraulics.tank_pa",
                "must be below the supply pressure",
            ));
        }
        errs.extend(
            positive(
                "hydraulics.bulk_modulus_pa",
                self.hydraulics.bulk_modulus_pa,
            )
            .err(),
        );
        errs.extend(
            non_negative(
                "hydraulics.internal_leakage_m3_per_s_pa",
                self.hydraulics.internal_leakage_m3_per_s_pa,
            )
            .err(),
        );
        errs.extend(
            non_negative(
                "hydraulics.external_leakage_m3_per_s_pa",
                self.hydraulics.external_leakage_m3_per_s_pa,
            )
            .err(),
        );
        errs.extend(non_negative("hydraulics.min_pa", self.hydraulics.min_pa).err());
        if self.hydraulics.relief_pa.is_nan()
            || self.hydraulics.relief_pa <= self.hydraulics.supply_pa
        {
            errs.push(Error::invalid(
                "hydraulics.relief_pa",
                format!(
                    "must be above the supply pressure ({} Pa), got {}",
                    self.hydraulics.supply_pa, self.hydraulics.relief_pa
                ),
            ));
        }
        errs.extend(positive("valve.rated_flow_m3_per_s", self.valve.rated_flow_m3_per_s).err());
        errs.extend(positive("valve.rated_drop_pa", self.valve.rated_drop_pa).err());
        errs.extend(positive("valve.rated_current_a", self.valve.rated_current_a).err());
        errs.extend(positive("valve.natural_freq_hz", self.valve.natural_freq_hz).err());
        errs.extend(positive("valve.damping", self.valve.damping).err());
        errs.extend(non_negative("valve.underlap", self.valve.underlap).err());
        if !(0.0..0.5).contains(&self.valve.dead_zone) {
            errs.push(Error::invalid(
                "valve.dead_zone",
                format!(
                    "must lie in [0, 0.5) of rated command, got {}",
                    self.valve.dead_zone
                ),
            ));
        }
        if self.valve.spool_stop.is_nan()
            || self.valve.spool_stop < 1.0
            || self.valve.spool_stop.is_infinite()
        {
            errs.push(Error::invalid(
                "valve.spool_stop",
                "must be at least 1 (full opening)",
            ));
        }
        errs.extend(positive("valve.laminar_drop_pa", self.valve.laminar_drop_pa).err());
        errs.extend(non_negative("friction.coulomb_n", self.friction.coulomb_n).err());
        errs.extend(non_negative("friction.static_n", self.friction.static_n).err());
        errs.extend(
            positive(
                "friction.stribeck_velocity_m_per_s",
                self.friction.stribeck_velocity_m_per_s,
            )
            .err(),
        );
        errs.extend(
            non_negative(
                "friction.viscous_n_s_per_m",
                self.friction.viscous_n_s_per_m,
            )
            .err(),
        );
        errs.extend(
            positive(
                "friction.smoothing_velocity_m_per_s",
                self.friction.smoothing_velocity_m_per_s,
            )
            .err(),
        );
        errs.extend(positive("joint.stiffness_n_per_m", self.joint.stiffness_n_per_m).err());
        errs.extend(non_negative("joint.clearance_m", self.joint.clearance_m).err());
        errs.extend(
            non_negative(
                "joint.preload_stiffness_n_per_m",
                self.joint.preload_stiffness_n_per_m,
            )
            .err(),
        );
        errs.extend(non_negative("joint.damping_n_s_per_m", self.joint.damping_n_s_per_m).err());
        errs.extend(
            positive(
                "end_stops.stiffness_n_per_m",
                self.end_stops.stiffness_n_per_m,
            )
            .err(),
        );
        errs.extend(
            non_negative(
                "end_stops.damping_n_s_per_m",
                self.end_stops.damping_n_s_per_m,
            )
            .err(),
        );
        errs.extend(non_negative("specimen.mass_kg", self.specimen.mass_kg).err());
        if self.specimen.mass_kg > 0.0 {
            errs.extend(positive("specimen.frequency_hz", self.specimen.frequency_hz).err());
            errs.extend(non_negative("specimen.damping_ratio", self.specimen.damping_ratio).err());
        }
        errs.extend(
            non_negative(
                "sensors.accel_noise_rms_m_s2",
                self.sensors.accel_noise_rms_m_s2,
            )
            .err(),
        );
        errs.extend(positive("sensors.accel_range_m_s2", self.sensors.accel_range_m_s2).err());
        errs.extend(non_negative("sensors.disp_noise_rms_m", self.sensors.disp_noise_rms_m).err());
        errs.extend(positive("sensors.disp_range_m", self.sensors.disp_range_m).err());
        for (name, bits) in [
            ("sensors.adc_bits", self.sensors.adc_bits),
            ("sensors.dac_bits", self.sensors.dac_bits),
        ] {
            if !(4..=32).contains(&bits) {
                errs.push(Error::invalid(
                    name,
                    format!("must lie in 4..=32, got {bits}"),
                ));
            }
        }
        if self.sensors.disp_latency_samples > 10 {
            errs.push(Error::invalid(
                "sensors.disp_latency_samples",
                "above 10 samples is not a displacement sensor",
            ));
        }
        errs.extend(positive("simulation.sample_rate_hz", self.simulation.sample_rate_hz).err());
        let fs = self.simulation.sample_rate_hz;
        if !(100.0..=100_000.0).contains(&fs) {
            errs.push(Error::invalid(
                "simulation.sample_rate_hz",
                format!("must lie in [100, 100000] Hz (a controller's rate), got {fs}"),
            ));
        }
        errs.extend(positive("sensors.anti_alias_hz", self.sensors.anti_alias_hz).err());
        if self.sensors.anti_alias_hz >= fs / 2.0 {
            errs.push(Error::invalid(
                "sensors.anti_alias_hz",
                format!("must lie below the Nyquist frequency {} Hz", fs / 2.0),
            ));
        }
        if !(1..=1000).contains(&self.simulation.substeps) {
            errs.push(Error::invalid(
                "simulation.substeps",
                format!("must lie in 1..=1000, got {}", self.simulation.substeps),
            ));
        }
        if self.simulation.computation_delay_samples > 1 {
            errs.push(Error::invalid(
                "simulation.computation_delay_samples",
                "must be 0 (command applied at once) or 1 (applied at the next sample)",
            ));
        }
        // Stiffness the fixed step must integrate outside the joint mode, which the
        // exponential step carries exactly: what remains sees classical RK4
        // (real-axis limit |λh| < 2.78, imaginary-axis limit 2.83). Refuse
        // parameters that would silently give numerical garbage.
        let h = 1.0 / (fs * self.simulation.substeps as f64);
        let friction_rate = self.friction.static_n.max(self.friction.coulomb_n)
            / (self.friction.smoothing_velocity_m_per_s * self.table_mass());
        if friction_rate * h > 2.5 {
            errs.push(Error::invalid(
                "friction.smoothing_velocity_m_per_s",
                format!(
                    "the smoothed friction acts as a damper of rate {friction_rate:.3e} 1/s, too stiff for \
                     the integration step {h:.2e} s; raise the smoothing velocity above {:.2e} m/s or the substeps",
                    self.friction.static_n.max(self.friction.coulomb_n) * h
                        / (2.5 * self.table_mass())
                ),
            ));
        }
        let mu = self.mass.rod_kg * self.table_mass() / (self.mass.rod_kg + self.table_mass());
        let joint_w = (self.joint.stiffness_n_per_m / mu).sqrt();
        // The exponential step carries the joint mode exactly, but what drives it
        // is taken as a cubic over the step, and that stops being accurate as the
        // mode turns further per step: at 3 sub-steps the fine-step test holds at
        // 4.76 rad per step (a 2e9 N/m joint: 6.8e-5 on the platform, 1.0e-4
        // measured, 7.4 times less at twice the sub-steps) and at 5.32 (2.5e9);
        // at 5.83 (3e9) the error no longer falls with the step (1.5e-4, then
        // 1.1e-4 at 6), and at 6.73 (4e9) it is 1.2e-3. (From 3e9 N/m on, runs at
        // 4 sub-steps and finer disagree as well: the bound is kept with margin.)
        // The default rig turns 3.36 (at its 3 sub-steps).
        if joint_w * h > 5.0 {
            errs.push(Error::invalid(
                "joint.stiffness_n_per_m",
                format!(
                    "the rod-platform mode at {:.0} Hz is too fast for the integration step {h:.2e} s; \
                     lower the joint stiffness, raise mass.rod_kg or raise simulation.substeps",
                    joint_w / (2.0 * std::f64::consts::PI)
                ),
            ));
        }
        let es_w = (self.end_stops.stiffness_n_per_m / self.mass.rod_kg).sqrt();
        if es_w * h > 2.5 {
            errs.push(Error::invalid(
                "end_stops.stiffness_n_per_m",
                format!("too stiff for the integration step {h:.2e} s; raise simulation.substeps"),
            ));
        }
        errs.extend(positive("limits.stroke_m", self.limits.stroke_m).err());
        errs.extend(positive("limits.velocity_m_per_s", self.limits.velocity_m_per_s).err());
        errs.extend(positive("limits.accel_m_s2", self.limits.accel_m_s2).err());
        if self.limits.stroke_m > self.cylinder.half_stroke_m {
            errs.push(Error::invalid(
                "limits.stroke_m",
                format!(
                    "the software stroke limit ({} m) exceeds the cylinder's half stroke ({} m)",
                    self.limits.stroke_m, self.cylinder.half_stroke_m
                ),
            ));
        }
        // Physical ranges beyond "positive": values no table has would make the
        // integrator or the linearisation run away.
        for (name, v, max) in [
            ("mass.platform_kg", self.mass.platform_kg, 1e6),
            ("mass.payload_kg", self.mass.payload_kg, 1e6),
            ("mass.rod_kg", self.mass.rod_kg, 1e5),
            ("hydraulics.supply_pa", self.hydraulics.supply_pa, 1e9),
            (
                "hydraulics.bulk_modulus_pa",
                self.hydraulics.bulk_modulus_pa,
                1e11,
            ),
            ("valve.damping", self.valve.damping, 10.0),
            ("valve.natural_freq_hz", self.valve.natural_freq_hz, 1e5),
            ("valve.underlap", self.valve.underlap, 0.5),
            (
                "friction.viscous_n_s_per_m",
                self.friction.viscous_n_s_per_m,
                1e8,
            ),
            ("friction.static_n", self.friction.static_n, 1e7),
            (
                "joint.stiffness_n_per_m",
                self.joint.stiffness_n_per_m,
                1e13,
            ),
            (
                "joint.preload_stiffness_n_per_m",
                self.joint.preload_stiffness_n_per_m,
                1e13,
            ),
            ("joint.damping_n_s_per_m", self.joint.damping_n_s_per_m, 1e9),
            (
                "end_stops.stiffness_n_per_m",
                self.end_stops.stiffness_n_per_m,
                1e13,
            ),
            ("specimen.mass_kg", self.specimen.mass_kg, 1e6),
            (
                "sensors.accel_range_m_s2",
                self.sensors.accel_range_m_s2,
                1e5,
            ),
            ("sensors.disp_range_m", self.sensors.disp_range_m, 10.0),
            (
                "limits.velocity_m_per_s",
                self.limits.velocity_m_per_s,
                10.0,
            ),
            ("limits.accel_m_s2", self.limits.accel_m_s2, 1e3),
        ] {
            if v > max {
                errs.push(Error::invalid(
                    name,
                    format!("{v} is beyond the {max:e} no table has"),
                ));
            }
        }
        if !self.hydraulics.relief_pa.is_finite() {
            errs.push(Error::invalid(
                "hydraulics.relief_pa",
                format!(
                    "must be a finite pressure, got {}",
                    self.hydraulics.relief_pa
                ),
            ));
        }
        if self.hydraulics.min_pa > self.hydraulics.tank_pa {
            errs.push(Error::invalid(
                "hydraulics.min_pa",
                format!(
                    "the lowest chamber pressure ({} Pa) must not exceed the tank pressure ({} Pa)",
                    self.hydraulics.min_pa, self.hydraulics.tank_pa
                ),
            ));
        }
        // The sensors must cover what the limits allow, or a run inside the limits
        // would clip its own measurement.
        if self.sensors.accel_range_m_s2 < self.limits.accel_m_s2 {
            errs.push(Error::invalid(
                "sensors.accel_range_m_s2",
                format!(
                    "the accelerometer's range ({} m/s²) is below the acceleration limit ({} m/s²)",
                    self.sensors.accel_range_m_s2, self.limits.accel_m_s2
                ),
            ));
        }
        if self.sensors.disp_range_m < self.limits.stroke_m {
            errs.push(Error::invalid(
                "sensors.disp_range_m",
                format!(
                    "the displacement sensor's range ({} m) is below the stroke limit ({} m)",
                    self.sensors.disp_range_m, self.limits.stroke_m
                ),
            ));
        }
        // The limits within what the hydraulics can do: the no-load velocity of the
        // valve fully open, and the acceleration of the whole supply pressure across
        // the piston on the moving mass.
        let area = self.piston_area();
        let drop = self.hydraulics.supply_pa - self.hydraulics.tank_pa;
        if area > 0.0 && drop > 0.0 && self.valve.rated_drop_pa > 0.0 && self.moving_mass() > 0.0 {
            let v_max =
                self.valve.rated_flow_m3_per_s * (drop / self.valve.rated_drop_pa).sqrt() / area;
            if self.limits.velocity_m_per_s > v_max {
                errs.push(Error::invalid(
                    "limits.velocity_m_per_s",
                    format!(
                        "{} m/s is beyond the {v_max:.3} m/s the valve can drive (rated flow fully open, no load)",
                        self.limits.velocity_m_per_s
                    ),
                ));
            }
            let a_max = area * drop / self.moving_mass();
            if self.limits.accel_m_s2 > a_max {
                errs.push(Error::invalid(
                    "limits.accel_m_s2",
                    format!(
                        "{} m/s² is beyond the {a_max:.1} m/s² the supply pressure can give the moving mass",
                        self.limits.accel_m_s2
                    ),
                ));
            }
        }
        // Every problem at once, so one edit fixes the file.
        match errs.len() {
            0 => Ok(()),
            1 => Err(errs.remove(0)),
            n => Err(Error::invalid(
                "rig",
                format!(
                    "{n} problems: {}",
                    errs.iter()
                        .map(|e| e.to_string())
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            )),
        }
    }
}
