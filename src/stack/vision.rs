//! The stack's vision stage: sparse stereo and DROID (seed §4) on each pair, and the edge-based
//! optic flow of the left camera (seed §6). It returns what it saw, placed in the world with the
//! localiser's pose; the stack folds that evidence into the navigator's map once the frame's
//! processing latency has passed. Vision never touches the map itself.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::math::Pose2;
use crate::nav::costmap::{Integration, SeenPoint};
use crate::nav::reflex::Sighting;
use crate::observation::StereoImages;
use crate::perception::ObstacleSources;
use crate::perception::droid::{
    Droid, DroidParams, DroidStats, Pinhole, StereoSeed, Surface, SurfaceParams, Track,
};
use crate::perception::flow::{EdgeFlow, FlowField, FlowParams, FlowStepTimes};
use crate::perception::image::ImageF32;
use crate::perception::motion::{
    MotionParams, ObjectTrack, ObjectTracker, Segmentation, TrackerParams, segment,
};
use crate::perception::observables::{Observables, ObservablesFrame, Rays};
use crate::perception::rectification::SelfCalibration;
use crate::perception::stereo::{Rectified, SparseStereo, StereoFrame, StereoPoint};
use crate::perception::ttc::{Focal, TimeToContact, TtcFrame, TtcParams};
use crate::robot::RobotModel;

/// Wall milliseconds of one frame's vision stages: figures, not results.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Corners of both images, matching and triangulation (or, with stereo matching off, the
    /// left image's corners alone).
    pub stereo_ms: f64,
    /// The optic flow from the last pair's left image to this one.
    pub flow_ms: f64,
    /// The processor time of the flow's thread in that, where the system tells it (Linux): the
    /// flow's own work, without the time it waited for a core that other threads (the render's,
    /// the stereo's) held.
    pub flow_cpu_ms: Option<f64>,
    /// DROID with its surface.
    pub droid_ms: f64,
    /// Time to contact on the flow.
    pub ttc_ms: f64,
    /// The observables pipeline (floor, classification, tracks, distances).
    pub observables_ms: f64,
    /// The flow's own steps.
    pub flow_steps: FlowStepTimes,
}

/// What a frame gives the map: points in the world seen from the left camera, to be folded in
/// with [`crate::nav::costmap::Costmap::integrate`] once the frame's latency has passed.
#[derive(Debug, Clone)]
pub struct Evidence {
    /// The physics step the pair was taken at.
    pub step: u64,
    /// The estimated world pose of the left optical frame (x right, y down, z forward) when the
    /// pair was taken.
    pub world_from_left: Isometry3<f64>,
    /// The perceived points in the world frame, for the obstacle layer and the collision
    /// monitor.
    pub points: Vec<SeenPoint>,
    /// How many of `points`, from the first, are stereo's (DROID's follow them): each frame's
    /// stereo is measured afresh, where DROID's depths converge over frames, so only stereo's
    /// show what comes at the robot by advancing (`nav::yielding::Approach`).
    pub stereo_points: usize,
    /// Where the moving objects are (floor centre, radius; world metres), with `[yielding]
    /// enabled`: the points within them are kept out of the static obstacle layer, where they
    /// would leave a trail. The collision monitor still gets them.
    pub moving: Vec<([f64; 2], f64)>,
    /// The image's size, pixels.
    pub width: u32,
    /// The image's height, pixels.
    pub height: u32,
}

