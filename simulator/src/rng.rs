//! The one random source of the simulator: a ChaCha8 stream per named purpose, seeded
//! explicitly, so that a seed fixes every draw of a run (no global or time-seeded RNG).

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// Mixes a run seed with a stream number into an independent 64-bit seed (SplitMix64).
fn mix(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Gaussian and uniform draws from one seeded ChaCha8 stream.
#[derive(Debug, Clone)]
pub struct GaussianSource {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl GaussianSource {
    /// The stream `stream` of run seed `seed`. Different streams of one seed are independent.
    pub fn new(seed: u64, stream: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(mix(seed, stream)),
            spare: None,
        }
    }

    /// Uniform on the open interval (0, 1), 53 bits.
    pub fn uniform_open01(&mut self) -> f64 {
        // (k + 0.5) / 2^53 for k in [0, 2^53): never 0, never 1.
        let k = self.rng.next_u64() >> 11;
        (k as f64 + 0.5) * (1.0 / 9_007_199_254_740_992.0)
    }

    /// Standard normal N(0, 1) by the Box–Muller transform (pairs; the second is kept).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.uniform_open01();
        let u2 = self.uniform_open01();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// N(mean, sigma²).
    pub fn normal(&mut self, mean: f64, sigma: f64) -> f64 {
        mean + sigma * self.standard_normal()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_and_stream_repeat_bit_for_bit() {
        let mut a = GaussianSource::new(7, 1);
        let mut b = GaussianSource::new(7, 1);
        for _ in 0..1000 {
            assert_eq!(a.standard_normal().to_bits(), b.standard_normal().to_bits());
        }
    }

    #[test]
    fn streams_and_seeds_differ() {
        let mut a = GaussianSource::new(7, 1);
        let mut b = GaussianSource::new(7, 2);
        let mut c = GaussianSource::new(8, 1);
        let (x, y, z) = (
            a.standard_normal(),
            b.standard_normal(),
            c.standard_normal(),
        );
        assert_ne!(x, y);
        assert_ne!(x, z);
    }

    #[test]
    fn standard_normal_has_unit_variance_and_zero_mean() {
        let mut g = GaussianSource::new(42, 0);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| g.standard_normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
    }
}
