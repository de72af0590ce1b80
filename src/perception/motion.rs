//! What moves (seed §6 and §7's use of flow; Smith's SUSAN motion segmentation and Torr's robust
//! motion estimation, as the seed cites them, in their simplest form): a corner tracked from one
//! frame to the next whose measured flow disagrees with the flow its own depth and the camera's
//! motion predict for a static point, beyond what the depth's uncertainty allows, belongs to
//! something that moves by itself. Such corners are clustered in the world into objects, and
//! the objects are followed over frames, each by a constant-velocity Kalman filter on its
//! centroid, which gives its velocity and where it will be.
//!
//! Everything here is on plain image measurements and poses: the caller gives the tracked
//! corners (the optic flow's), the 3-D points of the earlier frame's corners (stereo's, in the
//! left optical frame) and the camera's motion between the frames (the localiser's).

use nalgebra::{Isometry3, Matrix2, Matrix4, Point3, Vector2, Vector3, Vector4};

use super::flow::CornerFlow;
use super::stereo::{Rectified, StereoPoint};

/// The motion segmentation's thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionParams {
    /// A corner's flow must miss its static prediction by more than this (pixels: tracking and
    /// pose error) plus what its depth's uncertainty allows, to count as moving.
    pub min_residual_px: f64,
    /// The depth's uncertainty allowed for, in its standard deviations.
    pub depth_sigmas: f64,
    /// Moving corners closer than this in the floor plane (metres) join one object.
    pub cluster_radius: f64,
    /// An object needs this many moving corners.
    pub min_points: usize,
    /// Points farther than this from the camera (metres) are not segmented: their depth is too
    /// uncertain for their parallax to tell.
    pub max_range: f64,
    /// Corners lower than this above the floor (metres, world z) are not segmented: where a
    /// box meets the floor its outline slides along the floor's texture as the camera moves
    /// (a T-junction, no fixed point), and nothing that moves in a factory is that low.
    pub min_height: f64,
    /// A corner that misses its prediction is tracked again from the predicted place; it is
    /// moving only where that track ends within this of the first (pixels). On repetitive
    /// structure a track from zero can settle a period off; started at the right place, a
    /// static corner stays there.
    pub agree_px: f64,
    /// Reweighted least-squares rounds that refine the localiser's camera motion between the
    /// frames on the corners (0: take the localiser's as it is).
    pub refine_iterations: usize,
    /// The Cauchy scale of that refinement's weights, pixels.
    pub robust_scale_px: f64,
    /// The spread of the localiser's motion between two frames, as the refinement's prior:
    /// translation (metres, 1 sigma per axis) ...
    pub prior_m: f64,
    /// ... and rotation (degrees, 1 sigma per axis).
    pub prior_deg: f64,
    /// The most the refinement may turn the localiser's motion (degrees) ... A larger
    /// correction is taken for a mover that fills the view, not for the localiser's error: at
    /// 1 degree and 5 cm, the trolley of `aisle_loop` was absorbed into the camera's motion on
    /// four frames in five it was in view.
    pub max_correction_deg: f64,
    /// ... and shift it (metres); beyond, the localiser's is kept.
    pub max_correction_m: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        MotionParams {
            min_residual_px: 3.0,
            depth_sigmas: 3.0,
            cluster_radius: 0.6,
            min_points: 6,
            max_range: 8.0,
            min_height: 0.08,
            agree_px: 1.0,
            refine_iterations: 5,
            robust_scale_px: 2.0,
            prior_m: 0.01,
            prior_deg: 0.2,
            max_correction_deg: 0.3,
            max_correction_m: 0.01,
        }
    }
}

/// Tracks corners of the earlier frame again, each from a guess of where it went (pixels in,
/// the tracked places out, None where lost): see [`segment`].
pub type Retrack<'a> = dyn FnMut(&[(f32, f32)], &[(f32, f32)]) -> Vec<Option<(f32, f32)>> + 'a;

/// A corner found moving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingCorner {
    /// Where it was in the earlier frame, pixels.
    pub from: [f32; 2],
    /// Where the flow took it in the later one, pixels.
    pub to: [f32; 2],
    /// Measured minus predicted position in the later frame, pixels.
    pub residual: [f64; 2],
    /// Its 3-D position at the earlier frame, world metres.
    pub world: [f64; 3],
    /// The 1-sigma spread of that position (its largest axis), metres.
    pub sigma: f64,
}