/// The vision stage of the stack: sparse stereo on each pair and DROID on the left camera
/// (seed §4), each placed in the world with the localiser's pose and folded into the
/// navigator's obstacle layer as the robot file's `obstacle_sources` say; and the edge-based
/// optic flow of the left camera from one pair to the next (seed §6), for the recording so far
/// (time to contact will use it).
pub struct Vision {
    /// Corners, stereo matching and triangulation.
    pub stereo: SparseStereo,
    /// The optic flow, if the robot file asks for it.
    pub flow: Option<EdgeFlow>,
    /// The left image as the flow's thread reads it.
    flow_left: ImageF32,
    /// DROID, if it is an obstacle source.
    pub droid: Option<Droid>,
    /// Time to contact on the flow (with the flow).
    pub ttc: Option<TimeToContact>,
    /// The observables pipeline, if it is an obstacle source.
    pub observables: Option<Observables>,
    /// The reflex's corridor and the camera's nominal intrinsics, to place what approaches.
    corridor: Corridor,
    /// Parameters of DROID's drivable-surface estimate.
    pub surface_params: SurfaceParams,
    /// What feeds the obstacle layer.
    pub sources: ObstacleSources,
    robot_from_left: Isometry3<f64>,
    /// Frames processed.
    pub frames: u64,
    /// What moves: the segmentation's thresholds and the objects followed over frames.
    pub motion: MotionParams,
    /// How moving objects are acted on (here: kept out of the static evidence).
    pub yielding: crate::nav::yielding::YieldParams,
    /// The factory's solids (what the robot's map holds) and how near a point must be to one
    /// to be explained by it: a corner "moving" on a known wall or rack is where a mover's
    /// outline crosses it (it takes the wall's depth and moves with the outline).
    known: Vec<crate::world::Solid>,
    explained_within: f64,
    /// The moving objects followed over frames.
    pub objects: ObjectTracker,
    /// The last localised frame's stereo points by their left corner, and the left camera's
    /// pose then, for the next frame's motion segmentation.
    earlier: Option<EarlierFrame>,
    /// Seconds of frames processed (the sum of their spacing), the tracker's clock.
    clock: f64,
    /// The calibrated rectified left camera.
    rect: Rectified,
}

/// The fastest a factory's movers go (people walking briskly), m/s: how far a cluster seen at
/// the earlier frame may have moved by this one.
const MOVER_TOP_SPEED: f64 = 1.5;

/// A frame's stereo points by their left corner's position, and the left camera's pose then.
type EarlierFrame = (Vec<([f32; 2], StereoPoint)>, Isometry3<f64>);

/// One processed stereo frame, in the stack's own estimate of the world.
#[derive(Debug, Clone)]
pub struct VisionFrame {
    /// The physics step the pair was taken at.
    pub step: u64,
    /// Corners, matches and points of the pair.
    pub frame: StereoFrame,
    /// The estimated world pose of the left camera when the pair was taken.
    pub world_from_left: Isometry3<f64>,
    /// The points of `frame.points` in the world frame.
    pub world_points: Vec<[f64; 3]>,
    /// What this frame's evidence did to the obstacle layer, once folded in (after the
    /// latency; None before, and while the robot is not localised).
    pub integration: Option<Integration>,
    /// The left camera's optic flow from the previous pair to this one (None for the first, or
    /// with flow off).
    pub flow: Option<FlowField>,
    /// DROID's state after this frame (None with DROID off, or while the robot is not
    /// localised).
    pub droid: Option<DroidFrame>,
    /// Time to contact of the flow's regions (None without flow).
    pub ttc: Option<TtcFrame>,
    /// The observables pipeline's frame (None when it is not a source, or while the robot is
    /// not localised).
    pub observables: Option<ObservablesFrame>,
    /// What approaches in the robot's corridor with its time to contact, for the reflex (after
    /// the frame's latency).
    pub sightings: Vec<Sighting>,
    /// Seconds between the flow's two frames (a time to contact in frames times this is seconds).
    pub frame_dt: f64,
    /// What moves by itself between the previous frame and this one (None without flow, or
    /// while the robot is not localised). Measured and recorded; not yet acted on (its false
    /// objects are too many to drop their points from the map: see the README).
    pub motion: Option<Segmentation>,
    /// The moving objects followed over frames, after this one.
    pub objects: Vec<ObjectTrack>,
    /// Every point this frame gives the map (world frame, metres), floor and obstacle, as in
    /// its evidence; empty while the robot is not localised.
    pub placed: Vec<[f64; 3]>,
    /// Wall time of each stage.
    pub times: StageTimes,
}

/// DROID after one frame, for the recorder and the run's figures.
#[derive(Debug, Clone)]
pub struct DroidFrame {
    /// DROID's points after the frame.
    pub tracks: Vec<Track>,
    /// The surface DROID's points span, with its drivable facets.
    pub surface: Surface,
    /// What the frame did to DROID's point set.
    pub stats: DroidStats,
    /// Its points that went to the obstacle layer as obstacles and as floor.
    pub obstacle_points: usize,
    /// Of those, the ones sent as floor.
    pub floor_points: usize,
}

