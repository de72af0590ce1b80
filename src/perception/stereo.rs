//! Sparse stereo on corners, the seed's two steps (§4, after Wang & Brady 1992):
//!
//! 1. **Matching.** Fixed-size windows round every corner. For each left corner the right corners
//!    inside the epipolar band (same row ± a tolerance on a rectified pair) and the disparity range
//!    are candidates; the normalised cross-correlation (NCC) of the windows scores them. The best
//!    right for each left and the best left for each right are found, and pairs that choose each
//!    other are kept. The disparity is refined to subpixel by a parabola through the NCC at the
//!    best right position and its two horizontal neighbours.
//! 2. **Verification** with the disparity-gradient limit (DGL, Pollard, Mayhew & Frisby 1985;
//!    Burt & Julesz 1980). For two matches the disparity gradient is |Δd| over their separation in
//!    the cyclopean image (the mean of the left and right positions). The support of a match is the
//!    number of its neighbours within the limit; the mean local disparity gradient is kept with it as
//!    the statistical measure of that support. Matches without enough support are dropped, and the
//!    support of the others is counted again among the survivors until nothing changes.
//!
//! Accepted matches triangulate into 3-D points in the left optical frame (x right, y down, z
//! forward) with a covariance propagated from the pixel and disparity uncertainty.

use crate::perception::PerceptionError;
use nalgebra::{Matrix3, Vector3};

use super::corners::{Corner, CornerDetector};
use super::image::{ImageError, ImageF32};
use super::rectification::{RectificationEstimate, SelfCalibration};

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the sparse stereo matcher: window, epipolar band, disparity range and the
/// thresholds of the match and its disparity-gradient verification.
pub struct StereoParams {
    /// Half size of the correlation window: (2 h + 1)² pixels.
    pub half_window: usize,
    /// Largest row difference between a left corner and its right candidates, pixels.
    pub epipolar_tolerance: f32,
    /// Disparity range searched, pixels (d = x_left − x_right).
    pub min_disparity: f32,
    /// Upper end of the disparity range searched, pixels.
    pub max_disparity: f32,
    /// A mutual best pair must correlate at least this well.
    pub min_ncc: f32,
    /// Run the DGL verification (off: mutual-best matching alone, for comparison).
    pub verify: bool,
    /// Candidates kept per left corner. 1 is the seed's matching: mutual best pairs only.
    /// More (PMF's way, Pollard, Mayhew & Frisby 1985) keeps each corner's best few right
    /// corners and lets the disparity-gradient support of its neighbours' candidates choose
    /// among them, one to one, before the verification.
    pub candidates: usize,
    /// The disparity-gradient limit. PMF and human stereopsis use 1; on our noisy sparse corners
    /// 0.5 halves the wrong matches that survive on repetitive racking at the cost of 5% of the
    /// right ones (tests/vision.rs), and the floor (gradient about B / h = 0.2) stays within it.
    pub dgl_limit: f32,
    /// Neighbours are the matches within this cyclopean distance, pixels...
    pub support_radius: f32,
    /// ... at most this many of them, nearest first.
    pub max_neighbours: usize,
    /// A match needs at least this many neighbours within the limit...
    pub min_support: usize,
    /// ... and at least this share of its neighbours.
    pub min_support_fraction: f32,
}

impl Default for StereoParams {
    fn default() -> Self {
        StereoParams {
            half_window: 5,
            epipolar_tolerance: 1.5,
            min_disparity: 0.5,
            max_disparity: 160.0,
            min_ncc: 0.8,
            verify: true,
            candidates: 1,
            dgl_limit: 0.5,
            support_radius: 60.0,
            max_neighbours: 8,
            min_support: 2,
            min_support_fraction: 0.5,
        }
    }
}

