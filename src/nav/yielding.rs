//! Yielding to what moves: the moving objects perception follows (`perception::motion`: each a
//! position, a velocity and an extent in the world) are carried forward in time, and so is the
//! robot, along its path at its cruising speed. Where the two come within the robot's
//! circumscribed radius plus the object's extent plus a margin inside the horizon, the robot
//! slows so that it could stop short of that point, and waits there until the way has been
//! clear for a moment. An object slower than `min_speed` is left to the obstacle layer and the
//! planner, which go round it or wait for it as for anything standing.

use crate::math::Pose2;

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
}

impl Yielding {
    /// A yielding state with these settings.
    pub fn new(params: YieldParams) -> Yielding {
        Yielding {
            params,
            ..Yielding::default()
        }
    }

    /// The objects of a frame (after its latency): they replace the earlier ones.
    pub fn observe(&mut self, objects: Vec<MovingObstacle>) {
        self.objects = objects;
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
