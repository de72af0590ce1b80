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

use std::collections::VecDeque;

use crate::localise::Ekf;
use crate::math::Pose2;
use crate::nav::costmap::Integration;
use crate::nav::reflex::{ReflexState, Sighting};
use crate::nav::{NavStatus, Navigator};
use crate::observation::Observation;
use crate::robot::RobotModel;
use crate::world::{FactoryModel, Mission};
pub use vision::{DroidFrame, Evidence, FrameMotion, StageTimes, Vision, VisionFrame};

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
    /// The stereo pair processed this tick, if one arrived.
    pub vision: Option<VisionFrame>,
    /// Frames whose evidence reached the map this tick (after their latency): the step each
    /// was taken at and what it did to the obstacle layer.
    pub integrated: Vec<(u64, Integration)>,
    /// The obstacle layer's occupied cells (world metres), when it changed this tick.
    pub obstacle_cells: Option<Vec<[f64; 2]>>,
    /// Bar-code bearings the localiser used and gated out, so far.
    pub bearings_used: u64,
    /// Bearings the localiser gated out, so far.
    pub bearings_gated: u64,
    /// The time-to-contact reflex's state after this tick, and how often it has fired.
    pub reflex: (ReflexState, u32),
    /// What the collision monitor did to this tick's command.
    pub monitor: crate::nav::monitor::Action,
    /// What the navigator and the localiser did this tick that a log should say (recovery
    /// rounds, re-localisation).
    pub events: Vec<String>,
}

/// The robot's navigation software: EKF localiser, vision, costmap, planner and path follower. It
/// sees only [`Observation`]s and the robot's nominal model, never truth.
pub struct Stack {
    ekf: Ekf,
    nav: Navigator,
    vision: Vision,
    localised: bool,
    /// Since when the uncertainty has been below the thresholds while not yet localised.
    converged_since: Option<f64>,
    last_time: Option<f64>,
    control_dt: f64,
    step_hz: f64,
    /// Seconds from a pair's capture until its evidence may reach the map.
    latency: f64,
    pending: VecDeque<Evidence>,
    /// Each frame's sightings for the reflex, with the step it was taken at, until its latency
    /// has passed.
    pending_contact: VecDeque<(u64, Vec<Sighting>)>,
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
        Stack {
            ekf: Ekf::new(robot, &factory.targets, start_guess, guess_sigma, step_hz),
            nav: Navigator::new(factory, robot, mission),
            vision: Vision::new(robot),
            localised: false,
            converged_since: None,
            last_time: None,
            control_dt: 1.0 / robot.control.rate_hz,
            step_hz,
            latency: robot.perception.latency_s,
            pending: VecDeque::new(),
            pending_contact: VecDeque::new(),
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
        let mut vision = None;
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
            if let Some((frame, evidence)) = self.vision.process(img, &pose, self.localised, motion)
            {
                self.pending.extend(evidence);
                self.pending_contact
                    .push_back((frame.step, frame.sightings.clone()));
                vision = Some(frame);
            }
        }
        // The reflex acts on a frame once its latency has passed, as the map does.
        while let Some((step, _)) = self.pending_contact.front() {
            if !self.due(*step, obs.time) {
                break;
            }
            if let Some((_, s)) = self.pending_contact.pop_front() {
                self.nav.observe_contact(obs.time, &s);
            }
        }
        let integrated = self.integrate_due(obs.time);
        // With no latency, this frame's own evidence reached the map this tick.
        if let (Some(v), Some((step, i))) = (vision.as_mut(), integrated.last())
            && *step == v.step
        {
            v.integration = Some(*i);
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
            integrated,
            bearings_used: self.ekf.accepted,
            bearings_gated: self.ekf.rejected,
            reflex: (self.nav.reflex.state, self.nav.reflex.fired),
            monitor: self.nav.monitor.last,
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

    /// Fold into the map every frame's evidence whose latency has passed by `now`, oldest
    /// first. Evidence waits while the robot is not localised; a lost robot forgets it.
    fn integrate_due(&mut self, now: f64) -> Vec<(u64, Integration)> {
        let mut done = Vec::new();
        if !self.localised {
            self.pending.clear();
            return done;
        }
        let range = self.nav.map.obstacles.params.max_range;
        while let Some(e) = self.pending.front() {
            if !self.due(e.step, now) {
                break;
            }
            let Some(e) = self.pending.pop_front() else {
                break;
            };
            let t = e.world_from_left.translation.vector;
            let in_view = self.vision.in_view(&e, range);
            let captured = e.step as f64 / self.step_hz;
            let cam = [t.x, t.y, t.z];
            let seen = self.nav.map.obstacle_points(cam, &e.points);
            self.nav.observe_obstacles(captured, seen);
            let i = self.nav.map.integrate(captured, cam, &e.points, &in_view);
            done.push((e.step, i));
        }
        done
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
