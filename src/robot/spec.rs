//! The robot's TOML side file (`robot/agv.toml`) as written on disk.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// The whole robot side file: one table per section of `agv.toml`, each kept with its span so
/// that validation errors can point at the offending key.
pub struct RobotFile {
    /// Path of the URDF, relative to the folder of the TOML file.
    pub urdf: Spanned<String>,
    /// `[drive]`: wheel joints and motor limits.
    pub drive: Spanned<DriveSpec>,
    /// `[control]`: stack rate and velocity/acceleration limits.
    pub control: Spanned<ControlSpec>,
    /// `[odometry]`: wheel-encoder model.
    pub odometry: Spanned<OdometrySpec>,
    /// `[localiser]`: the rotating IR bar-code scanner.
    pub localiser: Spanned<LocaliserSpec>,
    /// `[cameras]`: the stereo pair's links, image size, intrinsics and frame rate.
    pub cameras: Spanned<CameraSpec>,
    /// `[camera_model]`: what the simulated cameras do to the rendered image.
    pub camera_model: Spanned<CameraModelSpec>,
    /// Optional: what the robot truly is where it differs from the nominal values (defaults in
    /// `TruthSpec::default`, a realistic mismatch; all zero errors make the robot exactly nominal).
    pub truth: Option<Spanned<TruthSpec>>,
    /// Optional: the vision stack's choices (defaults in `PerceptionSpec::default`).
    pub perception: Option<Spanned<PerceptionSpec>>,
    /// Optional: the time-to-contact reflex's thresholds (defaults in `ReflexParams::default`;
    /// every key optional).
    pub reflex: Option<Spanned<crate::nav::reflex::ReflexParams>>,
    /// Optional: the observables pipeline's settings (defaults in `ObservablesSpec::default`;
    /// every key optional).
    pub observables: Option<Spanned<ObservablesSpec>>,
    /// Optional: the on-line self-calibration of the stereo rectification (defaults in
    /// `RectificationSpec::default`: off).
    pub rectification: Option<Spanned<RectificationSpec>>,
    /// Optional: the collision monitor's zones (defaults in `MonitorParams::default`).
    pub safety: Option<Spanned<crate::nav::monitor::MonitorParams>>,
    /// Optional: how the navigator waits and recovers when blocked (defaults in
    /// `RecoveryParams::default`).
    pub recovery: Option<Spanned<crate::nav::RecoveryParams>>,
    /// Optional: how the navigator yields to moving objects (defaults in
    /// `YieldParams::default`).
    pub yielding: Option<Spanned<crate::nav::yielding::YieldParams>>,
    /// Optional: what the global planner takes the robot to be (default: the rectangle).
    pub planner: Option<Spanned<PlannerSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[planner]`: the global planner's model of the robot.
pub struct PlannerSpec {
    /// "rectangle" (the footprint lattice, the default) or "circle" (grid A*).
    #[serde(default = "default_footprint")]
    pub footprint: String,
    /// The inflation cost's weight at the lethal boundary (a free cell weighs 1 a metre).
    #[serde(default = "default_cost_scale")]
    pub cost_scale: f64,
    /// How far beyond the circumscribed radius the inflation cost reaches, metres.
    #[serde(default = "default_cost_margin")]
    pub cost_margin: f64,
}

fn default_footprint() -> String {
    crate::nav::planner::FootprintModel::default().name().into()
}

fn default_cost_scale() -> f64 {
    crate::nav::InflationCost::default().scale
}

fn default_cost_margin() -> f64 {
    crate::nav::InflationCost::default().margin
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
/// `[perception]`: which vision algorithms run and their main thresholds. Every key is
/// optional; missing ones take the values of `PerceptionSpec::default`.
pub struct PerceptionSpec {
    /// Corner detector by name (`agv corners --detector` lists them), e.g. "harris".
    pub detector: String,
    /// Edge-based optic flow on the left camera: a propagation scheme by name, or "off".
    pub flow: String,
    /// What feeds the obstacle layer: "stereo", "droid" or "both".
    pub obstacle_sources: String,
    /// Most corners kept per image, spread over the frame.
    pub max_corners: usize,
    /// Disparity range searched along the epipolar line, pixels.
    pub max_disparity: f64,
    /// Normalised cross-correlation a stereo match needs, in [-1, 1].
    pub min_ncc: f64,
    /// Disparity-gradient limit of the stereo match verification (dimensionless).
    pub dgl_limit: f64,
    /// Stereo points farther than this from the robot (metres, in the ground plane) are not mapped.
    pub obstacle_range: f64,
    /// How far behind the face seen an unmapped obstacle is taken to go on, metres along the
    /// sight line, until its floor is seen (0: not at all).
    pub obstacle_shadow: f64,
    /// Seconds from a pair's capture until what the vision makes of it reaches the planner and
    /// the controller (default: one camera frame). Zero only when asked for.
    pub latency_s: Option<f64>,
}

impl Default for PerceptionSpec {
    fn default() -> Self {
        let s = crate::perception::stereo::StereoParams::default();
        PerceptionSpec {
            detector: "harris".into(),
            flow: "wave".into(),
            obstacle_sources: "both".into(),
            max_corners: 500,
            max_disparity: s.max_disparity as f64,
            min_ncc: s.min_ncc as f64,
            dgl_limit: s.dgl_limit as f64,
            obstacle_range: crate::nav::costmap::ObstacleParams::default().max_range,
            obstacle_shadow: crate::nav::costmap::ObstacleParams::default().shadow_depth,
            latency_s: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
/// `[truth]`: how the simulated robot differs from its nominal model. The stack never sees
/// these; only the simulator and the simulated sensors use them.
pub struct TruthSpec {
    /// True radius = nominal x (1 + error), per wheel.
    pub left_wheel_radius_error: f64,
    /// True right wheel radius = nominal x (1 + error).
    pub right_wheel_radius_error: f64,
    /// True track = nominal x (1 + error).
    pub track_error: f64,
    /// The encoders' true slip; None: the believed `odometry.slip_sigma` x 1.25.
    pub slip_sigma: Option<f64>,
    /// The scanner's true bearing noise, degrees; None: the believed one x 1.2.
    pub bearing_sigma_deg: Option<f64>,
}

impl Default for TruthSpec {
    fn default() -> Self {
        TruthSpec {
            left_wheel_radius_error: 0.002,
            right_wheel_radius_error: -0.0015,
            track_error: 0.003,
            slip_sigma: None,
            bearing_sigma_deg: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[drive]`: the two driven wheels and their motors.
pub struct DriveSpec {
    /// URDF name of the left wheel's continuous joint.
    pub left_wheel_joint: String,
    /// URDF name of the right wheel's continuous joint.
    pub right_wheel_joint: String,
    /// Motor speed limit at the wheel, rad/s.
    pub max_wheel_speed: f64,
    /// Motor torque limit per wheel, N m.
    pub max_wheel_torque: f64,
    /// Tyre friction coefficient against the floor (dimensionless).
    pub wheel_friction: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[control]`: how often the stack runs and the limits its velocity commands respect.
pub struct ControlSpec {
    /// Stack ticks per second, Hz; must divide the physics rate.
    pub rate_hz: f64,
    /// Forward speed limit, m/s.
    pub max_speed: f64,
    /// Yaw-rate limit, rad/s.
    pub max_yaw_rate: f64,
    /// Forward acceleration limit, m/s^2.
    pub max_accel: f64,
    /// Yaw acceleration limit, rad/s^2.
    pub max_yaw_accel: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[odometry]`: the wheel encoders.
pub struct OdometrySpec {
    /// Encoder counts per wheel revolution (at least 16).
    pub ticks_per_rev: u32,
    /// Slip: the measured wheel angle random-walks with std `slip_sigma * sqrt(angle turned, rad)`;
    /// in [0, 0.2).
    pub slip_sigma: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[localiser]`: the rotating IR scanner that measures bearings to retroreflective bar codes.
pub struct LocaliserSpec {
    /// URDF link of the scanner head.
    pub link: String,
    /// Revolutions of the scanning head per second, Hz.
    pub rotation_hz: f64,
    /// Nearest range at which a target is read, metres.
    pub min_range: f64,
    /// Farthest range at which a target is read, metres; must exceed `min_range`.
    pub max_range: f64,
    /// Full vertical acceptance angle of the retroreflector detector, degrees.
    pub vertical_fov_deg: f64,
    /// 1-sigma bearing noise of one reading, degrees.
    pub bearing_sigma_deg: f64,
    /// Probability in [0, 1) that a visible target gives no reading in one pass.
    pub dropout: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[cameras]`: the stereo pair.
pub struct CameraSpec {
    /// URDF link of the left camera's optical frame.
    pub left_link: String,
    /// URDF link of the right camera's optical frame.
    pub right_link: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel centres at integer coordinates).
    pub cx: f64,
    /// Principal point y, pixels (pixel centres at integer coordinates).
    pub cy: f64,
    /// Stereo pairs per second, Hz; must divide the physics rate.
    pub rate_hz: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[camera_model]`: what the simulated cameras do to the rendered image. Zero switches a term off.
pub struct CameraModelSpec {
    /// Read noise, 1 sigma in gray levels.
    pub noise_sigma: f64,
    /// Shot noise factor: sigma = `shot_noise * sqrt(gray level)`.
    pub shot_noise: f64,
    /// Gaussian optics blur, sigma in pixels.
    pub blur_sigma: f64,
    /// Mast vibration per frame, 1 sigma per axis, degrees.
    pub vibration_deg: f64,
    /// Rotation of the true right camera against its calibration: roll, pitch and yaw about
    /// the camera's forward, left and up axes (the URDF's rpy), degrees. The yaw shifts every
    /// disparity; the pitch and the roll give the pair vertical disparity.
    pub right_rotation_error_deg: [f64; 3],
    /// True minus calibrated baseline, metres.
    pub baseline_error: f64,
    /// True focal length = calibrated x (1 + focal_error).
    pub focal_error: f64,
    /// True minus calibrated principal point of both cameras (x, y), pixels.
    #[serde(default)]
    pub principal_point_error_px: [f64; 2],
}

/// `[rectification]`: the on-line self-calibration of the stereo pair's rectification from the
/// matches' vertical disparity (`crate::perception::rectification`); every key optional.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RectificationSpec {
    /// Estimate the right camera's rotation and correct the rectification in the loop.
    pub self_calibrate: bool,
    /// Widest extra epipolar band searched while the estimate is young, pixels.
    pub search_px: f64,
    /// A match agrees with a rotation within this many pixels of vertical disparity.
    pub inlier_px: f64,
    /// 1-sigma noise of a match's vertical disparity, pixels.
    pub sigma_px: f64,
    /// Frames the estimate remembers.
    pub memory_frames: f64,
    /// 1-sigma prior of each angle about the calibration, degrees.
    pub prior_deg: f64,
}

impl Default for RectificationSpec {
    fn default() -> RectificationSpec {
        let p = crate::perception::rectification::RectificationParams::default();
        RectificationSpec {
            self_calibrate: false,
            search_px: p.search_px as f64,
            inlier_px: p.inlier_px,
            sigma_px: p.sigma_px,
            memory_frames: p.memory_frames,
            prior_deg: p.prior_deg,
        }
    }
}

/// `[observables]`: the settings of the observables obstacle source
/// (`crate::perception::observables`) a robot file may change; every key optional.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservablesSpec {
    /// Frames a corner's track holds at most.
    pub window: usize,
    /// The camera's advance a distance needs, metres.
    pub min_travel: f64,
    /// Floor inlier band, pixels of disparity.
    pub inlier_px: f64,
    /// An obstacle stands above the floor by at least this, pixels.
    pub margin_px: f64,
    /// 1-sigma disparity noise, pixels.
    pub sigma_d: f64,
    /// Largest relative 1-sigma error of a kept distance.
    pub max_rel_sigma: f64,
    /// Frames of corners the floor is fitted on (with the remembered inliers).
    pub floor_frames: usize,
    /// Floor inliers remembered.
    pub floor_memory: usize,
    /// Estimate the disparity at infinity on-line (else it is taken as 0).
    pub estimate_infinity: bool,
}

impl Default for ObservablesSpec {
    fn default() -> ObservablesSpec {
        let p = crate::perception::observables::ObservablesParams::default();
        ObservablesSpec {
            window: p.window,
            min_travel: p.min_travel,
            inlier_px: p.inlier_px,
            margin_px: p.margin_px,
            sigma_d: p.sigma_d,
            max_rel_sigma: p.max_rel_sigma,
            floor_frames: p.floor_frames,
            floor_memory: p.floor_memory,
            estimate_infinity: p.infinity.limit > 0.0,
        }
    }
}
