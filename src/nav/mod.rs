//! Navigation on the factory model: the costmap (static layer from the model, obstacle layer for
//! perception), global planning, path following, and the mission state machine that re-plans
//! when the map or the robot's position calls for it and stops safely when no path exists.

pub mod costmap;
pub mod follow;
pub mod grid;
pub mod lattice;
pub mod monitor;
pub mod planner;
pub mod reflex;
pub mod yielding;

use costmap::{Costmap, Inflation};
use follow::{Follower, FollowerParams};
use monitor::Monitor;
use planner::{FootprintModel, PlanError, Planner};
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
    /// Perceived obstacles cut every path (or stand on the goal): stopped, waiting for the view
    /// to change before recovering (since the given time, seconds).
    Blocked(f64),
    /// Blocked or stuck for longer than the patience: the given round of recovery (clear what
    /// has gone stale, back up over the ground just driven, turn to look, re-plan).
    Recovering(u32),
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
            NavStatus::Recovering(_) => "recovering",
            NavStatus::Reached => "reached",
            NavStatus::Unreachable(_) => "unreachable",
        }
    }
}

/// An intermediate waypoint counts as passed within this distance, metres.
pub const WAYPOINT_RADIUS: f64 = 0.5;

/// How the navigator waits and recovers: the robot file's `[recovery]` as written (every key
/// optional, these defaults for the missing ones; `Robot::load` checks their ranges). As Nav2's
/// default behaviour tree: wait, then rounds of clearing, backing up and turning, re-planning
/// after each, before giving up.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryParams {
    /// How long a blocked path (or an occupied goal) is waited for before recovering, seconds:
    /// long enough for a trolley that stops on the route, or a person, to move on.
    pub patience_s: f64,
    /// Recovery rounds before the goal is reported unreachable.
    pub retries: u32,
    /// Each round turns this far on the spot to look (the cameras look forward only), degrees.
    pub spin_deg: f64,
    /// ... after backing up this far, metres: at most the distance just driven straight, the
    /// only ground behind the robot it may assume free (it has no rear camera; something that
    /// came in behind since is not seen).
    pub backup_m: f64,
    /// Backing-up speed, m/s.
    pub backup_speed: f64,
    /// Clearing forgets the obstacle evidence of cells not hit for this long, seconds.
    pub stale_s: f64,
    /// Driving with a path but moving less than 0.1 m for this long (held by the collision
    /// monitor, say) also starts a recovery round, seconds.
    pub stuck_s: f64,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        RecoveryParams {
            patience_s: 10.0,
            retries: 2,
            spin_deg: 45.0,
            backup_m: 0.3,
            backup_speed: 0.1,
            stale_s: 2.0,
            stuck_s: 12.0,
        }
    }
}

/// One move of a recovery round.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Move {
    /// Reverse this far (metres).
    BackUp(f64),
    /// Turn on the spot this far (radians, signed: left positive).
    Spin(f64),
}

/// The recovery move under way: what is left of it and when it must be done by.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Underway {
    left: Move,
    deadline: f64,
}

impl Underway {
    /// +1 for a left turn, -1 for a right one (and for backing up, whose distance counts down).
    fn left_sign(&self) -> f64 {
        match self.left {
            Move::Spin(a) if a < 0.0 => -1.0,
            _ => 1.0,
        }
    }
}

/// Pulled aside out of the way of an object that comes head-on: where to, and until when.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Aside {
    /// The object's number.
    id: u32,
    /// Where the robot waits, world metres.
    target: [f64; 2],
    /// When it began, seconds.
    since: f64,
    /// When the object, carried on as last seen, will have passed the target, plus the
    /// yielding's hold, seconds.
    until: f64,
}

