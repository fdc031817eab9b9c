//! Three-variable control (TVC) of the table, the paper's §3.1.
//!
//! * **Reference generator** (eq. 5): `x_r = Gsig(s)·a_ref`, `Gsig = Kg/(s² + vg·s + dg)`,
//!   with `v_r = s·x_r` and the generator's own acceleration `a_g = s²·x_r` (equal to
//!   `a_ref` above the generator's corner). Discretised by the trapezoidal rule.
//! * **Velocity synthesis**: `v̂ = (ωc·s·x + a)/(s + ωc)`: low-passed derivative of the
//!   displacement plus high-passed integral of the acceleration, complementary at ωc.
//! * **Law**: `u = Kfd·(Krd·x_r + Krv·v_r + Kra·a_g) − (Kfd·x + Kfv·v̂ + Kfa·a)`, the
//!   valve command normalised to ±1 (= ± rated current), clamped there.
//!
//! Units (SI, not the paper's): Kfd in 1/m, Kfv in s/m, Kfa in s²/m (command per
//! displacement, velocity, acceleration); Krd dimensionless, Krv in s, Kra in s².
//! With eq. 6–7 the displacement loop becomes `x/x_r = 1/(s/ωr + 1)` (eq. 8).

use crate::{Error, Result};

/// The reference generator of eq. 5.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gsig {
    /// Kg (1 gives unit high-frequency gain from a_ref to a_g).
    pub kg: f64,
    /// vg, s⁻¹.
    pub vg: f64,
    /// dg, s⁻².
    pub dg: f64,
}

impl Gsig {
    /// As printed in the paper: Kg = 1, vg = 0.6, dg = 9.86 (ζ ≈ 0.096 at 0.5 Hz).
    pub const PAPER: Gsig = Gsig {
        kg: 1.0,
        vg: 0.6,
        dg: 9.86,
    };

    /// The same lab's 2013 form K/(s²/ω0² + 2ζ0·s/ω0 + 1) with ω0 = 3.14 rad/s and
    /// ζ0 = 0.6 (vg ≈ 3.77 s⁻¹): no lightly damped 0.5 Hz peak. (3.14 is the
    /// published ω0 in rad/s, not an approximation of π.)
    #[allow(clippy::approx_constant)]
    pub const DAMPED: Gsig = Gsig {
        kg: 1.0,
        vg: 2.0 * 0.6 * 3.14,
        dg: 3.14 * 3.14,
    };

    /// Damping ratio `vg / (2·sqrt(dg))`.
    pub fn damping(&self) -> f64 {
        self.vg / (2.0 * self.dg.sqrt())
    }

    /// Natural frequency `sqrt(dg)/(2π)`, Hz.
    pub fn natural_hz(&self) -> f64 {
        self.dg.sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// The generator's acceleration response `a_g/a_ref = Kg·s²/(s² + vg·s + dg)` as
    /// the TVC runs it (the trapezoidal rule is the bilinear transform), at `fs`.
    /// It has a double zero at z = 1: the loop seen from a_ref has no DC gain.
    pub fn acceleration_tf(&self, fs: f64) -> Result<crate::tf::Zpk> {
        use crate::tf::{Discretisation, Domain, Zpk, c2d_zpk};
        let w = self.dg.sqrt();
        let z = self.damping();
        let poles = if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            vec![crate::C64::new(-z * w, wd), crate::C64::new(-z * w, -wd)]
        } else {
            let s = (z * z - 1.0).sqrt();
            vec![
                crate::C64::new(-w * (z - s), 0.0),
                crate::C64::new(-w * (z + s), 0.0),
            ]
        };
        let zeros = vec![crate::C64::new(0.0, 0.0); 2];
        let c = Zpk::new(zeros, poles, self.kg, Domain::Continuous)?;
        c2d_zpk(&c, fs, Discretisation::Tustin { prewarp_hz: None })
    }

