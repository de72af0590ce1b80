//! Obstacles from observables, the seed's §7: found and placed without the camera's focal
//! length, principal point or baseline entering any depth.
//!
//! - **The floor in disparity space.** A plane of the world is a plane in (column, row,
//!   disparity), whatever the rig's intrinsics and baseline: the floor is `d = a·u + b·v + c`,
//!   with `b > 0` (nearer downward). It is fitted on-line and robustly (RANSAC over the matched
//!   corners, the last frame's plane among the hypotheses, a least-squares refit on the inliers).
//!   A focal or baseline error scales the plane, a principal-point error moves it, a yaw of the
//!   right camera adds to `c`: the fit takes each in.
//! - **What stands above it.** A point at height `H` above the floor, seen along the ray that
//!   meets the floor farther on, has `(d − d_floor) / d = H / h` exactly, for any orientation of
//!   the camera (`h`: the camera's height above the floor, from the mount, not a camera
//!   calibration). A point is an obstacle where its disparity stands above the floor's at its
//!   pixel by more than `margin_px` and by the share `min_height / h` of its disparity.
//! - **The distance along the viewing direction** is `τ · v`: the time to contact from the
//!   disparity and its rate of change, `τ = (d − d∞) / ḋ`, over a corner followed by the optic
//!   flow for up to `window` frames, times the camera's own advance from the robot's odometry
//!   (with the turn between the frames taken out: `Z = T_z / (ρ − (R r)_z)`, `ρ` the disparity
//!   ratio). The focal length and the baseline cancel in the ratio. The disparity of a point at
//!   infinity `d∞` (0 for a perfect rig; a right-camera yaw ψ makes it about `f·ψ`) is estimated
//!   on-line as the offset at which every followed static corner agrees on one scale
//!   `K = f·B` ([`ScaleEstimate`]). `K` itself is never used.
//! - **The bearing** is the column's ray through the nominal intrinsics, `x = (u − cx) / f`: a
//!   focal error ε moves a point at bearing β to `atan(tan β / (1 + ε))` (0 at the image
//!   centre, 1.7° at 20° for ε = 10 %), a principal-point error of δu pixels turns every
//!   bearing by about `δu / f` (1.1° for 10 px at f = 500).
//!
//! Vibration of the mast turns both cameras together: it moves the image (the flow links
//! corners through it) but not the disparity, so neither the classification nor the distance
//! depends on it.

use std::collections::{HashMap, VecDeque};

use nalgebra::{Isometry3, Point3, Vector3};

use super::PerceptionError;
use super::flow::CornerFlow;
use super::stereo::StereoMatch;
use crate::math::median;

/// Settings of the observables pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservablesParams {
    /// The camera's height above the floor, metres (from the mount).
    pub camera_height: f64,
    /// Lowest surface that is an obstacle, metres above the floor.
    pub min_height: f64,
    /// A floor inlier lies within this of the plane, pixels of disparity.
    pub inlier_px: f64,
    /// RANSAC hypotheses a frame.
    pub rounds: usize,
    /// The floor's disparity must grow by at least this a row downward, pixels.
    pub min_slope: f64,
    /// ... and change along a row by less than this share of that.
    pub max_tilt: f64,
    /// Fewest inliers a floor needs.
    pub min_inliers: usize,
    /// Frames a floor is kept when a frame cannot fit one.
    pub keep_floor: u32,
    /// The floor is fitted on the matched corners of this many frames (the newest last) and
    /// the remembered inliers of the floor before: it is fixed to the camera on a flat floor,
    /// and a floor with little texture gives a few corners a frame (none while the camera
    /// faces a wall).
    pub floor_frames: usize,
    /// Floor inliers remembered, the newest kept.
    pub floor_memory: usize,
    /// Fewest of the frame's own corners near the floor for its offset to be refitted on them
    /// (the mast's vibration moves the floor in the image from frame to frame).
    pub frame_offset_points: usize,
    /// An obstacle's disparity stands above the floor's by at least this, pixels.
    pub margin_px: f64,
    /// Frames a corner's track holds at most.
    pub window: usize,
    /// The camera's advance between the two ends of a track that a distance needs, metres.
    pub min_travel: f64,
    /// 1-sigma disparity noise, pixels (for the distance's error).
    pub sigma_d: f64,
    /// A distance is kept only with a relative 1-sigma error below this.
    pub max_rel_sigma: f64,
    /// Distances outside this range are not kept, metres.
    pub range: (f64, f64),
    /// A flow endpoint links to a matched corner this near, pixels.
    pub link_px: f32,
    /// The disparity-at-infinity estimate.
    pub infinity: InfinityParams,
}

impl Default for ObservablesParams {
    fn default() -> ObservablesParams {
        ObservablesParams {
            camera_height: 0.85,
            min_height: 0.1,
            inlier_px: 0.8,
            rounds: 300,
            min_slope: 0.02,
            max_tilt: 0.5,
            min_inliers: 20,
            keep_floor: 10,
            floor_frames: 10,
            floor_memory: 400,
            frame_offset_points: 5,
            margin_px: 1.0,
            window: 20,
            min_travel: 0.15,
            sigma_d: 0.2,
            max_rel_sigma: 0.25,
            range: (0.3, 15.0),
            link_px: 1.5,
            infinity: InfinityParams::default(),
        }
    }
}

