//! `agv render`: every stereo frame of a run written to a folder — gray images, depth, ids, dense
//! flow to the next frame, and `frames.json` with the camera parameters, the true and estimated
//! camera poses and the true corners of each frame.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Deserializer, Serialize};

use super::{FrameSink, RunError};
use crate::error::FileError;
use crate::math::Pose2;
use crate::render::mesh::ID_TARGET_BIT;
use crate::render::truth;
use crate::robot::{Intrinsics, Robot};
use crate::sensors::StereoCapture;
use crate::world::{Solid, World};

/// `frames.json`, the index of a frame folder: written by `agv render`, read by `agv droid DIR`.
/// Only `camera` and `frames` are required, so that a user can lay out a folder from their own
/// camera by hand; the rest is what the render adds (its provenance and its truth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FramesIndex {
    /// Name of the world rendered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<String>,
    /// Seed of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The GPU adapter that rendered the frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
    /// The camera as the robot knows it (its calibration): what to run on the frames with.
    pub camera: CameraJson,
    /// The camera the frames were really rendered with (the truth, for errors against it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_camera: Option<CameraJson>,
    /// Frames and units of everything in the file, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conventions: Option<String>,
    /// What each kind of file in the folder holds, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files: Option<FileKinds>,
    /// One record a frame, in order.
    pub frames: Vec<FrameRecord>,
}

/// A pinhole stereo camera in `frames.json`: intrinsics in pixels, baseline in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    /// Horizontal focal length, pixels (positive).
    pub fx: f64,
    /// Vertical focal length, pixels (positive).
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distance from the left to the right camera, metres.
    pub baseline: f64,
    /// Image width, a whole number of pixels, at least 8.
    #[serde(deserialize_with = "whole_pixels")]
    pub width: u32,
    /// Image height, a whole number of pixels, at least 8.
    #[serde(deserialize_with = "whole_pixels")]
    pub height: u32,
}

/// The `files` entry of `frames.json`: what each kind of file holds, in words.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileKinds {
    /// The left and right images.
    #[serde(rename = "left/right")]
    pub left_right: String,
    /// The depth images.
    pub depth: String,
    /// The instance id images.
    pub ids: String,
    /// The optical flow files.
    pub flow: String,
}

/// A 4 x 4 row-major homogeneous transform, `world_from_camera`, as `frames.json` holds it.
pub type PoseRows = [[f64; 4]; 4];

/// One frame of `frames.json`: its files (names inside the folder) and camera poses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Frame number, from 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<usize>,
    /// Simulated time of the frame, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// The left image (8-bit gray PNG).
    pub left: String,
    /// The right image (8-bit gray PNG); needed only for stereo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right: Option<String>,
    /// The true depth along the left optical axis (16-bit PNG, millimetres, 0 = nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
    /// The instance ids of the left image (16-bit PNG).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ids: Option<String>,
    /// The true flow of the left image to the next frame (Middlebury `.flo`); null on the last
    /// frame, until the next one is written.
    #[serde(default)]
    pub flow: Option<String>,
    /// True pose of the left camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_from_left: Option<PoseRows>,
    /// True pose of the right camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_from_right: Option<PoseRows>,
    /// Pose of the left camera as the robot estimated it (its pose estimate through the
    /// calibrated rig): the pose to run on the frames with.
    pub world_from_left_estimated: PoseRows,
    /// The true corners of the world's boxes seen in the frame.
    #[serde(default)]
    pub corners: Vec<CornerRecord>,
    /// The true time to contact of every instance in view, from its motion and the camera's
    /// since the previous frame (empty on the first frame).
    #[serde(default)]
    pub surfaces: Vec<SurfaceRecord>,
}

/// The true time to contact of one instance in view in `frames.json` (render truth::tau): what
/// the divergence of its image motion from the previous frame measures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceRecord {
    /// Instance id, as in the ids image (1 is the floor, 2 + i world solid i).
    pub id: u32,
    /// Pixels of the left image it covers.
    pub pixels: usize,
    /// 10th, 50th and 90th percentile over its pixels of the true time to contact, frame
    /// intervals; null where that share of its pixels does not approach.
    pub tau_frames: [Option<f64>; 3],
    /// The same in seconds.
    pub tau_s: [Option<f64>; 3],
}

