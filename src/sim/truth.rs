//! Ground truth. Only evaluation (`run::metrics`) and the recorder read these types; the stack's
//! entry point takes an [`crate::sensors::Observation`], which cannot hold any of them.

use nalgebra::{Isometry3, Vector3};

use super::Origin;
use crate::math::Pose2;

/// The robot's true state at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub time: f64,
    pub world_from_robot: Isometry3<f64>,
    pub pose: Pose2,
    pub linvel: Vector3<f64>,
    pub angvel: Vector3<f64>,
}

/// A contact between the robot and something in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pub time: f64,
    pub with: String,
    pub origin: Origin,
}
