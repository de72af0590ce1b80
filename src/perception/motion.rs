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

use nalgebra::{Isometry3, Matrix2, Matrix4, Point3, Vector2, Vector4};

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
}

impl Default for MotionParams {
    fn default() -> Self {
        MotionParams {
            min_residual_px: 3.0,
            depth_sigmas: 3.0,
            cluster_radius: 0.6,
            min_points: 6,
            max_range: 8.0,
        }
    }
}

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
    /// Those found moving.
    pub moving: Vec<MovingCorner>,
    /// The moving corners gathered into objects (corners in no object are left out).
    pub objects: Vec<MovingObject>,
}

/// Test each tracked corner of `flow` that has a stereo point in `earlier` (the earlier frame's
/// matches: left-image position and point, left optical frame) against the flow a static point
/// would have under the camera motion `later_from_earlier`; cluster the moving ones in the world
/// (placed with `world_from_earlier`).
pub fn segment(
    flow: &[CornerFlow],
    earlier: &[([f32; 2], StereoPoint)],
    later_from_earlier: &Isometry3<f64>,
    world_from_earlier: &Isometry3<f64>,
    cam: &Rectified,
    params: &MotionParams,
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
    for c in flow {
        let Some(sp) = by_pos.get(&(c.x.to_bits(), c.y.to_bits())) else {
            continue;
        };
        let x0 = Point3::from(sp.p);
        if x0.z <= 0.0 || x0.coords.norm() > params.max_range {
            continue;
        }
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
        if r[0].hypot(r[1]) > params.min_residual_px + spread {
            let w = world_from_earlier * x0;
            out.moving.push(MovingCorner {
                from: [c.x, c.y],
                to,
                residual: r,
                world: [w.x, w.y, w.z],
            });
        }
    }
    out.objects = cluster(&out.moving, params);
    out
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
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 4e-3));
        let mut add = |p: Point3<f64>, shift: Vector3<f64>| {
            let a = project(&c, &p);
            let b = project(&c, &(later_from_earlier * (p + shift)));
            earlier.push((a, StereoPoint { p: p.coords, cov }));
            flow.push(CornerFlow {
                x: a[0],
                y: a[1],
                u: b[0] - a[0],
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
                );
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                add(
                    Point3::new(0.3 + 0.1 * i as f64, -0.2 + 0.2 * j as f64, 3.0),
                    Vector3::new(0.12, 0.0, 0.0),
                );
            }
        }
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
        );
        assert_eq!(s.tested, 49);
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
