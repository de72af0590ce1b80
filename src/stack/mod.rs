//! The navigation stack's one entry point. It is built from what the robot may know (the factory
//! model, its own configuration and calibration, the mission and an operator's guess of where it
//! starts) and is fed [`Observation`]s, which hold measurements only. There is no path from truth
//! into here; `tests/truth_wall.rs` reads these sources to keep it so.
//!
//! One tick: the localiser takes the tick's odometry and bearings; a stereo pair, if one arrived,
//! goes through [`Vision`], whose evidence waits in a queue until the frame's processing latency
//! has passed and is then folded into the navigator's obstacle layer; the navigator plans and
//! follows. [`Stack::tick`] returns a [`TickReport`] with everything the loop, the recorder and
//! the scoring may want to know of the stack's state: nothing reads the stack's fields.

pub mod vision;
mod worker;

use std::collections::VecDeque;

use crate::localise::Ekf;
use crate::math::Pose2;
use crate::nav::costmap::Integration;
use crate::nav::reflex::ReflexState;
use crate::nav::{NavStatus, Navigator};
use crate::observation::Observation;
use crate::robot::RobotModel;
use crate::world::{FactoryModel, Mission};
pub use vision::{DroidFrame, Evidence, FrameMotion, StageTimes, Vision, VisionFrame};
use worker::VisionWorker;

/// Localised once the 1-sigma position uncertainty is below this (metres)...
const LOCALISED_POS_SIGMA: f64 = 0.01;
/// ... and the heading uncertainty below this (radians).
const LOCALISED_YAW_SIGMA: f64 = 0.2 * std::f64::consts::PI / 180.0;
/// ... both held for this long (seconds) before the robot moves: the first few bearings shrink the
/// covariance faster than the linearised filter converges from a rough start guess.
const LOCALISED_HOLD: f64 = 0.5;
/// Lost again if either grows past this many times the threshold.
const LOST_FACTOR: f64 = 8.0;

/// What the stack decided at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Wheel motor targets, rad/s.
    pub left: f64,
    /// Right wheel motor target, rad/s.
    pub right: f64,
}

/// Everything one tick of the stack produced: the command, and its own view of where it stands.
/// This is the stack's word, never truth.
#[derive(Debug, Clone)]
pub struct TickReport {
    /// What the wheels are told to do.
    pub command: Command,
    /// The navigator's status after this tick.
    pub status: NavStatus,
    /// The localiser's pose estimate and its 1-sigma position (m) and heading (rad) spread.
    pub estimate: Pose2,
    /// 1-sigma position spread of the estimate, metres.
    pub sigma_pos: f64,
    /// 1-sigma heading spread of the estimate, radians.
    pub sigma_yaw: f64,
    /// Whether the localiser considers itself converged (its word).
    pub localised: bool,
    /// The path made this tick, if a new one was.
    pub new_plan: Option<Vec<[f64; 2]>>,
    /// Plans made so far (the first included).
    pub plans: u32,
    /// The stereo pairs whose processing the stack took back this tick, once their latency had
    /// passed (at most one a tick unless the camera runs as fast as the control), with what
    /// their evidence did to the map.
    pub vision: Vec<VisionFrame>,
    /// Frames whose evidence reached the map this tick (after their latency): the step each
    /// was taken at and what it did to the obstacle layer.
    pub integrated: Vec<(u64, Integration)>,
    /// The obstacle layer's occupied cells (world metres), when it changed this tick.
    pub obstacle_cells: Option<Vec<[f64; 2]>>,
    /// The cells in the shadow of perceived obstacles (the unseen depth behind their faces,
    /// planned round as occupied), world metres, with `obstacle_cells`.
    pub shadow_cells: Option<Vec<[f64; 2]>>,
    /// Bar-code bearings the localiser used and gated out, so far.
    pub bearings_used: u64,
    /// Bearings the localiser gated out, so far.
    pub bearings_gated: u64,
    /// The time-to-contact reflex's state after this tick, and how often it has fired.
    pub reflex: (ReflexState, u32),
    /// What the collision monitor did to this tick's command.
    pub monitor: crate::nav::monitor::Action,
    /// Whether the navigator yielded to a moving object this tick.
    pub yielding: bool,
    /// What the navigator and the localiser did this tick that a log should say (recovery
    /// rounds, re-localisation).
    pub events: Vec<String>,
}

