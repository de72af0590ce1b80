//! The robot's TOML side file (`robot/agv.toml`) as written on disk.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    pub urdf: Spanned<String>,
    pub drive: Spanned<DriveSpec>,
    pub control: Spanned<ControlSpec>,
    pub odometry: Spanned<OdometrySpec>,
    pub localiser: Spanned<LocaliserSpec>,
    pub cameras: Spanned<CameraSpec>,
    pub camera_model: Spanned<CameraModelSpec>,
    /// Optional: what the robot truly is where it differs from the nominal values (defaults in
    /// `TruthSpec::default`, a realistic mismatch; all zero errors make the robot exactly nominal).
    pub truth: Option<Spanned<TruthSpec>>,
    /// Optional: the vision stack's choices (defaults in `PerceptionSpec::default`).
    pub perception: Option<Spanned<PerceptionSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionSpec {
    pub detector: String,
    /// Edge-based optic flow on the left camera: a propagation scheme by name, or "off".
    pub flow: String,
    /// What feeds the obstacle layer: "stereo", "droid" or "both".
    pub obstacle_sources: String,
    pub max_corners: usize,
    pub max_disparity: f64,
    pub min_ncc: f64,
    pub dgl_limit: f64,
    pub obstacle_range: f64,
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
            latency_s: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthSpec {
    /// True radius = nominal x (1 + error), per wheel.
    pub left_wheel_radius_error: f64,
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
pub struct DriveSpec {
    pub left_wheel_joint: String,
    pub right_wheel_joint: String,
    pub max_wheel_speed: f64,
    pub max_wheel_torque: f64,
    pub wheel_friction: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    pub rate_hz: f64,
    pub max_speed: f64,
    pub max_yaw_rate: f64,
    pub max_accel: f64,
    pub max_yaw_accel: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometrySpec {
    pub ticks_per_rev: u32,
    pub slip_sigma: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocaliserSpec {
    pub link: String,
    pub rotation_hz: f64,
    pub min_range: f64,
    pub max_range: f64,
    pub vertical_fov_deg: f64,
    pub bearing_sigma_deg: f64,
    pub dropout: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub left_link: String,
    pub right_link: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub rate_hz: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModelSpec {
    pub noise_sigma: f64,
    pub shot_noise: f64,
    pub blur_sigma: f64,
    pub vibration_deg: f64,
    pub right_rotation_error_deg: [f64; 3],
    pub baseline_error: f64,
    pub focal_error: f64,
}
