//! DROID's frame-by-frame loop over its set of points (seed §4, steps 2 to 5): predict every
//! point into the new frame from the camera motion the robot estimates, take the frame's corners
//! (any [`crate::perception::corners::CornerDetector`]), find each point's corner inside its
//! search region, update the matched points' filters, flag the others invisible (λ = 0) and drop
//! them after a few frames, and spawn new points on unclaimed corners to keep the count up, from a
//! stereo match where the caller has one and from the viewing ray otherwise.

use crate::perception::PerceptionError;
use nalgebra::{Isometry3, Matrix3, Point3, SMatrix, SVector, Vector2, Vector3};

use super::{Description, MatchParams, Pinhole, PointFilter, correspond};
use crate::perception::corners::Corner;
use crate::perception::image::ImageF32;

/// The loop's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct DroidParams {
    /// Points kept at most; new ones are spawned while there are fewer (the seed's DROID kept a
    /// few hundred).
    pub max_points: usize,
    /// 1-sigma pixel noise of a matched corner in the update, once the frame's camera pose has
    /// been refined from the matches (the corner's own noise and what is left of the pose's).
    pub sigma_px: f64,
    /// 1-sigma pixel noise the search regions allow for before that refinement: the pose
    /// estimate's error moves every point of a frame together, by up to a few pixels.
    pub search_sigma_px: f64,
    /// Refine each frame's camera pose from its matched points before updating them (see
    /// [`Droid::step`]); the 1-sigma prior on the correction, radians and metres (how far the
    /// robot's estimate of its camera may be off).
    pub refine_pose: bool,
    /// 1-sigma prior on the pose correction: rotation (radians), translation (metres).
    pub pose_prior: [f64; 2],
    /// Fewer matches than this leave the pose as the robot estimated it.
    pub min_refine_matches: usize,
    /// The prior inverse depth of a point seen without a stereo match, and its 1-sigma (1/m):
    /// 0.25 ± 0.25 puts 1 sigma at 2 m to infinity and 2 sigma at 1.33 m to infinity.
    pub ray_rho: f64,
    /// 1-sigma of the prior inverse depth `ray_rho`, 1/m.
    pub ray_sigma_rho: f64,
    /// A point not matched for more than this many frames in a row is dropped.
    pub keep_invisible: u32,
    /// A point whose innovations' running mean (over about `quality_frames` matches) exceeds
    /// this is dropped: it does not move as one rigid point (a T-junction of two surfaces at
    /// different depths slides along its edges; a wrong match keeps pulling). 3.75 is about
    /// the 99 % point of a mean of 10 χ²(2).
    pub max_innovation: f64,
    /// Matches over which the innovations' running mean is taken (see `max_innovation`).
    pub quality_frames: u32,
    /// New points are spawned only on corners at least this far (pixels) from every point's
    /// last position, so two points do not track one corner.
    pub spawn_spacing: f64,
    /// Predictions nearer the border than this (pixels) are out of view: not searched for, and
    /// counted as misses.
    pub border: f64,
    /// The slowly varying part of the camera pose estimate's error, 1-sigma rotation (radians)
    /// and translation (m) per axis: every point seen at about the same time shares it, so no
    /// number of frames averages it out; it enters each point's covariance against the world
    /// as a consider term ([`PointFilter::anchor_sigma`]). The frame-to-frame part is in
    /// `sigma_px`.
    pub anchor_sigma: [f64; 2],
    /// The process noise a point's state takes each frame: 1-sigma pixels across its ray and the
    /// fraction of its inverse depth along it (see [`Droid::step`]).
    pub feature_drift: [f64; 2],
    /// A new point takes a stereo match's depth when the match's left corner is within this many
    /// pixels of it.
    pub stereo_within: f64,
    /// How predicted points are searched for and matched in a new frame.
    pub matching: MatchParams,
}

impl Default for DroidParams {
    fn default() -> Self {
        DroidParams {
            max_points: 300,
            sigma_px: 0.55,
            search_sigma_px: 1.5,
            refine_pose: false,
            pose_prior: [0.3f64.to_radians(), 0.02],
            min_refine_matches: 20,
            ray_rho: 0.25,
            ray_sigma_rho: 0.25,
            keep_invisible: 5,
            max_innovation: 3.75,
            quality_frames: 10,
            spawn_spacing: 8.0,
            border: 6.0,
            stereo_within: 0.75,
            anchor_sigma: [0.02f64.to_radians(), 0.003],
            feature_drift: [0.1, 0.005],
            matching: MatchParams::default(),
        }
    }
}