impl ObservablesParams {
    /// Every setting in its range, or the field that is not.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PerceptionError::parameter(
                    field,
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        pos("camera_height", self.camera_height)?;
        pos("min_height", self.min_height)?;
        pos("inlier_px", self.inlier_px)?;
        pos("min_slope", self.min_slope)?;
        pos("max_tilt", self.max_tilt)?;
        pos("margin_px", self.margin_px)?;
        pos("min_travel", self.min_travel)?;
        pos("sigma_d", self.sigma_d)?;
        pos("max_rel_sigma", self.max_rel_sigma)?;
        pos("link_px", f64::from(self.link_px))?;
        if self.rounds == 0 || self.min_inliers < 3 || self.window < 2 || self.floor_frames == 0 {
            return Err(PerceptionError::parameter(
                "rounds, min_inliers, window, floor_frames",
                format!(
                    "need rounds >= 1, min_inliers >= 3, window >= 2 and floor_frames >= 1, got {}, {}, {}, {}",
                    self.rounds, self.min_inliers, self.window, self.floor_frames
                ),
            ));
        }
        if !(self.range.0 > 0.0 && self.range.1 > self.range.0) {
            return Err(PerceptionError::parameter(
                "range",
                format!("must be 0 < near < far, got {:?}", self.range),
            ));
        }
        Ok(())
    }
}

/// The floor in disparity space: `d = a·u + b·v + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorPlane {
    /// Disparity change along a row, pixels per column.
    pub a: f64,
    /// Disparity change down a column, pixels per row.
    pub b: f64,
    /// Disparity at pixel (0, 0).
    pub c: f64,
    /// RMS residual of its inliers, pixels.
    pub rms: f64,
    /// Matched corners within the inlier band.
    pub inliers: usize,
}

impl FloorPlane {
    /// The floor's disparity at pixel (u, v).
    pub fn at(&self, u: f64, v: f64) -> f64 {
        self.a * u + self.b * v + self.c
    }

    /// The plane through three (u, v, d) points; None when they are collinear in the image.
    fn through(p: [[f64; 3]; 3]) -> Option<FloorPlane> {
        let (e1, e2) = (
            [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]],
            [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]],
        );
        let det = e1[0] * e2[1] - e1[1] * e2[0];
        if det.abs() < 1e-6 {
            return None;
        }
        let a = (e1[2] * e2[1] - e2[2] * e1[1]) / det;
        let b = (e1[0] * e2[2] - e2[0] * e1[2]) / det;
        Some(FloorPlane {
            a,
            b,
            c: p[0][2] - a * p[0][0] - b * p[0][1],
            rms: 0.0,
            inliers: 0,
        })
    }

    /// Least squares on `pts`; None when they do not span a plane.
    fn least_squares(pts: &[[f64; 3]]) -> Option<FloorPlane> {
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        let mut r = Vector3::<f64>::zeros();
        for p in pts {
            let x = Vector3::new(p[0], p[1], 1.0);
            m += x * x.transpose();
            r += x * p[2];
        }
        let s = m.lu().solve(&r)?;
        s.iter().all(|v| v.is_finite()).then_some(FloorPlane {
            a: s[0],
            b: s[1],
            c: s[2],
            rms: 0.0,
            inliers: 0,
        })
    }

    /// Whether it can be the floor: nearer downward, nearly level along a row.
    fn plausible(&self, p: &ObservablesParams) -> bool {
        self.b >= p.min_slope && self.a.abs() <= p.max_tilt * self.b
    }
}

/// Inliers a point below a floor hypothesis costs it (see [`fit_floor`]).
const BELOW_COST: i64 = 3;

/// A small deterministic generator for the RANSAC samples (xorshift64*); the state must not be 0.
pub(crate) struct Draw(pub(crate) u64);

impl Draw {
    pub(crate) fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 33) as usize % n
    }
}

