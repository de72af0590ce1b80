//! Edges and contours (seed §6, the first step of edge-based optic flow): Canny's detector —
//! Gaussian gradient, non-maximum suppression across the edge, hysteresis — with subpixel edgel
//! positions, and the edgels linked into contours: ordered chains with arclength, broken at
//! junctions (T, Y, X) rather than closed through them. The seed's point against Hildreth's closed
//! zero-crossing contours: a contour that runs through an occlusion junction mixes the flow of a
//! moving object with that of its background.
//!
//! **Linking.** Edge pixels are 8-connected; a diagonal neighbour is not linked where a pixel
//! 4-adjacent to both is itself an edge pixel (the stair step links through it instead), so a
//! thin edge at any angle is a simple chain. A pixel with one link ends a contour, a pixel with
//! three or more is a junction: every contour that reaches it ends there. Chains without ends are
//! closed contours.

use super::image::{Gaussian, ImageF32, gaussian_blur, gradients};
use super::simd;
use crate::perception::PerceptionError;

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the [`Canny`] edge detector and contour linking.
pub struct CannyParams {
    /// Gaussian smoothing before the gradient, pixels.
    pub sigma: f32,
    /// Hysteresis thresholds on the gradient magnitude of the smoothed image, gray levels per
    /// pixel: contours start at `high` and continue down to `low`.
    pub low: f32,
    /// Upper hysteresis threshold, gray levels per pixel (see `low`).
    pub high: f32,
    /// Contours with fewer edgels are dropped.
    pub min_edgels: usize,
    /// The longest gap, pixels, bridged from the free end of an edge onto another edge ahead of
    /// it (so that the other edge is broken at the junction).
    pub max_gap: f32,
}

impl Default for CannyParams {
    fn default() -> Self {
        CannyParams {
            sigma: 1.0,
            low: 2.0,
            high: 5.0,
            min_edgels: 4,
            max_gap: 3.0,
        }
    }
}

impl CannyParams {
    /// What is wrong with these parameters, if anything (field name first).
    pub fn validate(&self) -> Result<(), PerceptionError> {
        if !(self.sigma.is_finite() && self.sigma >= 0.0 && self.sigma <= 10.0) {
            return Err(PerceptionError::parameter(
                "sigma",
                format!("must be between 0 and 10 pixels, got {}", self.sigma),
            ));
        }
        if !(self.low.is_finite()
            && self.low > 0.0
            && self.high.is_finite()
            && self.high >= self.low)
        {
            return Err(PerceptionError::parameter(
                "low",
                format!(
                    "must be positive and high at least low, got low {} and high {}",
                    self.low, self.high
                ),
            ));
        }
        Ok(())
    }
}

/// An edge point: subpixel position on the edge (pixel centres at integers), the unit gradient
/// direction (towards the brighter side) and the gradient magnitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edgel {
    /// Subpixel x on the edge, pixels (x right).
    pub x: f32,
    /// Subpixel y on the edge, pixels (y down).
    pub y: f32,
    /// Unit gradient direction, x component (towards the brighter side).
    pub nx: f32,
    /// Unit gradient direction, y component.
    pub ny: f32,
    /// Gradient magnitude, gray levels per pixel.
    pub strength: f32,
}

/// How a contour ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The edge fades or leaves the image.
    Free,
    /// Three or more edges meet: the contour stops at the junction's pixel (its last edgel).
    Junction,
}

/// An ordered chain of edgels.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    /// The edgels in order along the contour.
    pub edgels: Vec<Edgel>,
    /// Arclength from the first edgel to each, pixels (along the subpixel positions).
    pub arclength: Vec<f32>,
    /// A closed loop: the last edgel links back to the first.
    pub closed: bool,
    /// How each end (first, last) stops; `Free` for both of a closed contour.
    pub ends: [End; 2],
}

impl Contour {
    /// Arclength of the whole contour, pixels.
    pub fn length(&self) -> f32 {
        self.arclength.last().copied().unwrap_or(0.0)
    }
}

