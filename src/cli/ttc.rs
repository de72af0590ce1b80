//! `agv ttc FRAME0 FRAME1`: time to contact from the optic flow of two frames (seed §7): the
//! dominant surface, the focus of expansion, coplanar groups and closed contours, each with its
//! divergence, curl, deformation, τ and orientation; as JSON, timed and drawn on request.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agv::perception::flow::{EdgeFlow, FlowParams};
use agv::perception::ttc::{
    Focal, Region, RegionKind, TimeToContact, TtcFrame, TtcParams, tau_colour,
};

use super::{DetectorArg, load_pair, median};

/// The arguments of `agv ttc`.
#[derive(clap::Args)]
pub struct TtcArgs {
    frame0: PathBuf,
    frame1: PathBuf,
    #[command(flatten)]
    detector: DetectorArg,
    /// Corners detected in FRAME0.
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// The camera's focal length, pixels: with it the slant of each surface is reported (the
    /// time to contact and the tilt need no calibration).
    #[arg(long, value_name = "PIXELS")]
    focal: Option<f64>,
    /// The principal point "X,Y", pixels (default: the image centre); used with --focal.
    #[arg(long, value_name = "X,Y")]
    centre: Option<String>,
    /// Write {"tau_frames", "divergence", "foe", "groups": [...], "contours": [...]} here.
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Write FRAME0 with the groups' points and the closed contours coloured by τ (red near,
    /// through yellow, to green far; grey not approaching), the closed outlines (--outlines) the
    /// same in lines three pixels wide, the dominant surface's inliers as small dots and the
    /// focus of expansion as a white cross.
    #[arg(long, value_name = "FILE.png")]
    draw: Option<PathBuf>,
    /// Compute this many times and print the median milliseconds of the flow and of the
    /// time-to-contact stage on top of it.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Also the closed outlines: the faces of the contour graph, rings of contours joined at
    /// their junctions and across short gaps, each a region with its area rate (kind
    /// "outline")
    #[arg(long)]
    outlines: bool,
}

impl TtcArgs {
    /// Compute and write (or print) the time to contact; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        if self.max == 0 || self.repeat == 0 {
            return Err("--max and --repeat must be at least 1".into());
        }
        let paths = [self.frame0.as_path(), self.frame1.as_path()];
        let [f0, f1] = load_pair(paths, "the two frames must be of one size")?;
        let focal = self.focal(f0.width, f0.height)?;
        let mut ef = EdgeFlow::new(
            FlowParams::default(),
            self.detector.detector.build(self.max),
            agv::perception::flow::FlowMethod::Wave.build(),
        );
        let stage = TimeToContact::new(TtcParams {
            outlines: self.outlines.then(Default::default),
            ..TtcParams::default()
        });
        let (mut flow_ms, mut ttc_ms) = (Vec::new(), Vec::new());
        let mut out = (Default::default(), TtcFrame::default());
        for _ in 0..self.repeat {
            let t = std::time::Instant::now();
            let field = ef.compute(&f0, &f1)?;
            let t1 = std::time::Instant::now();
            let frame = stage.process(&field, focal);
            ttc_ms.push(t1.elapsed().as_secs_f64() * 1e3);
            flow_ms.push((t1 - t).as_secs_f64() * 1e3);
            out = (field, frame);
        }
        let (field, frame): (agv::perception::flow::FlowField, TtcFrame) = out;
        let doc = to_json(&frame);
        match &self.json {
            Some(p) => std::fs::write(p, doc.to_string())
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
            None => println!("{doc}"),
        }
        if let Some(p) = &self.draw {
            draw(&f0, &frame, p)?;
        }
        let tau = frame.dominant.as_ref().and_then(|d| d.contact.tau_frames);
        eprintln!(
            "{} corners tracked; dominant surface: {}; focus of expansion: {}; {} coplanar groups, {} closed contours",
            field.corners.len(),
            tau.map_or("not approaching".into(), |t| format!("τ {t:.2} frames")),
            frame
                .foe
                .map_or("none".into(), |e| format!("({:.1}, {:.1})", e[0], e[1])),
            frame.groups.len(),
            frame.contours.len()
        );
        if self.repeat > 1 {
            println!(
                "median over {} runs: flow {:.3} ms, time to contact {:.3} ms on top",
                self.repeat,
                median(flow_ms),
                median(ttc_ms)
            );
        }
        Ok(ExitCode::SUCCESS)
    }

    /// The nominal camera of --focal and --centre, if given.
    fn focal(&self, w: usize, h: usize) -> Result<Option<Focal>, String> {
        let Some(f) = self.focal else {
            return match self.centre {
                Some(_) => Err("--centre needs --focal".into()),
                None => Ok(None),
            };
        };
        if !(f.is_finite() && f > 0.0) {
            return Err(format!("--focal {f}: must be a positive number of pixels"));
        }
        let (cx, cy) = match &self.centre {
            None => ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0),
            Some(s) => {
                let v: Vec<f64> = s
                    .split(',')
                    .map(|t| t.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("--centre {s}: expected two numbers, \"X,Y\""))?;
                match v[..] {
                    [x, y] if x.is_finite() && y.is_finite() => (x, y),
                    _ => return Err(format!("--centre {s}: expected two numbers, \"X,Y\"")),
                }
            }
        };
        Ok(Some(Focal { f, cx, cy }))
    }
}

