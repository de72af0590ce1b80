//! Rerun recordings of a run, on the `sim_time` timeline.
//!
//! Layout: `world/factory/*` (static, what the robot knows), `world/unexpected/*` and
//! `world/movers` (only in the world), `world/robot/truth` and `world/robot/estimate`
//! (transforms, with the body drawn under each), `world/robot/estimate/bearings`,
//! `world/plan/*`, `world/perception/*` (stereo's points, DROID's points, surface and drivable
//! region), `metrics/*` (scalars) and `log` (events).
//!
//! The stream is created with a recording id derived from world and seed, without the wall-clock
//! `log_time` timeline, and its chunks are cut only at explicit flushes (after each stereo frame
//! and at the end), so two runs of the same seed hold the same chunks (`rerun rrd compare
//! --unordered` accepts them).

use std::path::{Path, PathBuf};

use image::ImageEncoder;
use re_sdk::{RecordingStream, RecordingStreamBuilder, log::ChunkBatcherConfig};
use re_sdk_types::archetypes::{
    Arrows2D, Boxes2D, Boxes3D, Ellipsoids3D, EncodedDepthImage, EncodedImage, LineStrips2D,
    LineStrips3D, Mesh3D, Pinhole, Points2D, Points3D, Scalars, TextLog, Transform3D,
    ViewCoordinates,
};
use re_sdk_types::components::{FillMode, MediaType, PinholeProjection, TextLogLevel};
use re_sdk_types::datatypes::Quaternion;

use crate::error::FileError;
use crate::math::Pose2;
use crate::robot::RobotModel;
use crate::sim::{Origin, Thing};
use crate::world::{BoxKind, Solid, SolidKind, World};

/// Writes one run as a rerun recording (`.rrd`): the static world once, then truth, estimate, plan,
/// perception and metrics at each control tick on the `sim_time` timeline.
pub struct Recorder {
    rec: RecordingStream,
    path: PathBuf,
    failed: Option<String>,
    detail: Detail,
    /// Stereo frames logged.
    frames: u64,
}

/// How much of each frame a recording keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Detail {
    /// The default, about a fifth of `Full`'s size: the camera images as JPEG (quality 60,
    /// the sensor noise is most of what it drops), depth in centimetres, each flow contour
    /// simplified (Douglas–Peucker, within half a pixel) and the flow arrows at every 20th
    /// edgel.
    #[default]
    Compact,
    /// Lossless images (PNG), every edgel of the contours, the flow arrows at every fourth.
    Full,
}

impl std::str::FromStr for Detail {
    type Err = String;

    fn from_str(s: &str) -> Result<Detail, String> {
        match s {
            "compact" => Ok(Detail::Compact),
            "full" => Ok(Detail::Full),
            _ => Err(format!("`{s}`: say compact or full")),
        }
    }
}

/// JPEG quality of the camera images in a compact recording.
const JPEG_QUALITY: u8 = 60;

fn color_of(kind: SolidKind) -> [u8; 4] {
    match kind {
        SolidKind::Wall => [170, 170, 160, 255],
        SolidKind::Box(BoxKind::Rack) => [60, 110, 200, 255],
        SolidKind::Box(BoxKind::Pallet) => [190, 140, 80, 255],
        SolidKind::Box(BoxKind::Crate) => [200, 170, 110, 255],
        SolidKind::Box(BoxKind::Column) => [130, 130, 130, 255],
        SolidKind::Box(BoxKind::Trolley) => [90, 160, 90, 255],
        SolidKind::Box(BoxKind::Bench) => [120, 100, 160, 255],
        SolidKind::Box(BoxKind::Person) => [240, 150, 40, 255],
    }
}

fn quat_z(yaw: f64) -> Quaternion {
    let h = 0.5 * yaw as f32;
    Quaternion::from_xyzw([0.0, 0.0, h.sin(), h.cos()])
}

fn boxes(solids: &[&Solid], labels: Vec<String>, tint: Option<[u8; 4]>) -> Boxes3D {
    Boxes3D::from_centers_and_half_sizes(
        solids
            .iter()
            .map(|s| [s.center[0] as f32, s.center[1] as f32, s.center[2] as f32]),
        solids
            .iter()
            .map(|s| [s.half[0] as f32, s.half[1] as f32, s.half[2] as f32]),
    )
    .with_quaternions(solids.iter().map(|s| quat_z(s.yaw)))
    .with_colors(
        solids
            .iter()
            .map(|s| tint.unwrap_or_else(|| color_of(s.kind))),
    )
    .with_labels(labels)
    .with_fill_mode(FillMode::Solid)
}

fn pose_transform(p: &Pose2) -> Transform3D {
    Transform3D::from_translation_rotation([p.x as f32, p.y as f32, 0.0], quat_z(p.yaw))
}

