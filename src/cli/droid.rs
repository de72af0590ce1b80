//! `agv droid DIR`: DROID on a folder of frames written by `agv render` (or laid out the same
//! way from a user's own camera): each frame's left image with the camera pose the robot
//! estimated, the points at the end written as JSON, and where the folder holds the render's
//! truth (true poses, depth), their error against it.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use agv::perception::droid::{Droid, DroidParams, Pinhole, StereoSeed, Track};
use agv::perception::stereo::{Rectified, SparseStereo, StereoParams};
use agv::run::frames::{CameraJson, FramesIndex};
use nalgebra::{Isometry3, Point3};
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

/// The true point behind a pixel, from a 16-bit depth PNG in millimetres (0 = nothing) and the
/// true camera.
fn depth_point(
    depth: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>,
    k: &CameraJson,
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
        let index = FramesIndex::read(&self.dir).map_err(|e| e.to_string())?;
        let k = &index.camera;
        let (width, height) = (k.width as usize, k.height as usize);
        let index_path = self.dir.join("frames.json");
        let detector = self.detector.detector.build(self.max);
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
        for (i, f) in index.frames.iter().enumerate() {
            let left_path = self.dir.join(&f.left);
            let cam = f.estimated_pose();
            let left = super::read_frame_image(&self.dir, &f.left, (width, height), &index_path)?;
            let frame = if self.stereo {
                let right_path = self.dir.join(f.right.as_deref().ok_or_else(|| {
                    format!("{}: frames[{i}]: `right` is missing", index_path.display())
                })?);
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
                stereo.process_u8(width, height, left.as_raw(), right.as_raw())
            } else {
                stereo.process_left_u8(width, height, left.as_raw())
            }
            .map_err(|e| format!("{}: {e}", left_path.display()))?;
            let seeds: Vec<StereoSeed> = StereoSeed::from_frame(&frame);
            let t0 = std::time::Instant::now();
            droid.step(stereo.left_image(), &frame.left_corners, &cam, &seeds);
            ms += t0.elapsed().as_secs_f64() * 1e3;
            // The truth of new points: the depth under their first sighting, through the true
            // camera, where the folder has both.
            if let (Some(tk), Some(depth), Some(truth_pose)) =
                (&index.true_camera, &f.depth, f.true_pose())
            {
                let new: Vec<(u64, [f64; 2])> = droid
                    .tracks()
                    .iter()
                    .filter(|t| !truths.contains_key(&t.id))
                    .map(|t| (t.id, t.first_px))
                    .collect();
                if !new.is_empty() {
                    let dp = self.dir.join(depth);
                    let depth = image::open(&dp)
                        .map_err(|e| format!("{}: cannot read the depth image: {e}", dp.display()))?
                        .to_luma16();
                    for (id, px) in new {
                        truths.insert(id, depth_point(&depth, tk, &truth_pose, px));
                    }
                }
            }
        }
        self.report(&droid, &truths, index.frames.len(), ms)?;
        Ok(ExitCode::SUCCESS)
    }

    /// Print the points at the end and their error against the truth where there is one;
    /// write them to `--json`.
    fn report(
        &self,
        droid: &Droid,
        truths: &BTreeMap<u64, Option<Point3<f64>>>,
        frames: usize,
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
            frames,
            self.dir.display(),
            tracks.len(),
            ms / frames as f64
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
                "frames": frames,
                "conventions": "world frame of the poses in frames.json; position in metres, covariance 3 x 3 in m^2 (its principal axes are the uncertainty ellipsoid's); px in pixels of the last frame it was seen or predicted in; inverse_depth_state is (a, b, rho) in its anchor camera, the one of first_frame; error against the render's truth, null without it",
                "points": tracks.iter().map(|t| track_json(t, error(t))).collect::<Vec<_>>(),
            });
            let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?;
            std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
        }
        Ok(())
    }
}
