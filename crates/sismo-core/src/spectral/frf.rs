//! Frequency-response estimates from auto and cross spectra.

use crate::C64;

/// One-sided spectra of an input `u` and an output `y` from one Welch pass.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossSpectra {
    /// Bin frequencies in Hz.
    pub freqs: Vec<f64>,
    /// `G_uu`.
    pub guu: Vec<f64>,
    /// `G_yy`.
    pub gyy: Vec<f64>,
    /// `G_uy = E[conj(U)·Y]`.
    pub guy: Vec<C64>,
    /// Number of averaged segments `n_d`.
    pub segments: usize,
}

/// An estimated frequency response with its coherence.
#[derive(Debug, Clone, PartialEq)]
pub struct FrfEstimate {
    /// Bin frequencies in Hz.
    pub freqs: Vec<f64>,
    /// H1 = G_uy / G_uu: unbiased by output noise (use a noise-free input).
    pub h1: Vec<C64>,
    /// H2 = G_yy / G_yu: unbiased by input noise.
    pub h2: Vec<C64>,
    /// Ordinary coherence γ² in [0, 1].
    pub coherence: Vec<f64>,
    /// Number of averaged segments.
    pub segments: usize,
    /// Sample rate of the data in Hz.
    pub fs: f64,
}

fn ratio(num: C64, den: C64) -> C64 {
    if den.norm_sqr() > 0.0 {
        num / den
    } else {
        C64::new(0.0, 0.0)
    }
}

impl CrossSpectra {
    /// H1 per bin (0 where the input has no power).
    pub fn h1(&self) -> Vec<C64> {
        self.guu
            .iter()
            .zip(&self.guy)
            .map(|(&uu, &uy)| ratio(uy, C64::new(uu, 0.0)))
            .collect()
    }

    /// H2 per bin (0 where the cross spectrum vanishes).
    pub fn h2(&self) -> Vec<C64> {
        self.gyy
            .iter()
            .zip(&self.guy)
            .map(|(&yy, &uy)| ratio(C64::new(yy, 0.0), uy.conj()))
            .collect()
    }

    /// Ordinary coherence `|G_uy|² / (G_uu·G_yy)` (0 where either channel is silent).
    pub fn coherence(&self) -> Vec<f64> {
        self.guu
            .iter()
            .zip(&self.gyy)
            .zip(&self.guy)
            .map(|((&uu, &yy), uy)| {
                let d = uu * yy;
                if d > 0.0 {
                    (uy.norm_sqr() / d).min(1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Bundles H1, H2 and coherence.
    pub fn frf(&self, fs: f64) -> FrfEstimate {
        FrfEstimate {
            freqs: self.freqs.clone(),
            h1: self.h1(),
            h2: self.h2(),
            coherence: self.coherence(),
            segments: self.segments,
            fs,
        }
    }
}

impl FrfEstimate {
    /// Normalised random error of |H1| per bin, `sqrt(1−γ²)/(|γ|·sqrt(2 n_d))`
    /// (Bendat & Piersol); also roughly the phase standard deviation in radians.
    pub fn random_error(&self) -> Vec<f64> {
        let nd = self.segments as f64;
        self.coherence
            .iter()
            .map(|&g| {
                if g > 0.0 {
                    ((1.0 - g).max(0.0)).sqrt() / (g.sqrt() * (2.0 * nd).sqrt())
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }
}
