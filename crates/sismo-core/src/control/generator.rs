//! The regularised inverse of the TVC's reference generator.
//!
//! TVC does not track its acceleration reference `a_ref`: it tracks the generator's
//! output `a_g = Gsig·a_ref`, `Gsig(s) = Kg·s²/(s² + vg·s + dg)` (eq. 5), a second-order
//! high-pass whose phase lead still acts an octave or two above its corner
//! (17.7° at 2 Hz for the damped default). A feedforward identified from `a_g`
//! onwards leaves that high-pass in the loop. Putting `Gsig⁻¹` after the feedforward
//! takes it out; `Gsig⁻¹` has a double pole at DC (it double-integrates), so it is
//! regularised below a corner `fc`:
//!
//! ```text
//! R(s) = (s² + vg·s + dg) / (Kg·(s² + 2ζc·ωc·s + ωc²)),   ωc = 2π·fc
//! Gsig·R = s² / (s² + 2ζc·ωc·s + ωc²)
//! ```
//!
//! The effective generator `Gsig·R` is again a generator of the eq. 5 form (Kg = 1,
//! vg = 2ζc·ωc, dg = ωc²), so the TVC's displacement and velocity references are the
//! double and single integrals of what it is asked to track, high-passed at `fc`
//! instead of at the generator's corner — consistent with the acceleration by
//! construction — and the limits preview checks them by running that effective
//! generator ([`GeneratorInverseSpec::effective`]).
//!
//! `R` is discretised with the bilinear transform, as the TVC runs `Gsig`, so the
//! product is exactly the bilinear transform of the effective generator.

use super::Gsig;
use crate::{Error, Result};

/// How the generator is inverted: the corner and damping of the regularisation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeneratorInverseSpec {
    /// Corner fc below which the inverse stops integrating, Hz.
    pub corner_hz: f64,
    /// Damping ζc of the regularisation.
    pub damping: f64,
}

impl Default for GeneratorInverseSpec {
    /// 0.1 Hz, ζ = 1/√2 (Butterworth): 4° of phase lead left at 2 Hz, where
    /// the damped generator had 17.7°, and long-period motion restored down to
    /// 0.1 Hz, which the limits preview checks against the stroke.
    fn default() -> Self {
        GeneratorInverseSpec {
            corner_hz: 0.1,
            damping: std::f64::consts::FRAC_1_SQRT_2,
        }
    }
}

impl GeneratorInverseSpec {
    /// The effective generator `Gsig·R`: what the TVC tracks once `R` precedes it.
    pub fn effective(&self) -> Gsig {
        let wc = 2.0 * std::f64::consts::PI * self.corner_hz;
        Gsig {
            kg: 1.0,
            vg: 2.0 * self.damping * wc,
            dg: wc * wc,
        }
    }

    /// Checks the corner (positive, below a tenth of the rate) and the damping.
    pub fn validate(&self, fs: f64) -> Result<()> {
        if !(self.corner_hz.is_finite() && self.corner_hz > 0.0 && self.corner_hz < 0.1 * fs) {
            return Err(Error::invalid(
                "generator_inverse.corner_hz",
                format!("must lie in (0, {}) Hz, got {}", 0.1 * fs, self.corner_hz),
            ));
        }
        if !(self.damping.is_finite() && self.damping > 0.0) {
            return Err(Error::invalid(
                "generator_inverse.damping",
                format!("must be positive, got {}", self.damping),
            ));
        }
        Ok(())
    }
}

/// `R(z)` as one biquad (transposed direct form II). `step` allocates nothing and
/// never panics; a non-finite input leaves the state alone and gives zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneratorInverse {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

/// The bilinear transform of `(n2·s² + n1·s + n0)/(d2·s² + d1·s + d0)` at `fs`:
/// numerator and denominator in descending powers of z, normalised so that the
/// denominator's leading coefficient is 1 (returned without it).
fn bilinear2(n: [f64; 3], d: [f64; 3], fs: f64) -> ([f64; 3], [f64; 2]) {
    let k = 2.0 * fs;
    let k2 = k * k;
    let map = |c: [f64; 3]| {
        [
            c[0] * k2 + c[1] * k + c[2],
            2.0 * (c[2] - c[0] * k2),
            c[0] * k2 - c[1] * k + c[2],
        ]
    };
    let (bn, bd) = (map(n), map(d));
    (
        [bn[0] / bd[0], bn[1] / bd[0], bn[2] / bd[0]],
        [bd[1] / bd[0], bd[2] / bd[0]],
    )
}

