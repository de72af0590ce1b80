//! Seeded noise: one ChaCha generator per sensor, derived from the run seed and a fixed stream
//! number, so adding a sensor never changes another sensor's noise.

use std::sync::OnceLock;

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Stream numbers of the generators; never reuse one.
pub mod stream {
    /// Wheel encoder slip.
    pub const ODOMETRY: u64 = 1;
    /// Bar-code scanner bearing noise and dropouts.
    pub const BARCODE: u64 = 2;
    /// The operator's guess of the start pose.
    pub const START_GUESS: u64 = 3;
    /// Left camera image noise.
    pub const CAMERA_LEFT: u64 = 4;
    /// Right camera image noise.
    pub const CAMERA_RIGHT: u64 = 5;
    /// Mast vibration of the cameras.
    pub const VIBRATION: u64 = 6;
}

/// A seeded random source for one sensor (ChaCha8, one stream per use), so runs are reproducible
/// and adding draws in one sensor does not change another's.
pub struct Noise {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Noise {
    /// The generator for `stream` (one of [`stream`]) of run `seed`.
    pub fn new(seed: u64, stream: u64) -> Noise {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Noise { rng, spare: None }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }

    /// 64 random bits.
    pub fn bits(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// Fill `out` with standard normal samples quantised to 4096 levels (inverse CDF at the
    /// level centres), four samples per 64 random bits: for image noise, where Box–Muller per
    /// pixel cost 20 ms a 640 x 480 stereo pair.
    pub fn fill_gaussian_fast(&mut self, out: &mut [f32]) {
        let table = normal_table();
        for chunk in out.chunks_mut(4) {
            let mut r = self.rng.next_u64();
            for v in chunk {
                *v = table[(r & 0xfff) as usize];
                r >>= 16;
            }
        }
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

/// Standard normal quantiles at (i + 0.5) / 4096, i = 0..4096.
fn normal_table() -> &'static [f32; 4096] {
    static TABLE: OnceLock<[f32; 4096]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0f32; 4096];
        for (i, v) in t.iter_mut().enumerate() {
            *v = inverse_normal_cdf((i as f64 + 0.5) / 4096.0) as f32;
        }
        t
    })
}

/// Acklam's rational approximation of the standard normal quantile (relative error < 1.2e-9).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let lo = 0.02425;
    if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p > 1.0 - lo {
        -inverse_normal_cdf(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod fast_tests {
    use super::*;

    #[test]
    fn fast_gaussian_has_unit_moments() {
        let mut n = Noise::new(11, 4);
        let mut v = vec![0.0f32; 100_000];
        n.fill_gaussian_fast(&mut v);
        let mean = v.iter().map(|x| *x as f64).sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (*x as f64 - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var - 1.0).abs() < 0.03, "{var}");
        assert!((inverse_normal_cdf(0.975) - 1.959964).abs() < 1e-5);
    }
}
