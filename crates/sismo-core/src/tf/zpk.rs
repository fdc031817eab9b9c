//! Zero-pole-gain and polynomial transfer functions.

use super::Domain;
use crate::poly::{poly_from_roots, polyval_c, roots};
use crate::{C64, Error, Result};

/// A transfer function as zeros, poles and gain: `k · Π(x − zᵢ) / Π(x − pᵢ)`.
///
/// The gain is that of `scipy.signal.zpk2tf`: the ratio of the leading coefficients,
/// not the DC gain. Complex zeros and poles come in conjugate pairs (the model is real).
#[derive(Debug, Clone, PartialEq)]
pub struct Zpk {
    /// Zeros.
    pub zeros: Vec<C64>,
    /// Poles.
    pub poles: Vec<C64>,
    /// Gain `k` (leading-coefficient ratio).
    pub gain: f64,
    /// Continuous, or discrete with its sample rate.
    pub domain: Domain,
}

/// A transfer function as two polynomials in descending powers of `s` or `z`.
///
/// The denominator is stored monic (leading coefficient 1), as scipy normalises it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tf {
    /// Numerator, descending powers.
    pub num: Vec<f64>,
    /// Denominator, descending powers, monic.
    pub den: Vec<f64>,
    /// Continuous, or discrete with its sample rate.
    pub domain: Domain,
}

fn check_roots(what: &'static str, r: &[C64]) -> Result<()> {
    for (i, v) in r.iter().enumerate() {
        if !(v.re.is_finite() && v.im.is_finite()) {
            return Err(Error::NonFinite { what, index: i });
        }
    }
    Ok(())
}

impl Zpk {
    /// Builds a zpk model, checking that every number is finite and the sample rate valid.
    ///
    /// ```
    /// use sismo_core::tf::{Domain, Zpk};
    /// use sismo_core::C64;
    /// let h = Zpk::new(vec![], vec![C64::new(0.5, 0.0)], 0.5, Domain::discrete(1000.0)).unwrap();
    /// assert!((h.dc_gain().unwrap() - 1.0).abs() < 1e-15);
    /// ```
    pub fn new(zeros: Vec<C64>, poles: Vec<C64>, gain: f64, domain: Domain) -> Result<Self> {
        domain.validate()?;
        check_roots("zeros", &zeros)?;
        check_roots("poles", &poles)?;
        if !gain.is_finite() {
            return Err(Error::NonFinite {
                what: "gain",
                index: 0,
            });
        }
        Ok(Zpk {
            zeros,
            poles,
            gain,
            domain,
        })
    }

    /// Value at a complex point `x` (s or z).
    pub fn eval(&self, x: C64) -> C64 {
        let mut h = C64::new(self.gain, 0.0);
        for &z in &self.zeros {
            h *= x - z;
        }
        for &p in &self.poles {
            h /= x - p;
        }
        h
    }

    /// Frequency response at frequencies in Hz.
    pub fn freq_response(&self, f_hz: &[f64]) -> Vec<C64> {
        f_hz.iter()
            .map(|&f| self.eval(self.domain.point(f)))
            .collect()
    }

    /// Expanded polynomial form.
    pub fn to_tf(&self) -> Tf {
        let num: Vec<f64> = poly_from_roots(&self.zeros)
            .iter()
            .map(|v| v * self.gain)
            .collect();
        Tf {
            num,
            den: poly_from_roots(&self.poles),
            domain: self.domain,
        }
    }

    /// Number of poles minus number of zeros (negative for an improper model).
    pub fn relative_degree(&self) -> isize {
        self.poles.len() as isize - self.zeros.len() as isize
    }

    /// True if every pole is strictly stable (inside the unit circle, or in the open
    /// left half plane).
    pub fn is_stable(&self) -> bool {
        self.poles.iter().all(|&p| self.domain.is_stable_root(p))
    }

    /// DC gain, `H(0)` or `H(1)`; `None` if a pole sits exactly there.
    pub fn dc_gain(&self) -> Option<f64> {
        let x = self.domain.dc_point();
        if self.poles.contains(&x) {
            return None;
        }
        let h = self.eval(x);
        h.re.is_finite().then_some(h.re)
    }

