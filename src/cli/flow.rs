//! `agv flow FRAME0 FRAME1 [--then FRAME...]`: optic flow between two frames the seed's way
//! (§6), or along a sequence of them as the loop runs it, as JSON, timed and drawn on request.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{DetectorArg, load_gray, load_pair, median, same_size};

/// The arguments of `agv flow`.
#[derive(clap::Args)]
pub struct FlowArgs {
    frame0: PathBuf,
    frame1: PathBuf,
    /// More frames after FRAME1: the flow then runs along the sequence FRAME0, FRAME1, ... as
    /// the loop runs it (each frame smoothed, its pyramid built and its corners detected once,
    /// and kept for the next pair). --json and --draw then give the last pair's flow, and
    /// --repeat times each frame of the sequence (from the second), run that many times.
    #[arg(long, value_name = "FRAME", num_args = 1..)]
    then: Vec<PathBuf>,
    /// Propagation along the contours: wave (Gong–Brady–Wang wave–diffusion), hildreth, or
    /// gong-brady (Hildreth's with the second-order constraint).
    #[arg(
        long,
        default_value = "wave",
        value_parser = str::parse::<agv::perception::flow::FlowMethod>
    )]
    method: agv::perception::flow::FlowMethod,
    #[command(flatten)]
    detector: DetectorArg,
    /// Corners detected in FRAME0 (those on a contour are tracked).
    #[arg(long, default_value_t = 500)]
    max: usize,
    /// Write {"corners": [[x, y, u, v], ...], "edges": [[x, y, u, v, nx, ny, normal, source],
    /// ...]} here: (u, v) the displacement from FRAME0 to FRAME1, pixels (null where the edgel
    /// has no estimate); (nx, ny) the unit gradient; `normal` the measured normal component
    /// (null where it could not be measured); `source` where (u, v) comes from: "contour"
    /// (propagated from a corner along the contour), "neighbours" (the normal flow with the
    /// nearest corners' tangential component), "normal-only" (no corner reaches it: the
    /// tangential component is the smoothest guess), "none" (no estimate).
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Compute this many times and print the median milliseconds of the flow computation
    /// alone, and of each stage.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Write FRAME0 with the contours, the flow along them and at the corners drawn as
    /// arrows (scaled by --scale) here.
    #[arg(long, value_name = "FILE.png")]
    draw: Option<PathBuf>,
    /// Arrow length per pixel of flow, for --draw.
    #[arg(long, default_value_t = 8.0)]
    scale: f32,
}