impl DroidParams {
    /// Why these parameters cannot work, if they cannot.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let positive = [
            ("sigma_px", self.sigma_px),
            ("search_sigma_px", self.search_sigma_px),
            ("pose_prior[0]", self.pose_prior[0]),
            ("pose_prior[1]", self.pose_prior[1]),
            ("ray_sigma_rho", self.ray_sigma_rho),
            ("spawn_spacing", self.spawn_spacing),
            ("max_innovation", self.max_innovation),
            ("matching.gate_sigmas", self.matching.gate_sigmas),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(PerceptionError::parameter(
                    name,
                    format!("must be a positive number, got {v}"),
                ));
            }
        }
        if !(self.ray_rho.is_finite() && self.ray_rho >= 0.0) {
            return Err(PerceptionError::parameter(
                "ray_rho",
                format!(
                    "must be an inverse depth of 0 or more, got {}",
                    self.ray_rho
                ),
            ));
        }
        if self.max_points == 0 {
            return Err(PerceptionError::parameter(
                "max_points",
                "must be at least 1",
            ));
        }
        if !(self.border.is_finite() && self.border >= 4.0) {
            return Err(PerceptionError::parameter(
                "border",
                format!(
                    "must be at least 4 pixels (a description's patch), got {}",
                    self.border
                ),
            ));
        }
        Ok(())
    }
}

/// A stereo match offered to the loop for starting a point: its left pixel and depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoSeed {
    /// The match's left pixel (x right, y down).
    pub px: [f64; 2],
    /// Depth along the left optical axis and its 1-sigma, metres.
    pub z: f64,
    /// 1-sigma of `z`, metres.
    pub sigma_z: f64,
}

impl StereoSeed {
    /// The seeds of a stereo frame: each verified match's left corner with its point's depth.
    pub fn from_frame(f: &crate::perception::stereo::StereoFrame) -> Vec<StereoSeed> {
        f.matches
            .iter()
            .zip(&f.points)
            .map(|(m, p)| StereoSeed {
                px: [m.left[0] as f64, m.left[1] as f64],
                z: p.p.z,
                sigma_z: p.cov[(2, 2)].sqrt(),
            })
            .collect()
    }
}

/// One tracked point.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Unique over the loop's life.
    pub id: u64,
    /// The point's inverse-depth filter (state and covariance).
    pub filter: PointFilter,
    /// Its look in the last frame it was matched in.
    pub desc: Description,
    /// The seed's λ: matched in the last frame.
    pub visible: bool,
    /// Frames since it was last matched.
    pub missed: u32,
    /// Frames it was matched in (its first sighting included).
    pub seen: u32,
    /// Where it was last seen (pixels), or predicted while invisible.
    pub px: [f64; 2],
    /// Started from a stereo match rather than a ray.
    pub from_stereo: bool,
    /// The frame it was first seen in (counted from 0 by [`Droid::step`]) and where.
    pub born: u64,
    /// The pixel it was first seen at in frame `born`.
    pub first_px: [f64; 2],
    /// The running mean of its innovations' squared Mahalanobis distances (a χ² of 2 degrees
    /// of freedom each, so about 2 while the point moves as a rigid point should).
    pub innovation: f64,
}

impl Track {
    /// A point at its first sighting `px` in frame `born`: visible, seen once, its innovation
    /// mean at the 2 a consistent filter has.
    pub fn new(
        id: u64,
        filter: PointFilter,
        desc: Description,
        px: [f64; 2],
        from_stereo: bool,
        born: u64,
    ) -> Track {
        Track {
            id,
            filter,
            desc,
            visible: true,
            missed: 0,
            seen: 1,
            px,
            from_stereo,
            born,
            first_px: px,
            innovation: 2.0,
        }
    }

    /// The world position and its covariance, if the point is in front of its anchor.
    pub fn estimate(&self) -> Option<(Point3<f64>, Matrix3<f64>)> {
        Some((self.filter.position()?, self.filter.position_covariance()?))
    }
}

/// What the last frame did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DroidStats {
    /// Points predicted inside the image, and of those matched.
    pub in_view: usize,
    /// Of the points in view, those matched.
    pub matched: usize,
    /// New points started this frame.
    pub spawned: usize,
    /// Of the new points, those started from a stereo match's depth.
    pub spawned_stereo: usize,
    /// Points dropped this frame (unseen too long, inconsistent, or behind the camera).
    pub dropped: usize,
    /// Points held after the frame, and of those visible.
    pub points: usize,
    /// Of the points held, those matched in this frame.
    pub visible: usize,
    /// Mean squared Mahalanobis distance of the matched innovations (2 for a consistent filter).
    pub mean_innovation: f64,
    /// The refinement's correction of the camera pose: rotation (degrees) and translation (m);
    /// zero when it did not run.
    pub correction: [f64; 2],
}

