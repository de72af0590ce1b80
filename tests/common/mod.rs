//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use agv::math::Pose2;
use agv::perception::image::ImageF32;
use agv::render::{Renderer, View};
use agv::robot::{Intrinsics, Robot};
use agv::sensors::noise::{Noise, stream};
use agv::world::World;
use nalgebra::Isometry3;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn robot() -> Robot {
    Robot::load(&Robot::default_path()).expect("the default robot loads")
}

pub fn world(name: &str) -> World {
    World::load(&root().join("worlds").join(format!("{name}.toml"))).expect("world loads")
}

pub fn world_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("worlds"))
        .expect("worlds/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    v
}

/// The rerun CLI: $AGV_RERUN, the venv scripts/setup.sh makes, or `rerun` on PATH.
pub fn rerun() -> PathBuf {
    if let Some(p) = std::env::var_os("AGV_RERUN") {
        return PathBuf::from(p);
    }
    let venv =
        PathBuf::from(std::env::var_os("AGV_VENV").unwrap_or_else(|| "/var/tmp/agv-venv".into()))
            .join("bin/rerun");
    if venv.exists() {
        return venv;
    }
    PathBuf::from("rerun")
}

fn rerun_cmd(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = Command::new(rerun())
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run the rerun CLI ({}): {e}. Run scripts/setup.sh, or set AGV_RERUN",
                rerun().display()
            )
        });
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// `rerun rrd print FILE`: the recording's chunks as rerun lists them (entity paths included).
pub fn rerun_print(p: &Path) -> String {
    let (ok, text) = rerun_cmd(&["rrd".as_ref(), "print".as_ref(), p.as_os_str()]);
    assert!(ok, "rerun rrd print {}: {text}", p.display());
    text
}

/// `rerun rrd verify FILE` must succeed and say it verified exactly one file.
pub fn verify_recording(p: &Path) {
    let (ok, text) = rerun_cmd(&["rrd".as_ref(), "verify".as_ref(), p.as_os_str()]);
    assert!(
        ok && text.contains("1 file verified without error"),
        "rerun rrd verify {}: {text}",
        p.display()
    );
}

/// `rerun rrd compare --unordered A B`: true if the recordings hold the same data.
pub fn recordings_equal(a: &Path, b: &Path) -> (bool, String) {
    rerun_cmd(&[
        "rrd".as_ref(),
        "compare".as_ref(),
        "--unordered".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
    ])
}

/// A fresh scratch folder under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let base = std::env::var_os("CARGO_TARGET_TMPDIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let d = base.join(format!("agv-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// A stereo pair rendered at a chosen pose, with the camera model's noise on its images.
pub struct Frame {
    pub views: Vec<View>,
    /// left_from_world, right_from_world.
    pub cams: [Isometry3<f64>; 2],
    pub left: ImageF32,
    pub right: ImageF32,
}

/// Render `poses` in `world` through the robot's calibrated (here also true) rig and degrade
/// both images with the robot's camera model.
pub fn frames(world: &World, poses: &[Pose2]) -> (Intrinsics, Vec<Frame>) {
    frames_with(world, poses, &vec![Vec::new(); poses.len()])
}

/// As [`frames`], with the world's movers placed at `movers[i]` (solid, pose) in frame i.
pub fn frames_with(
    world: &World,
    poses: &[Pose2],
    movers: &[Vec<(agv::world::Solid, Pose2)>],
) -> (Intrinsics, Vec<Frame>) {
    frames_model(
        world,
        poses,
        movers,
        &agv::sensors::camera::CameraModel::ideal(),
    )
}

/// As [`frames_with`], rendered through the true rig of `truth` (its focal, baseline and
/// right-camera errors against the robot's calibration) and shaken by its mast vibration each
/// frame (a rotation of the rig about the left camera); the images carry the robot's noise.
pub fn frames_model(
    world: &World,
    poses: &[Pose2],
    movers: &[Vec<(agv::world::Solid, Pose2)>],
    truth: &agv::sensors::camera::CameraModel,
) -> (Intrinsics, Vec<Frame>) {
    let robot = robot();
    let model = robot.truth.camera_model.clone();
    let (k, l, r) = truth.true_rig(&robot.cameras);
    let mut shake = Noise::new(7, stream::VIBRATION);
    let mut rd = Renderer::new(world, &k, 2)
        .expect("renderer (install mesa-vulkan-drivers: scripts/setup.sh)");
    let mut nl = Noise::new(7, stream::CAMERA_LEFT);
    let mut nr = Noise::new(7, stream::CAMERA_RIGHT);
    let out = poses
        .iter()
        .zip(movers)
        .map(|(p, m)| {
            let w = p.to_isometry3(0.0);
            let cams = if truth.vibration > 0.0 {
                let left = w * l * truth.shake(&mut shake);
                [left.inverse(), (left * l.inverse() * r).inverse()]
            } else {
                [(w * l).inverse(), (w * r).inverse()]
            };
            let views = rd.render(&cams, m).expect("render");
            let (wd, ht) = (k.width as usize, k.height as usize);
            let mut gl = views[0].gray.clone();
            let mut gr = views[1].gray.clone();
            model.degrade(&mut gl, wd, ht, &mut nl);
            model.degrade(&mut gr, wd, ht, &mut nr);
            Frame {
                cams,
                left: ImageF32::from_u8(wd, ht, &gl).expect("image"),
                right: ImageF32::from_u8(wd, ht, &gr).expect("image"),
                views,
            }
        })
        .collect();
    (k, out)
}
