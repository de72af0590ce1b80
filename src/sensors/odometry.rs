//! Wheel encoders: the wheel joint angles plus slip, a random walk whose standard deviation grows
//! as `slip_sigma * sqrt(angle turned)`, quantised to encoder counts.

use super::noise::{Noise, stream};
use crate::observation::OdometrySample;
use crate::robot::Robot;
use crate::sim::Sim;

/// The simulated wheel encoders of both drive wheels.
pub struct Encoders {
    ticks_per_rad: f64,
    slip_sigma: f64,
    noise: Noise,
    last_true: (f64, f64),
    measured: (f64, f64),
}

impl Encoders {
    /// Encoders of the robot's odometry model, slip noise from `seed`.
    pub fn new(robot: &Robot, seed: u64) -> Encoders {
        Encoders {
            ticks_per_rad: robot.odometry.ticks_per_rev as f64 / std::f64::consts::TAU,
            slip_sigma: robot.truth.slip_sigma,
            noise: Noise::new(seed, stream::ODOMETRY),
            last_true: (0.0, 0.0),
            measured: (0.0, 0.0),
        }
    }

    /// Read the encoders after a physics step.
    pub fn read(&mut self, sim: &Sim) -> OdometrySample {
        let (l, r) = sim.wheel_angles();
        let dl = l - self.last_true.0;
        let dr = r - self.last_true.1;
        self.last_true = (l, r);
        self.measured.0 += dl + self.slip_sigma * dl.abs().sqrt() * self.noise.gaussian();
        self.measured.1 += dr + self.slip_sigma * dr.abs().sqrt() * self.noise.gaussian();
        OdometrySample {
            step: sim.step_index(),
            left_ticks: (self.measured.0 * self.ticks_per_rad).floor() as i64,
            right_ticks: (self.measured.1 * self.ticks_per_rad).floor() as i64,
        }
    }
}