/// DROID's point set and its loop.
pub struct Droid {
    /// The loop's settings.
    pub params: DroidParams,
    /// The left camera's intrinsics.
    pub k: Pinhole,
    tracks: Vec<Track>,
    next_id: u64,
    /// The last frame's camera pose, refined (`world_from_camera`).
    pub camera: Isometry3<f64>,
    /// Frames stepped.
    pub frames: u64,
    /// What the last frame did.
    pub stats: DroidStats,
}

impl Droid {
    /// An empty point set for a camera `k`; fails if the parameters are inconsistent.
    pub fn new(params: DroidParams, k: Pinhole) -> Result<Droid, PerceptionError> {
        params.validate()?;
        Ok(Droid {
            params,
            k,
            tracks: Vec::new(),
            next_id: 0,
            camera: Isometry3::identity(),
            frames: 0,
            stats: DroidStats::default(),
        })
    }

    /// The points held, oldest first.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Forget every point (the pose estimate can no longer be trusted, or the camera changed).
    pub fn reset(&mut self) {
        self.tracks.clear();
        self.stats = DroidStats::default();
    }

    /// The camera pose that best explains the matched pixels `observed[i]` of the tracks with
    /// their filters, near `camera`: Gauss–Newton on a small correction [ω, v] with the prior
    /// [`DroidParams::pose_prior`], each match weighted by its innovation covariance and by
    /// Huber's weight beyond 2 sigmas (a wrong match pulls no harder than a right one 2 sigmas
    /// off). Three iterations.
    fn refine(&self, camera: &Isometry3<f64>, observed: &[Option<[f64; 2]>]) -> Isometry3<f64> {
        let p = &self.params;
        let n = observed.iter().filter(|o| o.is_some()).count();
        if n < p.min_refine_matches {
            return *camera;
        }
        let mut cam = *camera;
        for _ in 0..3 {
            let mut a = SMatrix::<f64, 6, 6>::zeros();
            let mut g = SVector::<f64, 6>::zeros();
            for (t, o) in self.tracks.iter().zip(observed) {
                let Some(o) = o else { continue };
                let (Some(pr), Some((px, j))) = (
                    t.filter.predict(&self.k, &cam, p.sigma_px),
                    t.filter.camera_jacobian(&self.k, &cam),
                ) else {
                    continue;
                };
                let Some(si) = pr.s.try_inverse() else {
                    continue;
                };
                let r = Vector2::new(o[0], o[1]) - px;
                let d = (r.transpose() * si * r)[(0, 0)].sqrt();
                let w = if d > 2.0 { 2.0 / d } else { 1.0 };
                let jt = j.transpose() * si * w;
                a += jt * j;
                g += jt * r;
            }
            // The prior holds the whole correction so far (not the step) near the robot's
            // estimate.
            let so_far = camera.inverse() * cam;
            let (w0, v0) = (so_far.rotation.scaled_axis(), so_far.translation.vector);
            for i in 0..6 {
                let s = p.pose_prior[usize::from(i >= 3)];
                let x0 = if i < 3 { w0[i] } else { v0[i - 3] };
                a[(i, i)] += 1.0 / (s * s);
                g[i] -= x0 / (s * s);
            }
            let Some(delta) = a.cholesky().map(|c| c.solve(&g)) else {
                return *camera;
            };
            let corr = Isometry3::new(
                Vector3::new(delta[3], delta[4], delta[5]),
                Vector3::new(delta[0], delta[1], delta[2]),
            );
            cam *= corr;
        }
        cam
    }

