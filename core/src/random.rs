//! Seeded randomness: the one policy for every random draw of the stack
//! (sensor noise, perception jitter, the campaign's plants). A draw is a
//! pure function of a seed and a key (a publication or cycle index, a run
//! number): each (seed, key) gets its own ChaCha8 stream, so a retransmitted
//! state, a replayed run or an in-process loop draws exactly the same
//! numbers whatever came before. Domains keep streams independent when two
//! users of randomness are given the same seed.

use rand::{Rng, SeedableRng};

/// A reproducible stream of random numbers.
pub type Stream = rand::rngs::ChaCha8Rng;

/// Who draws: streams of different domains are independent for any seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domain {
    /// Anything without a domain of its own (the campaign's plant draws).
    General,
    /// The noise of one published state (key: the publication index).
    SensorNoise,
    /// The perception jitter of one planning cycle (key: the cycle).
    PerceptionJitter,
}

impl Domain {
    fn tag(self) -> u64 {
        match self {
            Domain::General => 0,
            Domain::SensorNoise => 1,
            Domain::PerceptionJitter => 2,
        }
    }
}

/// The stream of `key` under `seed` (domain [`Domain::General`]).
pub fn stream(seed: u64, key: u64) -> Stream {
    stream_in(Domain::General, seed, key)
}

/// The stream of `key` under `seed` in `domain`: ChaCha8 keyed by the seed
/// and the domain, on stream number `key`.
pub fn stream_in(domain: Domain, seed: u64, key: u64) -> Stream {
    let mut cipher_key = [0u8; 32];
    cipher_key[..8].copy_from_slice(&seed.to_le_bytes());
    cipher_key[8..16].copy_from_slice(&domain.tag().to_le_bytes());
    let mut rng = Stream::from_seed(cipher_key);
    rng.set_stream(key);
    rng
}

/// Uniform in [0, 1), from the top 53 bits of one draw.
pub fn unit(rng: &mut impl Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform in [lo, hi) (one draw).
pub fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * unit(rng)
}

/// Gaussian with mean 0 and standard deviation `sigma`, by Box–Muller.
/// Always two draws, also for sigma 0 (which gives 0): changing one sigma
/// does not shift the numbers another element gets.
pub fn normal(rng: &mut impl Rng, sigma: f64) -> f64 {
    // 1 - unit is in (0, 1]: the logarithm stays finite.
    let radius = (-2.0 * (1.0 - unit(rng)).ln()).sqrt();
    let angle = std::f64::consts::TAU * unit(rng);
    sigma * radius * angle.cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_is_a_pure_function_of_seed_and_key() {
        let draw = |seed, key| unit(&mut stream(seed, key));
        assert_eq!(draw(7, 3), draw(7, 3));
        assert_ne!(draw(7, 3), draw(7, 4));
        assert_ne!(draw(7, 3), draw(8, 3));
        let a = unit(&mut stream_in(Domain::SensorNoise, 7, 3));
        let b = unit(&mut stream_in(Domain::PerceptionJitter, 7, 3));
        assert_ne!(a, b, "domains share a stream");
    }

    #[test]
    fn uniform_and_normal_have_their_moments() {
        let n = 40_000;
        let mut rng = stream(1, 0);
        let (mut sum, mut sum_sq, mut low, mut high) = (0.0, 0.0, f64::MAX, f64::MIN);
        for _ in 0..n {
            let x = uniform(&mut rng, -2.0, 3.0);
            low = low.min(x);
            high = high.max(x);
            sum += x;
        }
        assert!(low >= -2.0 && high < 3.0 && low < -1.99 && high > 2.99);
        assert!((sum / n as f64 - 0.5).abs() < 0.03, "uniform mean");
        sum = 0.0;
        for _ in 0..n {
            let x = normal(&mut rng, 2.0);
            sum += x;
            sum_sq += x * x;
        }
        let mean = sum / n as f64;
        let sigma = (sum_sq / n as f64 - mean * mean).sqrt();
        // 4 standard errors.
        assert!(mean.abs() < 4.0 * 2.0 / (n as f64).sqrt(), "mean {mean}");
        assert!((sigma - 2.0).abs() < 0.03, "sigma {sigma}");
        assert_eq!(normal(&mut rng, 0.0), 0.0);
    }
}