impl Vision {
    pub(super) fn new(factory: &crate::world::FactoryModel, robot: &RobotModel) -> Vision {
        let p = &robot.perception;
        let k = &robot.cameras.intrinsics;
        let rect = Rectified {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            baseline: robot.cameras.baseline,
        };
        let detector = p.detector.build(p.max_corners);
        let flow = p.flow.map(|m| {
            EdgeFlow::new(
                FlowParams::default(),
                p.detector.build(p.max_corners),
                m.build(),
            )
        });
        let droid = p.sources.droid.then(|| {
            Droid::new(DroidParams::default(), Pinhole::from(&rect))
                .unwrap_or_else(|e| unreachable!("the default DROID parameters are valid: {e}"))
        });
        let observables = p.sources.observables.then(|| {
            let params = p.observables.clone();
            let rays = Rays {
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
            };
            Observables::new(params, rays).unwrap_or_else(|e| {
                unreachable!("the observables parameters from a validated robot are valid: {e}")
            })
        });
        let (xmin, xmax, _) = robot.footprint();
        let corridor = Corridor {
            focal: Focal {
                f: k.fx,
                cx: k.cx,
                cy: k.cy,
            },
            fy: k.fy,
            front: xmax,
            back: xmin,
            min_height: robot.reflex.min_height,
            assumed_closing: robot.control.max_speed,
        };
        Vision {
            ttc: flow
                .is_some()
                .then(|| TimeToContact::new(TtcParams::default())),
            corridor,
            flow,
            flow_left: ImageF32::new(1, 1),
            droid,
            observables,
            surface_params: SurfaceParams::default(),
            sources: p.sources,
            stereo: {
                let mut s = SparseStereo::new(detector, p.stereo.clone(), rect);
                s.self_calibration = p.self_calibration.clone().map(|params| {
                    SelfCalibration::new(
                        params,
                        k.fx,
                        k.fy,
                        k.cx,
                        k.cy,
                        k.width as usize,
                        k.height as usize,
                    )
                    .unwrap_or_else(|e| {
                        unreachable!(
                            "the rectification parameters from a validated robot are valid: {e}"
                        )
                    })
                });
                s
            },
            robot_from_left: robot.cameras.robot_from_left,
            frames: 0,
            motion: MotionParams::default(),
            yielding: robot.yielding.clone(),
            known: factory.solids.clone(),
            explained_within: p.obstacles.explained_within,
            objects: ObjectTracker::new(TrackerParams::default()),
            earlier: None,
            clock: 0.0,
            rect,
        }
    }

