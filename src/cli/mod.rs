//! The `agv` subcommands, one file each: every file holds a `clap::Args` struct with that
//! subcommand's arguments and a `run` method that does it. This file holds what several of them
//! share: the flags two or more take alike, and loading the robot, the worlds and the images.

use std::path::{Path, PathBuf};

use agv::robot::Robot;

pub mod check;
pub mod corners;
pub mod droid;
pub mod flow;
pub mod observables;
pub mod render;
pub mod run;
pub mod scenarios;
pub mod stereo;
pub mod sweep;
pub mod track;
pub mod ttc;
pub mod view;

/// `--seed`: the seed of a simulated run (`agv run`, `agv render`).
#[derive(clap::Args)]
pub struct SeedArg {
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `--detector`: the corner detector by name, harris by default (`agv flow`, `agv droid`).
#[derive(clap::Args)]
pub struct DetectorArg {
    /// The corner detector (harris, wang-brady, susan).
    #[arg(
        long,
        default_value = "harris",
        value_parser = str::parse::<agv::perception::corners::DetectorKind>
    )]
    detector: agv::perception::corners::DetectorKind,
}

/// The `worlds/` folder: where `agv run` and `agv scenarios` look by default; the current
/// folder's if it has one (a checkout's root), else that of the checkout this binary was built
/// from (see [`agv::robot::Robot::default_path`]).
fn default_worlds_dir() -> PathBuf {
    let here = PathBuf::from("worlds");
    if here.is_dir() {
        return here;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("worlds")
}

/// The robot of `--robot`, or the default robot file without it.
fn load_robot(path: Option<&Path>) -> Result<Robot, String> {
    let p = path.map_or_else(Robot::default_path, Path::to_path_buf);
    Robot::load(&p).map_err(|e| e.to_string())
}

/// The `.toml` world files of a folder, sorted; an error if there are none.
fn world_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: cannot list worlds: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!(
            "{}: no .toml world files in this folder",
            dir.display()
        ));
    }
    Ok(files)
}

/// The median of a non-empty list of timings (the upper one of an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Load an image file as 8-bit gray, with an error that names the file.
fn load_gray(path: &Path) -> Result<agv::perception::image::ImageF32, String> {
    let img = image::open(path).map_err(|e| {
        format!(
            "{}: cannot read the image: {e} (PNG files are supported)",
            path.display()
        )
    })?;
    let g = img.to_luma8();
    agv::perception::image::ImageF32::from_u8(g.width() as usize, g.height() as usize, g.as_raw())
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Two images that must be of one size (`why` says so in the error).
fn load_pair(
    paths: [&Path; 2],
    why: &str,
) -> Result<[agv::perception::image::ImageF32; 2], String> {
    let a = load_gray(paths[0])?;
    let b = load_gray(paths[1])?;
    same_size(paths, [&a, &b], why)?;
    Ok([a, b])
}

/// An error naming both files unless the two images are of one size (`why` says why they must).
fn same_size(
    paths: [&Path; 2],
    images: [&agv::perception::image::ImageF32; 2],
    why: &str,
) -> Result<(), String> {
    let [a, b] = images;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!(
            "{} is {}x{} but {} is {}x{}: {why}",
            paths[0].display(),
            a.width,
            a.height,
            paths[1].display(),
            b.width,
            b.height
        ));
    }
    Ok(())
}

/// A gray image of a frames folder (`name` inside `dir`), which must be the size of the camera in
/// its `index` file.
fn read_frame_image(
    dir: &Path,
    name: &str,
    size: (usize, usize),
    index: &Path,
) -> Result<image::GrayImage, String> {
    let p = dir.join(name);
    let img = image::open(&p)
        .map_err(|e| format!("{}: cannot read the image: {e}", p.display()))?
        .to_luma8();
    if (img.width() as usize, img.height() as usize) != size {
        return Err(format!(
            "{}: is {}x{}, but the camera in {} is {}x{}",
            p.display(),
            img.width(),
            img.height(),
            index.display(),
            size.0,
            size.1
        ));
    }
    Ok(img)
}

/// A drawing over a gray image, for the `--draw` of `agv corners`, `agv flow` and `agv ttc`: the
/// image in colour, dimmed by a factor, with pixels put at subpixel positions (rounded; those
/// outside ignored).
struct Canvas(image::RgbImage);

impl Canvas {
    /// `img` in gray, each level times `dim`.
    fn new(img: &agv::perception::image::ImageF32, dim: f32) -> Canvas {
        let (w, h) = (img.width as u32, img.height as u32);
        Canvas(image::RgbImage::from_fn(w, h, |x, y| {
            let v = (img.get(x as usize, y as usize).clamp(0.0, 255.0) * dim) as u8;
            image::Rgb([v, v, v])
        }))
    }

    /// Colour the pixel nearest (x, y).
    fn put(&mut self, x: f32, y: f32, c: [u8; 3]) {
        let (x, y) = (x.round(), y.round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < self.0.width() && (y as u32) < self.0.height() {
            self.0.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    }

    /// A ring of radius 3 about (x, y).
    fn ring(&mut self, x: f32, y: f32, c: [u8; 3]) {
        for k in 0..24 {
            let a = k as f32 * std::f32::consts::TAU / 24.0;
            self.put(x + 3.0 * a.cos(), y + 3.0 * a.sin(), c);
        }
    }

    /// Write it as PNG, with an error that names the file.
    fn save(&self, path: &Path) -> Result<(), String> {
        self.0
            .save(path)
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))
    }
}