    /// Step 7, spawning: new points on the strongest corners of `described` that no point
    /// claimed (`taken`) and that lie `spawn_spacing` from every point held, up to
    /// `max_points`; from a stereo match within `stereo_within` where there is one, else from
    /// the viewing ray.
    fn spawn(
        &mut self,
        described: &[(Corner, Option<Description>)],
        taken: &[bool],
        stereo: &[StereoSeed],
        world_from_camera: &Isometry3<f64>,
        stats: &mut DroidStats,
    ) {
        let p = &self.params;
        let spacing2 = p.spawn_spacing * p.spawn_spacing;
        for (k, (c, d)) in described.iter().enumerate() {
            if self.tracks.len() >= p.max_points {
                break;
            }
            let Some(d) = d else { continue };
            if taken[k] {
                continue;
            }
            let px = [c.x as f64, c.y as f64];
            let near = |q: [f64; 2]| (q[0] - px[0]).powi(2) + (q[1] - px[1]).powi(2) < spacing2;
            if self.tracks.iter().any(|t| near(t.px)) {
                continue;
            }
            let seed = stereo.iter().find(|s| {
                (s.px[0] - px[0]).powi(2) + (s.px[1] - px[1]).powi(2)
                    <= p.stereo_within * p.stereo_within
            });
            let filter = match seed {
                Some(s) if s.z > 0.0 && s.sigma_z > 0.0 => PointFilter::from_stereo(
                    &self.k,
                    *world_from_camera,
                    px,
                    p.sigma_px,
                    s.z,
                    s.sigma_z,
                ),
                _ => PointFilter::from_ray(
                    &self.k,
                    *world_from_camera,
                    px,
                    p.sigma_px,
                    p.ray_rho,
                    p.ray_sigma_rho,
                ),
            };
            let mut filter = filter;
            filter.anchor_sigma = p.anchor_sigma;
            stats.spawned += 1;
            stats.spawned_stereo += usize::from(seed.is_some());
            self.tracks.push(Track::new(
                self.next_id,
                filter,
                d.clone(),
                px,
                seed.is_some(),
                self.frames,
            ));
            self.next_id += 1;
        }
    }

