//! The corner accuracy suite: every detector on rendered sequences of a moving robot, against the
//! renderer's truth, under the robot's camera model and with more noise and blur.
//!
//!     cargo run --example corner_suite -- [--frames N] [--opencv DIR]
//!
//! Two sequences, the robot driving forward 0.15 m a frame and turning a little:
//! - `matte`: five flat-shaded boxes (benches/data/matte_blocks.toml), where every image corner
//!   is a box vertex or an occlusion junction. Against the true projections of the visible box
//!   vertices: precision and recall at 1 px, RMS error of the hits.
//! - `aisle`: the default world (worlds/aisle_loop.toml) with its textures, the scene the robot
//!   works in; it has no list of true corners, so only repeatability is scored there.
//!
//! Repeatability (Schmid, Mohr & Bauckhage 2000) between consecutive frames at ε = 1.5 px: a
//! corner is mapped into the next frame through the rendered depth and the true camera poses,
//! and counts as repeated if the next frame has a corner within ε; the rate is over the smaller
//! of the two frames' counts of corners that the other frame sees.
//!
//! With `--opencv DIR` every frame is also written to DIR/frames as PNG, benches/opencv_corners.py
//! runs OpenCV's Harris, Shi–Tomasi and FAST on them (into DIR/opencv), and they are scored the
//! same way. It needs the Python of scripts/setup.sh --bench ($AGV_VENV, default
//! /var/tmp/agv-venv).
//!
//! Prints two markdown tables (the ones in docs/BENCHMARKS.md).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use agv::math::Pose2;
use agv::perception::corners::eval::{Accuracy, Repeatability};
use agv::perception::corners::wang_brady::{WangBrady, WangBradyParams};
use agv::perception::corners::{self, Corner, CornerDetector, DETECTORS};
use agv::perception::image::ImageF32;
use agv::render::truth;
use agv::render::{Renderer, View};
use agv::robot::{Intrinsics, Robot};
use agv::sensors::camera::CameraModel;
use agv::sensors::noise::{Noise, stream};
use agv::world::World;
use nalgebra::Isometry3;

/// Corners per (condition, scene, frame).
type Detections = BTreeMap<(usize, usize, usize), Vec<Corner>>;

struct Frame {
    view: View,
    cam: Isometry3<f64>,
}

struct Scene {
    name: &'static str,
    frames: Vec<Frame>,
    /// True corner projections per frame (empty for scenes without a list).
    truth: Vec<Vec<[f64; 2]>>,
}