impl StereoParams {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let pos = |v: f32, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PerceptionError::parameter(
                    name,
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        pos(self.max_disparity, "max_disparity")?;
        pos(self.dgl_limit, "dgl_limit")?;
        pos(self.support_radius, "support_radius")?;
        if !(self.epipolar_tolerance.is_finite() && self.epipolar_tolerance >= 0.0) {
            return Err(PerceptionError::parameter(
                "epipolar_tolerance",
                format!("must be 0 or more pixels, got {}", self.epipolar_tolerance),
            ));
        }
        if !(self.min_disparity.is_finite() && self.min_disparity < self.max_disparity) {
            return Err(PerceptionError::parameter(
                "min_disparity",
                format!(
                    "({}) must be below max_disparity ({})",
                    self.min_disparity, self.max_disparity
                ),
            ));
        }
        if !(-1.0..=1.0).contains(&self.min_ncc) {
            return Err(PerceptionError::parameter(
                "min_ncc",
                format!("must lie in [-1, 1], got {}", self.min_ncc),
            ));
        }
        if self.half_window == 0 || self.half_window > 32 {
            return Err(PerceptionError::parameter(
                "half_window",
                format!("must be 1..=32 pixels, got {}", self.half_window),
            ));
        }
        if !(0.0..=1.0).contains(&self.min_support_fraction) {
            return Err(PerceptionError::parameter(
                "min_support_fraction",
                format!("must lie in [0, 1], got {}", self.min_support_fraction),
            ));
        }
        Ok(())
    }
}

/// A matched corner pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    /// Subpixel corner position in the left image.
    pub left: [f32; 2],
    /// Position of the match in the right image (on the left corner's row band).
    pub right: [f32; 2],
    /// x_left − x_right, subpixel, pixels.
    pub disparity: f32,
    /// NCC of the two windows.
    pub ncc: f32,
    /// Neighbours within the disparity-gradient limit (0 before verification).
    pub support: u32,
    /// Neighbours considered.
    pub neighbours: u32,
    /// Mean disparity gradient to the neighbours (NaN without neighbours or verification).
    pub mean_gradient: f32,
}

impl StereoMatch {
    /// Position in the cyclopean image.
    pub fn cyclopean(&self) -> [f32; 2] {
        [
            0.5 * (self.left[0] + self.right[0]),
            0.5 * (self.left[1] + self.right[1]),
        ]
    }
}

/// Counts of one matching run, for the record and the figures.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StereoStats {
    /// Corners detected in the left image.
    pub left_corners: usize,
    /// Corners detected in the right image.
    pub right_corners: usize,
    /// Pairs scored by NCC.
    pub candidates: usize,
    /// Pairs made by step 1: mutual best pairs above `min_ncc` (or, with `candidates` > 1, the
    /// pairs chosen by support).
    pub mutual: usize,
    /// After DGL verification.
    pub accepted: usize,
}

/// A sparse stereo matcher with its buffers.
pub struct StereoMatcher {
    /// The matcher's settings.
    pub params: StereoParams,
    left_patches: Vec<f32>,
    right_patches: Vec<f32>,
    left_ok: Vec<bool>,
    right_ok: Vec<bool>,
    right_order: Vec<usize>,
    /// Counts of the last matching run.
    pub stats: StereoStats,
}

