//! The AGV as one typed model, loaded from its URDF (geometry, masses, joints, sensor mounts) and
//! its TOML side file (sensor models, motor limits, rates). Everything the simulation and the
//! stack need is validated here, so later stages never meet a default they did not ask for.

pub mod spec;
pub mod truth;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use toml::Spanned;

use crate::error::{FileError, from_toml, key_line_col, line_col};
pub use truth::{CameraModel, RobotTruth};

/// A wheel on a continuous joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Wheel {
    /// URDF name of the wheel's continuous joint.
    pub joint: String,
    /// URDF name of the wheel link.
    pub link: String,
    /// Centre of the wheel in the robot (base_link) frame.
    pub position: Vector3<f64>,
    /// Nominal wheel radius, metres (the URDF cylinder's radius).
    pub radius: f64,
    /// Wheel (tyre) width, metres (the URDF cylinder's length).
    pub width: f64,
    /// Wheel mass, kg.
    pub mass: f64,
}

/// A rigid box of the robot's body (chassis, mast), in the robot frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyBox {
    /// URDF link this box belongs to.
    pub link: String,
    /// Centre of the box in the robot frame, metres.
    pub center: Vector3<f64>,
    /// Half extents along the robot's x, y, z axes, metres.
    pub half: Vector3<f64>,
    /// Mass of the link, kg.
    pub mass: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// A passive caster ball on a fixed joint (a URDF sphere collision).
pub struct Caster {
    /// URDF link of the caster.
    pub link: String,
    /// Centre of the ball in the robot frame, metres.
    pub center: Vector3<f64>,
    /// Ball radius, metres.
    pub radius: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// Wheel motor limits and tyre friction, all validated positive.
pub struct Drive {
    /// Motor speed limit at the wheel, rad/s.
    pub max_wheel_speed: f64,
    /// Motor torque limit per wheel, N m.
    pub max_wheel_torque: f64,
    /// Tyre friction coefficient against the floor.
    pub wheel_friction: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// Stack rate and the limits of its velocity commands, all validated positive.
pub struct Control {
    /// Stack ticks per second, Hz.
    pub rate_hz: f64,
    /// Forward speed limit, m/s; no faster than `max_wheel_speed` x wheel radius.
    pub max_speed: f64,
    /// Yaw-rate limit, rad/s.
    pub max_yaw_rate: f64,
    /// Forward acceleration limit, m/s^2.
    pub max_accel: f64,
    /// Yaw acceleration limit, rad/s^2.
    pub max_yaw_accel: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// The nominal wheel-encoder model (what the stack's filter assumes).
pub struct Odometry {
    /// Encoder counts per wheel revolution.
    pub ticks_per_rev: u32,
    /// Slip: the measured wheel angle random-walks with std `slip_sigma * sqrt(angle turned, rad)`.
    pub slip_sigma: f64,
}

/// The rotating IR bar-code scanner.
#[derive(Debug, Clone, PartialEq)]
pub struct Scanner {
    /// Scanner head centre in the robot frame.
    pub position: Vector3<f64>,
    /// Revolutions of the scanning head per second, Hz.
    pub rotation_hz: f64,
    /// Nearest range at which a target is read, metres.
    pub min_range: f64,
    /// Farthest range at which a target is read, metres (greater than `min_range`).
    pub max_range: f64,
    /// Half of the vertical acceptance angle, radians.
    pub half_vertical_fov: f64,
    /// 1-sigma bearing noise of one reading, radians.
    pub bearing_sigma: f64,
    /// Probability in [0, 1) that a visible target gives no reading in one pass.
    pub dropout: f64,
}

/// Pinhole intrinsics in pixels (pixel centres at integer coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// The stereo pair: optical frames (x right, y down, z forward) in the robot frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoRig {
    /// Shared intrinsics of both cameras (calibrated values).
    pub intrinsics: Intrinsics,
    /// Pose of the left optical frame in the robot frame.
    pub robot_from_left: Isometry3<f64>,
    /// Pose of the right optical frame in the robot frame.
    pub robot_from_right: Isometry3<f64>,
    /// Baseline: x of the right camera in the left optical frame, metres.
    pub baseline: f64,
    /// Stereo pairs per second, Hz.
    pub rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// The robot as its software believes it to be: URDF geometry and masses plus the validated
/// sensor, motor and perception settings of the TOML side file. All poses are in the robot
/// (base_link) frame: x forward, y left, z up.
pub struct RobotModel {
    /// Robot name from the URDF `<robot name=...>`.
    pub name: String,
    /// Path of the URDF this model was loaded from.
    pub urdf_path: PathBuf,
    /// The chassis box (the URDF root link).
    pub chassis: BodyBox,
    /// Further rigid boxes fixed to the chassis (the mast).
    pub body: Vec<BodyBox>,
    /// The left driven wheel.
    pub left_wheel: Wheel,
    /// The right driven wheel.
    pub right_wheel: Wheel,
    /// Passive caster balls.
    pub casters: Vec<Caster>,
    /// Wheel motor limits.
    pub drive: Drive,
    /// Control rate and velocity limits.
    pub control: Control,
    /// Nominal encoder model.
    pub odometry: Odometry,
    /// Nominal IR scanner model and mount.
    pub localiser: Scanner,
    /// The stereo pair.
    pub cameras: StereoRig,
    /// What the vision stack runs on the images.
    pub perception: Perception,
    /// The time-to-contact reflex's thresholds.
    pub reflex: crate::nav::reflex::ReflexParams,
    /// The collision monitor's zones (`[safety]`).
    pub safety: crate::nav::monitor::MonitorParams,
    /// How the navigator waits and recovers when blocked (`[recovery]`).
    pub recovery: crate::nav::RecoveryParams,
    /// How the navigator yields to moving objects (`[yielding]`).
    pub yielding: crate::nav::yielding::YieldParams,
    /// What the global planner takes the robot to be (`[planner] footprint`).
    pub planner: crate::nav::planner::FootprintModel,
    /// The costmap's inflation cost (`[planner] cost_scale`, `cost_margin`).
    pub inflation_cost: crate::nav::InflationCost,
}

/// The vision stack's choices from `[perception]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Perception {
    /// Corner detector by name (`perception::corners::DETECTORS`).
    pub detector: crate::perception::corners::DetectorKind,
    /// The optic-flow propagation scheme on the left camera by name
    /// (`perception::flow::METHODS`), None for no flow.
    pub flow: Option<crate::perception::flow::FlowMethod>,
    /// What feeds the navigator's obstacle layer.
    pub sources: crate::perception::ObstacleSources,
    /// Most corners kept per image, spread over the frame.
    pub max_corners: usize,
    /// Stereo matcher parameters (disparity range, NCC threshold, disparity-gradient limit).
    pub stereo: crate::perception::stereo::StereoParams,
    /// Obstacle-layer parameters (maximum mapped range and friends).
    pub obstacles: crate::nav::costmap::ObstacleParams,
    /// Seconds from a stereo pair's capture until its evidence reaches the map.
    pub latency_s: f64,
    /// The observables pipeline's settings (`[observables]`); its camera height and lowest
    /// obstacle come from the mount and the obstacle layer.
    pub observables: crate::perception::observables::ObservablesParams,
    /// The rectification's on-line self-calibration (`[rectification]`); None when off.
    pub self_calibration: Option<crate::perception::rectification::RectificationParams>,
}

impl RobotModel {
    /// Distance between the wheel contact points.
    pub fn track(&self) -> f64 {
        (self.left_wheel.position.y - self.right_wheel.position.y).abs()
    }

