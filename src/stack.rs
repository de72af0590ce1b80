//! The navigation stack's one entry point. It is built from what the robot may know (the factory
//! model, its own calibration, the mission and an operator's guess of where it starts) and is fed
//! [`Observation`]s, which hold measurements only. There is no path from truth into here.

use crate::localise::Ekf;
use crate::math::Pose2;
use crate::nav::{NavStatus, Navigator};
use crate::robot::RobotModel;
use crate::sensors::Observation;
use crate::world::{FactoryModel, Mission};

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
    pub right: f64,
}

pub struct Stack {
    pub ekf: Ekf,
    pub nav: Navigator,
    pub localised: bool,
    /// Since when the uncertainty has been below the thresholds while not yet localised.
    converged_since: Option<f64>,
    last_time: Option<f64>,
    control_dt: f64,
}

impl Stack {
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
            localised: false,
            converged_since: None,
            last_time: None,
            control_dt: 1.0 / robot.control.rate_hz,
        }
    }

    pub fn tick(&mut self, obs: &Observation) -> Command {
        let dt = self
            .last_time
            .map_or(self.control_dt, |t| (obs.time - t).max(1e-6));
        self.last_time = Some(obs.time);
        self.ekf.process(&obs.odometry, &obs.bearings);
        let (sp, sy) = self.ekf.sigmas();
        if self.localised {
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
        let (left, right) = self.nav.tick(&self.ekf.pose(), self.localised, dt);
        Command { left, right }
    }

    pub fn estimate(&self) -> Pose2 {
        self.ekf.pose()
    }

    pub fn status(&self) -> &NavStatus {
        &self.nav.status
    }
}
