//! Linearisation of the twin (numeric Jacobian) and the analytic Merritt model.

use super::rig::RigParams;
use super::twin::{Coeffs, NSTATE, TwinState};
use crate::tf::{Domain, Zpk};
use crate::{C64, Error, Result};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

/// The twin linearised at an operating point: `ẋ = J x + B u`, with `u` the spool
/// reference (normalised command after the dead zone).
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// Number of states kept (8, or 10 with a specimen).
    pub n: usize,
    /// Jacobian, row-major n×n.
    pub jacobian: Vec<f64>,
    /// Input column.
    pub input: Vec<f64>,
    /// Eigenvalues of the Jacobian, rad/s.
    pub eigenvalues: Vec<C64>,
    /// Hydraulic natural frequency from the eigenvalues, rad/s.
    pub omega_h: f64,
    /// Hydraulic damping ratio from the eigenvalues.
    pub xi_h: f64,
    /// Working valve velocity gain, (m/s) per unit spool opening: the load-flow
    /// secant over ±5 % opening about the operating point, divided by Ap (beyond the
    /// underlap, where the valve works).
    pub kv: f64,
}

/// The paper's eq. 4 from Merritt's linearised coefficients at the operating point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MerrittModel {
    /// ωh = sqrt(βe·Ap²/m·(1/V_A + 1/V_B)) (= sqrt(4βe·Ap²/(Vt·m)) at mid-stroke), rad/s.
    pub omega_h: f64,
    /// ξh = Kce/Ap·sqrt(βe·m/Vt) + Bp/(4Ap)·sqrt(Vt/(βe·m)).
    pub xi_h: f64,
    /// Kv = Kq/Ap, (m/s) per unit spool opening.
    pub kv: f64,
    /// Flow gain Kq, m³/s per unit spool opening.
    pub kq: f64,
    /// Flow-pressure coefficient Kc, m³/(s·Pa).
    pub kc: f64,
    /// Total flow-pressure coefficient Kce = Kc + Ctp, m³/(s·Pa).
    pub kce: f64,
    /// Effective total volume, m³.
    pub vt: f64,
    /// Moving mass, kg.
    pub mass: f64,
}

impl MerrittModel {
    /// Eq. 4: `Kv / (s (s²/ωh² + 2ξh s/ωh + 1))`, from spool opening to displacement.
    pub fn displacement_tf(&self) -> Result<Zpk> {
        let w = self.omega_h;
        let z = self.xi_h;
        let wd = w * (1.0 - z * z).max(0.0).sqrt();
        let poles = vec![
            C64::new(0.0, 0.0),
            C64::new(-z * w, wd),
            C64::new(-z * w, -wd),
        ];
        Zpk::new(vec![], poles, self.kv * w * w, Domain::Continuous)
    }
}

fn states_used(p: &RigParams) -> usize {
    if p.specimen.mass_kg > 0.0 { NSTATE } else { 8 }
}

/// Operating point: rod position, velocity; friction's Coulomb part may be removed
/// (at rest it acts as a huge damper that hides the oil-column mode).
fn operating_state(c: &Coeffs, p: &RigParams, x: f64, v: f64) -> TwinState {
    let mut s = [0.0; NSTATE];
    s[0] = x;
    s[1] = v;
    s[2] = x;
    s[3] = v;
    let p0 = 0.5 * (p.hydraulics.supply_pa + p.hydraulics.tank_pa);
    s[4] = p0;
    s[5] = p0;
    // At constant velocity the spool sits where the load flow carries the motion.
    if v != 0.0 {
        let mut xv = 0.0;
        for _ in 0..60 {
            let d = c.deriv(&s_with(&s, xv), 0.0);
            let e = d[4];
            let h = 1e-7;
            let dp = c.deriv(&s_with(&s, xv + h), 0.0)[4];
            let slope = (dp - e) / h;
            if slope == 0.0 {
                break;
            }
            xv -= e / slope;
        }
        s[6] = xv;
    }
    s
}

fn s_with(s: &TwinState, xv: f64) -> TwinState {
    let mut t = *s;
    t[6] = xv;
    t
}

