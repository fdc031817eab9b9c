//! Published models of the founding paper (Tang, Zhu, Shen, Li 2014), for tests,
//! demos and comparisons. Coefficients as printed; fs = 1 kHz.

use crate::poly::polymul;
use crate::tf::{Domain, Tf};

/// Sample rate of the paper's identified models, Hz.
pub const FS: f64 = 1000.0;

/// Gain of eq. 25 (negative: the paper's identified loop inverts sign at high frequency).
pub const EQ25_GAIN: f64 = -0.00033983;

/// Numerator quadratics of eq. 25, descending powers of z.
pub const EQ25_NUM: [[f64; 3]; 3] = [
    [1.0, -8.259, 6.7640],
    [1.0, -1.804, 0.9337],
    [1.0, -2.079, 5.371],
];

/// Denominator quadratics of eq. 25, descending powers of z.
pub const EQ25_DEN: [[f64; 3]; 3] = [
    [1.0, -1.881, 0.8908],
    [1.0, -1.808, 0.9063],
    [1.0, -1.825, 0.9551],
];

/// Eq. 26 (the paper's ZMETC inverse): numerator and denominator quadratics and gain
/// `1/0.00033983`, as printed (the sign of eq. 25's gain sits in the reciprocal factors).
pub const EQ26_NUM: [[f64; 3]; 3] = [
    [1.0, -1.881, 0.8908],
    [1.0, -1.808, 0.9063],
    [1.0, -1.825, 0.9551],
];

/// Denominator quadratics of eq. 26, in the paper's order.
pub const EQ26_DEN: [[f64; 3]; 3] = [
    [7.337, -7.764, 0.9219],
    [1.0, -1.804, 0.9337],
    [5.371, -2.079, 1.0],
];

/// Gain of eq. 26.
pub const EQ26_GAIN: f64 = 1.0 / 0.00033983;

fn expand(q: &[[f64; 3]; 3], k: f64) -> Vec<f64> {
    let p = polymul(&polymul(&q[0], &q[1]), &q[2]);
    p.iter().map(|v| v * k).collect()
}

/// The identified TVC-controlled table of eq. 25 (6 zeros, 6 poles, relative degree 0).
pub fn eq25() -> Tf {
    Tf {
        num: expand(&EQ25_NUM, EQ25_GAIN),
        den: expand(&EQ25_DEN, 1.0),
        domain: Domain::discrete(FS),
    }
}

/// The paper's ZMETC inverse of eq. 25, eq. 26, with its printed coefficients.
pub fn eq26() -> Tf {
    let den = expand(&EQ26_DEN, 1.0);
    let lead = den[0];
    Tf {
        num: expand(&EQ26_NUM, EQ26_GAIN / lead),
        den: den.iter().map(|v| v / lead).collect(),
        domain: Domain::discrete(FS),
    }
}