/// A true box corner of a frame in `frames.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CornerRecord {
    /// Pixel position in the left image (x right, y down).
    pub left: [f64; 2],
    /// Pixel position in the right image.
    pub right: [f64; 2],
    /// Depth along the left camera's optical axis, metres.
    pub depth: f64,
    /// Position in the world frame, metres.
    pub world: [f64; 3],
    /// Instance id of the box it belongs to.
    pub id: u32,
}

impl From<&truth::TrueCorner> for CornerRecord {
    fn from(k: &truth::TrueCorner) -> CornerRecord {
        CornerRecord {
            left: k.left,
            right: k.right,
            depth: k.depth,
            world: k.world,
            id: k.id,
        }
    }
}

fn whole_pixels<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let x = f64::deserialize(d)?;
    if x >= 8.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
        Ok(x as u32)
    } else {
        Err(serde::de::Error::custom(
            "must be a whole number of pixels, at least 8",
        ))
    }
}

fn pose_rows(iso: &Isometry3<f64>) -> PoseRows {
    let m = iso.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The transform of 4 x 4 rows, taking its rotation part as it is (see [`rigid_error`]).
fn pose_isometry(rows: &PoseRows) -> Isometry3<f64> {
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot)
}

/// Why 4 x 4 rows are not a rigid transform, if they are not.
fn rigid_error(rows: &PoseRows) -> Option<String> {
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
    (orth > 1e-6
        || r.determinant() < 0.0
        || (m.row(3) - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0))
            .abs()
            .max()
            > 1e-9)
        .then(|| {
            format!(
                "not a rigid transform (its rotation part is off orthonormal by {orth:.2e}, or its last row is not 0 0 0 1)"
            )
        })
}

impl FrameRecord {
    /// [`world_from_left_estimated`](Self::world_from_left_estimated) as a transform (checked
    /// rigid by [`FramesIndex::read`]).
    pub fn estimated_pose(&self) -> Isometry3<f64> {
        pose_isometry(&self.world_from_left_estimated)
    }

    /// [`world_from_left`](Self::world_from_left) as a transform, where the frame has it.
    pub fn true_pose(&self) -> Option<Isometry3<f64>> {
        self.world_from_left.as_ref().map(pose_isometry)
    }
}

impl CameraJson {
    fn check(&self, at: &str) -> Result<(), String> {
        if self.fx > 0.0 && self.fy > 0.0 {
            Ok(())
        } else {
            Err(format!("{at}: fx and fy must be positive"))
        }
    }
}

impl FramesIndex {
    /// Read and check `dir/frames.json`: every error names the file and, for a field, its place
    /// in the document (`frames[3]`, `camera.width`).
    pub fn read(dir: &Path) -> Result<FramesIndex, FileError> {
        let path = dir.join("frames.json");
        let text = std::fs::read_to_string(&path).map_err(|e| {
            FileError::new(
                &path,
                format!("cannot read: {e} (a folder written by `agv render`)"),
            )
        })?;
        let de = &mut serde_json::Deserializer::from_str(&text);
        let index: FramesIndex = serde_path_to_error::deserialize(de).map_err(|e| {
            let at = e.path().to_string();
            let e = e.into_inner();
            let (line, column) = (e.line(), e.column());
            if e.is_data() {
                // serde_json's message ends with where it is; that goes in front.
                let text = e.to_string();
                let suffix = format!(" at line {line} column {column}");
                let msg = text.strip_suffix(&suffix).unwrap_or(&text);
                let err = FileError::new(&path, msg).at(Some((line, column)));
                if at == "." { err } else { err.field(at) }
            } else {
                FileError::new(&path, format!("not valid JSON: {e}")).at(Some((line, column)))
            }
        })?;
        index.check().map_err(|e| FileError::new(&path, e))?;
        Ok(index)
    }

    /// What the types cannot say: positive focal lengths, some frames, rigid poses.
    fn check(&self) -> Result<(), String> {
        self.camera.check("camera")?;
        if let Some(k) = &self.true_camera {
            k.check("true_camera")?;
        }
        if self.frames.is_empty() {
            return Err("`frames` is empty".into());
        }
        for (i, f) in self.frames.iter().enumerate() {
            let poses = [
                (
                    "world_from_left_estimated",
                    Some(&f.world_from_left_estimated),
                ),
                ("world_from_left", f.world_from_left.as_ref()),
                ("world_from_right", f.world_from_right.as_ref()),
            ];
            for (key, rows) in poses {
                if let Some(e) = rows.and_then(rigid_error) {
                    return Err(format!("frames[{i}].{key}: {e}"));
                }
            }
        }
        Ok(())
    }
}