/// What the recorder logs at one control tick; built by the run loop.
pub struct TickRecord<'a> {
    /// Sim time of the tick, seconds.
    pub time: f64,
    /// The robot's true pose, world frame.
    pub truth: Pose2,
    /// The stack's pose estimate, world frame.
    pub estimate: Pose2,
    /// The estimate's 1-sigma position spread, metres.
    pub sigma_pos: f64,
    /// The estimate's 1-sigma heading spread, radians.
    pub sigma_yaw: f64,
    /// Bearings read this tick, radians in the robot frame, with the target each names.
    pub bearings: Vec<(f64, [f64; 3])>,
    /// The path planned this tick (world metres), if a new one was.
    pub path: Option<&'a [[f64; 2]]>,
    /// Each mover's solid and its true pose at this tick.
    pub movers: Vec<(Solid, Pose2)>,
    /// True forward speed of the robot, m/s.
    pub speed: f64,
    /// True distance from the chassis to the nearest solid, metres.
    pub clearance: f64,
    /// The time-to-contact reflex's state after the tick.
    pub reflex: crate::nav::reflex::ReflexState,
    /// The collision monitor's zone that acted on the tick's command.
    pub monitor: crate::nav::monitor::Zone,
    /// Whether the navigator yielded to a moving object.
    pub yielding: bool,
    /// Text events of the tick (status changes, plans, collisions) with their level.
    pub events: Vec<(TextLogLevel, String)>,
}

