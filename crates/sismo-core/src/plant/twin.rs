//! The nonlinear twin: valve, four-land orifices, chambers, rod, joint, platform,
//! specimen, sensors and converters, integrated by fixed-step RK4.
//!
//! State (SI): rod position and velocity, platform position and velocity, chamber
//! pressures A and B, spool position and velocity (normalised, 1 = full opening),
//! specimen position and velocity. Positive x extends chamber A.
//!
//! Timing contract of [`Twin::step`]: the call integrates one control period with
//! the command held by the DAC, samples the sensors at the end of the period, then
//! latches the new command. With `computation_delay_samples = 1` (default) a
//! command computed from the samples of tick k is applied from tick k+1 on; with 0
//! it is applied during the period that follows the call.

use super::rig::{AccelLocation, RigParams};
use crate::Result;
use crate::noise::Gaussian;

const XR: usize = 0;
const VR: usize = 1;
const XT: usize = 2;
const VT: usize = 3;
const PA: usize = 4;
const PB: usize = 5;
const XV: usize = 6;
const VV: usize = 7;
const XS: usize = 8;
const VS: usize = 9;
/// Number of states.
pub const NSTATE: usize = 10;

/// The full internal state (for recording and linearisation).
pub type TwinState = [f64; NSTATE];

/// Coefficients derived once from the rig parameters.
#[derive(Debug, Clone)]
pub(crate) struct Coeffs {
    pub ap: f64,
    pub inv_m_rod: f64,
    pub inv_m_table: f64,
    pub m_spec: f64,
    pub k_spec: f64,
    pub c_spec: f64,
    pub beta: f64,
    pub vdead: f64,
    pub half_stroke: f64,
    pub ps: f64,
    pub pt: f64,
    pub kland: f64,
    pub dp_lam: f64,
    pub sqrt_dp_lam: f64,
    pub cin: f64,
    pub cex: f64,
    pub pmin: f64,
    pub pmax: f64,
    pub wv2: f64,
    pub two_zv_wv: f64,
    pub u0: f64,
    pub dead_zone: f64,
    pub spool_stop: f64,
    pub fc: f64,
    pub fs_minus_fc: f64,
    pub inv_vs: f64,
    pub inv_veps: f64,
    pub bv: f64,
    pub kj: f64,
    pub kpre: f64,
    pub half_gap: f64,
    pub cj: f64,
    pub kes: f64,
    pub ces: f64,
}

impl Coeffs {
    pub(crate) fn new(p: &RigParams) -> Self {
        let wv = 2.0 * std::f64::consts::PI * p.valve.natural_freq_hz;
        let (m_spec, k_spec, c_spec) = if p.specimen.mass_kg > 0.0 {
            let w = 2.0 * std::f64::consts::PI * p.specimen.frequency_hz;
            let m = p.specimen.mass_kg;
            (m, m * w * w, 2.0 * p.specimen.damping_ratio * m * w)
        } else {
            (0.0, 0.0, 0.0)
        };
        Coeffs {
            ap: p.piston_area(),
            inv_m_rod: 1.0 / p.mass.rod_kg,
            inv_m_table: 1.0 / p.table_mass(),
            m_spec,
            k_spec,
            c_spec,
            beta: p.hydraulics.bulk_modulus_pa,
            vdead: p.cylinder.dead_volume_m3,
            half_stroke: p.cylinder.half_stroke_m,
            ps: p.hydraulics.supply_pa,
            pt: p.hydraulics.tank_pa,
            kland: p.land_coefficient(),
            dp_lam: p.valve.laminar_drop_pa,
            sqrt_dp_lam: p.valve.laminar_drop_pa.sqrt(),
            cin: p.hydraulics.internal_leakage_m3_per_s_pa,
            cex: p.hydraulics.external_leakage_m3_per_s_pa,
            pmin: p.hydraulics.min_pa,
            pmax: p.hydraulics.relief_pa,
            wv2: wv * wv,
            two_zv_wv: 2.0 * p.valve.damping * wv,
            u0: p.valve.underlap,
            dead_zone: p.valve.dead_zone,
            spool_stop: p.valve.spool_stop,
            fc: p.friction.coulomb_n,
            fs_minus_fc: p.friction.static_n - p.friction.coulomb_n,
            inv_vs: 1.0 / p.friction.stribeck_velocity_m_per_s,
            inv_veps: 1.0 / p.friction.smoothing_velocity_m_per_s,
            bv: p.friction.viscous_n_s_per_m,
            kj: p.joint.stiffness_n_per_m,
            kpre: p.joint.preload_stiffness_n_per_m,
            half_gap: 0.5 * p.joint.clearance_m,
            cj: p.joint.damping_n_s_per_m,
            kes: p.end_stops.stiffness_n_per_m,
            ces: p.end_stops.damping_n_s_per_m,
        }
    }