/// Zero-mean, unit-norm window of `img` centred on pixel (x, y) into `out`; false when the window
/// leaves the image or is flat.
fn patch(img: &ImageF32, x: isize, y: isize, h: usize, out: &mut [f32]) -> bool {
    let hi = h as isize;
    if x < hi || y < hi || x + hi >= img.width as isize || y + hi >= img.height as isize {
        return false;
    }
    let side = 2 * h + 1;
    let mut sum = 0.0f32;
    for r in 0..side {
        let row = img.row((y - hi) as usize + r);
        let src = &row[(x - hi) as usize..(x - hi) as usize + side];
        out[r * side..(r + 1) * side].copy_from_slice(src);
        sum += src.iter().sum::<f32>();
    }
    let mean = sum / (side * side) as f32;
    let mut ss = 0.0f32;
    for v in out.iter_mut() {
        *v -= mean;
        ss += *v * *v;
    }
    // A window flatter than one gray level RMS carries no match.
    if ss < (side * side) as f32 {
        return false;
    }
    let inv = 1.0 / ss.sqrt();
    out.iter_mut().for_each(|v| *v *= inv);
    true
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl StereoMatcher {
    /// A matcher with empty buffers; they grow to the first frame's corner counts.
    pub fn new(params: StereoParams) -> StereoMatcher {
        StereoMatcher {
            params,
            left_patches: Vec::new(),
            right_patches: Vec::new(),
            left_ok: Vec::new(),
            right_ok: Vec::new(),
            right_order: Vec::new(),
            stats: StereoStats::default(),
        }
    }

    /// Both steps: mutual-best NCC matching, then (if `params.verify`) DGL verification.
    pub fn match_pair(
        &mut self,
        left: &ImageF32,
        right: &ImageF32,
        left_corners: &[Corner],
        right_corners: &[Corner],
    ) -> Vec<StereoMatch> {
        let band = self.params.epipolar_tolerance;
        self.match_pair_warped(left, right, left_corners, right_corners, |p| p, band)
    }

    /// Step 1: mutual-best NCC matches with subpixel disparity (unverified).
    pub fn match_corners(
        &mut self,
        left: &ImageF32,
        right: &ImageF32,
        left_corners: &[Corner],
        right_corners: &[Corner],
    ) -> Vec<StereoMatch> {
        let band = self.params.epipolar_tolerance;
        self.match_corners_warped(left, right, left_corners, right_corners, |p| p, band)
    }

    /// Both steps on a pair that `warp` rectifies: `warp` maps a point of the right image to
    /// where it lies in the rectified right image (the self-calibration's correction,
    /// `crate::perception::rectification`), and the band is `band` pixels either side of the left
    /// corner's row there. The windows are correlated in the images as they are; the band, the
    /// disparities and the matches' right positions are the rectified ones.
    pub fn match_pair_warped(
        &mut self,
        left: &ImageF32,
        right: &ImageF32,
        left_corners: &[Corner],
        right_corners: &[Corner],
        warp: impl Fn([f32; 2]) -> [f32; 2],
        band: f32,
    ) -> Vec<StereoMatch> {
        let mut m = self.match_corners_warped(left, right, left_corners, right_corners, warp, band);
        if self.params.verify {
            verify_dgl(&self.params, &mut m);
        }
        self.stats.accepted = m.len();
        m
    }

    /// Step 1 through `warp` with a band of `band` pixels (see [`Self::match_pair_warped`]).
    pub fn match_corners_warped(
        &mut self,
        left: &ImageF32,
        right: &ImageF32,
        left_corners: &[Corner],
        right_corners: &[Corner],
        warp: impl Fn([f32; 2]) -> [f32; 2],
        band: f32,
    ) -> Vec<StereoMatch> {
        let p = &self.params;
        let right_at: Vec<[f32; 2]> = right_corners.iter().map(|c| warp([c.x, c.y])).collect();
        let h = p.half_window;
        let n = (2 * h + 1) * (2 * h + 1);
        self.stats = StereoStats {
            left_corners: left_corners.len(),
            right_corners: right_corners.len(),
            ..Default::default()
        };
        let fill = |img: &ImageF32, cs: &[Corner], buf: &mut Vec<f32>, ok: &mut Vec<bool>| {
            buf.resize(cs.len() * n, 0.0);
            ok.clear();
            for (i, c) in cs.iter().enumerate() {
                let (x, y) = (c.x.round() as isize, c.y.round() as isize);
                ok.push(patch(img, x, y, h, &mut buf[i * n..(i + 1) * n]));
            }
        };
        fill(
            left,
            left_corners,
            &mut self.left_patches,
            &mut self.left_ok,
        );
        fill(
            right,
            right_corners,
            &mut self.right_patches,
            &mut self.right_ok,
        );
        // Right corners by row, so each left corner scans only its epipolar band.
        self.right_order.clear();
        self.right_order.extend(0..right_corners.len());
        self.right_order
            .sort_by(|&a, &b| right_at[a][1].total_cmp(&right_at[b][1]).then(a.cmp(&b)));
        let ry: Vec<f32> = self.right_order.iter().map(|&j| right_at[j][1]).collect();
        let keep = p.candidates.max(1);
        let mut scored: Vec<Vec<(f32, usize)>> = vec![Vec::new(); left_corners.len()];
        let mut best_r = vec![(f32::NEG_INFINITY, usize::MAX); left_corners.len()];
        let mut best_l = vec![(f32::NEG_INFINITY, usize::MAX); right_corners.len()];
        let mut candidates = 0usize;
        for (i, lc) in left_corners.iter().enumerate() {
            if !self.left_ok[i] {
                continue;
            }
            let lp = &self.left_patches[i * n..(i + 1) * n];
            let lo = ry.partition_point(|&y| y < lc.y - band);
            for &j in &self.right_order[lo..] {
                let rc = right_at[j];
                if rc[1] > lc.y + band {
                    break;
                }
                let d = lc.x - rc[0];
                if !self.right_ok[j] || d < p.min_disparity || d > p.max_disparity {
                    continue;
                }
                candidates += 1;
                let s = dot(lp, &self.right_patches[j * n..(j + 1) * n]);
                if keep > 1 && s >= p.min_ncc {
                    scored[i].push((s, j));
                }
                // Ties go to the lower index, so the result does not depend on scan order.
                if s > best_r[i].0 || (s == best_r[i].0 && j < best_r[i].1) {
                    best_r[i] = (s, j);
                }
                if s > best_l[j].0 || (s == best_l[j].0 && i < best_l[j].1) {
                    best_l[j] = (s, i);
                }
            }
        }
        self.stats.candidates = candidates;
        let chosen: Vec<(usize, usize, f32)> = if keep > 1 {
            for c in &mut scored {
                c.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                c.truncate(keep);
            }
            choose_by_support(p, left_corners, &right_at, &scored)
        } else {
            best_r
                .iter()
                .enumerate()
                .filter(|&(i, &(s, j))| j != usize::MAX && best_l[j].1 == i && s >= p.min_ncc)
                .map(|(i, &(s, j))| (i, j, s))
                .collect()
        };
        let mut out = Vec::new();
        let mut scratch = vec![0.0f32; n];
        for (i, j, s) in chosen {
            let (lc, rc) = (&left_corners[i], &right_corners[j]);
            let lp = &self.left_patches[i * n..(i + 1) * n];
            let (xl, yr) = (lc.x.round(), rc.y.round() as isize);
            let xr = rc.x.round();
            // NCC either side of the best right position for the parabola.
            let mut side = |dx: isize| {
                patch(right, xr as isize + dx, yr, h, &mut scratch).then(|| dot(lp, &scratch))
            };
            let offset = match (side(-1), side(1)) {
                (Some(a), Some(c)) => parabola_peak(a, s, c),
                _ => 0.0,
            };
            // The window's centre, moved by the subpixel offset, in the rectified image.
            let at = warp([xr + offset, rc.y]);
            let x_right = at[0];
            out.push(StereoMatch {
                left: [lc.x, lc.y],
                right: [x_right + (lc.x - xl), at[1]],
                disparity: xl - x_right,
                ncc: s,
                support: 0,
                neighbours: 0,
                mean_gradient: f32::NAN,
            });
        }
        self.stats.mutual = out.len();
        self.stats.accepted = out.len();
        out
    }
}

/// PMF's choice among candidates: each candidate (left i, right j) is supported by the neighbours
/// of corner i (within `support_radius` in the left image, nearest `max_neighbours`) that have at
/// least one candidate within the disparity-gradient limit of it; the candidates are then taken
/// best support first (NCC breaking ties), each left and right corner at most once.
fn choose_by_support(
    p: &StereoParams,
    left: &[Corner],
    right: &[[f32; 2]],
    scored: &[Vec<(f32, usize)>],
) -> Vec<(usize, usize, f32)> {
    let r2 = p.support_radius * p.support_radius;
    let with: Vec<usize> = (0..left.len()).filter(|&i| !scored[i].is_empty()).collect();
    let mut all: Vec<(u32, f32, usize, usize)> = Vec::new();
    let mut near: Vec<(f32, usize)> = Vec::new();
    for &i in &with {
        near.clear();
        for &k in &with {
            let (dx, dy) = (left[k].x - left[i].x, left[k].y - left[i].y);
            let dd = dx * dx + dy * dy;
            if k != i && dd <= r2 {
                near.push((dd, k));
            }
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        near.truncate(p.max_neighbours);
        for &(s, j) in &scored[i] {
            let d = left[i].x - right[j][0];
            let c = [0.5 * (left[i].x + right[j][0]), left[i].y];
            let support = near
                .iter()
                .filter(|&&(_, k)| {
                    scored[k].iter().any(|&(_, jk)| {
                        let dk = left[k].x - right[jk][0];
                        let ck = [0.5 * (left[k].x + right[jk][0]), left[k].y];
                        let sep = (c[0] - ck[0]).hypot(c[1] - ck[1]).max(1e-3);
                        (d - dk).abs() / sep <= p.dgl_limit
                    })
                })
                .count() as u32;
            all.push((support, s, i, j));
        }
    }
    all.sort_by(|a, b| {
        b.0.cmp(&a.0)
            .then(b.1.total_cmp(&a.1))
            .then(a.2.cmp(&b.2))
            .then(a.3.cmp(&b.3))
    });
    let mut used_l = vec![false; left.len()];
    let mut used_r = vec![false; right.len()];
    let mut out = Vec::new();
    for (_, s, i, j) in all {
        if !used_l[i] && !used_r[j] {
            used_l[i] = true;
            used_r[j] = true;
            out.push((i, j, s));
        }
    }
    out.sort_by_key(|&(i, _, _)| i);
    out
}

/// Vertex of the parabola through (−1, a), (0, b), (1, c), clamped to half a pixel.
fn parabola_peak(a: f32, b: f32, c: f32) -> f32 {
    let d = a - 2.0 * b + c;
    if d >= -1e-9 {
        0.0
    } else {
        (0.5 * (a - c) / d).clamp(-0.5, 0.5)
    }
}

/// Step 2: disparity-gradient-limit verification in place. Each match gets its support (the
/// neighbours within `dgl_limit`) and mean local disparity gradient; matches short of
/// `min_support` (or of `min_support_fraction` of their neighbours) are dropped, and the rest are
/// counted again among the survivors until the set is stable.
pub fn verify_dgl(p: &StereoParams, matches: &mut Vec<StereoMatch>) {
    let r2 = p.support_radius * p.support_radius;
    let mut near: Vec<(f32, usize)> = Vec::new();
    loop {
        let cyc: Vec<[f32; 2]> = matches.iter().map(|m| m.cyclopean()).collect();
        let mut keep = vec![true; matches.len()];
        for i in 0..matches.len() {
            near.clear();
            for (j, c) in cyc.iter().enumerate() {
                let (dx, dy) = (c[0] - cyc[i][0], c[1] - cyc[i][1]);
                let dd = dx * dx + dy * dy;
                if j != i && dd <= r2 {
                    near.push((dd, j));
                }
            }
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(p.max_neighbours);
            let mut support = 0u32;
            let mut sum = 0.0f32;
            for &(dd, j) in &near {
                // Coincident points: their gradient is 0 if they agree, unbounded otherwise.
                let g = (matches[i].disparity - matches[j].disparity).abs() / dd.sqrt().max(1e-3);
                sum += g;
                if g <= p.dgl_limit {
                    support += 1;
                }
            }
            let m = &mut matches[i];
            m.support = support;
            m.neighbours = near.len() as u32;
            m.mean_gradient = if near.is_empty() {
                f32::NAN
            } else {
                sum / near.len() as f32
            };
            keep[i] = support as usize >= p.min_support
                && support as f32 >= p.min_support_fraction * near.len() as f32;
        }
        if keep.iter().all(|&k| k) {
            return;
        }
        let mut k = keep.iter();
        matches.retain(|_| *k.next().unwrap_or(&false));
    }
}

/// A rectified pair's geometry: common intrinsics and the baseline (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectified {
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Baseline, metres: the right camera's x in the left optical frame.
    pub baseline: f64,
}

/// A triangulated point in the left optical frame, with its covariance (m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoPoint {
    /// Position in the left optical frame (x right, y down, z forward), metres.
    pub p: Vector3<f64>,
    /// Covariance of `p`, m², from the pixel and disparity uncertainties.
    pub cov: Matrix3<f64>,
}

