//! DROID (Harris & Pike 1987, seed §4): structure from motion by a Kalman filter per tracked
//! feature point. Here: the filter of one point ([`PointFilter`]: the state, its prediction into
//! a new frame with the innovation covariance that bounds the search, the update from a matched
//! image position) and the correspondence of predicted points with a new frame's corners
//! ([`correspond`]: candidates inside each search region, ambiguity decided by descriptions of
//! intensity and gradient, mutual best); in [`tracker`] the frame loop over the point set
//! ([`Droid`]: the six steps, visibility, dropping and spawning); in [`surface`] the Delaunay
//! surface of the points and the drivable region ([`Surface`]).
//!
//! **State: anchored inverse depth.** A point is kept as (a, b, ρ) in the camera it was first
//! seen from (the anchor, whose pose is the robot's own estimate then): (a, b) its normalised
//! image coordinates there, ρ = 1/z its inverse depth along the anchor's optical axis, with a
//! 3 x 3 covariance. The point is X = c₀ + R₀ (a, b, 1) / ρ. A point first seen without a stereo
//! match has an unknown depth: in inverse depth that is a bounded, nearly Gaussian interval
//! [0, 1/z_min] that includes infinity, where a Gaussian in depth would be neither; the
//! projection into another camera, ∝ R (a, b, 1) + ρ R (c₀ − c), is smooth in ρ through zero,
//! so the filter's linearisation holds from the first frame (Civera, Davison & Montiel 2008 make
//! the case; their six-parameter form also frees the anchor, which independent filters on a known
//! anchor pose do not need). A stereo match starts it with ρ = 1/z and the disparity's
//! uncertainty.
//!
//! **Independent filters per point, as DROID.** The camera motion comes from the robot's
//! estimate (odometry and the bar-code localiser, good to millimetres), not from the points, so
//! each point's filter is independent of the others and costs a 3 x 3 update; the pose's own
//! error enters as a floor on the image noise. A joint filter with the pose would couple every
//! point (a 3N + 3 state) for an error the localiser already holds small.

pub mod surface;
pub mod tracker;

pub use surface::{Facet, Surface, SurfaceParams, SurfaceVertex};
pub use tracker::{Droid, DroidParams, DroidStats, StereoSeed, Track};

use nalgebra::{
    Isometry3, Matrix2, Matrix2x3, Matrix3, Matrix3x6, Matrix6, Point3, SMatrix, Vector2, Vector3,
    Vector6,
};

use crate::perception::corners::Corner;
use crate::perception::image::ImageF32;

/// Pinhole intrinsics, pixels (pixel centres at integers; x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl From<&crate::perception::stereo::Rectified> for Pinhole {
    /// The left camera of a rectified pair.
    fn from(k: &crate::perception::stereo::Rectified) -> Pinhole {
        Pinhole {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }
}

impl Pinhole {
    /// Normalised coordinates of a pixel.
    pub fn normalise(&self, px: [f64; 2]) -> [f64; 2] {
        [(px[0] - self.cx) / self.fx, (px[1] - self.cy) / self.fy]
    }
}

/// One feature point's filter.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFilter {
    /// The anchor camera's pose in the world (`world_from_camera`).
    pub anchor: Isometry3<f64>,
    /// (a, b, ρ): normalised coordinates in the anchor and inverse depth (1/m).
    pub x: Vector3<f64>,
    /// Covariance of `x` in the anchor's frame.
    pub p: Matrix3<f64>,
    /// How far the anchor's pose may be off, 1-sigma rotation (radians, each axis) and
    /// translation (metres, each axis): a *consider* term (Schmidt). The filter works in the
    /// anchor's frame and never learns this error, so it is not in `p`; it is added to the
    /// point's covariance against the world ([`PointFilter::covariance`]). Zero by default.
    pub anchor_sigma: [f64; 2],
}

/// Where a point should appear in a frame, and how far from there it may be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Pixel position.
    pub px: Vector2<f64>,
    /// Innovation covariance (pixels²): the search region is the ellipse of this at the gate.
    pub s: Matrix2<f64>,
    /// Its inverse (infinite distances where `s` is singular).
    s_inv: Option<Matrix2<f64>>,
    /// The state's part of `s` (`s` less the pixel noise).
    hph: Matrix2<f64>,
    /// d(pixel)/d(state).
    h: Matrix2x3<f64>,
}