#[derive(Clone)]
struct Condition {
    name: &'static str,
    model: CameraModel,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("corner_suite: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let mut n_frames = 10usize;
    let mut opencv: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => {
                n_frames = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n: &usize| n >= 2)
                    .ok_or("--frames needs a whole number of at least 2")?
            }
            "--opencv" => opencv = Some(args.next().ok_or("--opencv needs a directory")?.into()),
            _ => return Err(format!("unknown argument `{a}` (see the file's header)")),
        }
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let robot = Robot::load(&Robot::default_path()).map_err(|e| e.to_string())?;
    let (k, left, _) = CameraModel::ideal().true_rig(&robot.cameras);

    let matte =
        World::load(&root.join("benches/data/matte_blocks.toml")).map_err(|e| e.to_string())?;
    let aisle = World::load(&root.join("worlds/aisle_loop.toml")).map_err(|e| e.to_string())?;
    let mut scenes = Vec::new();
    for (name, world, start) in [
        ("matte", matte, Some(Pose2::new(0.8, 5.0, 0.0))),
        ("aisle", aisle, None),
    ] {
        let start = start.unwrap_or(world.start);
        scenes.push(render_scene(name, world, start, n_frames, &k, &left)?);
    }

    let robot_model = CameraModel {
        vibration: 0.0,
        ..robot.truth.camera_model.clone()
    };
    let scaled = |f: f64, blur: f64| CameraModel {
        noise_sigma: robot_model.noise_sigma * f,
        shot_noise: robot_model.shot_noise * f,
        blur_sigma: blur,
        ..robot_model.clone()
    };
    let conditions = [
        Condition {
            name: "ideal",
            model: CameraModel::ideal(),
        },
        Condition {
            name: "robot",
            model: robot_model.clone(),
        },
        Condition {
            name: "noise x2",
            model: scaled(2.0, 0.0),
        },
        Condition {
            name: "noise x4",
            model: scaled(4.0, 0.0),
        },
        Condition {
            name: "blur 1",
            model: scaled(1.0, 1.0),
        },
        Condition {
            name: "blur 2",
            model: scaled(1.0, 2.0),
        },
    ];

    // Degraded images per (condition, scene, frame), the same noise for every detector.
    let mut images: BTreeMap<(usize, usize, usize), ImageF32> = BTreeMap::new();
    for (ci, c) in conditions.iter().enumerate() {
        for (si, s) in scenes.iter().enumerate() {
            let mut noise = Noise::new(11 + ci as u64, stream::CAMERA_LEFT);
            for (fi, f) in s.frames.iter().enumerate() {
                let mut g = f.view.gray.clone();
                c.model
                    .degrade(&mut g, k.width as usize, k.height as usize, &mut noise);
                let img = ImageF32::from_u8(k.width as usize, k.height as usize, &g)
                    .map_err(|e| e.to_string())?;
                images.insert((ci, si, fi), img);
            }
        }
    }

    // Detections per detector name.
    let mut detections: BTreeMap<String, Detections> = BTreeMap::new();
    // Every detector by name, and Wang–Brady with the later published measure Γ.
    let mut detectors: Vec<(String, Box<dyn CornerDetector>)> = DETECTORS
        .iter()
        .map(|n| {
            (
                n.to_string(),
                corners::by_name(n, 500).expect("a listed detector"),
            )
        })
        .collect();
    detectors.push((
        "wang-brady gamma".into(),
        Box::new(WangBrady::new(WangBradyParams::gamma())),
    ));
    for (name, det) in &mut detectors {
        let out = images
            .iter()
            .map(|(key, img)| (*key, det.detect(img)))
            .collect();
        detections.insert(name.clone(), out);
    }
    if let Some(dir) = &opencv {
        for (name, out) in run_opencv(dir, &root, &conditions, &scenes, &images)? {
            detections.insert(name, out);
        }
    }

    // Scores per (detector, condition).
    println!("Accuracy on `matte` (precision and recall at 1 px, RMS error of the hits) and");
    println!("repeatability at 1.5 px between consecutive frames of `matte` and `aisle`,");
    println!("{n_frames} frames each, 640x480:\n");
    let mut table = BTreeMap::new();
    for (name, dets) in &detections {
        for (ci, _) in conditions.iter().enumerate() {
            let mut acc = Accuracy::default();
            let mut rep = [Repeatability::default(), Repeatability::default()];
            let mut count = 0usize;
            for (si, s) in scenes.iter().enumerate() {
                for fi in 0..s.frames.len() {
                    let found = &dets[&(ci, si, fi)];
                    if si == 0 {
                        acc.add(found, &s.truth[fi], 1.0);
                        count += found.len();
                    }
                    if fi + 1 < s.frames.len() {
                        let (a, b) = (&s.frames[fi], &s.frames[fi + 1]);
                        rep[si].add(
                            found,
                            &dets[&(ci, si, fi + 1)],
                            |p| truth::map_point(&k, (&a.view, &a.cam), (&b.view, &b.cam), p),
                            |p| truth::map_point(&k, (&b.view, &b.cam), (&a.view, &a.cam), p),
                            1.5,
                        );
                    }
                }
            }
            let per_frame = count as f64 / scenes[0].frames.len() as f64;
            table.insert((name.clone(), ci), (acc, rep, per_frame));
        }
    }
    let robot_ci = 1;
    println!(
        "| detector | corners a frame | precision | recall | RMS px | repeat. matte | repeat. aisle |"
    );
    println!("|---|---|---|---|---|---|---|");
    for name in detections.keys() {
        let (acc, rep, per_frame) = &table[&(name.clone(), robot_ci)];
        println!(
            "| {name} | {per_frame:.0} | {:.1}% | {:.1}% | {:.2} | {:.1}% | {:.1}% |",
            100.0 * acc.precision(),
            100.0 * acc.recall(),
            acc.rms(),
            100.0 * rep[0].rate(),
            100.0 * rep[1].rate()
        );
    }
    println!(
        "\n(truth: {} visible box vertices in the {} `matte` frames; mean offset of the hits, x and y, px:{})\n",
        table[&(DETECTORS[0].to_string(), robot_ci)].0.truths,
        scenes[0].frames.len(),
        detections
            .keys()
            .map(|n| {
                let b = table[&(n.clone(), robot_ci)].0.bias();
                format!(" {n} {:+.2} {:+.2}", b[0], b[1])
            })
            .collect::<Vec<_>>()
            .join(",")
    );
    println!(
        "How each degrades: precision / recall / RMS px on `matte`, repeatability on `aisle`:\n"
    );
    let header: Vec<&str> = conditions.iter().map(|c| c.name).collect();
    println!("| detector | {} |", header.join(" | "));
    println!("|---|{}", "---|".repeat(header.len()));
    for name in detections.keys() {
        let cells: Vec<String> = (0..conditions.len())
            .map(|ci| {
                let (acc, rep, _) = &table[&(name.clone(), ci)];
                format!(
                    "{:.0}% / {:.0}% / {:.2} / {:.0}%",
                    100.0 * acc.precision(),
                    100.0 * acc.recall(),
                    acc.rms(),
                    100.0 * rep[1].rate()
                )
            })
            .collect();
        println!("| {name} | {} |", cells.join(" | "));
    }
    Ok(())
}

