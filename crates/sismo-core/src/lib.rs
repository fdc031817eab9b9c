//! # sismo-core
//!
//! The numerical heart of Sismo, an acceleration-tracking controller for
//! electro-hydraulic shake tables. Everything here is pure and deterministic:
//! no I/O, no threads, no clock. The same inputs (and seed) give the same bits.
//!
//! ## Conventions
//!
//! * SI units everywhere (m, m/s, m/s², Pa, s, Hz for frequencies given by the user).
//! * Polynomial coefficients are stored in **descending powers** of the variable
//!   (`s` or `z`), as numpy, scipy and MATLAB write them: `[1.0, -0.5]` is `z - 0.5`.
//! * Discrete models carry their sample rate; a zero-pole-gain model is
//!   `k · Π(x - zᵢ) / Π(x - pᵢ)` as in `scipy.signal.zpk2tf`.
//! * Second-order sections follow scipy's `sos` layout `[b0, b1, b2, a0, a1, a2]`
//!   in powers of z⁻¹ with `a0 = 1`.
//!
//! ## Modules
//!
//! * [`poly`]: polynomials and robust root finding.
//! * [`tf`]: transfer functions (zpk, polynomial, SOS), frequency response, c2d.
//! * [`fft`]: real FFT plans made once per length and thread.
//! * [`filter`]: allocation-free runtime SOS filters.
//! * [`friction`]: friction law, its identification, its path and compensation.
//! * [`spectral`]: windows, Welch PSD/CSD, H1/H2 and coherence.
//! * [`linalg`]: the small dense least-squares solver (Householder QR).
//! * [`ident`]: complex curve fitting of discrete models to FRF data.
//! * [`inverse`]: stable inverses (ZMETC, ZPETC, NPZ-ignore, exact with preview).
//! * [`control`]: feedforward inverse and disturbance observer.
//! * [`metrics`]: the paper's RMS index and friends.
//! * [`plant`]: the nonlinear digital twin of the table and its linearisation.
//! * [`signal`]: reference and excitation signals.
//! * [`noise`]: the seeded Gaussian source.
//! * [`sensing`]: the known path from the platform to the accelerometer.
//! * [`model_file`]: the JSON model format shared with scipy users.

pub mod control;
pub mod error;
pub mod fft;
pub mod filter;
pub mod friction;
pub mod ident;
pub mod inverse;
pub mod linalg;
pub mod metrics;
pub mod model_file;
pub mod noise;
pub mod paper;
pub mod plant;
pub mod poly;
pub mod response_spectrum;
pub mod sensing;
pub mod signal;
pub mod spectral;
pub mod tf;

pub use error::{Error, Result};
pub use num_complex::Complex64 as C64;
