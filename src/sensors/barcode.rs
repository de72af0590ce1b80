//! The infrared bar-code localiser's scanner, as on the fielded robot of the seed's §1: a head
//! rotating at a fixed rate sweeps a beam round the vehicle; each retroreflective target it
//! passes that is in range, inside the vertical acceptance and in line of sight returns its
//! bar-code id and the bearing of the head at that moment, with noise.

use nalgebra::Vector3;

use super::noise::{Noise, stream};
use crate::math::wrap_angle;
use crate::observation::BearingReading;
use crate::robot::Robot;
use crate::sim::Sim;
use crate::world::Target;

/// The simulated rotating IR scanner; reads the world's targets from the robot's true pose.
pub struct BarcodeScanner {
    targets: Vec<Target>,
    position: Vector3<f64>,
    rate: f64,
    min_range: f64,
    max_range: f64,
    half_vfov: f64,
    sigma: f64,
    dropout: f64,
    /// Head angle in the robot frame at the end of the last step, radians in [0, 2pi).
    head: f64,
    noise: Noise,
}

impl BarcodeScanner {
    /// A scanner of the robot's localiser model for `targets`, noise from `seed`.
    pub fn new(robot: &Robot, targets: &[Target], seed: u64) -> BarcodeScanner {
        let l = &robot.localiser;
        BarcodeScanner {
            targets: targets.to_vec(),
            position: l.position,
            rate: l.rotation_hz * std::f64::consts::TAU,
            min_range: l.min_range,
            max_range: l.max_range,
            half_vfov: l.half_vertical_fov,
            sigma: robot.truth.bearing_sigma,
            dropout: l.dropout,
            head: 0.0,
            noise: Noise::new(seed, stream::BARCODE),
        }
    }

    /// Sweep the head over one physics step and return the targets it passed.
    pub fn scan(&mut self, sim: &Sim, out: &mut Vec<BearingReading>) {
        let sweep = self.rate * sim.dt;
        let from = self.head;
        self.head = (self.head + sweep).rem_euclid(std::f64::consts::TAU);
        let world_from_robot = sim.world_from_robot();
        let robot_from_world = world_from_robot.inverse();
        let scanner_world = world_from_robot * nalgebra::Point3::from(self.position);
        for t in &self.targets {
            let tw = nalgebra::Point3::new(t.position[0], t.position[1], t.height);
            let tr = robot_from_world * tw;
            let rel = tr.coords - self.position;
            let bearing = rel.y.atan2(rel.x);
            // Did the head pass this bearing during the step?
            let ahead = (bearing - from).rem_euclid(std::f64::consts::TAU);
            if ahead >= sweep {
                continue;
            }
            let horizontal = rel.x.hypot(rel.y);
            if horizontal < self.min_range || horizontal > self.max_range {
                continue;
            }
            if rel.z.atan2(horizontal).abs() > self.half_vfov {
                continue;
            }
            // Line of sight: anything closer than the target (bar its mounting, 5 cm) blocks it.
            let dist = (tw - scanner_world).norm();
            if let Some(hit) = sim.ray_hit(scanner_world.coords, tw.coords)
                && hit < dist - 0.05
            {
                continue;
            }
            // Draw both numbers always, so the noise sequence does not depend on dropouts.
            let drop = self.noise.uniform() < self.dropout;
            let n = self.noise.gaussian();
            if drop {
                continue;
            }
            out.push(BearingReading {
                step: sim.step_index(),
                id: t.id,
                bearing: wrap_angle(bearing + self.sigma * n),
            });
        }
    }
}
