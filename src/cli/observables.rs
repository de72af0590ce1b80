//! `agv observables DIR`: obstacles from observables (seed §7) on a folder of stereo frames
//! written by `agv render` (or laid out the same way from a user's own rig): the floor in
//! disparity space, what stands above it, and distances by τ · v from the disparity's rate of
//! change and the camera poses the robot estimated. Where the folder holds the render's truth
//! (instance ids, depth), the classification and the placement are scored against it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agv::perception::flow::{EdgeFlow, FlowMethod, FlowParams};
use agv::perception::observables::{
    Observables, ObservablesFrame, ObservablesParams, PointClass, Rays,
};
use agv::perception::stereo::{Rectified, SparseStereo, StereoParams};
use agv::run::frames::FramesIndex;
use nalgebra::Point3;

use super::{Canvas, DetectorArg};

/// The arguments of `agv observables`.
#[derive(clap::Args)]
pub struct ObservablesArgs {
    dir: PathBuf,
    #[command(flatten)]
    detector: DetectorArg,
    /// Corners detected an image.
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// The camera's height above the floor, metres (default: the first estimated pose's z).
    #[arg(long)]
    camera_height: Option<f64>,
    /// Lowest surface that is an obstacle, metres.
    #[arg(long, default_value_t = 0.1)]
    min_height: f64,
    /// Draw each frame's corners here as PNG: floor green, obstacle red (bright where placed),
    /// neither yellow; the floor's horizon (its disparity at infinity) as a blue line.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
    /// Place with the render's true camera poses instead of the robot's estimates (the first
    /// seconds of a render, before the localiser has converged, have poor estimates).
    #[arg(long)]
    true_poses: bool,
}

/// The frames' scores against the render's truth.
#[derive(Default)]
struct Tally {
    /// Classes against the render's instance ids: [truth floor, truth solid] x [floor,
    /// obstacle, unsure].
    n: [[u64; 3]; 2],
    /// Per obstacle point placed: its true depth, its placement error and the calibrated
    /// stereo point's (metres).
    errors: Vec<(f64, f64, f64)>,
}