/// Linearises the twin at rod position `x` (m) and velocity `v` (m/s). With
/// `coulomb = false` the Coulomb/Stribeck friction is left out of the model.
pub fn linearise(params: &RigParams, x: f64, v: f64, coulomb: bool) -> Result<Linearisation> {
    params.validate()?;
    let mut p = params.clone();
    if !coulomb {
        p.friction.coulomb_n = 0.0;
        p.friction.static_n = 0.0;
    }
    let c = Coeffs::new(&p);
    let s0 = operating_state(&c, &p, x, v);
    let u0 = s0[6];
    let n = states_used(&p);
    // The spool column is a secant over ±5 % opening: the working flow gain, not the
    // doubled small-signal gain inside the underlap (±0.3 %), which the valve leaves
    // as soon as it moves the table.
    let scale = [1e-6, 1e-5, 1e-6, 1e-5, 1e2, 1e2, 0.05, 1e-4, 1e-6, 1e-5];
    let mut jac = vec![0.0; n * n];
    for k in 0..n {
        let mut a = s0;
        let mut b = s0;
        a[k] += scale[k];
        b[k] -= scale[k];
        let fa = c.deriv(&a, u0);
        let fb = c.deriv(&b, u0);
        for i in 0..n {
            jac[i * n + k] = (fa[i] - fb[i]) / (2.0 * scale[k]);
        }
    }
    let du = 1e-6;
    let fa = c.deriv(&s0, u0 + du);
    let fb = c.deriv(&s0, u0 - du);
    let input: Vec<f64> = (0..n).map(|i| (fa[i] - fb[i]) / (2.0 * du)).collect();
    let eigenvalues = eigenvalues(&jac, n)?;
    let m = merritt(params, x)?;
    // The oil-column pair: the complex pair closest to Merritt's ωh.
    let pair = eigenvalues
        .iter()
        .filter(|z| z.im > 0.0)
        .min_by(|a, b| {
            (a.norm() - m.omega_h)
                .abs()
                .total_cmp(&(b.norm() - m.omega_h).abs())
        })
        .copied()
        .ok_or_else(|| Error::NoConvergence {
            what: "linearisation",
            reason: "no oscillatory oil-column mode found".into(),
        })?;
    let omega_h = pair.norm();
    let xi_h = -pair.re / omega_h;
    // Valve velocity gain: load-flow secant with respect to the spool.
    let qa = |xv: f64| {
        let d = c.deriv(&s_with(&s0, xv), 0.0);
        let va = p.cylinder.dead_volume_m3 + p.piston_area() * (p.cylinder.half_stroke_m + x);
        // dpA = β/VA (QA − Ap v − ...): recover QA − Ap v − leakage.
        d[4] * va / p.hydraulics.bulk_modulus_pa
    };
    let h = 0.05;
    let kq = (qa(u0 + h) - qa(u0 - h)) / (2.0 * h);
    Ok(Linearisation {
        n,
        jacobian: jac,
        input,
        eigenvalues,
        omega_h,
        xi_h,
        kv: kq / p.piston_area(),
    })
}

/// Eigenvalues of a real n×n matrix (row-major): Parlett–Reinsch balancing, then
/// the real Schur form with a bounded number of iterations (never an endless loop).
pub fn eigenvalues(a: &[f64], n: usize) -> Result<Vec<C64>> {
    let mut m = DMatrix::from_row_slice(n, n, a);
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: "matrix",
            index: m.iter().position(|v| !v.is_finite()).unwrap_or(0),
        });
    }
    nalgebra::linalg::balancing::balance_parlett_reinsch(&mut m);
    let schur = nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 20_000).ok_or_else(|| {
        Error::NoConvergence {
            what: "eigenvalues",
            reason: "the Schur iteration did not converge".into(),
        }
    })?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// Merritt's analytic model at rod position `x` (null spool, balanced pressures).
pub fn merritt(params: &RigParams, x: f64) -> Result<MerrittModel> {
    params.validate()?;
    let p = params;
    let ap = p.piston_area();
    let va = p.cylinder.dead_volume_m3 + ap * (p.cylinder.half_stroke_m + x);
    let vb = p.cylinder.dead_volume_m3 + ap * (p.cylinder.half_stroke_m - x);
    if va <= 0.0 || vb <= 0.0 {
        return Err(Error::invalid("x", "lies beyond the end stops"));
    }
    let beta = p.hydraulics.bulk_modulus_pa;
    let m = p.moving_mass();
    let omega_h = (beta * ap * ap / m * (1.0 / va + 1.0 / vb)).sqrt();
    // Equivalent total volume with the same ωh: 4/Vt = 1/VA + 1/VB.
    let vt = 4.0 / (1.0 / va + 1.0 / vb);
    // Flow gain and pressure coefficient of the underlapped four-land valve at null,
    // P_A = P_B = (Ps + Pt)/2: each land sees Δp = (Ps − Pt)/2 and opening u0.
    let k = p.land_coefficient();
    let dp = 0.5 * (p.hydraulics.supply_pa - p.hydraulics.tank_pa);
    let u0 = p.valve.underlap;
    // Load flow Q_L = (Q_A − Q_B)/2. Beyond the underlap one land meters each side:
    // Kq = K·sqrt(Δp) (the working gain; within ±u0 both lands meter and it doubles).
    let kq = k * dp.sqrt();
    // ∂Q_L/∂P_L with P_A = P_0 + P_L/2, P_B = P_0 − P_L/2: −K·u0/(2·sqrt(Δp)).
    let kc = k * u0 / (2.0 * dp.sqrt());
    let ctp =
        p.hydraulics.internal_leakage_m3_per_s_pa + 0.5 * p.hydraulics.external_leakage_m3_per_s_pa;
    let kce = kc + ctp;
    let bp = p.friction.viscous_n_s_per_m;
    let xi_h = kce / ap * (beta * m / vt).sqrt() + bp / (4.0 * ap) * (vt / (beta * m)).sqrt();
    Ok(MerrittModel {
        omega_h,
        xi_h,
        kv: kq / ap,
        kq,
        kc,
        kce,
        vt,
        mass: m,
    })
}

impl Linearisation {
    /// Response of state `out` (0 = rod position, 1 = rod velocity, 2 = table
    /// position, 3 = table velocity, ...) to the spool reference at `f_hz`.
    pub fn state_response(&self, out: usize, f_hz: f64) -> Result<C64> {
        let n = self.n;
        let s = C64::new(0.0, 2.0 * PI * f_hz);
        let mut m = DMatrix::<C64>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = C64::new(-self.jacobian[i * n + j], 0.0);
            }
            m[(i, i)] += s;
        }
        let b = DVector::from_iterator(n, self.input.iter().map(|v| C64::new(*v, 0.0)));
        let x = m.lu().solve(&b).ok_or_else(|| Error::NoConvergence {
            what: "frequency response",
            reason: format!("singular at {f_hz} Hz"),
        })?;
        Ok(x[out])
    }
}