    /// Flow through one land of opening `a ≥ 0` with drop `dp`: square-root law,
    /// with a C¹ cubic laminar blend below `dp_lam` (no infinite slope at 0).
    #[inline]
    fn orifice(&self, a: f64, dp: f64) -> f64 {
        if a <= 0.0 {
            return 0.0;
        }
        let adp = dp.abs();
        let q = if adp >= self.dp_lam {
            adp.sqrt()
        } else {
            let r = adp / self.dp_lam;
            self.sqrt_dp_lam * (1.5 * r - 0.5 * r * r * r)
        };
        self.kland * a * q.copysign(dp)
    }

    /// Command after the dead zone, rescaled so that ±1 still means full opening.
    #[inline]
    pub(crate) fn dead_zone(&self, u: f64) -> f64 {
        let u = u.clamp(-1.0, 1.0);
        let m = u.abs() - self.dead_zone;
        if m <= 0.0 {
            0.0
        } else {
            (m / (1.0 - self.dead_zone)).copysign(u)
        }
    }

    /// Smoothed Stribeck + Coulomb + viscous friction force opposing `v`.
    ///
    /// Fast paths that change nothing at f64 precision: tanh(x) rounds to ±1 for
    /// |x| > 19.1, and the Stribeck term e^{−s²} is below 4e-18 of the static excess
    /// for s² > 40.
    #[inline]
    fn friction(&self, v: f64) -> f64 {
        let s = v * self.inv_vs;
        let s2 = s * s;
        let level = if s2 > 40.0 {
            self.fc
        } else {
            self.fc + self.fs_minus_fc * (-s2).exp()
        };
        let x = v * self.inv_veps;
        let sign = if x.abs() > 19.5 {
            1.0f64.copysign(x)
        } else {
            // tanh(x) through one exponential.
            let e = (-2.0 * x.abs()).exp();
            ((1.0 - e) / (1.0 + e)).copysign(x)
        };
        level * sign + self.bv * v
    }

    /// Spring force of the joint for a deflection e = x_rod − x_table.
    #[inline]
    fn joint_spring(&self, e: f64) -> f64 {
        let ae = e.abs();
        let f = if ae <= self.half_gap {
            self.kpre * ae
        } else {
            self.kpre * self.half_gap + self.kj * (ae - self.half_gap)
        };
        f.copysign(e)
    }

    #[inline]
    fn end_stop(&self, x: f64, v: f64) -> f64 {
        let l = self.half_stroke;
        if x > l {
            self.kes * (x - l) + if v > 0.0 { self.ces * v } else { 0.0 }
        } else if x < -l {
            self.kes * (x + l) + if v < 0.0 { self.ces * v } else { 0.0 }
        } else {
            0.0
        }
    }