impl Recorder {
    /// Start a recording at `path` (its folder is created) and log the world's static layout.
    pub fn create(
        path: &Path,
        world: &World,
        seed: u64,
        detail: Detail,
    ) -> Result<Recorder, FileError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                FileError::new(
                    path,
                    format!("cannot create the folder for the recording: {e}"),
                )
            })?;
        }
        let rec = RecordingStreamBuilder::new("agv")
            .recording_id(format!("agv-{}-seed-{seed}", world.name))
            .recording_name(format!("{} (seed {seed})", world.name))
            .enabled(true)
            // Chunks are cut only where we say (after each stereo frame, and at the end), never
            // by wall-clock ticks or byte counts that depend on timing: the same run gives the
            // same chunks, which `rerun rrd compare` needs.
            .batcher_config(ChunkBatcherConfig::NEVER)
            .save(path)
            .map_err(|e| FileError::new(path, format!("cannot write the recording: {e}")))?;
        rec.set_log_time_enabled(false);
        Ok(Recorder {
            rec,
            path: path.to_path_buf(),
            failed: None,
            detail,
            frames: 0,
        })
    }

    fn note(&mut self, r: re_sdk::RecordingStreamResult<()>) {
        if let Err(e) = r {
            self.failed.get_or_insert_with(|| e.to_string());
        }
    }

    /// The static scene: factory model, unexpected obstacles, robot body, mission.
    pub fn world(&mut self, world: &World, robot: &RobotModel, things: &[Thing]) {
        let rec = self.rec.clone();
        let mut r = Vec::new();
        r.push(rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP()));
        for (origin, entity) in [
            (Origin::Factory, "world/factory/solids"),
            (Origin::Unexpected, "world/unexpected/solids"),
        ] {
            let sel: Vec<&Thing> = things.iter().filter(|t| t.origin == origin).collect();
            if sel.is_empty() {
                continue;
            }
            let solids: Vec<&Solid> = sel.iter().map(|t| &t.solid).collect();
            let tint = (origin == Origin::Unexpected).then_some([220, 60, 40, 255]);
            r.push(rec.log_static(
                entity,
                &boxes(&solids, sel.iter().map(|t| t.label.clone()).collect(), tint),
            ));
        }
        let fl = &world.factory.floor;
        r.push(
            rec.log_static(
                "world/factory/floor",
                &Boxes3D::from_mins_and_sizes(
                    [[fl.min[0] as f32, fl.min[1] as f32, -0.01]],
                    [[
                        (fl.max[0] - fl.min[0]) as f32,
                        (fl.max[1] - fl.min[1]) as f32,
                        0.01,
                    ]],
                )
                .with_colors([[200u8, 200, 195, 255]])
                .with_fill_mode(FillMode::Solid),
            ),
        );
        let targets = &world.factory.targets;
        if !targets.is_empty() {
            r.push(
                rec.log_static(
                    "world/factory/targets",
                    &Points3D::new(
                        targets
                            .iter()
                            .map(|t| [t.position[0] as f32, t.position[1] as f32, t.height as f32]),
                    )
                    .with_radii([0.06_f32])
                    .with_colors([[255u8, 220, 0, 255]])
                    .with_labels(targets.iter().map(|t| format!("#{}", t.id))),
                ),
            );
        }
        r.push(
            rec.log_static(
                "world/plan/waypoints",
                &Points3D::new(
                    world
                        .mission
                        .waypoints
                        .iter()
                        .map(|p| [p[0] as f32, p[1] as f32, 0.05]),
                )
                .with_radii([0.12_f32])
                .with_colors([[40u8, 200, 90, 255]]),
            ),
        );
        let mut body: Vec<(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)> =
            vec![(robot.chassis.center, robot.chassis.half)];
        body.extend(robot.body.iter().map(|b| (b.center, b.half)));
        for (entity, color) in [
            ("world/robot/truth/body", [40u8, 40, 40, 255]),
            ("world/robot/estimate/body", [0u8, 180, 255, 255]),
        ] {
            let fill = if entity.contains("truth") {
                FillMode::Solid
            } else {
                FillMode::MajorWireframe
            };
            r.push(
                rec.log_static(
                    entity,
                    &Boxes3D::from_centers_and_half_sizes(
                        body.iter()
                            .map(|(c, _)| [c.x as f32, c.y as f32, c.z as f32]),
                        body.iter()
                            .map(|(_, h)| [h.x as f32, h.y as f32, h.z as f32]),
                    )
                    .with_colors([color])
                    .with_fill_mode(fill),
                ),
            );
        }
        for x in r {
            self.note(x);
        }
    }

    /// Log one control tick; `scanner` is the true world position of the scanner head, metres.
    pub fn tick(&mut self, t: &TickRecord, scanner: [f64; 3]) {
        let rec = self.rec.clone();
        rec.set_duration_secs("sim_time", t.time);
        let mut r = vec![
            rec.log("world/robot/truth", &pose_transform(&t.truth)),
            rec.log("world/robot/estimate", &pose_transform(&t.estimate)),
            rec.log(
                "metrics/position_error_m",
                &Scalars::single(t.truth.distance_to([t.estimate.x, t.estimate.y])),
            ),
            rec.log(
                "metrics/heading_error_deg",
                &Scalars::single(
                    crate::math::wrap_angle(t.estimate.yaw - t.truth.yaw).to_degrees(),
                ),
            ),
            rec.log("metrics/sigma_position_m", &Scalars::single(t.sigma_pos)),
            rec.log(
                "metrics/sigma_heading_deg",
                &Scalars::single(t.sigma_yaw.to_degrees()),
            ),
            rec.log("metrics/speed_mps", &Scalars::single(t.speed)),
            rec.log("metrics/clearance_m", &Scalars::single(t.clearance)),
            // 0 idle, 1 braking, 2 holding.
            rec.log(
                "metrics/reflex_state",
                &Scalars::single(match t.reflex {
                    crate::nav::reflex::ReflexState::Idle => 0.0,
                    crate::nav::reflex::ReflexState::Braking { .. } => 1.0,
                    crate::nav::reflex::ReflexState::Holding { .. } => 2.0,
                }),
            ),
            // 0 clear, 1 approach, 2 slowdown, 3 stop.
            rec.log("metrics/monitor_zone", &Scalars::single(t.monitor.level())),
            // 1 while the navigator yields to a moving object.
            rec.log(
                "metrics/yielding",
                &Scalars::single(if t.yielding { 1.0 } else { 0.0 }),
            ),
        ];
        // Each bearing drawn from the scanner along the measured direction, as far as the target
        // it names lies from the estimated pose: what the stack believes it saw.
        let strips: Vec<Vec<[f32; 3]>> = t
            .bearings
            .iter()
            .map(|(b, target)| {
                let local = t.estimate.inverse_transform_point([target[0], target[1]]);
                let range = (local[0] - scanner[0]).hypot(local[1] - scanner[1]);
                let z = scanner[2] as f32;
                vec![
                    [scanner[0] as f32, scanner[1] as f32, z],
                    [
                        (scanner[0] + range * b.cos()) as f32,
                        (scanner[1] + range * b.sin()) as f32,
                        target[2] as f32,
                    ],
                ]
            })
            .collect();
        r.push(
            rec.log(
                "world/robot/estimate/bearings",
                &LineStrips3D::new(strips)
                    .with_colors([[255u8, 120, 0, 255]])
                    .with_radii([0.01_f32]),
            ),
        );
        if let Some(path) = t.path {
            r.push(
                rec.log(
                    "world/plan/path",
                    &LineStrips3D::new([path
                        .iter()
                        .map(|p| [p[0] as f32, p[1] as f32, 0.03])
                        .collect::<Vec<_>>()])
                    .with_colors([[40u8, 200, 90, 255]])
                    .with_radii([0.03_f32]),
                ),
            );
        }
        if !t.movers.is_empty() {
            let solids: Vec<Solid> = t
                .movers
                .iter()
                .map(|(s, p)| Solid {
                    center: [p.x, p.y, s.center[2]],
                    yaw: p.yaw,
                    ..s.clone()
                })
                .collect();
            let refs: Vec<&Solid> = solids.iter().collect();
            let labels = (0..refs.len()).map(|i| format!("mover#{i}")).collect();
            r.push(rec.log(
                "world/movers",
                &boxes(&refs, labels, Some([230, 120, 30, 255])),
            ));
        }
        for (level, text) in &t.events {
            r.push(rec.log(
                "log",
                &TextLog::new(text.as_str()).with_level(level.clone()),
            ));
        }
        for x in r {
            self.note(x);
        }
    }

    /// The stereo rig under the true robot pose: a transform and a pinhole per camera (the rig
    /// that is really rendered, so the images line up with the 3-D scene).
    pub fn cameras(&mut self, robot: &crate::robot::Robot, k: &crate::robot::Intrinsics) {
        let rec = self.rec.clone();
        let (_, l, r) = robot.truth.camera_model.true_rig(&robot.cameras);
        let mut res = Vec::new();
        for (name, iso) in [("left", l), ("right", r)] {
            let t = iso.translation.vector;
            let q = iso.rotation;
            res.push(rec.log_static(
                format!("world/robot/truth/{name}"),
                &Transform3D::from_translation_rotation(
                    [t.x as f32, t.y as f32, t.z as f32],
                    Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
                ),
            ));
            res.push(
                rec.log_static(
                    format!("world/robot/truth/{name}"),
                    // Rerun's image coordinates put pixel centres at +0.5; ours at integers.
                    &Pinhole::new(PinholeProjection::from_focal_length_and_principal_point(
                        [k.fx as f32, k.fy as f32],
                        [k.cx as f32 + 0.5, k.cy as f32 + 0.5],
                    ))
                    .with_resolution([k.width as f32, k.height as f32])
                    .with_image_plane_distance(0.5_f32),
                ),
            );
        }
        for x in res {
            self.note(x);
        }
    }

    /// One stereo frame: both gray images as the stack gets them, and the left depth, PNG-encoded
    /// (gray 8-bit; depth 16-bit millimetres): raw images made recordings of 17 MB per sim second.
    pub fn stereo(&mut self, c: &crate::sensors::StereoCapture) {
        let rec = self.rec.clone();
        rec.set_duration_secs("sim_time", c.time);
        let (w, h) = (c.images.width, c.images.height);
        let detail = self.detail;
        let gray8 = |px: &[u8]| -> Result<Vec<u8>, String> {
            let mut out = Vec::new();
            match detail {
                Detail::Compact => {
                    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
                        .write_image(px, w, h, image::ExtendedColorType::L8)
                }
                Detail::Full => image::codecs::png::PngEncoder::new_with_quality(
                    &mut out,
                    image::codecs::png::CompressionType::Fast,
                    image::codecs::png::FilterType::Sub,
                )
                .write_image(px, w, h, image::ExtendedColorType::L8),
            }
            .map_err(|e| e.to_string())?;
            Ok(out)
        };
        let media = match detail {
            Detail::Compact => MediaType::jpeg(),
            Detail::Full => MediaType::png(),
        };
        // Depth in millimetres, or in a compact recording centimetres (a third smaller, and
        // finer than the viewer shows).
        let per_metre = match detail {
            Detail::Compact => 100.0,
            Detail::Full => 1000.0,
        };
        let depth_be: Vec<u8> = c
            .left
            .depth_units(per_metre)
            .iter()
            .flat_map(|d| d.to_be_bytes())
            .collect();
        // Depth is smooth: deflate's default level halves what its fast one leaves.
        let (level, filter) = match detail {
            Detail::Compact => (
                image::codecs::png::CompressionType::Default,
                image::codecs::png::FilterType::Adaptive,
            ),
            Detail::Full => (
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Sub,
            ),
        };
        let png16 = || -> Result<Vec<u8>, String> {
            let mut out = Vec::new();
            image::codecs::png::PngEncoder::new_with_quality(&mut out, level, filter)
                .write_image(&depth_be, w, h, image::ExtendedColorType::L16)
                .map_err(|e| e.to_string())?;
            Ok(out)
        };
        let encoded =
            (|| Ok::<_, String>((gray8(&c.images.left)?, gray8(&c.images.right)?, png16()?)))();
        let (l, r, d) = match encoded {
            Ok(x) => x,
            Err(e) => {
                self.failed
                    .get_or_insert(format!("cannot encode a camera image: {e}"));
                return;
            }
        };
        let res = vec![
            rec.log(
                "world/robot/truth/left/image",
                &EncodedImage::new(l).with_media_type(media.clone()),
            ),
            rec.log(
                "world/robot/truth/right/image",
                &EncodedImage::new(r).with_media_type(media),
            ),
            rec.log(
                "world/robot/truth/left/depth",
                &EncodedDepthImage::new(d)
                    .with_media_type(MediaType::png())
                    .with_meter(per_metre),
            ),
        ];
        for x in res {
            self.note(x);
        }
        // Images are large: cut the chunks every second of frames so memory stays bounded (and
        // no more often: every chunk carries its schema, which cutting at every frame made a
        // fifth of the file).
        self.frames += 1;
        if self.frames.is_multiple_of(10)
            && let Err(e) = rec.flush_async()
        {
            self.failed.get_or_insert_with(|| e.to_string());
        }
    }

    /// What the vision stage made of one stereo frame: the corners on both images, the verified
    /// matches as disparity vectors on the left image (the seed's fig. 6), the triangulated points
    /// in the world (placed with the estimated pose) coloured by depth, and the obstacle layer.
    pub fn vision(&mut self, time: f64, v: &crate::stack::VisionFrame) {
        let rec = self.rec.clone();
        rec.set_duration_secs("sim_time", time);
        let f = &v.frame;
        let pts = |cs: &[crate::perception::corners::Corner]| -> Vec<[f32; 2]> {
            // Rerun puts pixel centres at +0.5.
            cs.iter().map(|c| [c.x + 0.5, c.y + 0.5]).collect()
        };
        let origins: Vec<[f32; 2]> = f
            .matches
            .iter()
            .map(|m| [m.left[0] + 0.5, m.left[1] + 0.5])
            .collect();
        let vectors: Vec<[f32; 2]> = f.matches.iter().map(|m| [-m.disparity, 0.0]).collect();
        let colour = |depth: f64| -> [u8; 4] {
            // Near red, far blue, over 0.5 .. 10 m.
            let t = ((depth - 0.5) / 9.5).clamp(0.0, 1.0);
            [
                (255.0 * (1.0 - t)) as u8,
                (80.0 + 100.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
                (255.0 * t) as u8,
                255,
            ]
        };
        let colours: Vec<[u8; 4]> = f.points.iter().map(|p| colour(p.p.z)).collect();
        let world: Vec<[f32; 3]> = v
            .world_points
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        let res = vec![
            rec.log(
                "world/robot/truth/left/corners",
                &Points2D::new(pts(&f.left_corners))
                    .with_colors([[255u8, 200, 0, 255]])
                    .with_radii([1.5_f32]),
            ),
            rec.log(
                "world/robot/truth/right/corners",
                &Points2D::new(pts(&f.right_corners))
                    .with_colors([[255u8, 200, 0, 255]])
                    .with_radii([1.5_f32]),
            ),
            rec.log(
                "world/robot/truth/left/matches",
                &Arrows2D::from_vectors(vectors)
                    .with_origins(origins)
                    .with_colors(colours.clone()),
            ),
            rec.log(
                "world/perception/points",
                &Points3D::new(world)
                    .with_colors(colours)
                    .with_radii([0.03_f32]),
            ),
            rec.log(
                "metrics/stereo_matches",
                &Scalars::single(f.matches.len() as f64),
            ),
        ];
        for x in res {
            self.note(x);
        }
        // The rectification's self-calibration: roll, pitch and yaw of the right camera as the
        // stack estimates them, and the band it matches in.
        if let Some(e) = &f.rectification {
            let [r, p, y] = e.roll_pitch_yaw_deg();
            for (name, v) in [
                ("roll_deg", r),
                ("pitch_deg", p),
                ("yaw_deg", y),
                ("band_px", e.band_px as f64),
            ] {
                let x = rec.log(format!("metrics/rectification/{name}"), &Scalars::single(v));
                self.note(x);
            }
        }
        if let Some(fl) = &v.flow {
            self.flow(fl);
        }
        if let Some(s) = &v.motion {
            self.motion(s, &v.objects);
        }
        if let Some(d) = &v.droid {
            self.droid(d);
        }
        if let Some(t) = &v.ttc {
            self.ttc(t, v);
        }
    }

    /// What moves: the corners found moving on the left image (red, where the flow took them),
    /// and the moving objects followed, each as a circle of its extent with a line to where it
    /// will be in 2 s and a label of its number and speed.
    fn motion(
        &mut self,
        s: &crate::perception::motion::Segmentation,
        objects: &[crate::perception::motion::ObjectTrack],
    ) {
        let rec = self.rec.clone();
        let corners: Vec<[f32; 2]> = s
            .moving
            .iter()
            .map(|c| [c.to[0] + 0.5, c.to[1] + 0.5])
            .collect();
        let mut strips: Vec<Vec<[f32; 3]>> = Vec::new();
        let mut labels: Vec<String> = Vec::new();
        for t in objects {
            let (c, v) = ([t.x[0], t.x[1]], t.velocity());
            let r = t.radius.max(0.2);
            strips.push(
                (0..=24)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / 24.0;
                        [
                            (c[0] + r * a.cos()) as f32,
                            (c[1] + r * a.sin()) as f32,
                            0.05,
                        ]
                    })
                    .collect(),
            );
            labels.push(format!("#{} {:.1} m/s", t.id, v[0].hypot(v[1])));
            strips.push(vec![
                [c[0] as f32, c[1] as f32, 0.05],
                [(c[0] + 2.0 * v[0]) as f32, (c[1] + 2.0 * v[1]) as f32, 0.05],
            ]);
            labels.push(String::new());
        }
        let res = [
            rec.log(
                "world/robot/truth/left/moving",
                &Points2D::new(corners)
                    .with_colors([[255u8, 40, 40, 255]])
                    .with_radii([2.5_f32]),
            ),
            rec.log(
                "world/perception/movers",
                &LineStrips3D::new(strips)
                    .with_colors([[230u8, 40, 200, 255]])
                    .with_radii([0.025_f32])
                    .with_labels(labels),
            ),
        ];
        for x in res {
            self.note(x);
        }
    }

    /// The obstacle layer's occupied cells at `time`, once a frame's evidence has reached it.
    pub fn obstacles(&mut self, time: f64, obstacle_cells: &[[f64; 2]], shadow: &[[f64; 2]]) {
        let rec = self.rec.clone();
        rec.set_duration_secs("sim_time", time);
        let at = |cells: &[[f64; 2]]| -> Vec<[f32; 3]> {
            cells
                .iter()
                .map(|c| [c[0] as f32, c[1] as f32, 0.02])
                .collect()
        };
        let res = [
            rec.log(
                "world/plan/obstacles",
                &Points3D::new(at(obstacle_cells))
                    .with_colors([[230u8, 30, 30, 255]])
                    .with_radii([0.03_f32]),
            ),
            // The unseen depth behind the faces seen, planned round as occupied.
            rec.log(
                "world/plan/obstacle_shadow",
                &Points3D::new(at(shadow))
                    .with_colors([[240u8, 150, 50, 255]])
                    .with_radii([0.02_f32]),
            ),
            rec.log(
                "metrics/obstacle_cells",
                &Scalars::single(obstacle_cells.len() as f64),
            ),
        ];
        for x in res {
            self.note(x);
        }
    }

    /// Time to contact after a frame (seed §7): on the left image the coplanar groups as boxes
    /// round their corners and the closed contours as outlines, each coloured by its τ (red
    /// at 0.5 s or less, yellow at 5 s, green at 50 s or more; grey where not approaching) and
    /// labelled with it, and the focus of expansion; as scalars over time the dominant
    /// surface's τ and the nearest τ the reflex was handed in its corridor, seconds.
    fn ttc(&mut self, t: &crate::perception::ttc::TtcFrame, v: &crate::stack::VisionFrame) {
        use crate::perception::ttc::tau_colour;
        let rec = self.rec.clone();
        let dt = v.frame_dt;
        let seconds = |r: &crate::perception::ttc::Region| r.tau_frames().map(|f| f * dt);
        let label = |tau: Option<f64>| match tau {
            Some(s) => format!("τ {s:.1} s"),
            None => "receding".to_string(),
        };
        let colour = |tau: Option<f64>| {
            let [r, g, b] = tau_colour(tau, 0.5);
            [r, g, b, 255u8]
        };
        let (mut mins, mut sizes, mut cols, mut labels, mut pts, mut pt_cols) = (
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        );
        for g in &t.groups {
            let b = g.bbox();
            let tau = seconds(g);
            mins.push([b[0] - 2.0 + 0.5, b[1] - 2.0 + 0.5]);
            sizes.push([b[2] - b[0] + 4.0, b[3] - b[1] + 4.0]);
            cols.push(colour(tau));
            labels.push(label(tau));
            for p in &g.points {
                pts.push([p[0] + 0.5, p[1] + 0.5]);
                pt_cols.push(colour(tau));
            }
        }
        let (mut strips, mut strip_cols) = (Vec::new(), Vec::new());
        for c in &t.contours {
            strips.push(
                c.points
                    .iter()
                    .map(|p| [p[0] + 0.5, p[1] + 0.5])
                    .collect::<Vec<_>>(),
            );
            strip_cols.push(colour(seconds(c)));
        }
        let base = "world/robot/truth/left/ttc";
        let mut res = vec![
            rec.log(
                format!("{base}/groups"),
                &Boxes2D::from_mins_and_sizes(mins, sizes)
                    .with_colors(cols)
                    .with_labels(labels),
            ),
            rec.log(
                format!("{base}/group_points"),
                &Points2D::new(pts)
                    .with_colors(pt_cols)
                    .with_radii([2.0_f32]),
            ),
            rec.log(
                format!("{base}/contours"),
                &LineStrips2D::new(strips).with_colors(strip_cols),
            ),
            rec.log(
                format!("{base}/foe"),
                &Points2D::new(t.foe.map(|e| [e[0] as f32 + 0.5, e[1] as f32 + 0.5]))
                    .with_colors([[255u8, 255, 255, 255]])
                    .with_radii([5.0_f32]),
            ),
        ];
        if let Some(tau) = t.dominant.as_ref().and_then(seconds) {
            res.push(rec.log("metrics/ttc_dominant_s", &Scalars::single(tau)));
        }
        if let Some(tau) = v.sightings.iter().map(|s| s.tau_s).reduce(f64::min) {
            res.push(rec.log("metrics/ttc_corridor_s", &Scalars::single(tau)));
        }
        for x in res {
            self.note(x);
        }
    }

    /// DROID after a frame (seed §4, fig. 5): each point that has been matched at least twice
    /// as its 1-sigma ellipsoid (the covariance's principal axes; green while visible, grey while
    /// not) under `world/perception/droid/points`; the triangulated surface as a mesh, green
    /// where drivable, amber where close to the floor but not reached, red elsewhere
    /// (`.../surface`); the drivable region laid on the floor (`.../drivable`); and on the left
    /// image the points (yellow, cyan on the floor) and the triangulation's edges.
    fn droid(&mut self, d: &crate::stack::DroidFrame) {
        let rec = self.rec.clone();
        let (mut centers, mut halves, mut rots, mut cols) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for t in d.tracks.iter().filter(|t| t.seen >= 2) {
            let Some((p, cov)) = t.estimate() else {
                continue;
            };
            let eig = cov.symmetric_eigen();
            let mut r = eig.eigenvectors;
            if r.determinant() < 0.0 {
                r.column_mut(2).neg_mut();
            }
            let q = nalgebra::UnitQuaternion::from_matrix(&r);
            let h = eig.eigenvalues.map(|e| e.max(0.0).sqrt().min(5.0) as f32);
            centers.push([p.x as f32, p.y as f32, p.z as f32]);
            halves.push([h[0], h[1], h[2]]);
            rots.push(Quaternion::from_xyzw([
                q.i as f32, q.j as f32, q.k as f32, q.w as f32,
            ]));
            cols.push(if t.visible {
                [60u8, 220, 90, 255]
            } else {
                [150, 150, 150, 255]
            });
        }
        let s = &d.surface;
        let (mut pos, mut vcol, mut floor_pos, mut edges, mut edge_cols) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for f in &s.facets {
            let c = if f.drivable {
                [60u8, 200, 80, 160]
            } else if f.floor {
                [230, 170, 40, 160]
            } else {
                [220, 60, 50, 160]
            };
            for &i in &f.v {
                let p = s.vertices[i].p;
                pos.push([p[0] as f32, p[1] as f32, p[2] as f32]);
                vcol.push(c);
                if f.drivable {
                    floor_pos.push([p[0] as f32, p[1] as f32, 0.01]);
                }
            }
            let q = f.v.map(|i| {
                let px = s.vertices[i].px;
                [px[0] as f32 + 0.5, px[1] as f32 + 0.5]
            });
            edges.push(vec![q[0], q[1], q[2], q[0]]);
            edge_cols.push(c);
        }
        let tri = |n: usize| (0..n as u32 / 3).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]);
        let (npos, nfloor) = (pos.len(), floor_pos.len());
        let img_pts: Vec<[f32; 2]> = s
            .vertices
            .iter()
            .map(|v| [v.px[0] as f32 + 0.5, v.px[1] as f32 + 0.5])
            .collect();
        let img_cols: Vec<[u8; 4]> = s
            .vertices
            .iter()
            .map(|v| {
                if v.floor {
                    [0u8, 230, 230, 255]
                } else {
                    [255, 220, 0, 255]
                }
            })
            .collect();
        let base = "world/perception/droid";
        let res = [
            rec.log(
                format!("{base}/points"),
                &Ellipsoids3D::from_centers_and_half_sizes(centers, halves)
                    .with_quaternions(rots)
                    .with_colors(cols),
            ),
            rec.log(
                format!("{base}/surface"),
                &Mesh3D::new(pos)
                    .with_triangle_indices(tri(npos))
                    .with_vertex_colors(vcol),
            ),
            rec.log(
                format!("{base}/drivable"),
                &Mesh3D::new(floor_pos)
                    .with_triangle_indices(tri(nfloor))
                    .with_albedo_factor([60u8, 200, 80, 200]),
            ),
            rec.log(
                "world/robot/truth/left/droid/points",
                &Points2D::new(img_pts)
                    .with_colors(img_cols)
                    .with_radii([2.0_f32]),
            ),
            rec.log(
                "world/robot/truth/left/droid/surface",
                &LineStrips2D::new(edges).with_colors(edge_cols),
            ),
            rec.log(
                "metrics/droid_points",
                &Scalars::single(d.stats.points as f64),
            ),
            rec.log(
                "metrics/droid_visible",
                &Scalars::single(d.stats.visible as f64),
            ),
        ];
        for x in res {
            self.note(x);
        }
    }

    /// The left camera's optic flow from the previous pair to this one (the seed's fig. 10), on
    /// this pair's left image: each contour of the previous image drawn where its propagated
    /// flow puts it now (so it lies on this image's edges where the flow is right; blue where a
    /// corner's flow reached it, grey where only the normal flow is known); the propagated flow
    /// of every fourth edgel (green) and the normal flow (white) as arrows ending there, and the
    /// corners' tracked flow (red). Arrows are the displacement itself, in pixels.
    fn flow(&mut self, fl: &crate::perception::flow::FlowField) {
        let rec = self.rec.clone();
        let mut strips: Vec<Vec<[f32; 2]>> = Vec::with_capacity(fl.contours.len());
        let mut strip_colours = Vec::with_capacity(fl.contours.len());
        let (mut o, mut d, mut no, mut nd) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (simplify, arrows) = match self.detail {
            Detail::Compact => (Some(0.5), 20),
            Detail::Full => (None, 4),
        };
        for (c, f) in fl.contours.iter().zip(&fl.edgels) {
            let at = |(e, m): (
                &crate::perception::edges::Edgel,
                &crate::perception::flow::EdgelFlow,
            )| {
                let (u, v) = m.flow().unwrap_or((0.0, 0.0));
                [e.x + u + 0.5, e.y + v + 0.5]
            };
            let strip: Vec<[f32; 2]> = c.edgels.iter().zip(f).map(at).collect();
            strips.push(match simplify {
                Some(tol) => douglas_peucker(&strip, tol),
                None => strip,
            });
            let reached = f.iter().any(|m| m.anchored());
            strip_colours.push(if reached {
                [80u8, 150, 255, 255]
            } else {
                [150, 150, 150, 255]
            });
            for (e, m) in c.edgels.iter().zip(f).step_by(arrows) {
                if let Some((u, v)) = m.flow() {
                    o.push([e.x + 0.5, e.y + 0.5]);
                    d.push([u, v]);
                }
                if m.normal.is_finite() {
                    no.push([e.x + 0.5, e.y + 0.5]);
                    nd.push([m.normal * e.nx, m.normal * e.ny]);
                }
            }
        }
        let (co, cd): (Vec<[f32; 2]>, Vec<[f32; 2]>) = fl
            .corners
            .iter()
            .map(|c| ([c.x + 0.5, c.y + 0.5], [c.u, c.v]))
            .unzip();
        let base = "world/robot/truth/left/flow";
        let res = [
            rec.log(
                format!("{base}/contours"),
                &LineStrips2D::new(strips).with_colors(strip_colours),
            ),
            rec.log(
                format!("{base}/normal"),
                &Arrows2D::from_vectors(nd)
                    .with_origins(no)
                    .with_colors([[235u8, 235, 235, 255]]),
            ),
            rec.log(
                format!("{base}/propagated"),
                &Arrows2D::from_vectors(d)
                    .with_origins(o)
                    .with_colors([[60u8, 220, 60, 255]]),
            ),
            rec.log(
                format!("{base}/corners"),
                &Arrows2D::from_vectors(cd)
                    .with_origins(co)
                    .with_colors([[255u8, 60, 60, 255]]),
            ),
            rec.log(
                "metrics/flow_corners",
                &Scalars::single(fl.corners.len() as f64),
            ),
        ];
        for x in res {
            self.note(x);
        }
    }

    /// Log final scalar results and close the file (footer written).
    pub fn finish(
        mut self,
        summary: &[(String, f64)],
        verdict_text: &str,
    ) -> Result<PathBuf, FileError> {
        let rec = self.rec.clone();
        let mut r = Vec::new();
        for (name, v) in summary {
            r.push(rec.log_static(format!("summary/{name}"), &Scalars::single(*v)));
        }
        r.push(rec.log(
            "log",
            &TextLog::new(verdict_text).with_level(TextLogLevel::INFO),
        ));
        for x in r {
            self.note(x);
        }
        let flushed = rec.flush_blocking();
        rec.disconnect();
        drop(rec);
        if let Some(e) = self.failed.take() {
            return Err(FileError::new(&self.path, format!("logging failed: {e}")));
        }
        flushed.map_err(|e| {
            FileError::new(&self.path, format!("could not finish the recording: {e}"))
        })?;
        Ok(self.path.clone())
    }
}