/// A region as JSON: its points and everything its fit says.
fn region_json(r: &Region) -> serde_json::Value {
    let c = &r.contact;
    serde_json::json!({
        "kind": r.kind.name(),
        "points": r.points,
        "tau_frames": r.tau_frames(),
        "tau_divergence_frames": c.tau_frames,
        "tau_area_frames": r.area.and_then(|a| a.tau_frames()),
        "divergence": c.divergence,
        "divergence_sigma": r.fit.divergence_sigma,
        "curl": c.curl,
        "deformation": [c.deformation.0, c.deformation.1],
        "slant_deg": c.slant_deg,
        "tilt_deg": c.tilt_deg,
        "flow": r.fit.affine.u0,
        "inliers": r.fit.inliers,
        "constraints": r.fit.offered,
        "invariant_change": r.invariant_change,
    })
}

/// The JSON `agv ttc --json` writes.
fn to_json(frame: &TtcFrame) -> serde_json::Value {
    let d = frame.dominant.as_ref();
    serde_json::json!({
        "tau_frames": d.and_then(|d| d.contact.tau_frames),
        "divergence": d.map(|d| d.contact.divergence),
        "dominant": d.map(region_json),
        "foe": frame.foe,
        "groups": frame.groups.iter().map(region_json).collect::<Vec<_>>(),
        "contours": frame.contours.iter().map(region_json).collect::<Vec<_>>(),
    })
}

fn draw(
    img: &agv::perception::image::ImageF32,
    frame: &TtcFrame,
    path: &Path,
) -> Result<(), String> {
    let mut out = super::Canvas::new(img, 0.5);
    let (w, h) = (img.width as u32, img.height as u32);
    if let Some(d) = &frame.dominant {
        for p in &d.points {
            out.put(p[0], p[1], [90, 160, 255]);
        }
    }
    for r in &frame.contours {
        let c = tau_colour(r.tau_frames(), 2.0);
        // An outline's boundary wider than a contour's, to tell them apart.
        let w: i32 = if r.kind == RegionKind::Outline { 1 } else { 0 };
        for p in &r.points {
            for dy in -w..=w {
                for dx in -w..=w {
                    out.put(p[0] + dx as f32, p[1] + dy as f32, c);
                }
            }
        }
    }
    for r in &frame.groups {
        let c = tau_colour(r.tau_frames(), 2.0);
        for p in &r.points {
            for dy in -2..=2 {
                for dx in -2..=2 {
                    out.put(p[0] + dx as f32, p[1] + dy as f32, c);
                }
            }
        }
    }
    if let Some(e) = frame.foe {
        for k in -8..=8 {
            out.put(e[0] as f32 + k as f32, e[1] as f32, [255, 255, 255]);
            out.put(e[0] as f32, e[1] as f32 + k as f32, [255, 255, 255]);
        }
    }
    // The colour scale along the bottom: 1 to 1000 frames, logarithmic.
    for x in 0..w.min(300) {
        let t = 10f64.powf(3.0 * f64::from(x) / 300.0);
        for y in h.saturating_sub(6)..h {
            out.put(x as f32, y as f32, tau_colour(Some(t), 2.0));
        }
    }
    out.save(path)
}
