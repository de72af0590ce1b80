//! The navigation stack's one entry point. It is built from what the robot may know (the factory
//! model, its own calibration, the mission and an operator's guess of where it starts) and is fed
//! [`Observation`]s, which hold measurements only. There is no path from truth into here.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::localise::Ekf;
use crate::math::Pose2;
use crate::nav::costmap::{Integration, SeenPoint};
use crate::nav::{NavStatus, Navigator};
use crate::perception::ObstacleSources;
use crate::perception::corners;
use crate::perception::droid::{
    Droid, DroidParams, DroidStats, Pinhole, StereoSeed, Surface, SurfaceParams, Track,
};
use crate::perception::flow::{self, EdgeFlow, FlowField, FlowParams};
use crate::perception::stereo::{Rectified, SparseStereo, StereoFrame};
use crate::robot::RobotModel;
use crate::sensors::{Observation, StereoImages};
use crate::world::{FactoryModel, Mission};

/// Localised once the 1-sigma position uncertainty is below this (metres)...
const LOCALISED_POS_SIGMA: f64 = 0.01;
/// ... and the heading uncertainty below this (radians).
const LOCALISED_YAW_SIGMA: f64 = 0.2 * std::f64::consts::PI / 180.0;
/// ... both held for this long (seconds) before the robot moves: the first few bearings shrink the
/// covariance faster than the linearised filter converges from a rough start guess.
const LOCALISED_HOLD: f64 = 0.5;
/// Lost again if either grows past this many times the threshold.
const LOST_FACTOR: f64 = 8.0;

/// What the stack decided at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Wheel motor targets, rad/s.
    pub left: f64,
    pub right: f64,
}

/// The vision stage of the stack: sparse stereo on each pair and DROID on the left camera
/// (seed §4), each placed in the world with the localiser's pose and folded into the
/// navigator's obstacle layer as the robot file's `obstacle_sources` say; and the edge-based
/// optic flow of the left camera from one pair to the next (seed §6), for the recording so far
/// (time to contact will use it).
pub struct Vision {
    pub stereo: SparseStereo,
    /// The optic flow, if the robot file asks for it.
    pub flow: Option<EdgeFlow>,
    /// DROID, if it is an obstacle source.
    pub droid: Option<Droid>,
    pub surface_params: SurfaceParams,
    pub sources: ObstacleSources,
    /// Milliseconds of the last frame's stereo (or, with stereo matching off, corner), flow and
    /// DROID stages.
    pub stage_ms: [f64; 3],
    robot_from_left: Isometry3<f64>,
    /// The last frame processed, for the recorder.
    pub last: Option<VisionFrame>,
    /// Frames processed.
    pub frames: u64,
}

/// One processed stereo frame, in the stack's own estimate of the world.
#[derive(Debug, Clone)]
pub struct VisionFrame {
    pub step: u64,
    pub frame: StereoFrame,
    /// The estimated world pose of the left camera when the pair was taken.
    pub world_from_left: Isometry3<f64>,
    /// The points of `frame.points` in the world frame.
    pub world_points: Vec<[f64; 3]>,
    /// What they did to the obstacle layer (nothing while the robot is not localised).
    pub integration: Integration,
    /// The left camera's optic flow from the previous pair to this one (None for the first, or
    /// with flow off).
    pub flow: Option<FlowField>,
    /// DROID's state after this frame (None with DROID off, or while the robot is not
    /// localised).
    pub droid: Option<DroidFrame>,
}

/// DROID after one frame, for the recorder and the run's figures.
#[derive(Debug, Clone)]
pub struct DroidFrame {
    pub tracks: Vec<Track>,
    pub surface: Surface,
    pub stats: DroidStats,
    /// Its points that went to the obstacle layer as obstacles and as floor.
    pub obstacle_points: usize,
    pub floor_points: usize,
}