    /// One frame: `img` with its `corners` (best first), seen from `world_from_camera` (the
    /// robot's estimate), and any stereo matches of it for starting new points.
    pub fn step(
        &mut self,
        img: &ImageF32,
        corners: &[Corner],
        world_from_camera: &Isometry3<f64>,
        stereo: &[StereoSeed],
    ) -> &DroidStats {
        let p = &self.params;
        let (w, h) = (img.width as f64, img.height as f64);
        let inside = |px: [f64; 2]| {
            px[0] >= p.border && px[1] >= p.border && px[0] < w - p.border && px[1] < h - p.border
        };
        // 2. Prediction. A feature is not quite a fixed point: its corner's place on the surface
        // drifts with the view (foreshortening, the texture's scale), so each frame its state
        // takes a little process noise, in pixels across the ray and as a fraction of its
        // inverse depth along it.
        let [qa, qr] = p.feature_drift;
        if qa > 0.0 || qr > 0.0 {
            let (qa, qb) = ((qa / self.k.fx).powi(2), (qa / self.k.fy).powi(2));
            for t in &mut self.tracks {
                let r = qr * t.filter.x[2].abs();
                t.filter.p[(0, 0)] += qa;
                t.filter.p[(1, 1)] += qb;
                t.filter.p[(2, 2)] += r * r;
            }
        }
        let preds: Vec<_> = self
            .tracks
            .iter()
            .map(|t| {
                t.filter
                    .predict(&self.k, world_from_camera, p.search_sigma_px)
                    .filter(|pr| inside([pr.px.x, pr.px.y]))
            })
            .collect();
        // 3. Extraction (the caller's detector) and the corners' descriptions.
        let described: Vec<(Corner, Option<Description>)> = corners
            .iter()
            .map(|c| {
                let d = inside([c.x as f64, c.y as f64])
                    .then(|| Description::of(img, c.x, c.y))
                    .flatten();
                (*c, d)
            })
            .collect();
        // 4. Correspondence.
        let query: Vec<_> = preds
            .iter()
            .zip(&self.tracks)
            .map(|(pr, t)| (*pr, &t.desc))
            .collect();
        let found = correspond(&query, &described, &p.matching);
        let mut stats = DroidStats {
            in_view: preds.iter().filter(|p| p.is_some()).count(),
            ..DroidStats::default()
        };
        // The camera pose, refined from the matches: every point of a frame moves with the
        // pose estimate's error, so the matches together measure it.
        let observed: Vec<Option<[f64; 2]>> = found
            .iter()
            .map(|m| m.map(|k| [described[k].0.x as f64, described[k].0.y as f64]))
            .collect();
        let camera = if p.refine_pose {
            let c = self.refine(world_from_camera, &observed);
            let e = world_from_camera.inverse() * c;
            stats.correction = [e.rotation.angle().to_degrees(), e.translation.vector.norm()];
            c
        } else {
            *world_from_camera
        };
        let refined = camera != *world_from_camera;
        let world_from_camera = &camera;
        self.camera = camera;
        let p = &self.params;
        let k = self.k;
        // 5. Update, visibility, drop. A matched point's prediction with the update's pixel
        // noise: from the search's own where the camera pose was not refined.
        let mut taken = vec![false; corners.len()];
        let mut innovation = 0.0;
        for ((t, pr), m) in self.tracks.iter_mut().zip(&preds).zip(&found) {
            let upd = match pr {
                Some(_) if refined => t.filter.predict(&k, world_from_camera, p.sigma_px),
                Some(pr) => Some(pr.with_pixel_noise(p.sigma_px)),
                None => None,
            };
            match (upd, m) {
                (Some(upd), Some(ci)) => {
                    let (c, d) = &described[*ci];
                    let px = [c.x as f64, c.y as f64];
                    if let Some(d2) = t.filter.update(&upd, px) {
                        innovation += d2;
                        stats.matched += 1;
                        // An exponential mean over about `quality_frames` matches, from 2.
                        let a = 1.0 / p.quality_frames.max(1) as f64;
                        t.innovation += a * (d2 - t.innovation);
                    }
                    taken[*ci] = true;
                    t.desc = d.clone().unwrap_or_else(|| t.desc.clone());
                    t.visible = true;
                    t.missed = 0;
                    t.seen += 1;
                    t.px = px;
                }
                (upd, _) => {
                    t.visible = false;
                    t.missed += 1;
                    if let Some(upd) = upd {
                        t.px = [upd.px.x, upd.px.y];
                    }
                }
            }
        }
        stats.mean_innovation = if stats.matched > 0 {
            innovation / stats.matched as f64
        } else {
            0.0
        };
        let before = self.tracks.len();
        let (keep, max_innovation) = (p.keep_invisible, p.max_innovation);
        self.tracks.retain(|t| {
            // Past infinity by more than its own uncertainty: a wrong match, not a point.
            let behind = t.filter.x[2] < -2.0 * t.filter.p[(2, 2)].sqrt();
            t.missed <= keep && !behind && t.innovation <= max_innovation
        });
        stats.dropped = before - self.tracks.len();
        // Spawning: the strongest unclaimed corners, away from every point held.
        self.spawn(&described, &taken, stereo, world_from_camera, &mut stats);
        stats.points = self.tracks.len();
        stats.visible = self.tracks.iter().filter(|t| t.visible).count();
        self.frames += 1;
        self.stats = stats;
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::image::ImageF32;
    use nalgebra::{Translation3, UnitQuaternion};

    const K: Pinhole = Pinhole {
        fx: 500.0,
        fy: 500.0,
        cx: 319.5,
        cy: 239.5,
    };

    /// Exact points seen from a camera whose pose estimate is off by 0.3° and 1 cm: the
    /// refinement recovers the true pose from the points' pixels.
    #[test]
    fn the_refinement_recovers_a_camera_pose_error() {
        let anchor = Isometry3::identity();
        let mut img = ImageF32::new(16, 16);
        img.data
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = (i * 7 % 13) as f32);
        let desc = Description::of(&img, 8.0, 8.0).expect("textured");
        let mut droid = Droid::new(DroidParams::default(), K).expect("params");
        for i in 0..60 {
            let px = [40.0 + (i % 10) as f64 * 60.0, 40.0 + (i / 10) as f64 * 70.0];
            let z = 2.0 + (i % 7) as f64;
            let mut f = PointFilter::from_stereo(&K, anchor, px, 0.3, z, 0.01);
            f.p *= 1e-4;
            let mut t = Track::new(i, f, desc.clone(), px, true, 0);
            t.seen = 10;
            droid.tracks.push(t);
        }
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, 0.02, 0.5),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
        );
        let err = Isometry3::new(
            Vector3::new(0.01, -0.005, 0.008),
            Vector3::new(
                0.3f64.to_radians(),
                -0.2f64.to_radians(),
                0.1f64.to_radians(),
            ),
        );
        let estimate = truth * err;
        let observed: Vec<Option<[f64; 2]>> = droid
            .tracks
            .iter()
            .map(|t| {
                let pr = t.filter.predict(&K, &truth, 0.5)?;
                Some([pr.px.x, pr.px.y])
            })
            .collect();
        let refined = droid.refine(&estimate, &observed);
        let e = truth.inverse() * refined;
        let e0 = truth.inverse() * estimate;
        println!(
            "before {:.4} deg {:.4} m, after {:.4} deg {:.4} m",
            e0.rotation.angle().to_degrees(),
            e0.translation.vector.norm(),
            e.rotation.angle().to_degrees(),
            e.translation.vector.norm()
        );
        assert!(e.rotation.angle().to_degrees() < 0.01);
        assert!(e.translation.vector.norm() < 0.001);
    }
}