/// The floor plane of `pts` (u, v, d): of `params.rounds` three-point hypotheses and `prior`,
/// the plausible plane with the most inliers less [`BELOW_COST`] for each point below it,
/// refitted twice by least squares on its inliers. `seed` makes the draw; the same input and seed give the same plane.
pub fn fit_floor(
    pts: &[[f64; 3]],
    prior: Option<&FloorPlane>,
    params: &ObservablesParams,
    seed: u64,
) -> Option<FloorPlane> {
    let n = pts.len();
    if n < params.min_inliers {
        return None;
    }
    // Nothing stands below the floor: every point seen lies on it or above it, which in
    // disparity space is at or above its plane (nearer than where its ray meets the floor, and
    // above the horizon the floor's disparity is below every point's). A plane through one
    // side of the scene (a rack face, a row of shelf corners) has the rest of the scene below
    // it; the floor has only mismatches there. Each point below costs BELOW_COST inliers.
    let score = |pl: &FloorPlane| -> (i64, f64) {
        let mut count = 0i64;
        let mut sum = 0.0;
        for p in pts {
            let r = p[2] - pl.at(p[0], p[1]);
            if r.abs() < params.inlier_px {
                count += 1;
                sum += r.abs();
            } else if r < -2.0 * params.inlier_px {
                count -= BELOW_COST;
            }
        }
        (count, sum)
    };
    let mut best: Option<(FloorPlane, i64, f64)> = None;
    let consider = |pl: FloorPlane, best: &mut Option<(FloorPlane, i64, f64)>| {
        if !pl.plausible(params) {
            return;
        }
        let (c, s) = score(&pl);
        let better = match best {
            None => true,
            Some((_, bc, bs)) => c > *bc || (c == *bc && s < *bs),
        };
        if better {
            *best = Some((pl, c, s));
        }
    };
    if let Some(p) = prior {
        consider(*p, &mut best);
    }
    let mut draw = Draw(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    for _ in 0..params.rounds {
        let (i, j, k) = (draw.below(n), draw.below(n), draw.below(n));
        if i == j || j == k || i == k {
            continue;
        }
        if let Some(pl) = FloorPlane::through([pts[i], pts[j], pts[k]]) {
            consider(pl, &mut best);
        }
    }
    let (mut plane, _, _) = best?;
    for _ in 0..2 {
        let inl: Vec<[f64; 3]> = pts
            .iter()
            .filter(|p| (p[2] - plane.at(p[0], p[1])).abs() < params.inlier_px)
            .copied()
            .collect();
        if inl.len() < params.min_inliers {
            return None;
        }
        match FloorPlane::least_squares(&inl) {
            Some(p) if p.plausible(params) => plane = p,
            _ => break,
        }
    }
    let res: Vec<f64> = pts
        .iter()
        .map(|p| p[2] - plane.at(p[0], p[1]))
        .filter(|r| r.abs() < params.inlier_px)
        .collect();
    if res.len() < params.min_inliers {
        return None;
    }
    plane.inliers = res.len();
    plane.rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
    Some(plane)
}

/// Settings of the disparity-at-infinity estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct InfinityParams {
    /// Offsets searched, pixels: from −limit to +limit.
    pub limit: f64,
    /// Step of the search, pixels.
    pub step: f64,
    /// Samples pooled (the newest kept).
    pub pool: usize,
    /// Samples needed before an estimate is made.
    pub min_samples: usize,
    /// A sample's disparity must grow by at least this over its track, pixels.
    pub min_growth: f64,
    /// The offset in use is the median of this many recent searches.
    pub history: usize,
    /// An offset other than 0 is taken only where it makes the scales agree better than at 0
    /// by this share (the spread of log K, its median absolute deviation): K and the offset
    /// trade off against each other over a pool of a narrow range of depths, and a rig without
    /// a yaw error has 0.
    pub min_gain: f64,
}

impl Default for InfinityParams {
    fn default() -> InfinityParams {
        InfinityParams {
            limit: 15.0,
            step: 0.1,
            pool: 3000,
            min_samples: 80,
            min_growth: 2.0,
            history: 20,
            min_gain: 0.1,
        }
    }
}

/// One followed corner's two ends: disparities, the camera's advance along the optical axis and
/// the rotated ray's depth component (see the module's formula).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleSample {
    /// Disparity at the track's old end, pixels.
    pub d_old: f64,
    /// ... and now.
    pub d_new: f64,
    /// The camera's advance toward the point's side, metres (`T_z`).
    pub travel: f64,
    /// `(R r)_z` of the newest ray.
    pub q: f64,
    /// How much of the disparity at infinity (its value at the image centre) the old end's
    /// and the new end's pixels have: `1 + x²` (see [`offset_weight`]).
    pub w_old: f64,
    /// ...
    pub w_new: f64,
}

/// A right camera turned by ψ about its vertical axis moves a point at normalised column
/// `x = (u − cx) / f` by `f (tan(ψ + atan x) − x) ≈ f ψ (1 + x²)`: the disparity at infinity at
/// that column is its value at the centre times this (0.41 more at the edge of a 64° image). The
/// nominal f and cx enter only this second-order weight.
pub fn offset_weight(x: f64) -> f64 {
    1.0 + x * x
}

impl ScaleSample {
    /// The relative 1-sigma error of this sample's τ · v with disparity noise `sigma_d`, if the
    /// disparity at infinity is `delta` (infinite where it gives no distance).
    pub fn rel_sigma(&self, delta: f64, sigma_d: f64) -> f64 {
        let (o, n) = (
            self.d_old - delta * self.w_old,
            self.d_new - delta * self.w_new,
        );
        let den = n / o - self.q;
        if o <= 0.0 || n <= 0.0 || den <= 0.0 {
            return f64::INFINITY;
        }
        n / o * sigma_d * (1.0 / (n * n) + 1.0 / (o * o)).sqrt() / den
    }

    /// The scale `K = f·B` this sample implies if the disparity at infinity is `delta`.
    fn scale(&self, delta: f64) -> Option<f64> {
        let (o, n) = (
            self.d_old - delta * self.w_old,
            self.d_new - delta * self.w_new,
        );
        let den = n - self.q * o;
        (o > 0.0 && n > 0.0 && den > 1e-6).then(|| self.travel * o * n / den)
    }
}

/// The disparity of a point at infinity, on-line: of the offsets searched, the one at which the
/// pooled samples of static corners agree best on one scale (the least median absolute
/// deviation of log K). Moving things and mismatches are outliers to the median.
#[derive(Debug, Clone)]
pub struct ScaleEstimate {
    /// Its settings.
    pub params: InfinityParams,
    samples: VecDeque<ScaleSample>,
    /// The offsets the recent searches found.
    found: VecDeque<f64>,
    /// The disparity at infinity, pixels (None until enough samples).
    pub delta: Option<f64>,
    /// The scale K = f·B at it: the median of the samples', pixel metres.
    pub scale: Option<f64>,
    /// The agreement of the scales at the estimate: MAD of log K.
    pub spread: Option<f64>,
}