    /// Nominal wheel radius (the mean of both).
    pub fn wheel_radius(&self) -> f64 {
        0.5 * (self.left_wheel.radius + self.right_wheel.radius)
    }

    /// Footprint of the chassis in the robot frame: (min x, max x, half width).
    pub fn footprint(&self) -> (f64, f64, f64) {
        let c = &self.chassis;
        (c.center.x - c.half.x, c.center.x + c.half.x, c.half.y)
    }

    /// Radius of the largest circle about the robot origin inside the footprint.
    pub fn inscribed_radius(&self) -> f64 {
        let (xmin, xmax, hy) = self.footprint();
        hy.min(xmax).min(-xmin)
    }

    /// Radius of the smallest circle about the robot origin containing the footprint.
    pub fn circumscribed_radius(&self) -> f64 {
        let (xmin, xmax, hy) = self.footprint();
        xmax.abs().max(xmin.abs()).hypot(hy)
    }

    /// The default robot: `robot/agv.toml` under the current folder if there is one (a
    /// checkout's root), else the one of the checkout this binary was built from. The current
    /// folder comes first because checkouts that share a cargo target folder share binaries,
    /// and cargo does not rebuild one for another checkout's path.
    pub fn default_path() -> PathBuf {
        let here = PathBuf::from("robot/agv.toml");
        if here.is_file() {
            return here;
        }
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robot/agv.toml")
    }
}

/// A robot file whole: what the robot's software is configured with ([`RobotModel`], which it
/// derefs to) and what the robot truly is ([`RobotTruth`]: the simulator's side). The stack is
/// built from the model alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// What the robot's software believes (the stack sees only this).
    pub model: RobotModel,
    /// What the robot truly is (the simulator and simulated sensors use this).
    pub truth: RobotTruth,
}

impl std::ops::Deref for Robot {
    type Target = RobotModel;

    fn deref(&self) -> &RobotModel {
        &self.model
    }
}

impl std::ops::DerefMut for Robot {
    fn deref_mut(&mut self) -> &mut RobotModel {
        &mut self.model
    }
}

impl Robot {
    /// The default robot shipped in `robot/`.
    pub fn default_path() -> PathBuf {
        RobotModel::default_path()
    }

    /// Load a robot file (`agv.toml`) and the URDF it names.
    pub fn load(toml_path: &Path) -> Result<Robot, FileError> {
        let text = std::fs::read_to_string(toml_path).map_err(|e| {
            FileError::new(
                toml_path,
                format!("cannot read the robot file: {e} (check the path)"),
            )
        })?;
        Robot::from_toml_text(toml_path, &text)
    }

    /// Parse robot-file text that stands for `toml_path` (for example the file with a sweep's
    /// overrides applied) and load the URDF it names, relative to that file's folder.
    pub fn from_toml_text(toml_path: &Path, text: &str) -> Result<Robot, FileError> {
        let file: spec::RobotFile =
            toml::from_str(text).map_err(|e| from_toml(toml_path, text, &e))?;
        let urdf_path = toml_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(file.urdf.get_ref());
        let urdf_text = std::fs::read_to_string(&urdf_path).map_err(|e| {
            FileError::new(
                toml_path,
                format!("cannot read the URDF {}: {e}", urdf_path.display()),
            )
            .at(Some(line_col(text, file.urdf.span().start)))
            .field("urdf")
        })?;
        build(toml_path, text, &file, &urdf_path, &urdf_text)
    }

    /// Parse a robot file and its URDF from text (the paths are only used in messages).
    pub fn from_strs(
        toml_text: &str,
        toml_path: &Path,
        urdf_text: &str,
        urdf_path: &Path,
    ) -> Result<Robot, FileError> {
        let file: spec::RobotFile =
            toml::from_str(toml_text).map_err(|e| from_toml(toml_path, toml_text, &e))?;
        build(toml_path, toml_text, &file, urdf_path, urdf_text)
    }
}

/// The line of the first occurrence of `needle` in `text`, for pointing at URDF elements.
fn find_line(text: &str, needle: &str) -> Option<(usize, usize)> {
    text.find(needle).map(|o| line_col(text, o))
}

fn iso_from_urdf(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [r, pi, y] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(r, pi, y),
    )
}

struct Ctx<'a> {
    toml_path: &'a Path,
    toml_text: &'a str,
    urdf_path: &'a Path,
    urdf_text: &'a str,
    robot: urdf_rs::Robot,
}

