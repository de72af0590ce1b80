//! What the robot truly is, where it differs from what its software believes: the simulator and
//! the simulated sensors use these values; the stack is given only the [`super::RobotModel`]
//! (nominal geometry, its calibration, its own noise model), as on a real robot. The robot file
//! holds both: `[truth]` and `[camera_model]` here, everything else there.

/// The camera model after the render: the true rig against the calibration, the mast's
/// vibration and the image degradation (what it does to the images: `sensors::camera`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// Read noise, gray levels (1 sigma).
    pub noise_sigma: f64,
    /// Shot noise: sigma = shot_noise * sqrt(gray level).
    pub shot_noise: f64,
    /// Gaussian blur of the optics, pixels (0 = none).
    pub blur_sigma: f64,
    /// Mast vibration: a random rotation per frame, radians (1 sigma per axis).
    pub vibration: f64,
    /// Rotation of the true right camera against its calibration: roll, pitch and yaw about
    /// the camera's forward, left and up axes (the URDF's rpy), radians.
    pub right_rotation_error: [f64; 3],
    /// True baseline minus calibrated, metres.
    pub baseline_error: f64,
    /// True focal lengths = calibrated * (1 + focal_error).
    pub focal_error: f64,
    /// True minus calibrated principal point of both cameras (x, y), pixels.
    pub principal_point_error: [f64; 2],
}

/// The simulator's side of the robot file.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotTruth {
    /// The wheels' true rolling radii, metres (the nominal ones are in the URDF).
    pub left_wheel_radius: f64,
    /// The right wheel's true rolling radius, metres.
    pub right_wheel_radius: f64,
    /// The true distance between the wheels' contact points, metres.
    pub track: f64,
    /// The encoders' true slip (`odometry.slip_sigma`'s meaning).
    pub slip_sigma: f64,
    /// The scanner's true bearing noise, radians (1 sigma).
    pub bearing_sigma: f64,
    /// What the cameras truly do to the rendered image.
    pub camera_model: CameraModel,
}