    /// Time derivative of the state with spool command `u` (after the dead zone).
    #[inline(always)]
    pub(crate) fn deriv(&self, s: &TwinState, u: f64) -> TwinState {
        let (xr, vr, xt, vt) = (s[XR], s[VR], s[XT], s[VT]);
        let (pa, pb, xv, vv) = (s[PA], s[PB], s[XV], s[VV]);
        let ap = self.ap;
        // Valve: four lands with underlap.
        let a1 = xv + self.u0;
        let a2 = -xv + self.u0;
        let q_pa = self.orifice(a1, self.ps - pa);
        let q_bt = self.orifice(a1, pb - self.pt);
        let q_pb = self.orifice(a2, self.ps - pb);
        let q_at = self.orifice(a2, pa - self.pt);
        let qa = q_pa - q_at;
        let qb = q_pb - q_bt;
        // Chambers; the volumes never go below a tenth of the dead volume, even on
        // an end stop.
        let vmin = 0.1 * self.vdead;
        let va = (self.vdead + ap * (self.half_stroke + xr)).max(vmin);
        let vb = (self.vdead + ap * (self.half_stroke - xr)).max(vmin);
        let qin = self.cin * (pa - pb);
        // One division for both chambers: β/V_A = β·V_B/(V_A·V_B).
        let k = self.beta / (va * vb);
        let mut dpa = k * vb * (qa - ap * vr - qin - self.cex * pa);
        let mut dpb = k * va * (qb + ap * vr + qin - self.cex * pb);
        if (pa <= self.pmin && dpa < 0.0) || (pa >= self.pmax && dpa > 0.0) {
            dpa = 0.0;
        }
        if (pb <= self.pmin && dpb < 0.0) || (pb >= self.pmax && dpb > 0.0) {
            dpb = 0.0;
        }
        // Mechanics.
        let fj = self.joint_spring(xr - xt) + self.cj * (vr - vt);
        let fr = ap * (pa - pb) - self.end_stop(xr, vr) - fj;
        let (fspec, dvs) = if self.m_spec > 0.0 {
            let f = self.k_spec * (xt - s[XS]) + self.c_spec * (vt - s[VS]);
            (f, f / self.m_spec)
        } else {
            (0.0, 0.0)
        };
        let mut dvv = self.wv2 * (u - xv) - self.two_zv_wv * vv;
        if (xv >= self.spool_stop && dvv > 0.0) || (xv <= -self.spool_stop && dvv < 0.0) {
            dvv = 0.0;
        }
        [
            vr,
            fr * self.inv_m_rod,
            vt,
            (fj - fspec - self.friction(vt)) * self.inv_m_table,
            dpa,
            dpb,
            vv,
            dvv,
            s[VS],
            dvs,
        ]
    }

    /// Keeps pressures and spool inside their physical limits after a step.
    #[inline]
    fn clamp(&self, s: &mut TwinState) {
        s[PA] = s[PA].clamp(self.pmin, self.pmax);
        s[PB] = s[PB].clamp(self.pmin, self.pmax);
        if s[XV] > self.spool_stop {
            s[XV] = self.spool_stop;
            s[VV] = s[VV].min(0.0);
        } else if s[XV] < -self.spool_stop {
            s[XV] = -self.spool_stop;
            s[VV] = s[VV].max(0.0);
        }
    }
}

/// The analog anti-alias filters in front of the ADCs (2nd-order Butterworth at
/// `fc` on the acceleration and on the displacement), integrated with the plant by
/// the same RK4 stages: a filter discretised at the sub-step rate instead made the
/// whole loop converge only at second order in the step.
#[derive(Debug, Clone, Copy)]
struct AntiAlias {
    /// ωc².
    w2: f64,
    /// 2ζωc with ζ = 1/√2.
    two_zw: f64,
    /// Acceleration filter output and its derivative, displacement filter output
    /// and its derivative.
    f: [f64; 4],
}

impl AntiAlias {
    fn new(fc: f64) -> Self {
        let w = 2.0 * std::f64::consts::PI * fc;
        AntiAlias {
            w2: w * w,
            two_zw: std::f64::consts::SQRT_2 * w,
            f: [0.0; 4],
        }
    }

    /// The filters' derivative at filter state `f` with inputs `a` (acceleration)
    /// and `x` (displacement).
    #[inline]
    fn deriv(&self, f: &[f64; 4], a: f64, x: f64) -> [f64; 4] {
        [
            f[1],
            self.w2 * (a - f[0]) - self.two_zw * f[1],
            f[3],
            self.w2 * (x - f[2]) - self.two_zw * f[3],
        ]
    }
}

