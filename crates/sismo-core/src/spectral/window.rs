//! Periodic analysis windows.

use std::f64::consts::PI;

/// Analysis window for spectral estimation (periodic, as scipy uses for spectra).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Window {
    /// Periodic Hann: `0.5 − 0.5 cos(2πn/N)`. Coherent gain 0.5, ENBW 1.5 bins.
    Hann,
    /// Rectangular (boxcar): for periodic excitation with whole periods per segment.
    Rectangular,
    /// Periodic flat-top (scipy's coefficients): accurate amplitudes of sinusoids.
    FlatTop,
}

impl Window {
    /// The `n` window samples.
    ///
    /// ```
    /// use sismo_core::spectral::Window;
    /// let w = Window::Hann.samples(4);
    /// for (a, b) in w.iter().zip([0.0, 0.5, 1.0, 0.5]) {
    ///     assert!((a - b).abs() < 1e-15);
    /// }
    /// ```
    pub fn samples(&self, n: usize) -> Vec<f64> {
        let nf = n as f64;
        match self {
            Window::Rectangular => vec![1.0; n],
            Window::Hann => (0..n)
                .map(|k| 0.5 - 0.5 * (2.0 * PI * k as f64 / nf).cos())
                .collect(),
            Window::FlatTop => {
                const A: [f64; 5] = [
                    0.21557895,
                    0.41663158,
                    0.277263158,
                    0.083578947,
                    0.006947368,
                ];
                (0..n)
                    .map(|k| {
                        let x = 2.0 * PI * k as f64 / nf;
                        A[0] - A[1] * x.cos() + A[2] * (2.0 * x).cos() - A[3] * (3.0 * x).cos()
                            + A[4] * (4.0 * x).cos()
                    })
                    .collect()
            }
        }
    }

    /// Parses `hann`, `rect`/`rectangular`/`boxcar` or `flattop`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "hann" | "hanning" => Some(Window::Hann),
            "rect" | "rectangular" | "boxcar" => Some(Window::Rectangular),
            "flattop" | "flat-top" => Some(Window::FlatTop),
            _ => None,
        }
    }
}
