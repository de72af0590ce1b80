//! The door between the robot's sensors and its software: everything the stack receives at one
//! control tick, as measurements only. The simulated sensors (`sensors`) fill it; the stack
//! (`stack`, `localise`, `nav`, `perception`) reads it. It holds no truth type and imports
//! nothing but the standard library, so either side can be replaced (a real robot's drivers, a
//! log player) without the other knowing.

/// Cumulative encoder counts at one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OdometrySample {
    pub step: u64,
    pub left_ticks: i64,
    pub right_ticks: i64,
}

/// One reading: target `id` seen at `bearing` (radians, in the robot frame, measured at the
/// scanner head, counter-clockwise from the robot's x axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingReading {
    pub step: u64,
    pub id: u32,
    pub bearing: f64,
}

/// What the stack receives of a stereo frame: the two gray images, as a camera delivers them.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoImages {
    pub step: u64,
    pub width: u32,
    pub height: u32,
    pub left: Vec<u8>,
    pub right: Vec<u8>,
}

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
