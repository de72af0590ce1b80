//! Corner detection (seed §3). One interface for every detector, so the CLI, a world or robot
//! file and the closed loop pick one by name.

pub mod harris;

use super::image::ImageF32;

/// A detected corner: subpixel position (pixel centres at integers) and the detector's score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    pub x: f32,
    pub y: f32,
    pub score: f32,
}

/// A corner detector that keeps its buffers between frames.
pub trait CornerDetector {
    fn name(&self) -> &'static str;
    /// Corners of `img`, best score first.
    fn detect(&mut self, img: &ImageF32) -> Vec<Corner>;
}

/// The detectors there are, by name.
pub const DETECTORS: &[&str] = &["harris"];

/// A detector by name, with its default parameters.
pub fn by_name(name: &str, max_corners: usize) -> Option<Box<dyn CornerDetector>> {
    match name {
        "harris" => Some(Box::new(harris::Harris::new(harris::HarrisParams {
            max_corners,
            ..Default::default()
        }))),
        _ => None,
    }
}

/// Keep at most `max` of `cands` (sorted best first) with good spatial spread: the image is cut
/// into `bx` x `by` buckets and the buckets take turns giving up their best remaining corner.
pub fn select_spread(
    cands: &[Corner],
    width: usize,
    height: usize,
    max: usize,
    bx: usize,
    by: usize,
) -> Vec<Corner> {
    if cands.len() <= max {
        return cands.to_vec();
    }
    let mut buckets: Vec<Vec<Corner>> = vec![Vec::new(); bx * by];
    for c in cands {
        let i = ((c.x.max(0.0) as usize * bx) / width.max(1)).min(bx - 1);
        let j = ((c.y.max(0.0) as usize * by) / height.max(1)).min(by - 1);
        buckets[j * bx + i].push(*c);
    }
    let mut out = Vec::with_capacity(max);
    let mut round = 0;
    while out.len() < max {
        let mut any = false;
        for b in &buckets {
            if let Some(c) = b.get(round) {
                out.push(*c);
                any = true;
                if out.len() == max {
                    break;
                }
            }
        }
        if !any {
            break;
        }
        round += 1;
    }
    out.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    out
}
