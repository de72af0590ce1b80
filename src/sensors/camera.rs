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
            add_noise(gray, &n, &sigma);
        }
    }
}

/// `g + sigma[g] z` for every pixel, rounded half away from zero and clamped to 0..=255: the bits
/// of `f32::round` and `clamp`, without libm's `roundf` call per pixel (3 % of the simulator's
/// time), so the loop runs on the lanes.
fn add_noise(gray: &mut [u8], z: &[f32], sigma: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { add_noise_avx2(gray, z, sigma) };
    }
    add_noise_impl(gray, z, sigma)
}

/// Eight pixels at a time: the sigmas gathered from the table, then the operations of
/// [`round_to_u8`] in the same order (a multiply and an add apart, no FMA: the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn add_noise_avx2(gray: &mut [u8], z: &[f32], sigma: &[f32]) {
    use std::arch::x86_64::*;
    let sigma: &[f32; 256] = sigma.try_into().expect("one sigma per gray level");
    let n = gray.len().min(z.len());
    let body = n - n % 8;
    let (zero, half, one, top) = (
        _mm256_setzero_ps(),
        _mm256_set1_ps(0.5),
        _mm256_set1_epi32(1),
        _mm256_set1_epi32(255),
    );
    for i in (0..body).step_by(8) {
        // SAFETY: i + 8 <= n <= both lengths; the gather's indices are bytes, inside the
        // 256-entry table.
        unsafe {
            let g8 = _mm_loadl_epi64(gray.as_ptr().add(i) as *const __m128i);
            let gi = _mm256_cvtepu8_epi32(g8);
            let s = _mm256_i32gather_ps::<4>(sigma.as_ptr(), gi);
            let zv = _mm256_loadu_ps(z.as_ptr().add(i));
            let x = _mm256_add_ps(_mm256_cvtepi32_ps(gi), _mm256_mul_ps(s, zv));
            let y = _mm256_max_ps(x, zero);
            let t = _mm256_cvttps_epi32(y);
            let frac = _mm256_sub_ps(y, _mm256_cvtepi32_ps(t));
            let up = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(frac, half));
            let r = _mm256_min_epi32(_mm256_add_epi32(t, _mm256_and_si256(up, one)), top);
            // 32-bit lanes to bytes: every lane is in 0..=255, so the saturating packs are exact.
            let p16 = _mm256_packus_epi32(r, r);
            let p8 = _mm256_packus_epi16(p16, p16);
            let lo = _mm256_castsi256_si128(p8);
            let hi = _mm256_extracti128_si256::<1>(p8);
            let bytes = (_mm_cvtsi128_si32(lo) as u32 as u64)
                | ((_mm_cvtsi128_si32(hi) as u32 as u64) << 32);
            std::ptr::write_unaligned(gray.as_mut_ptr().add(i) as *mut u64, bytes);
        }
    }
    add_noise_impl(&mut gray[body..n], &z[body..n], sigma)
}

#[inline(always)]
fn add_noise_impl(gray: &mut [u8], z: &[f32], sigma: &[f32]) {
    for (g, z) in gray.iter_mut().zip(z) {
        let v = *g as f32;
        *g = round_to_u8(v + sigma[*g as usize] * z);
    }
}

/// `x.round().clamp(0.0, 255.0) as u8` for finite `x` below 2^23, with exact operations only:
/// a negative `x` rounds to zero or below and clamps to 0; a non-negative one is its truncation,
/// plus one where the (exact) fraction is at least a half.
#[inline(always)]
fn round_to_u8(x: f32) -> u8 {
    let y = x.max(0.0);
    let t = y as i32;
    let r = t + i32::from(y - t as f32 >= 0.5);
    r.min(255) as u8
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
        *o = round_to_u8(*v);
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
    fn the_exact_rounding_gives_the_bits_of_round_and_clamp() {
        let reference = |x: f32| x.round().clamp(0.0, 255.0) as u8;
        // Every float near each half-integer and integer from -2 to 258, a ulp or two either
        // side, and a dense sweep.
        let mut xs = Vec::new();
        for k in -4..=516 {
            let m = k as f32 * 0.5;
            let mut lo = m;
            let mut hi = m;
            for _ in 0..3 {
                xs.extend([lo, hi]);
                lo = f32::from_bits(if lo > 0.0 {
                    lo.to_bits() - 1
                } else {
                    lo.to_bits() + 1
                });
                hi = f32::from_bits(if hi >= 0.0 {
                    hi.to_bits() + 1
                } else {
                    hi.to_bits() - 1
                });
            }
        }
        xs.extend((0..2_000_000).map(|i| -3.0 + i as f32 * 1.3e-4));
        xs.extend([0.49999997, -0.49999997, 254.5, 255.49998, -0.0, 1e6, -1e6]);
        for x in xs {
            assert_eq!(
                round_to_u8(x),
                reference(x),
                "x = {x:e} ({:#x})",
                x.to_bits()
            );
        }
        // The vectorised noise loop against the per-pixel formula it replaced.
        let sigma: Vec<f32> = (0..256).map(|v| 0.5 + (v as f32).sqrt() * 0.7).collect();
        let mut noise = Noise::new(3, 1);
        let gray: Vec<u8> = (0..4099).map(|i| (i * 37 % 256) as u8).collect();
        let mut z = vec![0.0f32; gray.len()];
        noise.fill_gaussian_fast(&mut z);
        let z: Vec<f32> = z.iter().map(|v| v * 60.0).collect();
        let mut fast = gray.clone();
        add_noise(&mut fast, &z, &sigma);
        let mut plain = gray.clone();
        add_noise_impl(&mut plain, &z, &sigma);
        assert_eq!(plain, fast, "the lanes and the plain loop differ");
        for ((g, f), zi) in gray.iter().zip(&fast).zip(&z) {
            let v = *g as f32;
            assert_eq!(*f, reference(v + sigma[*g as usize] * zi));
        }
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