/// Writes every stereo frame of a run into a folder (`agv render`): gray images, depth, ids, dense
/// flow and `frames.json`. A [`FrameSink`](super::FrameSink).
pub struct FrameWriter {
    dir: PathBuf,
    frames: usize,
    written: usize,
    k: Intrinsics,
    robot_from_left_calib: Isometry3<f64>,
    solids: Vec<(usize, Solid)>,
    first_mover: usize,
    index: FramesIndex,
    previous: Option<StereoCapture>,
    /// Wall milliseconds spent writing files, for the report.
    pub write_ms: f64,
}

/// An instance id as the 16-bit ids image holds it (bar-code targets from 32768).
fn file_id(i: u32) -> u32 {
    if i & ID_TARGET_BIT != 0 {
        32768 + (i & 0x7fff)
    } else {
        i.min(32767)
    }
}

fn io(p: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |e| RunError::File(FileError::new(p, format!("cannot write: {e}")))
}

fn png_err(p: &Path) -> impl Fn(image::ImageError) -> RunError + '_ {
    move |e| RunError::File(FileError::new(p, format!("cannot write: {e}")))
}

impl FrameWriter {
    /// Create `dir` and a writer for at most `frames` frames of this world, robot and seed;
    /// `true_k` are the intrinsics the frames were rendered with.
    pub fn new(
        dir: &Path,
        frames: usize,
        world: &World,
        robot: &Robot,
        true_k: &Intrinsics,
        seed: u64,
        adapter: &str,
    ) -> Result<FrameWriter, RunError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| FileError::new(dir, format!("cannot create the output folder: {e}")))?;
        let c = &robot.cameras;
        let (_, tl, tr) = robot.truth.camera_model.true_rig(c);
        let k = &c.intrinsics;
        let camera = |k: &Intrinsics, baseline: f64| CameraJson {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            baseline,
            width: k.width,
            height: k.height,
        };
        let index = FramesIndex {
            world: Some(world.name.clone()),
            seed: Some(seed),
            adapter: Some(adapter.to_string()),
            camera: camera(k, c.baseline),
            true_camera: Some(camera(true_k, (tl.inverse() * tr).translation.vector.norm())),
            conventions: Some("camera frame x right, y down, z forward; pixel centres at integer coordinates; poses are 4x4 world_from_camera, row-major".into()),
            files: Some(FileKinds {
                left_right: "8-bit gray PNG after the camera model".into(),
                depth: "16-bit PNG, depth along the left optical axis in millimetres (0 = nothing)".into(),
                ids: "16-bit PNG of the left camera: 0 nothing, 1 floor, 2+i world solid i (factory solids, then unexpected, then movers), 32768+n bar-code target n".into(),
                flow: "Middlebury .flo, left camera, displacement to the next frame in pixels (1e9 = unknown)".into(),
            }),
            frames: Vec::new(),
        };
        let mut solids: Vec<(usize, Solid)> = world
            .factory
            .solids
            .iter()
            .chain(&world.unexpected)
            .cloned()
            .enumerate()
            .collect();
        solids.retain(|(_, s)| s.kind != crate::world::SolidKind::Wall);
        Ok(FrameWriter {
            dir: dir.to_path_buf(),
            frames,
            written: 0,
            k: *true_k,
            robot_from_left_calib: c.robot_from_left,
            solids,
            first_mover: world.factory.solids.len() + world.unexpected.len(),
            index,
            previous: None,
            write_ms: 0.0,
        })
    }

    fn write_flow(&self, path: &Path, flow: &[[f32; 2]]) -> Result<(), RunError> {
        let f = std::fs::File::create(path).map_err(io(path))?;
        let mut w = std::io::BufWriter::new(f);
        let mut bytes = Vec::with_capacity(12 + flow.len() * 8);
        bytes.extend_from_slice(b"PIEH");
        bytes.extend_from_slice(&(self.k.width as i32).to_le_bytes());
        bytes.extend_from_slice(&(self.k.height as i32).to_le_bytes());
        for [u, v] in flow {
            let (u, v) = if u.is_finite() { (*u, *v) } else { (1e9, 1e9) };
            bytes.extend_from_slice(&u.to_le_bytes());
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&bytes).map_err(io(path))?;
        w.flush().map_err(io(path))
    }

    fn save_json(&self) -> Result<(), RunError> {
        let p = self.dir.join("frames.json");
        let text = serde_json::to_string_pretty(&self.index)
            .map_err(|e| RunError::Config(e.to_string()))?;
        std::fs::write(&p, text).map_err(io(&p))
    }
}