impl Ctx<'_> {
    /// Every `(field, value, lo, hi)` finite and within [lo, hi], else a located error for the
    /// first that is not.
    fn in_ranges<T>(
        &self,
        span: &Spanned<T>,
        checks: &[(&str, f64, f64, f64)],
    ) -> Result<(), FileError> {
        for &(field, v, lo, hi) in checks {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(self.toml_err(
                    span,
                    field,
                    format!("must be in [{lo}, {hi}], got {v}"),
                ));
            }
        }
        Ok(())
    }

    fn toml_err<T>(&self, s: &Spanned<T>, field: &str, msg: impl Into<String>) -> FileError {
        let key = field.rsplit('.').next().unwrap_or(field);
        FileError::new(self.toml_path, msg)
            .at(Some(key_line_col(self.toml_text, s.span(), key)))
            .field(field)
    }

    fn urdf_err(&self, needle: &str, msg: impl Into<String>) -> FileError {
        FileError::new(self.urdf_path, msg).at(find_line(self.urdf_text, needle))
    }

    fn link(&self, name: &str) -> Option<&urdf_rs::Link> {
        self.robot.links.iter().find(|l| l.name == name)
    }

    fn joint(&self, name: &str) -> Option<&urdf_rs::Joint> {
        self.robot.joints.iter().find(|j| j.name == name)
    }

    /// `root_from_link` by walking the joint chain up to the root link.
    fn root_from(&self, link: &str) -> Result<Isometry3<f64>, FileError> {
        let mut iso = Isometry3::identity();
        let mut cur = link.to_string();
        for _ in 0..=self.robot.joints.len() {
            match self.robot.joints.iter().find(|j| j.child.link == cur) {
                Some(j) => {
                    iso = iso_from_urdf(&j.origin) * iso;
                    cur = j.parent.link.clone();
                }
                None => return Ok(iso),
            }
        }
        Err(self.urdf_err(
            &format!("\"{link}\""),
            format!("the joints above link `{link}` form a loop; a URDF must be a tree"),
        ))
    }

    fn mass(&self, link: &urdf_rs::Link) -> Result<f64, FileError> {
        let m = link.inertial.mass.value;
        if !(m.is_finite() && m > 0.0) {
            return Err(self.urdf_err(
                &format!("name=\"{}\"", link.name),
                format!(
                    "link `{}` needs an <inertial> with a positive <mass> (got {m}); the simulation needs its mass",
                    link.name
                ),
            ));
        }
        Ok(m)
    }

    fn box_of(&self, link_name: &str) -> Result<BodyBox, FileError> {
        let link = self
            .link(link_name)
            .ok_or_else(|| self.urdf_err("<robot", format!("there is no link `{link_name}`")))?;
        let geom = link.collision.first().map(|c| (&c.geometry, &c.origin));
        let Some((urdf_rs::Geometry::Box { size }, origin)) = geom else {
            return Err(self.urdf_err(
                &format!("name=\"{link_name}\""),
                format!("link `{link_name}` needs a <collision> with a <box> geometry"),
            ));
        };
        if size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(self.urdf_err(
                &format!("name=\"{link_name}\""),
                format!(
                    "link `{link_name}`: box sizes must be positive, got {:?}",
                    size.0
                ),
            ));
        }
        let root_from_link = self.root_from(link_name)?;
        let center = root_from_link * iso_from_urdf(origin);
        Ok(BodyBox {
            link: link_name.to_string(),
            center: center.translation.vector,
            half: Vector3::new(size[0], size[1], size[2]) * 0.5,
            mass: self.mass(link)?,
        })
    }

    fn wheel(
        &self,
        joint_name: &str,
        field: &Spanned<spec::DriveSpec>,
        key: &str,
    ) -> Result<Wheel, FileError> {
        let joint = self.joint(joint_name).ok_or_else(|| {
            self.toml_err(
                field,
                &format!("drive.{key}"),
                format!(
                    "the URDF {} has no joint `{joint_name}`",
                    self.urdf_path.display()
                ),
            )
        })?;
        let needle = format!("name=\"{joint_name}\"");
        if joint.joint_type != urdf_rs::JointType::Continuous {
            return Err(self.urdf_err(
                &needle,
                format!("wheel joint `{joint_name}` must be type=\"continuous\""),
            ));
        }
        let axis = Vector3::new(joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]);
        let root_from_joint = self.root_from(&joint.child.link)?;
        let axis_root = root_from_joint.rotation * axis;
        if axis_root.norm() < 1e-9 || (axis_root.normalize().y.abs() - 1.0).abs() > 1e-3 {
            return Err(self.urdf_err(
                &needle,
                format!("wheel joint `{joint_name}` must turn about the robot's y axis (<axis xyz=\"0 1 0\"/>), got {:?}", joint.axis.xyz.0),
            ));
        }
        let link = self.link(&joint.child.link).ok_or_else(|| {
            self.urdf_err(
                &needle,
                format!(
                    "joint `{joint_name}` names a missing child link `{}`",
                    joint.child.link
                ),
            )
        })?;
        let Some(urdf_rs::Geometry::Cylinder { radius, length }) =
            link.collision.first().map(|c| &c.geometry)
        else {
            return Err(self.urdf_err(
                &format!("name=\"{}\"", link.name),
                format!(
                    "wheel link `{}` needs a <collision> with a <cylinder>",
                    link.name
                ),
            ));
        };
        if !(radius.is_finite() && *radius > 0.01 && length.is_finite() && *length > 0.0) {
            return Err(self.urdf_err(
                &format!("name=\"{}\"", link.name),
                format!(
                    "wheel link `{}`: cylinder radius must exceed 1 cm and length be positive",
                    link.name
                ),
            ));
        }
        Ok(Wheel {
            joint: joint_name.to_string(),
            link: link.name.clone(),
            position: root_from_joint.translation.vector,
            radius: *radius,
            width: *length,
            mass: self.mass(link)?,
        })
    }

    fn mount(
        &self,
        link: &str,
        s: &Spanned<impl Sized>,
        field: &str,
    ) -> Result<Isometry3<f64>, FileError> {
        if self.link(link).is_none() {
            return Err(self.toml_err(
                s,
                field,
                format!("the URDF {} has no link `{link}`", self.urdf_path.display()),
            ));
        }
        self.root_from(link)
    }
}

