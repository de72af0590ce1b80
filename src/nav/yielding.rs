//! Yielding to what moves: the moving objects perception follows (`perception::motion`: each a
//! position, a velocity and an extent in the world) are carried forward in time, and so is the
//! robot, along its path at its cruising speed. Where the two come within the robot's
//! circumscribed radius plus the object's extent plus a margin inside the horizon, the robot
//! slows so that it could stop short of that point, and waits there until the way has been
//! clear for a moment. An object slower than `min_speed` is left to the obstacle layer and the
//! planner, which go round it or wait for it as for anything standing.
//!
//! Head-on, stopping does not keep the robot out of the way of something that does not stop:
//! [`Yielding::oncoming`] finds what comes at the robot so, and the navigator pulls aside out of
//! its way and waits there (`Navigator::pull_aside`). What comes head-on is found by
//! [`Approach`], from the stereo obstacle points advancing along the robot's heading, which show
//! it from stereo's range; the motion segmentation finds it only a few metres off.

use crate::math::{Pose2, median};

/// How the navigator yields to moving objects: the robot file's `[yielding]` (every key
/// optional, these defaults for the missing ones; `Robot::load` checks their ranges).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct YieldParams {
    /// Act on the moving objects: yield to them, and keep their points out of the static
    /// obstacle layer (where they would leave a trail). On by default; off, they are followed
    /// and scored only, and the robot reacts to a mover only where it is seen.
    pub enabled: bool,
    /// Objects slower than this are left to the obstacle layer, m/s.
    pub min_speed: f64,
    /// How far ahead the crossing is looked for, seconds.
    pub horizon_s: f64,
    /// Kept between the robot's circumscribed circle and an object's extent, metres.
    pub margin: f64,
    /// The least extent (radius) an object is taken to have: its visible corners span less
    /// than it does, metres.
    pub min_radius: f64,
    /// Braking the yield plans with, m/s² (at most `[control] max_accel` is used).
    pub decel: f64,
    /// After a conflict, the way must have been clear this long before the robot goes on, s.
    pub hold_s: f64,
    /// An object not seen for this long is forgotten, seconds.
    pub max_age_s: f64,
    /// Points within an object's extent plus this are kept out of the static layer, metres.
    pub exclude_margin: f64,
    /// Head-on, where stopping does not keep the robot out of an object's way, pull aside out
    /// of it where the map has room (and wait there for it to pass); false: stop and wait.
    pub pull_aside: bool,
    /// An object counts as head-on when it comes within this angle of straight against the
    /// robot's heading, degrees.
    pub head_on_deg: f64,
}

impl Default for YieldParams {
    fn default() -> Self {
        YieldParams {
            enabled: true,
            min_speed: 0.25,
            horizon_s: 3.0,
            margin: 0.3,
            min_radius: 0.35,
            decel: 0.6,
            hold_s: 0.5,
            max_age_s: 0.5,
            exclude_margin: 0.3,
            pull_aside: true,
            head_on_deg: 45.0,
        }
    }
}

/// A moving object as the navigator knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingObstacle {
    /// Its number (the tracker's).
    pub id: u32,
    /// Where it was at `time`, world metres.
    pub position: [f64; 2],
    /// Its velocity, m/s.
    pub velocity: [f64; 2],
    /// Its extent, metres.
    pub radius: f64,
    /// The time of `position`: the capture of the frame it was last seen on, seconds.
    pub time: f64,
}

impl MovingObstacle {
    /// Where it will be at `t`.
    pub fn at(&self, t: f64) -> [f64; 2] {
        let dt = t - self.time;
        [
            self.position[0] + self.velocity[0] * dt,
            self.position[1] + self.velocity[1] * dt,
        ]
    }

    /// Its speed, m/s.
    pub fn speed(&self) -> f64 {
        self.velocity[0].hypot(self.velocity[1])
    }
}

/// The first predicted conflict: when, and how far along the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict {
    /// The object's number.
    pub id: u32,
    /// Seconds from now, with the robot at its cruising speed.
    pub in_s: f64,
    /// Distance along the path to where the robot would be then, metres.
    pub along: f64,
}

