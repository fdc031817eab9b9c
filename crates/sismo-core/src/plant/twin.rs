//! The nonlinear twin: valve, four-land orifices, chambers, rod, joint, platform,
//! specimen, sensors and converters, integrated by a fixed-step exponential
//! Runge–Kutta method of fourth order (Krogstam's ETD4RK, 2005).
//!
//! The integrator. The fastest dynamics are the rod ringing against the platform
//! on the joint (1.0–1.6 kHz on the default rig, lightly damped, rung at every
//! crossing of the joint's free play). In centre-of-mass and deflection
//! coordinates that mode, with the oil's coupling of the load pressure to it, is
//! a 3×3 linear block on (e, ė, p_A − p_B) for each piece of the joint's law;
//! the accelerometer's anti-alias filter, which the ringing drives, adds two
//! rows (its output and rate), and the step carries the 5×5 block L exactly
//! through e^{Lt} and its φ functions, treating what drives it (valve flows,
//! friction, the centre of mass's motion) as a cubic in time. Every other
//! state sees classical RK4 on the same four stages. A step never crosses a
//! kink of the joint's law: the crossing is located on a cubic Hermite
//! interpolant and the sub-step is split there, on a grid of 1/32 of it; where
//! the platform's velocity passes near zero, the sub-step is taken in halves
//! (the smoothed friction reverses within a fraction of it). Against a run at
//! a ten times finer step, the default 3 sub-steps per millisecond keep the
//! acceleration within 1e-3 (relative RMS; 3e-5 to 1.8e-4 measured), where
//! classical RK4 needed 10 (the test
//! `the_twin_at_its_step_stays_within_1e_3_of_a_ten_times_finer_step`).
//! With a soft preload inside the play (1e7 N/m or less, against the default 4e8)
//! the rod rattles across its free play, and runs at different steps part by
//! 10–20 % however fine both are (measured up to 100 against 200 sub-steps): the
//! motion is chaotic there, and no step converges to one trajectory.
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
use crate::noise::Ziggurat;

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
    /// Rod and platform shares of the moving mass, m_rod/M and m_table/M.
    pub share_rod: f64,
    pub share_table: f64,
    /// 1/μ = 1/m_rod + 1/m_table, the inverse of the joint mode's reduced mass.
    pub inv_mu: f64,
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
            share_rod: p.mass.rod_kg / (p.mass.rod_kg + p.table_mass()),
            share_table: p.table_mass() / (p.mass.rod_kg + p.table_mass()),
            inv_mu: 1.0 / p.mass.rod_kg + 1.0 / p.table_mass(),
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

    /// The spring force of the joint for a deflection e = x_rod − x_table on one
    /// piece of its law (the preload springs' stiffness inside the free play, the
    /// joint's own outside it), extended linearly beyond the piece (the
    /// integrator keeps a piece through a sub-step and moves to the next one at
    /// the crossing, so that a step never spans the kink).
    #[inline(always)]
    fn joint_piece_spring(&self, piece: Piece, e: f64) -> f64 {
        // The offsets make the law continuous at e = ±half_gap.
        let off = (self.kpre - self.kj) * self.half_gap;
        match piece {
            Piece::Inside => self.kpre * e,
            Piece::Above => self.kj * e + off,
            Piece::Below => self.kj * e - off,
        }
    }

    /// True when the joint has a kink at all (free play with a stiffness that
    /// changes across it).
    #[inline]
    fn joint_has_kinks(&self) -> bool {
        self.half_gap > 0.0 && self.kpre != self.kj
    }

    /// The linear part the exponential step carries exactly, on the block
    /// z = (e, ė, p_L) with p_L = p_A − p_B: the joint's spring and damper on one
    /// piece, and the oil's coupling of the load pressure to the rod's motion (at
    /// mid-stroke volumes V₀):
    ///
    /// ```text
    /// d/dt e   = ė
    /// d/dt ė   = −k/μ·e − c_j/μ·ė + A_p/m_rod·p_L + …
    /// d/dt p_L = −2β·A_p·(m_table/M)/V₀·ė + …
    /// ```
    ///
    /// (the rod's velocity is the centre of mass's plus m_table/M·ė). The rest
    /// of the derivative, nonlinear, is integrated as a cubic in time.
    fn joint_matrix(&self, piece: Piece) -> Mj {
        let k = match piece {
            Piece::Inside => self.kpre,
            Piece::Above | Piece::Below => self.kj,
        };
        let v0 = self.vdead + self.ap * self.half_stroke;
        let kp = 2.0 * self.beta * self.ap * self.share_table / v0;
        [
            [0.0, 1.0, 0.0],
            [
                -k * self.inv_mu,
                -self.cj * self.inv_mu,
                self.ap * self.inv_m_rod,
            ],
            [0.0, -kp, 0.0],
        ]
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

    /// The spool's acceleration at position `xv` and velocity `vv` under command
    /// `u`: the only term of the derivative the command enters.
    #[inline(always)]
    fn spool_accel(&self, xv: f64, vv: f64, u: f64) -> f64 {
        let dvv = self.wv2 * (u - xv) - self.two_zv_wv * vv;
        if (xv >= self.spool_stop && dvv > 0.0) || (xv <= -self.spool_stop && dvv < 0.0) {
            0.0
        } else {
            dvv
        }
    }

    /// Time derivative of the state with spool command `u` (after the dead zone).
    #[inline]
    pub(crate) fn deriv(&self, s: &TwinState, u: f64) -> TwinState {
        self.deriv_in(s, u, Piece::of(self, s[XR] - s[XT]))
    }

    /// The derivative with the joint's spring held on one piece of its law.
    #[inline(always)]
    fn deriv_in(&self, s: &TwinState, u: f64, piece: Piece) -> TwinState {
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
        let fj = self.joint_piece_spring(piece, xr - xt) + self.cj * (vr - vt);
        let fr = ap * (pa - pb) - self.end_stop(xr, vr) - fj;
        let (fspec, dvs) = if self.m_spec > 0.0 {
            let f = self.k_spec * (xt - s[XS]) + self.c_spec * (vt - s[VS]);
            (f, f / self.m_spec)
        } else {
            (0.0, 0.0)
        };
        let dvv = self.spool_accel(xv, vv, u);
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

/// The joint mode's block: deflection, its rate and the load pressure p_A − p_B.
const NJ: usize = 3;
/// A matrix on the joint's block, row-major.
type Mj = [[f64; NJ]; NJ];
/// The block the step carries exactly: the joint's, then the accelerometer's
/// anti-alias filter (its output and rate), which the joint's ringing drives.
const NZ: usize = 5;
/// A matrix on that block, row-major. Block lower triangular: the joint's rows
/// have zeros in the filter's columns (the filter does not act on the joint).
type Mz = [[f64; NZ]; NZ];
/// A vector on that block.
type Vz = [f64; NZ];

fn mulz(a: &Mz, b: &Mz) -> Mz {
    let mut c = [[0.0; NZ]; NZ];
    for i in 0..NZ {
        for k in 0..NZ {
            for j in 0..NZ {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

/// The joint's rows of A·x for a vector x of the rest N of the derivative. N's
/// deflection row is zero (the deflection's rate is all in L) and so is the
/// filter output's (its rate is all in L too); the joint's rows of A are zero
/// in the filter's columns. Only columns 1 and 2 remain.
#[inline(always)]
fn apply_rest_joint(a: &Mz, x: &Vz) -> [f64; NJ] {
    std::array::from_fn(|i| a[i][1] * x[1] + a[i][2] * x[2])
}

/// The filter's rows of A·x for a vector x of the rest N (columns 1, 2 and 4).
#[inline(always)]
fn apply_rest_filter(a: &Mz, x: &Vz) -> [f64; 2] {
    std::array::from_fn(|i| a[NJ + i][1] * x[1] + a[NJ + i][2] * x[2] + a[NJ + i][4] * x[4])
}

/// The joint's rows of A·z (the filter's columns are zero there).
#[inline(always)]
fn applyz_joint(a: &Mz, z: &Vz) -> [f64; NJ] {
    std::array::from_fn(|i| a[i][0] * z[0] + a[i][1] * z[1] + a[i][2] * z[2])
}

/// The filter's rows of A·z.
#[inline(always)]
fn applyz_filter(a: &Mz, z: &Vz) -> [f64; 2] {
    std::array::from_fn(|i| {
        let r = &a[NJ + i];
        r[0] * z[0] + r[1] * z[1] + r[2] * z[2] + r[3] * z[3] + r[4] * z[4]
    })
}

/// φ₀…φ₃ of L·τ: φ₀(A) = e^A and φ_k(A) = Σ_j A^j/(j+k)!, so that
/// φ₁(A) = A⁻¹(e^A − I) and so on without the inverse (L may be singular).
///
/// The series is summed on a balanced D·A·D⁻¹ (L mixes 1, ω² and β/V: its
/// entries span 20 decades; balanced, they are all of the order of the step's
/// phase ωτ) and mapped back. Terms are added until they fall below 1e-20.
fn phis(l: &Mz, tau: f64) -> [Mz; 4] {
    let mut a = *l;
    for row in a.iter_mut() {
        for v in row.iter_mut() {
            *v *= tau;
        }
    }
    // Balancing (Parlett and Reinsch): scale each index until its row and
    // column (off the diagonal) weigh the same; powers of two keep it exact.
    let mut d = [1.0f64; NZ];
    for _ in 0..16 {
        let mut done = true;
        for i in 0..NZ {
            let (mut r, mut c) = (0.0, 0.0);
            for j in 0..NZ {
                if j != i {
                    r += a[i][j].abs();
                    c += a[j][i].abs();
                }
            }
            if r == 0.0 || c == 0.0 {
                continue;
            }
            let f = 2f64.powi(((c / r).log2() / 2.0).round() as i32);
            if f != 1.0 {
                done = false;
                d[i] *= f;
                for j in 0..NZ {
                    a[i][j] *= f;
                    a[j][i] /= f;
                }
            }
        }
        if done {
            break;
        }
    }
    let mut out = [[[0.0; NZ]; NZ]; 4];
    // term = A^j / j!; φ_k gets A^j/(j+k)! = term · j!/(j+k)!.
    let mut term = [[0.0; NZ]; NZ];
    for (i, row) in term.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let mut j = 0usize;
    loop {
        let mut ratio = 1.0;
        for (k, phi) in out.iter_mut().enumerate() {
            if k > 0 {
                ratio /= (j + k) as f64;
            }
            for r in 0..NZ {
                for c in 0..NZ {
                    phi[r][c] += term[r][c] * ratio;
                }
            }
        }
        j += 1;
        term = mulz(&term, &a);
        let inv = 1.0 / j as f64;
        for row in term.iter_mut() {
            for v in row.iter_mut() {
                *v *= inv;
            }
        }
        let size = term.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        if size < 1e-20 || j >= 400 {
            break;
        }
    }
    // Back from the balanced frame: φ(A) = D⁻¹ φ(DAD⁻¹) D.
    for phi in out.iter_mut() {
        for r in 0..NZ {
            for c in 0..NZ {
                phi[r][c] *= d[c] / d[r];
            }
        }
    }
    out
}

/// φ₀…φ₃ of 2A from φ₀…φ₃ of A, by the doubling formulas (Skaflestad and
/// Wright 2009): φ_k(2A) = 2^−k·[φ₀(A)·φ_k(A) + Σ_{j=1…k} φ_j(A)/(k−j)!]. Four
/// products where the series at 2A would take half as many terms again as at A.
fn doubled(h: &[Mz; 4]) -> [Mz; 4] {
    let [e, p1, p2, p3] = h;
    let (ee, e1, e2, e3) = (mulz(e, e), mulz(e, p1), mulz(e, p2), mulz(e, p3));
    let mut out = [ee, [[0.0; NZ]; NZ], [[0.0; NZ]; NZ], [[0.0; NZ]; NZ]];
    for r in 0..NZ {
        for c in 0..NZ {
            out[1][r][c] = 0.5 * (e1[r][c] + p1[r][c]);
            out[2][r][c] = 0.25 * (e2[r][c] + p1[r][c] + p2[r][c]);
            out[3][r][c] = 0.125 * (e3[r][c] + 0.5 * p1[r][c] + p2[r][c] + p3[r][c]);
        }
    }
    out
}

/// The matrices of one ETD4RK step of length τ for a linear part L (Krogstam
/// 2005, in the φ-function form): the half and whole step's propagators, the φ
/// functions the stages use, and the weights of the four stage derivatives in
/// the update.
#[derive(Debug, Clone, Copy)]
struct Etd {
    /// e^{Lτ/2}.
    eh: Mz,
    /// φ₁(Lτ/2).
    p1h: Mz,
    /// φ₂(Lτ/2), φ₁(Lτ) and φ₂(Lτ) (Krogstam's stages).
    p2h: Mz,
    p1f: Mz,
    p2f: Mz,
    /// e^{Lτ}.
    ef: Mz,
    /// φ₁ − 3φ₂ + 4φ₃ at Lτ: the first stage's weight (1/6 for L = 0).
    w1: Mz,
    /// 2φ₂ − 4φ₃: the two middle stages' weight (1/3 each for L = 0).
    w2: Mz,
    /// 4φ₃ − φ₂: the last stage's weight (1/6 for L = 0).
    w3: Mz,
    /// φ₃(Lτ): with e^{Lτ}, φ₁ and φ₂ it is the half step of the step 2τ.
    p3f: Mz,
}

impl Etd {
    /// A slot not yet made.
    const ZERO: Etd = Etd {
        eh: [[0.0; NZ]; NZ],
        p1h: [[0.0; NZ]; NZ],
        p2h: [[0.0; NZ]; NZ],
        p1f: [[0.0; NZ]; NZ],
        p2f: [[0.0; NZ]; NZ],
        ef: [[0.0; NZ]; NZ],
        w1: [[0.0; NZ]; NZ],
        w2: [[0.0; NZ]; NZ],
        w3: [[0.0; NZ]; NZ],
        p3f: [[0.0; NZ]; NZ],
    };

    /// The step of length τ from φ₀…φ₃ at Lτ/2.
    fn from_half(half: &[Mz; 4]) -> Etd {
        let [e, p1, p2, p3] = doubled(half);
        let comb = |a: f64, b: f64, c: f64| {
            let mut m = [[0.0; NZ]; NZ];
            for r in 0..NZ {
                for k in 0..NZ {
                    m[r][k] = a * p1[r][k] + b * p2[r][k] + c * p3[r][k];
                }
            }
            m
        };
        Etd {
            eh: half[0],
            p1h: half[1],
            p2h: half[2],
            p1f: p1,
            p2f: p2,
            ef: e,
            w1: comb(1.0, -3.0, 4.0),
            w2: comb(0.0, 2.0, -4.0),
            w3: comb(0.0, -1.0, 4.0),
            p3f: p3,
        }
    }

    /// The step of length τ, its half step summed as a series.
    #[cfg(test)]
    fn new(l: &Mz, tau: f64) -> Etd {
        Etd::from_half(&phis(l, 0.5 * tau))
    }

    /// φ₀…φ₃ at Lτ.
    fn whole(&self) -> [Mz; 4] {
        [self.ef, self.p1f, self.p2f, self.p3f]
    }
}

/// Where the joint block (e, ė, p_A − p_B) sits in the modal state.
const ZI: [usize; NJ] = [XT, VT, PA];

#[inline(always)]
fn zset(v: &mut TwinState, f: impl Fn(usize) -> f64) {
    for (i, &j) in ZI.iter().enumerate() {
        v[j] = f(i);
    }
}

/// The pieces of the joint's piecewise-linear spring: inside the free play
/// (|e| ≤ half the clearance), and beyond it on either side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Piece {
    Inside,
    Above,
    Below,
}

/// A slot of the step's matrices ([`Twin::need_etd`] made it): the only way
/// [`Twin::step_from`] is told which step to take, so that no step runs on a
/// slot not yet made.
#[derive(Clone, Copy)]
struct Made {
    /// The slot's index in `Twin::etd`.
    index: usize,
    /// The step's length in grid units.
    units: usize,
}

impl Piece {
    /// The index of the piece's linear part: the play's inside, or beyond it
    /// (the same on both sides).
    #[inline(always)]
    fn linear_part(self) -> usize {
        usize::from(self != Piece::Inside)
    }

    /// The piece a deflection lies in (a joint without kinks is all `Above`, whose
    /// law is then `kj·e` everywhere).
    #[inline]
    fn of(c: &Coeffs, e: f64) -> Piece {
        if !c.joint_has_kinks() || e > c.half_gap {
            Piece::Above
        } else if e < -c.half_gap {
            Piece::Below
        } else {
            Piece::Inside
        }
    }

    /// Where a sub-step that began in this piece and ended at deflection `e` left
    /// it: the boundary it crossed and the piece beyond, or `None` if `e` is still
    /// in it.
    #[inline]
    fn left_at(self, c: &Coeffs, e: f64) -> Option<(f64, Piece)> {
        let g = c.half_gap;
        match self {
            _ if !c.joint_has_kinks() => None,
            Piece::Inside if e > g => Some((g, Piece::Above)),
            Piece::Inside if e < -g => Some((-g, Piece::Below)),
            Piece::Above if e < g => Some((g, Piece::Inside)),
            Piece::Below if e > -g => Some((-g, Piece::Inside)),
            _ => None,
        }
    }
}

/// The cubic Hermite interpolant of the deflection over a sub-step, through its
/// values `e0`, `e1` and rates `r0`, `r1` (scaled by the sub-step) at both ends,
/// less `b`, at the fraction `t` of the sub-step: fourth-order accurate like the
/// step itself.
#[inline(always)]
fn hermite_less(e0: f64, r0: f64, e1: f64, r1: f64, b: f64, t: f64) -> f64 {
    let t2 = t * t;
    let t3 = t2 * t;
    (2.0 * t3 - 3.0 * t2 + 1.0) * e0
        + (t3 - 2.0 * t2 + t) * r0
        + (3.0 * t2 - 2.0 * t3) * e1
        + (t3 - t2) * r1
        - b
}

/// The fraction θ ∈ [0, 1] of a sub-step at which the deflection's cubic
/// ([`hermite_less`]) crosses `b`, to machine precision by bisection. `e1` lies
/// beyond `b`; if `e0` does too (or sits on it) the answer is 0. The oracle of
/// [`crossing_units`].
#[cfg(test)]
fn crossing(e0: f64, r0: f64, e1: f64, r1: f64, b: f64) -> f64 {
    let beyond = (e1 - b).signum();
    if beyond * (e0 - b) >= 0.0 {
        return 0.0;
    }
    // Bisection keeps the bracket [lo, hi] with g(lo) short of b and g(hi) beyond.
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if beyond * hermite_less(e0, r0, e1, r1, b, mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The point of a span of `units` grid units nearest where the deflection's cubic
/// ([`hermite_less`]) crosses `b`, as a count of units from the span's start
/// (0 if `e0` is already beyond `b`; `e1` is). It is the number of the marks
/// (k + ½)/units the cubic passes before the crossing, found by bisection over
/// the marks: what rounding θ·units gives for the crossing θ to machine
/// precision, with five evaluations of the cubic on a span of 32, not 48.
#[inline]
fn crossing_units(e0: f64, r0: f64, e1: f64, r1: f64, b: f64, units: usize) -> usize {
    let beyond = (e1 - b).signum();
    if beyond * (e0 - b) >= 0.0 {
        return 0;
    }
    // Invariant: the cubic is short of b at the marks below lo and beyond it at
    // mark hi (at the span's end when hi = units).
    let (mut lo, mut hi) = (0, units);
    while lo < hi {
        let mid = (lo + hi) / 2;
        let t = (mid as f64 + 0.5) / units as f64;
        if beyond * hermite_less(e0, r0, e1, r1, b, t) > 0.0 {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// The analog anti-alias filters in front of the ADCs (2nd-order Butterworth at
/// `fc` on the acceleration and on the displacement), integrated with the plant on
/// the same stages: a filter discretised at the sub-step rate instead made the
/// whole loop converge only at second order in the step. The acceleration's
/// filter is part of the block the step carries exactly (the joint's ringing,
/// which the rod's accelerometer sees, drives it; on RK4 stages it was the
/// largest error of the measured and, through the loop, of the true
/// acceleration); the displacement's sees RK4.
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

    /// The displacement filter's derivative at its state (`f[2]`, `f[3]`) with
    /// input `x`.
    #[inline]
    fn deriv_disp(&self, f: &[f64; 4], x: f64) -> [f64; 2] {
        [f[3], self.w2 * (x - f[2]) - self.two_zw * f[3]]
    }
}

/// The linear part L of the exactly carried block z = (e, ė, p_L, f, ḟ) on one
/// piece of the joint's law: the joint's rows ([`Coeffs::joint_matrix`]), then
/// the acceleration filter's. The accelerometer's acceleration is the centre of
/// mass's plus `couple`·ë (m_table/M on the rod, −m_rod/M on the platform), and
/// ë's linear part is the joint's second row, so
///
/// ```text
/// d/dt f = ḟ
/// d/dt ḟ = ωc²·couple·(L₁·z_joint) − ωc²·f − 2ζωc·ḟ + …
/// ```
///
/// the rest being ωc² times the centre of mass's acceleration and couple times
/// the rest of ë.
fn block_matrix(c: &Coeffs, aa: &AntiAlias, couple: f64, piece: Piece) -> Mz {
    let j = c.joint_matrix(piece);
    let mut l = [[0.0; NZ]; NZ];
    for r in 0..NJ {
        l[r][..NJ].copy_from_slice(&j[r]);
    }
    l[3][4] = 1.0;
    for k in 0..NJ {
        l[4][k] = aa.w2 * couple * j[1][k];
    }
    l[4][3] = -aa.w2;
    l[4][4] = -aa.two_zw;
    l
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
    noise: Ziggurat,
    acc_lsb: f64,
    disp_lsb: f64,
    dac_lsb: f64,
    /// The derivative at the current state for the command `k_end_u` (the end of
    /// the last sub-step), reused as the next sub-step's first stage.
    k_end: TwinState,
    k_end_u: f64,
    k_end_valid: bool,
    /// The piece of the joint's law the integrator is on (a discrete state: it
    /// changes only where a sub-step is found to cross a kink).
    piece: Piece,
    /// The exponential step's matrices of the linear part inside the play and
    /// beyond it, for 1 … GRID units of the sub-step (index piece·GRID + units − 1),
    /// each made when a sub-step first needs it (see [`Twin::need_etd`]).
    etd: Vec<Etd>,
    etd_ready: [bool; 2 * GRID],
    /// Sub-steps per second (the units' lengths are j/(GRID·rate)).
    rate: f64,
    /// The linear parts themselves, inside the play and beyond it.
    lin: [Mz; 2],
    /// The share of the deflection's acceleration ë in the accelerometer's
    /// (see [`block_matrix`]).
    couple: f64,
    nonfinite: bool,
}

/// Kink crossings handled within one sub-step before its last try is taken as it is.
const MAX_CROSSINGS: usize = 4;

/// Within this many smoothing velocities of zero the platform's friction is
/// taken to be reversing, and a sub-step there is taken in two halves.
const REVERSAL_BAND: f64 = 3.0;

/// A sub-step split at a kink is split on this grid (a crossing is placed to the
/// nearest 1/32 of the sub-step), so that every part's exponential matrices are
/// computed once, with the twin.
const GRID: usize = 32;

fn quantise(v: f64, lsb: f64, range: f64) -> f64 {
    // To the nearest level, ties to even, in the arithmetic alone: adding and
    // taking away 1.5·2^52 rounds any |y| < 2^51 (`f64::round` is a library call
    // on the baseline x86-64 target). A converter's levels are far fewer.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let y = (v / lsb).clamp(-1e15, 1e15);
    (((y + SHIFT) - SHIFT) * lsb).clamp(-range, range)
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
        let aa = AntiAlias::new(sen.anti_alias_hz);
        let couple = match sen.accelerometer {
            AccelLocation::Rod => c.share_table,
            AccelLocation::Table => -c.share_rod,
        };
        let mut t = Twin {
            h: 1.0 / rate,
            substeps,
            held: 0.0,
            delay: params.simulation.computation_delay_samples,
            aa,
            disp_hist: [0.0; 11],
            disp_pos: 0,
            noise: Ziggurat::new(seed),
            acc_lsb: 2.0 * sen.accel_range_m_s2 / 2f64.powi(sen.adc_bits as i32),
            disp_lsb: 2.0 * sen.disp_range_m / 2f64.powi(sen.adc_bits as i32),
            dac_lsb: 2.0 / 2f64.powi(sen.dac_bits as i32),
            k_end: [0.0; NSTATE],
            k_end_u: 0.0,
            k_end_valid: false,
            piece: Piece::of(&c, 0.0),
            etd: vec![Etd::ZERO; 2 * GRID],
            etd_ready: [false; 2 * GRID],
            rate,
            lin: [Piece::Inside, Piece::Above].map(|p| block_matrix(&c, &aa, couple, p)),
            couple,
            nonfinite: false,
            c,
            params: params.clone(),
            s,
        };
        // The whole sub-step and its halves, on both pieces, are what nearly every
        // sub-step takes: made now; a split at a kink makes its own on first use.
        for piece in [Piece::Inside, Piece::Above] {
            t.need_etd(piece, GRID);
            t.need_etd(piece, GRID / 2);
        }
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

    /// The mechanics in the coordinates the integrator uses: the centre of mass of
    /// rod and platform (position, velocity) in the rod's slots, the joint's
    /// deflection e = x_rod − x_table and its rate in the platform's, the load
    /// pressure p_A − p_B and the sum p_A + p_B in the chambers'; the other states
    /// as they are.
    #[inline(always)]
    fn modal(&self, s: &TwinState) -> TwinState {
        let (br, bt) = (self.c.share_rod, self.c.share_table);
        let mut q = *s;
        q[XR] = br * s[XR] + bt * s[XT];
        q[VR] = br * s[VR] + bt * s[VT];
        q[XT] = s[XR] - s[XT];
        q[VT] = s[VR] - s[VT];
        q[PA] = s[PA] - s[PB];
        q[PB] = s[PA] + s[PB];
        q
    }

    /// The inverse of [`Twin::modal`].
    #[inline(always)]
    fn physical(&self, q: &TwinState) -> TwinState {
        let (br, bt) = (self.c.share_rod, self.c.share_table);
        let mut s = *q;
        s[XR] = q[XR] + bt * q[XT];
        s[XT] = q[XR] - br * q[XT];
        s[VR] = q[VR] + bt * q[VT];
        s[VT] = q[VR] - br * q[VT];
        s[PA] = 0.5 * (q[PB] + q[PA]);
        s[PB] = 0.5 * (q[PB] - q[PA]);
        s
    }

    /// The derivative of the modal state, less the linear part L·z on the joint's
    /// block (e, ė, p_A − p_B), which the step propagates exactly, from the
    /// derivative `d` of the state and the modal state `q`; and the rest of the
    /// block as a whole (see [`block_matrix`]): zero in the deflection's and the
    /// filter output's rows, whose rates are all in L.
    #[inline(always)]
    fn modal_rest(&self, d: &TwinState, q: &TwinState, l: &Mz) -> (TwinState, Vz) {
        let mut k = *d;
        k[XR] = q[VR];
        k[VR] = self.c.share_rod * d[VR] + self.c.share_table * d[VT];
        // The deflection's row of L is (0, 1, 0): its rest is zero.
        k[XT] = 0.0;
        let (e, r, p) = (q[XT], q[VT], q[PA]);
        let l1z = l[1][0] * e + l[1][1] * r + l[1][2] * p;
        k[VT] = d[VR] - d[VT] - l1z;
        k[PA] = d[PA] - d[PB] - (l[2][0] * e + l[2][1] * r + l[2][2] * p);
        k[PB] = d[PA] + d[PB];
        let filter = self.aa.w2 * (self.sensed_accel(d) - self.couple * l1z);
        (k, [0.0, k[VT], k[PA], 0.0, filter])
    }

    /// One step of length `dt` of the plant and, on the same stages, of the
    /// anti-alias filters fed by it, from the current state with the joint held on
    /// `piece`, over `units` of the sub-step's [`GRID`]; `d1` is the state's
    /// derivative there.
    ///
    /// The scheme is Krogstam's ETD4RK (2005), with the stages
    ///
    /// ```text
    /// a = e^{Lh/2} z + h/2·φ₁(Lh/2)·N(z)
    /// b = a + h·φ₂(Lh/2)·(N(a) − N(z))
    /// c = e^{Lh} z + h·φ₁(Lh)·N(z) + 2h·φ₂(Lh)·(N(b) − N(z))
    /// z⁺ = e^{Lh} z + h·[(φ₁ − 3φ₂ + 4φ₃)·N(z) + (2φ₂ − 4φ₃)·(N(a) + N(b)) + (4φ₃ − φ₂)·N(c)]
    /// ```
    ///
    /// (φ_k at Lh where not written), N the derivative less L·z. Cox and
    /// Matthews's ETDRK4, which differs in b and c, left 1.7 times the error on
    /// the benchmark's run at 5 sub-steps (measured with the filter on RK4).
    /// The joint mode (1.0–1.6 kHz on the default rig, the fastest dynamics of
    /// the twin, lightly damped and rung at every crossing of the free play),
    /// the oil's coupling of the chambers to it and the accelerometer's anti-alias filter that its
    /// ringing drives are carried exactly by e^{Lt} and its φ functions; what
    /// drives them (valve flows, friction, the centre of mass's motion) is
    /// integrated as a cubic in time. The other states have L = 0, where the
    /// scheme is classical RK4 on the same stages; so is the displacement's
    /// filter. No stage's derivative depends on the acceleration filter's state,
    /// so its rows are taken at the update alone. Returns the plant state
    /// (clamped to its physical limits) and the filters' state at the end.
    #[inline(never)]
    fn step_from(&self, d1: &TwinState, u: f64, piece: Piece, slot: Made) -> (TwinState, [f64; 4]) {
        let h = self.h * slot.units as f64 / GRID as f64;
        let l = &self.lin[piece.linear_part()];
        let m = &self.etd[slot.index];
        let s = self.s;
        let q = self.modal(&s);
        let f = self.aa.f;
        let z: Vz = [q[XT], q[VT], q[PA], f[0], f[1]];
        let zh = applyz_joint(&m.eh, &z);
        let (k1, n1) = self.modal_rest(d1, &q, l);
        let g1 = self.aa.deriv_disp(&f, s[XR]);
        // Stage a: half a step on the first derivative.
        let mut a = [0.0; NSTATE];
        let mut ft = f;
        for i in 0..NSTATE {
            a[i] = q[i] + 0.5 * h * k1[i];
        }
        let p = apply_rest_joint(&m.p1h, &n1);
        zset(&mut a, |i| zh[i] + 0.5 * h * p[i]);
        for i in 0..2 {
            ft[2 + i] = f[2 + i] + 0.5 * h * g1[i];
        }
        let st = self.physical(&a);
        let d2 = self.c.deriv_in(&st, u, piece);
        let (k2, n2) = self.modal_rest(&d2, &a, l);
        let g2 = self.aa.deriv_disp(&ft, st[XR]);
        // Stage b: half a step on stage a's derivative.
        let mut t = [0.0; NSTATE];
        for i in 0..NSTATE {
            t[i] = q[i] + 0.5 * h * k2[i];
        }
        let p = apply_rest_joint(&m.p2h, &std::array::from_fn(|i| n2[i] - n1[i]));
        zset(&mut t, |i| a[ZI[i]] + h * p[i]);
        for i in 0..2 {
            ft[2 + i] = f[2 + i] + 0.5 * h * g2[i];
        }
        let st = self.physical(&t);
        let d3 = self.c.deriv_in(&st, u, piece);
        let (k3, n3) = self.modal_rest(&d3, &t, l);
        let g3 = self.aa.deriv_disp(&ft, st[XR]);
        // Stage c: a whole step, from stage a on the joint block.
        for i in 0..NSTATE {
            t[i] = q[i] + h * k3[i];
        }
        let zf = applyz_joint(&m.ef, &z);
        let p1 = apply_rest_joint(&m.p1f, &n1);
        let p2 = apply_rest_joint(&m.p2f, &std::array::from_fn(|i| n3[i] - n1[i]));
        zset(&mut t, |i| zf[i] + h * p1[i] + 2.0 * h * p2[i]);
        for i in 0..2 {
            ft[2 + i] = f[2 + i] + h * g3[i];
        }
        let st = self.physical(&t);
        let d4 = self.c.deriv_in(&st, u, piece);
        let (k4, n4) = self.modal_rest(&d4, &t, l);
        let g4 = self.aa.deriv_disp(&ft, st[XR]);
        let mut n = [0.0; NSTATE];
        for i in 0..NSTATE {
            n[i] = q[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        let n23: Vz = std::array::from_fn(|i| n2[i] + n3[i]);
        let x1 = apply_rest_joint(&m.w1, &n1);
        let x2 = apply_rest_joint(&m.w2, &n23);
        let x3 = apply_rest_joint(&m.w3, &n4);
        zset(&mut n, |i| zf[i] + h * (x1[i] + x2[i] + x3[i]));
        // The acceleration filter's rows.
        let ff = applyz_filter(&m.ef, &z);
        let y1 = apply_rest_filter(&m.w1, &n1);
        let y2 = apply_rest_filter(&m.w2, &n23);
        let y3 = apply_rest_filter(&m.w3, &n4);
        let mut nf = [0.0; 4];
        for i in 0..2 {
            nf[i] = ff[i] + h * (y1[i] + y2[i] + y3[i]);
            nf[2 + i] = f[2 + i] + h / 6.0 * (g1[i] + 2.0 * (g2[i] + g3[i]) + g4[i]);
        }
        let mut n = self.physical(&n);
        self.c.clamp(&mut n);
        (n, nf)
    }

    /// The exponential step's matrices for `units` of the sub-step's grid on
    /// `piece`'s linear part, made if no step has needed them yet (once per twin,
    /// at the first split at that point of the grid: one series or one doubling).
    /// Allocation-free: the slots are there from the start.
    #[inline(always)]
    fn need_etd(&mut self, piece: Piece, units: usize) -> Made {
        let p = piece.linear_part();
        let index = p * GRID + units - 1;
        if !self.etd_ready[index] {
            self.make_etd(p, units);
        }
        Made { index, units }
    }

    /// Makes slot `units` of piece `p`: its whole step doubled from its half
    /// ([`doubled`]); the half of an even number of units is the whole step of
    /// the slot of half as many (made first if need be), that of an odd number a
    /// series ([`phis`], at a norm of at most half the sub-step's). The whole
    /// sub-step thus takes one series at 1/64 of it and six doublings.
    #[inline(never)]
    fn make_etd(&mut self, p: usize, units: usize) {
        let half = if units.is_multiple_of(2) {
            let j = p * GRID + units / 2 - 1;
            if !self.etd_ready[j] {
                self.make_etd(p, units / 2);
            }
            self.etd[j].whole()
        } else {
            phis(&self.lin[p], 0.5 * units as f64 / (GRID as f64 * self.rate))
        };
        let i = p * GRID + units - 1;
        self.etd[i] = Etd::from_half(&half);
        self.etd_ready[i] = true;
    }

    /// One sub-step. The step holds the joint on one piece of its piecewise-linear
    /// law: a step across a kink loses the method's order there (measured with
    /// the kinks stepped over, the piece taken at each sub-step's start: 1.2e-2
    /// on the platform and 2.4e-2 measured at 3 sub-steps, falling only 3.8 times
    /// at 6, which the fine-step test refuses; handled: 6.1e-5 and 9.1e-5,
    /// falling 7.3 times). When a try ends
    /// beyond the piece, the crossing is located on the deflection's cubic
    /// Hermite interpolant and rounded to the nearest 1/32 of the sub-step, the
    /// step is taken up to it, and the rest of the sub-step continues on the next
    /// piece.
    fn substep(&mut self, u: f64) {
        // A new command changes only the spool's acceleration in the derivative
        // kept from the last sub-step's end.
        if self.k_end_valid && self.k_end_u != u {
            self.k_end[VV] = self.c.spool_accel(self.s[XV], self.s[VV], u);
            self.k_end_u = u;
        }
        if self.near_reversal(u) {
            self.advance(u, GRID / 2);
            self.advance(u, GRID / 2);
        } else {
            self.advance(u, GRID);
        }
    }

    /// True when the platform's velocity comes within [`REVERSAL_BAND`]
    /// smoothing velocities of zero over the next sub-step (judged by its value
    /// and rate at the start) on a rig with friction. The smoothed friction
    /// changes sign there over a few smoothing velocities, in a fraction of a
    /// sub-step and as a damper of up to `F_s/(v_ε·m_table)` (1.9e3 1/s on the
    /// default rig), faster than what the cubic over a whole sub-step follows:
    /// on the benchmark's run at 3 sub-steps, taken whole, those sub-steps left
    /// 4.1e-4 of the acceleration from a ten times finer step and 2.4e-3 on the
    /// default study's harshest corner; taken in halves (5 % and 9 % of the
    /// sub-steps there), 5.8e-5 and 1.8e-4 (3 is the default). At 4 (measured
    /// before the sensor noise came from the ziggurat): 2.2e-4 and 7.5e-4 whole,
    /// 2.5e-5 and 5.8e-5 in halves.
    #[inline]
    fn near_reversal(&self, u: f64) -> bool {
        if self.c.fc == 0.0 && self.c.fs_minus_fc == 0.0 {
            return false;
        }
        let a = if self.k_end_valid && self.k_end_u == u {
            self.k_end[VT]
        } else {
            self.c.deriv_in(&self.s, u, self.piece)[VT]
        };
        let v0 = self.s[VT];
        let v1 = v0 + a * self.h;
        v0 * v1 <= 0.0 || v0.abs().min(v1.abs()) * self.c.inv_veps < REVERSAL_BAND
    }

    /// A sub-step's part of `span` grid units from the current state, split
    /// where it crosses a kink of the joint's law.
    #[inline(always)]
    fn advance(&mut self, u: f64, span: usize) {
        // Grid units of the span already taken.
        let mut done = 0;
        for attempt in 0..MAX_CROSSINGS {
            let piece = self.piece;
            let left = span - done;
            let slot = self.need_etd(piece, left);
            // The first stage is the derivative at the end of the last sub-step when
            // the command and the piece are the same, else computed afresh. (By
            // reference: a copy read back with wide loads what was just written with
            // narrow stores, which the processor cannot forward.)
            let fresh;
            let k1 = if self.k_end_valid && self.k_end_u == u {
                &self.k_end
            } else {
                fresh = self.c.deriv_in(&self.s, u, piece);
                &fresh
            };
            let (n, nf) = self.step_from(k1, u, piece, slot);
            let e1 = n[XR] - n[XT];
            let crossed = if attempt + 1 < MAX_CROSSINGS {
                piece.left_at(&self.c, e1)
            } else {
                None
            };
            let Some((b, next)) = crossed else {
                self.accept(n, nf, u, piece);
                return;
            };
            let s = &self.s;
            let dt = self.h * left as f64 / GRID as f64;
            // The crossing, to the nearest grid point.
            let units = crossing_units(
                s[XR] - s[XT],
                (s[VR] - s[VT]) * dt,
                e1,
                (n[VR] - n[VT]) * dt,
                b,
                left,
            );
            if units == left {
                // In the last half unit: the step stands, the next one starts on
                // the next piece.
                self.accept(n, nf, u, next);
                self.piece = next;
                return;
            }
            if units > 0 {
                let k1 = *k1;
                let slot = self.need_etd(piece, units);
                let (n, nf) = self.step_from(&k1, u, piece, slot);
                self.s = n;
                self.aa.f = nf;
                done += units;
            }
            self.piece = next;
            self.k_end_valid = false;
        }
    }

    /// Takes a step's end as the state; its derivative (on `piece`) is the next
    /// sub-step's first stage.
    #[inline(always)]
    fn accept(&mut self, n: TwinState, nf: [f64; 4], u: f64, piece: Piece) {
        self.s = n;
        self.aa.f = nf;
        self.k_end = self.c.deriv_in(&n, u, piece);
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
        let start_piece = self.piece;
        for _ in 0..self.substeps {
            self.substep(u);
        }
        let mut acc_f = self.aa.f[0];
        let mut disp_f = self.aa.f[2];
        // A non-finite state (impossible with validated parameters) freezes the twin
        // at its last good state and raises the flag instead of spreading NaN.
        if !self.s.iter().all(|v| v.is_finite()) || !acc_f.is_finite() {
            self.s = start;
            self.aa.f = start_aa;
            self.piece = start_piece;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Mz, b: &Mz, rel: f64) {
        let scale = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for r in 0..NZ {
            for c in 0..NZ {
                let d = (a[r][c] - b[r][c]).abs();
                // Entry-wise relative where the entry is not tiny beside the rest.
                let tol = rel * b[r][c].abs().max(1e-9 * scale);
                assert!(d <= tol, "entry ({r},{c}): {} against {}", a[r][c], b[r][c]);
            }
        }
    }

    /// `modal_rest` and the products with the rest skip the deflection's row and
    /// column of the block because its row of L is (0, 1, 0), and the filter
    /// output's, whose row is (0, 0, 0, 0, 1); the joint's rows skip the filter's
    /// columns, zero in L and so in every matrix made from it. Pin all three, on
    /// every piece, on rigs with and without free play, on both mountings.
    #[test]
    fn the_blocks_structure_is_what_the_products_skip() {
        let mut p = RigParams::default();
        for clearance in [p.joint.clearance_m, 0.0] {
            for loc in [AccelLocation::Rod, AccelLocation::Table] {
                p.joint.clearance_m = clearance;
                p.sensors.accelerometer = loc;
                let c = Coeffs::new(&p);
                for piece in [Piece::Inside, Piece::Above, Piece::Below] {
                    assert_eq!(c.joint_matrix(piece)[0], [0.0, 1.0, 0.0], "{piece:?}");
                }
                let twin = Twin::new(&p, 1).unwrap();
                for l in &twin.lin {
                    assert_eq!(l[3], [0.0, 0.0, 0.0, 0.0, 1.0]);
                }
                for (p, j) in (0..2).flat_map(|p| (1..=GRID).map(move |j| (p, j))) {
                    let m = Etd::new(&twin.lin[p], j as f64 / (GRID as f64 * twin.rate));
                    for a in [m.eh, m.p1h, m.p2h, m.p1f, m.p2f, m.ef, m.w1, m.w2, m.w3] {
                        for row in &a[..NJ] {
                            assert_eq!(row[NJ..], [0.0, 0.0]);
                        }
                    }
                }
            }
        }
    }

    /// e^{Lτ} of a damped oscillator against its closed form, and φ₀…φ₃ of the
    /// default rig's own blocks (singular: the load pressure and the deflection
    /// have an invariant combination) against the exponential of the augmented
    /// matrix [[A, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]], whose top
    /// block row is (e^A, φ₁, φ₂, φ₃) (nalgebra's Padé exponential), at a whole
    /// default step and at one grid unit of it, on both mountings; so are those
    /// [`doubled`] makes from the half step's.
    #[test]
    fn the_phi_functions_match_closed_forms() {
        let (w2, c) = (1.0e8f64, 2000.0f64);
        let mut l = [[0.0; NZ]; NZ];
        l[0][1] = 1.0;
        l[1] = [-w2, -c, 0.0, 0.0, 0.0];
        let t = 2e-4;
        let a = 0.5 * c;
        let wd = (w2 - a * a).sqrt();
        let (sn, cs) = (wd * t).sin_cos();
        let x = (-a * t).exp();
        let mut exact = [[0.0; NZ]; NZ];
        exact[0][..2].copy_from_slice(&[x * (cs + a / wd * sn), x * sn / wd]);
        exact[1][..2].copy_from_slice(&[-x * w2 * sn / wd, x * (cs - a / wd * sn)]);
        for (i, row) in exact.iter_mut().enumerate().skip(2) {
            row[i] = 1.0;
        }
        close(&phis(&l, t)[0], &exact, 1e-11);

        for loc in [AccelLocation::Rod, AccelLocation::Table] {
            let mut rig = RigParams::default();
            rig.sensors.accelerometer = loc;
            let twin = Twin::new(&rig, 1).unwrap();
            for (piece, l) in twin.lin.iter().enumerate() {
                // The whole sub-step as the twin made it: a series at 1/64 of it
                // and six doublings.
                let made = twin.etd[piece * GRID + GRID - 1].whole();
                let series = phis(l, twin.h);
                for k in 0..4 {
                    close(&made[k], &series[k], 1e-12);
                }
                for tau in [twin.h, twin.h / GRID as f64] {
                    let p = phis(l, tau);
                    // The whole step as the exponential step makes it, from the half.
                    let d = doubled(&phis(l, 0.5 * tau));
                    let mut big = nalgebra::DMatrix::<f64>::zeros(4 * NZ, 4 * NZ);
                    for r in 0..NZ {
                        for c in 0..NZ {
                            big[(r, c)] = l[r][c] * tau;
                        }
                        for k in 0..3 {
                            big[(k * NZ + r, (k + 1) * NZ + r)] = 1.0;
                        }
                    }
                    let e = big.exp();
                    for (k, phi) in p.iter().enumerate() {
                        let want: Mz =
                            std::array::from_fn(|r| std::array::from_fn(|c| e[(r, k * NZ + c)]));
                        close(phi, &want, 1e-9);
                        close(&d[k], &want, 1e-9);
                        close(&d[k], phi, 1e-12);
                    }
                }
            }
        }
    }

    /// The crossing of a cubic Hermite interpolant: for e(θ) = θ³ (values 0 and
    /// 1, slopes 0 and 3), the crossing of 1/8 is θ = 1/2; a start already beyond
    /// the boundary answers 0.
    #[test]
    fn the_crossing_is_found_on_the_hermite_cubic() {
        let th = crossing(0.0, 0.0, 1.0, 3.0, 0.125);
        assert!((th - 0.5).abs() < 1e-12, "{th}");
        // Falling through −0.5 on e(θ) = 1 − 2θ (a line is a cubic too).
        let th = crossing(1.0, -2.0, -1.0, -2.0, -0.5);
        assert!((th - 0.75).abs() < 1e-12, "{th}");
        assert_eq!(crossing(0.2, 1.0, 1.0, 1.0, 0.1), 0.0);
    }

    /// The grid point of a crossing is the crossing rounded to the grid: against
    /// the bisection to machine precision, on cubics with one crossing in the
    /// span (monotone ones: end rates of the sign of the change) for every span
    /// the twin takes, and 0 from a start already beyond.
    #[test]
    fn the_crossing_s_grid_point_is_the_crossing_rounded() {
        let mut g = crate::noise::Gaussian::new(17);
        let mut checked = 0;
        for _ in 0..20_000 {
            let (e0, e1) = (g.sample(), g.sample());
            let up = (e1 - e0).signum();
            // End rates of at most three times the change keep the cubic monotone
            // (Fritsch and Carlson 1980).
            let mut rate = || up * g.sample().abs().min(3.0) * (e1 - e0).abs();
            let (r0, r1) = (rate(), rate());
            let b = e0 + (e1 - e0) * g.uniform();
            for left in [1, 7, 16, 31, 32] {
                let th = crossing(e0, r0, e1, r1, b);
                let x = th * left as f64;
                // Away from a mark by more than the bisection's width.
                if (x - x.floor() - 0.5).abs() < 1e-9 {
                    continue;
                }
                let want = (x.round() as usize).min(left);
                assert_eq!(
                    crossing_units(e0, r0, e1, r1, b, left),
                    want,
                    "e {e0} → {e1}, rates {r0}, {r1}, b {b}, span {left}: θ {th}"
                );
                checked += 1;
            }
        }
        assert!(checked > 99_000);
        assert_eq!(crossing_units(0.2, 1.0, 1.0, 1.0, 0.1, 32), 0);
        assert_eq!(crossing_units(0.0, 0.0, 1.0, 3.0, 0.125, 32), 16);
    }

    /// With the joint's kinks absent the twin never splits a step, and the
    /// deflection piece stays put; with them, a run crosses the play both ways.
    #[test]
    fn the_joint_moves_between_its_pieces_only_across_the_play() {
        let mut p = RigParams::default();
        let mut twin = Twin::new(&p, 1).unwrap();
        let mut seen = [false; 3];
        for k in 0..2000 {
            let u = 0.3 * (k as f64 * 2.0 * std::f64::consts::PI * 5e-3).sin();
            twin.step(u);
            let e = twin.s[XR] - twin.s[XT];
            // The piece the integrator is on is the one the deflection lies in,
            // to within what one grid unit of motion can carry it past a kink.
            let slack = (twin.s[VR] - twin.s[VT]).abs() * twin.h / GRID as f64 + 1e-12;
            let g = twin.c.half_gap;
            match twin.piece {
                Piece::Inside => assert!(e.abs() <= g + slack, "{e} inside"),
                Piece::Above => assert!(e >= g - slack, "{e} above"),
                Piece::Below => assert!(e <= -g + slack, "{e} below"),
            }
            seen[twin.piece as usize] = true;
        }
        assert_eq!(seen, [true; 3], "a 5 Hz drive crosses the play both ways");
        p.joint.clearance_m = 0.0;
        let mut twin = Twin::new(&p, 1).unwrap();
        for k in 0..500 {
            twin.step(0.3 * (k as f64 * 0.03).sin());
            assert_eq!(twin.piece, Piece::Above);
        }
    }

    /// The measured acceleration is the sensed one through the analog filter: at
    /// a fine step (1000 sub-steps per tick) the twin's filter output after every
    /// sub-step equals a 2nd-order Butterworth at `anti_alias_hz` discretised
    /// here on its own (bilinear, at the sub-step rate) and fed the sensed
    /// acceleration at each sub-step's end; on both mountings of the
    /// accelerometer, through the play's kinks and the valve's nonlinearity.
    #[test]
    fn the_acceleration_filter_is_the_butterworth_of_the_sensed_acceleration() {
        for loc in [AccelLocation::Rod, AccelLocation::Table] {
            let mut p = RigParams::default();
            p.sensors.accelerometer = loc;
            p.simulation.substeps = 1000;
            let mut twin = Twin::new(&p, 1).unwrap();
            let wc = 2.0 * std::f64::consts::PI * p.sensors.anti_alias_hz;
            let k = 2.0 / twin.h;
            let a0 = k * k + std::f64::consts::SQRT_2 * wc * k + wc * wc;
            let a1 = (2.0 * wc * wc - 2.0 * k * k) / a0;
            let a2 = (k * k - std::f64::consts::SQRT_2 * wc * k + wc * wc) / a0;
            let b = wc * wc / a0;
            let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
            let (mut err, mut norm) = (0.0, 0.0);
            for tick in 0..400 {
                let t = tick as f64 * 1e-3;
                let u = 0.3 * (2.0 * std::f64::consts::PI * 40.5 * t).sin()
                    + 0.1 * (2.0 * std::f64::consts::PI * 173.0 * t).sin()
                    - 3.0 * twin.s[XT];
                for _ in 0..twin.substeps {
                    twin.substep(u);
                    let x = twin.sensed_accel(&twin.k_end);
                    let y = b * (x + 2.0 * x1 + x2) - a1 * y1 - a2 * y2;
                    (x2, x1, y2, y1) = (x1, x, y1, y);
                    err += (twin.aa.f[0] - y).powi(2);
                    norm += y * y;
                }
            }
            let rel = (err / norm).sqrt();
            println!("{loc:?}: the twin's filter against the bilinear one: {rel:.2e}");
            assert!(rel < 1e-5, "{loc:?}: {rel:.3e}");
        }
    }

    /// A sub-step is halved where the platform's velocity comes near zero and
    /// only there, and never on a rig without friction.
    #[test]
    fn the_sub_step_is_halved_only_near_a_friction_reversal() {
        let mut p = RigParams::default();
        let mut twin = Twin::new(&p, 1).unwrap();
        // At rest the velocity is zero: a reversal.
        assert!(twin.near_reversal(0.0));
        // Moving fast and not decelerating through zero within the sub-step: whole.
        let band = REVERSAL_BAND / twin.c.inv_veps;
        let mut moving = 0;
        for k in 0..400 {
            let u = 0.5 * (k as f64 * 2.0 * std::f64::consts::PI * 2e-3).sin();
            twin.step(u);
            let (v0, a) = (twin.s[VT], twin.k_end[VT]);
            let v1 = v0 + a * twin.h;
            let far = v0 * v1 > 0.0 && v0.abs().min(v1.abs()) >= band;
            assert_eq!(
                twin.near_reversal(twin.k_end_u),
                !far,
                "tick {k}: v {v0:.3e}"
            );
            moving += usize::from(far);
        }
        assert!(moving > 100, "{moving} ticks away from a reversal");
        p.friction.coulomb_n = 0.0;
        p.friction.static_n = 0.0;
        let twin = Twin::new(&p, 1).unwrap();
        assert!(!twin.near_reversal(0.0));
    }

    /// The step's matrices made on first use are the ones made up front: a twin
    /// that made all of them at construction and one that makes them as the
    /// kinks are crossed run bit for bit the same, and the second did make some
    /// on the way.
    #[test]
    fn matrices_made_on_first_use_change_nothing() {
        let p = RigParams::default();
        let mut lazy = Twin::new(&p, 7).unwrap();
        let mut eager = Twin::new(&p, 7).unwrap();
        for piece in [Piece::Inside, Piece::Above] {
            for j in 1..=GRID {
                eager.need_etd(piece, j);
            }
        }
        let before = lazy.etd_ready.iter().filter(|r| **r).count();
        // The whole sub-step and its half, and on the way the halves down to one
        // unit, on both pieces.
        assert_eq!(before, 12);
        let mut g = crate::noise::Gaussian::new(3);
        for k in 0..3000 {
            let u = 0.3 * (k as f64 * 0.07).sin() + 0.1 * g.sample();
            let (a, b) = (lazy.step(u), eager.step(u));
            assert_eq!(a.accel.to_bits(), b.accel.to_bits(), "tick {k}");
            assert_eq!(a.table_accel.to_bits(), b.table_accel.to_bits(), "tick {k}");
        }
        let made = lazy.etd_ready.iter().filter(|r| **r).count();
        assert!(made > before + 4, "only {made} of the matrices made");
    }

    /// The converters' rounding: to the nearest level, ties to even, clamped to
    /// the range.
    #[test]
    fn quantise_rounds_to_the_nearest_level() {
        let lsb = 2.0 / 4096.0;
        let mut g = crate::noise::Gaussian::new(5);
        for _ in 0..100_000 {
            let v = 0.4 * g.sample();
            let q = quantise(v, lsb, 1.0);
            let levels = v / lsb;
            assert_eq!(q, (levels.round() * lsb).clamp(-1.0, 1.0), "{v}");
            assert!((q - v).abs() <= 0.5 * lsb || q.abs() == 1.0);
        }
        assert_eq!(quantise(2.5 * lsb, lsb, 1.0), 2.0 * lsb);
        assert_eq!(quantise(3.5 * lsb, lsb, 1.0), 4.0 * lsb);
        assert_eq!(quantise(-2.5 * lsb, lsb, 1.0), -2.0 * lsb);
        assert_eq!(quantise(7.0, lsb, 1.0), 1.0);
        assert_eq!(quantise(-1e300, lsb, 1.0), -1.0);
        assert!(quantise(f64::NAN, lsb, 1.0).is_nan());
    }
}
