//! The seeded noise sources: ChaCha8 (a named algorithm whose output does not
//! change between versions of `rand`) and two transforms to the normal
//! distribution written here: Box–Muller ([`Gaussian`], for the references, the
//! study's variants and the tests) and the ziggurat ([`Ziggurat`], for the twin's
//! sensor noise, drawn on every tick).

use rand::rngs::ChaCha8Rng;
use rand::{Rng, SeedableRng};

/// A seeded source of standard normal samples.
#[derive(Debug)]
pub struct Gaussian {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Gaussian {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Gaussian {
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare: None,
        }
    }

    /// A uniform sample in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        uniform_of(&mut self.rng)
    }

    /// The next standard normal sample.
    pub fn sample(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let t = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * t.sin());
        r * t.cos()
    }

    /// `n` standard normal samples.
    pub fn samples(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.sample()).collect()
    }
}

/// A uniform sample in (0, 1] from 53 random bits of `rng`.
fn uniform_of(rng: &mut ChaCha8Rng) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
}

/// Layers of [`Ziggurat`]'s table, and its base layer's right edge and the area
/// of each layer (Marsaglia and Tsang 2000, for 128 layers).
const ZIG_LAYERS: usize = 128;
const ZIG_R: f64 = 3.442_619_855_899;
const ZIG_V: f64 = 9.912_563_035_262_17e-3;

/// A seeded source of standard normal samples by the ziggurat method (Marsaglia
/// and Tsang 2000, in Doornik's 2005 form, whose layer index and abscissa come
/// from separate bits of one draw). Exact in distribution, as Box–Muller is, and
/// cheaper: 97.2 % of draws end in a compare and a multiply (the test
/// `the_ziggurat_s_layers_have_equal_areas` computes the share from the table),
/// where [`Gaussian`] takes a logarithm, a square root and a sine and cosine per
/// pair. The twin draws its sensor noise from it, two samples per tick: in `perf
/// record` of `sismo bench --only twin_tvc_10s` (3 sub-steps) the noise took 6.9 %
/// of the run through [`Gaussian`] and 1.8 % through this, ChaCha8 included.
#[derive(Debug)]
pub struct Ziggurat {
    rng: ChaCha8Rng,
    /// The layers' right edges x₀ > x₁ = R > … > x₁₂₈ = 0 (x₀ = V/f(R) is the
    /// base layer's width, tail included, as if it were a rectangle).
    x: Box<[f64; ZIG_LAYERS + 1]>,
    /// x_{i+1}/x_i: below it a layer's sample lies inside the layer above.
    ratio: Box<[f64; ZIG_LAYERS]>,
}

impl Ziggurat {
    /// A generator for `seed` (allocates its tables; sampling does not).
    pub fn new(seed: u64) -> Self {
        let f = |x: f64| (-0.5 * x * x).exp();
        let mut x = Box::new([0.0; ZIG_LAYERS + 1]);
        x[0] = ZIG_V / f(ZIG_R);
        x[1] = ZIG_R;
        for i in 2..ZIG_LAYERS {
            x[i] = (-2.0 * (ZIG_V / x[i - 1] + f(x[i - 1])).ln()).sqrt();
        }
        x[ZIG_LAYERS] = 0.0;
        let ratio = Box::new(std::array::from_fn(|i| x[i + 1] / x[i]));
        Ziggurat {
            rng: ChaCha8Rng::seed_from_u64(seed),
            x,
            ratio,
        }
    }

    /// A uniform sample in (0, 1].
    fn uniform(&mut self) -> f64 {
        uniform_of(&mut self.rng)
    }