    fn validate(&self) -> Result<()> {
        for (n, v) in [
            ("gsig.kg", self.kg),
            ("gsig.vg", self.vg),
            ("gsig.dg", self.dg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    n,
                    format!("must be a positive number, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// TVC gains (SI units, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TvcGains {
    /// Displacement feedback Kfd, 1/m.
    pub kfd: f64,
    /// Velocity feedback Kfv, s/m.
    pub kfv: f64,
    /// Acceleration feedback Kfa, s²/m.
    pub kfa: f64,
    /// Displacement feedforward Krd.
    pub krd: f64,
    /// Velocity feedforward Krv, s.
    pub krv: f64,
    /// Acceleration feedforward Kra, s².
    pub kra: f64,
}

impl TvcGains {
    /// Eq. 6–7: gains that place the displacement loop at `(s/ωr + 1)(s²/ωnc² +
    /// 2ξnc·s/ωnc + 1)` and cancel the second-order factor with the feedforward, for a
    /// plant `Kv/(s(s²/ωh² + 2ξh·s/ωh + 1))` (eq. 4).
    pub fn analytic(
        omega_h: f64,
        xi_h: f64,
        kv: f64,
        omega_r: f64,
        omega_nc: f64,
        xi_nc: f64,
    ) -> Self {
        let kfd = omega_r * omega_nc * omega_nc / (kv * omega_h * omega_h);
        let kfv = kfd * (2.0 * xi_nc / omega_nc + 1.0 / omega_r) - 1.0 / kv;
        let kfa = kfd * (2.0 * xi_nc / (omega_r * omega_nc) + 1.0 / (omega_nc * omega_nc))
            - 2.0 * xi_h / (kv * omega_h);
        TvcGains {
            kfd,
            kfv,
            kfa,
            krd: 1.0,
            krv: 2.0 * xi_nc / omega_nc,
            kra: 1.0 / (omega_nc * omega_nc),
        }
    }

    /// A displacement loop alone: `Kfd` feedback, `Krd = 1`, every other gain zero
    /// (the conservative first loop of a new table, and the limits preview's).
    pub fn displacement_loop(kfd: f64) -> Self {
        TvcGains {
            kfd,
            kfv: 0.0,
            kfa: 0.0,
            krd: 1.0,
            krv: 0.0,
            kra: 0.0,
        }
    }

    fn validate(&self) -> Result<()> {
        for (n, v) in [
            ("kfd", self.kfd),
            ("kfv", self.kfv),
            ("kfa", self.kfa),
            ("krd", self.krd),
            ("krv", self.krv),
            ("kra", self.kra),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(n, "TVC gains must be finite numbers"));
            }
        }
        if self.kfd <= 0.0 {
            return Err(Error::invalid(
                "kfd",
                format!(
                    "the displacement gain must be positive (it closes the loop), got {}",
                    self.kfd
                ),
            ));
        }
        Ok(())
    }
}

/// Everything a TVC needs; made once, then [`Tvc::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TvcConfig {
    /// Gains.
    pub gains: TvcGains,
    /// Reference generator.
    pub gsig: Gsig,
    /// Crossover of the velocity synthesis ωc/(2π), Hz.
    pub velocity_crossover_hz: f64,
    /// Sample rate, Hz.
    pub fs: f64,
}

/// One TVC tick's outputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TvcOutput {
    /// Valve command, clamped to ±1.
    pub command: f64,
    /// True when the command was clamped.
    pub saturated: bool,
    /// Reference displacement x_r, m.
    pub x_ref: f64,
    /// Reference velocity v_r, m/s.
    pub v_ref: f64,
    /// Generator acceleration a_g, m/s².
    pub a_gen: f64,
    /// Synthesised velocity v̂, m/s.
    pub v_hat: f64,
}

/// TVC per-tick state. `step` allocates nothing and never panics.
///
/// Laid out by hand and aligned to a cache line, the state a tick reads and writes
/// first, the pairs at 16-byte offsets: no pair straddles two lines, and a pair
/// written whole by one tick is read back whole by the next. The compiler packs
/// numbers into SSE2 pairs where it likes; a wide load of what two narrow stores
/// wrote, or of a pair split across lines, defeats the processor's store
/// forwarding (measured: 13 ns a tick instead of 9, depending on where the
/// allocator had put the controller). The last displacement is kept negated for
/// the same reason (see the field).
#[derive(Debug, Clone)]
#[repr(C, align(64))]
pub struct Tvc {
    z: [f64; 2],
    // The generator's next state less the next sample's term, M z + N a_prev, made
    // at the end of each tick so that a tick reads its state as one pair.
    zp: [f64; 2],
    // The last tick's measurements: the displacement kept negated, so that the
    // velocity synthesis adds one and subtracts the other (`x − (−x_prev)` is
    // `x + x_prev` to the bit) and the compiler does not pack the two into one
    // wide load of what two narrow stores wrote.
    neg_x_prev: f64,
    xi: f64,
    am_prev: f64,
    started: bool,
    // Generator: z+ = M z + N (a + a_prev).
    m: [[f64; 2]; 2],
    n: [f64; 2],
    // Velocity synthesis: ξ+ = (c1 ξ + c2 (a + a_prev) − c3 (x + x_prev)).
    wc: f64,
    c1: f64,
    c2: f64,
    c3: f64,
    // d u / d a_ref: Kfd·(Krd·n0 + Krv·n1 + Kra·(Kg − vg·n1 − dg·n0)).
    c_a: f64,
    cfg: TvcConfig,
}