impl Prediction {
    fn new(px: Vector2<f64>, hph: Matrix2<f64>, h: Matrix2x3<f64>, sigma_px: f64) -> Prediction {
        let s = hph + Matrix2::identity() * (sigma_px * sigma_px);
        Prediction {
            px,
            s,
            s_inv: s.try_inverse(),
            hph,
            h,
        }
    }

    /// The same prediction with another pixel noise (the search allows for the pose's error,
    /// the update does not): what [`PointFilter::predict`] would give from the same camera.
    pub fn with_pixel_noise(&self, sigma_px: f64) -> Prediction {
        Prediction::new(self.px, self.hph, self.h, sigma_px)
    }

    /// Squared Mahalanobis distance of a candidate pixel from the prediction.
    pub fn distance2(&self, px: [f64; 2]) -> f64 {
        let r = Vector2::new(px[0], px[1]) - self.px;
        match &self.s_inv {
            Some(si) => (r.transpose() * si * r)[(0, 0)],
            None => f64::INFINITY,
        }
    }

    /// Half the sides of the box round the prediction that holds its search region at
    /// `sigmas` (a cheap first test before [`Prediction::distance2`]).
    pub fn half_box(&self, sigmas: f64) -> [f64; 2] {
        [
            sigmas * self.s[(0, 0)].sqrt(),
            sigmas * self.s[(1, 1)].sqrt(),
        ]
    }
}

impl PointFilter {
    /// A point seen at pixel `px` from `anchor`, with no depth: inverse depth `rho` ± `sigma_rho`
    /// (for example 0.5 ± 0.5 /m covers 1 m to infinity at 1 sigma), pixel noise `sigma_px`.
    pub fn from_ray(
        k: &Pinhole,
        anchor: Isometry3<f64>,
        px: [f64; 2],
        sigma_px: f64,
        rho: f64,
        sigma_rho: f64,
    ) -> PointFilter {
        let [a, b] = k.normalise(px);
        PointFilter {
            anchor,
            anchor_sigma: [0.0; 2],
            x: Vector3::new(a, b, rho),
            p: Matrix3::from_diagonal(&Vector3::new(
                (sigma_px / k.fx).powi(2),
                (sigma_px / k.fy).powi(2),
                sigma_rho * sigma_rho,
            )),
        }
    }

    /// A point from a stereo match: depth `z` (m) along the anchor's axis with 1-sigma `sigma_z`.
    pub fn from_stereo(
        k: &Pinhole,
        anchor: Isometry3<f64>,
        px: [f64; 2],
        sigma_px: f64,
        z: f64,
        sigma_z: f64,
    ) -> PointFilter {
        // ρ = 1/z, σ_ρ = σ_z / z² to first order.
        Self::from_ray(k, anchor, px, sigma_px, 1.0 / z, sigma_z / (z * z))
    }

    /// The state's covariance against the world: `p` plus what the anchor pose's own
    /// uncertainty ([`PointFilter::anchor_sigma`]) adds, G Σ Gᵀ with G the derivative of the
    /// state with respect to a small error [ω, v] of the anchor's pose (taken by central
    /// differences).
    pub fn covariance(&self) -> Matrix3<f64> {
        let [sw, sv] = self.anchor_sigma;
        if sw == 0.0 && sv == 0.0 {
            return self.p;
        }
        let (a, b, rho) = (self.x[0], self.x[1], self.x[2]);
        // The state as seen from an anchor moved by δ: the point q = (a, b, 1) / ρ (scaled by ρ
        // to stay finite as ρ → 0) put in the frame exp(δ)⁻¹.
        let state = |d: &[f64; 6]| {
            let e = Isometry3::new(
                Vector3::new(d[3], d[4], d[5]),
                Vector3::new(d[0], d[1], d[2]),
            );
            let inv = e.inverse();
            let q = inv.rotation * Vector3::new(a, b, 1.0) + rho * inv.translation.vector;
            Vector3::new(q.x / q.z, q.y / q.z, rho / q.z)
        };
        let mut g = Matrix3x6::zeros();
        for i in 0..6 {
            let h = 1e-6;
            let (mut up, mut dn) = ([0.0; 6], [0.0; 6]);
            up[i] = h;
            dn[i] = -h;
            let col = (state(&up) - state(&dn)) / (2.0 * h);
            g.set_column(i, &col);
        }
        let sigma = Matrix6::from_diagonal(&Vector6::new(
            sw * sw,
            sw * sw,
            sw * sw,
            sv * sv,
            sv * sv,
            sv * sv,
        ));
        self.p + g * sigma * g.transpose()
    }