/// Moving corners gathered into one object, in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingObject {
    /// The mean floor position of its corners at the earlier frame, world metres.
    pub centroid: [f64; 2],
    /// The farthest of its corners from the centroid, in the floor plane, metres.
    pub radius: f64,
    /// Its corners (indices into the segmentation's `moving`).
    pub corners: Vec<usize>,
}

/// One frame's segmentation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Segmentation {
    /// Tracked corners with a depth, tested against their static prediction.
    pub tested: usize,
    /// Those that missed it, and were tracked again from the predicted place.
    pub retracked: usize,
    /// How far the refinement moved the localiser's camera motion: degrees, metres.
    pub correction: [f64; 2],
    /// Those found moving.
    pub moving: Vec<MovingCorner>,
    /// The moving corners gathered into objects (corners in no object are left out).
    pub objects: Vec<MovingObject>,
}

/// Test each tracked corner of `flow` that has a stereo point in `earlier` (the earlier frame's
/// matches: left-image position and point, left optical frame) against the flow a static point
/// would have under the camera motion `later_from_earlier`; cluster the moving ones in the world
/// (placed with `world_from_earlier`).
///
/// `retrack(from, guesses)` tracks corners of the earlier frame again, each from a guess of
/// where it went in the later one (the flow's tracker with an initial flow,
/// [`super::flow::EdgeFlow::track_from`]); it is asked only for the corners that missed their
/// prediction, from the predicted place, and a corner stays moving only where both tracks end
/// within `agree_px` of each other.
pub fn segment(
    flow: &[CornerFlow],
    earlier: &[([f32; 2], StereoPoint)],
    later_from_earlier: &Isometry3<f64>,
    world_from_earlier: &Isometry3<f64>,
    cam: &Rectified,
    params: &MotionParams,
    retrack: &mut Retrack<'_>,
) -> Segmentation {
    // The stereo points by their corner's position (the flow tracks the same corners).
    let mut by_pos: std::collections::HashMap<(u32, u32), &StereoPoint> =
        std::collections::HashMap::with_capacity(earlier.len());
    for (px, p) in earlier {
        by_pos.insert((px[0].to_bits(), px[1].to_bits()), p);
    }
    let project = |q: &Point3<f64>| -> Option<[f64; 2]> {
        (q.z > 0.05).then(|| [cam.fx * q.x / q.z + cam.cx, cam.fy * q.y / q.z + cam.cy])
    };
    let mut out = Segmentation::default();
    // The corners with a depth in range.
    let mut with_depth: Vec<(&CornerFlow, Point3<f64>, &StereoPoint)> = Vec::new();
    for c in flow {
        let Some(sp) = by_pos.get(&(c.x.to_bits(), c.y.to_bits())) else {
            continue;
        };
        let x0 = Point3::from(sp.p);
        if x0.z <= 0.0 || x0.coords.norm() > params.max_range {
            continue;
        }
        with_depth.push((c, x0, sp));
    }
    // The camera's motion as the static majority of the corners says it was, started from the
    // localiser's (Torr's robust motion estimation, in its simplest form).
    let observed: Vec<([f64; 2], Point3<f64>)> = with_depth
        .iter()
        .map(|(c, x0, _)| ([(c.x + c.u) as f64, (c.y + c.v) as f64], *x0))
        .collect();
    let motion = refine_motion(&observed, later_from_earlier, &project, params);
    out.correction = motion.correction;
    let later_from_earlier = &motion.later_from_earlier;
    let mut candidates = Vec::new();
    let mut guesses = Vec::new();
    for (c, x0, sp) in with_depth {
        let Some(pred) = project(&(later_from_earlier * x0)) else {
            continue;
        };
        // The depth's spread along the ray, projected: the prediction at Z +- k sigma.
        let sz = sp.cov[(2, 2)].max(0.0).sqrt() * params.depth_sigmas;
        let mut spread: f64 = 0.0;
        for f in [(x0.z - sz).max(0.05) / x0.z, (x0.z + sz) / x0.z] {
            if let Some(q) = project(&(later_from_earlier * Point3::from(x0.coords * f))) {
                spread = spread.max((q[0] - pred[0]).hypot(q[1] - pred[1]));
            }
        }
        out.tested += 1;
        let to = [c.x + c.u, c.y + c.v];
        let r = [to[0] as f64 - pred[0], to[1] as f64 - pred[1]];
        let w = world_from_earlier * x0;
        if w.z >= params.min_height && r[0].hypot(r[1]) > params.min_residual_px + spread {
            candidates.push(MovingCorner {
                from: [c.x, c.y],
                to,
                residual: r,
                world: [w.x, w.y, w.z],
                sigma: sp.cov.diagonal().max().max(0.0).sqrt(),
            });
            guesses.push((pred[0] as f32, pred[1] as f32));
        }
    }
    // Tracked again from where a static point would be: a corner the first track took a
    // period off on repetitive structure now ends at its prediction, and drops out.
    out.retracked = candidates.len();
    if !candidates.is_empty() {
        let from: Vec<(f32, f32)> = candidates.iter().map(|c| (c.from[0], c.from[1])).collect();
        let again = retrack(&from, &guesses);
        out.moving = candidates
            .into_iter()
            .zip(again)
            .filter(|(c, a)| {
                a.is_some_and(|a| {
                    ((a.0 - c.to[0]) as f64).hypot((a.1 - c.to[1]) as f64) <= params.agree_px
                })
            })
            .map(|(c, _)| c)
            .collect();
    }
    out.objects = cluster(&out.moving, params);
    out
}