/// An object that comes at the robot head-on: its way, carried on, passes within `need` of where
/// the robot stands, so that stopping does not keep clear of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oncoming {
    /// The object as last seen.
    pub object: MovingObstacle,
    /// The distance its way must keep from the robot's centre: the robot's circumscribed
    /// radius, the object's extent and the margin, metres.
    pub need: f64,
    /// Seconds from now until it would be nearest the robot standing where it is.
    pub in_s: f64,
    /// How near its way passes the robot's centre (signed: positive with the robot on the
    /// left of its way), metres.
    pub offset: f64,
}

impl Oncoming {
    /// When the object, carried on at its velocity, has passed the robot at `p` by `need`
    /// (its extent included), seconds.
    pub fn passed_at(&self, p: [f64; 2]) -> f64 {
        let o = &self.object;
        let speed = o.speed().max(1e-6);
        let u = [o.velocity[0] / speed, o.velocity[1] / speed];
        let ahead = (p[0] - o.position[0]) * u[0] + (p[1] - o.position[1]) * u[1];
        o.time + (ahead + self.need) / speed
    }
}

/// What comes at the robot along its heading, from the obstacle evidence alone: each frame's
/// nearest cluster of points (those the factory map does not explain) in the corridor ahead,
/// its place along the heading followed over the last second by a robust straight-line fit.
/// The motion segmentation finds a mover by its flow, which, head-on, differs from a static
/// surface's by a fraction of a pixel until a few metres off; its stereo points advance
/// through the world frame at the mover's speed from as far as stereo reaches (8 m).
#[derive(Debug, Clone, Default)]
pub struct Approach {
    /// (capture time, the cluster's place along the heading, its least and greatest place
    /// across it; world metres along and to the right of `yaw`), oldest first. (Across, its
    /// points gather on an object's edges: the extent is steadier than their median.)
    samples: std::collections::VecDeque<(f64, f64, f64, f64)>,
    /// The heading the samples are measured along, radians.
    yaw: f64,
}

/// The approach looks this far ahead, metres (stereo's reach).
const APPROACH_RANGE: f64 = 9.0;
/// ... takes a frame's points within this of its nearest as one cluster, metres along ...
const APPROACH_DEPTH: f64 = 0.5;
/// ... with those beside the corridor, up to this far out, that join it with no gap wider than
/// this (metres), ...
const APPROACH_BESIDE: f64 = 1.2;
const APPROACH_GAP: f64 = 0.4;
/// ... of at least this many points in the corridor ...
const APPROACH_POINTS: usize = 3;
/// ... fits the last this long, seconds ...
const APPROACH_WINDOW: f64 = 1.2;
/// ... to at least this many samples spanning at least this long ...
const APPROACH_SAMPLES: usize = 6;
const APPROACH_SPAN: f64 = 0.6;
/// ... with this share of them within this of the line (metres), ...
const APPROACH_INLIERS: f64 = 0.8;
const APPROACH_RESIDUAL: f64 = 0.3;
/// ... and believes no approach faster than this, m/s ...
const APPROACH_TOP_SPEED: f64 = 2.5;
/// ... and keeps its samples while the heading stays within this of theirs, radians.
const APPROACH_TURN: f64 = 0.35;