/// The robot's navigation software: EKF localiser, vision, costmap, planner and path follower. It
/// sees only [`Observation`]s and the robot's nominal model, never truth.
pub struct Stack {
    ekf: Ekf,
    nav: Navigator,
    /// The vision, on its own thread (see [`worker`]).
    vision: VisionWorker,
    /// The rectified geometry the vision works in, for what a frame would have seen.
    geometry: crate::perception::stereo::Rectified,
    localised: bool,
    /// Since when the uncertainty has been below the thresholds while not yet localised.
    converged_since: Option<f64>,
    last_time: Option<f64>,
    control_dt: f64,
    step_hz: f64,
    /// Seconds from a pair's capture until its evidence may reach the map.
    latency: f64,
    /// The pairs handed to the vision and not yet taken back: the step each was taken at, and
    /// whether its evidence is to be dropped (the robot was not localised at a tick since).
    in_flight: VecDeque<(u64, bool)>,
    /// The step of the last pair taken.
    last_pair: Option<u64>,
}

impl Stack {
    /// A stack for the factory map, the robot's nominal model and the mission.
    pub fn new(
        factory: &FactoryModel,
        robot: &RobotModel,
        mission: &Mission,
        start_guess: Pose2,
        guess_sigma: [f64; 2],
        step_hz: f64,
    ) -> Stack {
        let vision = Vision::new(factory, robot);
        Stack {
            ekf: Ekf::new(robot, &factory.targets, start_guess, guess_sigma, step_hz),
            nav: Navigator::new(factory, robot, mission),
            geometry: vision.stereo.geometry,
            vision: VisionWorker::start(vision),
            localised: false,
            converged_since: None,
            last_time: None,
            control_dt: 1.0 / robot.control.rate_hz,
            step_hz,
            latency: robot.perception.latency_s,
            in_flight: VecDeque::new(),
            last_pair: None,
        }
    }

    /// One control tick: take the observation's measurements, update the estimate and the map,
    /// re-plan if needed, and return the wheel command with the stack's view of itself.
    pub fn tick(&mut self, obs: &Observation) -> TickReport {
        let dt = self
            .last_time
            .map_or(self.control_dt, |t| (obs.time - t).max(1e-6));
        self.last_time = Some(obs.time);
        self.ekf.process(&obs.odometry, &obs.bearings);
        let mut events = self.ekf.take_events();
        let (sp, sy) = self.ekf.sigmas();
        if self.localised && !self.ekf.initialised {
            // The localiser found itself lost: stop and let it re-fix the pose.
            self.localised = false;
            self.converged_since = None;
        } else if self.localised {
            if sp > LOST_FACTOR * LOCALISED_POS_SIGMA || sy > LOST_FACTOR * LOCALISED_YAW_SIGMA {
                self.localised = false;
                self.converged_since = None;
            }
        } else if self.ekf.initialised && sp < LOCALISED_POS_SIGMA && sy < LOCALISED_YAW_SIGMA {
            let since = *self.converged_since.get_or_insert(obs.time);
            self.localised = obs.time - since >= LOCALISED_HOLD;
        } else {
            self.converged_since = None;
        }
        if let Some(img) = &obs.stereo {
            let pose = self.ekf.pose();
            let motion = FrameMotion {
                odometer: self.nav.odometer,
                speed: self.nav.speed,
                frame_dt: self
                    .last_pair
                    .map_or(0.0, |s| img.step.saturating_sub(s) as f64 / self.step_hz),
            };
            self.last_pair = Some(img.step);
            self.vision
                .submit(img.clone(), pose, self.localised, motion);
            self.in_flight.push_back((img.step, false));
        }
        // Evidence waits while the robot is not localised; a lost robot forgets what it had
        // not yet placed.
        if !self.localised {
            for f in &mut self.in_flight {
                f.1 = true;
            }
        }
        // The frames whose latency has passed, in the order they were taken.
        let mut vision = Vec::new();
        let mut evidence = Vec::new();
        while let Some(&(step, drop)) = self.in_flight.front() {
            if !self.due(step, obs.time) {
                break;
            }
            self.in_flight.pop_front();
            if let Some((frame, e)) = self.vision.take() {
                evidence.extend(e.filter(|_| !drop));
                vision.push(frame);
            }
        }
        // The reflex acts on a frame once its latency has passed, as the map does.
        for v in &vision {
            self.nav.observe_contact(obs.time, &v.sightings);
        }
        // The moving objects of the newest frame, for yielding. Their tracks' states are of
        // the earlier frame of its pair (the clusters' centroids are of the corners there).
        if let Some(v) = vision.last() {
            let then = v.step as f64 / self.step_hz - v.frame_dt;
            self.nav.observe_movers(
                v.objects
                    .iter()
                    .map(|t| crate::nav::yielding::MovingObstacle {
                        id: t.id,
                        position: [t.x[0], t.x[1]],
                        velocity: t.velocity(),
                        radius: t.radius,
                        time: then,
                    })
                    .collect(),
            );
        }
        let integrated = self.integrate(evidence);
        for v in &mut vision {
            v.integration = integrated.iter().find(|i| i.0 == v.step).map(|i| i.1);
        }
        let (left, right) = self
            .nav
            .tick(&self.ekf.pose(), self.localised, obs.time, dt);
        TickReport {
            command: Command { left, right },
            status: self.nav.status.clone(),
            estimate: self.ekf.pose(),
            sigma_pos: sp,
            sigma_yaw: sy,
            localised: self.localised,
            new_plan: self.nav.replanned.then(|| self.nav.path.clone()),
            plans: self.nav.plans,
            vision,
            obstacle_cells: (!integrated.is_empty())
                .then(|| self.nav.map.obstacles.cells(&self.nav.map.spec)),
            shadow_cells: (!integrated.is_empty())
                .then(|| self.nav.map.obstacles.shadow_cells(&self.nav.map.spec)),
            integrated,
            bearings_used: self.ekf.accepted,
            bearings_gated: self.ekf.rejected,
            reflex: (self.nav.reflex.state, self.nav.reflex.fired),
            monitor: self.nav.monitor.last,
            yielding: self.nav.yielding.active,
            events: {
                events.extend(self.nav.events.iter().cloned());
                events
            },
        }
    }