    /// Process one pair with the localiser's pose at the tick it arrived. With `localised`
    /// false the frame still runs (corners, matches, flow) but DROID forgets its points and no
    /// evidence is returned: only a localised pose may place evidence in the map.
    pub(super) fn process(
        &mut self,
        img: &StereoImages,
        pose: &Pose2,
        localised: bool,
        motion: FrameMotion,
    ) -> Option<(VisionFrame, Option<Evidence>)> {
        let t0 = std::time::Instant::now();
        let (w, h) = (img.width as usize, img.height as usize);
        let both = self.sources.stereo || self.sources.observables;
        // The flow from the last pair's left image to this one needs only the last pair's
        // corners: it runs on a thread of its own beside this pair's corners and matching, and
        // is given this pair's corners afterwards. Each result is what it would be one after
        // the other, whichever finishes first.
        let (stereo, flow, flow_left) = (&mut self.stereo, &mut self.flow, &mut self.flow_left);
        let (processed, stereo_time, flowed) = std::thread::scope(|s| {
            let job = flow.as_mut().map(|f| {
                s.spawn(move || {
                    let t = std::time::Instant::now();
                    let cpu = thread_cpu_ns();
                    let field = match flow_left.fill_from_u8(w, h, &img.left) {
                        Ok(()) => f.push_frame(flow_left).ok(),
                        Err(_) => None,
                    };
                    let cpu = cpu.zip(thread_cpu_ns()).map(|(a, b)| b.saturating_sub(a));
                    (field, t.elapsed(), cpu)
                })
            });
            let processed = if both {
                stereo.process_u8(w, h, &img.left, &img.right)
            } else {
                stereo.process_left_u8(w, h, &img.left)
            };
            let stereo_time = t0.elapsed();
            let flowed = job.map(|j| j.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
            (processed, stereo_time, flowed)
        });
        let Ok(frame) = processed else {
            // A camera that delivers a malformed pair gives no evidence this frame.
            if let Some(f) = self.flow.as_mut() {
                f.reset();
            }
            if let Some(d) = self.droid.as_mut() {
                d.reset();
            }
            if let Some(o) = self.observables.as_mut() {
                o.break_tracks();
            }
            return None;
        };
        // This pair's corners from the stereo stage, for the next frame's flow. A frame the
        // flow could not take (a size change) restarts its sequence.
        let (flow, flow_time, flow_cpu) = match (self.flow.as_mut(), flowed) {
            (Some(f), Some((Some(field), t, cpu))) => {
                f.give_corners(frame.left_corners.clone());
                (field, t, cpu)
            }
            (Some(f), Some((None, t, cpu))) => {
                f.reset();
                (None, t, cpu)
            }
            _ => (None, std::time::Duration::ZERO, None),
        };
        let t2 = std::time::Instant::now();
        let world_from_robot = Isometry3::new(
            Vector3::new(pose.x, pose.y, 0.0),
            Vector3::new(0.0, 0.0, pose.yaw),
        );
        let focal = self.corridor.focal;
        let ttc = self
            .ttc
            .as_mut()
            .and_then(|t| t.push(flow.as_ref(), Some(focal)));
        let sightings = ttc.as_ref().map_or_else(Vec::new, |t| {
            self.corridor
                .sightings(t, &self.robot_from_left, &world_from_robot, motion)
        });
        let t3 = std::time::Instant::now();
        let world_from_left = world_from_robot * self.robot_from_left;
        self.clock += motion.frame_dt;
        // What moves: the tracked corners against the static flow the localiser's motion and
        // the last frame's stereo depths predict.
        let segmentation = match (&flow, &self.earlier) {
            (Some(f), Some((points, world_from_earlier))) if localised => Some(segment(
                &f.corners,
                points,
                &(world_from_left.inverse() * world_from_earlier),
                world_from_earlier,
                &self.rect,
                &self.motion,
                &mut |from: &[(f32, f32)], guesses: &[(f32, f32)]| {
                    self.flow
                        .as_ref()
                        .map_or_else(Vec::new, |e| e.track_from(from, guesses))
                },
            )),
            _ => None,
        };
        // A corner on the factory's known surfaces does not move by itself: it is where a
        // mover's outline crosses the surface behind it.
        let mut segmentation = segmentation;
        if let Some(s) = segmentation.as_mut() {
            let (known, within) = (&self.known, self.explained_within);
            s.retain_moving(
                |c| {
                    !known
                        .iter()
                        .any(|k| k.distance_xy([c.world[0], c.world[1]]) <= within + 2.0 * c.sigma)
                },
                &self.motion,
            );
        }
        // The clusters' centroids are of the corners at the earlier frame: that is their time.
        let objects = match &segmentation {
            Some(s) => self
                .objects
                .update(self.clock - motion.frame_dt, &s.objects),
            None => {
                self.objects.reset();
                Vec::new()
            }
        };
        self.earlier = localised.then(|| {
            (
                frame
                    .matches
                    .iter()
                    .zip(&frame.points)
                    .map(|(m, p)| (m.left, *p))
                    .collect(),
                world_from_left,
            )
        });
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
        let stereo_points = seen.len();
        // DROID, only on a localised pose (it places its points with it); a lost pose forgets
        // them.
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
        let t4 = std::time::Instant::now();
        // Obstacles from observables, only on a localised pose (the camera's advance between
        // frames comes from it); a lost pose breaks the tracks.
        let observables = match self.observables.as_mut() {
            Some(o) if localised => {
                // A new rectification moves every disparity: the tracks' earlier ones are of
                // another pair.
                if frame.rectification_changed {
                    o.break_tracks();
                }
                let corners: Vec<[f32; 2]> =
                    frame.left_corners.iter().map(|c| [c.x, c.y]).collect();
                let f = o.step(
                    &corners,
                    &frame.matches,
                    flow.as_ref().map(|f| f.corners.as_slice()),
                    &world_from_left,
                );
                for pt in &f.points {
                    if let Some((w, sigma)) = pt.placed {
                        seen.push(SeenPoint { p: w, sigma });
                    }
                }
                Some(f)
            }
            Some(o) => {
                o.break_tracks();
                None
            }
            None => None,
        };
        let flow_steps = self
            .flow
            .as_ref()
            .map_or_else(FlowStepTimes::default, |f| f.stage_ms);
        let times = StageTimes {
            stereo_ms: stereo_time.as_secs_f64() * 1e3,
            flow_ms: flow_time.as_secs_f64() * 1e3,
            flow_cpu_ms: flow_cpu.map(|ns| ns as f64 * 1e-6),
            ttc_ms: (t3 - t2).as_secs_f64() * 1e3,
            droid_ms: (t4 - t3).as_secs_f64() * 1e3,
            observables_ms: t4.elapsed().as_secs_f64() * 1e3,
            flow_steps,
        };
        // What moves leaves no trail in the static layer: the points within the moving objects
        // (the confirmed tracks where they are now, this frame's clusters where they were a
        // frame ago, widened by the frame's motion) are kept out of it.
        let mut discs: Vec<([f64; 2], f64)> = Vec::new();
        if self.yielding.enabled
            && let Some(s) = &segmentation
        {
            let m = self.yielding.exclude_margin;
            discs.extend(objects.iter().map(|t| {
                let speed = t.velocity()[0].hypot(t.velocity()[1]);
                let r = t.radius.max(self.yielding.min_radius) + m + speed * motion.frame_dt;
                (t.predict_at(self.clock), r)
            }));
            discs.extend(s.objects.iter().map(|o| {
                (
                    o.centroid,
                    o.radius.max(self.yielding.min_radius) + m + MOVER_TOP_SPEED * motion.frame_dt,
                )
            }));
        }
        self.frames += 1;
        let placed = if localised {
            seen.iter().map(|s| s.p).collect()
        } else {
            Vec::new()
        };
        let evidence = localised.then_some(Evidence {
            step: img.step,
            world_from_left,
            points: seen,
            stereo_points,
            moving: discs,
            width: img.width,
            height: img.height,
        });
        Some((
            VisionFrame {
                step: img.step,
                frame,
                world_from_left,
                world_points,
                integration: None,
                flow,
                droid,
                ttc,
                observables,
                sightings,
                frame_dt: motion.frame_dt,
                motion: segmentation,
                objects,
                placed,
                times,
            },
            evidence,
        ))
    }
}

/// Would the calibrated left camera of rectified geometry `g` at `e`'s pose have seen a world
/// point: in front of it between the nearest depth it can match (1 m) and `range`, and inside
/// the image by a margin of the correlation window. Cells seen empty lose evidence.
pub(super) fn in_view(
    g: &Rectified,
    e: &Evidence,
    range: f64,
) -> impl Fn([f64; 3]) -> bool + use<> {
    let left_from_world = e.world_from_left.inverse();
    let g = *g;
    let (w, h) = (e.width as f64, e.height as f64);
    move |p: [f64; 3]| {
        let c = left_from_world * Point3::new(p[0], p[1], p[2]);
        if c.z < 1.0 || c.z > range {
            return false;
        }
        let (u, v) = (g.fx * c.x / c.z + g.cx, g.fy * c.y / c.z + g.cy);
        u > 10.0 && v > 10.0 && u < w - 10.0 && v < h - 10.0
    }
}

/// The robot's motion when a pair was taken, from its own estimate: for placing what the time to
/// contact sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMotion {
    /// Odometer reading (distance driven along the heading), metres.
    pub odometer: f64,
    /// Forward speed, m/s.
    pub speed: f64,
    /// Seconds between the flow's two frames.
    pub frame_dt: f64,
}