impl FlowArgs {
    /// Compute the flow and write (or print) it; 2 on bad input.
    pub fn run(&self) -> Result<ExitCode, String> {
        use agv::perception::flow::{self, EdgeFlow, FlowParams};
        let paths = [self.frame0.as_path(), self.frame1.as_path()];
        let (method, detector, max) = (self.method, self.detector.detector, self.max);
        let (json, repeat) = (self.json.as_deref(), self.repeat);
        let draw = self.draw.as_deref().map(|p| (p, self.scale));
        if max == 0 || repeat == 0 {
            return Err("--max and --repeat must be at least 1".into());
        }
        if let Some((_, scale)) = draw
            && !(scale.is_finite() && scale > 0.0)
        {
            return Err(format!("--scale {scale}: must be a positive number"));
        }
        let propagation = method.build();
        let det = detector.build(max);
        let mut ef = EdgeFlow::new(FlowParams::default(), det, propagation);
        let mut ms = Vec::with_capacity(repeat);
        let mut stages: Vec<flow::FlowStepTimes> = Vec::with_capacity(repeat);
        let mut field = Default::default();
        let [mut f0, f1] = load_pair(paths, "the two frames must be of one size")?;
        if self.then.is_empty() {
            for _ in 0..repeat {
                let t = std::time::Instant::now();
                field = ef.compute(&f0, &f1)?;
                ms.push(t.elapsed().as_secs_f64() * 1e3);
                stages.push(ef.stage_ms);
            }
        } else {
            // The whole sequence loaded first, each frame checked against the first's size.
            let mut frames = vec![f0.clone(), f1];
            for p in &self.then {
                let f = load_gray(p)?;
                same_size(
                    [self.frame0.as_path(), p.as_path()],
                    [&f0, &f],
                    "the frames of a sequence must be of one size",
                )?;
                frames.push(f);
            }
            for _ in 0..repeat {
                ef.reset();
                for (k, f) in frames.iter().enumerate() {
                    let t = std::time::Instant::now();
                    let out = ef.push(f, None)?;
                    if k > 0 {
                        ms.push(t.elapsed().as_secs_f64() * 1e3);
                        stages.push(ef.stage_ms);
                    }
                    if let Some(out) = out {
                        field = out;
                    }
                }
            }
            // The last pair's first frame, for --draw.
            f0 = frames[frames.len() - 2].clone();
        }
        let field: flow::FlowField = field;
        let edges: Vec<_> = field
            .contours
            .iter()
            .zip(&field.edgels)
            .flat_map(|(c, fl)| {
                c.edgels.iter().zip(fl).map(|(e, f)| {
                    let normal = f.normal.is_finite().then_some(f.normal);
                    let (u, v) = f.flow().unzip();
                    serde_json::json!([e.x, e.y, u, v, e.nx, e.ny, normal, f.source.name()])
                })
            })
            .collect();
        let doc = serde_json::json!({
            "corners": field.corners.iter().map(|c| [c.x, c.y, c.u, c.v]).collect::<Vec<_>>(),
            "edges": edges,
        });
        match json {
            Some(p) => std::fs::write(p, doc.to_string())
                .map_err(|e| format!("{}: cannot write: {e}", p.display()))?,
            None => println!("{doc}"),
        }
        if let Some((p, scale)) = draw {
            draw_flow(&f0, &field, scale, p)?;
        }
        eprintln!(
            "{} contours, {} edgels; {} {} corners, {} on contours tracked, {} lost; {} propagation, {} iterations at most",
            field.contours.len(),
            edges.len(),
            field.detected,
            ef.detector(),
            field.corners.len() + field.lost,
            field.lost,
            ef.method(),
            field.max_iterations
        );
        if ms.len() > 1 {
            let stage = |k: usize| median(stages.iter().map(|s| s.named()[k].1).collect());
            let runs = if self.then.is_empty() {
                format!("{repeat} runs")
            } else {
                format!(
                    "{} frames of a sequence of {} ({repeat} times)",
                    ms.len(),
                    self.then.len() + 2
                )
            };
            println!(
                "median {:.3} ms over {runs} (edge flow, {}): edges {:.3}, normal flow {:.3}, corners {:.3}, tracking {} corners {:.3}, propagation {:.3}",
                median(ms),
                ef.method(),
                stage(0),
                stage(1),
                stage(2),
                field.corners.len() + field.lost,
                stage(3),
                stage(4)
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// FRAME0 in gray with each contour's edgels tinted, an arrow of the propagated flow every
/// fourth edgel (green) and of the tracked flow at each corner (red, with a ring).
fn draw_flow(
    img: &agv::perception::image::ImageF32,
    field: &agv::perception::flow::FlowField,
    scale: f32,
    path: &Path,
) -> Result<(), String> {
    let mut out = super::Canvas::new(img, 0.6);
    for (c, fl) in field.contours.iter().zip(&field.edgels) {
        for e in &c.edgels {
            out.put(e.x, e.y, [80, 140, 255]);
        }
        for (e, f) in c.edgels.iter().zip(fl).step_by(4) {
            if let Some((u, v)) = f.flow() {
                arrow(&mut out, e.x, e.y, u * scale, v * scale, [60, 230, 60]);
            }
        }
    }
    for c in &field.corners {
        out.ring(c.x, c.y, [255, 40, 40]);
        arrow(&mut out, c.x, c.y, c.u * scale, c.v * scale, [255, 60, 60]);
    }
    out.save(path)
}

/// An arrow from (x, y) by (u, v), its head two short strokes back from the tip.
fn arrow(out: &mut super::Canvas, x: f32, y: f32, u: f32, v: f32, c: [u8; 3]) {
    let n = (u.hypot(v).ceil() as usize).clamp(1, 400);
    for k in 0..=n {
        let t = k as f32 / n as f32;
        out.put(x + t * u, y + t * v, c);
    }
    let len = u.hypot(v);
    if len > 3.0 {
        let (dx, dy) = (u / len, v / len);
        for side in [-1.0f32, 1.0] {
            for k in 0..4 {
                let s = k as f32;
                out.put(
                    x + u - s * (dx + side * 0.5 * -dy),
                    y + v - s * (dy + side * 0.5 * dx),
                    c,
                );
            }
        }
    }
}