fn positive<T>(ctx: &Ctx, s: &Spanned<T>, field: &str, v: f64) -> Result<f64, FileError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ctx.toml_err(s, field, format!("must be a positive number, got {v}")))
    }
}

/// Turn a parsed robot file and its URDF into a validated [`Robot`], one section at a time.
fn build(
    toml_path: &Path,
    toml_text: &str,
    f: &spec::RobotFile,
    urdf_path: &Path,
    urdf_text: &str,
) -> Result<Robot, FileError> {
    let robot = urdf_rs::read_from_string(urdf_text)
        .map_err(|e| FileError::new(urdf_path, format!("not a valid URDF: {e}")))?;
    let ctx = Ctx {
        toml_path,
        toml_text,
        urdf_path,
        urdf_text,
        robot,
    };
    ctx.check_joint_links()?;
    let chassis = ctx.chassis()?;
    let (left_wheel, right_wheel) = ctx.wheels(f)?;
    let drive = ctx.drive(f)?;
    let (casters, body) = ctx.fixed_links()?;
    let control = ctx.control(f, &drive, &left_wheel, &right_wheel)?;
    let odometry = ctx.odometry(f)?;
    let localiser = ctx.scanner(f)?;
    let cameras = ctx.cameras(f)?;
    let camera_model = ctx.camera_model(f)?;
    let perception = ctx.perception(f, &cameras)?;
    let reflex = ctx.reflex(f)?;
    let mut perception = perception;
    perception.observables = ctx.observables(f, &cameras, &perception)?;
    perception.self_calibration = ctx.rectification(f)?;
    let safety = ctx.safety(f)?;
    let recovery = ctx.recovery(f)?;
    let yielding = ctx.yielding(f)?;
    let (planner, inflation_cost) = ctx.planner(f)?;
    let truth = ctx.truth(
        f,
        &left_wheel,
        &right_wheel,
        &odometry,
        &localiser,
        camera_model,
    )?;
    let model = RobotModel {
        name: ctx.robot.name.clone(),
        urdf_path: urdf_path.to_path_buf(),
        chassis,
        body,
        left_wheel,
        right_wheel,
        casters,
        drive,
        control,
        odometry,
        localiser,
        cameras,
        perception,
        reflex,
        safety,
        recovery,
        yielding,
        planner,
        inflation_cost,
    };
    Ok(Robot { model, truth })
}