impl ScaleEstimate {
    /// An estimate with no samples.
    pub fn new(params: InfinityParams) -> ScaleEstimate {
        ScaleEstimate {
            params,
            samples: VecDeque::new(),
            found: VecDeque::new(),
            delta: None,
            scale: None,
            spread: None,
        }
    }

    /// Pool a sample (the oldest goes when the pool is full).
    pub fn add(&mut self, s: ScaleSample) {
        if s.d_new - s.d_old < self.params.min_growth {
            return;
        }
        if self.samples.len() == self.params.pool {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
    }

    /// Samples pooled.
    pub fn samples(&self) -> usize {
        self.samples.len()
    }

    /// Search the offsets again on the pool.
    pub fn update(&mut self) {
        if self.samples.len() < self.params.min_samples {
            return;
        }
        let p = &self.params;
        // Coarse (five steps at a time) over the whole range, then every step about the best.
        let steps = (p.limit / p.step).round() as i64;
        let mut best: Option<(f64, f64)> = None;
        let search = |range: &mut dyn Iterator<Item = i64>, best: &mut Option<(f64, f64)>| {
            for i in range {
                let delta = i as f64 * p.step;
                if let Some((mad, _)) = self.agreement(delta)
                    && best.is_none_or(|(_, m)| mad < m)
                {
                    *best = Some((delta, mad));
                }
            }
        };
        search(&mut (-steps..=steps).step_by(5), &mut best);
        if let Some((coarse, _)) = best {
            let c = (coarse / p.step).round() as i64;
            search(&mut ((c - 4).max(-steps)..=(c + 4).min(steps)), &mut best);
        }
        let Some((mut found, mad)) = best else {
            return;
        };
        if let Some((mad0, _)) = self.agreement(0.0)
            && mad > (1.0 - p.min_gain) * mad0
        {
            found = 0.0;
        }
        // The rig's offset does not change from one search to the next: the median of the
        // recent searches, whose noise (a pool of a few frames' samples) is a pixel or so.
        if self.found.len() == p.history {
            self.found.pop_front();
        }
        self.found.push_back(found);
        let mut h: Vec<f64> = self.found.iter().copied().collect();
        let delta = (median(&mut h) / p.step).round() * p.step;
        if let Some((mad, k)) = self.agreement(delta) {
            self.delta = Some(delta);
            self.spread = Some(mad);
            self.scale = Some(k);
        }
    }

    /// The MAD of log K over the pool and the median K, at disparity offset `delta`; None where
    /// it leaves most samples without a scale.
    fn agreement(&self, delta: f64) -> Option<(f64, f64)> {
        let mut logs: Vec<f64> = self
            .samples
            .iter()
            .filter_map(|s| s.scale(delta))
            .map(f64::ln)
            .collect();
        if logs.len() * 4 < self.samples.len() * 3 {
            return None;
        }
        let med = median(&mut logs);
        for l in logs.iter_mut() {
            *l = (*l - med).abs();
        }
        Some((median(&mut logs), med.exp()))
    }

    /// Forget every sample and the estimate.
    pub fn reset(&mut self) {
        self.samples.clear();
        self.found.clear();
        self.delta = None;
        self.scale = None;
        self.spread = None;
    }
}

/// What a followed corner is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointClass {
    /// On the floor (within the plane's band).
    Floor,
    /// Standing above the floor by the margin and the height.
    Obstacle,
    /// Neither (between the floor band and the obstacle test), or no floor this frame.
    Unsure,
}

/// One matched corner of the frame, as the observables see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedPoint {
    /// Left image position, pixels.
    pub uv: [f32; 2],
    /// Its disparity, pixels.
    pub disparity: f32,
    /// Its disparity minus the floor's at its pixel, pixels (NaN without a floor).
    pub excess: f64,
    /// Its height above the floor from that excess, metres (NaN where it cannot be told).
    pub height: f64,
    /// What it is.
    pub class: PointClass,
    /// Frames it has been followed, this one included.
    pub age: usize,
    /// Where it is placed in the world (metres; z its height) and the 1-sigma error of the
    /// distance, metres; None for a point neither floor nor obstacle, and until the scale is
    /// known.
    pub placed: Option<([f64; 3], f64)>,
}

/// One frame of the observables pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservablesFrame {
    /// The floor in disparity space this frame classified against: the pooled fit with its
    /// offset refitted on the frame (None when no floor could be fitted lately).
    pub floor: Option<FloorPlane>,
    /// Whether the floor was fitted on this frame (else kept).
    pub floor_fitted: bool,
    /// The disparity at infinity in use, pixels.
    pub infinity: f64,
    /// The scale K = f·B the static corners' τ · v agree on, pixel metres (None until enough
    /// samples).
    pub scale: Option<f64>,
    /// Samples pooled for the scale and the disparity at infinity.
    pub scale_samples: usize,
    /// Every matched corner of the frame.
    pub points: Vec<ObservedPoint>,
}

