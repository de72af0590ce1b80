//! Self-calibration of the stereo pair's rectification, on-line, from the vertical disparity of
//! the matched corners (beyond the seed: its §7 calls calibration the Achilles' heel of depth
//! from stereo; this is one of the cures it does not try).
//!
//! A rectified pair has no vertical disparity: every scene point lies on the same row in both
//! images, whatever its depth. A small rotation ω of the true right camera against its
//! calibration (about the right optical frame's axes: x right, y down, z forward) moves the
//! right image of a point at normalised coordinates (x, y) to first order by
//!
//! ```text
//! horizontally  −ωy (1 + x²) + ωx x y + ωz y
//! vertically     ωx (1 + y²) − ωy x y − ωz x
//! ```
//!
//! and nothing else of the rig's errors does vertically: an error of the baseline's length is a
//! translation along the rows, a focal or principal-point error common to both cameras scales or
//! shifts both images alike, and the mast's vibration shakes the whole rig. So the vertical
//! disparity of the matches measures the rotation, all three of its angles: the pitch (ωx, about
//! x) from the constant term, the roll (ωz) from the term in x, the yaw (ωy) from the term in
//! x y. The yaw, which moves every disparity and is what ruins depth from stereo (tests in
//! `docs/CALIBRATION.md`), is the least observable: its term is zero on the image's central row
//! and column, so it needs corners off both, and it is measured about 5 times less precisely
//! than the pitch.
//!
//! Each frame, the right corners are mapped through the correction homography K E K⁻¹ (K the
//! calibrated intrinsics, E the estimated rotation) before matching, and the epipolar band is
//! widened by 3 σ of the estimate's vertical correction at the image's corners (at most
//! [`RectificationParams::search_px`]), so that a pair too far off for the calibrated band
//! still matches while the estimate is young. The frame's matches vote, by RANSAC over
//! three-match hypotheses, for the rotation their vertical disparities agree on; its inliers are
//! folded into a least-squares estimate that forgets old frames by
//! [`RectificationParams::memory_frames`] and holds a prior at the calibration (zero). The
//! correction applied moves to the estimate only when the two differ by more than the estimate's
//! uncertainty allows (a Mahalanobis test at 99 %): a correction that followed every wobble of
//! the estimate would move the disparities from frame to frame by a few tenths of a pixel, which
//! whatever follows disparities over time reads as motion.
//!
//! The matches' right positions and disparities are then those of the corrected (rectified)
//! right image, so everything downstream (triangulation, DGL verification, the observables'
//! floor) sees a rectified pair.

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::PerceptionError;
use super::observables::Draw;
use super::stereo::StereoMatch;

/// The settings of the self-calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RectificationParams {
    /// Widest extra epipolar band searched, pixels (either side of the corrected row). The
    /// largest vertical disparity it can catch from the start; 12 px is about 1.2° of pitch at
    /// fy = 554.
    pub search_px: f32,
    /// A match is an inlier of a rotation within this many pixels of its vertical disparity.
    pub inlier_px: f64,
    /// 1-sigma noise of a match's vertical disparity, pixels.
    pub sigma_px: f64,
    /// Frames the estimate remembers: a frame k frames old weighs (1 − 1/memory)^k.
    pub memory_frames: f64,
    /// RANSAC hypotheses per frame.
    pub rounds: usize,
    /// Fewest matches (and inliers) a frame needs to count.
    pub min_matches: usize,
    /// 1-sigma prior of each angle about the calibration, degrees.
    pub prior_deg: f64,
}

impl Default for RectificationParams {
    fn default() -> Self {
        RectificationParams {
            search_px: 12.0,
            inlier_px: 1.0,
            sigma_px: 0.3,
            memory_frames: 100.0,
            rounds: 64,
            min_matches: 15,
            prior_deg: 1.5,
        }
    }
}

impl RectificationParams {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let range = |v: f64, lo: f64, hi: f64, name: &str| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(PerceptionError::parameter(
                    name,
                    format!("must lie in [{lo}, {hi}], got {v}"),
                ))
            }
        };
        range(self.search_px as f64, 0.0, 100.0, "search_px")?;
        range(self.inlier_px, 0.05, 20.0, "inlier_px")?;
        range(self.sigma_px, 0.01, 10.0, "sigma_px")?;
        range(self.memory_frames, 1.0, 100_000.0, "memory_frames")?;
        range(self.rounds as f64, 1.0, 10_000.0, "rounds")?;
        range(self.min_matches as f64, 3.0, 10_000.0, "min_matches")?;
        range(self.prior_deg, 0.01, 10.0, "prior_deg")?;
        Ok(())
    }
}