    /// The point in the world, if it is in front of the anchor (ρ > 0).
    pub fn position(&self) -> Option<Point3<f64>> {
        let [a, b, rho] = [self.x[0], self.x[1], self.x[2]];
        (rho > 0.0).then(|| self.anchor * Point3::new(a / rho, b / rho, 1.0 / rho))
    }

    /// The world covariance of [`PointFilter::position`] (to first order; its principal axes
    /// are the seed's ellipsoid semi-axes).
    pub fn position_covariance(&self) -> Option<Matrix3<f64>> {
        let [a, b, rho] = [self.x[0], self.x[1], self.x[2]];
        if rho <= 0.0 {
            return None;
        }
        let j = Matrix3::new(
            1.0 / rho,
            0.0,
            -a / (rho * rho),
            0.0,
            1.0 / rho,
            -b / (rho * rho),
            0.0,
            0.0,
            -1.0 / (rho * rho),
        );
        let r = self.anchor.rotation.to_rotation_matrix();
        let jw = r.matrix() * j;
        Some(jw * self.covariance() * jw.transpose())
    }

    /// 1-sigma depth along the anchor's axis (m), from the inverse depth's: σ_z = σ_ρ / ρ².
    pub fn depth_sigma(&self) -> Option<f64> {
        let rho = self.x[2];
        (rho > 0.0).then(|| self.p[(2, 2)].sqrt() / (rho * rho))
    }