impl Approach {
    /// A frame's evidence: `points` (world metres) taken at `time`, the robot at `pose`, the
    /// corridor `half` wide either side of its heading.
    pub fn observe(&mut self, time: f64, pose: &Pose2, points: &[[f64; 2]], half: f64) {
        if crate::math::wrap_angle(pose.yaw - self.yaw).abs() > APPROACH_TURN {
            self.samples.clear();
        }
        if self.samples.is_empty() {
            self.yaw = pose.yaw;
        }
        while self
            .samples
            .front()
            .is_some_and(|s| time - s.0 > APPROACH_WINDOW)
        {
            self.samples.pop_front();
        }
        let (h, r) = axes(self.yaw);
        let mut ahead: Vec<(f64, f64, f64)> = points
            .iter()
            .filter_map(|q| {
                let d = [q[0] - pose.x, q[1] - pose.y];
                let (x, y) = (d[0] * h[0] + d[1] * h[1], d[0] * r[0] + d[1] * r[1]);
                (x > 0.0 && x < APPROACH_RANGE && y.abs() < half + APPROACH_BESIDE)
                    .then(|| (q[0] * h[0] + q[1] * h[1], q[0] * r[0] + q[1] * r[1], y))
            })
            .collect();
        ahead.sort_by(|a, b| a.0.total_cmp(&b.0));
        let Some(near) = ahead.iter().find(|a| a.2.abs() < half).map(|a| a.0) else {
            return;
        };
        // Its place along: the corridor's points near the nearest. Its extent across: the
        // points joined to those by links shorter than the gap, in or beside the corridor
        // (one object's width where it reaches out of the corridor, however it is turned).
        let mut stack: Vec<usize> = (0..ahead.len())
            .filter(|&i| ahead[i].2.abs() < half && ahead[i].0 < near + APPROACH_DEPTH)
            .collect();
        if stack.len() < APPROACH_POINTS {
            return;
        }
        let mut along: Vec<f64> = stack.iter().map(|&i| ahead[i].0).collect();
        let mut joined = vec![false; ahead.len()];
        for &i in &stack {
            joined[i] = true;
        }
        while let Some(i) = stack.pop() {
            let a = ahead[i];
            // Sorted along: only the points within the gap along can join.
            let from = ahead.partition_point(|b| b.0 <= a.0 - APPROACH_GAP);
            for (j, b) in ahead.iter().enumerate().skip(from) {
                if b.0 >= a.0 + APPROACH_GAP {
                    break;
                }
                if !joined[j] && (b.0 - a.0).hypot(b.1 - a.1) < APPROACH_GAP {
                    joined[j] = true;
                    stack.push(j);
                }
            }
        }
        let (lo, hi) = (0..ahead.len())
            .filter(|&i| joined[i])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), i| {
                (l.min(ahead[i].1), h.max(ahead[i].1))
            });
        self.samples.push_back((time, median(&mut along), lo, hi));
    }

    /// What comes at the robot, as a moving object numbered `id`, if the last second's samples
    /// fit a straight approach faster than `min_speed` along the heading: the Theil-Sen slope
    /// (the median of the pairwise slopes), most of the samples near its line.
    pub fn object(&self, id: u32, min_speed: f64) -> Option<MovingObstacle> {
        let n = self.samples.len();
        let (first, last) = (self.samples.front()?, self.samples.back()?);
        if n < APPROACH_SAMPLES || last.0 - first.0 < APPROACH_SPAN {
            return None;
        }
        let mut slopes = Vec::with_capacity(n * (n - 1) / 2);
        for (i, a) in self.samples.iter().enumerate() {
            for b in self.samples.iter().skip(i + 1) {
                if b.0 - a.0 > 1e-6 {
                    slopes.push((b.1 - a.1) / (b.0 - a.0));
                }
            }
        }
        let v = median(&mut slopes);
        if !(-APPROACH_TOP_SPEED..=-min_speed).contains(&v) {
            return None;
        }
        let mut offsets: Vec<f64> = self.samples.iter().map(|s| s.1 - v * s.0).collect();
        let b = median(&mut offsets);
        let inliers: Vec<&(f64, f64, f64, f64)> = self
            .samples
            .iter()
            .filter(|s| (s.1 - (b + v * s.0)).abs() < APPROACH_RESIDUAL)
            .collect();
        if (inliers.len() as f64) < APPROACH_INLIERS * n as f64 {
            return None;
        }
        // Across: the centre of its extent, by the same slope.
        let mut slopes = Vec::with_capacity(inliers.len() * inliers.len() / 2);
        for (i, a) in inliers.iter().enumerate() {
            for b in inliers.iter().skip(i + 1) {
                if b.0 - a.0 > 1e-6 {
                    slopes.push((b.2 + b.3 - a.2 - a.3) / (2.0 * (b.0 - a.0)));
                }
            }
        }
        let w = median(&mut slopes);
        let mut centre: Vec<f64> = inliers
            .iter()
            .map(|s| 0.5 * (s.2 + s.3) - w * s.0)
            .collect();
        let mut half: Vec<f64> = inliers.iter().map(|s| 0.5 * (s.3 - s.2)).collect();
        let (along, across) = (b + v * last.0, median(&mut centre) + w * last.0);
        let (h, r) = axes(self.yaw);
        Some(MovingObstacle {
            id,
            position: [along * h[0] + across * r[0], along * h[1] + across * r[1]],
            velocity: [v * h[0] + w * r[0], v * h[1] + w * r[1]],
            radius: median(&mut half),
            time: last.0,
        })
    }
}