impl GeneratorInverse {
    /// `R` for the generator `gsig` at `fs`.
    pub fn new(gsig: Gsig, spec: GeneratorInverseSpec, fs: f64) -> Result<Self> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be positive, got {fs}")));
        }
        spec.validate(fs)?;
        for (n, v) in [
            ("gsig.kg", gsig.kg),
            ("gsig.vg", gsig.vg),
            ("gsig.dg", gsig.dg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(n, format!("must be positive, got {v}")));
            }
        }
        let e = spec.effective();
        let (b, a) = bilinear2(
            [1.0 / gsig.kg, gsig.vg / gsig.kg, gsig.dg / gsig.kg],
            [1.0, e.vg, e.dg],
            fs,
        );
        Ok(GeneratorInverse { b, a, s: [0.0; 2] })
    }

    /// The biquad as a normalised SOS section `[b0, b1, b2, a1, a2]`: a
    /// [`crate::filter::SosFilter`] section computes exactly what [`Self::step`]
    /// does for a finite input.
    pub fn section(&self) -> [f64; 5] {
        [self.b[0], self.b[1], self.b[2], self.a[0], self.a[1]]
    }

    /// One sample: the acceleration reference that makes the generator put out the
    /// high-passed `u`.
    #[inline]
    pub fn step(&mut self, u: f64) -> f64 {
        if !u.is_finite() {
            return 0.0;
        }
        let y = self.b[0] * u + self.s[0];
        self.s[0] = self.b[1] * u - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * u - self.a[1] * y;
        y
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.s = [0.0; 2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Tvc, TvcConfig, TvcGains};

    /// The effective generator as its own biquad, for comparison.
    fn effective_biquad(spec: GeneratorInverseSpec, fs: f64) -> impl FnMut(f64) -> f64 {
        let e = spec.effective();
        let (b, a) = bilinear2([1.0, 0.0, 0.0], [1.0, e.vg, e.dg], fs);
        let mut s = [0.0; 2];
        move |u| {
            let y = b[0] * u + s[0];
            s[0] = b[1] * u - a[0] * y + s[1];
            s[1] = b[2] * u - a[1] * y;
            y
        }
    }

    #[test]
    fn the_tvc_generator_after_the_inverse_is_the_effective_high_pass() {
        let fs = 1000.0;
        for gsig in [Gsig::DAMPED, Gsig::PAPER] {
            let spec = GeneratorInverseSpec::default();
            let mut r = GeneratorInverse::new(gsig, spec, fs).unwrap();
            let mut tvc = Tvc::new(TvcConfig {
                gains: TvcGains::displacement_loop(50.0),
                gsig,
                velocity_crossover_hz: 5.0,
                fs,
            })
            .unwrap();
            let mut eff = effective_biquad(spec, fs);
            let mut worst: f64 = 0.0;
            let mut peak: f64 = 0.0;
            let mut seed = 12345u64;
            for _ in 0..20_000 {
                // A deterministic pseudo-random input.
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                let u = ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10.0;
                let o = tvc.step(r.step(u), 0.0, 0.0);
                let want = eff(u);
                worst = worst.max((o.a_gen - want).abs());
                peak = peak.max(want.abs());
            }
            assert!(worst <= 1e-9 * peak, "{gsig:?}: {worst} of {peak}");
        }
    }

    #[test]
    fn in_band_motion_is_tracked_with_its_own_displacement() {
        // A 2 Hz sine of 1 m/s²: the generator alone leads it by 17.7°; after the
        // inverse the lead is that of a 0.1 Hz Butterworth high-pass, 4.05°, and the
        // displacement reference is the sine's own, −a/ω².
        let fs = 1000.0;
        let f = 2.0;
        let w = 2.0 * std::f64::consts::PI * f;
        let spec = GeneratorInverseSpec::default();
        let mut r = GeneratorInverse::new(Gsig::DAMPED, spec, fs).unwrap();
        let mut tvc = Tvc::new(TvcConfig {
            gains: TvcGains::displacement_loop(50.0),
            gsig: Gsig::DAMPED,
            velocity_crossover_hz: 5.0,
            fs,
        })
        .unwrap();
        let n = 60_000;
        let (mut c, mut s, mut xc, mut xs) = (0.0, 0.0, 0.0, 0.0);
        for k in 0..n {
            let t = k as f64 / fs;
            let o = tvc.step(r.step((w * t).sin()), 0.0, 0.0);
            if k >= n - 10_000 {
                c += o.a_gen * (w * t).cos();
                s += o.a_gen * (w * t).sin();
                xc += o.x_ref * (w * t).cos();
                xs += o.x_ref * (w * t).sin();
            }
        }
        let lead = c.atan2(s).to_degrees();
        let ratio = (c.hypot(s) / 5000.0, xc.hypot(xs) / 5000.0 * w * w);
        let fr = f / spec.corner_hz;
        let want = (2.0 * spec.damping * fr).atan2(fr * fr - 1.0).to_degrees();
        assert!((lead - want).abs() < 0.05, "lead {lead}°, want {want}°");
        assert!(
            (ratio.0 - 1.0).abs() < 1e-3 && (ratio.1 - 1.0).abs() < 1e-3,
            "{ratio:?}"
        );
    }

    #[test]
    fn at_the_corner_the_loop_has_the_butterworth_gain_and_phase() {
        // The product of the TVC's discrete generator and R, evaluated on the unit
        // circle, against the continuous high-pass s²/(s² + 2ζωc·s + ωc²): at the
        // corner its gain is 1/(2ζ) and it leads by 90°; an octave above,
        // 4/sqrt(9 + 16ζ²). (The bilinear transform's warping is 1e-7 here.)
        let fs = 1000.0;
        let spec = GeneratorInverseSpec::default();
        let r = GeneratorInverse::new(Gsig::DAMPED, spec, fs).unwrap();
        let g = Gsig::DAMPED.acceleration_tf(fs).unwrap();
        for (f, gain, lead_deg) in [
            (spec.corner_hz, 1.0 / (2.0 * spec.damping), 90.0),
            (
                2.0 * spec.corner_hz,
                4.0 / (9.0 + 16.0 * spec.damping * spec.damping).sqrt(),
                (4.0 * spec.damping).atan2(3.0).to_degrees(),
            ),
        ] {
            let z = crate::C64::from_polar(1.0, 2.0 * std::f64::consts::PI * f / fs);
            let rz = (r.b[0] * z * z + r.b[1] * z + r.b[2]) / (z * z + r.a[0] * z + r.a[1]);
            let h = g.eval(z) * rz;
            assert!(
                (h.norm() / gain - 1.0).abs() < 1e-5,
                "{f} Hz: |H| {} vs {gain}",
                h.norm()
            );
            let lead = h.arg().to_degrees();
            assert!(
                (lead - lead_deg).abs() < 1e-3,
                "{f} Hz: lead {lead}° vs {lead_deg}°"
            );
        }
    }

    #[test]
    fn bad_numbers_are_refused_or_held() {
        let fs = 1000.0;
        for spec in [
            GeneratorInverseSpec {
                corner_hz: 0.0,
                damping: 0.7,
            },
            GeneratorInverseSpec {
                corner_hz: 200.0,
                damping: 0.7,
            },
            GeneratorInverseSpec {
                corner_hz: 0.1,
                damping: f64::NAN,
            },
        ] {
            assert!(
                GeneratorInverse::new(Gsig::DAMPED, spec, fs).is_err(),
                "{spec:?}"
            );
        }
        let mut r =
            GeneratorInverse::new(Gsig::DAMPED, GeneratorInverseSpec::default(), fs).unwrap();
        let y1 = r.step(1.0);
        let mut r2 = r;
        assert_eq!(r2.step(f64::NAN), 0.0);
        assert_eq!(r2, r);
        assert!(y1.is_finite());
    }
}
