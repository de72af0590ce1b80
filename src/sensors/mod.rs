//! Simulated sensors: they read the simulator (that is what a sensor does) and fill the
//! [`crate::observation::Observation`] the stack receives, which holds measurements only.

pub mod barcode;
pub mod camera;
pub mod noise;
pub mod odometry;
pub mod stereo;

pub use crate::observation::{BearingReading, Observation, OdometrySample, StereoImages};
pub use barcode::BarcodeScanner;
pub use odometry::Encoders;
pub use stereo::{StereoCamera, StereoCapture};