impl ObservablesArgs {
    /// Run the pipeline over the folder's frames and print what it found and, with the truth,
    /// how right it was; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        let index = FramesIndex::read(&self.dir).map_err(|e| e.to_string())?;
        let index_path = self.dir.join("frames.json");
        let k = &index.camera;
        let (width, height) = (k.width as usize, k.height as usize);
        if self.max == 0 {
            return Err("--max must be at least 1".into());
        }
        let rect = Rectified {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            baseline: k.baseline,
        };
        let first = index
            .frames
            .first()
            .ok_or_else(|| format!("{}: holds no frame", index_path.display()))?;
        let camera_height = self
            .camera_height
            .unwrap_or(first.estimated_pose().translation.vector.z);
        let params = ObservablesParams {
            camera_height,
            min_height: self.min_height,
            ..Default::default()
        };
        let mut obs = Observables::new(
            params,
            Rays {
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
            },
        )
        .map_err(|e| format!("{e} (--camera-height, --min-height)"))?;
        let mut stereo = SparseStereo::new(
            self.detector.detector.build(self.max),
            StereoParams::default(),
            rect,
        );
        let mut flow = EdgeFlow::new(
            FlowParams::default(),
            self.detector.detector.build(self.max),
            FlowMethod::Wave.build(),
        );
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d)
                .map_err(|e| format!("{}: cannot create the folder: {e}", d.display()))?;
        }
        let mut tally = Tally::default();
        let mut last: Option<ObservablesFrame> = None;
        let mut ms = 0.0;
        for (i, f) in index.frames.iter().enumerate() {
            let read =
                |name: &str| super::read_frame_image(&self.dir, name, (width, height), &index_path);
            let left = read(&f.left)?;
            let right = read(f.right.as_deref().ok_or_else(|| {
                format!(
                    "{}: frames[{i}]: `right` is missing (the observables need stereo pairs)",
                    index_path.display()
                )
            })?)?;
            let frame = stereo
                .process_u8(width, height, left.as_raw(), right.as_raw())
                .map_err(|e| format!("{}: {e}", f.left))?;
            let field = flow
                .push(stereo.left_image(), Some(frame.left_corners.clone()))
                .map_err(|e| format!("{}: {e}", f.left))?;
            let pose = if self.true_poses {
                f.true_pose().ok_or_else(|| {
                    format!(
                        "{}: frames[{i}] has no true pose `world_from_left` (--true-poses)",
                        index_path.display()
                    )
                })?
            } else {
                f.estimated_pose()
            };
            let t0 = std::time::Instant::now();
            let corners: Vec<[f32; 2]> = frame.left_corners.iter().map(|c| [c.x, c.y]).collect();
            let of = obs.step(
                &corners,
                &frame.matches,
                field.as_ref().map(|f| f.corners.as_slice()),
                &pose,
            );
            ms += t0.elapsed().as_secs_f64() * 1e3;
            self.score(f, &index, &of, &frame.points, &pose, &mut tally)?;
            if let Some(d) = &self.draw {
                draw(
                    stereo.left_image(),
                    &of,
                    &d.join(format!("observables_{i:04}.png")),
                )?;
            }
            last = Some(of);
        }
        let n = index.frames.len();
        let last = last.ok_or("no frame")?;
        println!(
            "observables {n} frames of {}: {:.2} ms a frame; camera {camera_height:.3} m above the floor",
            self.dir.display(),
            ms / n as f64
        );
        match last.floor {
            Some(fl) => println!(
                "floor      d = {:.4} u + {:.4} v + {:.2} ({} inliers over the last frames, rms {:.2} px); from {} samples of the corners' tau * v: the scale f B {} px m (the folder's calibration says {:.2}), the disparity at infinity {:.2} px",
                fl.a,
                fl.b,
                fl.c,
                fl.inliers,
                fl.rms,
                last.scale_samples,
                last.scale
                    .map_or_else(|| "unknown".into(), |k| format!("{k:.2}")),
                k.fx * k.baseline,
                last.infinity
            ),
            None => println!("floor      none fitted"),
        }
        let c = &tally.n;
        let errors = &tally.errors;
        if c.iter().flatten().sum::<u64>() > 0 {
            println!(
                "truth      floor corners: {} floor, {} obstacle, {} neither; corners on solids: {} floor, {} obstacle, {} neither (the render's ids under each corner)",
                c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2]
            );
        }
        for (name, lo, hi) in [
            ("all", 0.0, f64::INFINITY),
            ("0-3 m", 0.0, 3.0),
            ("3-6 m", 3.0, 6.0),
            ("6-10 m", 6.0, 10.0),
            ("10 m+", 10.0, f64::INFINITY),
        ] {
            let pick = |k: usize| {
                let mut e: Vec<f64> = errors
                    .iter()
                    .filter(|t| t.0 >= lo && t.0 < hi)
                    .map(|t| if k == 0 { t.1 } else { t.2 })
                    .filter(|e| e.is_finite())
                    .collect();
                e.sort_by(f64::total_cmp);
                e
            };
            let (e, st) = (pick(0), pick(1));
            if e.is_empty() {
                continue;
            }
            let q = |e: &[f64], q: f64| {
                if e.is_empty() {
                    f64::NAN
                } else {
                    e[((q * (e.len() - 1) as f64).round()) as usize]
                }
            };
            println!(
                "placement  {name:>6}: {} obstacle points placed on their frame, distance in the floor plane to the true surface within 2 px of the corner: median {:.3} m, 90th percentile {:.3} m; the calibrated stereo point of the same matches: {:.3} m, {:.3} m",
                e.len(),
                q(&e, 0.5),
                q(&e, 0.9),
                q(&st, 0.5),
                q(&st, 0.9)
            );
        }
        Ok(ExitCode::SUCCESS)
    }

    /// Score one frame against the render's ids and depth, where the folder has them.
    fn score(
        &self,
        f: &agv::run::frames::FrameRecord,
        index: &FramesIndex,
        of: &ObservablesFrame,
        frame_points: &[agv::perception::stereo::StereoPoint],
        placed_with: &nalgebra::Isometry3<f64>,
        tally: &mut Tally,
    ) -> Result<(), String> {
        let open16 =
            |name: &str| -> Result<image::ImageBuffer<image::Luma<u16>, Vec<u16>>, String> {
                let p = self.dir.join(name);
                Ok(image::open(&p)
                    .map_err(|e| format!("{}: cannot read the image: {e}", p.display()))?
                    .to_luma16())
            };
        let at = |img: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>, uv: [f32; 2]| {
            let (u, v) = (uv[0].round() as i64, uv[1].round() as i64);
            (u >= 0 && v >= 0 && (u as u32) < img.width() && (v as u32) < img.height())
                .then(|| img.get_pixel(u as u32, v as u32).0[0])
        };
        if let Some(ids) = &f.ids {
            let ids = open16(ids)?;
            for p in &of.points {
                let truth = match at(&ids, p.uv) {
                    Some(1) => 0,
                    Some(id) if (2..32768).contains(&id) => 1,
                    _ => continue,
                };
                let class = match p.class {
                    PointClass::Floor => 0,
                    PointClass::Obstacle => 1,
                    PointClass::Unsure => 2,
                };
                tally.n[truth][class] += 1;
            }
        }
        if let (Some(depth), Some(tk), Some(pose)) = (&f.depth, &index.true_camera, f.true_pose()) {
            let depth = open16(depth)?;
            for (j, p) in of.points.iter().enumerate() {
                if p.class != PointClass::Obstacle {
                    continue;
                }
                let Some((w, _)) = p.placed else {
                    continue;
                };
                // The true surface near the corner: the points behind the pixels within 2 px
                // (a corner on an occluding edge has the far side under some of them).
                let mut truth: Vec<(f64, Point3<f64>)> = Vec::new();
                for dv in -2i32..=2 {
                    for du in -2i32..=2 {
                        let uv = [p.uv[0] + du as f32, p.uv[1] + dv as f32];
                        let Some(mm) = at(&depth, uv).filter(|&mm| mm > 0) else {
                            continue;
                        };
                        let z = mm as f64 / 1000.0;
                        let (u, v) = (uv[0].round() as f64, uv[1].round() as f64);
                        truth.push((
                            z,
                            pose * Point3::new((u - tk.cx) / tk.fx * z, (v - tk.cy) / tk.fy * z, z),
                        ));
                    }
                }
                let Some(z) = truth.iter().map(|t| t.0).min_by(f64::total_cmp) else {
                    continue;
                };
                let near = |x: f64, y: f64| {
                    truth
                        .iter()
                        .map(|(_, t)| (x - t.x).hypot(y - t.y))
                        .fold(f64::INFINITY, f64::min)
                };
                // The calibrated stereo point of the same match, for comparison.
                let stereo = frame_points.get(j).map(|sp| {
                    let q = placed_with * Point3::from(sp.p);
                    near(q.x, q.y)
                });
                tally
                    .errors
                    .push((z, near(w[0], w[1]), stereo.unwrap_or(f64::NAN)));
            }
        }
        Ok(())
    }
}

/// The frame's corners by class over its left image, and the floor's horizon.
fn draw(
    img: &agv::perception::image::ImageF32,
    of: &ObservablesFrame,
    path: &Path,
) -> Result<(), String> {
    let mut c = Canvas::new(img, 0.6);
    if let Some(fl) = of.floor
        && fl.b > 0.0
    {
        for u in 0..img.width {
            let v = (of.infinity - fl.c - fl.a * u as f64) / fl.b;
            c.put(u as f32, v as f32, [60, 120, 255]);
        }
    }
    for p in &of.points {
        let colour = match (p.class, p.placed.is_some()) {
            (PointClass::Floor, _) => [0, 220, 0],
            (PointClass::Obstacle, true) => [255, 40, 40],
            (PointClass::Obstacle, false) => [150, 40, 40],
            (PointClass::Unsure, _) => [230, 220, 0],
        };
        c.ring(p.uv[0], p.uv[1], colour);
    }
    c.save(path)
}
