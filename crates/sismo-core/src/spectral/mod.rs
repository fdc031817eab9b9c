//! Spectral estimation: windows, Welch auto/cross spectra, H1/H2 and coherence.
//!
//! Conventions follow `scipy.signal` (`welch`, `csd`, `coherence`) so that numbers can
//! be compared digit for digit:
//!
//! * windows are **periodic** (scipy's default `hann` for spectral analysis);
//! * segments of `nperseg` samples step by `nperseg − noverlap`; trailing samples
//!   that do not fill a segment are dropped;
//! * each segment is detrended (mean removed by default), windowed and transformed;
//! * the one-sided density is `2·|X|² / (fs·Σw²)` with the DC bin (and the Nyquist
//!   bin for even `nperseg`) not doubled; `Scaling::Spectrum` divides by `(Σw)²`;
//! * the cross spectrum is `G_uy = E[conj(U)·Y]` (scipy's `csd(u, y)`), so
//!   `H1 = G_uy / G_uu`, `H2 = G_yy / G_yu` and `γ² = |G_uy|² / (G_uu·G_yy)`.
//!
//! Window scaling cancels in H1, H2 and γ²; it matters only for absolute spectra.

mod frf;
mod welch;
mod window;

pub use frf::{CrossSpectra, FrfEstimate};
pub use welch::{Detrend, Scaling, WelchConfig, WelchPlan};
pub use window::Window;