impl Rectified {
    /// The point of a match: Z = fx B / d, X = (u − cx) Z / fx, Y = (v − cy) Z / fy, with the
    /// covariance J diag(σ_px², σ_px², σ_d²) Jᵀ. None for d ≤ 0.
    pub fn triangulate(&self, m: &StereoMatch, sigma_px: f64, sigma_d: f64) -> Option<StereoPoint> {
        let d = m.disparity as f64;
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let (u, v) = (m.left[0] as f64 - self.cx, m.left[1] as f64 - self.cy);
        let z = self.fx * self.baseline / d;
        let x = u * z / self.fx;
        let y = v * z / self.fy;
        // Jacobian of (x, y, z) by (u, v, d).
        let j = Matrix3::new(
            z / self.fx,
            0.0,
            -x / d,
            0.0,
            z / self.fy,
            -y / d,
            0.0,
            0.0,
            -z / d,
        );
        let s = Matrix3::from_diagonal(&Vector3::new(
            sigma_px * sigma_px,
            sigma_px * sigma_px,
            sigma_d * sigma_d,
        ));
        Some(StereoPoint {
            p: Vector3::new(x, y, z),
            cov: j * s * j.transpose(),
        })
    }
}

/// One stereo frame through the whole chain: corners in both images, verified matches and their
/// points (`points[i]` belongs to `matches[i]`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StereoFrame {
    /// Corners of the left image, best first.
    pub left_corners: Vec<Corner>,
    /// Corners of the right image, best first (empty when matching is off).
    pub right_corners: Vec<Corner>,
    /// Verified left-right matches.
    pub matches: Vec<StereoMatch>,
    /// Triangulated points, one per match.
    pub points: Vec<StereoPoint>,
    /// Counts of the matching run.
    pub stats: StereoStats,
    /// The rectification's self-calibration after this frame (None when it is off).
    pub rectification: Option<RectificationEstimate>,
    /// This frame was matched through another correction than the last one: its disparities
    /// and the last frame's are not comparable (whatever follows disparities over frames must
    /// start again).
    pub rectification_changed: bool,
}