impl Segmentation {
    /// Keep only the moving corners `keep` accepts, and cluster them again.
    pub fn retain_moving(&mut self, keep: impl Fn(&MovingCorner) -> bool, params: &MotionParams) {
        self.moving.retain(|c| keep(c));
        self.objects = cluster(&self.moving, params);
    }
}

/// The camera motion refined on the corners, and how far it moved from the localiser's.
struct Refined {
    later_from_earlier: Isometry3<f64>,
    correction: [f64; 2],
}

/// Refine the camera's motion between the frames on corners `(where it was tracked to, its
/// point at the earlier frame)`: iteratively reweighted least squares on the reprojection
/// residuals with Cauchy weights of scale `robust_scale_px`, started from the localiser's
/// motion. Started there, the static scene's corners have the small residuals and the weight,
/// and a mover's (tens of pixels) count for little. The localiser's motion is kept where
/// there are too few corners, or where the refinement would move it by more than its error
/// can be (`max_correction_deg`, `max_correction_m`).
fn refine_motion(
    observed: &[([f64; 2], Point3<f64>)],
    m0: &Isometry3<f64>,
    project: &dyn Fn(&Point3<f64>) -> Option<[f64; 2]>,
    params: &MotionParams,
) -> Refined {
    let keep = Refined {
        later_from_earlier: *m0,
        correction: [0.0, 0.0],
    };
    if params.refine_iterations == 0 || observed.len() < 12 {
        return keep;
    }
    let delta = |d: &nalgebra::Vector6<f64>| {
        Isometry3::new(
            Vector3::new(d[0], d[1], d[2]),
            Vector3::new(d[3], d[4], d[5]),
        )
    };
    let mut d = nalgebra::Vector6::zeros();
    let s2 = params.robust_scale_px * params.robust_scale_px;
    let h = 1e-6;
    for _ in 0..params.refine_iterations {
        let m = delta(&d) * m0;
        let mut a = nalgebra::Matrix6::<f64>::zeros();
        let mut b = nalgebra::Vector6::<f64>::zeros();
        for (to, x0) in observed {
            let q = m * x0;
            let Some(p) = project(&q) else { continue };
            let r = Vector2::new(to[0] - p[0], to[1] - p[1]);
            let w = 1.0 / (1.0 + r.norm_squared() / s2);
            // d p / d delta, numerically: delta applied on the later camera's side.
            let mut j = nalgebra::Matrix2x6::<f64>::zeros();
            let mut ok = true;
            for k in 0..6 {
                let mut e = nalgebra::Vector6::zeros();
                e[k] = h;
                match project(&(delta(&e) * q)) {
                    Some(pk) => {
                        j[(0, k)] = (pk[0] - p[0]) / h;
                        j[(1, k)] = (pk[1] - p[1]) / h;
                    }
                    None => ok = false,
                }
            }
            if !ok {
                continue;
            }
            a += j.transpose() * j * w;
            b += j.transpose() * r * w;
        }
        // The localiser's motion as a prior (residuals in pixels of 1 px noise): what the
        // corners do not pin down (the translation along a distant scene's axis) stays near it.
        for k in 0..3 {
            let (pt, pr) = (
                params.prior_m.powi(-2),
                params.prior_deg.to_radians().powi(-2),
            );
            a[(k, k)] += pt;
            a[(k + 3, k + 3)] += pr;
            b[k] -= pt * d[k];
            b[k + 3] -= pr * d[k + 3];
        }
        let Some(step) = a.try_inverse().map(|ai| ai * b) else {
            return keep;
        };
        d += step;
        if step.norm() < 1e-9 {
            break;
        }
    }
    let rot_deg = Vector3::new(d[3], d[4], d[5]).norm().to_degrees();
    let trans_m = Vector3::new(d[0], d[1], d[2]).norm();
    if rot_deg > params.max_correction_deg || trans_m > params.max_correction_m {
        return keep;
    }
    Refined {
        later_from_earlier: delta(&d) * m0,
        correction: [rot_deg, trans_m],
    }
}