/// The estimate after a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectificationEstimate {
    /// The right camera's rotation against its calibration, about its optical axes (x right,
    /// y down, z forward), radians.
    pub omega: [f64; 3],
    /// 1-sigma of each angle, radians.
    pub sigma: [f64; 3],
    /// The rotation the correction applies (the estimate, once it has moved from the last
    /// applied one by more than its uncertainty), radians.
    pub applied: [f64; 3],
    /// Frames that have counted so far.
    pub frames: usize,
    /// Inliers of the last frame that counted.
    pub inliers: usize,
    /// The extra epipolar band the next frame is matched with, pixels.
    pub band_px: f32,
}

impl RectificationEstimate {
    /// The rotation as the robot file's `camera_model.right_rotation_error_deg` writes it: roll,
    /// pitch and yaw about the camera's forward, left and up axes, degrees (to first order).
    pub fn roll_pitch_yaw_deg(&self) -> [f64; 3] {
        let [x, y, z] = self.omega;
        [z.to_degrees(), (-x).to_degrees(), (-y).to_degrees()]
    }

    /// 1-sigma of [`Self::roll_pitch_yaw_deg`], degrees.
    pub fn sigma_deg(&self) -> [f64; 3] {
        let [x, y, z] = self.sigma;
        [z.to_degrees(), x.to_degrees(), y.to_degrees()]
    }
}

/// The on-line estimator with its state.
pub struct SelfCalibration {
    params: RectificationParams,
    k: Matrix3<f64>,
    k_inv: Matrix3<f64>,
    /// Image corners in normalised coordinates, where the band is measured.
    corners: [[f64; 2]; 4],
    /// Σ Jᵀ J / σ², forgotten by frame (the data only; the prior is added on solving).
    info: Matrix3<f64>,
    /// Σ Jᵀ z / σ², forgotten alike.
    eta: Vector3<f64>,
    omega: Vector3<f64>,
    /// The rotation the correction applies, and its homography K E K⁻¹.
    applied: Vector3<f64>,
    h: Matrix3<f64>,
    frames: usize,
    inliers: usize,
    draw: Draw,
}

/// The correction moves to the estimate when their Mahalanobis distance² exceeds this (χ² of 3
/// degrees of freedom at 99 %).
const MOVE_CHI2: f64 = 11.34;

/// The vertical disparity's gradient by ω at normalised (x, y): v = J · ω.
fn jacobian(x: f64, y: f64) -> Vector3<f64> {
    Vector3::new(1.0 + y * y, -x * y, -x)
}