    /// The point, scaled by ρ, in `camera`: q = R (a, b, 1) + ρ R (c₀ − c), R the rotation from
    /// the anchor to this camera (and t = R (c₀ − c)); its pixel (the projection is scale-free)
    /// and d(pixel)/dq. None if it would be behind the camera.
    #[allow(clippy::type_complexity)]
    fn project(
        &self,
        k: &Pinhole,
        camera: &Isometry3<f64>,
    ) -> Option<(
        Vector3<f64>,
        Matrix3<f64>,
        Vector3<f64>,
        Vector2<f64>,
        Matrix2x3<f64>,
    )> {
        let (a, b, rho) = (self.x[0], self.x[1], self.x[2]);
        let rel = camera.inverse() * self.anchor;
        let r = *rel.rotation.to_rotation_matrix().matrix();
        let t = rel.translation.vector;
        let q = r * Vector3::new(a, b, 1.0) + rho * t;
        if q.z <= 1e-9 {
            return None;
        }
        let px = Vector2::new(k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
        let dpdq = Matrix2x3::new(
            k.fx / q.z,
            0.0,
            -k.fx * q.x / (q.z * q.z),
            0.0,
            k.fy / q.z,
            -k.fy * q.y / (q.z * q.z),
        );
        Some((q, r, t, px, dpdq))
    }

    /// Where the point should appear from `camera` (`world_from_camera`), with pixel noise
    /// `sigma_px` (the corner's own and the pose's); None if it would be behind the camera.
    pub fn predict(
        &self,
        k: &Pinhole,
        camera: &Isometry3<f64>,
        sigma_px: f64,
    ) -> Option<Prediction> {
        let (_, r, t, px, dpdq) = self.project(k, camera)?;
        // dq/d(a, b, ρ) = [R e_x, R e_y, t].
        let dq = Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
        let h = dpdq * dq;
        let hph = h * self.p * h.transpose();
        Some(Prediction::new(px, hph, h, sigma_px))
    }

    /// The pixel of the point from `camera` and its derivative with respect to a small
    /// correction [ω, v] of the camera's pose (the corrected camera is `camera * exp([ω, v])`,
    /// ω and v in the camera's frame). None if the point would be behind the camera.
    pub fn camera_jacobian(
        &self,
        k: &Pinhole,
        camera: &Isometry3<f64>,
    ) -> Option<(Vector2<f64>, SMatrix<f64, 2, 6>)> {
        let rho = self.x[2];
        let (q, _, _, px, dpdq) = self.project(k, camera)?;
        // The point (scaled by ρ) in the corrected camera: Rᵀ(q − ρ v) ≈ q + [q]× ω − ρ v.
        let mut dq = SMatrix::<f64, 3, 6>::zeros();
        dq.fixed_view_mut::<3, 3>(0, 0).copy_from(&q.cross_matrix());
        dq.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-rho * Matrix3::identity()));
        Some((px, dpdq * dq))
    }

    /// The Kalman update from the point's matched pixel `px` in the frame `pred` was made for.
    /// Returns the squared Mahalanobis distance of the innovation (for gating and consistency).
    pub fn update(&mut self, pred: &Prediction, px: [f64; 2]) -> Option<f64> {
        let si = pred.s_inv?;
        let r = Vector2::new(px[0], px[1]) - pred.px;
        let gain = self.p * pred.h.transpose() * si;
        self.x += gain * r;
        // Joseph form: stays symmetric and positive whatever the gain's rounding.
        let ikh = Matrix3::identity() - gain * pred.h;
        let rr = pred.s - pred.h * self.p * pred.h.transpose();
        self.p = ikh * self.p * ikh.transpose() + gain * rr * gain.transpose();
        Some((r.transpose() * si * r)[(0, 0)])
    }

    /// The normalised estimation error squared against a true world point: (x̂ − x)ᵀ P⁻¹ (x̂ − x)
    /// in the filter's own state (the true point put in the anchor's (a, b, ρ)), so no
    /// linearisation enters the test. None if the true point is behind the anchor.
    pub fn nees(&self, truth: &Point3<f64>) -> Option<f64> {
        let c = self.anchor.inverse() * truth;
        if c.z <= 0.0 {
            return None;
        }
        let xt = Vector3::new(c.x / c.z, c.y / c.z, 1.0 / c.z);
        let e = self.x - xt;
        let pi = self.covariance().try_inverse()?;
        Some((e.transpose() * pi * e)[(0, 0)])
    }
}

/// Half the side of a description's patch, pixels.
const DESC_RADIUS: usize = 3;
const DESC_SIDE: usize = 2 * DESC_RADIUS + 1;

/// What a corner looks like, for telling candidates apart (the seed: "matching descriptions of
/// intensity and gradients"): its 7 x 7 patch of intensities, less their mean and scaled to unit
/// length (so a change of brightness or contrast does not matter), and the direction of its mean
/// gradient.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    patch: [f32; DESC_SIDE * DESC_SIDE],
    /// Unit mean gradient (zero where the patch is flat).
    grad: [f32; 2],
}

impl Description {
    /// The description of the corner at (x, y) of `img` (the nearest pixel's patch); None near
    /// the border or on a flat patch.
    pub fn of(img: &ImageF32, x: f32, y: f32) -> Option<Description> {
        let (cx, cy) = (x.round() as isize, y.round() as isize);
        let r = DESC_RADIUS as isize;
        if cx - r - 1 < 0
            || cy - r - 1 < 0
            || cx + r + 1 >= img.width as isize
            || cy + r + 1 >= img.height as isize
        {
            return None;
        }
        let mut patch = [0.0f32; DESC_SIDE * DESC_SIDE];
        let (mut gx, mut gy) = (0.0f32, 0.0f32);
        for j in 0..DESC_SIDE {
            for i in 0..DESC_SIDE {
                let (u, v) = ((cx - r) as usize + i, (cy - r) as usize + j);
                patch[j * DESC_SIDE + i] = img.get(u, v);
                gx += img.get(u + 1, v) - img.get(u - 1, v);
                gy += img.get(u, v + 1) - img.get(u, v - 1);
            }
        }
        let mean = patch.iter().sum::<f32>() / patch.len() as f32;
        patch.iter_mut().for_each(|p| *p -= mean);
        let norm = patch.iter().map(|p| p * p).sum::<f32>().sqrt();
        if norm < 1e-3 {
            return None;
        }
        patch.iter_mut().for_each(|p| *p /= norm);
        let g = gx.hypot(gy);
        let grad = if g > 1e-6 { [gx / g, gy / g] } else { [0.0; 2] };
        Some(Description { patch, grad })
    }