/// What the controller reads at a tick, plus the truth the twin knows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Measured acceleration (filtered, noisy, quantised), m/s².
    pub accel: f64,
    /// Measured displacement (latency, noise, quantised), m.
    pub disp: f64,
    /// True platform acceleration, m/s².
    pub table_accel: f64,
    /// True rod acceleration, m/s².
    pub rod_accel: f64,
    /// True platform displacement, m.
    pub table_disp: f64,
    /// True platform velocity, m/s.
    pub table_vel: f64,
    /// Chamber pressures, Pa.
    pub pa: f64,
    /// Chamber B pressure, Pa.
    pub pb: f64,
    /// Spool position (1 = full opening).
    pub spool: f64,
    /// Command being applied by the DAC during the period just simulated.
    pub applied_command: f64,
}

/// The digital twin.
#[derive(Debug)]
pub struct Twin {
    c: Coeffs,
    params: RigParams,
    s: TwinState,
    h: f64,
    substeps: usize,
    held: f64,
    delay: usize,
    aa: AntiAlias,
    disp_hist: [f64; 11],
    disp_pos: usize,
    noise: Gaussian,
    acc_lsb: f64,
    disp_lsb: f64,
    dac_lsb: f64,
    /// The derivative at the current state for the command `k_end_u` (the end of
    /// the last sub-step), reused as the next sub-step's first stage.
    k_end: TwinState,
    k_end_u: f64,
    k_end_valid: bool,
    nonfinite: bool,
}

fn quantise(v: f64, lsb: f64, range: f64) -> f64 {
    ((v / lsb).round() * lsb).clamp(-range, range)
}

impl Twin {
    /// A twin at rest at mid-stroke with balanced chamber pressures.
    pub fn new(params: &RigParams, seed: u64) -> Result<Self> {
        params.validate()?;
        let c = Coeffs::new(params);
        let fs = params.simulation.sample_rate_hz;
        let substeps = params.simulation.substeps;
        let rate = fs * substeps as f64;
        let mut s = [0.0; NSTATE];
        // Null equilibrium: both chambers at the pressure where the underlapped
        // lands balance (symmetric valve: half way between supply and tank).
        let p0 = 0.5 * (c.ps + c.pt);
        s[PA] = p0;
        s[PB] = p0;
        let sen = &params.sensors;
        let t = Twin {
            h: 1.0 / rate,
            substeps,
            held: 0.0,
            delay: params.simulation.computation_delay_samples,
            aa: AntiAlias::new(sen.anti_alias_hz),
            disp_hist: [0.0; 11],
            disp_pos: 0,
            noise: Gaussian::new(seed),
            acc_lsb: 2.0 * sen.accel_range_m_s2 / 2f64.powi(sen.adc_bits as i32),
            disp_lsb: 2.0 * sen.disp_range_m / 2f64.powi(sen.adc_bits as i32),
            dac_lsb: 2.0 / 2f64.powi(sen.dac_bits as i32),
            k_end: [0.0; NSTATE],
            k_end_u: 0.0,
            k_end_valid: false,
            nonfinite: false,
            c,
            params: params.clone(),
            s,
        };
        Ok(t)
    }

    /// The parameters.
    pub fn params(&self) -> &RigParams {
        &self.params
    }

    /// The internal state.
    pub fn state(&self) -> &TwinState {
        &self.s
    }

    /// Control period, s.
    pub fn period(&self) -> f64 {
        self.h * self.substeps as f64
    }

    /// True once any state has become non-finite (the twin then holds its state).
    pub fn diverged(&self) -> bool {
        self.nonfinite
    }

    /// The acceleration the accelerometer sees in a derivative `k`.
    #[inline]
    fn sensed_accel(&self, k: &TwinState) -> f64 {
        match self.params.sensors.accelerometer {
            AccelLocation::Rod => k[VR],
            AccelLocation::Table => k[VT],
        }
    }