/// Single-linkage clusters of the moving corners in the floor plane.
fn cluster(moving: &[MovingCorner], params: &MotionParams) -> Vec<MovingObject> {
    let n = moving.len();
    let mut label = vec![usize::MAX; n];
    let mut objects = Vec::new();
    let r2 = params.cluster_radius * params.cluster_radius;
    for seed in 0..n {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = objects.len();
        let mut members = vec![seed];
        label[seed] = id;
        let mut k = 0;
        while k < members.len() {
            let a = moving[members[k]].world;
            for (j, m) in moving.iter().enumerate() {
                if label[j] == usize::MAX
                    && (m.world[0] - a[0]).powi(2) + (m.world[1] - a[1]).powi(2) <= r2
                {
                    label[j] = id;
                    members.push(j);
                }
            }
            k += 1;
        }
        objects.push(members);
    }
    objects
        .into_iter()
        .filter(|m| m.len() >= params.min_points)
        .map(|corners| {
            let n = corners.len() as f64;
            let cx = corners.iter().map(|&i| moving[i].world[0]).sum::<f64>() / n;
            let cy = corners.iter().map(|&i| moving[i].world[1]).sum::<f64>() / n;
            let radius = corners
                .iter()
                .map(|&i| (moving[i].world[0] - cx).hypot(moving[i].world[1] - cy))
                .fold(0.0, f64::max);
            MovingObject {
                centroid: [cx, cy],
                radius,
                corners,
            }
        })
        .collect()
}

/// A moving object followed over frames: a constant-velocity Kalman filter on its centroid.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTrack {
    /// Its number, unique over the run.
    pub id: u32,
    /// State: x, y (m), vx, vy (m/s), world frame.
    pub x: Vector4<f64>,
    /// Its covariance.
    pub p: Matrix4<f64>,
    /// Its extent: the latest cluster's radius, metres.
    pub radius: f64,
    /// Frames it was seen on, and the time it was last seen (seconds).
    pub hits: u32,
    /// The time it was last seen, seconds.
    pub last_seen: f64,
    /// The time of its state, seconds.
    pub time: f64,
}

impl ObjectTrack {
    /// Where it will be `dt` seconds after its state's time.
    pub fn predict_at(&self, t: f64) -> [f64; 2] {
        let dt = t - self.time;
        [self.x[0] + self.x[2] * dt, self.x[1] + self.x[3] * dt]
    }

    /// Its velocity, m/s.
    pub fn velocity(&self) -> [f64; 2] {
        [self.x[2], self.x[3]]
    }
}

/// The object tracker's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// Acceleration noise of an object (m/s², 1 sigma): people and trolleys start and stop.
    pub accel_sigma: f64,
    /// A centroid's noise (m, 1 sigma): the corners seen change from frame to frame.
    pub centroid_sigma: f64,
    /// A cluster joins the nearest track predicted within this, metres.
    pub gate: f64,
    /// A track unseen this long is dropped, seconds.
    pub forget_s: f64,
    /// Frames a track needs before it is reported.
    pub confirm: u32,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            accel_sigma: 1.5,
            centroid_sigma: 0.15,
            gate: 1.0,
            forget_s: 1.0,
            confirm: 2,
        }
    }
}

