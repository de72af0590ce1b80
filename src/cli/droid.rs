//! `agv droid DIR`: DROID on a folder of frames written by `agv render` (or laid out the same
//! way from a user's own camera): each frame's left image with the camera pose the robot
//! estimated, the points at the end written as JSON, and where the folder holds the render's
//! truth (true poses, depth), their error against it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agv::perception::corners;
use agv::perception::droid::{Droid, DroidParams, Pinhole, StereoSeed, Track};
use agv::perception::stereo::{Rectified, SparseStereo, StereoParams};
use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};
use serde_json::{Value, json};

use super::DetectorArg;

/// The arguments of `agv droid`.
#[derive(clap::Args)]
pub struct DroidArgs {
    dir: PathBuf,
    /// Write the final points here: id, position, covariance, visibility, sightings.
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    #[command(flatten)]
    detector: DetectorArg,
    /// Corners detected a frame.
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// Start new points from stereo matches with the right images where there is one
    /// (otherwise every point starts from its viewing ray).
    #[arg(long)]
    stereo: bool,
}

struct Camera {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    baseline: f64,
    width: usize,
    height: usize,
}

fn field<'a>(v: &'a Value, key: &str, at: &dyn Fn() -> String) -> Result<&'a Value, String> {
    v.get(key)
        .ok_or_else(|| format!("{}: `{key}` is missing", at()))
}

fn number(v: &Value, key: &str, at: &dyn Fn() -> String) -> Result<f64, String> {
    field(v, key, at)?
        .as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("{}.{key}: must be a number", at()))
}

fn camera(v: &Value, key: &str, at: &dyn Fn() -> String) -> Result<Camera, String> {
    let c = field(v, key, at)?;
    let at = || format!("{}.{key}", at());
    let size = |k: &str| -> Result<usize, String> {
        let x = number(c, k, &at)?;
        if x >= 8.0 && x.fract() == 0.0 {
            Ok(x as usize)
        } else {
            Err(format!(
                "{}.{k}: must be a whole number of pixels, at least 8",
                at()
            ))
        }
    };
    let cam = Camera {
        fx: number(c, "fx", &at)?,
        fy: number(c, "fy", &at)?,
        cx: number(c, "cx", &at)?,
        cy: number(c, "cy", &at)?,
        baseline: number(c, "baseline", &at)?,
        width: size("width")?,
        height: size("height")?,
    };
    if cam.fx <= 0.0 || cam.fy <= 0.0 {
        return Err(format!("{}: fx and fy must be positive", at()));
    }
    Ok(cam)
}

/// A 4 x 4 row-major rigid transform, checked to be one.
fn pose(v: &Value, key: &str, at: &dyn Fn() -> String) -> Result<Isometry3<f64>, String> {
    let rows = field(v, key, at)?
        .as_array()
        .filter(|r| r.len() == 4)
        .ok_or_else(|| format!("{}.{key}: must be a 4 x 4 matrix (4 rows)", at()))?;
    let mut m = Matrix4::<f64>::zeros();
    for (i, r) in rows.iter().enumerate() {
        let r = r
            .as_array()
            .filter(|r| r.len() == 4)
            .ok_or_else(|| format!("{}.{key}[{i}]: must be a row of 4 numbers", at()))?;
        for (j, x) in r.iter().enumerate() {
            m[(i, j)] = x
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("{}.{key}[{i}][{j}]: must be a number", at()))?;
        }
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
    if orth > 1e-6
        || r.determinant() < 0.0
        || (m.row(3) - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0))
            .abs()
            .max()
            > 1e-9
    {
        return Err(format!(
            "{}.{key}: not a rigid transform (its rotation part is off orthonormal by {orth:.2e}, or its last row is not 0 0 0 1)",
            at()
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        rot,
    ))
}

fn file(dir: &Path, v: &Value, key: &str, at: &dyn Fn() -> String) -> Result<PathBuf, String> {
    let name = field(v, key, at)?
        .as_str()
        .ok_or_else(|| format!("{}.{key}: must be a file name", at()))?;
    Ok(dir.join(name))
}

