//! Navigation on the factory model: the costmap (static layer from the model, obstacle layer for
//! perception), global planning, path following, and the mission state machine that re-plans
//! when the map or the robot's position calls for it and stops safely when no path exists.

pub mod costmap;
pub mod follow;
pub mod planner;
pub mod reflex;

use costmap::{Costmap, Inflation};
use follow::{Follower, FollowerParams};
use planner::{PlanError, Planner};
use reflex::{Reflex, Sighting};

use crate::math::Pose2;
use crate::robot::RobotModel;
use crate::world::{FactoryModel, Mission};

/// Where the mission stands.
#[derive(Debug, Clone, PartialEq)]
pub enum NavStatus {
    /// Waiting for the localiser to converge before moving.
    Localising,
    /// Following a path towards the current waypoint.
    Driving,
    /// Perceived obstacles cut every path: stopped, waiting for the view to change before giving
    /// up (since the given time, seconds).
    Blocked(f64),
    /// Within the goal tolerance, stopped.
    Reached,
    /// No path to the goal: stopped, with the reason.
    Unreachable(String),
}

impl NavStatus {
    /// Is this a status the navigator stays in (reached or unreachable)?
    pub fn is_final(&self) -> bool {
        matches!(self, NavStatus::Reached | NavStatus::Unreachable(_))
    }

    /// The status's short name for reports and recordings.
    pub fn name(&self) -> &'static str {
        match self {
            NavStatus::Localising => "localising",
            NavStatus::Driving => "driving",
            NavStatus::Blocked(_) => "blocked",
            NavStatus::Reached => "reached",
            NavStatus::Unreachable(_) => "unreachable",
        }
    }
}

/// An intermediate waypoint counts as passed within this distance, metres.
pub const WAYPOINT_RADIUS: f64 = 0.5;

/// How long the robot waits, stopped, when perceived obstacles block every path, before it reports
/// the goal unreachable: long enough for a few more stereo frames to confirm or clear them.
pub const BLOCKED_PATIENCE: f64 = 3.0;

/// Grid resolution of the costmap, metres.
pub const RESOLUTION: f64 = 0.05;

/// The navigator: the costmap, the planner over it and the path follower, driven through the
/// mission's waypoints.
pub struct Navigator {
    /// The costmap: factory model plus perceived obstacles.
    pub map: Costmap,
    planner: Planner,
    /// The path follower.
    pub follower: Follower,
    mission: Mission,
    waypoint: usize,
    /// The current path, world metres (empty when none).
    pub path: Vec<[f64; 2]>,
    planned_revision: u64,
    /// Where the navigator stands.
    pub status: NavStatus,
    /// Number of plans made (the first included).
    pub plans: u32,
    /// True for the tick on which a new path was made (for the recorder).
    pub replanned: bool,
    wheel_radius: f64,
    track: f64,
    max_wheel_speed: f64,
    /// The time-to-contact reflex: a speed cap that bypasses the map and the planner.
    pub reflex: Reflex,
    /// Distance driven along the heading (signed), from the pose estimate, metres.
    pub odometer: f64,
    /// Forward speed from the odometer, m/s.
    pub speed: f64,
    last_pose: Option<Pose2>,
    /// The footprint's front (metres ahead of the robot origin) and half width.
    front: f64,
    half_width: f64,
}

/// How far along the path the reflex's corridor reaches, metres.
const REFLEX_REACH: f64 = 6.0;

