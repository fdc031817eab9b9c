//! Dense linear least squares by Householder QR.
//!
//! Curve fitting on a narrow band gives nearly collinear columns (condition numbers
//! around 10⁵–10⁶ for a (6,6) fit on 1–100 Hz of a 500 Hz Nyquist band). Normal
//! equations would square that; this solver never forms `AᵀA`. Columns are scaled to
//! unit norm first, and a rank test on the diagonal of R refuses problems the data
//! cannot determine.
//!
//! Matrices are **column-major**: element (i, j) of an m×n matrix is `a[j*m + i]`.

use crate::{Error, Result};

/// Diagnostics of a least-squares solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LstsqInfo {
    /// Ratio of the largest to the smallest |R_jj| after column scaling: a cheap
    /// lower bound on the condition number of the scaled matrix.
    pub cond_estimate: f64,
    /// Euclidean norm of the residual `b − A x`.
    pub residual_norm: f64,
}

/// Dot product with four independent accumulators (the compiler may not reorder a
/// floating-point sum, so a plain fold runs one add at a time).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Solves `min ‖A x − b‖₂` in place.
///
/// `a` (m×n, column-major) and `b` (m) are overwritten; `x` (n) receives the
/// solution. Needs `m ≥ n`. Errors when a column is zero or non-finite or when the
/// scaled R has a diagonal entry below `1e-13·max|R_jj|` (numerically rank deficient).
///
/// ```
/// use sismo_core::linalg::lstsq;
/// // Fit y = 1 + 2t through three points (columns [1, t]).
/// let mut a = vec![1.0, 1.0, 1.0, 0.0, 1.0, 2.0];
/// let mut b = vec![1.0, 3.0, 5.0];
/// let mut x = vec![0.0; 2];
/// lstsq(&mut a, 3, 2, &mut b, &mut x).unwrap();
/// assert!((x[0] - 1.0).abs() < 1e-14 && (x[1] - 2.0).abs() < 1e-14);
/// ```
pub fn lstsq(a: &mut [f64], m: usize, n: usize, b: &mut [f64], x: &mut [f64]) -> Result<LstsqInfo> {
    if a.len() != m * n || b.len() != m || x.len() != n {
        return Err(Error::invalid(
            "lstsq",
            format!(
                "dimension mismatch: a has {} entries for {m}×{n}, b {} for {m}, x {} for {n}",
                a.len(),
                b.len(),
                x.len()
            ),
        ));
    }
    if m < n {
        return Err(Error::Underdetermined {
            reason: format!("{m} equations for {n} unknowns"),
        });
    }
    let mut scale = [0.0f64; 64];
    let mut scale_vec;
    let scale: &mut [f64] = if n <= 64 {
        &mut scale[..n]
    } else {
        scale_vec = vec![0.0; n];
        &mut scale_vec
    };
    for j in 0..n {
        let col = &mut a[j * m..(j + 1) * m];
        let s = dot(col, col).sqrt();
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::Underdetermined {
                reason: format!("column {j} of the regression matrix is zero or not finite"),
            });
        }
        for v in col.iter_mut() {
            *v /= s;
        }
        scale[j] = s;
    }
    let mut rdiag_max = 0.0f64;
    let mut rdiag_min = f64::INFINITY;
    for j in 0..n {
        let (left, right) = a.split_at_mut((j + 1) * m);
        let col = &mut left[j * m..];
        let norm = dot(&col[j..], &col[j..]).sqrt();
        let alpha = if col[j] > 0.0 { -norm } else { norm };
        // v = col[j..] - alpha e1, stored in place; vtv = 2 norm (norm + |col_j|).
        col[j] -= alpha;
        let vtv = dot(&col[j..], &col[j..]);
        if vtv > 0.0 {
            let v = &col[j..];
            for k in 0..(n - j - 1) {
                let ck = &mut right[k * m + j..(k + 1) * m];
                let f = 2.0 * dot(v, ck) / vtv;
                for (q, p) in ck.iter_mut().zip(v) {
                    *q -= f * p;
                }
            }
            let bb = &mut b[j..];
            let f = 2.0 * dot(v, bb) / vtv;
            for (q, p) in bb.iter_mut().zip(v) {
                *q -= f * p;
            }
        }
        // R_jj = alpha; keep it on the diagonal for the back substitution.
        col[j] = alpha;
        rdiag_max = rdiag_max.max(alpha.abs());
        rdiag_min = rdiag_min.min(alpha.abs());
    }
    if rdiag_min.is_nan() || rdiag_min <= 1e-13 * rdiag_max {
        return Err(Error::Underdetermined {
            reason: format!(
                "the regression matrix is numerically rank deficient (|R| ratio {:.1e}); \
                 lower the model orders or widen the band",
                rdiag_min / rdiag_max
            ),
        });
    }
    for j in (0..n).rev() {
        let mut s = b[j];
        for k in (j + 1)..n {
            s -= a[k * m + j] * x[k];
        }
        x[j] = s / a[j * m + j];
    }
    for j in 0..n {
        x[j] /= scale[j];
    }
    let residual_norm = b[n..].iter().map(|v| v * v).sum::<f64>().sqrt();
    Ok(LstsqInfo {
        cond_estimate: rdiag_max / rdiag_min,
        residual_norm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_polynomial_coefficients() {
        // Vandermonde in t on [0, 1]: a classically ill-conditioned fit.
        let m = 50;
        let n = 6;
        let coef = [1.0, -2.0, 0.5, 3.0, -1.0, 0.25];
        let mut a = vec![0.0; m * n];
        let mut b = vec![0.0; m];
        for i in 0..m {
            let t = i as f64 / (m - 1) as f64;
            for j in 0..n {
                a[j * m + i] = t.powi(j as i32);
                b[i] += coef[j] * t.powi(j as i32);
            }
        }
        let mut x = vec![0.0; n];
        let info = lstsq(&mut a, m, n, &mut b, &mut x).unwrap();
        for j in 0..n {
            assert!((x[j] - coef[j]).abs() < 1e-9, "{x:?}");
        }
        assert!(info.residual_norm < 1e-12);
    }

    #[test]
    fn rank_deficiency_is_reported() {
        let mut a = vec![1.0, 2.0, 3.0, 2.0, 4.0, 6.0];
        let mut b = vec![1.0, 1.0, 1.0];
        let mut x = vec![0.0; 2];
        assert!(matches!(
            lstsq(&mut a, 3, 2, &mut b, &mut x),
            Err(Error::Underdetermined { .. })
        ));
        let mut a = vec![1.0, 2.0];
        let mut b = vec![1.0];
        let mut x = vec![0.0; 2];
        assert!(lstsq(&mut a, 1, 2, &mut b, &mut x).is_err());
    }
}
