//! Welch's averaged, modified periodogram, planned once and run many times.

use super::Window;
use super::frf::CrossSpectra;
use crate::{C64, Error, Result};
use realfft::RealToComplex;
use std::sync::Arc;

/// What each segment loses before windowing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detrend {
    /// Nothing removed.
    None,
    /// The segment mean (scipy's default `'constant'`).
    Constant,
    /// The least-squares straight line.
    Linear,
}

/// Normalisation of the one-sided spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scaling {
    /// Power spectral density, units²/Hz: divide by `fs·Σw²`.
    Density,
    /// Power spectrum, units²: divide by `(Σw)²`.
    Spectrum,
}

/// Settings of a Welch estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct WelchConfig {
    /// Sample rate in Hz.
    pub fs: f64,
    /// Segment length in samples (also the FFT length).
    pub nperseg: usize,
    /// Samples shared by consecutive segments (`nperseg/2` for 50 %).
    pub noverlap: usize,
    /// Analysis window.
    pub window: Window,
    /// Per-segment detrending.
    pub detrend: Detrend,
    /// Spectrum normalisation.
    pub scaling: Scaling,
}

impl WelchConfig {
    /// scipy's defaults: periodic Hann, 50 % overlap, mean removed, density scaling.
    pub fn new(fs: f64, nperseg: usize) -> Self {
        WelchConfig {
            fs,
            nperseg,
            noverlap: nperseg / 2,
            window: Window::Hann,
            detrend: Detrend::Constant,
            scaling: Scaling::Density,
        }
    }

    /// Number of full segments in a record of `n` samples.
    pub fn segments(&self, n: usize) -> usize {
        if n < self.nperseg {
            0
        } else {
            (n - self.noverlap) / (self.nperseg - self.noverlap)
        }
    }
}

/// A Welch estimator: FFT plan, window and work buffers made once.
pub struct WelchPlan {
    cfg: WelchConfig,
    window: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
    seg: Vec<f64>,
    spec_x: Vec<C64>,
    spec_y: Vec<C64>,
    scratch: Vec<C64>,
    scale: f64,
}

impl std::fmt::Debug for WelchPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WelchPlan").field("cfg", &self.cfg).finish()
    }
}

impl WelchPlan {
    /// Validates the settings and plans the FFT.
    ///
    /// ```
    /// use sismo_core::spectral::{WelchConfig, WelchPlan};
    /// let mut plan = WelchPlan::new(WelchConfig::new(1000.0, 256)).unwrap();
    /// let x: Vec<f64> = (0..4096).map(|k| (0.37 * k as f64).sin()).collect();
    /// let p = plan.psd(&x).unwrap();
    /// assert_eq!(p.len(), 129);
    /// ```
    pub fn new(cfg: WelchConfig) -> Result<Self> {
        if !(cfg.fs.is_finite() && cfg.fs > 0.0) {
            return Err(Error::invalid(
                "fs",
                format!(
                    "the sample rate must be a positive number of Hz, got {}",
                    cfg.fs
                ),
            ));
        }
        if cfg.nperseg < 2 {
            return Err(Error::invalid(
                "nperseg",
                format!(
                    "the segment length must be at least 2 samples, got {}",
                    cfg.nperseg
                ),
            ));
        }
        if cfg.noverlap >= cfg.nperseg {
            return Err(Error::invalid(
                "noverlap",
                format!(
                    "the overlap ({}) must be smaller than the segment length ({})",
                    cfg.noverlap, cfg.nperseg
                ),
            ));
        }
        let window = cfg.window.samples(cfg.nperseg);
        let scale = match cfg.scaling {
            Scaling::Density => 1.0 / (cfg.fs * window.iter().map(|w| w * w).sum::<f64>()),
            Scaling::Spectrum => 1.0 / window.iter().sum::<f64>().powi(2),
        };
        let fft = crate::fft::forward(cfg.nperseg);
        let seg = fft.make_input_vec();
        let spec_x = fft.make_output_vec();
        let spec_y = fft.make_output_vec();
        let scratch = fft.make_scratch_vec();
        Ok(WelchPlan {
            cfg,
            window,
            fft,
            seg,
            spec_x,
            spec_y,
            scratch,
            scale,
        })
    }

    /// The settings.
    pub fn config(&self) -> &WelchConfig {
        &self.cfg
    }

    /// Number of one-sided frequency bins, `nperseg/2 + 1`.
    pub fn bins(&self) -> usize {
        self.cfg.nperseg / 2 + 1
    }

    /// Bin frequencies in Hz, `k·fs/nperseg`.
    pub fn frequencies(&self) -> Vec<f64> {
        let df = self.cfg.fs / self.cfg.nperseg as f64;
        (0..self.bins()).map(|k| k as f64 * df).collect()
    }

