//! Real polynomials in descending powers and their roots.
//!
//! Coefficients are stored highest power first, as `numpy.polyval` takes them:
//! `[a0, a1, ..., an]` is `a0·xⁿ + a1·xⁿ⁻¹ + … + an`.
//!
//! Root finding uses the Aberth–Ehrlich simultaneous iteration rather than the
//! eigenvalues of a companion matrix: general non-symmetric eigen solvers can loop
//! forever on the shift matrices that pure delays produce. Roots at zero (trailing
//! zero coefficients) are stripped exactly before iterating, every root is polished
//! by Newton steps on the original polynomial, and the roots of a real polynomial are
//! returned as exact conjugate pairs.

use crate::C64;

/// A real polynomial, coefficients in descending powers. Never empty; leading
/// zeros are trimmed on construction (the zero polynomial is `[0.0]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Poly {
    c: Vec<f64>,
}

impl Poly {
    /// Builds a polynomial from coefficients in descending powers, trimming leading zeros.
    ///
    /// ```
    /// use sismo_core::poly::Poly;
    /// let p = Poly::new(vec![0.0, 1.0, -3.0, 2.0]); // x² - 3x + 2
    /// assert_eq!(p.degree(), 2);
    /// assert_eq!(p.eval(1.0), 0.0);
    /// ```
    pub fn new(coeffs: Vec<f64>) -> Self {
        let first = coeffs.iter().position(|&v| v != 0.0);
        let c = match first {
            Some(i) => coeffs[i..].to_vec(),
            None => vec![0.0],
        };
        Poly { c }
    }

    /// The monic polynomial with the given roots. Complex roots should come in
    /// conjugate pairs; the imaginary residue of the product is dropped.
    pub fn from_roots(roots: &[C64]) -> Self {
        Poly::new(poly_from_roots(roots))
    }

    /// Coefficients, highest power first.
    pub fn coeffs(&self) -> &[f64] {
        &self.c
    }

    /// Degree (0 for constants, including the zero polynomial).
    pub fn degree(&self) -> usize {
        self.c.len() - 1
    }

    /// True for the zero polynomial.
    pub fn is_zero(&self) -> bool {
        self.c.len() == 1 && self.c[0] == 0.0
    }

    /// Horner evaluation at a real point.
    pub fn eval(&self, x: f64) -> f64 {
        polyval(&self.c, x)
    }

    /// Horner evaluation at a complex point.
    pub fn eval_c(&self, x: C64) -> C64 {
        polyval_c(&self.c, x)
    }

    /// Product of two polynomials.
    pub fn mul(&self, other: &Poly) -> Poly {
        Poly::new(polymul(&self.c, &other.c))
    }

    /// Sum of two polynomials.
    pub fn add(&self, other: &Poly) -> Poly {
        Poly::new(polyadd(&self.c, &other.c))
    }

    /// Multiplies every coefficient by `k`.
    pub fn scale(&self, k: f64) -> Poly {
        Poly::new(self.c.iter().map(|v| v * k).collect())
    }

    /// First derivative.
    pub fn derivative(&self) -> Poly {
        let n = self.degree();
        if n == 0 {
            return Poly::new(vec![0.0]);
        }
        Poly::new(
            self.c[..n]
                .iter()
                .enumerate()
                .map(|(i, v)| v * (n - i) as f64)
                .collect(),
        )
    }

    /// The reciprocal polynomial `xⁿ·p(1/x)`: the coefficients reversed, whose roots
    /// are the inverses of the roots of `p`. On the unit circle `|p*(e^{jω})| = |p(e^{jω})|`
    /// and `p*(1) = p(1)`.
    pub fn reciprocal(&self) -> Poly {
        let mut c = self.c.clone();
        c.reverse();
        Poly::new(c)
    }

    /// All complex roots (with multiplicity). See the module docs for the method.
    pub fn roots(&self) -> Vec<C64> {
        roots(&self.c)
    }
}

/// Horner evaluation of descending coefficients at a real point.
pub fn polyval(c: &[f64], x: f64) -> f64 {
    c.iter().fold(0.0, |acc, &v| acc * x + v)
}

/// Horner evaluation of descending real coefficients at a complex point.
pub fn polyval_c(c: &[f64], x: C64) -> C64 {
    c.iter().fold(C64::new(0.0, 0.0), |acc, &v| acc * x + v)
}