impl ObservablesFrame {
    /// Points placed, by class.
    pub fn placed(&self, class: PointClass) -> usize {
        self.points
            .iter()
            .filter(|p| p.class == class && p.placed.is_some())
            .count()
    }
}

#[derive(Debug, Clone)]
struct TrackEnd {
    u: f64,
    d: f64,
    world_from_left: Isometry3<f64>,
}

#[derive(Debug, Clone)]
struct Track {
    ends: VecDeque<TrackEnd>,
}

/// The nominal camera, for the rays of the bearing (never for a depth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rays {
    /// Focal lengths, pixels.
    pub fx: f64,
    /// ...
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    /// ...
    pub cy: f64,
}

impl Rays {
    /// The normalised column of pixel column u.
    pub fn x(&self, u: f64) -> f64 {
        (u - self.cx) / self.fx
    }

    /// The ray through pixel (u, v) with unit z.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// The observables pipeline over a sequence of stereo frames: the floor, the classification,
/// the tracks and their distances.
pub struct Observables {
    /// Its settings.
    pub params: ObservablesParams,
    rays: Rays,
    floor: Option<FloorPlane>,
    floor_age: u32,
    /// The matched corners (u, v, d) of the last `floor_frames` frames.
    floor_pool: VecDeque<Vec<[f64; 3]>>,
    /// Corners that were floor inliers, the newest `floor_memory`.
    floor_memory: VecDeque<[f64; 3]>,
    /// The scale K = f·B and the disparity at infinity, from the tracks' τ · v.
    pub scale: ScaleEstimate,
    /// Tracks by the bits of their newest corner's position.
    tracks: HashMap<(u32, u32), Track>,
    frames: u64,
}

impl Observables {
    /// A pipeline with nothing seen. `rays` only turns columns into bearings.
    pub fn new(params: ObservablesParams, rays: Rays) -> Result<Observables, PerceptionError> {
        params.validate()?;
        Ok(Observables {
            scale: ScaleEstimate::new(params.infinity.clone()),
            params,
            rays,
            floor: None,
            floor_age: 0,
            floor_pool: VecDeque::new(),
            floor_memory: VecDeque::new(),
            tracks: HashMap::new(),
            frames: 0,
        })
    }

    /// Forget the floor, the tracks and the disparity at infinity.
    pub fn reset(&mut self) {
        self.floor = None;
        self.floor_age = 0;
        self.floor_pool.clear();
        self.floor_memory.clear();
        self.tracks.clear();
        self.scale.reset();
    }

    /// Forget the tracks (a frame that cannot be linked to the last: no flow, a lost pose).
    pub fn break_tracks(&mut self) {
        self.tracks.clear();
    }