/// The unit vectors along a heading and to its right.
fn axes(yaw: f64) -> ([f64; 2], [f64; 2]) {
    let h = [yaw.cos(), yaw.sin()];
    (h, [h[1], -h[0]])
}

/// The number the approach's object goes by (the tracker's count up from 0).
pub const APPROACH_ID: u32 = u32::MAX;

/// A moving object's name in the log: the tracker's number, or the approach's.
pub fn name(id: u32) -> String {
    if id == APPROACH_ID {
        "what the obstacle points show".into()
    } else {
        format!("moving object #{id}")
    }
}

/// The yielding state: the objects, and the last conflict.
#[derive(Debug, Clone, Default)]
pub struct Yielding {
    /// Its settings.
    pub params: YieldParams,
    /// The moving objects, as last observed.
    pub objects: Vec<MovingObstacle>,
    /// The time of the last conflict found.
    last_conflict: Option<f64>,
    /// The conflict found on the last tick, if any.
    pub conflict: Option<Conflict>,
    /// Ticks on which the robot yielded, over the run.
    pub ticks: u64,
    /// Whether it yielded on the last tick.
    pub active: bool,
    /// What comes at the robot along its heading, from the obstacle evidence.
    pub approach: Approach,
}

impl Yielding {
    /// A yielding state with these settings.
    pub fn new(params: YieldParams) -> Yielding {
        Yielding {
            params,
            ..Yielding::default()
        }
    }

    /// A frame's obstacle evidence (world metres, taken at `time`) for the approach ahead.
    pub fn observe_ahead(&mut self, time: f64, pose: &Pose2, points: &[[f64; 2]], half: f64) {
        self.approach.observe(time, pose, points, half);
    }

    /// The objects of a frame (after its latency): they replace the earlier ones.
    pub fn observe(&mut self, objects: Vec<MovingObstacle>) {
        self.objects = objects;
    }

    /// What comes at the robot at `pose` head-on, at `time`, as the approach of the stereo
    /// obstacle points shows it (see [`Yielding::nearest_oncoming`]). The motion segmentation's
    /// objects are not taken: head-on it finds a mover late, and its first velocities are
    /// often tens of degrees off (a trolley crossing the route was taken for one coming
    /// head-on, and the robot pulled aside into a rack end), where a pull-aside is a manoeuvre
    /// the robot should make only for something surely coming at it.
    pub fn oncoming(&self, pose: &Pose2, reach: f64, cruise: f64, time: f64) -> Option<Oncoming> {
        let ahead = self.approach.object(APPROACH_ID, self.params.min_speed);
        self.nearest_oncoming(ahead.as_slice(), pose, reach, cruise, time)
    }

    /// The nearest of `objects` (by the time until it is nearest) that comes at the robot at
    /// `pose` head-on, at `time`: moving within `head_on_deg` of straight against the robot's
    /// heading, towards it, its way passing within the robot's circumscribed radius `reach` plus
    /// its extent plus the margin of where the robot stands, and as near as the horizon at the
    /// speed they close at, the object's and the robot's `cruise` (found as early as a conflict
    /// is).
    fn nearest_oncoming(
        &self,
        objects: &[MovingObstacle],
        pose: &Pose2,
        reach: f64,
        cruise: f64,
        time: f64,
    ) -> Option<Oncoming> {
        let p = &self.params;
        let h = [pose.yaw.cos(), pose.yaw.sin()];
        let against = p.head_on_deg.to_radians().cos();
        let mut best: Option<Oncoming> = None;
        for o in objects {
            let speed = o.speed();
            if time - o.time > p.max_age_s || speed < p.min_speed {
                continue;
            }
            let u = [o.velocity[0] / speed, o.velocity[1] / speed];
            if u[0] * h[0] + u[1] * h[1] > -against {
                continue;
            }
            let q = o.at(time);
            let r = [pose.x - q[0], pose.y - q[1]];
            // Seconds until it is nearest a robot that stands; it must still be coming.
            let along = r[0] * u[0] + r[1] * u[1];
            let t = along / speed;
            if t <= 0.0 || along > p.horizon_s * (speed + cruise.max(0.0)) {
                continue;
            }
            let offset = u[0] * r[1] - u[1] * r[0];
            let need = reach + o.radius.max(p.min_radius) + p.margin;
            if offset.abs() >= need || best.is_some_and(|b| b.in_s <= t) {
                continue;
            }
            best = Some(Oncoming {
                object: *o,
                need,
                in_s: t,
                offset,
            });
        }
        best
    }