/// The polyline through the fewest of `points` that stays within `tol` of every one of them
/// (Douglas–Peucker), its ends kept.
fn douglas_peucker(points: &[[f32; 2]], tol: f32) -> Vec<[f32; 2]> {
    let n = points.len();
    if n < 3 {
        return points.to_vec();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut spans = vec![(0usize, n - 1)];
    while let Some((a, b)) = spans.pop() {
        let (p, q) = (points[a], points[b]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = dx.hypot(dy);
        let mut worst = (0.0f32, a);
        for (i, r) in points.iter().enumerate().take(b).skip(a + 1) {
            let d = if len > 1e-6 {
                ((r[0] - p[0]) * dy - (r[1] - p[1]) * dx).abs() / len
            } else {
                (r[0] - p[0]).hypot(r[1] - p[1])
            };
            if d > worst.0 {
                worst = (d, i);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            spans.push((a, worst.1));
            spans.push((worst.1, b));
        }
    }
    points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect()
}

#[cfg(test)]
mod simplify_tests {
    use super::douglas_peucker;

    #[test]
    fn douglas_peucker_keeps_corners_and_drops_points_on_straight_runs() {
        // An L of 21 points: the corner stays, the runs go.
        let mut l: Vec<[f32; 2]> = (0..=10).map(|i| [i as f32, 0.0]).collect();
        l.extend((1..=10).map(|i| [10.0, i as f32]));
        assert_eq!(
            douglas_peucker(&l, 0.5),
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]
        );
        // A circle of radius 20 px: every point of the original stays within tolerance of the
        // simplified polyline, with far fewer points.
        let c: Vec<[f32; 2]> = (0..=126)
            .map(|i| {
                let a = i as f32 / 20.0;
                [20.0 * a.cos(), 20.0 * a.sin()]
            })
            .collect();
        let s = douglas_peucker(&c, 0.5);
        assert!(
            s.len() < c.len() / 3 && s.len() > 8,
            "{} of {}",
            s.len(),
            c.len()
        );
        for p in &c {
            let near = s.windows(2).any(|w| {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy))
                    .clamp(0.0, 1.0);
                (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy) <= 0.5 + 1e-4
            });
            assert!(near, "{p:?} is off the simplified circle");
        }
    }
}