/// The pull-aside target counts as reached within this distance, metres.
const ASIDE_REACHED: f64 = 0.15;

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
    /// Per intermediate waypoint the path still goes through, from the current one: the index
    /// of its point in the path. Set with each path (`plan`, `adopt`); read only while there
    /// is a path.
    legs: Vec<usize>,
    /// Per path point: the footprint's clearance along the path when it was planned, capped at
    /// `planner::COMFORT` (metres).
    path_clearance: Vec<f64>,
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
    /// The collision monitor: the last gate before the wheels.
    pub monitor: Monitor,
    /// How it waits and recovers.
    pub recovery: RecoveryParams,
    /// Recovery rounds run since the last progress.
    pub round: u32,
    /// The recovery moves still to make, in order, and the one under way.
    moves: std::collections::VecDeque<Move>,
    underway: Option<Underway>,
    /// The heading change over the last tick, radians.
    yaw_step: f64,
    /// Where and when the robot last made 0.1 m of progress while driving.
    progress: Option<(f64, [f64; 2])>,
    /// Forward distance driven since the heading last changed by more than 10 degrees, metres,
    /// and that heading: the ground behind it may assume free.
    straight: (f64, f64),
    /// What happened that a log should say (recovery rounds, their moves), this tick.
    pub events: Vec<String>,
    /// Why the last wait began (for the message when it ends).
    blocked_why: String,
    /// Yielding to the moving objects perception follows.
    pub yielding: yielding::Yielding,
    /// The robot's circumscribed radius, metres.
    reach: f64,
    /// Pulled aside for a head-on object, if it is.
    aside: Option<Aside>,
}

/// The inflation cost beyond the lethal radius (the robot file's `[planner] cost_scale` and
/// `cost_margin`): a cell at distance d from the nearest occupied one weighs 1 + scale · f² a
/// metre, f falling from 1 at the lethal radius to 0 at the circumscribed radius plus `margin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InflationCost {
    /// The weight added at the lethal boundary.
    pub scale: f64,
    /// How far beyond the circumscribed radius the cost reaches, metres.
    pub margin: f64,
}

impl Default for InflationCost {
    fn default() -> InflationCost {
        InflationCost {
            scale: 15.0,
            margin: 0.6,
        }
    }
}

/// The costmap's inflation for the robot: lethal within 0.1 m of the inscribed radius (the
/// planner's footprint margin), costly out to the circumscribed radius plus the cost margin.
pub fn inflation(robot: &RobotModel) -> Inflation {
    Inflation {
        lethal_radius: robot.inscribed_radius() + 0.1,
        cost_radius: robot.circumscribed_radius() + robot.inflation_cost.margin,
        cost_scale: robot.inflation_cost.scale,
    }
}

/// How far along the path the reflex's corridor reaches, metres.
const REFLEX_REACH: f64 = 6.0;

impl Navigator {
    /// A navigator for the factory map, the robot's footprint and limits, and the mission.
    pub fn new(model: &FactoryModel, robot: &RobotModel, mission: &Mission) -> Navigator {
        let inflation = inflation(robot);
        let mut map = Costmap::from_factory(model, RESOLUTION, inflation);
        map.obstacles.params = robot.perception.obstacles;
        let planner = Planner::new(robot, &inflation, robot.planner);
        let mut follower = Follower::new(FollowerParams::new(&robot.control));
        if robot.planner == FootprintModel::Rectangle {
            let (foot, margin) = planner.footprint();
            follower.footprint = Some((foot.clone(), margin));
        }
        Navigator {
            map,
            planner,
            follower,
            mission: mission.clone(),
            waypoint: 0,
            path: Vec::new(),
            legs: Vec::new(),
            path_clearance: Vec::new(),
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
            monitor: Monitor::new(robot.safety.clone(), robot.footprint()),
            recovery: robot.recovery.clone(),
            round: 0,
            moves: Default::default(),
            underway: None,
            yaw_step: 0.0,
            progress: None,
            straight: (0.0, 0.0),
            events: Vec::new(),
            blocked_why: String::new(),
            yielding: yielding::Yielding::new(robot.yielding.clone()),
            reach: robot.circumscribed_radius(),
            aside: None,
        }
    }