    /// The first conflict within the horizon of the robot at `pose`, driving `path` from its
    /// point `from` on at `cruise` m/s, with the moving objects, at `time`; `reach` is the
    /// robot's circumscribed radius.
    pub fn conflict(
        &self,
        pose: &Pose2,
        path: &[[f64; 2]],
        from: usize,
        cruise: f64,
        reach: f64,
        time: f64,
    ) -> Option<Conflict> {
        let p = &self.params;
        let moving: Vec<&MovingObstacle> = self
            .objects
            .iter()
            .filter(|o| time - o.time <= p.max_age_s && o.speed() >= p.min_speed)
            .collect();
        if moving.is_empty() {
            return None;
        }
        // The robot's path from where it is, as a polyline.
        let mut line = vec![[pose.x, pose.y]];
        line.extend(path.iter().skip(from.min(path.len())));
        let step = 0.1;
        let mut t = 0.0;
        let mut seg = 0usize;
        let mut along_seg = 0.0;
        let mut along = 0.0;
        while t <= p.horizon_s + 1e-9 {
            // The robot's place at t.
            let at = if seg + 1 < line.len() {
                let (a, b) = (line[seg], line[seg + 1]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-9);
                let f = (along_seg / len).min(1.0);
                [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f]
            } else {
                *line.last().unwrap_or(&[pose.x, pose.y])
            };
            for o in &moving {
                let q = o.at(time + t);
                let need = reach + o.radius.max(p.min_radius) + p.margin;
                if (q[0] - at[0]).hypot(q[1] - at[1]) < need {
                    return Some(Conflict {
                        id: o.id,
                        in_s: t,
                        along,
                    });
                }
            }
            t += step;
            // Advance along the path by cruise * step.
            let mut d = cruise * step;
            along += d;
            while d > 0.0 && seg + 1 < line.len() {
                let (a, b) = (line[seg], line[seg + 1]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                if along_seg + d < len {
                    along_seg += d;
                    d = 0.0;
                } else {
                    d -= len - along_seg;
                    along_seg = 0.0;
                    seg += 1;
                }
            }
        }
        None
    }

    /// The speed cap the robot yields with this tick (None: no conflict, and the hold is
    /// over): it may go only as fast as lets it stop `margin` short of the conflict's point,
    /// braking at `decel`; once held, it waits `hold_s` of a clear way before it goes on.
    #[allow(clippy::too_many_arguments)]
    pub fn cap(
        &mut self,
        pose: &Pose2,
        path: &[[f64; 2]],
        from: usize,
        cruise: f64,
        reach: f64,
        max_accel: f64,
        time: f64,
    ) -> Option<f64> {
        if !self.params.enabled {
            return None;
        }
        self.conflict = self.conflict(pose, path, from, cruise, reach, time);
        let cap = match self.conflict {
            Some(c) => {
                self.last_conflict = Some(time);
                let a = self.params.decel.min(max_accel);
                let gap = (c.along - self.params.margin).max(0.0);
                Some((2.0 * a * gap).sqrt())
            }
            None => match self.last_conflict {
                Some(t) if time - t < self.params.hold_s => Some(0.0),
                _ => None,
            },
        };
        self.active = cap.is_some();
        if self.active {
            self.ticks += 1;
        }
        cap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight() -> Vec<[f64; 2]> {
        (0..=100).map(|i| [0.1 * i as f64, 0.0]).collect()
    }

    fn yielding() -> Yielding {
        Yielding::new(YieldParams {
            enabled: true,
            ..YieldParams::default()
        })
    }

    #[test]
    fn a_trolley_crossing_ahead_is_yielded_to_and_one_that_has_crossed_is_not() {
        let path = straight();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let mut y = yielding();
        // Crossing from the left 3 m ahead at 0.8 m/s, 1.6 m off the path: the robot at 1 m/s
        // would be there in 3 s, the trolley in 2 s.
        y.observe(vec![MovingObstacle {
            id: 1,
            position: [3.0, 1.6],
            velocity: [0.0, -0.8],
            radius: 0.4,
            time: 0.0,
        }]);
        let c = y
            .conflict(&pose, &path, 0, 1.0, 0.61, 0.0)
            .expect("a conflict");
        assert!(c.in_s > 0.5 && c.in_s < 2.5, "{c:?}");
        let cap = y.cap(&pose, &path, 0, 1.0, 0.61, 0.6, 0.0).expect("a cap");
        // Braking at 0.6 m/s² to stop 0.3 m short of where it would meet the trolley.
        assert!((cap - (2.0 * 0.6 * (c.along - 0.3)).sqrt()).abs() < 1e-9);
        // Once it has crossed (3 m to the right, going away) the way is clear, after the hold.
        y.observe(vec![MovingObstacle {
            id: 1,
            position: [3.0, -2.5],
            velocity: [0.0, -0.8],
            radius: 0.4,
            time: 0.3,
        }]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 0.3).is_none());
        assert_eq!(y.cap(&pose, &path, 0, 1.0, 0.61, 0.6, 0.3), Some(0.0));
        assert!(y.active);
        assert_eq!(y.cap(&pose, &path, 0, 1.0, 0.61, 0.6, 0.6), None);
        assert!(!y.active);
    }

    /// The front face of a block 0.8 m wide across the heading at `x`: points every 0.1 m
    /// (its edges, where stereo finds them, and a little between).
    fn face(x: f64, y: f64) -> Vec<[f64; 2]> {
        [-0.4, -0.35, -0.1, 0.2, 0.35, 0.4]
            .iter()
            .map(|d| [x, y + d])
            .collect()
    }

    #[test]
    fn what_comes_at_the_robot_is_found_from_points_that_advance_and_not_from_ones_that_stand() {
        // The robot drives at 1 m/s along x; a block comes at it at 0.8 m/s from 8 m.
        let mut a = Approach::default();
        for k in 0..12 {
            let t = 0.1 * k as f64;
            let pose = Pose2::new(t, 0.1, 0.0);
            a.observe(t, &pose, &face(8.0 - 0.8 * t, 0.0), 0.65);
            let found = a.object(APPROACH_ID, 0.25);
            // Six frames over 0.6 s at least.
            assert_eq!(found.is_some(), k >= 6, "frame {k}: {found:?}");
        }
        let o = a.object(APPROACH_ID, 0.25).expect("an approach");
        assert!(
            (o.velocity[0] + 0.8).abs() < 0.05 && o.velocity[1].abs() < 1e-9,
            "{o:?}"
        );
        assert!((o.position[0] - (8.0 - 0.8 * 1.1)).abs() < 0.05, "{o:?}");
        assert!(
            o.position[1].abs() < 1e-9 && (o.radius - 0.4).abs() < 1e-9,
            "{o:?}"
        );
        assert!((o.time - 1.1).abs() < 1e-9);
        // Turned away, it starts again.
        a.observe(1.2, &Pose2::new(1.2, 0.1, 0.5), &face(7.0, 0.0), 0.65);
        assert!(a.object(APPROACH_ID, 0.25).is_none());

        // A block that stands: nothing comes.
        let mut a = Approach::default();
        for k in 0..12 {
            let t = 0.1 * k as f64;
            a.observe(t, &Pose2::new(t, 0.0, 0.0), &face(8.0, 0.0), 0.65);
        }
        assert!(a.object(APPROACH_ID, 0.25).is_none());
        // One block, then a nearer one that came into the corridor: the nearest points jump,
        // they do not advance.
        let mut a = Approach::default();
        for k in 0..12 {
            let t = 0.1 * k as f64;
            let x = if k < 6 { 8.0 } else { 6.0 };
            a.observe(t, &Pose2::new(t, 0.0, 0.0), &face(x, 0.0), 0.65);
        }
        assert!(a.object(APPROACH_ID, 0.25).is_none());
        // A block beside the corridor, and points too few to be one, are not followed.
        let mut a = Approach::default();
        for k in 0..12 {
            let t = 0.1 * k as f64;
            let pose = Pose2::new(t, 0.0, 0.0);
            a.observe(t, &pose, &face(8.0 - 0.8 * t, 1.5), 0.65);
            a.observe(t, &pose, &face(8.0 - 0.8 * t, 0.0)[..2], 0.65);
        }
        assert!(a.object(APPROACH_ID, 0.25).is_none());
    }

    #[test]
    fn an_object_that_comes_head_on_is_oncoming_and_a_crossing_one_is_not() {
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let mut y = yielding();
        let o = |position, velocity| MovingObstacle {
            id: 3,
            position,
            velocity,
            radius: 0.4,
            time: 0.0,
        };
        // Head-on, 0.3 m to the left of the robot's line (the robot 0.3 m to the left of its
        // way, as it goes), 5 m off: found at the closing speed
        // (0.8 + 1.0 m/s, within the 3 s horizon), 6.25 s away for a robot that stands.
        let c = y
            .nearest_oncoming(&[o([5.0, 0.3], [-0.8, 0.0])], &pose, 0.61, 1.0, 0.0)
            .expect("oncoming");
        assert!(
            (c.in_s - 6.25).abs() < 1e-9 && (c.offset - 0.3).abs() < 1e-9,
            "{c:?}"
        );
        assert!((c.need - (0.61 + 0.4 + 0.3)).abs() < 1e-9);
        // It has passed, 1.31 m beyond the robot, after 5 + 1.31 m at 0.8 m/s.
        assert!((c.passed_at([0.0, 0.0]) - (5.0 + 1.31) / 0.8).abs() < 1e-9);
        // Beyond the horizon at the speed they close at: from 6 m, and for a robot that
        // does not drive, from 5 m.
        let far = [o([6.0, 0.3], [-0.8, 0.0])];
        assert!(y.nearest_oncoming(&far, &pose, 0.61, 1.0, 0.0).is_none());
        let near = [o([5.0, 0.3], [-0.8, 0.0])];
        assert!(y.nearest_oncoming(&near, &pose, 0.61, 0.0, 0.0).is_none());
        // Its way 1.5 m to the side, going away, crossing, or 60 degrees off head-on: not.
        for (p, v) in [
            ([6.0, 1.5], [-0.8, 0.0]),
            ([2.0, 0.0], [0.8, 0.0]),
            ([3.0, 1.6], [0.0, -0.8]),
            ([3.0, 2.0], [-0.4, -0.69]),
        ] {
            let not = [o(p, v)];
            assert!(
                y.nearest_oncoming(&not, &pose, 0.61, 1.0, 0.0).is_none(),
                "{p:?} {v:?}"
            );
        }
        // The motion segmentation's objects are not taken; the approach the stereo obstacle
        // points show is.
        y.observe(near.to_vec());
        assert!(y.oncoming(&pose, 0.61, 1.0, 0.0).is_none());
        for k in 0..8 {
            let t = 0.1 * k as f64;
            y.observe_ahead(t, &Pose2::new(t, 0.0, 0.0), &face(5.0 - 0.8 * t, 0.0), 0.65);
        }
        let at = Pose2::new(0.7, 0.0, 0.0);
        let c = y
            .oncoming(&at, 0.61, 1.0, 0.7)
            .expect("the approach is oncoming");
        assert_eq!(c.object.id, APPROACH_ID);
    }

    #[test]
    fn parallel_slow_stale_and_distant_objects_are_not_conflicts() {
        let path = straight();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let mut y = yielding();
        let o = |position, velocity, time| MovingObstacle {
            id: 2,
            position,
            velocity,
            radius: 0.4,
            time,
        };
        // Walking alongside in the next aisle, 2 m to the side.
        y.observe(vec![o([2.0, 2.0], [1.0, 0.0], 0.0)]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 0.0).is_none());
        // Standing on the path (slower than min_speed): the obstacle layer's business.
        y.observe(vec![o([2.0, 0.0], [0.1, 0.0], 0.0)]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 0.0).is_none());
        // Crossing, but last seen a second ago.
        y.observe(vec![o([3.0, 1.6], [0.0, -0.8], 0.0)]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 1.0).is_none());
        // Coming head-on from 12 m: beyond the 3 s horizon at 1 m/s each (6 m closing).
        y.observe(vec![o([12.5, 0.0], [-1.0, 0.0], 0.0)]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 0.0).is_none());
        // ... and from 6 m, within it.
        y.observe(vec![o([6.0, 0.0], [-1.0, 0.0], 0.0)]);
        assert!(y.conflict(&pose, &path, 0, 1.0, 0.61, 0.0).is_some());
        // Switched off, nothing is yielded to.
        y.params.enabled = false;
        assert_eq!(y.cap(&pose, &path, 0, 1.0, 0.61, 0.6, 0.0), None);
    }
}
