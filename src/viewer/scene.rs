//! The 3-D world view: the project's own renderer (the one the cameras use) from a free orbit
//! camera, with the robot drawn as its chassis and mast boxes at its true pose, the movers and
//! the boxes dropped while running. The gray image goes to egui as a texture.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::math::Pose2;
use crate::render::{RenderError, Renderer};
use crate::robot::{Intrinsics, Robot};
use crate::world::{BoxKind, Solid, SolidKind, World};

/// An orbit camera round a target point on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Angle round the vertical from +x, radians (from the robot's heading while following:
    /// π is behind it).
    pub yaw: f64,
    /// Elevation above the floor's plane, radians.
    pub pitch: f64,
    /// Distance from the target, metres.
    pub distance: f64,
    /// Follow the robot (the target is its true position) or stay where it was left.
    pub follow: bool,
    /// The point looked at, world metres (with `follow`, the robot's position).
    pub target: [f64; 3],
}

impl Default for Orbit {
    fn default() -> Self {
        Orbit {
            yaw: std::f64::consts::PI,
            pitch: 0.5,
            distance: 6.0,
            follow: true,
            target: [0.0, 0.0, 0.4],
        }
    }
}

impl Orbit {
    /// The camera's pose as `camera_from_world` in the renderer's optical frame (x right, y
    /// down, z forward).
    pub fn camera_from_world(&self) -> Isometry3<f64> {
        let t = Point3::from(self.target);
        let pitch = self.pitch.clamp(0.05, 1.5);
        let eye = t + Vector3::new(
            self.distance * pitch.cos() * self.yaw.cos(),
            self.distance * pitch.cos() * self.yaw.sin(),
            self.distance * pitch.sin(),
        );
        // look_at_rh gives a view looking down -z with y up; the optical frame looks down +z
        // with y down: turn it half round x.
        let view = Isometry3::look_at_rh(&eye, &t, &Vector3::z());
        let flip = Isometry3::rotation(Vector3::new(std::f64::consts::PI, 0.0, 0.0));
        flip * view
    }
}

/// The 3-D view's renderer.
pub struct Scene {
    renderer: Renderer,
    /// The robot's boxes in its own frame: (centre, half extents).
    robot_boxes: Vec<([f64; 3], [f64; 3])>,
    /// Image size, pixels.
    pub size: [u32; 2],
}

/// A pinhole of `width` x `height` with a 60 degree horizontal field of view.
fn intrinsics(width: u32, height: u32) -> Intrinsics {
    let f = 0.5 * width as f64 / (30f64).to_radians().tan();
    Intrinsics {
        width,
        height,
        fx: f,
        fy: f,
        cx: 0.5 * width as f64,
        cy: 0.5 * height as f64,
    }
}

impl Scene {
    /// A renderer for `world` (its fixed things; the movers and the robot are drawn each frame).
    pub fn new(
        world: &World,
        robot: &Robot,
        width: u32,
        height: u32,
    ) -> Result<Scene, RenderError> {
        let k = intrinsics(width, height);
        let renderer = Renderer::new(world, &k, 1)?;
        let robot_boxes = std::iter::once(&robot.chassis)
            .chain(&robot.body)
            .map(|b| {
                (
                    [b.center.x, b.center.y, b.center.z],
                    [b.half.x, b.half.y, b.half.z],
                )
            })
            .collect();
        Ok(Scene {
            renderer,
            robot_boxes,
            size: [width, height],
        })
    }

    /// Render the view: the robot at `robot`, the movers where they are, and `added` (boxes
    /// not in the renderer's fixed scene). Returns the gray image, row-major.
    pub fn render(
        &mut self,
        orbit: &Orbit,
        robot: &Pose2,
        movers: &[(Solid, Pose2)],
        added: &[Solid],
    ) -> Result<Vec<u8>, RenderError> {
        let mut dynamic: Vec<(Solid, Pose2)> = movers.to_vec();
        dynamic.extend(
            added
                .iter()
                .map(|s| (s.clone(), Pose2::new(s.center[0], s.center[1], s.yaw))),
        );
        for (c, h) in &self.robot_boxes {
            let at = robot.transform_point([c[0], c[1]]);
            let s = Solid {
                kind: SolidKind::Box(BoxKind::Trolley),
                center: [at[0], at[1], c[2]],
                half: *h,
                yaw: robot.yaw,
                material: "metal".into(),
            };
            dynamic.push((s, Pose2::new(at[0], at[1], robot.yaw)));
        }
        let views = self
            .renderer
            .render_with(&[orbit.camera_from_world()], &dynamic, false)?;
        views
            .into_iter()
            .next()
            .map(|v| v.gray)
            .ok_or_else(|| RenderError::Device("the 3-D view rendered no image".into()))
    }
}