/// Canny with its working buffers, reused between frames.
pub struct Canny {
    /// The detector's settings.
    pub params: CannyParams,
    g: Gaussian,
    tmp: ImageF32,
    smooth: ImageF32,
    gx: ImageF32,
    gy: ImageF32,
    mag: ImageF32,
    /// 0: not an edge; 1: a maximum across the edge above `low`; 2: kept by hysteresis.
    state: Vec<u8>,
    /// Index into the edgels of each kept pixel.
    index: Vec<u32>,
    /// The pixel of each edgel (raster order).
    cand: Vec<usize>,
    /// Per pixel, its place among the linked pixels (NONE elsewhere; reset after each frame).
    slot: Vec<u32>,
    /// The lanes the suppression runs on (every path finds the same edgels).
    path: simd::Path,
    /// Buffers kept from frame to frame (fresh ones each frame cost a tenth of the time in
    /// page faults): the edgels, and the linking graph's pixels and links.
    edgels: Vec<Edgel>,
    pixels: Vec<usize>,
    lists: Vec<Links>,
}

const NONE: u32 = u32::MAX;

/// tan(22.5°): beyond it the gradient is nearer a diagonal than an axis.
const TAN_22_5: f32 = 0.414_213_56;

/// The pixel axis nearest the gradient (gx, gy): horizontal, vertical or one of the diagonals,
/// as a step (dx, dy) across the edge.
#[inline(always)]
fn axis_across(gx: f32, gy: f32) -> (isize, isize) {
    let (ax, ay) = (gx.abs(), gy.abs());
    if ay <= TAN_22_5 * ax {
        (1, 0)
    } else if ax <= TAN_22_5 * ay {
        (0, 1)
    } else if (gx > 0.0) == (gy > 0.0) {
        (1, 1)
    } else {
        (1, -1)
    }
}

/// One row of the magnitude for the suppression: the row, the rows above and below, each a pixel
/// wider on both sides than the stretch judged, and the gradient over that stretch.
struct MaskRows<'a> {
    m: &'a [f32],
    up: &'a [f32],
    down: &'a [f32],
    gx: &'a [f32],
    gy: &'a [f32],
}