impl Vision {
    fn new(robot: &RobotModel) -> Vision {
        let p = &robot.perception;
        let k = &robot.cameras.intrinsics;
        let rect = Rectified {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            baseline: robot.cameras.baseline,
        };
        // The robot file was validated, so the name is known; Harris is the fallback all the same.
        let detector = corners::by_name(&p.detector, p.max_corners)
            .or_else(|| corners::by_name("harris", p.max_corners))
            .unwrap_or_else(|| unreachable!("harris is always a detector"));
        let flow = p.flow.as_deref().and_then(|m| {
            Some(EdgeFlow::new(
                FlowParams::default(),
                corners::by_name(&p.detector, p.max_corners)?,
                flow::method_by_name(m)?,
            ))
        });
        let droid = p.sources.droid.then(|| {
            Droid::new(DroidParams::default(), Pinhole::from(&rect))
                .unwrap_or_else(|e| unreachable!("the default DROID parameters are valid: {e}"))
        });
        Vision {
            flow,
            droid,
            surface_params: SurfaceParams::default(),
            sources: p.sources,
            stage_ms: [0.0; 3],
            stereo: SparseStereo::new(detector, p.stereo.clone(), rect),
            robot_from_left: robot.cameras.robot_from_left,
            last: None,
            frames: 0,
        }
    }

    fn process(&mut self, img: &StereoImages, pose: &Pose2, nav: Option<&mut Navigator>) {
        let t0 = std::time::Instant::now();
        let (w, h) = (img.width as usize, img.height as usize);
        let processed = if self.sources.stereo {
            self.stereo.process_u8(w, h, &img.left, &img.right)
        } else {
            self.stereo.process_left_u8(w, h, &img.left)
        };
        let Ok(frame) = processed else {
            // A camera that delivers a malformed pair gives no evidence this frame.
            if let Some(f) = self.flow.as_mut() {
                f.reset();
            }
            if let Some(d) = self.droid.as_mut() {
                d.reset();
            }
            return;
        };
        let t1 = std::time::Instant::now();
        // The flow from the last pair's left image, with this one's corners from the stereo
        // stage. A frame the flow cannot take (a size change) restarts its sequence.
        let flow = self.flow.as_mut().and_then(|f| {
            match f.push(self.stereo.left_image(), Some(frame.left_corners.clone())) {
                Ok(field) => field,
                Err(_) => {
                    f.reset();
                    None
                }
            }
        });
        let t2 = std::time::Instant::now();
        let world_from_robot = Isometry3::new(
            Vector3::new(pose.x, pose.y, 0.0),
            Vector3::new(0.0, 0.0, pose.yaw),
        );
        let world_from_left = world_from_robot * self.robot_from_left;
        let rot = world_from_left.rotation.to_rotation_matrix();
        let mut world_points = Vec::with_capacity(frame.points.len());
        let mut seen = Vec::with_capacity(frame.points.len());
        for sp in &frame.points {
            let q = world_from_left * Point3::from(sp.p);
            world_points.push([q.x, q.y, q.z]);
            if !self.sources.stereo {
                continue;
            }
            // Floor-plane uncertainty: the largest spread of the world-frame covariance in x, y.
            let c = rot.matrix() * sp.cov * rot.matrix().transpose();
            let sigma = c[(0, 0)].max(c[(1, 1)]).sqrt();
            seen.push(SeenPoint {
                p: [q.x, q.y, q.z],
                sigma,
            });
        }
        // DROID, only on a localised pose (it places its points with it); a lost pose forgets
        // them.
        let localised = nav.is_some();
        let droid = match self.droid.as_mut() {
            Some(d) if localised => {
                let seeds: Vec<StereoSeed> = StereoSeed::from_frame(&frame);
                let stats = *d.step(
                    self.stereo.left_image(),
                    &frame.left_corners,
                    &world_from_left,
                    &seeds,
                );
                let t = world_from_left.translation.vector;
                let fwd = world_from_left.rotation * Vector3::z();
                let surface = Surface::build(
                    d.tracks(),
                    [t.x, t.y, t.z],
                    [fwd.x, fwd.y, fwd.z],
                    &self.surface_params,
                );
                let (mut obstacle_points, mut floor_points) = (0, 0);
                for (list, count) in [
                    (
                        surface.obstacle_vertices(&self.surface_params),
                        &mut obstacle_points,
                    ),
                    (surface.drivable_vertices(), &mut floor_points),
                ] {
                    for i in list {
                        let v = &surface.vertices[i];
                        seen.push(SeenPoint {
                            p: v.p,
                            sigma: v.sigma,
                        });
                        *count += 1;
                    }
                }
                Some(DroidFrame {
                    tracks: d.tracks().to_vec(),
                    surface,
                    stats,
                    obstacle_points,
                    floor_points,
                })
            }
            Some(d) => {
                d.reset();
                None
            }
            None => None,
        };
        self.stage_ms = [
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            t2.elapsed().as_secs_f64() * 1e3,
        ];
        self.frames += 1;
        let t = world_from_left.translation.vector;
        let left_from_world = world_from_left.inverse();
        let g = self.stereo.geometry;
        let (w, h) = (w as f64, h as f64);
        let range = nav
            .as_ref()
            .map_or(0.0, |n| n.map.obstacles.params.max_range);
        // In view: in front of the camera between the nearest depth it can match and the mapping
        // range, and inside the image by a margin of the correlation window.
        let in_view = |p: [f64; 3]| {
            let c = left_from_world * Point3::new(p[0], p[1], p[2]);
            if c.z < 1.0 || c.z > range {
                return false;
            }
            let (u, v) = (g.fx * c.x / c.z + g.cx, g.fy * c.y / c.z + g.cy);
            u > 10.0 && v > 10.0 && u < w - 10.0 && v < h - 10.0
        };
        let integration = match nav {
            Some(n) => n.map.integrate([t.x, t.y, t.z], &seen, &in_view),
            None => Integration::default(),
        };
        self.last = Some(VisionFrame {
            step: img.step,
            frame,
            world_from_left,
            world_points,
            integration,
            flow,
            droid,
        });
    }
}

