//! Frequency-domain identification: complex curve fitting of a discrete model.
//!
//! The model is
//!
//! ```text
//! H(z) = z^{-nk} · B(z⁻¹) / A(z⁻¹),
//! B = b0 + b1 z⁻¹ + … + b_nb z^{-nb},   A = 1 + a1 z⁻¹ + … + a_na z^{-na},
//! ```
//!
//! which is what MATLAB's `invfreqz(h, w, nb, na)` fits (with `nk = 0`): `nb` and `na`
//! are the degrees in z of numerator and denominator when `nk = 0`.
//!
//! The fit runs in three stages, each reported:
//!
//! 1. **Levy**: the linearised equation error `Σ W |B − H·A|²`, solved by QR
//!    ([`crate::linalg::lstsq`]) on the stacked real and imaginary parts;
//! 2. **Sanathanan–Koerner** iterations: the same problem re-weighted by `1/|A_prev|²`,
//!    which approaches the output error `Σ W |H − B/A|²`;
//! 3. **Levenberg–Marquardt** refinement on the true output error, with the
//!    analytic Jacobian of `B/A`.
//!
//! Weights combine, per bin: zero outside the band or below a coherence threshold;
//! relative weighting `1/|H|²` (a log-magnitude/phase fit, what an inverse needs);
//! coherence weighting `n_d·γ²/(1−γ²)` with γ² capped at 0.99. The frequency
//! variable is the normalised `ω = 2πf/fs`, and the columns are scaled to unit norm
//! before the QR.

mod fit;
mod servo;

pub use fit::{FitOptions, FitReport, FittedModel, FrfData, StageErrors, Weighting, fit_frf};
pub use servo::{ServoPlant, fit_servo_plant};
