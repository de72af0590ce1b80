//! The stereo camera as a sensor: renders the pair at the robot's true pose (through the true,
//! possibly miscalibrated, rig and this frame's mast vibration), degrades the images with the
//! camera model, and hands on gray images only. The render's truth (depth, ids, the true camera
//! poses) stays in [`StereoCapture`] for evaluation and the recorder.

use nalgebra::Isometry3;

use super::camera::CameraModel;
use super::noise::{Noise, stream};
use crate::math::Pose2;
use crate::observation::StereoImages;
use crate::render::{RenderError, Renderer, View};
use crate::robot::{Intrinsics, Robot};
use crate::sim::Sim;
use crate::world::{Solid, World};

/// One captured frame with its truth, for evaluation and recording only.
#[derive(Debug, Clone)]
pub struct StereoCapture {
    /// Sim time of the capture, seconds.
    pub time: f64,
    /// The images as the stack receives them.
    pub images: StereoImages,
    /// The render before degradation, with depth and ids.
    pub left: View,
    /// The right camera's render before degradation.
    pub right: View,
    /// The true pose of the world in the left optical frame at capture time.
    pub left_from_world: Isometry3<f64>,
    /// The true pose of the world in the right optical frame at capture time.
    pub right_from_world: Isometry3<f64>,
    /// Movers at capture time, then the boxes put into the running world: (instance id, solid,
    /// pose).
    pub movers: Vec<(u32, Solid, Pose2)>,
}

/// The simulated stereo pair: renders both cameras from the robot's true pose, then applies the
/// camera model (noise, blur, vibration, calibration error).
pub struct StereoCamera {
    renderer: Renderer,
    model: CameraModel,
    /// The intrinsics the images are truly rendered with (the calibrated ones with the camera
    /// model's focal error; the calibrated ones when ideal).
    pub true_intrinsics: Intrinsics,
    robot_from_left: Isometry3<f64>,
    robot_from_right: Isometry3<f64>,
    noise_left: Noise,
    noise_right: Noise,
    vibration: Noise,
    /// The pair begun and not yet finished: what it was exposed at.
    exposed: Option<Exposure>,
}

/// What a pair is exposed at: the sim's time and step, the true camera poses, the movers.
struct Exposure {
    time: f64,
    step: u64,
    left_from_world: Isometry3<f64>,
    right_from_world: Isometry3<f64>,
    movers: Vec<(u32, Solid, Pose2)>,
}

impl StereoCamera {
    /// `ideal` switches the whole camera model off (truth tests).
    pub fn new(
        world: &World,
        robot: &Robot,
        seed: u64,
        ideal: bool,
    ) -> Result<StereoCamera, RenderError> {
        let model = if ideal {
            CameraModel::ideal()
        } else {
            robot.truth.camera_model.clone()
        };
        let (k, l, r) = model.true_rig(&robot.cameras);
        Ok(StereoCamera {
            renderer: Renderer::new(world, &k, 2)?,
            model,
            true_intrinsics: k,
            robot_from_left: l,
            robot_from_right: r,
            noise_left: Noise::new(seed, stream::CAMERA_LEFT),
            noise_right: Noise::new(seed, stream::CAMERA_RIGHT),
            vibration: Noise::new(seed, stream::VIBRATION),
            exposed: None,
        })
    }

    /// Name of the graphics adapter the renderer runs on.
    pub fn adapter(&self) -> &str {
        self.renderer.adapter()
    }

    /// Render and degrade one pair; `truth` asks for depth and ids as well (recording, `agv
    /// render`), which costs a readback of 8 more bytes a pixel.
    pub fn capture(&mut self, sim: &Sim, truth: bool) -> Result<StereoCapture, RenderError> {
        self.begin(sim, truth)?;
        self.finish()?
            .ok_or_else(|| RenderError::Device("no pair was begun".into()))
    }

    /// Expose the pair of [`StereoCamera::capture`] at the sim's present state and return while
    /// it renders: the simulation may go on meanwhile, [`StereoCamera::finish`] gives the pair
    /// as it was at this moment. One at a time.
    pub fn begin(&mut self, sim: &Sim, truth: bool) -> Result<(), RenderError> {
        let world_from_robot = sim.world_from_robot();
        // The mast shakes both cameras together, about the left one.
        let shake = Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            self.model.shake(&mut self.vibration),
        );
        let world_from_left = world_from_robot * self.robot_from_left * shake;
        let world_from_right =
            world_from_left * (self.robot_from_left.inverse() * self.robot_from_right);
        let left_from_world = world_from_left.inverse();
        let right_from_world = world_from_right.inverse();
        // The movers where they are now, then the boxes put in while running (drawn with the
        // movers, after them in thing order, so the renderer gives each its thing's id).
        let added = sim.added().iter().map(|&i| {
            let s = &sim.things[i].solid;
            (i, Pose2::new(s.center[0], s.center[1], s.yaw))
        });
        let movers: Vec<(u32, Solid, Pose2)> = sim
            .mover_poses()
            .into_iter()
            .chain(added)
            .map(|(i, p)| {
                (
                    crate::render::mesh::thing_id(i),
                    sim.things[i].solid.clone(),
                    p,
                )
            })
            .collect();
        let placed: Vec<(Solid, Pose2)> = movers.iter().map(|(_, s, p)| (s.clone(), *p)).collect();
        self.renderer
            .begin(&[left_from_world, right_from_world], &placed, truth)?;
        self.exposed = Some(Exposure {
            time: sim.time(),
            step: sim.step_index(),
            left_from_world,
            right_from_world,
            movers,
        });
        Ok(())
    }

    /// The pair begun last, rendered and degraded, waiting for its render; None if none is
    /// outstanding.
    pub fn finish(&mut self) -> Result<Option<StereoCapture>, RenderError> {
        let Some(e) = self.exposed.take() else {
            return Ok(None);
        };
        let mut views = self.renderer.finish()?;
        let right = views
            .pop()
            .ok_or_else(|| RenderError::Device("no right view".into()))?;
        let left = views
            .pop()
            .ok_or_else(|| RenderError::Device("no left view".into()))?;
        let (w, h) = (left.width as usize, left.height as usize);
        let mut gl = left.gray.clone();
        let mut gr = right.gray.clone();
        self.model.degrade(&mut gl, w, h, &mut self.noise_left);
        self.model.degrade(&mut gr, w, h, &mut self.noise_right);
        Ok(Some(StereoCapture {
            time: e.time,
            images: StereoImages {
                step: e.step,
                width: left.width,
                height: left.height,
                left: gl,
                right: gr,
            },
            left,
            right,
            left_from_world: e.left_from_world,
            right_from_world: e.right_from_world,
            movers: e.movers,
        }))
    }
}