/// The objects followed over frames.
#[derive(Debug, Clone, Default)]
pub struct ObjectTracker {
    /// Its settings.
    pub params: TrackerParams,
    tracks: Vec<ObjectTrack>,
    next_id: u32,
}

impl ObjectTracker {
    /// A tracker with these settings.
    pub fn new(params: TrackerParams) -> ObjectTracker {
        ObjectTracker {
            params,
            ..ObjectTracker::default()
        }
    }

    /// Fold in one frame's objects seen at `time`; returns the confirmed tracks.
    pub fn update(&mut self, time: f64, objects: &[MovingObject]) -> Vec<ObjectTrack> {
        let p = self.params;
        // Predict every track to now.
        for t in &mut self.tracks {
            let dt = (time - t.time).max(0.0);
            let f = Matrix4::new(
                1.0, 0.0, dt, 0.0, //
                0.0, 1.0, 0.0, dt, //
                0.0, 0.0, 1.0, 0.0, //
                0.0, 0.0, 0.0, 1.0,
            );
            let q = p.accel_sigma * p.accel_sigma;
            let (d2, d3, d4) = (dt * dt, dt * dt * dt / 2.0, dt * dt * dt * dt / 4.0);
            let qm = Matrix4::new(
                d4, 0.0, d3, 0.0, //
                0.0, d4, 0.0, d3, //
                d3, 0.0, d2, 0.0, //
                0.0, d3, 0.0, d2,
            ) * q;
            t.x = f * t.x;
            t.p = f * t.p * f.transpose() + qm;
            t.time = time;
        }
        // Nearest-first association within the gate.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            for (k, t) in self.tracks.iter().enumerate() {
                let d = (o.centroid[0] - t.x[0]).hypot(o.centroid[1] - t.x[1]);
                if d <= p.gate {
                    pairs.push((d, i, k));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut used_o = vec![false; objects.len()];
        let mut used_t = vec![false; self.tracks.len()];
        let r = Matrix2::identity() * p.centroid_sigma * p.centroid_sigma;
        for (_, i, k) in pairs {
            if used_o[i] || used_t[k] {
                continue;
            }
            used_o[i] = true;
            used_t[k] = true;
            let t = &mut self.tracks[k];
            let o = &objects[i];
            let h = nalgebra::Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
            let s = h * t.p * h.transpose() + r;
            let Some(si) = s.try_inverse() else {
                continue;
            };
            let k_gain = t.p * h.transpose() * si;
            let inn = Vector2::new(o.centroid[0] - t.x[0], o.centroid[1] - t.x[1]);
            t.x += k_gain * inn;
            t.p = (Matrix4::identity() - k_gain * h) * t.p;
            t.radius = o.radius;
            t.hits += 1;
            t.last_seen = time;
        }
        for (i, o) in objects.iter().enumerate() {
            if used_o[i] {
                continue;
            }
            let s2 = p.centroid_sigma * p.centroid_sigma;
            self.tracks.push(ObjectTrack {
                id: self.next_id,
                x: Vector4::new(o.centroid[0], o.centroid[1], 0.0, 0.0),
                p: Matrix4::from_diagonal(&Vector4::new(s2, s2, 1.0, 1.0)),
                radius: o.radius,
                hits: 1,
                last_seen: time,
                time,
            });
            self.next_id += 1;
        }
        self.tracks.retain(|t| time - t.last_seen <= p.forget_s);
        self.tracks
            .iter()
            .filter(|t| t.hits >= p.confirm)
            .cloned()
            .collect()
    }

    /// Forget every track (a lost pose).
    pub fn reset(&mut self) {
        self.tracks.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Translation3, UnitQuaternion, Vector3};

    fn cam() -> Rectified {
        Rectified {
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
            baseline: 0.12,
        }
    }

    fn project(c: &Rectified, p: &Point3<f64>) -> [f32; 2] {
        [
            (c.fx * p.x / p.z + c.cx) as f32,
            (c.fy * p.y / p.z + c.cy) as f32,
        ]
    }

    #[test]
    fn corners_on_a_mover_are_told_from_the_static_scene_and_tracked_with_its_velocity() {
        let c = cam();
        // The camera drives 0.1 m forward (+z) a frame and yaws 1 degree; a wall of static
        // points at 4-6 m, and a block of 9 points at 3 m that moves 0.12 m to the right (+x)
        // a frame (1.2 m/s at 10 Hz).
        let motion = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -0.1),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1f64.to_radians()),
        );
        let later_from_earlier = motion;
        let mut earlier = Vec::new();
        let mut flow = Vec::new();
        // Where each corner truly went (what a tracker started at the right place finds).
        let mut truth: Vec<([f32; 2], [f32; 2])> = Vec::new();
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 4e-3));
        // `alias`: the first track's error, pixels (a period off on a grating).
        let mut add = |p: Point3<f64>, shift: Vector3<f64>, alias: f32| {
            let a = project(&c, &p);
            let b = project(&c, &(later_from_earlier * (p + shift)));
            earlier.push((a, StereoPoint { p: p.coords, cov }));
            truth.push((a, b));
            flow.push(CornerFlow {
                x: a[0],
                y: a[1],
                u: b[0] - a[0] + alias,
                v: b[1] - a[1],
            });
        };
        for i in 0..10 {
            for j in 0..4 {
                add(
                    Point3::new(
                        -2.0 + 0.4 * i as f64,
                        -0.5 + 0.3 * j as f64,
                        4.0 + 0.2 * i as f64,
                    ),
                    Vector3::zeros(),
                    0.0,
                );
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                add(
                    Point3::new(0.3 + 0.1 * i as f64, -0.2 + 0.2 * j as f64, 3.0),
                    Vector3::new(0.12, 0.0, 0.0),
                    0.0,
                );
            }
        }
        // A patch of racking at 5 m whose first track settled 10 px off (a period of its
        // grating): static, and as many points as an object needs.
        for i in 0..3 {
            for j in 0..2 {
                add(
                    Point3::new(-1.5 + 0.1 * i as f64, 0.3 + 0.2 * j as f64, 5.0),
                    Vector3::zeros(),
                    10.0,
                );
            }
        }
        let mut retrack = |from: &[(f32, f32)], _guess: &[(f32, f32)]| {
            from.iter()
                .map(|f| {
                    truth
                        .iter()
                        .find(|(a, _)| a[0] == f.0 && a[1] == f.1)
                        .map(|(_, b)| (b[0], b[1]))
                })
                .collect::<Vec<_>>()
        };
        // The camera looks along the world's x with its x to the world's -y (optical frame).
        let world_from_cam = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_matrix(&Matrix3::new(
                0.0, 0.0, 1.0, //
                -1.0, 0.0, 0.0, //
                0.0, -1.0, 0.0,
            )),
        );
        let s = segment(
            &flow,
            &earlier,
            &later_from_earlier,
            &world_from_cam,
            &c,
            &MotionParams::default(),
            &mut retrack,
        );
        assert_eq!(s.tested, 55);
        assert_eq!(s.retracked, 15);
        assert_eq!(s.moving.len(), 9, "{:?}", s.moving);
        assert_eq!(s.objects.len(), 1);
        let o = &s.objects[0];
        // The block's centre: 3 m ahead (world x), 0.4 m to the right (world y -0.4).
        assert!((o.centroid[0] - 3.0).abs() < 0.01 && (o.centroid[1] + 0.4).abs() < 0.01);
        // Followed over frames: the block moves 0.12 m to the camera's right (world -y) a frame.
        let mut tracker = ObjectTracker::new(TrackerParams::default());
        let mut last = Vec::new();
        for k in 0..10 {
            let moved = MovingObject {
                centroid: [o.centroid[0], o.centroid[1] - 0.12 * k as f64],
                ..o.clone()
            };
            last = tracker.update(0.1 * k as f64, &[moved]);
        }
        assert_eq!(last.len(), 1);
        let v = last[0].velocity();
        assert!(v[0].abs() < 0.1 && (v[1] + 1.2).abs() < 0.1, "{v:?}");
        // Not seen for longer than forget_s: dropped.
        assert!(tracker.update(2.5, &[]).is_empty());
    }
}