/// Marks in `out` (1) the pixels of `rows` at least `low` and a maximum across the edge:
/// strictly greater than the neighbour behind along [`axis_across`], not less than the one
/// ahead. Compares and selects only, so every path marks the same pixels.
fn maxima_row(rows: &MaskRows<'_>, low: f32, out: &mut [u8], path: simd::Path) {
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a path is only chosen after the CPU was checked for it.
        simd::Path::Avx512 => unsafe { maxima_row_avx512(rows, low, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        simd::Path::Avx2 => unsafe { maxima_row_avx2(rows, low, out) },
        _ => maxima_row_impl(rows, low, out),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn maxima_row_avx512(rows: &MaskRows<'_>, low: f32, out: &mut [u8]) {
    maxima_row_impl(rows, low, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn maxima_row_avx2(rows: &MaskRows<'_>, low: f32, out: &mut [u8]) {
    maxima_row_impl(rows, low, out)
}

#[inline(always)]
fn maxima_row_impl(rows: &MaskRows<'_>, low: f32, out: &mut [u8]) {
    let n = out.len();
    // The same length everywhere, so the compiler drops the bounds checks and uses the lanes.
    let (ml, mc, mr) = (&rows.m[..n], &rows.m[1..n + 1], &rows.m[2..n + 2]);
    let (ul, uc, ur) = (&rows.up[..n], &rows.up[1..n + 1], &rows.up[2..n + 2]);
    let (dl, dc, dr) = (&rows.down[..n], &rows.down[1..n + 1], &rows.down[2..n + 2]);
    let (gx, gy) = (&rows.gx[..n], &rows.gy[..n]);
    for i in 0..n {
        // The test along each of the four axes, then the axis chosen by boolean logic: a
        // choice between loaded neighbours compiled to a choice between the arrays to load
        // from, a branch or a gather per lane (the loop ran at 6 ns a pixel); masks blend.
        let v = mc[i];
        let along = |behind: f32, ahead: f32| (v > behind) & (v >= ahead);
        let (on_h, on_v) = (along(ml[i], mr[i]), along(uc[i], dc[i]));
        let (on_same, on_other) = (along(ul[i], dr[i]), along(dl[i], ur[i]));
        let (x, y) = (gx[i], gy[i]);
        let (ax, ay) = (x.abs(), y.abs());
        let horiz = ay <= TAN_22_5 * ax;
        let vert = ax <= TAN_22_5 * ay;
        let same = (x > 0.0) == (y > 0.0);
        // Behind is (x - dx, y - dy), ahead (x + dx, y + dy), as `axis_across` steps.
        let diag = (same & on_same) | (!same & on_other);
        let max = (horiz & on_h) | (!horiz & vert & on_v) | (!horiz & !vert & diag);
        out[i] = ((v >= low) & max) as u8;
    }
}

impl Canny {
    /// A detector with empty buffers; they grow to the first image's size.
    pub fn new(params: CannyParams) -> Canny {
        let e = || ImageF32::new(1, 1);
        Canny {
            g: Gaussian::new(params.sigma.max(0.1)),
            params,
            tmp: e(),
            smooth: e(),
            gx: e(),
            gy: e(),
            mag: e(),
            state: Vec::new(),
            index: Vec::new(),
            cand: Vec::new(),
            slot: Vec::new(),
            path: simd::best_path(),
            edgels: Vec::new(),
            pixels: Vec::new(),
            lists: Vec::new(),
        }
    }

    /// The gradient of the smoothed image of the last call (x, y).
    pub fn gradient(&self) -> (&ImageF32, &ImageF32) {
        (&self.gx, &self.gy)
    }

    /// The smoothed image of the last call (the image itself when sigma is 0).
    pub fn smoothed(&self) -> &ImageF32 {
        &self.smooth
    }

    /// The contours of `img`.
    pub fn contours(&mut self, img: &ImageF32) -> Vec<Contour> {
        let (w, h) = (img.width, img.height);
        if w < 5 || h < 5 {
            return Vec::new();
        }
        if self.params.sigma > 0.0 {
            gaussian_blur(img, &self.g, &mut self.tmp, &mut self.smooth);
        } else {
            self.smooth.clone_from(img);
        }
        let smooth = std::mem::replace(&mut self.smooth, ImageF32::new(1, 1));
        let contours = self.contours_of_smoothed(&smooth);
        self.smooth = smooth;
        contours
    }

    /// The smoothing [`Canny::contours`] applies first: the Gaussian of the detector's sigma
    /// ([`gaussian_blur`]), None where sigma is 0 (no smoothing).
    pub fn gaussian(&self) -> Option<&Gaussian> {
        (self.params.sigma > 0.0).then_some(&self.g)
    }

    /// The contours of an image already smoothed as [`Canny::contours`] would smooth it (by
    /// [`Canny::gaussian`]; the image itself where that is None): the same contours, without
    /// smoothing it again. For a caller that has the smoothing at hand, as the flow has the
    /// last frame's. [`Canny::smoothed`] is left as it was.
    pub fn contours_of_smoothed(&mut self, smooth: &ImageF32) -> Vec<Contour> {
        let (w, h) = (smooth.width, smooth.height);
        if w < 5 || h < 5 {
            return Vec::new();
        }
        gradients(smooth, &mut self.gx, &mut self.gy);
        self.mag.reshape(w, h);
        for ((m, &a), &b) in self
            .mag
            .data
            .iter_mut()
            .zip(&self.gx.data)
            .zip(&self.gy.data)
        {
            *m = (a * a + b * b).sqrt();
        }
        let edgels = self.suppress(w, h);
        self.hysteresis(w, h);
        let contours = self.link(w, h, &edgels);
        self.edgels = edgels;
        contours
    }

    /// Non-maximum suppression across the edge (Devernay 1995): the magnitude against its two
    /// neighbours along whichever of the four pixel axes (horizontal, vertical, the diagonals)
    /// is nearest the gradient, strictly greater behind and not less ahead. Exact neighbours,
    /// not interpolated ones, so a parabola through the three gives the edge's subpixel
    /// crossing along that axis (bilinear samples at one pixel along the gradient biased it by
    /// up to 0.13 px at 45°). Returns the edgel of every maximum above `low`, indexed by
    /// `self.index`.
    fn suppress(&mut self, w: usize, h: usize) -> Vec<Edgel> {
        // Only the pixels the last frame marked are set: clear those (a whole-image fill
        // each frame was a tenth of the edges' time).
        if self.state.len() != w * h {
            self.state.clear();
            self.state.resize(w * h, 0);
            self.index.clear();
            self.index.resize(w * h, NONE);
        } else {
            for &i in &self.cand {
                self.state[i] = 0;
                self.index[i] = NONE;
            }
        }
        self.cand.clear();
        let m = &self.mag;
        let mut edgels = std::mem::take(&mut self.edgels);
        edgels.clear();
        // Off the border by the smoothing's radius and the two pixels of the gradient and the
        // neighbours, so no edgel sees the smoothing's clamped border.
        let b = if self.params.sigma > 0.0 {
            self.g.radius + 2
        } else {
            2
        };
        if w <= 2 * b || h <= 2 * b {
            return edgels;
        }
        let mut mask = vec![0u8; w - 2 * b];
        for y in b..h - b {
            // Which pixels of the row are maxima, on the SIMD lanes; then the edgel of each.
            let rows = MaskRows {
                m: &m.row(y)[b - 1..w - b + 1],
                up: &m.row(y - 1)[b - 1..w - b + 1],
                down: &m.row(y + 1)[b - 1..w - b + 1],
                gx: &self.gx.row(y)[b..w - b],
                gy: &self.gy.row(y)[b..w - b],
            };
            maxima_row(&rows, self.params.low, &mut mask, self.path);
            let mrow = m.row(y);
            for (c, chunk) in mask.chunks(8).enumerate() {
                if chunk.iter().all(|&k| k == 0) {
                    continue;
                }
                for (i, _) in chunk.iter().enumerate().filter(|(_, k)| **k != 0) {
                    let x = b + 8 * c + i;
                    let v = mrow[x];
                    let (gx, gy) = (self.gx.get(x, y), self.gy.get(x, y));
                    let (dx, dy) = axis_across(gx, gy);
                    let at = |k: isize| {
                        m.get(
                            (x as isize + k * dx) as usize,
                            (y as isize + k * dy) as usize,
                        )
                    };
                    let (behind, ahead) = (at(-1), at(1));
                    // The magnitude across a Gaussian-smoothed step is a Gaussian: a parabola
                    // through the logarithms finds its peak exactly (through the values
                    // themselves it was 0.12 px off at 45°, where the neighbours are √2 apart).
                    let (la, lv, lc) = (behind.max(1e-6).ln(), v.ln(), ahead.max(1e-6).ln());
                    let d = la - 2.0 * lv + lc;
                    let t = if d < 0.0 {
                        (0.5 * (la - lc) / d).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    };
                    self.state[y * w + x] = 1;
                    self.index[y * w + x] = edgels.len() as u32;
                    self.cand.push(y * w + x);
                    edgels.push(Edgel {
                        x: x as f32 + t * dx as f32,
                        y: y as f32 + t * dy as f32,
                        nx: gx / v,
                        ny: gy / v,
                        strength: v,
                    });
                }
            }
        }
        edgels
    }

    /// Keep the maxima 8-connected to one above `high`.
    fn hysteresis(&mut self, w: usize, h: usize) {
        let mut stack = Vec::new();
        let offsets = NEIGHBOURS.map(|(dx, dy)| dy * w as isize + dx);
        for k in 0..self.cand.len() {
            let i = self.cand[k];
            if self.state[i] == 1 && self.mag.data[i] >= self.params.high {
                self.state[i] = 2;
                stack.push(i);
                while let Some(p) = stack.pop() {
                    // Every maximum lies off the border (see `suppress`): its eight neighbours
                    // are in the image.
                    debug_assert!(p % w > 0 && p % w < w - 1 && p / w > 0 && p / w < h - 1);
                    for o in offsets {
                        let q = p.wrapping_add_signed(o);
                        if self.state[q] == 1 {
                            self.state[q] = 2;
                            stack.push(q);
                        }
                    }
                }
            }
        }
    }

    /// The links of pixel `p` (a kept edge pixel, off the border as every maximum is), as
    /// pixel indices: the 4-neighbours, and the diagonal neighbours that no kept pixel
    /// 4-adjacent to both connects already.
    fn links(&self, w: usize, p: usize) -> Links {
        let kept =
            |dx: isize, dy: isize| self.state[p.wrapping_add_signed(dy * w as isize + dx)] == 2;
        let mut out = Links::default();
        for (dx, dy) in NEIGHBOURS {
            if !kept(dx, dy) {
                continue;
            }
            if dx != 0 && dy != 0 && (kept(dx, 0) || kept(0, dy)) {
                continue;
            }
            out.push(p.wrapping_add_signed(dy * w as isize + dx));
        }
        out
    }

    /// Bridges from the free ends of edges across a gap of up to `max_gap` pixels onto another
    /// edge ahead, along the end's edge tangent: Canny's suppression leaves such gaps where an
    /// edge meets another (the gradient direction is undefined at the junction), and without the
    /// bridge the edge it meets would run on through the junction.
    fn bridges(&self, w: usize, h: usize, g: &Graph, edgels: &[Edgel]) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let steps = self.params.max_gap.ceil() as usize;
        for (i, &p) in g.pixels.iter().enumerate() {
            if g.lists[i].len != 1 {
                continue;
            }
            // The chain's own last pixels, not to be bridged to.
            let mut own = vec![p];
            let (mut prev, mut cur) = (p, g.lists[i].at[0] as usize);
            for _ in 0..6 {
                own.push(cur);
                let l = &g.lists[g.slot[cur] as usize];
                let Some(&q) = l.items().iter().find(|&&q| q as usize != prev) else {
                    break;
                };
                (prev, cur) = (cur, q as usize);
            }
            let e = edgels[self.index[p] as usize];
            let q = edgels[self.index[g.lists[i].at[0] as usize] as usize];
            // The tangent, pointing out of the chain.
            let (mut tx, mut ty) = (-e.ny, e.nx);
            if tx * (e.x - q.x) + ty * (e.y - q.y) < 0.0 {
                (tx, ty) = (-tx, -ty);
            }
            let (px, py) = ((p % w) as f32, (p / w) as f32);
            'search: for k in 2..=steps {
                let (u, v) = ((px + k as f32 * tx).round(), (py + k as f32 * ty).round());
                for (du, dv) in [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                    let (u, v) = (u as isize + du, v as isize + dv);
                    if u < 0 || v < 0 || u >= w as isize || v >= h as isize {
                        continue;
                    }
                    let r = v as usize * w + u as usize;
                    if self.state[r] == 2 && !own.contains(&r) {
                        let d = (u as f32 - px).hypot(v as f32 - py);
                        if d <= self.params.max_gap + 0.5 {
                            out.push((p, r));
                        }
                        break 'search;
                    }
                }
            }
        }
        out
    }

    fn link(&mut self, w: usize, h: usize, edgels: &[Edgel]) -> Vec<Contour> {
        let n = w * h;
        let mut slot = std::mem::take(&mut self.slot);
        if slot.len() != n {
            slot.clear();
            slot.resize(n, NONE);
        }
        let mut pixels = std::mem::take(&mut self.pixels);
        pixels.clear();
        pixels.extend(self.cand.iter().copied().filter(|&i| self.state[i] == 2));
        let mut lists = std::mem::take(&mut self.lists);
        lists.clear();
        let mut g = Graph {
            pixels,
            slot,
            lists,
        };
        for (i, &p) in g.pixels.iter().enumerate() {
            g.slot[p] = i as u32;
            g.lists.push(self.links(w, p));
        }
        for (p, r) in self.bridges(w, h, &g, edgels) {
            let (sp, sr) = (g.slot[p] as usize, g.slot[r] as usize);
            // Both ends take the bridge, or neither (a list is full).
            if !g.lists[sp].items().contains(&(r as u32))
                && g.lists[sp].push(r)
                && !g.lists[sr].push(p)
            {
                g.lists[sp].len -= 1;
            }
        }
        let end_of = |g: &Graph, p: usize| {
            if g.lists[g.slot[p] as usize].len >= 3 {
                End::Junction
            } else {
                End::Free
            }
        };
        let mut out = Vec::new();
        // Open chains: from every end and junction along each of its links.
        for i in 0..g.pixels.len() {
            let p = g.pixels[i];
            if g.lists[i].len == 2 {
                continue;
            }
            for k in 0..g.lists[i].len as usize {
                if g.lists[i].used & (1 << k) != 0 {
                    continue;
                }
                let q = g.lists[i].at[k] as usize;
                let c = g.walk(p, q);
                let ends = [
                    end_of(&g, c[0]),
                    end_of(&g, *c.last().expect("a chain has pixels")),
                ];
                out.push((c, false, ends));
            }
        }
        // What is left are loops of pixels with two links each.
        for i in 0..g.pixels.len() {
            let p = g.pixels[i];
            if g.lists[i].len != 2 {
                continue;
            }
            let l = g.lists[i];
            let Some(k) = (0..2).find(|&k| l.used & (1 << k) == 0) else {
                continue;
            };
            let mut c = g.walk(p, l.at[k] as usize);
            let closed = c.len() > 2 && *c.last().expect("pixels") == p;
            if closed {
                c.pop();
            }
            out.push((c, closed, [End::Free, End::Free]));
        }
        // Give the slot buffer back, cleared where it was set.
        for &p in &g.pixels {
            g.slot[p] = NONE;
        }
        self.slot = g.slot;
        self.pixels = g.pixels;
        self.lists = g.lists;
        out.into_iter()
            .filter(|(c, _, _)| c.len() >= self.params.min_edgels)
            .map(|(c, closed, ends)| {
                let es: Vec<Edgel> = c.iter().map(|&p| edgels[self.index[p] as usize]).collect();
                let mut arclength = Vec::with_capacity(es.len());
                let mut s = 0.0;
                for (i, e) in es.iter().enumerate() {
                    if i > 0 {
                        s += (e.x - es[i - 1].x).hypot(e.y - es[i - 1].y);
                    }
                    arclength.push(s);
                }
                Contour {
                    edgels: es,
                    arclength,
                    closed,
                    ends,
                }
            })
            .collect()
    }
}

/// The links of one edge pixel: its linked neighbours and bridges, at most ten.
#[derive(Debug, Clone, Copy, Default)]
struct Links {
    at: [u32; 10],
    len: u8,
    /// Bit k: the link to `at[k]` has been walked.
    used: u16,
}

impl Links {
    fn items(&self) -> &[u32] {
        &self.at[..self.len as usize]
    }

    /// Add a link; false when full.
    fn push(&mut self, q: usize) -> bool {
        if (self.len as usize) < self.at.len() {
            self.at[self.len as usize] = q as u32;
            self.len += 1;
            true
        } else {
            false
        }
    }

    fn mark(&mut self, q: usize) {
        if let Some(k) = self.items().iter().position(|&x| x as usize == q) {
            self.used |= 1 << k;
        }
    }
}

/// The kept edge pixels and their links.
struct Graph {
    /// Kept pixels in raster order.
    pixels: Vec<usize>,
    /// Per image pixel, its index in `pixels` (NONE if not kept).
    slot: Vec<u32>,
    lists: Vec<Links>,
}

impl Graph {
    fn list(&mut self, p: usize) -> &mut Links {
        &mut self.lists[self.slot[p] as usize]
    }

    /// Follow the chain from `start` through its link to `first` until an end, a junction or
    /// `start` again, marking the links walked both ways.
    fn walk(&mut self, start: usize, first: usize) -> Vec<usize> {
        let mut chain = vec![start];
        let (mut prev, mut cur) = (start, first);
        self.list(prev).mark(cur);
        self.list(cur).mark(prev);
        loop {
            chain.push(cur);
            let l = *self.list(cur);
            if l.len != 2 || cur == start {
                break;
            }
            let Some(k) = (0..2).find(|&k| l.used & (1 << k) == 0 && l.at[k] as usize != prev)
            else {
                break;
            };
            let q = l.at[k] as usize;
            self.list(cur).mark(q);
            self.list(q).mark(cur);
            (prev, cur) = (cur, q);
        }
        chain
    }
}

const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::corners::synthetic;
    use std::f32::consts::PI;

    #[test]
    fn the_maxima_are_the_same_on_every_path_and_as_pixel_by_pixel() {
        // The bench frame (racking, floor texture: every gradient direction) and its edges.
        let img = crate::perception::image::bench_frame();
        let mut reference = None;
        for path in simd::available_paths() {
            let mut c = Canny::new(CannyParams::default());
            c.path = path;
            // Twice: the second frame clears only what the first marked.
            let first = c.contours(&img);
            let again = c.contours(&img);
            assert_eq!(first, again, "{path:?}: the second frame differs");
            let (w, h) = (img.width, img.height);
            let b = c.g.radius + 2;
            // Pixel by pixel, as the suppression was first written.
            let mut want = 0;
            for y in b..h - b {
                for x in b..w - b {
                    let v = c.mag.get(x, y);
                    let (dx, dy) = axis_across(c.gx.get(x, y), c.gy.get(x, y));
                    let at = |k: isize| {
                        c.mag.get(
                            (x as isize + k * dx) as usize,
                            (y as isize + k * dy) as usize,
                        )
                    };
                    let is = v >= c.params.low && v > at(-1) && v >= at(1);
                    assert_eq!(is, c.state[y * w + x] != 0, "{path:?} at ({x}, {y})");
                    want += is as usize;
                }
            }
            assert!(want > 5000, "{want} maxima on the bench frame");
            match &reference {
                None => reference = Some(first),
                Some(r) => assert_eq!(r, &first, "{path:?} gives other contours"),
            }
        }
    }

    /// Distance of (x, y) from the ray leaving `apex` at angle `a` (to the apex beyond its start).
    fn ray_distance(p: (f32, f32), apex: (f32, f32), a: f32) -> f32 {
        let (dx, dy) = (p.0 - apex.0, p.1 - apex.1);
        let along = dx * a.cos() + dy * a.sin();
        if along < 0.0 {
            return dx.hypot(dy);
        }
        (-dx * a.sin() + dy * a.cos()).abs()
    }

    #[test]
    fn contours_of_an_image_smoothed_beforehand_are_its_contours() {
        use crate::perception::image::{GradientBuffers, gaussian_gradient};
        let img = synthetic::render(96, 80, |x, y| {
            let disc = (x - 40.0).hypot(y - 35.0) < 20.0;
            let bar = (60.0..80.0).contains(&x) && (10.0..70.0).contains(&y);
            60.0 + 0.3 * x + if disc { 90.0 } else { 0.0 } + if bar { 50.0 } else { 0.0 }
        });
        let mut canny = Canny::new(CannyParams::default());
        let want = canny.contours(&img);
        assert!(want.len() >= 2);
        // The flow hands over the smoothing of its Gaussian gradient: the same bits as the
        // detector's own blur.
        let g = canny.gaussian().expect("sigma > 0").clone();
        let (mut s, mut gx, mut gy) = (
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
        );
        gaussian_gradient(
            &img,
            &g,
            &mut GradientBuffers::default(),
            &mut s,
            &mut gx,
            &mut gy,
        );
        assert_eq!(s.data, canny.smoothed().data);
        let got = Canny::new(CannyParams::default()).contours_of_smoothed(&s);
        assert_eq!(got, want);
        // Unsmoothed, they differ: the test would see a detector that ignored its input.
        assert_ne!(
            Canny::new(CannyParams::default()).contours_of_smoothed(&img),
            want
        );
    }

    #[test]
    fn straight_edges_give_one_contour_on_the_line() {
        for angle in [0.0f32, 0.3, PI / 4.0, 1.2, 2.0] {
            let p = (32.3, 31.6);
            let img = synthetic::straight_edge(64, p, angle, 50.0, 200.0, 0.0);
            let cs = Canny::new(CannyParams::default()).contours(&img);
            let longest = cs
                .iter()
                .max_by(|a, b| a.length().total_cmp(&b.length()))
                .expect("a contour");
            assert!(
                longest.length() > 45.0,
                "angle {angle}: {}",
                longest.length()
            );
            assert_eq!(longest.ends, [End::Free, End::Free]);
            let (s, c) = angle.sin_cos();
            let worst = longest
                .edgels
                .iter()
                .map(|e| (-(e.x - p.0) * s + (e.y - p.1) * c).abs())
                .fold(0.0f32, f32::max);
            println!(
                "edge at {angle:.2} rad: {} edgels, worst {worst:.3} px off the line",
                longest.edgels.len()
            );
            for e in &longest.edgels {
                let d = -(e.x - p.0) * s + (e.y - p.1) * c;
                assert!(
                    d.abs() < 0.1,
                    "angle {angle}: edgel {e:?} is {d:.3} px off the line"
                );
                // The gradient points to the brighter side (b, where d > 0): along (−s, c).
                assert!(-e.nx * s + e.ny * c > 0.99, "angle {angle}: normal {e:?}");
            }
            let total: f32 = cs.iter().map(Contour::length).sum();
            assert!(
                total < longest.length() + 4.0,
                "angle {angle}: stray contours"
            );
            // Arclength is cumulative and grows by about a pixel an edgel.
            let steps = longest.arclength.windows(2).map(|w| w[1] - w[0]);
            assert!(steps.into_iter().all(|d| (0.3..1.8).contains(&d)));
        }
    }

    #[test]
    fn a_disc_gives_one_closed_contour_of_its_perimeter() {
        let (cx, cy, r) = (40.4f32, 38.7f32, 17.0f32);
        let img = synthetic::render(80, 80, |x, y| {
            if (x - cx).hypot(y - cy) <= r {
                190.0
            } else {
                60.0
            }
        });
        let cs = Canny::new(CannyParams::default()).contours(&img);
        assert_eq!(
            cs.len(),
            1,
            "{:?}",
            cs.iter()
                .map(|c| (c.edgels.len(), c.closed))
                .collect::<Vec<_>>()
        );
        let c = &cs[0];
        assert!(c.closed);
        let perimeter = 2.0 * PI * r;
        // The polygon through the edgels, closed.
        let (a, b) = (c.edgels[0], *c.edgels.last().expect("edgels"));
        let length = c.length() + (a.x - b.x).hypot(a.y - b.y);
        assert!(
            (length / perimeter - 1.0).abs() < 0.03,
            "{length} against {perimeter}"
        );
        let worst = c
            .edgels
            .iter()
            .map(|e| ((e.x - cx).hypot(e.y - cy) - r).abs())
            .fold(0.0f32, f32::max);
        println!(
            "disc r {r}: {} edgels, perimeter {length:.2} of {perimeter:.2}, worst {worst:.3} px off the circle",
            c.edgels.len()
        );
        for e in &c.edgels {
            let d = (e.x - cx).hypot(e.y - cy) - r;
            assert!(d.abs() < 0.2, "edgel {e:?}: {d:.3} px off the circle");
        }
    }

    /// At a T, Y or X junction every contour stays on one ray: none runs through the junction
    /// from one edge onto another.
    #[test]
    fn contours_break_at_junctions() {
        let apex = (32.3, 31.6);
        let h = PI / 2.0;
        let cases: Vec<(&str, ImageF32, Vec<f32>)> = vec![
            (
                "T",
                synthetic::t_junction(64, apex, 0.2, [60.0, 180.0, 120.0]),
                vec![0.2, 0.2 + h, 0.2 + 2.0 * h],
            ),
            (
                "T low",
                synthetic::t_junction(64, apex, 1.0, [90.0, 130.0, 170.0]),
                vec![1.0, 1.0 + h, 1.0 + 2.0 * h],
            ),
            (
                "Y",
                synthetic::y_junction(64, apex, 0.1, 2.1, 2.1, [50.0, 130.0, 210.0]),
                vec![0.1, 2.2, 4.3],
            ),
            (
                "X",
                synthetic::x_junction(64, apex, 0.25, PI / 3.0, [40.0, 120.0, 200.0, 160.0]),
                vec![0.25, 0.25 + PI / 3.0, 0.25 + PI, 0.25 + PI + PI / 3.0],
            ),
        ];
        for (name, img, rays) in cases {
            let cs = Canny::new(CannyParams::default()).contours(&img);
            assert!(cs.len() >= 2, "{name}: {} contours", cs.len());
            for c in &cs {
                // The rays this contour's edgels (away from the junction's blur) lie on.
                let mut on = std::collections::BTreeSet::new();
                for e in &c.edgels {
                    if (e.x - apex.0).hypot(e.y - apex.1) < 3.0 {
                        continue;
                    }
                    let (k, d) = rays
                        .iter()
                        .enumerate()
                        .map(|(k, &a)| (k, ray_distance((e.x, e.y), apex, a)))
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .expect("rays");
                    assert!(d < 1.0, "{name}: edgel {e:?} on no ray ({d:.2} px)");
                    on.insert(k);
                }
                assert!(
                    on.len() <= 1,
                    "{name}: a contour runs through the junction onto rays {on:?}"
                );
            }
        }
    }
}