/// The reflex's corridor ahead of the footprint, and the nominal camera that sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Corridor {
    focal: Focal,
    fy: f64,
    /// Footprint front and back, metres along the robot's x.
    front: f64,
    back: f64,
    /// Lowest surface that counts, metres above the floor.
    min_height: f64,
    /// The closing speed assumed for a surface that approaches a standing robot, m/s.
    assumed_closing: f64,
}

/// A region counts as a surface above the floor only where its depth from the time to contact is
/// below this share of the floor's depth along the same ray.
const FLOOR_RATIO: f64 = 0.8;

/// A region whose surface is slanted more than this to its viewing ray, degrees, and comes
/// nearer downward in the image (its tilt within [`FLOOR_TILT`] of straight down) is the floor
/// (seen from the camera's height the floor is slanted 60 to 85°; an obstacle's face, less).
const FLOOR_SLANT: f64 = 50.0;

/// See [`FLOOR_SLANT`], degrees either side of image-down.
const FLOOR_TILT: f64 = 35.0;

/// Surfaces farther to the side than this (metres, robot frame) are on no path the robot takes
/// in the next seconds.
const LATERAL_REACH: f64 = 3.0;

/// Below this the robot stands and what approaches moves itself, m/s.
const STANDING_SPEED: f64 = 0.05;

