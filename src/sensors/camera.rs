//! The camera model after the render: the rig that is really rendered (the calibration the stack
//! is given, plus a configured calibration error), a seeded vibration of the mast per frame, and
//! image degradation (optional Gaussian blur, Gaussian read noise, signal-dependent shot noise).
//! Every term can be switched off ([`CameraModel::ideal`]) for truth tests.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::noise::Noise;
use crate::robot::{Intrinsics, StereoRig};

#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// Read noise, gray levels (1 sigma).
    pub noise_sigma: f64,
    /// Shot noise: sigma = shot_noise * sqrt(gray level).
    pub shot_noise: f64,
    /// Gaussian blur of the optics, pixels (0 = none).
    pub blur_sigma: f64,
    /// Mast vibration: a random rotation per frame, radians (1 sigma per axis).
    pub vibration: f64,
    /// Rotation of the true right camera against its calibration (roll, pitch, yaw), radians.
    pub right_rotation_error: [f64; 3],
    /// True baseline minus calibrated, metres.
    pub baseline_error: f64,
    /// True focal lengths = calibrated * (1 + focal_error).
    pub focal_error: f64,
}

impl CameraModel {
    pub fn ideal() -> CameraModel {
        CameraModel {
            noise_sigma: 0.0,
            shot_noise: 0.0,
            blur_sigma: 0.0,
            vibration: 0.0,
            right_rotation_error: [0.0; 3],
            baseline_error: 0.0,
            focal_error: 0.0,
        }
    }

    /// The intrinsics and mounts that are really rendered.
    pub fn true_rig(&self, calib: &StereoRig) -> (Intrinsics, Isometry3<f64>, Isometry3<f64>) {
        let mut k = calib.intrinsics;
        k.fx *= 1.0 + self.focal_error;
        k.fy *= 1.0 + self.focal_error;
        let [r, p, y] = self.right_rotation_error;
        let left_from_right = Isometry3::from_parts(
            Translation3::new(calib.baseline + self.baseline_error, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(r, p, y),
        );
        (
            k,
            calib.robot_from_left,
            calib.robot_from_left * left_from_right,
        )
    }

    /// This frame's vibration of the mast, a small rotation about the left camera.
    pub fn shake(&self, noise: &mut Noise) -> UnitQuaternion<f64> {
        let (a, b, c) = (noise.gaussian(), noise.gaussian(), noise.gaussian());
        UnitQuaternion::from_euler_angles(
            a * self.vibration,
            b * self.vibration,
            c * self.vibration,
        )
    }

    /// Blur, then noise, in place. The noise draws are made for every pixel in order, so the
    /// sequence depends only on the seed and the image size.
    pub fn degrade(&self, gray: &mut [u8], width: usize, height: usize, noise: &mut Noise) {
        if self.blur_sigma > 0.0 {
            blur(gray, width, height, self.blur_sigma);
        }
        if self.noise_sigma > 0.0 || self.shot_noise > 0.0 {
            let sigma: Vec<f32> = (0..256)
                .map(|v| {
                    (self.noise_sigma.powi(2) + self.shot_noise.powi(2) * v as f64).sqrt() as f32
                })
                .collect();
            let mut n = vec![0.0f32; gray.len()];
            noise.fill_gaussian_fast(&mut n);
            for (g, z) in gray.iter_mut().zip(&n) {
                let v = *g as f32;
                *g = (v + sigma[*g as usize] * z).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Separable Gaussian blur with clamped borders.
fn blur(img: &mut [u8], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-r..=r)
        .map(|x| (-(x * x) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / sum).collect();
    let src: Vec<f64> = img.iter().map(|&v| v as f64).collect();
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, kv) in kernel.iter().enumerate() {
                let xx = (x as i64 + i as i64 - r).clamp(0, w as i64 - 1) as usize;
                acc += kv * src[y * w + xx];
            }
            tmp[y * w + x] = acc;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, kv) in kernel.iter().enumerate() {
                let yy = (y as i64 + i as i64 - r).clamp(0, h as i64 - 1) as usize;
                acc += kv * tmp[yy * w + x];
            }
            img[y * w + x] = acc.round().clamp(0.0, 255.0) as u8;
        }
    }
}
