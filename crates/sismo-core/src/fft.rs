//! Real FFT plans, made once per length and thread and shared: planning (choosing
//! and building the algorithm for a length) costs as much as several transforms of
//! that length, and Sismo's procedures transform records of the same few lengths
//! again and again (every run's metrics, every low-pass, every reference).
//!
//! A plan is a pure function of the length, so a cached one gives the same bits as
//! a fresh one; the cache holds no data, only the plans.

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use std::cell::RefCell;
use std::sync::Arc;

thread_local! {
    static PLANNER: RefCell<RealFftPlanner<f64>> = RefCell::new(RealFftPlanner::new());
}

/// The forward real FFT of length `n` (`n` real samples → `n/2 + 1` bins).
pub fn forward(n: usize) -> Arc<dyn RealToComplex<f64>> {
    PLANNER.with(|p| p.borrow_mut().plan_fft_forward(n))
}

/// The inverse real FFT of length `n` (`n/2 + 1` bins → `n` samples, unnormalised).
pub fn inverse(n: usize) -> Arc<dyn ComplexToReal<f64>> {
    PLANNER.with(|p| p.borrow_mut().plan_fft_inverse(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cached_plan_transforms_as_a_fresh_one() {
        let n = 1000;
        let x: Vec<f64> = (0..n).map(|k| ((k * 7919) % 101) as f64 - 50.0).collect();
        let run = |fft: Arc<dyn RealToComplex<f64>>| {
            let mut input = x.clone();
            let mut out = fft.make_output_vec();
            fft.process(&mut input, &mut out).unwrap();
            out
        };
        let first = run(forward(n));
        let cached = run(forward(n));
        let fresh = run(RealFftPlanner::<f64>::new().plan_fft_forward(n));
        assert_eq!(first, cached);
        assert_eq!(first, fresh);
        assert!(Arc::ptr_eq(&forward(n), &forward(n)));
    }
}
