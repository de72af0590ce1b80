//! `agv render`: every stereo frame of a run written to a folder — gray images, depth, ids, dense
//! flow to the next frame, and `frames.json` with the camera parameters, the true and estimated
//! camera poses and the true corners of each frame.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use serde_json::{Value, json};

use super::{FrameSink, RunError};
use crate::error::FileError;
use crate::math::Pose2;
use crate::render::mesh::ID_TARGET_BIT;
use crate::render::truth;
use crate::robot::{Intrinsics, Robot};
use crate::sensors::StereoCapture;
use crate::world::{Solid, World};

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
    header: Value,
    records: Vec<Value>,
    previous: Option<StereoCapture>,
    /// Wall milliseconds spent writing files, for the report.
    pub write_ms: f64,
}

fn iso_json(iso: &Isometry3<f64>) -> Value {
    let m = iso.to_homogeneous();
    json!(
        (0..4)
            .map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<f64>>())
            .collect::<Vec<_>>()
    )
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
        let header = json!({
            "world": world.name,
            "seed": seed,
            "adapter": adapter,
            "camera": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "baseline": c.baseline, "width": k.width, "height": k.height},
            "true_camera": {"fx": true_k.fx, "fy": true_k.fy, "cx": true_k.cx, "cy": true_k.cy,
                "baseline": (tl.inverse() * tr).translation.vector.norm(), "width": true_k.width, "height": true_k.height},
            "conventions": "camera frame x right, y down, z forward; pixel centres at integer coordinates; poses are 4x4 world_from_camera, row-major",
            "files": {
                "left/right": "8-bit gray PNG after the camera model",
                "depth": "16-bit PNG, depth along the left optical axis in millimetres (0 = nothing)",
                "ids": "16-bit PNG of the left camera: 0 nothing, 1 floor, 2+i world solid i (factory solids, then unexpected, then movers), 32768+n bar-code target n",
                "flow": "Middlebury .flo, left camera, displacement to the next frame in pixels (1e9 = unknown)"
            },
        });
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
            header,
            records: Vec::new(),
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
        let mut doc = self.header.clone();
        doc["frames"] = Value::Array(self.records.clone());
        let p = self.dir.join("frames.json");
        let text =
            serde_json::to_string_pretty(&doc).map_err(|e| RunError::Config(e.to_string()))?;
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
        let ids: Vec<u16> = c
            .left
            .ids
            .iter()
            .map(|&i| {
                if i & ID_TARGET_BIT != 0 {
                    32768 + (i & 0x7fff) as u16
                } else {
                    i.min(32767) as u16
                }
            })
            .collect();
        for (kind, data) in [("depth", c.left.depth_mm()), ("ids", ids)] {
            let p = self.dir.join(name(kind));
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, data)
                .ok_or_else(|| RunError::Config(format!("{kind} image size mismatch")))?
                .save(&p)
                .map_err(png_err(&p))?;
        }

        // Flow from the previous frame to this one, written under the previous frame's number.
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
            if let Some(r) = self.records.last_mut() {
                r["flow"] = json!(format!("flow_{:04}.flo", n - 1));
            }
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
        self.records.push(json!({
            "index": n,
            "t": c.time,
            "left": name("left"),
            "right": name("right"),
            "depth": name("depth"),
            "ids": name("ids"),
            "flow": Value::Null,
            "world_from_left": iso_json(&c.left_from_world.inverse()),
            "world_from_right": iso_json(&c.right_from_world.inverse()),
            "world_from_left_estimated": iso_json(&world_from_left_est),
            "corners": corners.iter().map(|k| json!({"left": k.left, "right": k.right, "depth": k.depth, "world": k.world, "id": k.id})).collect::<Vec<_>>(),
        }));
        self.save_json()?;
        self.previous = Some(c.clone());
        self.written += 1;
        self.write_ms += t0.elapsed().as_secs_f64() * 1e3;
        Ok(self.written < self.frames)
    }
}