/// Corners -> stereo matches -> 3-D points, for a rectified pair, with its buffers.
pub struct SparseStereo {
    /// The corner detector run on both images.
    pub detector: Box<dyn CornerDetector>,
    /// The left-right matcher.
    pub matcher: StereoMatcher,
    /// The rectified pair's intrinsics and baseline.
    pub geometry: Rectified,
    /// 1-sigma image position and disparity uncertainty for the covariance, pixels.
    pub sigma_px: f64,
    /// 1-sigma disparity uncertainty for the covariance, pixels.
    pub sigma_d: f64,
    /// The rectification's on-line self-calibration, when on: the right corners go through its
    /// correction before matching, and each frame's matches refine it.
    pub self_calibration: Option<SelfCalibration>,
    /// The correction the last frame was matched through.
    last_applied: Option<[f64; 3]>,
    left: ImageF32,
    right: ImageF32,
}

impl SparseStereo {
    /// A pipeline with the default uncertainties (0.5 px image position, 0.3 px disparity).
    pub fn new(
        detector: Box<dyn CornerDetector>,
        params: StereoParams,
        geometry: Rectified,
    ) -> SparseStereo {
        SparseStereo {
            detector,
            matcher: StereoMatcher::new(params),
            geometry,
            sigma_px: 0.5,
            sigma_d: 0.3,
            self_calibration: None,
            last_applied: None,
            left: ImageF32::new(1, 1),
            right: ImageF32::new(1, 1),
        }
    }