    /// One stereo frame: the left image's corners, their verified matches, the flow of the last
    /// frame's corners into this one (None: no link to the last frame) and the left camera's
    /// estimated world pose. The points out are the matches', in their order.
    pub fn step(
        &mut self,
        corners: &[[f32; 2]],
        matches: &[StereoMatch],
        flow: Option<&[CornerFlow]>,
        world_from_left: &Isometry3<f64>,
    ) -> ObservablesFrame {
        self.frames += 1;
        let p = self.params.clone();
        let pts: Vec<[f64; 3]> = matches
            .iter()
            .map(|m| [m.left[0] as f64, m.left[1] as f64, m.disparity as f64])
            .collect();
        if self.floor_pool.len() == p.floor_frames {
            self.floor_pool.pop_front();
        }
        self.floor_pool.push_back(pts.clone());
        let pool: Vec<[f64; 3]> = self
            .floor_memory
            .iter()
            .chain(self.floor_pool.iter().flatten())
            .copied()
            .collect();
        let fitted = fit_floor(&pool, self.floor.as_ref(), &p, self.frames);
        let floor_fitted = fitted.is_some();
        match fitted {
            Some(f) => {
                self.floor = Some(f);
                self.floor_age = 0;
                for q in &pts {
                    if (q[2] - f.at(q[0], q[1])).abs() < p.inlier_px {
                        if self.floor_memory.len() == p.floor_memory {
                            self.floor_memory.pop_front();
                        }
                        self.floor_memory.push_back(*q);
                    }
                }
            }
            None => {
                self.floor_age += 1;
                if self.floor_age > p.keep_floor {
                    self.floor = None;
                }
            }
        }
        // This frame's floor: the plane's offset refitted on the frame's own corners near it.
        let frame_floor = self.floor.map(|f| {
            let mut r: Vec<f64> = pts
                .iter()
                .map(|q| q[2] - f.at(q[0], q[1]))
                .filter(|r| r.abs() < 2.0 * p.inlier_px)
                .collect();
            if r.len() >= p.frame_offset_points {
                FloorPlane {
                    c: f.c + median(&mut r),
                    ..f
                }
            } else {
                f
            }
        });
        let delta0 = self.scale.delta.unwrap_or(0.0);
        // Link: each flow corner that ends a track, to the corner of this frame nearest its
        // endpoint. Tracks follow every corner the flow follows; a frame where a corner has no
        // stereo match adds no end to its track but does not break it.
        let mut by_cell: HashMap<(i32, i32), Vec<usize>> = HashMap::new();
        let cell = |x: f32, y: f32| ((x / 4.0).floor() as i32, (y / 4.0).floor() as i32);
        for (j, c) in corners.iter().enumerate() {
            by_cell.entry(cell(c[0], c[1])).or_default().push(j);
        }
        let mut claims: Vec<Option<((u32, u32), f32)>> = vec![None; corners.len()];
        if let Some(flow) = flow {
            for c in flow {
                let key = (c.x.to_bits(), c.y.to_bits());
                if !self.tracks.contains_key(&key) {
                    continue;
                }
                let to = [c.x + c.u, c.y + c.v];
                let (ci, cj) = cell(to[0], to[1]);
                let mut best: Option<(usize, f32)> = None;
                for di in -1..=1 {
                    for dj in -1..=1 {
                        let Some(list) = by_cell.get(&(ci + di, cj + dj)) else {
                            continue;
                        };
                        for &j in list {
                            let q = corners[j];
                            let dist = (q[0] - to[0]).hypot(q[1] - to[1]);
                            if dist <= p.link_px
                                && best.is_none_or(|(bj, bd)| dist < bd || (dist == bd && j < bj))
                            {
                                best = Some((j, dist));
                            }
                        }
                    }
                }
                if let Some((j, dist)) = best
                    && claims[j].is_none_or(|(k, d)| dist < d || (dist == d && key < k))
                {
                    claims[j] = Some((key, dist));
                }
            }
        }
        let matched: std::collections::HashSet<(u32, u32)> = matches
            .iter()
            .map(|m| (m.left[0].to_bits(), m.left[1].to_bits()))
            .collect();
        let mut old = std::mem::take(&mut self.tracks);
        // Corners without a match this frame carry their tracks on.
        let mut claimed: HashMap<(u32, u32), Track> = HashMap::new();
        for (i, c) in corners.iter().enumerate() {
            let key = (c[0].to_bits(), c[1].to_bits());
            let Some(track) = claims[i].and_then(|(k, _)| old.remove(&k)) else {
                continue;
            };
            if matched.contains(&key) {
                claimed.insert(key, track);
            } else {
                self.tracks.insert(key, track);
            }
        }
        let mut out = Vec::with_capacity(matches.len());
        let mut samples = Vec::new();
        for m in matches {
            let key = (m.left[0].to_bits(), m.left[1].to_bits());
            let mut track = claimed.remove(&key).unwrap_or(Track {
                ends: VecDeque::new(),
            });
            let d = m.disparity as f64;
            let weight = offset_weight(self.rays.x(m.left[0] as f64));
            let delta = delta0 * weight;
            track.ends.push_back(TrackEnd {
                u: m.left[0] as f64,
                d,
                world_from_left: *world_from_left,
            });
            while track.ends.len() > p.window {
                track.ends.pop_front();
            }
            let (u, v) = (m.left[0] as f64, m.left[1] as f64);
            let (excess, height, class) = match &frame_floor {
                Some(f) => {
                    let excess = d - f.at(u, v);
                    let rel = d - delta;
                    let height = if rel > 0.0 {
                        p.camera_height * excess / rel
                    } else {
                        f64::NAN
                    };
                    let class = if excess.abs() < p.inlier_px {
                        PointClass::Floor
                    } else if excess > p.margin_px
                        && (rel <= 0.0 || excess >= rel * p.min_height / p.camera_height)
                    {
                        PointClass::Obstacle
                    } else {
                        PointClass::Unsure
                    };
                    (excess, height, class)
                }
                None => (f64::NAN, f64::NAN, PointClass::Unsure),
            };
            // The scale sample of this track: its oldest end the camera has advanced enough
            // from. New-camera coordinates into the old camera's: P_old = R P_new + t; a static
            // point's depth then was Z_old = (R r)_z Z_new + t_z, and the disparities give
            // ρ = Z_old / Z_new, so τ · v = Z_new = t_z / (ρ − (R r)_z).
            let ray = self.rays.ray(u, v);
            let newest = *world_from_left;
            for e in track.ends.iter().take(track.ends.len() - 1) {
                let old_from_new = e.world_from_left.inverse() * newest;
                let travel = old_from_new.translation.vector.z;
                if travel < p.min_travel {
                    continue;
                }
                let sample = ScaleSample {
                    d_old: e.d,
                    d_new: d,
                    travel,
                    q: (old_from_new.rotation * ray).z,
                    w_old: offset_weight(self.rays.x(e.u)),
                    w_new: weight,
                };
                if sample.rel_sigma(delta, p.sigma_d) <= p.max_rel_sigma {
                    samples.push(sample);
                }
                break;
            }
            // The distance: Z = τ · v with the disparity rate every static corner shares,
            // ḋ = (d − d∞)² v / K, so Z = K / (d − d∞); the place along the column's ray.
            let placed = match (self.scale.scale, class) {
                (_, PointClass::Unsure) => None,
                (Some(k), _) if d - delta > 0.0 => {
                    let z = k / (d - delta);
                    (z >= p.range.0 && z <= p.range.1).then(|| {
                        let at = newest * Point3::from(ray * z);
                        let h = match class {
                            PointClass::Obstacle if height.is_finite() => height.max(p.min_height),
                            PointClass::Obstacle => p.min_height,
                            _ => 0.0,
                        };
                        ([at.x, at.y, h], z * p.sigma_d / (d - delta))
                    })
                }
                _ => None,
            };
            out.push(ObservedPoint {
                uv: m.left,
                disparity: m.disparity,
                excess,
                height,
                class,
                age: track.ends.len(),
                placed,
            });
            self.tracks.insert(key, track);
        }
        for s in samples {
            self.scale.add(s);
        }
        if self.frames.is_multiple_of(5) || self.scale.scale.is_none() {
            self.scale.update();
        }
        ObservablesFrame {
            floor: frame_floor,
            floor_fitted,
            infinity: delta0,
            scale: self.scale.scale,
            scale_samples: self.scale.samples(),
            points: out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rig looking level along the world's x from `h` above the floor: (u, v, d) of a world
    /// point seen from camera position `x_cam`, with focal `f`, baseline `b`, disparity offset
    /// `delta`.
    struct Rig {
        f: f64,
        b: f64,
        h: f64,
        cx: f64,
        cy: f64,
        delta: f64,
        pitch: f64,
    }

    impl Rig {
        fn nominal() -> Rig {
            Rig {
                f: 500.0,
                b: 0.3,
                h: 0.85,
                cx: 319.5,
                cy: 239.5,
                delta: 0.0,
                pitch: 0.2,
            }
        }

        /// World x forward, y left, z up; camera at (x_cam, 0, h) pitched down.
        fn left_from_world(&self, x_cam: f64) -> Isometry3<f64> {
            self.world_from_left(x_cam).inverse()
        }

        fn world_from_left(&self, x_cam: f64) -> Isometry3<f64> {
            // Optical frame: x right, y down, z forward; pitched down by `pitch` about x.
            let base = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
                0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
            ));
            let r = base * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), -self.pitch);
            Isometry3::from_parts(
                nalgebra::Translation3::new(x_cam, 0.0, self.h),
                nalgebra::UnitQuaternion::from_rotation_matrix(&r),
            )
        }