impl Tvc {
    /// Discretises the generator and the velocity synthesis at `cfg.fs`.
    pub fn new(cfg: TvcConfig) -> Result<Self> {
        cfg.gains.validate()?;
        cfg.gsig.validate()?;
        if !(cfg.fs.is_finite() && cfg.fs > 0.0) {
            return Err(Error::invalid(
                "fs",
                format!("must be positive, got {}", cfg.fs),
            ));
        }
        if !(cfg.velocity_crossover_hz.is_finite()
            && cfg.velocity_crossover_hz > 0.0
            && cfg.velocity_crossover_hz < cfg.fs / 2.0)
        {
            return Err(Error::invalid(
                "velocity_crossover_hz",
                format!("must lie in (0, {}) Hz", cfg.fs / 2.0),
            ));
        }
        let h = 1.0 / cfg.fs;
        let g = cfg.gsig;
        // (I − hA/2)^-1 (I + hA/2) with A = [[0, 1], [−dg, −vg]].
        let (a11, a12, a21, a22) = (1.0, -h / 2.0, g.dg * h / 2.0, 1.0 + g.vg * h / 2.0);
        let det = a11 * a22 - a12 * a21;
        let inv = [[a22 / det, -a12 / det], [-a21 / det, a11 / det]];
        let (b11, b12, b21, b22) = (1.0, h / 2.0, -g.dg * h / 2.0, 1.0 - g.vg * h / 2.0);
        let m = [
            [
                inv[0][0] * b11 + inv[0][1] * b21,
                inv[0][0] * b12 + inv[0][1] * b22,
            ],
            [
                inv[1][0] * b11 + inv[1][1] * b21,
                inv[1][0] * b12 + inv[1][1] * b22,
            ],
        ];
        let bb = g.kg * h / 2.0;
        let n = [inv[0][1] * bb, inv[1][1] * bb];
        let wc = 2.0 * std::f64::consts::PI * cfg.velocity_crossover_hz;
        let d = 1.0 + h * wc / 2.0;
        let k = cfg.gains;
        let c_a =
            k.kfd * (k.krd * n[0] + k.krv * n[1] + k.kra * (g.kg - g.vg * n[1] - g.dg * n[0]));
        Ok(Tvc {
            c_a,
            cfg,
            m,
            n,
            z: [0.0; 2],
            zp: [0.0; 2],
            wc,
            c1: (1.0 - h * wc / 2.0) / d,
            c2: h / 2.0 / d,
            c3: h / 2.0 * wc * wc / d,
            xi: 0.0,
            neg_x_prev: 0.0,
            am_prev: 0.0,
            started: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TvcConfig {
        &self.cfg
    }

    /// Replaces the gains bumplessly (the filters keep their state).
    pub fn set_gains(&mut self, gains: TvcGains) {
        self.cfg.gains = gains;
        let g = self.cfg.gsig;
        self.c_a = gains.kfd
            * (gains.krd * self.n[0]
                + gains.krv * self.n[1]
                + gains.kra * (g.kg - g.vg * self.n[1] - g.dg * self.n[0]));
    }

    /// `M z + N a`: the generator's state after `z`, less the next sample's term.
    #[inline(always)]
    fn advance(&self, z: [f64; 2], a: f64) -> [f64; 2] {
        [
            self.m[0][0] * z[0] + self.m[0][1] * z[1] + self.n[0] * a,
            self.m[1][0] * z[0] + self.m[1][1] * z[1] + self.n[1] * a,
        ]
    }

    /// One tick from the acceleration reference and the two measurements.
    #[inline(always)]
    pub fn step(&mut self, a_ref: f64, x_meas: f64, a_meas: f64) -> TvcOutput {
        // Bad numbers: hold the generator and synthesis, command zero (safety acts).
        if !(a_ref.is_finite() && x_meas.is_finite() && a_meas.is_finite()) {
            return TvcOutput {
                command: 0.0,
                saturated: true,
                x_ref: self.z[0],
                v_ref: self.z[1],
                ..TvcOutput::default()
            };
        }
        if !self.started {
            // Start from where the table is: the generator's displacement at the
            // measured one (at rest), so a table left off centre by an earlier run
            // is brought back by the generator's own smooth dynamics instead of a
            // displacement-error step on the first tick.
            self.started = true;
            self.neg_x_prev = -x_meas;
            self.am_prev = a_meas;
            self.xi = -self.wc * x_meas;
            self.z = [x_meas, 0.0];
            self.zp = self.advance(self.z, 0.0);
        }
        let g = self.cfg.gsig;
        let k = self.cfg.gains;
        // Everything that does not depend on a_ref first (a_ref is the last input to
        // arrive when an observer computes it in the same tick): the synthesised
        // velocity and the feedback; the generator's new state without this sample's
        // term was made at the end of the last tick.
        let [zp0, zp1] = self.zp;
        self.xi = self.c1 * self.xi + self.c2 * (a_meas + self.am_prev)
            - self.c3 * (x_meas - self.neg_x_prev);
        self.neg_x_prev = -x_meas;
        self.am_prev = a_meas;
        let v_hat = self.xi + self.wc * x_meas;
        let rest = k.kfd * ((k.krd - k.kra * g.dg) * zp0 + (k.krv - k.kra * g.vg) * zp1)
            - (k.kfd * x_meas + k.kfv * v_hat + k.kfa * a_meas);
        // Then a_ref enters linearly: u = rest + c_a·a_ref.
        let u = rest + self.c_a * a_ref;
        let z0 = zp0 + self.n[0] * a_ref;
        let z1 = zp1 + self.n[1] * a_ref;
        self.z = [z0, z1];
        self.zp = self.advance(self.z, a_ref);
        let a_gen = g.kg * a_ref - g.vg * z1 - g.dg * z0;
        let command = u.clamp(-1.0, 1.0);
        TvcOutput {
            command,
            saturated: command != u,
            x_ref: z0,
            v_ref: z1,
            a_gen,
            v_hat,
        }
    }

    /// Clears every state.
    pub fn reset(&mut self) {
        self.z = [0.0; 2];
        self.zp = [0.0; 2];
        self.xi = 0.0;
        self.neg_x_prev = 0.0;
        self.am_prev = 0.0;
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_left_off_centre_is_brought_back_smoothly() {
        // An earlier run left the table 5 mm off centre. The first command is not
        // a displacement-error step (Kfd·5 mm = 0.61 of full scale here), and the
        // generator's displacement returns from 5 mm to the centre with its own
        // dynamics, its acceleration never beyond dg·x0.
        let gsig = Gsig::DAMPED;
        let mut tvc = Tvc::new(TvcConfig {
            gains: TvcGains::displacement_loop(122.0),
            gsig,
            velocity_crossover_hz: 5.0,
            fs: 1000.0,
        })
        .unwrap();
        let x0 = 0.005;
        let first = tvc.step(0.0, x0, 0.0);
        assert!(
            first.command.abs() < 1e-3,
            "first command {}",
            first.command
        );
        assert!((first.x_ref - x0).abs() < 1e-5 * x0, "{}", first.x_ref);
        let mut peak_gen: f64 = 0.0;
        let mut x = first.x_ref;
        for _ in 0..5000 {
            let o = tvc.step(0.0, x, 0.0);
            peak_gen = peak_gen.max(o.a_gen.abs());
            x = o.x_ref;
        }
        assert!(x.abs() < 0.01 * x0, "still {x} m off after 5 s");
        assert!(peak_gen <= gsig.dg * x0 * 1.001, "{peak_gen}");
    }

    #[test]
    fn analytic_gains_place_the_loop_poles() {
        // Closed loop of eq. 4 with the eq. 6 feedback: denominator
        // s³/ωh² + s²(2ξh/ωh + Kv·Kfa) + s(1 + Kv·Kfv) + Kv·Kfd must equal
        // Kv·Kfd·(s/ωr + 1)(s²/ωnc² + 2ξnc s/ωnc + 1).
        let (wh, xh, kv, wr, wn, xn) = (201.0, 0.05, 0.58, 377.0, 221.0, 0.7);
        let g = TvcGains::analytic(wh, xh, kv, wr, wn, xn);
        let got = [
            1.0 / (wh * wh),
            2.0 * xh / wh + kv * g.kfa,
            1.0 + kv * g.kfv,
            kv * g.kfd,
        ];
        let k = kv * g.kfd;
        let want = [
            k / (wr * wn * wn),
            k * (2.0 * xn / (wr * wn) + 1.0 / (wn * wn)),
            k * (1.0 / wr + 2.0 * xn / wn),
            k,
        ];
        for (a, b) in got.iter().zip(want) {
            assert!((a - b).abs() < 1e-12 * b.abs());
        }
        assert!((g.krv - 2.0 * xn / wn).abs() < 1e-15 && (g.kra - 1.0 / (wn * wn)).abs() < 1e-18);
    }

    #[test]
    fn generator_double_integrates_above_its_corner() {
        // A 10 Hz sine of acceleration A gives a displacement of amplitude A/ω².
        let cfg = TvcConfig {
            gains: TvcGains::displacement_loop(1.0),
            gsig: Gsig::PAPER,
            velocity_crossover_hz: 5.0,
            fs: 1000.0,
        };
        let mut t = Tvc::new(cfg).unwrap();
        let w = 2.0 * std::f64::consts::PI * 10.0;
        // The 10 Hz Fourier component over the last 5 s (the generator's lightly
        // damped 0.5 Hz transient is orthogonal to it over whole periods).
        let (mut c, mut s) = (0.0, 0.0);
        for k in 0..20_000 {
            let tt = k as f64 / 1000.0;
            let o = t.step((w * tt).sin(), 0.0, 0.0);
            if k >= 15_000 {
                c += o.x_ref * (w * tt).cos();
                s += o.x_ref * (w * tt).sin();
            }
        }
        let amp = 2.0 * c.hypot(s) / 5000.0;
        let want = 1.0 / (w * w - Gsig::PAPER.dg).hypot(w * Gsig::PAPER.vg);
        assert!((amp - want).abs() < 2e-3 * want, "{amp} vs {want}");
    }

    #[test]
    fn regrouped_law_equals_the_textbook_form() {
        // u = Kfd(Krd x_r + Krv v_r + Kra a_g) − (Kfd x + Kfv v̂ + Kfa a), recomputed
        // from the outputs, against the command of the regrouped step.
        let gains = TvcGains {
            kfd: 120.0,
            kfv: 0.3,
            kfa: 0.007,
            krd: 1.0,
            krv: 0.006,
            kra: 4e-5,
        };
        let mut t = Tvc::new(TvcConfig {
            gains,
            gsig: Gsig::DAMPED,
            velocity_crossover_hz: 5.0,
            fs: 1000.0,
        })
        .unwrap();
        for k in 0..3000 {
            let tt = k as f64 / 1000.0;
            let (r, x, a) = (
                3.0 * (7.0 * tt).sin(),
                1e-3 * (5.0 * tt).cos(),
                0.5 * (9.0 * tt).sin(),
            );
            let o = t.step(r, x, a);
            let want = gains.kfd
                * (gains.krd * o.x_ref + gains.krv * o.v_ref + gains.kra * o.a_gen)
                - (gains.kfd * x + gains.kfv * o.v_hat + gains.kfa * a);
            assert!(
                (o.command - want.clamp(-1.0, 1.0)).abs() < 1e-12,
                "{} vs {want}",
                o.command
            );
        }
    }

    #[test]
    fn velocity_synthesis_is_exact_for_consistent_signals() {
        let cfg = TvcConfig {
            gains: TvcGains::displacement_loop(1.0),
            gsig: Gsig::DAMPED,
            velocity_crossover_hz: 5.0,
            fs: 1000.0,
        };
        let mut t = Tvc::new(cfg).unwrap();
        let w = 2.0 * std::f64::consts::PI * 3.0;
        let mut worst: f64 = 0.0;
        for k in 0..5000 {
            let tt = k as f64 / 1000.0;
            let o = t.step(0.0, (w * tt).sin(), -w * w * (w * tt).sin());
            if k > 2000 {
                worst = worst.max((o.v_hat - w * (w * tt).cos()).abs());
            }
        }
        assert!(worst < 1e-3 * w, "{worst}");
    }
}