    /// How alike two descriptions are, in [-1, 1]: the patches' normalised correlation, less
    /// a penalty of half the angle's departure (1 − cos) between the mean gradients (none where
    /// either has no mean gradient, as at an X-junction).
    pub fn similarity(&self, other: &Description) -> f32 {
        let ncc: f32 = self
            .patch
            .iter()
            .zip(&other.patch)
            .map(|(a, b)| a * b)
            .sum();
        let flat = |g: &[f32; 2]| g[0] == 0.0 && g[1] == 0.0;
        let cos = if flat(&self.grad) || flat(&other.grad) {
            1.0
        } else {
            self.grad[0] * other.grad[0] + self.grad[1] * other.grad[1]
        };
        ncc - 0.5 * (1.0 - cos)
    }
}

/// Parameters of the correspondence.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchParams {
    /// A candidate must lie inside this many sigmas of the prediction (the search region).
    pub gate_sigmas: f64,
    /// And be at least this alike ([`Description::similarity`]).
    pub min_similarity: f32,
    /// Among admissible candidates the score is the similarity less this times the squared
    /// Mahalanobis distance from the prediction: on repetitive texture, where several corners
    /// in a search region look the same, the one nearer where the point should be wins.
    pub distance_weight: f32,
}

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams {
            gate_sigmas: 3.0,
            min_similarity: 0.7,
            distance_weight: 0.05,
        }
    }
}