    /// Replace the mission by one goal, from where the robot is: the waypoints and the path
    /// are dropped, a final status (reached, unreachable) and any recovery under way end, and
    /// the next tick plans to the new goal.
    pub fn set_goal(&mut self, goal: [f64; 2]) {
        self.mission.waypoints = vec![goal];
        self.waypoint = 0;
        self.path.clear();
        self.path_clearance.clear();
        self.planned_revision = u64::MAX;
        self.round = 0;
        self.moves.clear();
        self.underway = None;
        self.progress = None;
        self.aside = None;
        if self.status != NavStatus::Localising {
            self.status = NavStatus::Driving;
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
        let mut clear = Vec::new();
        let mut spins = Vec::new();
        let mut legs = Vec::new();
        let mut from = *pose;
        for (k, wp) in self.mission.waypoints[self.waypoint..].iter().enumerate() {
            let last = self.waypoint + k + 1 == self.mission.waypoints.len();
            let tol = if last {
                self.mission.goal_tolerance
            } else {
                WAYPOINT_RADIUS
            };
            let seg = self.planner.plan(&self.map, from, *wp, tol)?;
            from = seg.end;
            if !path.is_empty() {
                path.pop();
                clear.pop();
            }
            let offset = path.len();
            spins.extend(seg.spins.iter().map(|s| planner::Spin {
                index: s.index + offset,
                ..*s
            }));
            path.extend(seg.points);
            clear.extend(seg.clearance);
            if !last {
                legs.push(path.len() - 1);
            }
        }
        self.adopt(path, clear, spins);
        self.legs = legs;
        Ok(())
    }

    /// Follow a new path from here on.
    fn adopt(&mut self, path: Vec<[f64; 2]>, clearance: Vec<f64>, spins: Vec<planner::Spin>) {
        // A path to somewhere else (pulling aside) goes through no waypoint.
        self.legs.clear();
        self.path = path;
        self.path_clearance = clearance;
        self.planned_revision = self.map.revision();
        self.follower.reset_path(spins);
        self.plans += 1;
        self.replanned = true;
    }

    /// Pull aside out of the way of `o`, which comes head-on. Sideways is across the robot's
    /// heading (the object's direction is the tracker's least sure figure: a few degrees off
    /// moves its way by as much as the margin at the range it is found at): the robot goes to
    /// the side away from the object, as it is now and where it will be nearest, far enough
    /// that both are `o.need` from its centre, and ahead of where it stands by one and a half
    /// times the way sideways (a swerve the follower drives at speed: a place straight beside it
    /// took a stop and a turn on the spot, too slow), else once or twice that; to its right
    /// when the object comes straight at it, and to the other side where the first has no room.
    /// The first such place the planner reaches by a path no longer than twice the way there
    /// plus a metre, where the robot can turn on the spot keeping `planner::COMFORT` from what
    /// the map holds, becomes the path; with none, the path stays as it was.
    fn pull_aside(&mut self, pose: &Pose2, o: &yielding::Oncoming, time: f64) {
        let ob = &o.object;
        let speed = ob.speed().max(1e-6);
        let h = [pose.yaw.cos(), pose.yaw.sin()];
        let right = [h[1], -h[0]];
        let lateral = |q: [f64; 2]| (q[0] - pose.x) * right[0] + (q[1] - pose.y) * right[1];
        let now = ob.at(time);
        let nearest = ob.at(time + o.in_s);
        let (a, b) = (lateral(now), lateral(nearest));
        let to_right = a.max(b) + o.need;
        let to_left = a.min(b) - o.need;
        let sides = if a + b > 0.2 {
            [to_left, to_right]
        } else {
            [to_right, to_left]
        };
        for l in sides {
            for ahead in [1.5, 1.0, 2.0] {
                let fwd = ahead * l.abs();
                let t = [
                    pose.x + right[0] * l + h[0] * fwd,
                    pose.y + right[1] * l + h[1] * fwd,
                ];
                if self.map.cost_at(t) == costmap::LETHAL {
                    continue;
                }
                let Ok(plan) = self.planner.plan(&self.map, *pose, t, ASIDE_REACHED) else {
                    continue;
                };
                let direct = pose.distance_to(t);
                if planner::length(&plan.points) > 2.0 * direct + 1.0 {
                    continue;
                }
                // Where it waits it may turn on the spot to drive on, keeping the planner's
                // comfortable clearance (the planner itself allows its 0.1 m margin).
                let end = plan.points.last().copied().unwrap_or(t);
                if self.map.distance_at(end) < self.reach + planner::COMFORT {
                    continue;
                }
                self.adopt(plan.points, plan.clearance, plan.spins);
                let until = o.passed_at(end) + self.yielding.params.hold_s;
                self.aside = Some(Aside {
                    id: ob.id,
                    target: end,
                    since: time,
                    until,
                });
                self.events.push(format!(
                    "pulling aside for {} coming head-on at {:.1} m/s ({:.1} s away): {:.1} m to the {}, until it has passed (about {:.1} s)",
                    yielding::name(ob.id),
                    speed,
                    o.in_s,
                    l.abs(),
                    if l > 0.0 { "right" } else { "left" },
                    until - time
                ));
                return;
            }
        }
    }

    /// Has the map changed so that the path should be planned again: a point inside the
    /// inflation's lethal radius, or one where new evidence brings the footprint along the path
    /// nearer an obstacle than when it was planned, and nearer than `planner::COMFORT`? (One more
    /// cell of an obstacle seen beside the path re-plans it; the inflation cost then moves the
    /// path off where there is room, and where there is none the new plan's clearance is the
    /// mark.)
    fn path_blocked(&self) -> bool {
        let rectangle = self.planner.model() == FootprintModel::Rectangle;
        (1..self.path.len()).any(|k| {
            let p = self.path[k];
            if self.map.cost_at(p) == costmap::LETHAL {
                return true;
            }
            if !rectangle {
                return false;
            }
            let planned = self.path_clearance.get(k).copied().unwrap_or(0.0);
            let now = self.planner.clearance_at(&self.map, &self.path, k);
            now < planned - 0.5 * RESOLUTION
        })
    }

    /// The newest obstacle evidence for the collision monitor: a frame captured at `captured`
    /// (seconds), its obstacle points (world x, y; see [`Costmap::obstacle_points`]).
    pub fn observe_obstacles(&mut self, captured: f64, points: Vec<[f64; 2]>) {
        self.monitor.observe(captured, points);
    }

    /// The newest frame's stereo obstacle points (captured at `captured`; world x, y), to follow
    /// what comes at the robot along its heading (yielding's [`yielding::Approach`]).
    pub fn observe_ahead(&mut self, captured: f64, points: &[[f64; 2]]) {
        if let Some(pose) = self.last_pose {
            let half = self.half_width + self.yielding.params.margin;
            self.yielding.observe_ahead(captured, &pose, points, half);
        }
    }

    /// The moving objects of the newest frame (after its latency), for yielding.
    pub fn observe_movers(&mut self, objects: Vec<yielding::MovingObstacle>) {
        self.monitor.observe_objects(objects.clone());
        self.yielding.observe(objects);
    }

    /// One control tick: returns wheel speeds (left, right), rad/s.
    pub fn tick(&mut self, pose: &Pose2, localised: bool, time: f64, dt: f64) -> (f64, f64) {
        self.replanned = false;
        self.events.clear();
        if let Some(last) = self.last_pose {
            let (c, s) = (last.yaw.cos(), last.yaw.sin());
            let ds = (pose.x - last.x) * c + (pose.y - last.y) * s;
            self.odometer += ds;
            self.speed = ds / dt.max(1e-6);
            self.yaw_step = crate::math::wrap_angle(pose.yaw - last.yaw);
        }
        self.last_pose = Some(*pose);
        if crate::math::wrap_angle(pose.yaw - self.straight.1).abs() > 10f64.to_radians() {
            self.straight = (0.0, pose.yaw);
        } else if self.speed > 0.0 {
            self.straight.0 += self.speed * dt;
        }
        let reflex = self.reflex.cap(time, (self.odometer, self.speed, pose.yaw));
        // Head-on, pull aside where there is room; else yield to a moving object whose way
        // crosses the path ahead.
        let was_yielding = self.yielding.active;
        let driving = matches!(self.status, NavStatus::Driving) && !self.path.is_empty();
        if driving && self.yielding.params.enabled && self.yielding.params.pull_aside {
            let cruise = self.follower.params.limits.max_speed;
            let oncoming = self.yielding.oncoming(pose, self.reach, cruise, time);
            match (&mut self.aside, oncoming) {
                (None, Some(o)) => self.pull_aside(pose, &o, time),
                (Some(a), Some(o)) => {
                    // Seen again still coming: it passes when it passes.
                    a.until = a
                        .until
                        .max(o.passed_at(a.target) + self.yielding.params.hold_s);
                }
                _ => {}
            }
        }
        let yield_cap = if self.aside.is_some() {
            // Pulling aside is the yield: the monitor still gates it.
            self.yielding.conflict = None;
            self.yielding.active = true;
            self.yielding.ticks += 1;
            None
        } else if driving {
            let limits = &self.follower.params.limits;
            let (cruise, accel) = (limits.max_speed, limits.max_accel);
            let from = self.follower.closest();
            let cap = self
                .yielding
                .cap(pose, &self.path, from, cruise, self.reach, accel, time);
            match (was_yielding, self.yielding.conflict) {
                (false, Some(c)) => self.events.push(format!(
                    "yielding to moving object #{}: its way meets the path {:.1} m ahead in {:.1} s",
                    c.id, c.along, c.in_s
                )),
                (true, None) if cap.is_none() => {
                    self.events.push("the way is clear: driving on".into())
                }
                _ => {}
            }
            cap
        } else {
            self.yielding.conflict = None;
            self.yielding.active = false;
            None
        };
        self.follower.speed_cap = match (reflex, yield_cap) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let (v, w) = self.body_command(pose, localised, time, dt);
        // The collision monitor gates whatever the controller or a recovery move asks.
        let (v, w) = self.monitor.gate(pose, time, (v, w), self.follower.v, dt);
        self.follower.v = v;
        self.follower.w = w;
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

    /// Start the next recovery round at `time`, or give up with `why` when the rounds are
    /// spent. Returns the command of this tick.
    fn recover(&mut self, time: f64, dt: f64, why: &str) -> (f64, f64) {
        let r = self.recovery.clone();
        self.moves.clear();
        self.underway = None;
        self.progress = None;
        if self.round >= r.retries {
            self.status = NavStatus::Unreachable(format!(
                "{why} (waited {:.0} s, then {} recovery round{})",
                r.patience_s,
                self.round,
                if self.round == 1 { "" } else { "s" }
            ));
            return self.follower.stop(dt);
        }
        self.round += 1;
        let cleared = self.map.clear_stale(time, r.stale_s);
        let back = r.backup_m.min(self.straight.0);
        if back > 0.01 {
            self.moves.push_back(Move::BackUp(back));
        }
        if r.spin_deg > 0.0 {
            // Look to one side, then the other, then back to the heading it had.
            let a = r.spin_deg.to_radians();
            self.moves
                .extend([Move::Spin(a), Move::Spin(-2.0 * a), Move::Spin(a)]);
        }
        self.events.push(format!(
            "recovery round {} of {} ({why}): cleared {cleared} stale cell{}, backing up {back:.2} m, turning {:.0} deg either way to look",
            self.round,
            r.retries,
            if cleared == 1 { "" } else { "s" },
            r.spin_deg
        ));
        self.status = NavStatus::Recovering(self.round);
        self.path.clear();
        self.follower.stop(dt)
    }

    /// The current recovery move's command, or None when the moves are done. Each move has
    /// three times its nominal duration, plus 2 s, before it is given up (the collision
    /// monitor may hold it).
    fn recovery_move(&mut self, time: f64, dt: f64) -> Option<(f64, f64)> {
        let speed = self.recovery.backup_speed;
        let yaw_rate = self.follower.params.limits.max_yaw_rate.min(0.6);
        loop {
            let u = match self.underway {
                Some(u) => u,
                None => {
                    let m = self.moves.pop_front()?;
                    let nominal = match m {
                        Move::BackUp(d) => d / speed,
                        Move::Spin(a) => a.abs() / yaw_rate,
                    };
                    Underway {
                        left: m,
                        deadline: time + 3.0 * nominal + 2.0,
                    }
                }
            };
            // What is left after the last tick's motion.
            let left = match u.left {
                Move::BackUp(d) => Move::BackUp(d + self.speed.min(0.0) * dt),
                Move::Spin(a) => Move::Spin(a - self.yaw_step),
            };
            let done = match left {
                Move::BackUp(d) => d <= 0.0,
                Move::Spin(a) => a * u.left_sign() <= 0.02,
            };
            if done || time >= u.deadline {
                self.underway = None;
                continue;
            }
            self.underway = Some(Underway { left, ..u });
            return Some(match left {
                Move::BackUp(_) => self.follower.toward(-speed, 0.0, dt),
                // Slow into the end of the turn.
                Move::Spin(a) => {
                    let w = a.signum() * yaw_rate.min(1.5 * a.abs()).max(0.1);
                    self.follower.toward(0.0, w, dt)
                }
            });
        }
    }

    fn body_command(&mut self, pose: &Pose2, localised: bool, time: f64, dt: f64) -> (f64, f64) {
        if self.status.is_final() {
            return self.follower.stop(dt);
        }
        if !localised {
            self.status = NavStatus::Localising;
            self.moves.clear();
            self.progress = None;
            return self.follower.stop(dt);
        }
        let patience = self.recovery.patience_s;
        if matches!(self.status, NavStatus::Recovering(_)) {
            if let Some(cmd) = self.recovery_move(time, dt) {
                return cmd;
            }
            // The round's moves are done: re-plan on what the robot now sees.
            match self.plan(pose) {
                Ok(()) => {
                    self.events.push(format!(
                        "recovery round {}: a path again, driving on",
                        self.round
                    ));
                    self.status = NavStatus::Driving;
                }
                Err(e) => {
                    let why = self.plan_failure(&e);
                    return self.recover(time, dt, &why);
                }
            }
        }
        if let Some(a) = self.aside {
            if time >= a.until || time - a.since >= patience {
                self.aside = None;
                self.path.clear();
                // Its own message says so; the yielding starts afresh.
                self.yielding.active = false;
                self.events.push(format!(
                    "{} has passed{}: driving on",
                    yielding::name(a.id),
                    if time >= a.until {
                        ""
                    } else {
                        " (or stopped: waited out the patience)"
                    }
                ));
            } else {
                self.status = NavStatus::Driving;
                self.progress = None;
                if pose.distance_to(a.target) < ASIDE_REACHED {
                    return self.follower.stop(dt);
                }
                return self.follower.command(pose, &self.path, &self.map, dt);
            }
        }
        let blocked_since = match self.status {
            NavStatus::Blocked(t) => Some(t),
            _ => None,
        };
        if let Some(t) = blocked_since
            && self.map.revision() == self.planned_revision
        {
            // Nothing changed in the map since the failed plan: keep waiting, or recover.
            if time - t >= patience {
                return self.recover(time, dt, &self.blocked_why.clone());
            }
            self.progress = None;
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
        } else if self.waypoint < last
            && !self.path.is_empty()
            && self
                .legs
                .first()
                .is_some_and(|&i| self.follower.closest() >= i)
        {
            // The path has gone past the waypoint, the follower cutting its corner wider than
            // the radius: passed too, and the path goes on through the rest. (Left as it was,
            // the next plan, which new evidence may ask for at any time, would lead back to
            // it: in loading_bay, a turn round and 1.4 m back.)
            let wide = pose.distance_to(self.mission.waypoints[self.waypoint]);
            self.events.push(format!(
                "waypoint {} of {} passed {wide:.2} m wide of it (its radius is {WAYPOINT_RADIUS} m): the path goes on",
                self.waypoint + 1,
                self.mission.waypoints.len()
            ));
            self.waypoint += 1;
            self.legs.remove(0);
        }
        if self.waypoint == last
            && pose.distance_to(self.mission.goal()) <= self.mission.goal_tolerance
        {
            // Reached once at rest within the tolerance: a robot that came in at speed and
            // stops beyond it drives on from there.
            let (v, w) = self.follower.stop(dt);
            if v == 0.0 && w == 0.0 {
                self.status = NavStatus::Reached;
            }
            return (v, w);
        }
        // Progress: 0.1 m since the last mark; a robot held in place for stuck_s recovers.
        match self.progress {
            Some((_, at)) if pose.distance_to(at) < 0.1 => {}
            _ => {
                if self.progress.is_some() && self.round > 0 && self.straight.0 > 1.0 {
                    // A metre driven after a recovery: the rounds start again from none.
                    self.round = 0;
                }
                self.progress = Some((time, [pose.x, pose.y]));
            }
        }
        if self.reflex.holding_since().is_some() || self.yielding.active {
            // The reflex's hold has its own patience, and a robot waiting for a moving object
            // to pass is not stuck.
            self.progress = None;
        }
        if let Some((since, _)) = self.progress
            && time - since >= self.recovery.stuck_s
        {
            return self.recover(time, dt, "the robot made no progress");
        }
        let need_plan = self.path.is_empty()
            || (self.map.revision() != self.planned_revision && self.path_blocked())
            || self.follower.path_deviation(pose, &self.path) > 1.0;
        let need_plan = need_plan || blocked_since.is_some();
        if need_plan && let Err(e) = self.plan(pose) {
            self.path.clear();
            // Remember the map this plan failed on, so the wait above re-plans only on change.
            self.planned_revision = self.map.revision();
            let perceived = self.map.obstacles.count() > 0;
            let waitable = match e {
                PlanError::NoPath => perceived,
                // Something the map does not know stands on the goal: wait for it to leave.
                PlanError::GoalBlocked => perceived && !self.map.static_lethal(self.mission.goal()),
                PlanError::StartOutside => false,
            };
            if waitable {
                let since = blocked_since.unwrap_or(time);
                self.blocked_why = self.plan_failure(&e);
                if time - since < patience {
                    self.status = NavStatus::Blocked(since);
                    self.progress = None;
                    return self.follower.stop(dt);
                }
                return self.recover(time, dt, &self.blocked_why.clone());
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

    /// Why a plan failed, for the messages.
    fn plan_failure(&self, e: &PlanError) -> String {
        match e {
            PlanError::GoalBlocked => "something the map does not show stands on the goal".into(),
            PlanError::NoPath => "perceived obstacles block every path to the goal".into(),
            PlanError::StartOutside => "the robot is outside the map".into(),
        }
    }
}
