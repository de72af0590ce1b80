//! `agv track FRAME0 FRAME1 --points FILE.json`: points tracked from one frame into the next by
//! pyramidal Lucas–Kanade, as JSON, timed on request.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{load_pair, median};

/// The arguments of `agv track`.
#[derive(clap::Args)]
pub struct TrackArgs {
    frame0: PathBuf,
    frame1: PathBuf,
    /// The points: {"points": [[x, y], ...]} (pixel centres at integers); a file of
    /// `agv corners --json` ({"corners": [[x, y, score], ...]}) also does.
    #[arg(long, value_name = "FILE.json")]
    points: PathBuf,
    /// Side of the square window, pixels (odd; 21 as OpenCV's default).
    #[arg(long, default_value_t = 21)]
    window: usize,
    /// Pyramid levels above the image (3 as OpenCV's maxLevel 3).
    #[arg(long, default_value_t = 3)]
    levels: usize,
    /// Write {"tracks": [[x, y, u, v] or null, ...]} here, one per point in order.
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Track this many times and print the median milliseconds of the tracking alone (both
    /// pyramids included, image and point loading excluded).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
}

impl TrackArgs {
    /// Track the points and write (or print) the tracks; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        use agv::perception::flow::{LkParams, PyramidLk};
        let paths = [self.frame0.as_path(), self.frame1.as_path()];
        let (points, window, levels) = (&self.points, self.window, self.levels);
        let (json, repeat) = (self.json.as_deref(), self.repeat);
        if repeat == 0 {
            return Err("--repeat must be at least 1".into());
        }
        if window < 3 || window % 2 == 0 || window > 101 {
            return Err(format!(
                "--window {window}: must be odd, from 3 to 101 pixels"
            ));
        }
        if levels > 8 {
            return Err(format!("--levels {levels}: at most 8"));
        }
        let [f0, f1] = load_pair(paths, "the two frames must be of one size")?;
        let pts = load_points(points)?;
        let mut lk = PyramidLk::new(LkParams {
            half_window: window / 2,
            levels,
            ..LkParams::default()
        });
        let mut ms = Vec::with_capacity(repeat);
        let mut out = Vec::new();
        for _ in 0..repeat {
            let t = std::time::Instant::now();
            out = lk.track(&f0, &f1, &pts)?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let tracks: Vec<serde_json::Value> = pts
            .iter()
            .zip(&out)
            .map(|(p, q)| match q {
                Some(q) => serde_json::json!([p.0, p.1, q.0 - p.0, q.1 - p.1]),
                None => serde_json::Value::Null,
            })
            .collect();
        let doc = serde_json::json!({ "tracks": tracks });
        match json {
            Some(p) => std::fs::write(p, doc.to_string())
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
            None => println!("{doc}"),
        }
        eprintln!(
            "{} of {} points tracked ({window} x {window} window, {levels} levels)",
            out.iter().filter(|q| q.is_some()).count(),
            pts.len()
        );
        if repeat > 1 {
            let fastest = ms.iter().copied().fold(f64::INFINITY, f64::min);
            println!(
                "median {:.3} ms over {repeat} runs, fastest {fastest:.3} ms (tracking {} points)",
                median(ms),
                pts.len()
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// The points of a JSON file: {"points": [[x, y], ...]} or {"corners": [[x, y, ...], ...]}.
fn load_points(path: &Path) -> Result<Vec<(f32, f32)>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read the points: {e}", path.display()))?;
    let doc: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        format!(
            "{}:{}:{}: not JSON: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })?;
    let list = doc
        .get("points")
        .or_else(|| doc.get("corners"))
        .and_then(|v| v.as_array())
        .ok_or_else(|| {
            format!(
                "{}: expected {{\"points\": [[x, y], ...]}} (or agv corners' {{\"corners\": ...}})",
                path.display()
            )
        })?;
    list.iter()
        .enumerate()
        .map(|(i, p)| {
            let xy = p.as_array().filter(|a| a.len() >= 2).and_then(|a| {
                let (x, y) = (a[0].as_f64()?, a[1].as_f64()?);
                (x.is_finite() && y.is_finite()).then_some((x as f32, y as f32))
            });
            xy.ok_or_else(|| {
                format!(
                    "{}: point {i} is not [x, y] with two finite numbers: {p}",
                    path.display()
                )
            })
        })
        .collect()
}
