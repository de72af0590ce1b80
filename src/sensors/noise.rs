//! Seeded noise: one ChaCha generator per sensor, derived from the run seed and a fixed stream
//! number, so adding a sensor never changes another sensor's noise.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Stream numbers of the generators; never reuse one.
pub mod stream {
    pub const ODOMETRY: u64 = 1;
    pub const BARCODE: u64 = 2;
    pub const START_GUESS: u64 = 3;
    pub const CAMERA_LEFT: u64 = 4;
    pub const CAMERA_RIGHT: u64 = 5;
    pub const VIBRATION: u64 = 6;
}

pub struct Noise {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Noise {
    pub fn new(seed: u64, stream: u64) -> Noise {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Noise { rng, spare: None }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }

    /// Standard normal (Box–Muller, both values used).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = loop {
            let u = self.uniform();
            if u > 0.0 {
                break u;
            }
        };
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_moments() {
        let mut n = Noise::new(7, 1);
        let k = 20000;
        let xs: Vec<f64> = (0..k).map(|_| n.gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / k as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / k as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<f64> = {
            let mut n = Noise::new(3, 1);
            (0..4).map(|_| n.uniform()).collect()
        };
        let b: Vec<f64> = {
            let mut n = Noise::new(3, 2);
            (0..4).map(|_| n.uniform()).collect()
        };
        let c: Vec<f64> = {
            let mut n = Noise::new(3, 1);
            (0..4).map(|_| n.uniform()).collect()
        };
        assert_ne!(a, b);
        assert_eq!(a, c);
    }
}