    fn check_input(&self, what: &'static str, x: &[f64]) -> Result<usize> {
        crate::error::ensure_finite(what, x)?;
        let n = self.cfg.segments(x.len());
        if n == 0 {
            return Err(Error::TooShort {
                what,
                needed: self.cfg.nperseg,
                got: x.len(),
                hint: format!(
                    "; use a shorter segment length (nperseg) or a longer record (at {} Hz, {:.3} s per segment)",
                    self.cfg.fs,
                    self.cfg.nperseg as f64 / self.cfg.fs
                ),
            });
        }
        Ok(n)
    }

    /// Detrends, windows and transforms `x[start..start+nperseg]` into `out`.
    fn transform(&mut self, x: &[f64], start: usize, into_y: bool) {
        let n = self.cfg.nperseg;
        let src = &x[start..start + n];
        match self.cfg.detrend {
            Detrend::None => {
                for ((d, s), w) in self.seg.iter_mut().zip(src).zip(&self.window) {
                    *d = s * w;
                }
            }
            Detrend::Constant => {
                let mean = src.iter().sum::<f64>() / n as f64;
                for ((d, s), w) in self.seg.iter_mut().zip(src).zip(&self.window) {
                    *d = (s - mean) * w;
                }
            }
            Detrend::Linear => {
                let nf = n as f64;
                let tm = 0.5 * (nf - 1.0);
                let mean = src.iter().sum::<f64>() / nf;
                let stt = nf * (nf * nf - 1.0) / 12.0;
                let sty: f64 = src
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64 - tm) * v)
                    .sum();
                let slope = sty / stt;
                for (k, ((d, s), w)) in self.seg.iter_mut().zip(src).zip(&self.window).enumerate() {
                    *d = (s - mean - slope * (k as f64 - tm)) * w;
                }
            }
        }
        let out = if into_y {
            &mut self.spec_y
        } else {
            &mut self.spec_x
        };
        // Lengths come from the plan itself, so this cannot fail.
        let _ = self
            .fft
            .process_with_scratch(&mut self.seg, out, &mut self.scratch);
    }

    fn one_sided_factor(&self, k: usize) -> f64 {
        let last = self.bins() - 1;
        if k == 0 || (k == last && self.cfg.nperseg.is_multiple_of(2)) {
            1.0
        } else {
            2.0
        }
    }

    /// One-sided auto spectrum of `x` (as `scipy.signal.welch`).
    pub fn psd(&mut self, x: &[f64]) -> Result<Vec<f64>> {
        let nseg = self.check_input("signal", x)?;
        let step = self.cfg.nperseg - self.cfg.noverlap;
        let mut acc = vec![0.0; self.bins()];
        for s in 0..nseg {
            self.transform(x, s * step, false);
            for (a, v) in acc.iter_mut().zip(&self.spec_x) {
                *a += v.norm_sqr();
            }
        }
        let k0 = self.scale / nseg as f64;
        for (k, a) in acc.iter_mut().enumerate() {
            *a *= k0 * self.one_sided_factor(k);
        }
        Ok(acc)
    }

    /// One-sided cross spectrum `E[conj(X)·Y]` (as `scipy.signal.csd(x, y)`).
    pub fn csd(&mut self, x: &[f64], y: &[f64]) -> Result<Vec<C64>> {
        Ok(self.cross_spectra(x, y)?.guy)
    }

    /// Auto and cross spectra of an input `u` and output `y` in one pass: two FFTs
    /// per segment. The basis of H1, H2 and coherence.
    pub fn cross_spectra(&mut self, u: &[f64], y: &[f64]) -> Result<CrossSpectra> {
        if u.len() != y.len() {
            return Err(Error::invalid(
                "signals",
                format!(
                    "input and output must have the same length, got {} and {}",
                    u.len(),
                    y.len()
                ),
            ));
        }
        let nseg = self.check_input("input", u)?;
        crate::error::ensure_finite("output", y)?;
        let step = self.cfg.nperseg - self.cfg.noverlap;
        let nb = self.bins();
        let mut guu = vec![0.0; nb];
        let mut gyy = vec![0.0; nb];
        let mut guy = vec![C64::new(0.0, 0.0); nb];
        for s in 0..nseg {
            self.transform(u, s * step, false);
            self.transform(y, s * step, true);
            for k in 0..nb {
                let (a, b) = (self.spec_x[k], self.spec_y[k]);
                guu[k] += a.norm_sqr();
                gyy[k] += b.norm_sqr();
                guy[k] += a.conj() * b;
            }
        }
        let k0 = self.scale / nseg as f64;
        for k in 0..nb {
            let f = k0 * self.one_sided_factor(k);
            guu[k] *= f;
            gyy[k] *= f;
            guy[k] *= f;
        }
        Ok(CrossSpectra {
            freqs: self.frequencies(),
            guu,
            gyy,
            guy,
            segments: nseg,
        })
    }
}