    /// The left image of the last pair processed.
    pub fn left_image(&self) -> &ImageF32 {
        &self.left
    }

    /// The left image's corners only, without matching (for a stack that runs with stereo
    /// matching off): a frame with no right corners, matches or points.
    pub fn process_left_u8(
        &mut self,
        width: usize,
        height: usize,
        left: &[u8],
    ) -> Result<StereoFrame, ImageError> {
        self.left.fill_from_u8(width, height, left)?;
        let left_corners = self.detector.detect(&self.left);
        Ok(StereoFrame {
            stats: StereoStats {
                left_corners: left_corners.len(),
                ..StereoStats::default()
            },
            left_corners,
            ..StereoFrame::default()
        })
    }

    /// Process a pair of 8-bit gray images of `width` x `height`.
    pub fn process_u8(
        &mut self,
        width: usize,
        height: usize,
        left: &[u8],
        right: &[u8],
    ) -> Result<StereoFrame, ImageError> {
        self.left.fill_from_u8(width, height, left)?;
        self.right.fill_from_u8(width, height, right)?;
        let left_corners = self.detector.detect(&self.left);
        let right_corners = self.detector.detect(&self.right);
        let applied = self.self_calibration.as_ref().map(|c| c.applied());
        let rectification_changed =
            applied.is_some() && self.last_applied.is_some_and(|l| Some(l) != applied);
        self.last_applied = applied;
        let found = match &self.self_calibration {
            None => self
                .matcher
                .match_pair(&self.left, &self.right, &left_corners, &right_corners),
            Some(cal) => {
                let band = self.matcher.params.epipolar_tolerance + cal.band_px();
                self.matcher.match_pair_warped(
                    &self.left,
                    &self.right,
                    &left_corners,
                    &right_corners,
                    |p| cal.correct(p),
                    band,
                )
            }
        };
        let rectification = self.self_calibration.as_mut().map(|cal| {
            cal.update(&found);
            cal.estimate()
        });
        let mut matches = Vec::with_capacity(found.len());
        let mut points = Vec::with_capacity(found.len());
        for m in found {
            if let Some(p) = self.geometry.triangulate(&m, self.sigma_px, self.sigma_d) {
                matches.push(m);
                points.push(p);
            }
        }
        Ok(StereoFrame {
            left_corners,
            right_corners,
            matches,
            points,
            stats: self.matcher.stats,
            rectification,
            rectification_changed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pseudo-random texture with corners at known places, and its copy shifted by `d(x, y)`.
    fn blobs(w: usize, h: usize, shift: impl Fn(usize, usize) -> f32) -> (ImageF32, ImageF32) {
        let val = |x: f32, y: f32| {
            let (i, j) = ((x / 12.0).floor() as i64, (y / 12.0).floor() as i64);
            let hsh = (i.wrapping_mul(73856093) ^ j.wrapping_mul(19349663)).rem_euclid(97);
            40.0 + 2.0 * hsh as f32
        };
        let mut l = ImageF32::new(w, h);
        let mut r = ImageF32::new(w, h);
        for y in 0..h {
            for x in 0..w {
                l.data[y * w + x] = val(x as f32, y as f32);
                r.data[y * w + x] = val(x as f32 + shift(x, y), y as f32);
            }
        }
        (l, r)
    }

    fn corners_of(img: &ImageF32) -> Vec<Corner> {
        use crate::perception::corners::{CornerDetector, harris::Harris};
        Harris::new(Default::default()).detect(img)
    }

    #[test]
    fn a_constant_shift_is_matched_to_subpixel() {
        let (l, r) = blobs(200, 120, |_, _| 17.0);
        let (lc, rc) = (corners_of(&l), corners_of(&r));
        let mut m = StereoMatcher::new(StereoParams::default());
        let found = m.match_pair(&l, &r, &lc, &rc);
        assert!(found.len() > 30, "{} matches of {}", found.len(), lc.len());
        for f in &found {
            assert!((f.disparity - 17.0).abs() < 0.3, "{f:?}");
            assert!(f.support >= 2);
        }
    }

    #[test]
    fn dgl_drops_a_match_that_disagrees_with_its_neighbours() {
        let mk = |x: f32, y: f32, d: f32| StereoMatch {
            left: [x, y],
            right: [x - d, y],
            disparity: d,
            ncc: 0.9,
            support: 0,
            neighbours: 0,
            mean_gradient: f32::NAN,
        };
        let mut ms: Vec<StereoMatch> = (0..5)
            .flat_map(|i| (0..5).map(move |j| mk(20.0 * i as f32, 20.0 * j as f32, 30.0)))
            .collect();
        // One wrong match in the middle: 40 px off, 10 px from its neighbours (gradient 4).
        ms.push(mk(50.0, 50.0, 70.0));
        verify_dgl(&StereoParams::default(), &mut ms);
        assert_eq!(ms.len(), 25);
        assert!(ms.iter().all(|m| m.disparity == 30.0));
    }

    #[test]
    fn triangulation_inverts_projection() {
        let k = Rectified {
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
            baseline: 0.3,
        };
        let p = Vector3::new(0.4, -0.2, 5.0);
        let u = k.fx * p.x / p.z + k.cx;
        let v = k.fy * p.y / p.z + k.cy;
        let d = k.fx * k.baseline / p.z;
        let m = StereoMatch {
            left: [u as f32, v as f32],
            right: [(u - d) as f32, v as f32],
            disparity: d as f32,
            ncc: 1.0,
            support: 0,
            neighbours: 0,
            mean_gradient: 0.0,
        };
        let t = k.triangulate(&m, 0.3, 0.2).unwrap();
        assert!((t.p - p).norm() < 1e-4, "{:?}", t.p);
        // Depth variance (Z² σ_d / (f B))².
        let sz = 25.0 * 0.2 / 150.0;
        assert!((t.cov[(2, 2)].sqrt() - sz).abs() < 1e-6);
    }
}
