//! The door between the robot's sensors and its software: everything the stack receives at one
//! control tick, as measurements only. The simulated sensors (`sensors`) fill it; the stack
//! (`stack`, `localise`, `nav`, `perception`) reads it. It holds no truth type and imports
//! nothing but the standard library, so either side can be replaced (a real robot's drivers, a
//! log player) without the other knowing.

/// Cumulative encoder counts at one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OdometrySample {
    /// Physics step the counts were read at.
    pub step: u64,
    /// Cumulative left wheel encoder count since the start (signed).
    pub left_ticks: i64,
    /// Cumulative right wheel encoder count since the start (signed).
    pub right_ticks: i64,
}

/// One reading: target `id` seen at `bearing` (radians, in the robot frame, measured at the
/// scanner head, counter-clockwise from the robot's x axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingReading {
    /// Physics step the reading was taken at.
    pub step: u64,
    /// The target's bar-code id.
    pub id: u32,
    /// Bearing to the target, radians (see the struct docs for the frame).
    pub bearing: f64,
}

/// What the stack receives of a stereo frame: the two gray images, as a camera delivers them.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoImages {
    /// Physics step the pair was captured at.
    pub step: u64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The left image, 8-bit gray, row-major `width * height`.
    pub left: Vec<u8>,
    /// The right image, 8-bit gray, row-major `width * height`.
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