    /// Whether what a pair taken at `step` gave may act at `now`: its latency has passed.
    fn due(&self, step: u64, now: f64) -> bool {
        // A microsecond of slack: a latency of one camera frame lands on the tick that takes
        // the next pair, whatever the rounding of the step times.
        step as f64 / self.step_hz + self.latency <= now + 1e-6
    }

    /// Fold frames' evidence into the map, oldest first.
    fn integrate(&mut self, evidence: Vec<Evidence>) -> Vec<(u64, Integration)> {
        let range = self.nav.map.obstacles.params.max_range;
        let mut done = Vec::new();
        for e in evidence {
            let t = e.world_from_left.translation.vector;
            let in_view = vision::in_view(&self.geometry, &e, range);
            let captured = e.step as f64 / self.step_hz;
            let cam = [t.x, t.y, t.z];
            // Stereo's points (the first) and DROID's: all for the monitor, stereo's alone
            // for what comes at the robot.
            let (stereo, droid) = e.points.split_at(e.stereo_points.min(e.points.len()));
            let mut seen = self.nav.map.obstacle_points(cam, stereo);
            self.nav.observe_ahead(captured, &seen);
            seen.extend(self.nav.map.obstacle_points(cam, droid));
            self.nav.observe_obstacles(captured, seen);
            // What moves goes to the monitor, as above, but not into the static layer.
            let i = if e.moving.is_empty() {
                self.nav.map.integrate(captured, cam, &e.points, &in_view)
            } else {
                let still: Vec<_> = e
                    .points
                    .iter()
                    .filter(|p| {
                        !e.moving
                            .iter()
                            .any(|(c, r)| (p.p[0] - c[0]).hypot(p.p[1] - c[1]) <= *r)
                    })
                    .cloned()
                    .collect();
                self.nav.map.integrate(captured, cam, &still, &in_view)
            };
            done.push((e.step, i));
        }
        done
    }

    /// The pairs handed to the vision and not yet taken back, finished, oldest first: for the
    /// end of a run. Their evidence does not reach the map.
    pub fn drain(&mut self) -> Vec<VisionFrame> {
        let mut frames = Vec::new();
        while self.in_flight.pop_front().is_some() {
            frames.extend(self.vision.take().map(|(f, _)| f));
        }
        frames
    }

    /// A new goal while running (an operator's order, the viewer's click): the mission becomes
    /// that one point, and the navigator plans to it from where it is.
    pub fn set_goal(&mut self, goal: [f64; 2]) {
        self.nav.set_goal(goal);
    }

    /// The navigator (its costmap, path, follower, monitor and yielding), to look at.
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    /// The navigator's costmap: the factory's static layer, the perceived obstacles, the cost.
    pub fn costmap(&self) -> &crate::nav::costmap::Costmap {
        &self.nav.map
    }

    /// The localiser's covariance of the position (x, y), square metres.
    pub fn position_covariance(&self) -> [[f64; 2]; 2] {
        self.ekf.position_covariance()
    }

    /// The localiser's current pose estimate, world frame.
    pub fn estimate(&self) -> Pose2 {
        self.ekf.pose()
    }

    /// The navigator's current status.
    pub fn status(&self) -> &NavStatus {
        &self.nav.status
    }
}