/// The true point behind a pixel, from a 16-bit depth PNG in millimetres (0 = nothing) and the
/// true camera.
fn depth_point(
    depth: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>,
    k: &Camera,
    world_from_left: &Isometry3<f64>,
    px: [f64; 2],
) -> Option<Point3<f64>> {
    let (u, v) = (px[0].round(), px[1].round());
    if u < 0.0 || v < 0.0 || u >= depth.width() as f64 || v >= depth.height() as f64 {
        return None;
    }
    let z = depth.get_pixel(u as u32, v as u32).0[0] as f64 / 1000.0;
    (z > 0.0).then(|| {
        world_from_left * Point3::new((px[0] - k.cx) / k.fx * z, (px[1] - k.cy) / k.fy * z, z)
    })
}

fn track_json(t: &Track, error: Option<f64>) -> Value {
    let est = t.estimate();
    let cov = est.map(|(_, c)| {
        (0..3)
            .map(|i| (0..3).map(|j| c[(i, j)]).collect::<Vec<f64>>())
            .collect::<Vec<_>>()
    });
    json!({
        "id": t.id,
        "position": est.map(|(p, _)| [p.x, p.y, p.z]),
        "covariance": cov,
        "depth_sigma": t.filter.depth_sigma(),
        "visible": t.visible,
        "seen": t.seen,
        "missed": t.missed,
        "first_frame": t.born,
        "first_px": t.first_px,
        "px": t.px,
        "from_stereo": t.from_stereo,
        "inverse_depth_state": [t.filter.x[0], t.filter.x[1], t.filter.x[2]],
        "error": error,
    })
}