/// Render `n` frames of the left camera along a path from `start`: 0.15 m forward a frame, the
/// heading swinging by up to 0.06 rad.
fn render_scene(
    name: &'static str,
    world: World,
    start: Pose2,
    n: usize,
    k: &Intrinsics,
    left: &Isometry3<f64>,
) -> Result<Scene, String> {
    let mut rd = Renderer::new(&world, k, 1).map_err(|e| e.to_string())?;
    let solids: Vec<_> = world.factory.solids.iter().cloned().enumerate().collect();
    let mut frames = Vec::new();
    let mut truths = Vec::new();
    for i in 0..n {
        let s = 0.15 * i as f64;
        let yaw = start.yaw + 0.06 * (0.7 * i as f64).sin();
        let pose = Pose2::new(
            start.x + s * start.yaw.cos(),
            start.y + s * start.yaw.sin(),
            yaw,
        );
        let cam = (pose.to_isometry3(0.0) * left).inverse();
        let view = rd
            .render(&[cam], &[])
            .map_err(|e| e.to_string())?
            .into_iter()
            .next()
            .ok_or("the renderer returned no view")?;
        let t = if name == "matte" {
            truth::corners(k, &solids, (&view, &cam), (&view, &cam))
                .iter()
                .map(|t| t.left)
                // What a detector with a 9 x 9 refinement window can see: 6 px off the border.
                .filter(|p| {
                    p[0] > 6.0
                        && p[1] > 6.0
                        && p[0] < k.width as f64 - 7.0
                        && p[1] < k.height as f64 - 7.0
                })
                .collect()
        } else {
            Vec::new()
        };
        truths.push(t);
        frames.push(Frame { view, cam });
    }
    Ok(Scene {
        name,
        frames,
        truth: truths,
    })
}

/// Write every image as PNG, run benches/opencv_corners.py on them, read its detections back.
fn run_opencv(
    dir: &Path,
    root: &Path,
    conditions: &[Condition],
    scenes: &[Scene],
    images: &BTreeMap<(usize, usize, usize), ImageF32>,
) -> Result<Vec<(String, Detections)>, String> {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).map_err(|e| format!("{}: {e}", frames.display()))?;
    let stem = |(ci, si, fi): (usize, usize, usize)| {
        format!(
            "{}_{}_{fi:02}",
            scenes[si].name,
            conditions[ci].name.replace(' ', "")
        )
    };
    for (key, img) in images {
        let px: Vec<u8> = img
            .data
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        let p = frames.join(format!("{}.png", stem(*key)));
        image::GrayImage::from_raw(img.width as u32, img.height as u32, px)
            .ok_or("image size")?
            .save(&p)
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    let venv = std::env::var("AGV_VENV").unwrap_or_else(|_| "/var/tmp/agv-venv".into());
    let python = Path::new(&venv).join("bin/python");
    let status = std::process::Command::new(&python)
        .arg(root.join("benches/opencv_corners.py"))
        .arg(dir)
        .status()
        .map_err(|e| format!("{}: {e} (run scripts/setup.sh --bench)", python.display()))?;
    if !status.success() {
        return Err(format!("benches/opencv_corners.py failed ({status})"));
    }
    let mut out: BTreeMap<String, Detections> = BTreeMap::new();
    for key in images.keys() {
        let p = dir.join("opencv").join(format!("{}.json", stem(*key)));
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        for (name, pts) in doc.as_object().ok_or("not a JSON object")? {
            let cs = pts
                .as_array()
                .ok_or("not a list")?
                .iter()
                .filter_map(|p| {
                    Some(Corner {
                        x: p.get(0)?.as_f64()? as f32,
                        y: p.get(1)?.as_f64()? as f32,
                        score: 0.0,
                    })
                })
                .collect();
            out.entry(format!("opencv {name}"))
                .or_default()
                .insert(*key, cs);
        }
    }
    Ok(out.into_iter().collect())
}
