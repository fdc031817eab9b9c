//! Second-order sections.

use super::{Domain, Zpk};
use crate::poly::roots;
use crate::{C64, Error, Result};

/// Cascaded second-order sections of a discrete model.
///
/// Each row is `[b0, b1, b2, a0, a1, a2]` (scipy's `sos` layout) and stands for
/// `(b0 + b1 z⁻¹ + b2 z⁻²) / (a0 + a1 z⁻¹ + a2 z⁻²)` with `a0 = 1`; the overall gain
/// sits in the first section's numerator. Sections are ordered with the poles
/// closest to the unit circle last, as scipy's `zpk2sos` orders them.
#[derive(Debug, Clone, PartialEq)]
pub struct Sos {
    /// The sections.
    pub sections: Vec<[f64; 6]>,
    /// Sample rate in Hz.
    pub fs: f64,
}

/// A group of one real root or a conjugate pair (stored with Im ≥ 0 first).
#[derive(Clone, Copy, Debug)]
struct Group {
    roots: [C64; 2],
    n: usize,
}

impl Group {
    fn distance(&self, other: &Group) -> f64 {
        let mut d = f64::INFINITY;
        for a in &self.roots[..self.n] {
            for b in &other.roots[..other.n] {
                d = d.min((a - b).norm());
            }
        }
        d
    }
}

/// Groups roots into conjugate pairs and pairs of real roots; at most one single
/// real root remains, and it comes last.
fn group(rs: &[C64]) -> Vec<Group> {
    let mut complex: Vec<C64> = rs.iter().copied().filter(|r| r.im > 0.0).collect();
    let mut real: Vec<C64> = rs.iter().copied().filter(|r| r.im == 0.0).collect();
    complex.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    real.sort_by(|a, b| a.re.total_cmp(&b.re));
    let mut out: Vec<Group> = complex
        .iter()
        .map(|&c| Group {
            roots: [c, c.conj()],
            n: 2,
        })
        .collect();
    let mut it = real.chunks(2);
    for ch in &mut it {
        out.push(Group {
            roots: [ch[0], *ch.get(1).unwrap_or(&ch[0])],
            n: ch.len(),
        });
    }
    // A single real root is the last chunk already (chunks of a sorted list).
    out
}

/// Coefficients (powers of z⁻¹) of `Π(1 − rᵢ z⁻¹) · z^{−(degree − n)}` for the
/// roots of the group: missing roots become pure delays so that every section of a
/// proper model keeps the cascade's overall relative degree.
fn factor(g: Option<&Group>, degree: usize) -> [f64; 3] {
    let mut c = [0.0; 3];
    let (r, n) = match g {
        None => ([C64::new(0.0, 0.0); 2], 0),
        Some(g) => (g.roots, g.n),
    };
    let shift = degree - n;
    let poly: [f64; 3] = match n {
        0 => [1.0, 0.0, 0.0],
        1 => [1.0, -r[0].re, 0.0],
        _ => [1.0, -(r[0] + r[1]).re, (r[0] * r[1]).re],
    };
    c[shift..=n + shift].copy_from_slice(&poly[..=n]);
    c
}

impl Zpk {
    /// Second-order sections of a proper discrete model.
    ///
    /// Poles are grouped into conjugate pairs and pairs of real poles; each group,
    /// taken from the one closest to the unit circle, receives the nearest remaining
    /// zeros (missing zeros become z⁻¹ factors). Errors for a continuous or improper
    /// model.
    pub fn to_sos(&self) -> Result<Sos> {
        let fs = match self.domain {
            Domain::Discrete { fs } => fs,
            Domain::Continuous => {
                return Err(Error::invalid(
                    "domain",
                    "second-order sections need a discrete model; discretise it first (c2d)",
                ));
            }
        };
        if self.zeros.len() > self.poles.len() {
            return Err(Error::invalid(
                "model",
                format!(
                    "is improper ({} zeros, {} poles): sections need at most as many zeros as poles",
                    self.zeros.len(),
                    self.poles.len()
                ),
            ));
        }
        let mut pg = group(&self.poles);
        // Closest to the unit circle first.
        pg.sort_by(|a, b| {
            let da = (1.0 - a.roots[0].norm()).abs();
            let db = (1.0 - b.roots[0].norm()).abs();
            da.total_cmp(&db)
        });
        let mut zg: Vec<Option<Group>> = group(&self.zeros).into_iter().map(Some).collect();
        let mut sections = Vec::with_capacity(pg.len().max(1));
        let mut remaining_pole_pairs = pg.iter().filter(|g| g.n == 2).count();
        for p in &pg {
            let zero_pairs_left = zg.iter().flatten().filter(|g| g.n == 2).count();
            if p.n == 2 {
                remaining_pole_pairs -= 1;
            }
            // Which zero groups may this pole group take?
            let mut best: Option<(usize, f64)> = None;
            for (i, z) in zg.iter().enumerate() {
                let Some(z) = z else { continue };
                if z.n > p.n {
                    continue;
                }
                // A 2-pole group that takes a single zero must leave enough pole pairs
                // for the zero pairs still waiting.
                if p.n == 2 && z.n == 1 && zero_pairs_left > remaining_pole_pairs {
                    continue;
                }
                let d = p.distance(z);
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((i, d));
                }
            }
            let zsel = best.and_then(|(i, _)| zg[i].take());
            let b = factor(zsel.as_ref(), p.n);
            let a = factor(Some(p), p.n);
            sections.push([b[0], b[1], b[2], a[0], a[1], a[2]]);
        }
        if sections.is_empty() {
            sections.push([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        }
        sections.reverse();
        for v in &mut sections[0][..3] {
            *v *= self.gain;
        }
        Ok(Sos { sections, fs })
    }
}

impl Sos {
    /// Value at a complex point z.
    pub fn eval(&self, z: C64) -> C64 {
        let x = z.inv();
        self.sections.iter().fold(C64::new(1.0, 0.0), |acc, s| {
            let num = (C64::new(s[2], 0.0) * x + s[1]) * x + s[0];
            let den = (C64::new(s[5], 0.0) * x + s[4]) * x + s[3];
            acc * num / den
        })
    }

    /// Frequency response at frequencies in Hz.
    pub fn freq_response(&self, f_hz: &[f64]) -> Vec<C64> {
        let d = Domain::discrete(self.fs);
        f_hz.iter().map(|&f| self.eval(d.point(f))).collect()
    }

    /// Factored form of the cascade (exact zero/pole pairs at the origin cancelled).
    ///
    /// A section is `(b0 z² + b1 z + b2) / (a0 z² + a1 z + a2)` in z, so its zeros and
    /// poles are the roots of those polynomials (a vanishing trailing coefficient is a
    /// root at the origin, a vanishing leading one lowers the degree) and its gain is
    /// the ratio of the leading nonzero coefficients.
    pub fn to_zpk(&self) -> Zpk {
        let mut zeros = Vec::new();
        let mut poles = Vec::new();
        let mut gain = 1.0;
        for s in &self.sections {
            let lead_b = s[..3].iter().copied().find(|v| *v != 0.0).unwrap_or(0.0);
            let lead_a = s[3..].iter().copied().find(|v| *v != 0.0).unwrap_or(1.0);
            gain *= lead_b / lead_a;
            if lead_b != 0.0 {
                zeros.extend(roots(&s[..3]));
            }
            poles.extend(roots(&s[3..]));
        }
        Zpk {
            zeros,
            poles,
            gain,
            domain: Domain::discrete(self.fs),
        }
        .cancel_exact()
    }
}
