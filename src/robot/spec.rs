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