/// Horner evaluation of descending complex coefficients at a complex point.
fn polyval_cc(c: &[C64], x: C64) -> C64 {
    c.iter().fold(C64::new(0.0, 0.0), |acc, &v| acc * x + v)
}

/// Product of two coefficient vectors (descending powers): their convolution.
pub fn polymul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return vec![0.0];
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Sum of two coefficient vectors (descending powers, aligned at the constant term).
pub fn polyadd(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = a.len().max(b.len());
    let mut out = vec![0.0; n];
    for (i, &v) in a.iter().enumerate() {
        out[n - a.len() + i] += v;
    }
    for (i, &v) in b.iter().enumerate() {
        out[n - b.len() + i] += v;
    }
    out
}

/// Monic real polynomial (descending) with the given roots. Conjugate pairs are
/// multiplied as real quadratics so the result stays exactly real.
pub fn poly_from_roots(roots: &[C64]) -> Vec<f64> {
    let mut c = vec![C64::new(1.0, 0.0)];
    for &r in roots {
        let mut next = vec![C64::new(0.0, 0.0); c.len() + 1];
        for (i, &v) in c.iter().enumerate() {
            next[i] += v;
            next[i + 1] -= v * r;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

/// Roots of a real polynomial given in descending powers.
///
/// Leading zeros are ignored; trailing zeros give exact roots at zero. Roots of a
/// real polynomial come back as exact conjugate pairs (`a ± bj` with the same `a`
/// and `|b|`), real roots with zero imaginary part. The order is: roots at zero
/// first, then the others sorted by increasing modulus.
///
/// ```
/// use sismo_core::poly::roots;
/// let r = roots(&[1.0, -3.0, 2.0, 0.0]); // x(x-1)(x-2)
/// assert_eq!(r.len(), 3);
/// assert_eq!(r[0].norm(), 0.0);
/// assert!((r[1].re - 1.0).abs() < 1e-14 && (r[2].re - 2.0).abs() < 1e-14);
/// ```
pub fn roots(coeffs: &[f64]) -> Vec<C64> {
    let first = match coeffs.iter().position(|&v| v != 0.0) {
        Some(i) => i,
        None => return Vec::new(),
    };
    let c = &coeffs[first..];
    let nz = c.iter().rev().take_while(|&&v| v == 0.0).count();
    let c = &c[..c.len() - nz];
    let mut out = vec![C64::new(0.0, 0.0); nz];
    if c.iter().any(|v| !v.is_finite()) {
        out.extend(std::iter::repeat_n(
            C64::new(f64::NAN, f64::NAN),
            c.len() - 1,
        ));
        return out;
    }
    let lead = c[0];
    let monic: Vec<f64> = c.iter().map(|v| v / lead).collect();
    let mut r = match monic.len() - 1 {
        0 => Vec::new(),
        1 => vec![C64::new(-monic[1], 0.0)],
        2 => quadratic(monic[1], monic[2]),
        _ => {
            let mut r = aberth(&monic);
            polish(&monic, &mut r);
            conjugate_pairs(&mut r);
            r
        }
    };
    r.sort_by(|a, b| {
        a.norm()
            .total_cmp(&b.norm())
            .then(a.re.total_cmp(&b.re))
            .then(a.im.total_cmp(&b.im))
    });
    out.extend(r);
    out
}

/// Roots of x² + b x + c, computed without cancellation.
fn quadratic(b: f64, c: f64) -> Vec<C64> {
    let disc = b * b - 4.0 * c;
    if disc >= 0.0 {
        // The sign follows b (with sign(0) = +1), so b and the root never cancel.
        let s = if b >= 0.0 { 1.0 } else { -1.0 };
        let q = -0.5 * (b + s * disc.sqrt());
        if q == 0.0 {
            return vec![C64::new(0.0, 0.0), C64::new(0.0, 0.0)];
        }
        let r1 = q;
        let r2 = c / q;
        vec![C64::new(r1, 0.0), C64::new(r2, 0.0)]
    } else {
        let re = -0.5 * b;
        let im = 0.5 * (-disc).sqrt();
        vec![C64::new(re, im), C64::new(re, -im)]
    }
}

/// Aberth–Ehrlich iteration on a monic polynomial of degree ≥ 3.
fn aberth(c: &[f64]) -> Vec<C64> {
    let n = c.len() - 1;
    let cc: Vec<C64> = c.iter().map(|&v| C64::new(v, 0.0)).collect();
    let dc: Vec<C64> = c[..n]
        .iter()
        .enumerate()
        .map(|(i, &v)| C64::new(v * (n - i) as f64, 0.0))
        .collect();
    let abs_c: Vec<f64> = c.iter().map(|v| v.abs()).collect();
    // Initial guesses on circles whose radii follow the upper convex hull of the
    // Newton polygon (log |c_k| against k), as in Bini's MPSolve: roots of very
    // different moduli start near their own modulus.
    let mut z = initial_guesses(&abs_c);
    let mut done = vec![false; n];
    let eps = f64::EPSILON;
    for _ in 0..2000 {
        let mut all = true;
        for i in 0..n {
            if done[i] {
                continue;
            }
            let zi = z[i];
            let p = polyval_cc(&cc, zi);
            // Backward-error stopping rule: |p(z)| within rounding of the evaluation.
            let bound = polyval(&abs_c, zi.norm()) * eps * 4.0;
            if p.norm() <= bound {
                done[i] = true;
                continue;
            }
            let dp = polyval_cc(&dc, zi);
            let ratio = p / dp;
            let mut sum = C64::new(0.0, 0.0);
            for j in 0..n {
                if j != i {
                    let d = zi - z[j];
                    if d.norm() > 0.0 {
                        sum += d.inv();
                    }
                }
            }
            let w = ratio / (C64::new(1.0, 0.0) - ratio * sum);
            if !w.re.is_finite() || !w.im.is_finite() {
                // Perturb a stuck point (p'(z) = 0 or coincident estimates).
                z[i] = zi * C64::new(1.0 + 1e-3, 1e-3) + C64::new(1e-6, 0.0);
                all = false;
                continue;
            }
            z[i] = zi - w;
            if w.norm() <= eps * z[i].norm() {
                done[i] = true;
            } else {
                all = false;
            }
        }
        if all {
            break;
        }
    }
    z
}

fn initial_guesses(abs_c: &[f64]) -> Vec<C64> {
    let n = abs_c.len() - 1;
    // Points (k, log|c_k|) with coefficient index k = 0..n; the root moduli relate to
    // slopes of the upper hull of (n - k, log |c_k|) — equivalently, of (k, log|c_k|)
    // read from the constant term.
    let pts: Vec<(f64, f64)> = abs_c
        .iter()
        .enumerate()
        .filter(|(_, v)| **v > 0.0)
        .map(|(k, v)| (k as f64, v.ln()))
        .collect();
    // Upper convex hull (monotone chain).
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for &p in &pts {
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    let mut z = Vec::with_capacity(n);
    let offset = 0.4;
    for w in hull.windows(2) {
        let (k0, l0) = w[0];
        let (k1, l1) = w[1];
        let count = (k1 - k0) as usize;
        // |c_k1| / |c_k0| ≈ r^(k1-k0): roots on this edge have modulus r.
        let r = ((l1 - l0) / (k1 - k0)).exp();
        for j in 0..count {
            let ang = 2.0 * std::f64::consts::PI * (j as f64) / (count as f64)
                + offset
                + 2.0 * std::f64::consts::PI * (k0 / n as f64);
            z.push(C64::from_polar(r, ang));
        }
    }
    while z.len() < n {
        z.push(C64::from_polar(1.0, offset + z.len() as f64));
    }
    z
}

/// Newton steps on the monic polynomial, kept only when they reduce |p|.
fn polish(c: &[f64], z: &mut [C64]) {
    let n = c.len() - 1;
    let dc: Vec<f64> = c[..n]
        .iter()
        .enumerate()
        .map(|(i, &v)| v * (n - i) as f64)
        .collect();
    for zi in z.iter_mut() {
        for _ in 0..3 {
            let p = polyval_c(c, *zi);
            let dp = polyval_c(&dc, *zi);
            if dp.norm() == 0.0 {
                break;
            }
            let cand = *zi - p / dp;
            let pc = polyval_c(c, cand);
            if pc.norm() < p.norm() && cand.re.is_finite() && cand.im.is_finite() {
                *zi = cand;
            } else {
                break;
            }
        }
    }
}

/// Makes a root set of a real polynomial exactly conjugate-symmetric.
fn conjugate_pairs(z: &mut [C64]) {
    let n = z.len();
    let mut used = vec![false; n];
    let scale = z.iter().map(|v| v.norm()).fold(1.0, f64::max);
    let tol = 1e-7 * scale;
    for i in 0..n {
        if used[i] || z[i].im <= 0.0 {
            continue;
        }
        // Partner: the closest unused root to conj(z[i]) among those with Im <= 0.
        let target = z[i].conj();
        let mut best: Option<(usize, f64)> = None;
        for j in 0..n {
            if j == i || used[j] || z[j].im > 0.0 {
                continue;
            }
            let d = (z[j] - target).norm();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((j, d));
            }
        }
        if let Some((j, d)) = best
            && d <= tol.max(1e-3 * z[i].im.abs())
        {
            let re = 0.5 * (z[i].re + z[j].re);
            let im = 0.5 * (z[i].im - z[j].im);
            z[i] = C64::new(re, im);
            z[j] = C64::new(re, -im);
            used[i] = true;
            used[j] = true;
        }
    }
    for i in 0..n {
        if !used[i] {
            z[i] = C64::new(z[i].re, 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close_sets(a: &[C64], b: &[C64], tol: f64) -> bool {
        let mut used = vec![false; b.len()];
        a.len() == b.len()
            && a.iter().all(|x| {
                let j = (0..b.len())
                    .filter(|j| !used[*j])
                    .min_by(|&i, &j| (b[i] - x).norm().total_cmp(&(b[j] - x).norm()));
                match j {
                    Some(j) if (b[j] - x).norm() <= tol * x.norm().max(1.0) => {
                        used[j] = true;
                        true
                    }
                    _ => false,
                }
            })
    }

    #[test]
    fn quadratic_is_cancellation_free() {
        let r = roots(&[1.0, -1e8, 1.0]);
        assert!((r[0].re - 1e-8).abs() < 1e-22);
        assert!((r[1].re - 1e8).abs() < 1e-6);
    }

    #[test]
    fn pure_delay_roots_are_exact_zeros() {
        for n in 1..12 {
            let mut c = vec![0.0; n + 1];
            c[0] = 1.0;
            let r = roots(&c);
            assert_eq!(r.len(), n);
            assert!(r.iter().all(|v| v.norm() == 0.0));
        }
    }

    #[test]
    fn well_separated_roots() {
        let want = [
            C64::new(0.5, 0.0),
            C64::new(-2.0, 0.0),
            C64::new(0.3, 0.8),
            C64::new(0.3, -0.8),
            C64::new(7.3, 0.0),
        ];
        let c = poly_from_roots(&want);
        let got = roots(&c);
        assert!(close_sets(&got, &want, 1e-13), "{got:?}");
    }

    #[test]
    fn conjugates_are_exact() {
        let want = [
            C64::new(0.9, 0.3),
            C64::new(0.9, -0.3),
            C64::new(0.95, 0.1),
            C64::new(0.95, -0.1),
        ];
        let got = roots(&poly_from_roots(&want));
        for g in &got {
            assert!(got.iter().any(|h| h.re == g.re && h.im == -g.im));
        }
    }

    #[test]
    fn clustered_roots_near_one() {
        // Poles of a low-frequency discrete filter: a tight cluster round z = 1.
        let want: Vec<C64> = (0..6)
            .map(|k| {
                let ang = 0.01 * (k as f64 + 1.0);
                C64::from_polar(0.99 - 0.001 * k as f64, if k % 2 == 0 { ang } else { -ang })
            })
            .collect();
        let mut pairs = Vec::new();
        for w in &want[..3] {
            pairs.push(*w);
            pairs.push(w.conj());
        }
        let got = roots(&poly_from_roots(&pairs));
        assert!(close_sets(&got, &pairs, 1e-6), "{got:?}");
    }

    #[test]
    fn reciprocal_inverts_roots() {
        let p = Poly::from_roots(&[C64::new(2.0, 0.0), C64::new(-4.0, 0.0)]);
        let r = p.reciprocal().roots();
        assert!(close_sets(
            &r,
            &[C64::new(0.5, 0.0), C64::new(-0.25, 0.0)],
            1e-14
        ));
        assert_eq!(p.eval(1.0), p.reciprocal().eval(1.0));
    }

    #[test]
    fn derivative_and_arithmetic() {
        let p = Poly::new(vec![1.0, 2.0, 3.0]);
        assert_eq!(p.derivative().coeffs(), &[2.0, 2.0]);
        assert_eq!(
            p.mul(&Poly::new(vec![1.0, -1.0])).coeffs(),
            &[1.0, 1.0, 1.0, -3.0]
        );
        assert_eq!(p.add(&Poly::new(vec![-3.0])).coeffs(), &[1.0, 2.0, 0.0]);
        assert!(Poly::new(vec![0.0, 0.0]).is_zero());
    }
}