    /// Splits the zeros into an acceptable factor and an unacceptable one.
    ///
    /// A discrete zero is unacceptable when `|z| ≥ radius` (use 1.0 for the
    /// non-minimum-phase zeros; a value below 1 also moves lightly damped zeros near
    /// the circle). A continuous zero is unacceptable when `Re z ≥ -radius_margin`,
    /// with `radius` read as that margin. Returns `(minimum_phase, unacceptable)`
    /// where `minimum_phase` keeps the gain and all poles, `unacceptable` is the monic
    /// polynomial factor `Π(x − zᵤ)` (gain 1, no poles), and their product is `self`.
    pub fn split_zeros(&self, radius: f64) -> (Zpk, Zpk) {
        let bad = |z: &C64| match self.domain {
            Domain::Discrete { .. } => z.norm() >= radius,
            Domain::Continuous => z.re >= -radius,
        };
        let (nmp, mp): (Vec<C64>, Vec<C64>) = self.zeros.iter().partition(|z| bad(z));
        (
            Zpk {
                zeros: mp,
                poles: self.poles.clone(),
                gain: self.gain,
                domain: self.domain,
            },
            Zpk {
                zeros: nmp,
                poles: Vec::new(),
                gain: 1.0,
                domain: self.domain,
            },
        )
    }

    /// The non-minimum-phase zeros: `|z| ≥ 1` (discrete) or `Re z ≥ 0` (continuous).
    pub fn nmp_zeros(&self) -> Vec<C64> {
        let r = match self.domain {
            Domain::Discrete { .. } => 1.0,
            Domain::Continuous => 0.0,
        };
        self.split_zeros(r).1.zeros
    }

    /// Series connection `self · other` (same domain required).
    pub fn series(&self, other: &Zpk) -> Result<Zpk> {
        if self.domain != other.domain {
            return Err(Error::invalid(
                "domain",
                format!(
                    "cannot connect a model in {:?} with one in {:?}",
                    self.domain, other.domain
                ),
            ));
        }
        let mut zeros = self.zeros.clone();
        zeros.extend_from_slice(&other.zeros);
        let mut poles = self.poles.clone();
        poles.extend_from_slice(&other.poles);
        Ok(Zpk {
            zeros,
            poles,
            gain: self.gain * other.gain,
            domain: self.domain,
        })
    }

    /// Removes zeros and poles at exactly the same place (for example the origin
    /// pairs that padding to sections creates).
    pub fn cancel_exact(&self) -> Zpk {
        let mut zeros = self.zeros.clone();
        let mut poles = Vec::with_capacity(self.poles.len());
        for &p in &self.poles {
            if let Some(i) = zeros.iter().position(|&z| z == p) {
                zeros.swap_remove(i);
            } else {
                poles.push(p);
            }
        }
        Zpk {
            zeros,
            poles,
            gain: self.gain,
            domain: self.domain,
        }
    }
}

impl Tf {
    /// Builds a polynomial model (descending powers), trimming leading zeros and
    /// normalising the denominator to be monic.
    ///
    /// ```
    /// use sismo_core::tf::{Domain, Tf};
    /// let h = Tf::new(vec![0.0, 2.0], vec![2.0, -1.0], Domain::discrete(100.0)).unwrap();
    /// assert_eq!(h.num, vec![1.0]);
    /// assert_eq!(h.den, vec![1.0, -0.5]);
    /// ```
    pub fn new(num: Vec<f64>, den: Vec<f64>, domain: Domain) -> Result<Self> {
        domain.validate()?;
        crate::error::ensure_finite("numerator", &num)?;
        crate::error::ensure_finite("denominator", &den)?;
        let den = trim(den);
        if den.is_empty() {
            return Err(Error::invalid(
                "denominator",
                "is empty or all zero: a transfer function needs a nonzero denominator",
            ));
        }
        let mut num = trim(num);
        if num.is_empty() {
            num.push(0.0);
        }
        let lead = den[0];
        Ok(Tf {
            num: num.iter().map(|v| v / lead).collect(),
            den: den.iter().map(|v| v / lead).collect(),
            domain,
        })
    }

