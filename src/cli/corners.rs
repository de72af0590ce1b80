//! `agv corners IMAGE`: the corners a detector finds in one image, as JSON, timed on request and
//! drawn on request.

use agv::perception::corners::DetectorKind;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{load_gray, median};

/// The arguments of `agv corners`.
#[derive(clap::Args)]
pub struct CornersArgs {
    image: PathBuf,
    /// The corner detector (harris, wang-brady, susan).
    #[arg(long, default_value = "harris", value_parser = str::parse::<DetectorKind>)]
    detector: DetectorKind,
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// Write {"corners": [[x, y, score], ...]} here (pixel centres at integers, best first).
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Detect this many times and print the median milliseconds of detection alone.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Write the image with the corners marked here (a red ring round each, its centre
    /// pixel yellow).
    #[arg(long, value_name = "FILE.png")]
    draw: Option<PathBuf>,
}

impl CornersArgs {
    /// Detect the corners and write (or print) them; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        let (path, detector, max, repeat) = (&self.image, self.detector, self.max, self.repeat);
        let (json, draw) = (self.json.as_deref(), self.draw.as_deref());
        if max == 0 || repeat == 0 {
            return Err("--max and --repeat must be at least 1".into());
        }
        let mut det = detector.build(max);
        let img = load_gray(path)?;
        let mut ms = Vec::with_capacity(repeat);
        let mut found = Vec::new();
        for _ in 0..repeat {
            let t = std::time::Instant::now();
            found = det.detect(&img);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let doc = serde_json::json!({ "corners": found.iter().map(|c| [c.x, c.y, c.score]).collect::<Vec<_>>() });
        match json {
            Some(p) => std::fs::write(p, doc.to_string())
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
            None => println!("{doc}"),
        }
        if let Some(p) = draw {
            draw_corners(&img, &found, p)?;
        }
        eprintln!(
            "{} corners by {} in {}x{}",
            found.len(),
            det.name(),
            img.width,
            img.height
        );
        if repeat > 1 {
            let fastest = ms.iter().copied().fold(f64::INFINITY, f64::min);
            println!(
                "median {:.3} ms over {repeat} runs, fastest {fastest:.3} ms ({})",
                median(ms),
                det.name()
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// The gray image in colour with a red ring of radius 3 round each corner and its nearest pixel
/// yellow, written as PNG.
fn draw_corners(
    img: &agv::perception::image::ImageF32,
    corners: &[agv::perception::corners::Corner],
    path: &Path,
) -> Result<(), String> {
    let mut out = super::Canvas::new(img, 1.0);
    for c in corners {
        out.ring(c.x, c.y, [255, 40, 40]);
        out.put(c.x, c.y, [255, 230, 0]);
    }
    out.save(path)
}