impl Navigator {
    /// A navigator for the factory map, the robot's footprint and limits, and the mission.
    pub fn new(model: &FactoryModel, robot: &RobotModel, mission: &Mission) -> Navigator {
        let inflation = Inflation {
            lethal_radius: robot.inscribed_radius() + 0.1,
            cost_radius: robot.circumscribed_radius() + 0.6,
            cost_scale: 30.0,
        };
        let mut map = Costmap::from_factory(model, RESOLUTION, inflation);
        map.obstacles.params = robot.perception.obstacles;
        Navigator {
            map,
            planner: Planner::default(),
            follower: Follower::new(FollowerParams::new(&robot.control)),
            mission: mission.clone(),
            waypoint: 0,
            path: Vec::new(),
            planned_revision: u64::MAX,
            status: NavStatus::Localising,
            plans: 0,
            replanned: false,
            wheel_radius: robot.wheel_radius(),
            track: robot.track(),
            max_wheel_speed: robot.drive.max_wheel_speed,
            reflex: Reflex::new(robot.reflex.clone(), robot.control.max_accel),
            odometer: 0.0,
            speed: 0.0,
            last_pose: None,
            front: robot.footprint().1,
            half_width: robot.footprint().2,
        }
    }

    /// Take sightings of the time-to-contact reflex (a frame's, once its latency has passed):
    /// those in the swept corridor of the path ahead (the footprint's half width plus the
    /// reflex's margin either side of it, up to the path's end), each placed at its distance
    /// along the path.
    pub fn observe_contact(&mut self, time: f64, sightings: &[Sighting]) {
        let Some(pose) = self.last_pose else {
            return;
        };
        let on_path: Vec<Sighting> = sightings
            .iter()
            .filter_map(|s| {
                let along = self.along_path(&pose, s.at)?;
                let ahead = (along - self.front).max(0.0);
                // Measured from where the robot is now (the surface is where it was seen).
                Some(Sighting {
                    ahead,
                    odometer: self.odometer,
                    tau_s: if s.moving {
                        s.tau_s
                    } else {
                        ahead / self.speed.max(1e-3)
                    },
                    ..*s
                })
            })
            .collect();
        self.reflex
            .observe(time, (self.odometer, self.speed, pose.yaw), &on_path);
    }