impl Corridor {
    /// The regions of `ttc` (coplanar groups and closed contours) that approach within the
    /// corridor, placed with their time to contact and the robot's speed: depth along the
    /// optical axis Z = τ · V_z (metric without calibration beyond the ray through the region's
    /// centre), the ray from the nominal intrinsics. A standing robot sees only surfaces that
    /// move; they are placed as if closing at `assumed_closing`.
    fn sightings(
        &self,
        ttc: &TtcFrame,
        robot_from_left: &Isometry3<f64>,
        world_from_robot: &Isometry3<f64>,
        m: FrameMotion,
    ) -> Vec<Sighting> {
        let standing = m.speed.abs() < STANDING_SPEED;
        // The robot's forward velocity in the camera frame: its component along the optical
        // axis is what the time to contact measures against.
        let fwd = robot_from_left.rotation.inverse() * Vector3::x();
        let vz = if standing {
            self.assumed_closing
        } else {
            m.speed * fwd.z
        };
        if vz <= 0.0 || m.frame_dt <= 0.0 {
            return Vec::new();
        }
        ttc.regions()
            .filter(|r| {
                let c = &r.contact;
                let floor = c.slant_deg.is_some_and(|s| s > FLOOR_SLANT)
                    && c.tilt_deg.is_some_and(|t| (t - 90.0).abs() <= FLOOR_TILT);
                !floor
            })
            .filter_map(|r| {
                let tau_s = r.tau_frames()? * m.frame_dt;
                let n = r.points.len() as f64;
                let (sx, sy) = r.points.iter().fold((0.0, 0.0), |a, p| {
                    (a.0 + f64::from(p[0]), a.1 + f64::from(p[1]))
                });
                let (u, v) = (sx / n, sy / n);
                let z = tau_s * vz;
                let ray = Vector3::new(
                    (u - self.focal.cx) / self.focal.f,
                    (v - self.focal.cy) / self.fy,
                    1.0,
                );
                let p = robot_from_left * Point3::from(ray * z);
                // Where the ray would meet the floor, as a depth along the optical axis: a
                // surface is one only where the flow puts it clearly nearer than that (the
                // floor itself, slanted, comes out within τ's error of it).
                let down = -(robot_from_left.rotation * ray).z;
                let cam_height = robot_from_left.translation.vector.z;
                let floor_depth = if down > 1e-6 {
                    cam_height / down
                } else {
                    f64::INFINITY
                };
                let ahead = p.x - self.front;
                // Ahead and level with the robot's body; whether it lies on the path ahead is
                // the navigator's to tell (it knows the path).
                let inside = ahead > self.back - self.front
                    && p.y.abs() <= LATERAL_REACH
                    && p.z >= self.min_height
                    && p.z <= 2.0
                    && z < FLOOR_RATIO * floor_depth;
                let w = world_from_robot * p;
                inside.then(|| Sighting {
                    at: [w.x, w.y],
                    odometer: m.odometer,
                    ahead: ahead.max(0.0),
                    tau_s,
                    moving: standing,
                })
            })
            .collect()
    }
}

/// The processor time this thread has run, nanoseconds (POSIX's per-thread CPU clock); None
/// where the system does not give it.
fn thread_cpu_ns() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid timespec for the call to write, and the clock id is a constant
        // every POSIX system with thread CPU clocks defines.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::thread_cpu_ns;

    /// The flow's processor time comes from this thread's own clock: on a Unix system it is
    /// there, it grows while the thread works, and by no more than the wall time that passed.
    #[test]
    fn a_threads_processor_time_grows_with_its_work_and_no_faster_than_the_clock() {
        if !cfg!(unix) {
            return;
        }
        let wall = std::time::Instant::now();
        let a = thread_cpu_ns().expect("a Unix system tells a thread's processor time");
        let mut x = 0u64;
        while wall.elapsed() < std::time::Duration::from_millis(30) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let b = thread_cpu_ns().expect("still there");
        let ran = wall.elapsed().as_nanos() as u64;
        // Read after the wall clock started and before it stopped: no more than it (within a
        // tenth of a millisecond, for the two clocks' own steps).
        assert!(b > a, "no processor time counted for 30 ms of work");
        assert!(
            b - a <= ran + 100_000,
            "{} ns of processor time in {ran} ns",
            b - a
        );
    }
}