pub struct Stack {
    pub ekf: Ekf,
    pub nav: Navigator,
    pub vision: Vision,
    pub localised: bool,
    /// Since when the uncertainty has been below the thresholds while not yet localised.
    converged_since: Option<f64>,
    last_time: Option<f64>,
    control_dt: f64,
}

impl Stack {
    pub fn new(
        factory: &FactoryModel,
        robot: &RobotModel,
        mission: &Mission,
        start_guess: Pose2,
        guess_sigma: [f64; 2],
        step_hz: f64,
    ) -> Stack {
        Stack {
            ekf: Ekf::new(robot, &factory.targets, start_guess, guess_sigma, step_hz),
            nav: Navigator::new(factory, robot, mission),
            vision: Vision::new(robot),
            localised: false,
            converged_since: None,
            last_time: None,
            control_dt: 1.0 / robot.control.rate_hz,
        }
    }

    pub fn tick(&mut self, obs: &Observation) -> Command {
        let dt = self
            .last_time
            .map_or(self.control_dt, |t| (obs.time - t).max(1e-6));
        self.last_time = Some(obs.time);
        self.ekf.process(&obs.odometry, &obs.bearings);
        let (sp, sy) = self.ekf.sigmas();
        if self.localised {
            if sp > LOST_FACTOR * LOCALISED_POS_SIGMA || sy > LOST_FACTOR * LOCALISED_YAW_SIGMA {
                self.localised = false;
                self.converged_since = None;
            }
        } else if self.ekf.initialised && sp < LOCALISED_POS_SIGMA && sy < LOCALISED_YAW_SIGMA {
            let since = *self.converged_since.get_or_insert(obs.time);
            self.localised = obs.time - since >= LOCALISED_HOLD;
        } else {
            self.converged_since = None;
        }
        if let Some(img) = &obs.stereo {
            // Only a localised pose may place evidence in the map.
            let pose = self.ekf.pose();
            let nav = self.localised.then_some(&mut self.nav);
            self.vision.process(img, &pose, nav);
        }
        let (left, right) = self
            .nav
            .tick(&self.ekf.pose(), self.localised, obs.time, dt);
        Command { left, right }
    }

    pub fn estimate(&self) -> Pose2 {
        self.ekf.pose()
    }

    pub fn status(&self) -> &NavStatus {
        &self.nav.status
    }
}
