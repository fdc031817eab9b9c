//! Norms of transfer functions on the frequency axis.

use super::{Domain, Zpk};

/// Peak gain of a transfer function on the frequency axis and where it occurs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HinfNorm {
    /// `max_ω |H(jω)|` (or `|H(e^{jω})|`), linear gain.
    pub value: f64,
    /// Frequency of the peak in Hz.
    pub freq_hz: f64,
}

/// Estimates `‖H‖∞` on a dense grid, then refines the peak by golden-section search.
///
/// For a discrete model the grid covers 0 to Nyquist (log-spaced from 10⁻⁶·fs plus a
/// linear grid); for a continuous model it is log-spaced from a decade below the
/// smallest nonzero root to two decades above the largest. For an unstable model
/// this is the L∞ norm on the axis (the H∞ norm is then infinite).
pub fn hinf_norm(h: &Zpk) -> HinfNorm {
    let grid = frequency_grid(h);
    let mag = |f: f64| {
        let v = h.eval(h.domain.point(f)).norm();
        if v.is_nan() { f64::INFINITY } else { v }
    };
    let mut best = (0usize, f64::NEG_INFINITY);
    let vals: Vec<f64> = grid.iter().map(|&f| mag(f)).collect();
    for (i, &v) in vals.iter().enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    let i = best.0;
    let lo = grid[i.saturating_sub(1)];
    let hi = grid[(i + 1).min(grid.len() - 1)];
    let (mut a, mut b) = (lo, hi);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (mag(c), mag(d));
    for _ in 0..80 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = mag(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = mag(d);
        }
    }
    let (f_ref, v_ref) = if fc > fd { (c, fc) } else { (d, fd) };
    if v_ref > best.1 {
        HinfNorm {
            value: v_ref,
            freq_hz: f_ref,
        }
    } else {
        HinfNorm {
            value: best.1,
            freq_hz: grid[i],
        }
    }
}

fn frequency_grid(h: &Zpk) -> Vec<f64> {
    match h.domain {
        Domain::Discrete { fs } => {
            let nyq = fs / 2.0;
            let mut g: Vec<f64> = (0..=4000).map(|k| nyq * k as f64 / 4000.0).collect();
            let lo = (fs * 1e-6).ln();
            let hi = nyq.ln();
            g.extend((0..2000).map(|k| (lo + (hi - lo) * k as f64 / 1999.0).exp()));
            g.sort_by(f64::total_cmp);
            g.dedup();
            g
        }
        Domain::Continuous => {
            let mags: Vec<f64> = h
                .zeros
                .iter()
                .chain(&h.poles)
                .map(|r| r.norm())
                .filter(|&m| m > 0.0)
                .collect();
            let wmin = mags.iter().copied().fold(f64::INFINITY, f64::min);
            let wmax = mags.iter().copied().fold(0.0, f64::max);
            let (wmin, wmax) = if mags.is_empty() {
                (1.0, 1.0)
            } else {
                (wmin, wmax)
            };
            let lo = (wmin / 10.0 / (2.0 * std::f64::consts::PI)).ln();
            let hi = (wmax * 100.0 / (2.0 * std::f64::consts::PI)).ln();
            let mut g = vec![0.0];
            g.extend((0..6000).map(|k| (lo + (hi - lo) * k as f64 / 5999.0).exp()));
            g
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::C64;

    #[test]
    fn resonance_peak_matches_closed_form() {
        // wn²/(s² + 2ζwn s + wn²): peak 1/(2ζ√(1−ζ²)) at wn√(1−2ζ²).
        let (wn, zeta): (f64, f64) = (2.0 * std::f64::consts::PI * 32.0, 0.05);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let p = vec![C64::new(-zeta * wn, wd), C64::new(-zeta * wn, -wd)];
        let h = Zpk::new(vec![], p, wn * wn, Domain::Continuous).unwrap();
        let n = hinf_norm(&h);
        let want = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt());
        assert!((n.value - want).abs() < 1e-9 * want, "{n:?}");
        let fpk = wn * (1.0 - 2.0 * zeta * zeta).sqrt() / (2.0 * std::f64::consts::PI);
        assert!((n.freq_hz - fpk).abs() < 1e-3);
    }
}