/// Which of `corners` (with their descriptions) each predicted point (with its description)
/// corresponds to: the candidates inside a point's search region that are alike enough, the
/// best scored chosen (most alike, nearer the prediction breaking near-ties); kept only where
/// that corner's best-scored point among those that have it as a candidate is this one (mutual
/// best). None where a point has no candidate or lost the
/// corner to another point.
pub fn correspond(
    points: &[(Option<Prediction>, &Description)],
    corners: &[(Corner, Option<Description>)],
    params: &MatchParams,
) -> Vec<Option<usize>> {
    let gate2 = params.gate_sigmas * params.gate_sigmas;
    // Every admissible (point, corner, similarity).
    let mut pairs: Vec<(usize, usize, f32)> = Vec::new();
    for (i, (pred, desc)) in points.iter().enumerate() {
        let Some(pred) = pred else { continue };
        let hb = pred.half_box(params.gate_sigmas);
        for (k, (c, cd)) in corners.iter().enumerate() {
            let Some(cd) = cd else { continue };
            if (c.x as f64 - pred.px.x).abs() > hb[0] || (c.y as f64 - pred.px.y).abs() > hb[1] {
                continue;
            }
            let d2 = pred.distance2([c.x as f64, c.y as f64]);
            if d2 > gate2 {
                continue;
            }
            let sim = desc.similarity(cd);
            if sim >= params.min_similarity {
                pairs.push((i, k, sim - params.distance_weight * d2 as f32));
            }
        }
    }
    let mut best_of_point: Vec<Option<(usize, f32)>> = vec![None; points.len()];
    let mut best_of_corner: Vec<Option<(usize, f32)>> = vec![None; corners.len()];
    for &(i, k, sim) in &pairs {
        if best_of_point[i].is_none_or(|b| sim > b.1) {
            best_of_point[i] = Some((k, sim));
        }
        if best_of_corner[k].is_none_or(|b| sim > b.1) {
            best_of_corner[k] = Some((i, sim));
        }
    }
    best_of_point
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let (k, _) = (*b)?;
            (best_of_corner[k].map(|c| c.0) == Some(i)).then_some(k)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const K: Pinhole = Pinhole {
        fx: 500.0,
        fy: 500.0,
        cx: 319.5,
        cy: 239.5,
    };

    /// A camera looking along world +x (optical axis), x right = world −y, y down = world −z, at
    /// (x, y, 1.2).
    fn camera(x: f64, y: f64) -> Isometry3<f64> {
        let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        Isometry3::from_parts(
            nalgebra::Translation3::new(x, y, 1.2),
            nalgebra::UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller.
        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// χ² quantiles of 3N degrees of freedom by the Wilson–Hilferty approximation, over N.
    fn chi2_band(n: usize) -> (f64, f64) {
        let k = 3.0 * n as f64;
        let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
        (q(-1.959964) / n as f64, q(1.959964) / n as f64)
    }

    /// Points drawn from the filters' own prior (a ray with inverse depth 0.25 ± 0.1 /m), seen
    /// by a camera driving past at 0.1 m a frame with 0.5 px noise: after 30 frames the mean
    /// NEES lies in the 95 % χ² band of 3 degrees of freedom; filters whose covariance is four
    /// times too small or too large do not; and the depth uncertainty shrinks as the camera
    /// moves past.
    #[test]
    fn filters_are_consistent_and_depth_shrinks_as_the_camera_moves() {
        let sigma = 0.5;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let anchor = camera(0.0, 0.0);
        let n = 400;
        let mut filters = Vec::new();
        let mut truths = Vec::new();
        while filters.len() < n {
            let px = [
                40.0 + 560.0 * rng.random::<f64>(),
                40.0 + 400.0 * rng.random::<f64>(),
            ];
            let rho = 0.25 + 0.1 * gauss(&mut rng);
            if rho < 0.05 {
                continue;
            }
            let [a, b] = K.normalise(px);
            truths.push(anchor * Point3::new(a / rho, b / rho, 1.0 / rho));
            // The filter sees the pixel with noise.
            let seen = [
                px[0] + sigma * gauss(&mut rng),
                px[1] + sigma * gauss(&mut rng),
            ];
            filters.push(PointFilter::from_ray(&K, anchor, seen, sigma, 0.25, 0.1));
        }
        let mut scaled: Vec<Vec<PointFilter>> = [0.25, 4.0]
            .iter()
            .map(|&f| {
                filters
                    .iter()
                    .map(|p| PointFilter {
                        p: p.p * f,
                        ..p.clone()
                    })
                    .collect()
            })
            .collect();
        let mut depth_sigma = Vec::new();
        let mut rho_var_grew = 0usize;
        for frame in 1..=30 {
            // Driving forward along +x, and drifting sideways as on a curve.
            let cam = camera(0.1 * frame as f64, 0.01 * frame as f64);
            let mut sig = Vec::new();
            for (i, t) in truths.iter().enumerate() {
                let c = cam.inverse() * t;
                if c.z < 0.5 {
                    continue;
                }
                let px = [
                    K.fx * c.x / c.z + K.cx + sigma * gauss(&mut rng),
                    K.fy * c.y / c.z + K.cy + sigma * gauss(&mut rng),
                ];
                let [small, large] = &mut scaled[..] else {
                    unreachable!("two banks")
                };
                for (bank, r) in [(&mut filters, 1.0), (small, 0.5), (large, 2.0)] {
                    // A filter that believes its image noise smaller or larger in proportion.
                    let f = &mut bank[i];
                    let before = f.p[(2, 2)];
                    if let Some(pred) = f.predict(&K, &cam, sigma * r) {
                        f.update(&pred, px);
                    }
                    rho_var_grew += usize::from(f.p[(2, 2)] > before * (1.0 + 1e-9));
                }
                if let Some(s) = filters[i].depth_sigma() {
                    sig.push(s);
                }
            }
            sig.sort_by(f64::total_cmp);
            depth_sigma.push(sig[sig.len() / 2]);
        }
        let mean_nees = |bank: &[PointFilter]| {
            let v: Vec<f64> = bank
                .iter()
                .zip(&truths)
                .filter_map(|(f, t)| f.nees(t))
                .collect();
            (v.iter().sum::<f64>() / v.len() as f64, v.len())
        };
        let (nees, m) = mean_nees(&filters);
        let (lo, hi) = chi2_band(m);
        let (small, _) = mean_nees(&scaled[0]);
        let (large, _) = mean_nees(&scaled[1]);
        println!(
            "droid filters: {m} points, mean NEES {nees:.3} (95 % band {lo:.3}-{hi:.3}); covariance x0.25: {small:.3}, x4: {large:.3}; median depth sigma {:.3} m after 1 frame, {:.3} after 10, {:.3} after 30",
            depth_sigma[0], depth_sigma[9], depth_sigma[29]
        );
        assert!(m >= n * 9 / 10);
        assert!(lo <= nees && nees <= hi, "NEES {nees} outside {lo}-{hi}");
        assert!(small > hi, "an overconfident filter passed: {small}");
        assert!(large < lo, "an underconfident filter passed: {large}");
        // The seed's claim: the depth uncertainty shrinks as the robot moves past. Each point's
        // inverse-depth variance never grows (an update only adds information); the median depth
        // sigma over the points in view (a set that changes as points leave) falls frame by
        // frame to within 2 %, and by far more than 4x over the 30 frames.
        assert!(
            rho_var_grew == 0,
            "{rho_var_grew} updates increased a point's inverse-depth variance"
        );
        assert!(
            depth_sigma.windows(2).all(|w| w[1] <= w[0] * 1.02),
            "{depth_sigma:?}"
        );
        assert!(depth_sigma[29] < 0.25 * depth_sigma[0], "{depth_sigma:?}");
    }

    /// A stereo start, the prediction's search region and the covariance of the position.
    #[test]
    fn a_stereo_point_predicts_where_it_is_seen_next() {
        let anchor = camera(0.0, 0.0);
        let truth = Point3::new(6.0, 0.7, 1.5);
        let c = anchor.inverse() * truth;
        let px = [K.fx * c.x / c.z + K.cx, K.fy * c.y / c.z + K.cy];
        let f = PointFilter::from_stereo(&K, anchor, px, 0.5, c.z * 1.02, 0.2);
        let p = f.position().expect("in front");
        assert!((p - truth).norm() < 0.2, "{p} against {truth}");
        let cov = f.position_covariance().expect("in front");
        // Most uncertain along the viewing ray (depth), little across it.
        let eig = cov.symmetric_eigen();
        let (mut ev, big) = (eig.eigenvalues, eig.eigenvalues.imax());
        let axis = eig.eigenvectors.column(big).into_owned();
        let ray = (truth - anchor.translation.vector).coords.normalize();
        assert!(
            axis.dot(&ray).abs() > 0.99,
            "largest axis {axis} against the ray {ray}"
        );
        ev[big] = 0.0;
        assert!(ev.max() < 1e-3);
        // The next frame, 0.1 m on: predicted within a pixel or so of where it is, and the
        // true pixel inside the 3-sigma gate.
        let next = camera(0.1, 0.0);
        let pred = f.predict(&K, &next, 0.5).expect("in view");
        let cn = next.inverse() * truth;
        let seen = [K.fx * cn.x / cn.z + K.cx, K.fy * cn.y / cn.z + K.cy];
        assert!(pred.distance2(seen) < 9.0, "{}", pred.distance2(seen));
        assert!((pred.px - Vector2::new(seen[0], seen[1])).norm() < 1.0);
    }

    /// Correspondence on a textured scene moved by (3.4, -2.1) px: each point's search region
    /// from a prediction 1.5 px off with 4 px sigma; nearly every point finds its own corner and
    /// none another's, also on a repetitive checkerboard where several corners lie in each
    /// search region and only the description and mutual best tell them apart.
    #[test]
    fn points_find_their_own_corners_by_search_region_and_description() {
        use crate::perception::corners::{self, synthetic};
        let blobs = |dx: f32, dy: f32| {
            synthetic::render(200, 150, move |x, y| {
                let (x, y) = (x - dx, y - dy);
                let (i, j) = ((x / 14.0).floor() as i64, (y / 14.0).floor() as i64);
                let h = (i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663)).rem_euclid(97);
                40.0 + 2.0 * h as f32
            })
        };
        let board = |dx: f32, dy: f32| {
            synthetic::render(200, 150, move |x, y| {
                let (i, j) = (
                    ((x - dx) / 9.0).floor() as i64,
                    ((y - dy) / 9.0).floor() as i64,
                );
                if (i + j).rem_euclid(2) == 0 {
                    200.0
                } else {
                    50.0
                }
            })
        };
        for (name, scene) in [
            ("blocks", &blobs as &dyn Fn(f32, f32) -> ImageF32),
            ("checkerboard", &board),
        ] {
            let (d0, d1) = (scene(0.0, 0.0), scene(3.4, -2.1));
            let mut det = corners::by_name("harris", 300).expect("harris");
            let (c0, c1) = (det.detect(&d0), det.detect(&d1));
            let descs0: Vec<Option<Description>> =
                c0.iter().map(|c| Description::of(&d0, c.x, c.y)).collect();
            let cands: Vec<(Corner, Option<Description>)> = c1
                .iter()
                .map(|c| (*c, Description::of(&d1, c.x, c.y)))
                .collect();
            // Predictions: the true new position, off by 1.5 px, with a 4 px search sigma.
            let preds: Vec<(Option<Prediction>, Description)> = c0
                .iter()
                .zip(&descs0)
                .filter_map(|(c, d)| {
                    let d = d.clone()?;
                    let px = Vector2::new(c.x as f64 + 3.4 + 1.5, c.y as f64 - 2.1 - 0.0);
                    let pred = Prediction::new(px, Matrix2::zeros(), Matrix2x3::zeros(), 4.0);
                    Some((Some(pred), d))
                })
                .collect();
            let truth: Vec<[f32; 2]> = c0
                .iter()
                .zip(&descs0)
                .filter(|(_, d)| d.is_some())
                .map(|(c, _)| [c.x + 3.4, c.y - 2.1])
                .collect();
            let points: Vec<(Option<Prediction>, &Description)> =
                preds.iter().map(|(p, d)| (*p, d)).collect();
            let got = correspond(&points, &cands, &MatchParams::default());
            let (mut right, mut wrong, mut none) = (0, 0, 0);
            // Points whose corner the new frame has at all (the shift takes some out of the
            // image or under the detector's cap).
            let findable = truth
                .iter()
                .filter(|t| c1.iter().any(|c| (c.x - t[0]).hypot(c.y - t[1]) < 1.0))
                .count();
            for (g, t) in got.iter().zip(&truth) {
                match g {
                    Some(k) => {
                        let c = &c1[*k];
                        if (c.x - t[0]).hypot(c.y - t[1]) < 1.0 {
                            right += 1;
                        } else {
                            wrong += 1;
                        }
                    }
                    None => none += 1,
                }
            }
            // Candidates a search region holds, on average.
            let crowd = points
                .iter()
                .map(|(p, _)| {
                    cands
                        .iter()
                        .filter(|(c, _)| {
                            p.expect("a prediction").distance2([c.x as f64, c.y as f64]) <= 9.0
                        })
                        .count()
                })
                .sum::<usize>() as f64
                / points.len() as f64;
            println!(
                "correspondence on {name}: {} points ({findable} with their corner in the new frame), {right} right, {wrong} wrong, {none} unmatched; {crowd:.1} corners in a search region on average",
                points.len()
            );
            assert!(points.len() >= 30);
            assert_eq!(wrong, 0, "{name}");
            assert!(
                right * 100 >= findable * 95,
                "{name}: {right} of {findable}"
            );
            if name == "checkerboard" {
                // Descriptions alone cannot choose among the look-alikes in a search region:
                // without the nearness term mutual best leaves most points unmatched.
                let alone = correspond(
                    &points,
                    &cands,
                    &MatchParams {
                        distance_weight: 0.0,
                        ..MatchParams::default()
                    },
                );
                let matched = alone.iter().filter(|g| g.is_some()).count();
                println!("  without the nearness term: {matched} matched");
                assert!(matched * 2 < findable, "{matched} of {findable}");
            }
        }
    }
}