    /// A discrete model from coefficient arrays in powers of z⁻¹ (scipy's `b, a`,
    /// MATLAB's `filter(b, a, x)`). The shorter array is padded with trailing zeros,
    /// which makes the two readings (z⁻¹ and descending z) coincide.
    pub fn from_z_inverse(b: &[f64], a: &[f64], fs: f64) -> Result<Self> {
        let n = b.len().max(a.len());
        let mut bb = b.to_vec();
        bb.resize(n, 0.0);
        let mut aa = a.to_vec();
        aa.resize(n, 0.0);
        if aa.first().is_none_or(|v| *v == 0.0) {
            return Err(Error::invalid(
                "denominator",
                "a[0] (the z⁰ coefficient of A(z⁻¹)) must be nonzero",
            ));
        }
        Tf::new(bb, aa, Domain::discrete(fs))
    }

    /// Value at a complex point.
    pub fn eval(&self, x: C64) -> C64 {
        polyval_c(&self.num, x) / polyval_c(&self.den, x)
    }

    /// Frequency response at frequencies in Hz.
    pub fn freq_response(&self, f_hz: &[f64]) -> Vec<C64> {
        f_hz.iter()
            .map(|&f| self.eval(self.domain.point(f)))
            .collect()
    }

    /// Factored form: zeros and poles from the polynomial roots.
    pub fn to_zpk(&self) -> Zpk {
        let gain = self.num[0] / self.den[0];
        let zeros = if gain == 0.0 {
            Vec::new()
        } else {
            roots(&self.num)
        };
        Zpk {
            zeros,
            poles: roots(&self.den),
            gain,
            domain: self.domain,
        }
    }

    /// True if deg num ≤ deg den.
    pub fn is_proper(&self) -> bool {
        self.num.len() <= self.den.len()
    }
}

fn trim(v: Vec<f64>) -> Vec<f64> {
    match v.iter().position(|&x| x != 0.0) {
        Some(i) => v[i..].to_vec(),
        None => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tf_zpk_round_trip() {
        let tf = Tf::new(
            vec![2.0, -1.0, 0.3],
            vec![1.0, -1.2, 0.5, -0.1],
            Domain::discrete(1000.0),
        )
        .unwrap();
        let back = tf.to_zpk().to_tf();
        for (a, b) in tf.num.iter().zip(&back.num) {
            assert!((a - b).abs() < 1e-14);
        }
        for (a, b) in tf.den.iter().zip(&back.den) {
            assert!((a - b).abs() < 1e-14);
        }
        let f = [0.0, 10.0, 123.0, 499.0];
        for (a, b) in tf
            .freq_response(&f)
            .iter()
            .zip(tf.to_zpk().freq_response(&f))
        {
            assert!((a - b).norm() < 1e-12 * a.norm());
        }
    }

    #[test]
    fn split_keeps_the_product() {
        let h = Zpk::new(
            vec![C64::new(7.337, 0.0), C64::new(0.92, 0.0)],
            vec![C64::new(0.5, 0.1), C64::new(0.5, -0.1)],
            -0.3,
            Domain::discrete(1000.0),
        )
        .unwrap();
        let (mp, nmp) = h.split_zeros(1.0);
        assert_eq!(nmp.zeros, vec![C64::new(7.337, 0.0)]);
        let prod = mp.series(&nmp).unwrap();
        let x = C64::new(0.3, 0.7);
        assert!((prod.eval(x) - h.eval(x)).norm() < 1e-14 * h.eval(x).norm());
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(Tf::new(vec![1.0], vec![0.0, 0.0], Domain::Continuous).is_err());
        assert!(Tf::new(vec![f64::NAN], vec![1.0], Domain::Continuous).is_err());
        assert!(Tf::new(vec![1.0], vec![1.0], Domain::discrete(0.0)).is_err());
        assert!(Zpk::new(vec![], vec![], f64::INFINITY, Domain::Continuous).is_err());
    }
}