    /// The next standard normal sample.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        loop {
            let bits = self.rng.next_u64();
            let i = (bits & (ZIG_LAYERS as u64 - 1)) as usize;
            // 53 further bits: u uniform on [−1, 1).
            let u = 2.0 * ((bits >> 11) as f64 / (1u64 << 53) as f64) - 1.0;
            if u.abs() < self.ratio[i] {
                return u * self.x[i];
            }
            if i == 0 {
                return self.tail(u < 0.0);
            }
            // The wedge between the layer's rectangle and the curve.
            let x = u * self.x[i];
            let (xi, xj) = (self.x[i], self.x[i + 1]);
            let f0 = (-0.5 * (xi * xi - x * x)).exp();
            let f1 = (-0.5 * (xj * xj - x * x)).exp();
            if f1 + self.uniform() * (f0 - f1) < 1.0 {
                return x;
            }
        }
    }

    /// A sample of the tail beyond R (Marsaglia 1964), on the side `negative`.
    #[cold]
    fn tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = self.uniform().ln() / ZIG_R;
            let y = self.uniform().ln();
            if -2.0 * y >= x * x {
                return if negative { x - ZIG_R } else { ZIG_R - x };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Φ on a grid of step 1e-3 over [−8, 8] by Simpson's rule on the density (an
    /// oracle independent of either sampler): (grid, Φ at its points).
    fn normal_cdf_grid() -> (Vec<f64>, Vec<f64>) {
        let h = 1e-3;
        let n = 16_000;
        let pdf = |t: f64| (-0.5 * t * t).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let xs: Vec<f64> = (0..=n).map(|i| -8.0 + i as f64 * h).collect();
        let mut cdf = vec![0.0; n + 1];
        for i in 1..=n {
            let (a, b) = (xs[i - 1], xs[i]);
            let s = (b - a) / 6.0 * (pdf(a) + 4.0 * pdf(0.5 * (a + b)) + pdf(b));
            cdf[i] = cdf[i - 1] + s;
        }
        (xs, cdf)
    }

    /// Two million samples of each sampler against the normal distribution: the
    /// first four moments, the Kolmogorov–Smirnov distance on the grid of
    /// [`normal_cdf_grid`] (below the 1 % critical value 1.63/√n), a chi-square
    /// over 80 bins of width 0.1 and the two tails (below its 0.1 % critical
    /// value), and the mass beyond the ziggurat's base R = 3.44 and beyond 4
    /// (within four binomial standard deviations).
    #[test]
    fn both_samplers_draw_the_normal_distribution() {
        let (xs, cdf) = normal_cdf_grid();
        let n = 2_000_000;
        let mut zig = Ziggurat::new(11);
        let mut bm = Gaussian::new(11);
        for (name, mut v) in [
            (
                "ziggurat",
                (0..n).map(|_| zig.sample()).collect::<Vec<f64>>(),
            ),
            ("box-muller", bm.samples(n)),
        ] {
            let nf = n as f64;
            let mean = v.iter().sum::<f64>() / nf;
            let m = |k: i32| v.iter().map(|x| (x - mean).powi(k)).sum::<f64>() / nf;
            let (var, skew, kurt) = (m(2), m(3) / m(2).powf(1.5), m(4) / (m(2) * m(2)));
            assert!(mean.abs() < 3e-3, "{name}: mean {mean}");
            assert!((var - 1.0).abs() < 5e-3, "{name}: variance {var}");
            assert!(skew.abs() < 1e-2, "{name}: skewness {skew}");
            assert!((kurt - 3.0).abs() < 2e-2, "{name}: kurtosis {kurt}");
            v.sort_by(f64::total_cmp);
            let below = |t: f64| v.partition_point(|x| *x < t) as f64 / nf;
            let ks = xs
                .iter()
                .zip(&cdf)
                .map(|(x, c)| (below(*x) - c).abs())
                .fold(0.0, f64::max);
            assert!(ks * nf.sqrt() < 1.63, "{name}: KS distance {ks:.2e}");
            // Bins [−4, −3.9), …, [3.9, 4) and the two tails; Φ read off the grid
            // (the bins' edges are grid points).
            let at = |x: f64| cdf[((x + 8.0) / 1e-3).round() as usize];
            let mut chi2 = 0.0;
            let mut edges: Vec<f64> = (0..=80).map(|i| -4.0 + 0.1 * i as f64).collect();
            edges.insert(0, -8.0);
            edges.push(8.0);
            for w in edges.windows(2) {
                let expected = nf * (at(w[1]) - at(w[0]));
                let seen = nf * (below(w[1]) - below(w[0]));
                chi2 += (seen - expected).powi(2) / expected;
            }
            // 81 degrees of freedom: the 0.1 % critical value is 124.8.
            assert!(chi2 < 124.8, "{name}: chi-square {chi2:.1} over 82 bins");
            for t in [ZIG_R, 4.0] {
                let p = 2.0 * at(-t);
                let seen = nf * (below(-t) + 1.0 - below(t));
                let sd = (nf * p * (1.0 - p)).sqrt();
                assert!(
                    (seen - nf * p).abs() < 4.0 * sd,
                    "{name}: {seen} beyond ±{t}, expected {:.0}",
                    nf * p
                );
            }
        }
    }

    /// The table: x₁ = R, the layers shrink to x₁₂₈ = 0, and each has the same
    /// area V (the rectangle x_i·(f(x_{i+1}) − f(x_i)); the base layer's is
    /// R·f(R) plus the tail, checked through x₀ = V/f(R)).
    #[test]
    fn the_ziggurat_s_layers_have_equal_areas() {
        let z = Ziggurat::new(0);
        let f = |x: f64| (-0.5 * x * x).exp();
        assert_eq!(z.x[1], ZIG_R);
        assert_eq!(z.x[ZIG_LAYERS], 0.0);
        for i in 1..ZIG_LAYERS {
            assert!(z.x[i + 1] < z.x[i], "layer {i}");
            let area = z.x[i] * (f(z.x[i + 1]) - f(z.x[i]));
            // The top layer ends at 0 by construction and takes up the rounding
            // of R and V through the recursion: 1.2e-9 off; the others are within 1e-11.
            let tol = if i + 1 == ZIG_LAYERS { 2e-9 } else { 1e-11 };
            assert!((area / ZIG_V - 1.0).abs() < tol, "layer {i}: {area}");
        }
        // A draw picks a layer uniformly and ends at once when |u| is below the
        // layer's ratio: the share of draws that do.
        let fast = z.ratio.iter().sum::<f64>() / ZIG_LAYERS as f64;
        assert!((fast - 0.9724).abs() < 1e-4, "{fast}");
    }
}