impl FrameSink for FrameWriter {
    fn frame(
        &mut self,
        c: &StereoCapture,
        estimate: &Pose2,
        _truth: &Pose2,
    ) -> Result<bool, RunError> {
        let t0 = std::time::Instant::now();
        let n = self.written;
        let (w, h) = (c.images.width, c.images.height);
        let name = |kind: &str| format!("{kind}_{n:04}.png");
        for (kind, px) in [("left", &c.images.left), ("right", &c.images.right)] {
            let p = self.dir.join(name(kind));
            image::GrayImage::from_raw(w, h, px.clone())
                .ok_or_else(|| RunError::Config("image size mismatch".into()))?
                .save(&p)
                .map_err(png_err(&p))?;
        }
        let ids: Vec<u16> = c.left.ids.iter().map(|&i| file_id(i) as u16).collect();
        for (kind, data) in [("depth", c.left.depth_mm()), ("ids", ids)] {
            let p = self.dir.join(name(kind));
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, data)
                .ok_or_else(|| RunError::Config(format!("{kind} image size mismatch")))?
                .save(&p)
                .map_err(png_err(&p))?;
        }

        // Flow from the previous frame to this one, written under the previous frame's number,
        // and the true time to contact of what this frame sees, from its motion since then.
        let mut surfaces = Vec::new();
        if let Some(prev) = &self.previous {
            let m0: Vec<(u32, Pose2)> = prev.movers.iter().map(|(id, _, p)| (*id, *p)).collect();
            let m1: Vec<(u32, Pose2)> = c.movers.iter().map(|(id, _, p)| (*id, *p)).collect();
            let flow = truth::flow(
                &self.k,
                &prev.left,
                &prev.left_from_world,
                &c.left_from_world,
                &m0,
                &m1,
            );
            let p = self.dir.join(format!("flow_{:04}.flo", n - 1));
            self.write_flow(&p, &flow)?;
            if let Some(r) = self.index.frames.last_mut() {
                r.flow = Some(format!("flow_{:04}.flo", n - 1));
            }
            let tau = truth::tau(
                &self.k,
                &c.left,
                truth::Grid::Later,
                &c.left_from_world,
                &prev.left_from_world,
                &m1,
                &m0,
            );
            let dt = c.time - prev.time;
            let finite = |t: f64| t.is_finite().then_some(t);
            surfaces = truth::instance_tau(&c.left.ids, &tau, 50)
                .into_iter()
                .map(|s| SurfaceRecord {
                    id: file_id(s.id),
                    pixels: s.pixels,
                    tau_frames: s.tau_frames.map(finite),
                    tau_s: s.tau_frames.map(|t| finite(t * dt)),
                })
                .collect();
        }
        let mut solids = self.solids.clone();
        for (k, (_, s, p)) in c.movers.iter().enumerate() {
            solids.push((
                self.first_mover + k,
                Solid {
                    center: [p.x, p.y, s.center[2]],
                    yaw: p.yaw,
                    ..s.clone()
                },
            ));
        }
        let corners = truth::corners(
            &self.k,
            &solids,
            (&c.left, &c.left_from_world),
            (&c.right, &c.right_from_world),
        );
        let world_from_left_est = estimate.to_isometry3(0.0) * self.robot_from_left_calib;
        self.index.frames.push(FrameRecord {
            index: Some(n),
            t: Some(c.time),
            left: name("left"),
            right: Some(name("right")),
            depth: Some(name("depth")),
            ids: Some(name("ids")),
            flow: None,
            world_from_left: Some(pose_rows(&c.left_from_world.inverse())),
            world_from_right: Some(pose_rows(&c.right_from_world.inverse())),
            world_from_left_estimated: pose_rows(&world_from_left_est),
            corners: corners.iter().map(CornerRecord::from).collect(),
            surfaces,
        });
        self.save_json()?;
        self.previous = Some(c.clone());
        self.written += 1;
        self.write_ms += t0.elapsed().as_secs_f64() * 1e3;
        Ok(self.written < self.frames)
    }
}