/// The build steps, in the order `build` runs them (the first failing check is the one reported).
impl Ctx<'_> {
    /// Every URDF joint names a parent and a child link that exist.
    fn check_joint_links(&self) -> Result<(), FileError> {
        for j in &self.robot.joints {
            for l in [&j.parent.link, &j.child.link] {
                if self.link(l).is_none() {
                    return Err(self.urdf_err(
                        &format!("name=\"{}\"", j.name),
                        format!("joint `{}` names link `{l}`, which does not exist", j.name),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The URDF has exactly one root link, a box of at least 0.4 x 0.3 m: the chassis.
    fn chassis(&self) -> Result<BodyBox, FileError> {
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .filter(|l| !self.robot.joints.iter().any(|j| j.child.link == l.name))
            .map(|l| l.name.as_str())
            .collect();
        if roots.len() != 1 {
            return Err(self.urdf_err(
                "<robot",
                format!("the URDF must have exactly one root link (base_link); found {roots:?}"),
            ));
        }
        let chassis = self.box_of(roots[0])?;
        if chassis.half.x < 0.2 || chassis.half.y < 0.15 {
            return Err(self.urdf_err(
                &format!("name=\"{}\"", roots[0]),
                "the chassis box must be at least 0.4 x 0.3 m",
            ));
        }
        Ok(chassis)
    }

    /// `[drive]` wheel joints: both valid wheels, the left one left of the right one.
    fn wheels(&self, f: &spec::RobotFile) -> Result<(Wheel, Wheel), FileError> {
        let d = f.drive.get_ref();
        let left_wheel = self.wheel(&d.left_wheel_joint, &f.drive, "left_wheel_joint")?;
        let right_wheel = self.wheel(&d.right_wheel_joint, &f.drive, "right_wheel_joint")?;
        if left_wheel.position.y <= right_wheel.position.y + 0.05 {
            return Err(self.toml_err(
                &f.drive,
                "drive",
                format!(
                    "the left wheel (y = {:.3}) must be left of the right wheel (y = {:.3}) by more than 5 cm: are the joints swapped?",
                    left_wheel.position.y, right_wheel.position.y
                ),
            ));
        }
        Ok((left_wheel, right_wheel))
    }

    /// `[drive]` motor limits and friction: all positive.
    fn drive(&self, f: &spec::RobotFile) -> Result<Drive, FileError> {
        let d = f.drive.get_ref();
        Ok(Drive {
            max_wheel_speed: positive(self, &f.drive, "drive.max_wheel_speed", d.max_wheel_speed)?,
            max_wheel_torque: positive(
                self,
                &f.drive,
                "drive.max_wheel_torque",
                d.max_wheel_torque,
            )?,
            wheel_friction: positive(self, &f.drive, "drive.wheel_friction", d.wheel_friction)?,
        })
    }

    /// Links on fixed joints: sphere collisions are casters, box collisions body boxes.
    fn fixed_links(&self) -> Result<(Vec<Caster>, Vec<BodyBox>), FileError> {
        let mut casters = Vec::new();
        let mut body = Vec::new();
        for j in &self.robot.joints {
            if j.joint_type != urdf_rs::JointType::Fixed {
                continue;
            }
            let Some(link) = self.link(&j.child.link) else {
                continue;
            };
            match link.collision.first().map(|c| &c.geometry) {
                Some(urdf_rs::Geometry::Sphere { radius }) => {
                    let root_from = self.root_from(&link.name)?;
                    casters.push(Caster {
                        link: link.name.clone(),
                        center: root_from.translation.vector,
                        radius: *radius,
                    });
                }
                Some(urdf_rs::Geometry::Box { .. }) => body.push(self.box_of(&link.name)?),
                _ => {}
            }
        }
        Ok((casters, body))
    }

    /// `[control]`: positive limits, and no faster than the wheels can go.
    fn control(
        &self,
        f: &spec::RobotFile,
        drive: &Drive,
        left_wheel: &Wheel,
        right_wheel: &Wheel,
    ) -> Result<Control, FileError> {
        let c = f.control.get_ref();
        let control = Control {
            rate_hz: positive(self, &f.control, "control.rate_hz", c.rate_hz)?,
            max_speed: positive(self, &f.control, "control.max_speed", c.max_speed)?,
            max_yaw_rate: positive(self, &f.control, "control.max_yaw_rate", c.max_yaw_rate)?,
            max_accel: positive(self, &f.control, "control.max_accel", c.max_accel)?,
            max_yaw_accel: positive(self, &f.control, "control.max_yaw_accel", c.max_yaw_accel)?,
        };
        let wheel_r = 0.5 * (left_wheel.radius + right_wheel.radius);
        if control.max_speed > drive.max_wheel_speed * wheel_r {
            return Err(self.toml_err(
                &f.control,
                "control.max_speed",
                format!(
                    "{} m/s is faster than the wheels can go ({:.2} m/s = max_wheel_speed x wheel radius)",
                    control.max_speed,
                    drive.max_wheel_speed * wheel_r
                ),
            ));
        }
        Ok(control)
    }

    /// `[odometry]`: at least 16 ticks per revolution, slip in [0, 0.2).
    fn odometry(&self, f: &spec::RobotFile) -> Result<Odometry, FileError> {
        let o = f.odometry.get_ref();
        if o.ticks_per_rev < 16 {
            return Err(self.toml_err(
                &f.odometry,
                "odometry.ticks_per_rev",
                "must be at least 16",
            ));
        }
        if !(o.slip_sigma.is_finite() && (0.0..0.2).contains(&o.slip_sigma)) {
            return Err(self.toml_err(&f.odometry, "odometry.slip_sigma", "must be in [0, 0.2)"));
        }
        Ok(Odometry {
            ticks_per_rev: o.ticks_per_rev,
            slip_sigma: o.slip_sigma,
        })
    }

    /// `[localiser]` (the IR scanner): mount link, ranges, vertical acceptance and noise.
    fn scanner(&self, f: &spec::RobotFile) -> Result<Scanner, FileError> {
        let l = f.localiser.get_ref();
        let scanner = self.mount(&l.link, &f.localiser, "localiser.link")?;
        let min_range = positive(self, &f.localiser, "localiser.min_range", l.min_range)?;
        let max_range = positive(self, &f.localiser, "localiser.max_range", l.max_range)?;
        if max_range <= min_range {
            return Err(self.toml_err(
                &f.localiser,
                "localiser.max_range",
                "must exceed min_range",
            ));
        }
        let vfov = positive(
            self,
            &f.localiser,
            "localiser.vertical_fov_deg",
            l.vertical_fov_deg,
        )?;
        if vfov >= 180.0 {
            return Err(self.toml_err(
                &f.localiser,
                "localiser.vertical_fov_deg",
                "must be below 180 degrees",
            ));
        }
        if !(l.bearing_sigma_deg.is_finite()
            && l.bearing_sigma_deg >= 0.0
            && l.bearing_sigma_deg < 5.0)
        {
            return Err(self.toml_err(
                &f.localiser,
                "localiser.bearing_sigma_deg",
                "must be in [0, 5) degrees",
            ));
        }
        if !(l.dropout.is_finite() && (0.0..1.0).contains(&l.dropout)) {
            return Err(self.toml_err(
                &f.localiser,
                "localiser.dropout",
                "must be a probability in [0, 1)",
            ));
        }
        Ok(Scanner {
            position: scanner.translation.vector,
            rotation_hz: positive(self, &f.localiser, "localiser.rotation_hz", l.rotation_hz)?,
            min_range,
            max_range,
            half_vertical_fov: (vfov / 2.0).to_radians(),
            bearing_sigma: l.bearing_sigma_deg.to_radians(),
            dropout: l.dropout,
        })
    }

    /// `[cameras]`: image size, intrinsics, a rectified pair of mounts and a positive rate.
    fn cameras(&self, f: &spec::RobotFile) -> Result<StereoRig, FileError> {
        let cs = f.cameras.get_ref();
        if cs.width < 16 || cs.height < 16 || cs.width > 8192 || cs.height > 8192 {
            return Err(self.toml_err(
                &f.cameras,
                "cameras.width",
                "image sizes must be in 16..=8192 pixels",
            ));
        }
        let intrinsics = Intrinsics {
            width: cs.width,
            height: cs.height,
            fx: positive(self, &f.cameras, "cameras.fx", cs.fx)?,
            fy: positive(self, &f.cameras, "cameras.fy", cs.fy)?,
            cx: cs.cx,
            cy: cs.cy,
        };
        if !(cs.cx >= 0.0 && cs.cx < cs.width as f64 && cs.cy >= 0.0 && cs.cy < cs.height as f64) {
            return Err(self.toml_err(
                &f.cameras,
                "cameras.cx",
                "the principal point must lie inside the image",
            ));
        }
        let (robot_from_left, robot_from_right, baseline) = self.rectified_pair(f)?;
        Ok(StereoRig {
            intrinsics,
            robot_from_left,
            robot_from_right,
            baseline,
            rate_hz: positive(self, &f.cameras, "cameras.rate_hz", cs.rate_hz)?,
        })
    }

    /// `[cameras]` links: both exist and form a rectified pair. Returns the left and right
    /// optical frames in the robot frame and the baseline.
    fn rectified_pair(
        &self,
        f: &spec::RobotFile,
    ) -> Result<(Isometry3<f64>, Isometry3<f64>, f64), FileError> {
        let cs = f.cameras.get_ref();
        // Link frame (x forward, y left, z up) from optical frame (x right, y down, z forward).
        let link_from_optical =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
                0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
            )));
        let optical = Isometry3::from_parts(Translation3::identity(), link_from_optical);
        let robot_from_left = self.mount(&cs.left_link, &f.cameras, "cameras.left_link")? * optical;
        let robot_from_right =
            self.mount(&cs.right_link, &f.cameras, "cameras.right_link")? * optical;
        // Rectified like the seed's fig. 6: the right camera sits on the left camera's x axis.
        let left_from_right = robot_from_left.inverse() * robot_from_right;
        let t = left_from_right.translation.vector;
        if t.x <= 0.0
            || t.y.abs() > 1e-6
            || t.z.abs() > 1e-6
            || left_from_right.rotation.angle() > 1e-6
        {
            return Err(self.toml_err(
                &f.cameras,
                "cameras",
                format!(
                    "the camera links must form a rectified pair (right camera on the left camera's +x axis, same orientation); left_from_right translation is {:?}",
                    [t.x, t.y, t.z]
                ),
            ));
        }
        Ok((robot_from_left, robot_from_right, t.x))
    }

    /// `[camera_model]`: noise, blur and vibration in range, calibration errors bounded.
    fn camera_model(&self, f: &spec::RobotFile) -> Result<CameraModel, FileError> {
        let m = f.camera_model.get_ref();
        let nonneg = |field: &str, v: f64, max: f64| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(v)
            } else {
                Err(self.toml_err(
                    &f.camera_model,
                    field,
                    format!("must be in [0, {max}], got {v}"),
                ))
            }
        };
        let bounded = |field: &str, v: f64, max: f64| {
            if v.is_finite() && v.abs() <= max {
                Ok(v)
            } else {
                Err(self.toml_err(
                    &f.camera_model,
                    field,
                    format!("must be within +-{max}, got {v}"),
                ))
            }
        };
        let rot = m.right_rotation_error_deg;
        for r in rot {
            bounded("camera_model.right_rotation_error_deg", r, 5.0)?;
        }
        let pp = m.principal_point_error_px;
        for c in pp {
            bounded("camera_model.principal_point_error_px", c, 50.0)?;
        }
        Ok(CameraModel {
            noise_sigma: nonneg("camera_model.noise_sigma", m.noise_sigma, 50.0)?,
            shot_noise: nonneg("camera_model.shot_noise", m.shot_noise, 5.0)?,
            blur_sigma: nonneg("camera_model.blur_sigma", m.blur_sigma, 10.0)?,
            vibration: nonneg("camera_model.vibration_deg", m.vibration_deg, 2.0)?.to_radians(),
            right_rotation_error: rot.map(f64::to_radians),
            baseline_error: bounded("camera_model.baseline_error", m.baseline_error, 0.05)?,
            focal_error: bounded("camera_model.focal_error", m.focal_error, 0.2)?,
            principal_point_error: pp,
        })
    }

    /// `[perception]` (optional): known detector, flow method and obstacle sources, stereo
    /// and obstacle parameters in range, latency in [0, 2] s (default: one camera frame).
    fn perception(
        &self,
        f: &spec::RobotFile,
        cameras: &StereoRig,
    ) -> Result<Perception, FileError> {
        let default_perception;
        let pspan = match &f.perception {
            Some(p) => p,
            None => {
                default_perception = toml::Spanned::new(0..0, spec::PerceptionSpec::default());
                &default_perception
            }
        };
        let ps = pspan.get_ref();
        let perr = |field: &str, msg: String| self.toml_err(pspan, field, msg);
        let detector: crate::perception::corners::DetectorKind = ps
            .detector
            .parse()
            .map_err(|e: String| perr("perception.detector", e))?;
        let flow = match ps.flow.as_str() {
            "off" => None,
            f => Some(
                f.parse::<crate::perception::flow::FlowMethod>()
                    .map_err(|e| perr("perception.flow", format!("{e}, or off")))?,
            ),
        };
        let Some(sources) = crate::perception::ObstacleSources::by_name(&ps.obstacle_sources)
        else {
            return Err(perr(
                "perception.obstacle_sources",
                crate::perception::ObstacleSources::unknown(&ps.obstacle_sources),
            ));
        };
        if !(10..=5000).contains(&ps.max_corners) {
            return Err(perr(
                "perception.max_corners",
                format!("must be 10..=5000, got {}", ps.max_corners),
            ));
        }
        let stereo = crate::perception::stereo::StereoParams {
            max_disparity: ps.max_disparity as f32,
            min_ncc: ps.min_ncc as f32,
            dgl_limit: ps.dgl_limit as f32,
            ..Default::default()
        };
        if let Err(e) = stereo.validate() {
            let field = match &e {
                crate::perception::PerceptionError::Parameter { field, .. } => field.as_str(),
                _ => "stereo",
            };
            return Err(perr(&format!("perception.{field}"), e.to_string()));
        }
        if !(ps.obstacle_range.is_finite() && ps.obstacle_range > 0.5 && ps.obstacle_range <= 50.0)
        {
            return Err(perr(
                "perception.obstacle_range",
                format!("must be in (0.5, 50] metres, got {}", ps.obstacle_range),
            ));
        }
        if !(ps.obstacle_shadow.is_finite() && (0.0..=5.0).contains(&ps.obstacle_shadow)) {
            return Err(perr(
                "perception.obstacle_shadow",
                format!("must be in [0, 5] metres, got {}", ps.obstacle_shadow),
            ));
        }
        let latency_s = ps.latency_s.unwrap_or(1.0 / cameras.rate_hz);
        if !(latency_s.is_finite() && (0.0..=2.0).contains(&latency_s)) {
            return Err(perr(
                "perception.latency_s",
                format!("must be in [0, 2] seconds, got {latency_s}"),
            ));
        }
        Ok(Perception {
            latency_s,
            detector,
            flow,
            sources,
            max_corners: ps.max_corners,
            stereo,
            obstacles: crate::nav::costmap::ObstacleParams {
                max_range: ps.obstacle_range,
                shadow_depth: ps.obstacle_shadow,
                ..Default::default()
            },
            observables: Default::default(),
            self_calibration: None,
        })
    }

    /// `[reflex]` (optional): every threshold positive and in a range a robot could use.
    fn reflex(&self, f: &spec::RobotFile) -> Result<crate::nav::reflex::ReflexParams, FileError> {
        // The defaults are in range.
        let Some(span) = &f.reflex else {
            return Ok(crate::nav::reflex::ReflexParams::default());
        };
        let r = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("reflex.tau_s", r.tau_s, 0.1, 10.0),
                ("reflex.clearance", r.clearance, 0.0, 3.0),
                ("reflex.corridor_margin", r.corridor_margin, 0.0, 2.0),
                ("reflex.min_height", r.min_height, 0.0, 1.0),
                ("reflex.release_s", r.release_s, 0.0, 60.0),
                ("reflex.patience_s", r.patience_s, 0.5, 600.0),
            ],
        )?;
        Ok(r.clone())
    }

    /// `[rectification]` (optional): the self-calibration's settings in range; None when it is
    /// off.
    fn rectification(
        &self,
        f: &spec::RobotFile,
    ) -> Result<Option<crate::perception::rectification::RectificationParams>, FileError> {
        let Some(span) = &f.rectification else {
            return Ok(None);
        };
        let r = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("rectification.search_px", r.search_px, 0.0, 100.0),
                ("rectification.inlier_px", r.inlier_px, 0.05, 20.0),
                ("rectification.sigma_px", r.sigma_px, 0.01, 10.0),
                (
                    "rectification.memory_frames",
                    r.memory_frames,
                    1.0,
                    100000.0,
                ),
                ("rectification.prior_deg", r.prior_deg, 0.01, 10.0),
            ],
        )?;
        if !r.self_calibrate {
            return Ok(None);
        }
        Ok(Some(
            crate::perception::rectification::RectificationParams {
                search_px: r.search_px as f32,
                inlier_px: r.inlier_px,
                sigma_px: r.sigma_px,
                memory_frames: r.memory_frames,
                prior_deg: r.prior_deg,
                ..Default::default()
            },
        ))
    }

    /// `[planner]` (optional): a known footprint model (default: rectangle) and the inflation
    /// cost, in range.
    fn planner(
        &self,
        f: &spec::RobotFile,
    ) -> Result<
        (
            crate::nav::planner::FootprintModel,
            crate::nav::InflationCost,
        ),
        FileError,
    > {
        let Some(span) = &f.planner else {
            return Ok(Default::default());
        };
        let p = span.get_ref();
        let model = p
            .footprint
            .parse()
            .map_err(|e: String| self.toml_err(span, "planner.footprint", e))?;
        self.in_ranges(
            span,
            &[
                ("planner.cost_scale", p.cost_scale, 0.0, 250.0),
                ("planner.cost_margin", p.cost_margin, 0.0, 5.0),
            ],
        )?;
        let cost = crate::nav::InflationCost {
            scale: p.cost_scale,
            margin: p.cost_margin,
        };
        Ok((model, cost))
    }

    /// `[observables]` (optional): the observables pipeline's settings in range; its camera
    /// height is the left camera's above the floor, its lowest obstacle the obstacle layer's.
    fn observables(
        &self,
        f: &spec::RobotFile,
        cameras: &StereoRig,
        perception: &Perception,
    ) -> Result<crate::perception::observables::ObservablesParams, FileError> {
        let default_spec;
        let span = match &f.observables {
            Some(s) => s,
            None => {
                default_spec = Spanned::new(0..0, spec::ObservablesSpec::default());
                &default_spec
            }
        };
        let o = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("observables.window", o.window as f64, 2.0, 200.0),
                ("observables.min_travel", o.min_travel, 0.01, 5.0),
                ("observables.inlier_px", o.inlier_px, 0.05, 10.0),
                ("observables.margin_px", o.margin_px, 0.05, 20.0),
                ("observables.sigma_d", o.sigma_d, 0.01, 5.0),
                ("observables.max_rel_sigma", o.max_rel_sigma, 0.01, 1.0),
                (
                    "observables.floor_frames",
                    o.floor_frames as f64,
                    1.0,
                    1000.0,
                ),
                (
                    "observables.floor_memory",
                    o.floor_memory as f64,
                    0.0,
                    100000.0,
                ),
            ],
        )?;
        let mut p = crate::perception::observables::ObservablesParams {
            camera_height: cameras.robot_from_left.translation.vector.z,
            min_height: perception.obstacles.min_height,
            window: o.window,
            min_travel: o.min_travel,
            inlier_px: o.inlier_px,
            margin_px: o.margin_px,
            sigma_d: o.sigma_d,
            max_rel_sigma: o.max_rel_sigma,
            floor_frames: o.floor_frames,
            floor_memory: o.floor_memory,
            ..Default::default()
        };
        if !o.estimate_infinity {
            p.infinity.limit = 0.0;
        }
        p.validate().map_err(|e| {
            self.toml_err(
                span,
                "observables",
                format!("{e}: the left camera must be above the floor (its mount in the URDF)"),
            )
        })?;
        Ok(p)
    }

    /// `[safety]` (optional): the collision monitor's zones, each in a range a robot could use.
    fn safety(&self, f: &spec::RobotFile) -> Result<crate::nav::monitor::MonitorParams, FileError> {
        let Some(span) = &f.safety else {
            return Ok(crate::nav::monitor::MonitorParams::default());
        };
        let r = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("safety.stop_ahead", r.stop_ahead, 0.0, 3.0),
                ("safety.side_margin", r.side_margin, 0.0, 1.0),
                ("safety.slowdown_ahead", r.slowdown_ahead, 0.0, 5.0),
                ("safety.slowdown_side", r.slowdown_side, 0.0, 2.0),
                ("safety.slowdown_ratio", r.slowdown_ratio, 0.0, 1.0),
                (
                    "safety.time_before_collision",
                    r.time_before_collision,
                    0.1,
                    10.0,
                ),
                ("safety.min_points", r.min_points as f64, 1.0, 1000.0),
                ("safety.max_age_s", r.max_age_s, 0.0, 5.0),
                ("safety.stop_decel", r.stop_decel, 0.1, 20.0),
                ("safety.object_margin", r.object_margin, 0.0, 2.0),
            ],
        )?;
        if r.slowdown_ahead < r.stop_ahead {
            return Err(self.toml_err(
                span,
                "safety.slowdown_ahead",
                format!(
                    "the slowdown zone must reach at least as far as the stop zone ({} m), got {} m",
                    r.stop_ahead, r.slowdown_ahead
                ),
            ));
        }
        Ok(r.clone())
    }

    /// `[recovery]` (optional): patience, retries and the back-up move in range.
    fn recovery(&self, f: &spec::RobotFile) -> Result<crate::nav::RecoveryParams, FileError> {
        let Some(span) = &f.recovery else {
            return Ok(crate::nav::RecoveryParams::default());
        };
        let r = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("recovery.patience_s", r.patience_s, 0.5, 600.0),
                ("recovery.retries", r.retries as f64, 0.0, 20.0),
                ("recovery.spin_deg", r.spin_deg, 0.0, 360.0),
                ("recovery.backup_m", r.backup_m, 0.0, 2.0),
                ("recovery.backup_speed", r.backup_speed, 0.01, 1.0),
                ("recovery.stale_s", r.stale_s, 0.0, 600.0),
                ("recovery.stuck_s", r.stuck_s, 0.5, 600.0),
            ],
        )?;
        Ok(r.clone())
    }

    /// `[yielding]` (optional): how the navigator yields to moving objects, each in range.
    fn yielding(
        &self,
        f: &spec::RobotFile,
    ) -> Result<crate::nav::yielding::YieldParams, FileError> {
        let Some(span) = &f.yielding else {
            return Ok(crate::nav::yielding::YieldParams::default());
        };
        let r = span.get_ref();
        self.in_ranges(
            span,
            &[
                ("yielding.min_speed", r.min_speed, 0.0, 5.0),
                ("yielding.horizon_s", r.horizon_s, 0.1, 30.0),
                ("yielding.margin", r.margin, 0.0, 3.0),
                ("yielding.min_radius", r.min_radius, 0.0, 3.0),
                ("yielding.decel", r.decel, 0.05, 20.0),
                ("yielding.hold_s", r.hold_s, 0.0, 60.0),
                ("yielding.max_age_s", r.max_age_s, 0.0, 10.0),
                ("yielding.exclude_margin", r.exclude_margin, 0.0, 3.0),
                ("yielding.head_on_deg", r.head_on_deg, 0.0, 90.0),
            ],
        )?;
        Ok(r.clone())
    }

    /// `[truth]` (optional): the true robot's relative errors within +-0.05, slip and bearing
    /// noise in range (defaults: somewhat worse than the nominal model).
    fn truth(
        &self,
        f: &spec::RobotFile,
        left_wheel: &Wheel,
        right_wheel: &Wheel,
        odometry: &Odometry,
        scanner: &Scanner,
        camera_model: CameraModel,
    ) -> Result<RobotTruth, FileError> {
        let default_truth;
        let tspan = match &f.truth {
            Some(t) => t,
            None => {
                default_truth = toml::Spanned::new(0..0, spec::TruthSpec::default());
                &default_truth
            }
        };
        let ts = tspan.get_ref();
        let relative = |field: &str, v: f64| {
            if v.is_finite() && v.abs() <= 0.05 {
                Ok(v)
            } else {
                Err(self.toml_err(
                    tspan,
                    field,
                    format!("must be a relative error within +-0.05, got {v}"),
                ))
            }
        };
        let slip_sigma = ts.slip_sigma.unwrap_or(1.25 * odometry.slip_sigma);
        if !(slip_sigma.is_finite() && (0.0..0.2).contains(&slip_sigma)) {
            return Err(self.toml_err(tspan, "truth.slip_sigma", "must be in [0, 0.2)"));
        }
        let bearing_sigma = ts
            .bearing_sigma_deg
            .map_or(1.2 * scanner.bearing_sigma, f64::to_radians);
        if !(bearing_sigma.is_finite() && (0.0..5f64.to_radians()).contains(&bearing_sigma)) {
            return Err(self.toml_err(
                tspan,
                "truth.bearing_sigma_deg",
                "must be in [0, 5) degrees",
            ));
        }
        let track = (left_wheel.position.y - right_wheel.position.y).abs();
        Ok(RobotTruth {
            left_wheel_radius: left_wheel.radius
                * (1.0 + relative("truth.left_wheel_radius_error", ts.left_wheel_radius_error)?),
            right_wheel_radius: right_wheel.radius
                * (1.0
                    + relative(
                        "truth.right_wheel_radius_error",
                        ts.right_wheel_radius_error,
                    )?),
            track: track * (1.0 + relative("truth.track_error", ts.track_error)?),
            slip_sigma,
            bearing_sigma,
            camera_model,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_robot_loads() {
        let r = Robot::load(&Robot::default_path()).expect("default robot");
        // The true robot differs from the nominal one by a realistic mismatch.
        assert!((r.truth.left_wheel_radius / r.left_wheel.radius - 1.002).abs() < 1e-9);
        assert!((r.truth.track / r.track() - 1.003).abs() < 1e-9);
        assert!(r.truth.bearing_sigma > r.localiser.bearing_sigma);
        assert!((r.track() - 0.58).abs() < 1e-9);
        assert!((r.wheel_radius() - 0.1).abs() < 1e-9);
        assert!((r.cameras.baseline - 0.3).abs() < 1e-9);
        assert_eq!(r.casters.len(), 2);
        assert_eq!(r.body.len(), 1);
        // Optical axis of the left camera looks forward and slightly down.
        let z = r.cameras.robot_from_left.rotation * Vector3::z();
        assert!(z.x > 0.95 && z.z < -0.1, "{z:?}");
        assert!((r.localiser.position.z - 1.47).abs() < 1e-9);
    }
}