        fn see(&self, x_cam: f64, w: [f64; 3]) -> Option<StereoMatch> {
            let c = self.left_from_world(x_cam) * Point3::from(w);
            if c.z <= 0.2 {
                return None;
            }
            let (u, v) = (self.f * c.x / c.z + self.cx, self.f * c.y / c.z + self.cy);
            if !(0.0..640.0).contains(&u) || !(0.0..480.0).contains(&v) {
                return None;
            }
            // A right-camera yaw's offset: delta at the centre, growing as 1 + x^2.
            let x = (u - self.cx) / self.f;
            let d = self.f * self.b / c.z + self.delta * offset_weight(x);
            Some(StereoMatch {
                left: [u as f32, v as f32],
                right: [(u - d) as f32, v as f32],
                disparity: d as f32,
                ncc: 1.0,
                support: 3,
                neighbours: 3,
                mean_gradient: 0.1,
            })
        }
    }

    /// A floor of scattered points, a box face 0.5 m tall at x = 6, and a few far wall points.
    fn scene() -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        let mut s = Draw(12345);
        for _ in 0..200 {
            let x = 1.5 + (s.below(1000) as f64) * 0.012;
            let y = (s.below(1000) as f64 - 500.0) * 0.008;
            pts.push([x, y, 0.0]);
        }
        for i in 0..8 {
            for k in 1..6 {
                pts.push([6.0, -0.4 + 0.1 * i as f64, 0.1 * k as f64]);
            }
        }
        pts
    }

    fn frame(rig: &Rig, x_cam: f64, pts: &[[f64; 3]]) -> (Vec<StereoMatch>, Vec<usize>) {
        let mut m = Vec::new();
        let mut idx = Vec::new();
        for (i, p) in pts.iter().enumerate() {
            if let Some(s) = rig.see(x_cam, *p) {
                m.push(s);
                idx.push(i);
            }
        }
        (m, idx)
    }

    fn rays() -> Rays {
        Rays {
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
        }
    }

    #[test]
    fn the_floor_is_the_plane_and_the_box_stands_above_it_whatever_the_calibration() {
        let pts = scene();
        let params = ObservablesParams::default();
        for (f, b, delta, cy) in [
            (500.0, 0.3, 0.0, 239.5),
            (550.0, 0.3, 0.0, 239.5),
            (500.0, 0.33, 0.0, 239.5),
            (500.0, 0.3, 0.0, 249.5),
        ] {
            let rig = Rig {
                f,
                b,
                delta,
                cy,
                ..Rig::nominal()
            };
            let (m, idx) = frame(&rig, 0.0, &pts);
            let uvd: Vec<[f64; 3]> = m
                .iter()
                .map(|s| [s.left[0] as f64, s.left[1] as f64, s.disparity as f64])
                .collect();
            let floor = fit_floor(&uvd, None, &params, 1).expect("a floor");
            assert!(floor.inliers >= 150, "{floor:?}");
            assert!(floor.rms < 1e-4, "{floor:?}");
            // Exact: (d - d_floor) / (d - delta) = H / h for every point.
            for (s, &i) in m.iter().zip(&idx) {
                let (u, v) = (s.left[0] as f64, s.left[1] as f64);
                let ratio = (s.disparity as f64 - floor.at(u, v)) / (s.disparity as f64 - delta);
                assert!(
                    (ratio * rig.h - pts[i][2]).abs() < 1e-3,
                    "f {f} b {b} delta {delta}: point {:?} height {}",
                    pts[i],
                    ratio * rig.h
                );
            }
        }
    }

    #[test]
    fn ransac_finds_the_floor_among_outliers_and_repeats() {
        let pts = scene();
        let rig = Rig::nominal();
        let (m, _) = frame(&rig, 0.0, &pts);
        let mut uvd: Vec<[f64; 3]> = m
            .iter()
            .map(|s| [s.left[0] as f64, s.left[1] as f64, s.disparity as f64])
            .collect();
        // 40 % gross outliers.
        let mut s = Draw(99);
        for _ in 0..100 {
            uvd.push([
                s.below(640) as f64,
                s.below(480) as f64,
                s.below(100) as f64,
            ]);
        }
        let p = ObservablesParams::default();
        let a = fit_floor(&uvd, None, &p, 7).expect("floor");
        let b = fit_floor(&uvd, None, &p, 7).expect("floor");
        assert_eq!(a, b);
        // True plane: d = (B / h) (n . r) f... check against the clean fit.
        let clean: Vec<[f64; 3]> = uvd[..m.len()].to_vec();
        let c = fit_floor(&clean, None, &p, 1).expect("floor");
        for (u, v) in [(100.0, 300.0), (320.0, 400.0), (600.0, 470.0)] {
            assert!((a.at(u, v) - c.at(u, v)).abs() < 0.2, "{a:?} {c:?}");
        }
    }

    /// Drive the rig forward at 0.1 m a frame past the scene; the box is placed by τ · v.
    fn drive(rig: &Rig, frames: usize) -> (Observables, Vec<ObservablesFrame>) {
        let pts = scene();
        let mut obs = Observables::new(ObservablesParams::default(), rays()).expect("params");
        let mut out = Vec::new();
        let mut last: Option<(Vec<StereoMatch>, Vec<usize>)> = None;
        for k in 0..frames {
            let x = 0.1 * k as f64;
            let (m, idx) = frame(rig, x, &pts);
            // The flow: each last-frame corner to where the same world point is now.
            let flow: Option<Vec<CornerFlow>> = last.as_ref().map(|(lm, lidx)| {
                lm.iter()
                    .zip(lidx)
                    .filter_map(|(s, i)| {
                        let j = idx.iter().position(|q| q == i)?;
                        Some(CornerFlow {
                            x: s.left[0],
                            y: s.left[1],
                            u: m[j].left[0] - s.left[0],
                            v: m[j].left[1] - s.left[1],
                        })
                    })
                    .collect()
            });
            let corners: Vec<[f32; 2]> = m.iter().map(|s| s.left).collect();
            out.push(obs.step(&corners, &m, flow.as_deref(), &rig.world_from_left(x)));
            last = Some((m, idx));
        }
        (obs, out)
    }

    #[test]
    fn the_box_is_placed_by_tau_v_without_focal_or_baseline() {
        for (f, b) in [(500.0, 0.3), (550.0, 0.3), (500.0, 0.33), (450.0, 0.27)] {
            let rig = Rig {
                f,
                b,
                ..Rig::nominal()
            };
            let (_, frames) = drive(&rig, 12);
            let last = frames.last().expect("frames");
            let boxes: Vec<&ObservedPoint> = last
                .points
                .iter()
                .filter(|p| p.class == PointClass::Obstacle)
                .collect();
            assert!(boxes.len() >= 20, "{} obstacle points", boxes.len());
            for p in &boxes {
                let (w, _) = p.placed.expect("placed");
                // The face is at x = 6 (world); the bearing's focal error moves y a little.
                assert!((w[0] - 6.0).abs() < 0.02, "f {f} b {b}: x {}", w[0]);
                assert!(w[2] > 0.05 && w[2] < 0.55, "height {}", w[2]);
            }
            // The floor points are floor.
            let floor = last
                .points
                .iter()
                .filter(|p| p.class == PointClass::Floor)
                .count();
            assert!(floor > 100, "{floor}");
        }
    }

    #[test]
    fn the_disparity_at_infinity_is_found_from_motion() {
        for delta in [0.0, 4.4, -3.0] {
            let rig = Rig {
                delta,
                ..Rig::nominal()
            };
            let (obs, frames) = drive(&rig, 25);
            let est = obs.scale.delta.expect("an estimate");
            let k = obs.scale.scale.expect("a scale");
            assert!((k - 150.0).abs() < 1.5, "true scale 150, estimated {k}");
            assert!((est - delta).abs() <= 0.3, "true {delta}, estimated {est}");
            // With it, the box is placed where it is.
            let last = frames.last().expect("frames");
            let boxes: Vec<f64> = last
                .points
                .iter()
                .filter(|p| p.class == PointClass::Obstacle)
                .filter_map(|p| p.placed.map(|(w, _)| w[0]))
                .collect();
            assert!(boxes.len() >= 20, "{}", boxes.len());
            for x in boxes {
                assert!((x - 6.0).abs() < 0.08, "delta {delta}: x {x}");
            }
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = ObservablesParams {
            camera_height: -1.0,
            ..Default::default()
        };
        let e = Observables::new(
            p,
            Rays {
                fx: 1.0,
                fy: 1.0,
                cx: 0.0,
                cy: 0.0,
            },
        )
        .err()
        .expect("an error");
        assert!(e.to_string().contains("camera_height"), "{e}");
    }
}