    /// One RK4 sub-step of the plant and, on the same stages, of the anti-alias
    /// filters fed by it.
    fn rk4(&mut self, u: f64) {
        let h = self.h;
        let s = self.s;
        let f = self.aa.f;
        // The first stage is the derivative at the end of the last sub-step when the
        // command is the same (within a control period), else computed afresh.
        let k1 = if self.k_end_valid && self.k_end_u == u {
            self.k_end
        } else {
            self.c.deriv(&s, u)
        };
        let g1 = self.aa.deriv(&f, self.sensed_accel(&k1), s[XR]);
        let mut t = [0.0; NSTATE];
        let mut ft = [0.0; 4];
        for i in 0..NSTATE {
            t[i] = s[i] + 0.5 * h * k1[i];
        }
        for i in 0..4 {
            ft[i] = f[i] + 0.5 * h * g1[i];
        }
        let k2 = self.c.deriv(&t, u);
        let g2 = self.aa.deriv(&ft, self.sensed_accel(&k2), t[XR]);
        for i in 0..NSTATE {
            t[i] = s[i] + 0.5 * h * k2[i];
        }
        for i in 0..4 {
            ft[i] = f[i] + 0.5 * h * g2[i];
        }
        let k3 = self.c.deriv(&t, u);
        let g3 = self.aa.deriv(&ft, self.sensed_accel(&k3), t[XR]);
        for i in 0..NSTATE {
            t[i] = s[i] + h * k3[i];
        }
        for i in 0..4 {
            ft[i] = f[i] + h * g3[i];
        }
        let k4 = self.c.deriv(&t, u);
        let g4 = self.aa.deriv(&ft, self.sensed_accel(&k4), t[XR]);
        let mut n = [0.0; NSTATE];
        for i in 0..NSTATE {
            n[i] = s[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        for i in 0..4 {
            self.aa.f[i] = f[i] + h / 6.0 * (g1[i] + 2.0 * (g2[i] + g3[i]) + g4[i]);
        }
        self.c.clamp(&mut n);
        self.s = n;
        self.k_end = self.c.deriv(&n, u);
        self.k_end_u = u;
        self.k_end_valid = true;
    }

    /// Advances one control period (see the module docs for the timing) and returns
    /// the sensors sampled at its end. Allocation-free; a non-finite command is
    /// treated as 0.
    pub fn step(&mut self, command: f64) -> Measurement {
        let cmd = if command.is_finite() { command } else { 0.0 };
        let cmd = quantise(cmd.clamp(-1.0, 1.0), self.dac_lsb, 1.0);
        if self.delay == 0 {
            self.held = cmd;
        }
        let u = self.c.dead_zone(self.held);
        let start = self.s;
        let start_aa = self.aa.f;
        for _ in 0..self.substeps {
            self.rk4(u);
        }
        let mut acc_f = self.aa.f[0];
        let mut disp_f = self.aa.f[2];
        // A non-finite state (impossible with validated parameters) freezes the twin
        // at its last good state and raises the flag instead of spreading NaN.
        if !self.s.iter().all(|v| v.is_finite()) || !acc_f.is_finite() {
            self.s = start;
            self.aa.f = start_aa;
            self.k_end_valid = false;
            self.nonfinite = true;
            acc_f = 0.0;
            disp_f = self.s[XR];
        }
        let applied = self.held;
        if self.delay == 1 {
            // Computed from the samples of this tick, applied from the next one on.
            self.held = cmd;
        }
        let d = if self.k_end_valid {
            self.k_end
        } else {
            self.c.deriv(&self.s, u)
        };
        let sen = &self.params.sensors;
        let accel = quantise(
            acc_f + sen.accel_noise_rms_m_s2 * self.noise.sample(),
            self.acc_lsb,
            sen.accel_range_m_s2,
        );
        // Displacement: latency of its measuring cycle.
        let lat = sen.disp_latency_samples;
        let n = self.disp_hist.len();
        self.disp_hist[self.disp_pos] = disp_f + sen.disp_noise_rms_m * self.noise.sample();
        let idx = (self.disp_pos + n - lat) % n;
        let disp = quantise(self.disp_hist[idx], self.disp_lsb, sen.disp_range_m);
        self.disp_pos = (self.disp_pos + 1) % n;
        Measurement {
            accel,
            disp,
            table_accel: d[VT],
            rod_accel: d[VR],
            table_disp: self.s[XT],
            table_vel: self.s[VT],
            pa: self.s[PA],
            pb: self.s[PB],
            spool: self.s[XV],
            applied_command: applied,
        }
    }
}