    /// The distance along the path ahead from the robot to the point nearest `p`, where `p` lies
    /// within the corridor's half width of it; None off the corridor or with no path.
    fn along_path(&self, pose: &Pose2, p: [f64; 2]) -> Option<f64> {
        let half = self.half_width + self.reflex.params.corridor_margin;
        let path = &self.path;
        let start = self.follower.closest().min(path.len().saturating_sub(1));
        let mut s = 0.0;
        let mut prev = [pose.x, pose.y];
        let mut best: Option<(f64, f64)> = None;
        for q in path.iter().skip(start) {
            // Each segment from the last point: its nearest point to p.
            let (dx, dy) = (q[0] - prev[0], q[1] - prev[1]);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 1e-12 {
                (((p[0] - prev[0]) * dx + (p[1] - prev[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (cx, cy) = (prev[0] + t * dx, prev[1] + t * dy);
            let d = (p[0] - cx).hypot(p[1] - cy);
            if d <= half && best.is_none_or(|b| d < b.0) {
                best = Some((d, s + t * len2.sqrt()));
            }
            s += len2.sqrt();
            prev = *q;
            if s > REFLEX_REACH {
                break;
            }
        }
        best.map(|b| b.1)
    }

    fn plan(&mut self, pose: &Pose2) -> Result<(), PlanError> {
        let mut path = Vec::new();
        let mut from = [pose.x, pose.y];
        for (k, wp) in self.mission.waypoints[self.waypoint..].iter().enumerate() {
            let last = self.waypoint + k + 1 == self.mission.waypoints.len();
            let tol = if last {
                self.mission.goal_tolerance
            } else {
                WAYPOINT_RADIUS
            };
            let seg = self.planner.plan(&self.map, from, *wp, tol)?;
            from = *seg.last().unwrap_or(wp);
            if !path.is_empty() {
                path.pop();
            }
            path.extend(seg);
        }
        self.path = path;
        self.planned_revision = self.map.revision();
        self.follower.reset_path();
        self.plans += 1;
        self.replanned = true;
        Ok(())
    }

    fn path_blocked(&self) -> bool {
        self.path
            .iter()
            .skip(1)
            .any(|p| self.map.cost_at(*p) == costmap::LETHAL)
    }

    /// One control tick: returns wheel speeds (left, right), rad/s.
    pub fn tick(&mut self, pose: &Pose2, localised: bool, time: f64, dt: f64) -> (f64, f64) {
        self.replanned = false;
        if let Some(last) = self.last_pose {
            let (c, s) = (last.yaw.cos(), last.yaw.sin());
            let ds = (pose.x - last.x) * c + (pose.y - last.y) * s;
            self.odometer += ds;
            self.speed = ds / dt.max(1e-6);
        }
        self.last_pose = Some(*pose);
        self.follower.speed_cap = self.reflex.cap(time, (self.odometer, self.speed, pose.yaw));
        let (v, w) = self.body_command(pose, localised, time, dt);
        let half = 0.5 * self.track;
        let mut wl = (v - w * half) / self.wheel_radius;
        let mut wr = (v + w * half) / self.wheel_radius;
        let m = wl.abs().max(wr.abs());
        if m > self.max_wheel_speed {
            wl *= self.max_wheel_speed / m;
            wr *= self.max_wheel_speed / m;
        }
        (wl, wr)
    }

    fn body_command(&mut self, pose: &Pose2, localised: bool, time: f64, dt: f64) -> (f64, f64) {
        if self.status.is_final() {
            return self.follower.stop(dt);
        }
        if !localised {
            self.status = NavStatus::Localising;
            return self.follower.stop(dt);
        }
        let blocked_since = match self.status {
            NavStatus::Blocked(t) => Some(t),
            _ => None,
        };
        if let Some(t) = blocked_since
            && self.map.revision() == self.planned_revision
        {
            // Nothing changed in the map since the failed plan: keep waiting, or give up.
            if time - t >= BLOCKED_PATIENCE {
                self.status = NavStatus::Unreachable(format!(
                    "perceived obstacles block every path to the goal (waited {BLOCKED_PATIENCE:.0} s)"
                ));
            }
            return self.follower.stop(dt);
        }
        if let Some(since) = self.reflex.holding_since()
            && time - since >= self.reflex.params.patience_s
        {
            self.status = NavStatus::Unreachable(format!(
                "the time-to-contact reflex held the robot for {:.0} s short of a surface ahead that the map does not show",
                self.reflex.params.patience_s
            ));
            return self.follower.stop(dt);
        }
        self.status = NavStatus::Driving;
        let last = self.mission.waypoints.len() - 1;
        if self.waypoint < last
            && pose.distance_to(self.mission.waypoints[self.waypoint]) < WAYPOINT_RADIUS
        {
            self.waypoint += 1;
            self.path.clear();
        }
        if self.waypoint == last
            && pose.distance_to(self.mission.goal()) <= self.mission.goal_tolerance
        {
            self.status = NavStatus::Reached;
            return self.follower.stop(dt);
        }
        let need_plan = self.path.is_empty()
            || (self.map.revision() != self.planned_revision && self.path_blocked())
            || self.follower.path_deviation(pose, &self.path) > 1.0;
        let need_plan = need_plan || blocked_since.is_some();
        if need_plan && let Err(e) = self.plan(pose) {
            self.path.clear();
            // Remember the map this plan failed on, so the wait above re-plans only on change.
            self.planned_revision = self.map.revision();
            if e == PlanError::NoPath && self.map.obstacles.count() > 0 {
                let since = blocked_since.unwrap_or(time);
                if time - since < BLOCKED_PATIENCE {
                    self.status = NavStatus::Blocked(since);
                    return self.follower.stop(dt);
                }
                self.status = NavStatus::Unreachable(format!(
                    "perceived obstacles block every path to the goal (waited {BLOCKED_PATIENCE:.0} s)"
                ));
                return self.follower.stop(dt);
            }
            self.status = NavStatus::Unreachable(match e {
                PlanError::StartOutside => "the robot is outside the map".into(),
                PlanError::GoalBlocked => "the goal lies inside an obstacle".into(),
                PlanError::NoPath => "no free path to the goal".into(),
            });
            return self.follower.stop(dt);
        }
        self.follower.command(pose, &self.path, &self.map, dt)
    }
}