impl SelfCalibration {
    /// An estimator for a pair of `width` x `height` with the calibrated intrinsics, starting at
    /// the calibration.
    pub fn new(
        params: RectificationParams,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: usize,
        height: usize,
    ) -> Result<SelfCalibration, PerceptionError> {
        params.validate()?;
        if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite()) {
            return Err(PerceptionError::parameter(
                "focal length",
                format!("must be positive, got fx {fx}, fy {fy}"),
            ));
        }
        let k = Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0);
        let k_inv = Matrix3::new(
            1.0 / fx,
            0.0,
            -cx / fx,
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        );
        let (w, h) = (width.max(1) as f64 - 1.0, height.max(1) as f64 - 1.0);
        let n = |u: f64, v: f64| [(u - cx) / fx, (v - cy) / fy];
        Ok(SelfCalibration {
            params,
            k,
            k_inv,
            corners: [n(0.0, 0.0), n(w, 0.0), n(0.0, h), n(w, h)],
            info: Matrix3::zeros(),
            eta: Vector3::zeros(),
            omega: Vector3::zeros(),
            applied: Vector3::zeros(),
            h: Matrix3::identity(),
            frames: 0,
            inliers: 0,
            draw: Draw(0x9e37_79b9_7f4a_7c15),
        })
    }

    /// Where a point of the true right image lies in the rectified one, pixels.
    pub fn correct(&self, p: [f32; 2]) -> [f32; 2] {
        let q = self.h * Vector3::new(p[0] as f64, p[1] as f64, 1.0);
        [(q.x / q.z) as f32, (q.y / q.z) as f32]
    }

    fn posterior(&self) -> Matrix3<f64> {
        let s0 = self.params.prior_deg.to_radians();
        self.info + Matrix3::identity() / (s0 * s0)
    }

    fn covariance(&self) -> Matrix3<f64> {
        self.posterior()
            .try_inverse()
            .unwrap_or_else(|| Matrix3::identity() * self.params.prior_deg.to_radians().powi(2))
    }

    /// The extra band the next frame is matched with: 3 sigma of the estimate's vertical
    /// correction at the image's corners, at most `search_px`, pixels.
    pub fn band_px(&self) -> f32 {
        self.band_for(&self.covariance())
    }

    /// [`Self::band_px`] for the covariance `c`.
    fn band_for(&self, c: &Matrix3<f64>) -> f32 {
        let fy = self.k[(1, 1)];
        let worst = self
            .corners
            .iter()
            .map(|&[x, y]| {
                let j = jacobian(x, y);
                (j.transpose() * *c * j)[0].max(0.0).sqrt()
            })
            .fold(0.0f64, f64::max);
        ((3.0 * worst * fy) as f32).min(self.params.search_px)
    }

    /// The rotation the correction applies now (about the optical axes, radians).
    pub fn applied(&self) -> [f64; 3] {
        [self.applied.x, self.applied.y, self.applied.z]
    }

    /// The estimate now.
    pub fn estimate(&self) -> RectificationEstimate {
        let c = self.covariance();
        RectificationEstimate {
            omega: [self.omega.x, self.omega.y, self.omega.z],
            sigma: [
                c[(0, 0)].max(0.0).sqrt(),
                c[(1, 1)].max(0.0).sqrt(),
                c[(2, 2)].max(0.0).sqrt(),
            ],
            applied: self.applied(),
            frames: self.frames,
            inliers: self.inliers,
            band_px: self.band_for(&c),
        }
    }

    /// Fold in one frame's verified matches, whose right positions are in the rectified image
    /// (through [`Self::correct`] with the estimate before this frame). Returns whether the frame
    /// counted (enough matches, and enough of them agreeing on one rotation).
    pub fn update(&mut self, matches: &[StereoMatch]) -> bool {
        let p = &self.params;
        if matches.len() < p.min_matches {
            return false;
        }
        let (fx, fy, cx, cy) = (
            self.k[(0, 0)],
            self.k[(1, 1)],
            self.k[(0, 2)],
            self.k[(1, 2)],
        );
        // Each match's vertical disparity as it would be without the correction, to first order
        // about the correction applied: z = J ω_true.
        let rows: Vec<(Vector3<f64>, f64)> = matches
            .iter()
            .map(|m| {
                let x = (m.left[0] as f64 - cx) / fx;
                let y = (m.left[1] as f64 - cy) / fy;
                let j = jacobian(x, y);
                let r = (m.right[1] as f64 - m.left[1] as f64) / fy;
                (j, r + j.dot(&self.applied))
            })
            .collect();
        let band = p.inlier_px / fy;
        let count = |w: Vector3<f64>| {
            rows.iter()
                .filter(move |(j, z)| (z - j.dot(&w)).abs() < band)
        };
        // Hypotheses: the estimate so far, then three-match solutions.
        let mut best = (count(self.omega).count(), self.omega);
        for _ in 0..p.rounds {
            let n = rows.len();
            let (a, b, c) = (self.draw.below(n), self.draw.below(n), self.draw.below(n));
            if a == b || b == c || a == c {
                continue;
            }
            let m = Matrix3::from_rows(&[
                rows[a].0.transpose(),
                rows[b].0.transpose(),
                rows[c].0.transpose(),
            ]);
            let Some(inv) = m.try_inverse() else {
                continue;
            };
            let w = inv * Vector3::new(rows[a].1, rows[b].1, rows[c].1);
            // A hypothesis beyond any plausible rig (10°) is a bad sample.
            if !w.iter().all(|v| v.is_finite() && v.abs() < 0.17) {
                continue;
            }
            let k = count(w).count();
            if k > best.0 {
                best = (k, w);
            }
        }
        // Refit twice on the inliers (least squares, the prior holding what they leave open).
        let s2 = (p.sigma_px / fy).powi(2);
        let prior = Matrix3::identity() / p.prior_deg.to_radians().powi(2);
        let mut w = best.1;
        let mut frame = (Matrix3::zeros(), Vector3::zeros(), 0usize);
        for _ in 0..2 {
            let (mut a, mut b, mut k) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros(), 0);
            for (j, z) in count(w) {
                a += j * j.transpose() / s2;
                b += j * *z / s2;
                k += 1;
            }
            if k < p.min_matches {
                return false;
            }
            let Some(inv) = (a + prior).try_inverse() else {
                return false;
            };
            w = inv * b;
            frame = (a, b, k);
        }
        let keep = 1.0 - 1.0 / p.memory_frames;
        self.info = self.info * keep + frame.0;
        self.eta = self.eta * keep + frame.1;
        let info = self.posterior();
        if let Some(inv) = info.try_inverse() {
            self.omega = inv * self.eta;
        }
        // The correction follows the estimate only where they differ by more than the estimate's
        // own uncertainty allows (Mahalanobis distance² over 11.3, χ² of 3 degrees at 99 %): a
        // correction that jitters with the estimate's noise would move every disparity from frame
        // to frame, which whatever follows disparities over time (the observables' τ · v) reads
        // as motion.
        let gap = self.omega - self.applied;
        if (gap.transpose() * info * gap)[0] > MOVE_CHI2 {
            self.applied = self.omega;
            self.h = self.k * Rotation3::new(self.applied).matrix() * self.k_inv;
        }
        self.frames += 1;
        self.inliers = frame.2;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    const FX: f64 = 554.0;
    const CX: f64 = 319.5;
    const CY: f64 = 239.5;

    /// Matches of random scene points through a rig whose right camera is rotated by `omega`
    /// (optical frame) and moved by 0.3 m along x, with `wrong` of them replaced by matches on
    /// random rows, after the correction `cal` applies.
    fn matches(
        cal: &SelfCalibration,
        omega: Vector3<f64>,
        n: usize,
        wrong: usize,
        seed: u64,
    ) -> Vec<StereoMatch> {
        let mut d = Draw(seed);
        let mut uni =
            |lo: f64, hi: f64| lo + (hi - lo) * (d.below(1 << 20) as f64 / (1 << 20) as f64);
        let e = Rotation3::new(omega);
        let mut out = Vec::new();
        while out.len() < n {
            let p = Point3::new(uni(-4.0, 4.0), uni(-1.2, 1.3), uni(2.0, 15.0));
            let ul = [FX * p.x / p.z + CX, FX * p.y / p.z + CY];
            // Right camera: at (0.3, 0, 0) in the left frame, rotated by E: p_right = Eᵀ (p − b).
            let q = e.inverse() * (p - Vector3::new(0.3, 0.0, 0.0));
            let ur = [FX * q.x / q.z + CX, FX * q.y / q.z + CY];
            if !(0.0..639.0).contains(&ul[0])
                || !(0.0..479.0).contains(&ul[1])
                || !(0.0..639.0).contains(&ur[0])
                || !(0.0..479.0).contains(&ur[1])
            {
                continue;
            }
            let mut r = cal.correct([ur[0] as f32, ur[1] as f32]);
            if out.len() < wrong {
                r[1] = uni(0.0, 479.0) as f32;
            }
            out.push(StereoMatch {
                left: [ul[0] as f32, ul[1] as f32],
                right: r,
                disparity: ul[0] as f32 - r[0],
                ncc: 1.0,
                support: 3,
                neighbours: 3,
                mean_gradient: 0.0,
            });
        }
        out
    }

    fn estimator() -> SelfCalibration {
        SelfCalibration::new(RectificationParams::default(), FX, FX, CX, CY, 640, 480).unwrap()
    }

    #[test]
    fn a_rotated_right_camera_is_recovered_despite_wrong_matches() {
        // Roll 0.3°, pitch 0.8°, yaw 0.5° (forward, left, up), in the optical frame.
        let truth = Vector3::new(-0.8f64, -0.5, 0.3).map(f64::to_radians);
        let mut cal = estimator();
        assert_eq!(cal.band_px(), 12.0, "the widest band before any frame");
        for f in 0..30 {
            let m = matches(&cal, truth, 200, 40, 17 + f);
            assert!(cal.update(&m), "frame {f}");
        }
        let e = cal.estimate();
        let [r, p, y] = e.roll_pitch_yaw_deg();
        assert!((r - 0.3).abs() < 0.01 && (p - 0.8).abs() < 0.01, "{r} {p}");
        assert!((y - 0.5).abs() < 0.02, "yaw {y}");
        assert!(e.band_px < 0.5, "the band narrows: {}", e.band_px);
        // Corrected, a scene point falls on its left row and its disparity is the true one.
        let m = matches(&cal, truth, 50, 0, 99);
        for x in &m {
            assert!((x.right[1] - x.left[1]).abs() < 0.05, "{x:?}");
        }
    }

    #[test]
    fn a_calibrated_rig_stays_calibrated() {
        let mut cal = estimator();
        for f in 0..10 {
            let m = matches(&cal, Vector3::zeros(), 150, 30, 5 + f);
            assert!(cal.update(&m));
        }
        let e = cal.estimate();
        assert!(e.omega.iter().all(|w| w.abs() < 1e-4), "{e:?}");
    }

    #[test]
    fn too_few_matches_leave_the_estimate_alone() {
        let mut cal = estimator();
        let m = matches(&cal, Vector3::new(0.01, 0.0, 0.0), 10, 0, 3);
        assert!(!cal.update(&m));
        assert_eq!(cal.estimate().frames, 0);
        assert!(
            RectificationParams {
                memory_frames: 0.0,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
    }
}