impl DroidArgs {
    /// Run DROID over the folder's frames, print the points at the end (and their error where
    /// the folder has the truth) and write them with `--json`; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        let (index, doc) = self.read_index()?;
        let top = || index.display().to_string();
        let k = camera(&doc, "camera", &top)?;
        // The truth, where the folder has it (agv render writes it).
        let true_k = doc
            .get("true_camera")
            .map(|_| camera(&doc, "true_camera", &top))
            .transpose()?;
        let frames = field(&doc, "frames", &top)?
            .as_array()
            .ok_or_else(|| format!("{}: `frames` must be a list", top()))?;
        if frames.is_empty() {
            return Err(format!("{}: `frames` is empty", top()));
        }
        let detector = corners::by_name(&self.detector.detector, self.max).ok_or_else(|| {
            format!(
                "--detector: unknown corner detector `{}`; choose one of: {}",
                self.detector.detector,
                corners::DETECTORS.join(", ")
            )
        })?;
        let rect = Rectified {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            baseline: k.baseline,
        };
        let mut stereo = SparseStereo::new(detector, StereoParams::default(), rect);
        let mut droid = Droid::new(DroidParams::default(), Pinhole::from(&rect))?;
        let mut truths: std::collections::BTreeMap<u64, Option<Point3<f64>>> = Default::default();
        let mut ms = 0.0;
        for (i, f) in frames.iter().enumerate() {
            let at = || format!("{}: frames[{i}]", index.display());
            let left_path = file(&self.dir, f, "left", &at)?;
            let cam = pose(f, "world_from_left_estimated", &at)?;
            let left = image::open(&left_path)
                .map_err(|e| format!("{}: cannot read the image: {e}", left_path.display()))?
                .to_luma8();
            if (left.width() as usize, left.height() as usize) != (k.width, k.height) {
                return Err(format!(
                    "{}: is {}x{}, but the camera in {} is {}x{}",
                    left_path.display(),
                    left.width(),
                    left.height(),
                    index.display(),
                    k.width,
                    k.height
                ));
            }
            let frame = if self.stereo {
                let right_path = file(&self.dir, f, "right", &at)?;
                let right = image::open(&right_path)
                    .map_err(|e| format!("{}: cannot read the image: {e}", right_path.display()))?
                    .to_luma8();
                if right.dimensions() != left.dimensions() {
                    return Err(format!(
                        "{}: is {}x{}, but its left image is {}x{}",
                        right_path.display(),
                        right.width(),
                        right.height(),
                        left.width(),
                        left.height()
                    ));
                }
                stereo.process_u8(k.width, k.height, left.as_raw(), right.as_raw())
            } else {
                stereo.process_left_u8(k.width, k.height, left.as_raw())
            }
            .map_err(|e| format!("{}: {e}", left_path.display()))?;
            let seeds: Vec<StereoSeed> = StereoSeed::from_frame(&frame);
            let t0 = std::time::Instant::now();
            droid.step(stereo.left_image(), &frame.left_corners, &cam, &seeds);
            ms += t0.elapsed().as_secs_f64() * 1e3;
            // The truth of new points: the depth under their first sighting, through the true
            // camera, where the folder has both.
            if let (Some(tk), Some(_), Some(_)) =
                (&true_k, f.get("depth"), f.get("world_from_left"))
            {
                let new: Vec<(u64, [f64; 2])> = droid
                    .tracks()
                    .iter()
                    .filter(|t| !truths.contains_key(&t.id))
                    .map(|t| (t.id, t.first_px))
                    .collect();
                if !new.is_empty() {
                    let dp = file(&self.dir, f, "depth", &at)?;
                    let depth = image::open(&dp)
                        .map_err(|e| format!("{}: cannot read the depth image: {e}", dp.display()))?
                        .to_luma16();
                    let truth_pose = pose(f, "world_from_left", &at)?;
                    for (id, px) in new {
                        truths.insert(id, depth_point(&depth, tk, &truth_pose, px));
                    }
                }
            }
        }
        self.report(&droid, &truths, frames, ms)?;
        Ok(ExitCode::SUCCESS)
    }

    /// The folder's `frames.json`, its path and its document.
    fn read_index(&self) -> Result<(PathBuf, Value), String> {
        let index = self.dir.join("frames.json");
        let text = std::fs::read_to_string(&index).map_err(|e| {
            format!(
                "{}: cannot read: {e} (a folder written by `agv render`)",
                index.display()
            )
        })?;
        let doc: Value = serde_json::from_str(&text).map_err(|e| {
            format!(
                "{}:{}:{}: not valid JSON: {e}",
                index.display(),
                e.line(),
                e.column()
            )
        })?;
        Ok((index, doc))
    }

    /// Print the points at the end and their error against the truth where there is one;
    /// write them to `--json`.
    fn report(
        &self,
        droid: &Droid,
        truths: &BTreeMap<u64, Option<Point3<f64>>>,
        frames: &[Value],
        ms: f64,
    ) -> Result<(), String> {
        let tracks = droid.tracks();
        let error = |t: &Track| -> Option<f64> {
            let tr = truths.get(&t.id)?.as_ref()?;
            Some((t.filter.position()? - tr).norm())
        };
        let visible = tracks.iter().filter(|t| t.visible).count();
        println!(
            "droid      {} frames of {}: {} points at the end ({visible} visible), {:.2} ms a frame",
            frames.len(),
            self.dir.display(),
            tracks.len(),
            ms / frames.len() as f64
        );
        let mut errs: Vec<f64> = tracks
            .iter()
            .filter(|t| t.seen >= 5)
            .filter_map(error)
            .collect();
        if !errs.is_empty() {
            errs.sort_by(f64::total_cmp);
            println!(
                "truth      {} points seen 5 times or more: 3-D error median {:.3} m, 90th percentile {:.3} m (truth: the render's depth under each point's first sighting)",
                errs.len(),
                errs[errs.len() / 2],
                errs[errs.len() * 9 / 10]
            );
        }
        if let Some(p) = &self.json {
            let doc = json!({
                "frames": frames.len(),
                "conventions": "world frame of the poses in frames.json; position in metres, covariance 3 x 3 in m^2 (its principal axes are the uncertainty ellipsoid's); px in pixels of the last frame it was seen or predicted in; inverse_depth_state is (a, b, rho) in its anchor camera, the one of first_frame; error against the render's truth, null without it",
                "points": tracks.iter().map(|t| track_json(t, error(t))).collect::<Vec<_>>(),
            });
            let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?;
            std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
        }
        Ok(())
    }
}
