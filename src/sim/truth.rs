//! Ground truth. Only evaluation (`run::metrics`) and the recorder read these types; the stack's
//! entry point takes an [`crate::sensors::Observation`], which cannot hold any of them.

use nalgebra::{Isometry3, Vector3};

use super::Origin;
use crate::math::Pose2;

/// The robot's true state at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Sim time, seconds.
    pub time: f64,
    /// The chassis pose in the world frame.
    pub world_from_robot: Isometry3<f64>,
    /// The chassis pose projected to the floor plane.
    pub pose: Pose2,
    /// Linear velocity of the chassis, world frame, m/s.
    pub linvel: Vector3<f64>,
    /// Angular velocity of the chassis, world frame, rad/s.
    pub angvel: Vector3<f64>,
}

/// A contact between the robot and something in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// Sim time the contact began, seconds.
    pub time: f64,
    /// What was hit, as a label ("wall", "rack", ...).
    pub with: String,
    /// Whether the thing hit was known, unexpected or a mover.
    pub origin: Origin,
}
