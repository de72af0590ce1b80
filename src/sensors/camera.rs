//! The camera model after the render: the rig that is really rendered (the calibration the stack
//! is given, plus a configured calibration error), a seeded vibration of the mast per frame, and
//! image degradation (optional Gaussian blur, Gaussian read noise, signal-dependent shot noise).
//! Every term can be switched off ([`CameraModel::ideal`]) for truth tests. The model's
//! parameters are part of what the robot truly is ([`crate::robot::RobotTruth`]); what they do
//! to the images is here.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::noise::Noise;
pub use crate::robot::CameraModel;
use crate::robot::{Intrinsics, StereoRig};

impl CameraModel {
    /// A camera model that changes nothing: no noise, blur, vibration or calibration error.
    pub fn ideal() -> CameraModel {
        CameraModel {
            noise_sigma: 0.0,
            shot_noise: 0.0,
            blur_sigma: 0.0,
            vibration: 0.0,
            right_rotation_error: [0.0; 3],
            baseline_error: 0.0,
            focal_error: 0.0,
            principal_point_error: [0.0; 2],
        }
    }

    /// The intrinsics and mounts that are really rendered.
    pub fn true_rig(&self, calib: &StereoRig) -> (Intrinsics, Isometry3<f64>, Isometry3<f64>) {
        let mut k = calib.intrinsics;
        k.fx *= 1.0 + self.focal_error;
        k.fy *= 1.0 + self.focal_error;
        k.cx += self.principal_point_error[0];
        k.cy += self.principal_point_error[1];
        // Roll, pitch and yaw about the camera's forward, left and up axes (the URDF's rpy),
        // turned into the optical frame (x right, y down, z forward).
        let [r, p, y] = self.right_rotation_error;
        let body_to_optical =
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
                nalgebra::Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
            ));
        let rotation = body_to_optical
            * UnitQuaternion::from_euler_angles(r, p, y)
            * body_to_optical.inverse();
        let left_from_right = Isometry3::from_parts(
            Translation3::new(calib.baseline + self.baseline_error, 0.0, 0.0),
            rotation,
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

/// Gaussian blur with clamped borders, through the perception image core (separable, f32).
fn blur(img: &mut [u8], w: usize, h: usize, sigma: f64) {
    use crate::perception::image::{Gaussian, ImageF32, gaussian_blur};
    let Ok(src) = ImageF32::from_u8(w, h, img) else {
        return;
    };
    let (mut tmp, mut dst) = (ImageF32::new(w, h), ImageF32::new(w, h));
    gaussian_blur(&src, &Gaussian::new(sigma as f32), &mut tmp, &mut dst);
    for (o, v) in img.iter_mut().zip(&dst.data) {
        *o = v.round().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(v: &[u8]) -> (f64, f64) {
        let m = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        (
            m,
            (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt(),
        )
    }

    #[test]
    fn noise_has_the_configured_read_and_shot_parts() {
        let mut m = CameraModel::ideal();
        m.noise_sigma = 3.0;
        let mut img = vec![100u8; 200 * 200];
        m.degrade(&mut img, 200, 200, &mut Noise::new(1, 9));
        let (mean, sd) = stats(&img);
        assert!(
            (mean - 100.0).abs() < 0.2 && (sd - 3.0).abs() < 0.15,
            "{mean} {sd}"
        );
        // Shot noise grows with the signal: sigma = shot * sqrt(level).
        m.noise_sigma = 0.0;
        m.shot_noise = 0.5;
        let mut dark = vec![16u8; 200 * 200];
        let mut bright = vec![196u8; 200 * 200];
        m.degrade(&mut dark, 200, 200, &mut Noise::new(2, 9));
        m.degrade(&mut bright, 200, 200, &mut Noise::new(3, 9));
        let (sd_dark, sd_bright) = (stats(&dark).1, stats(&bright).1);
        assert!(
            (sd_dark - 2.0).abs() < 0.2 && (sd_bright - 7.0).abs() < 0.3,
            "{sd_dark} {sd_bright}"
        );
    }

    #[test]
    fn blur_smooths_and_ideal_changes_nothing() {
        let mut img: Vec<u8> = (0..64 * 64)
            .map(|i| if (i / 64 + i % 64) % 2 == 0 { 200 } else { 50 })
            .collect();
        let orig = img.clone();
        CameraModel::ideal().degrade(&mut img, 64, 64, &mut Noise::new(1, 9));
        assert_eq!(img, orig);
        let mut m = CameraModel::ideal();
        m.blur_sigma = 1.0;
        m.degrade(&mut img, 64, 64, &mut Noise::new(1, 9));
        assert!(stats(&img).1 < 0.2 * stats(&orig).1);
    }

    #[test]
    fn calibration_error_moves_the_rendered_right_camera() {
        let robot = crate::robot::Robot::load(&crate::robot::Robot::default_path()).expect("robot");
        let mut m = CameraModel::ideal();
        let (k0, l0, r0) = m.true_rig(&robot.cameras);
        assert_eq!(k0, robot.cameras.intrinsics);
        assert_eq!(l0, robot.cameras.robot_from_left);
        let d = r0.inverse() * robot.cameras.robot_from_right;
        assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12);
        m.right_rotation_error = [0.0, 0.0, 0.01];
        // A yaw (about the camera's up axis) is a turn about the optical frame's y (down).
        let (_, _, r_yaw) = m.true_rig(&robot.cameras);
        let axis = (l0.inverse() * r_yaw).rotation.axis().expect("a rotation");
        assert!((axis.y.abs() - 1.0).abs() < 1e-9, "{axis:?}");
        m.baseline_error = 0.002;
        m.focal_error = 0.01;
        let (k, l, r) = m.true_rig(&robot.cameras);
        let lr = l.inverse() * r;
        assert!((lr.translation.vector.x - 0.302).abs() < 1e-9);
        assert!((lr.rotation.angle() - 0.01).abs() < 1e-9);
        assert!((k.fx - 505.0).abs() < 1e-9);
    }
}
