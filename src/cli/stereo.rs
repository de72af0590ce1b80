//! `agv stereo LEFT RIGHT`: corners matched between a rectified stereo pair (seed §4), as JSON,
//! timed on request.

use agv::perception::corners::DetectorKind;
use std::path::PathBuf;
use std::process::ExitCode;

use super::{load_pair, median};

/// The arguments of `agv stereo`.
#[derive(clap::Args)]
pub struct StereoArgs {
    left: PathBuf,
    right: PathBuf,
    /// Largest disparity searched, pixels.
    #[arg(long, default_value_t = 160.0)]
    max_disparity: f32,
    /// The corner detector (harris, wang-brady, susan).
    #[arg(long, default_value = "harris", value_parser = str::parse::<DetectorKind>)]
    detector: DetectorKind,
    /// Corners per image.
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// Skip the disparity-gradient verification (mutual-best matching alone).
    #[arg(long)]
    no_verify: bool,
    /// Candidates per left corner: 1 is the seed's mutual best; more lets the neighbours'
    /// disparity-gradient support choose among them (PMF).
    #[arg(long, default_value_t = 1)]
    candidates: usize,
    /// Write {"matches": [[x, y, d], ...]} here: (x, y) in the left image, d = x_left - x_right.
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Match this many times and print the median milliseconds of matching alone (corner
    /// detection and image loading excluded).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
}

impl StereoArgs {
    /// Detect corners in both images, match them and write (or print) the matches; 2 on bad
    /// input.
    pub fn run(&self) -> Result<ExitCode, String> {
        use agv::perception::stereo::{StereoMatcher, StereoParams};
        let paths = [self.left.as_path(), self.right.as_path()];
        let (detector, max) = (self.detector, self.max);
        let (json, repeat) = (self.json.as_deref(), self.repeat);
        if max == 0 || repeat == 0 || self.candidates == 0 {
            return Err("--max, --repeat and --candidates must be at least 1".into());
        }
        let verify = !self.no_verify;
        let params_candidates = self.candidates;
        let params = StereoParams {
            max_disparity: self.max_disparity,
            verify,
            candidates: self.candidates,
            ..Default::default()
        };
        params
            .validate()
            .map_err(|e| format!("--max-disparity: {e}"))?;
        let mut det = detector.build(max);
        let [l, r] = load_pair(paths, "a rectified pair has two images of one size")?;
        let (lc, rc) = (det.detect(&l), det.detect(&r));
        let mut matcher = StereoMatcher::new(params);
        let mut ms = Vec::with_capacity(repeat);
        let mut found = Vec::new();
        for _ in 0..repeat {
            let t = std::time::Instant::now();
            found = matcher.match_pair(&l, &r, &lc, &rc);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let doc = serde_json::json!({
            "matches": found.iter().map(|m| [m.left[0], m.left[1], m.disparity]).collect::<Vec<_>>()
        });
        match json {
            Some(p) => std::fs::write(p, doc.to_string())
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
            None => println!("{doc}"),
        }
        let st = matcher.stats;
        eprintln!(
            "{} + {} {} corners, {} candidate pairs, {} {}, {} accepted{}",
            st.left_corners,
            st.right_corners,
            det.name(),
            st.candidates,
            st.mutual,
            if params_candidates > 1 {
                "paired by support"
            } else {
                "mutual best"
            },
            st.accepted,
            if verify {
                " by the DGL"
            } else {
                " (no verification)"
            }
        );
        if repeat > 1 {
            println!(
                "median {:.3} ms over {repeat} runs (stereo matching)",
                median(ms)
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}
