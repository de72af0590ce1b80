//! Simulated sensors and the [`Observation`] they hand to the stack.
//!
//! Sensor models read the simulator (that is what a sensor does); what leaves this module is
//! measurements only. [`Observation`] is the stack's whole input and holds no truth type.

pub mod barcode;
pub mod camera;
pub mod noise;
pub mod odometry;
pub mod stereo;

pub use barcode::{BarcodeScanner, BearingReading};
pub use odometry::{Encoders, OdometrySample};
pub use stereo::{StereoCamera, StereoCapture, StereoImages};

/// Everything the stack receives at one control tick: the measurements taken since the last one,
/// in the order they were taken.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Observation {
    /// Sim time of this tick, seconds.
    pub time: f64,
    /// Encoder readings, one per physics step since the last tick.
    pub odometry: Vec<OdometrySample>,
    /// Bar-code bearings read since the last tick.
    pub bearings: Vec<BearingReading>,
    /// The stereo pair taken since the last tick, if the cameras ran (gray images only).
    pub stereo: Option<StereoImages>,
}
