//! Corner detection (seed §3). One interface for every detector, so the CLI, a world or robot
//! file and the closed loop pick one by name.

pub mod eval;
pub mod harris;
pub mod susan;
pub mod synthetic;
pub mod wang_brady;

use super::image::ImageF32;
pub(crate) use super::image::vmax;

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
pub const DETECTORS: &[&str] = &["harris", "wang-brady", "susan"];

/// A detector by name, with its default parameters.
pub fn by_name(name: &str, max_corners: usize) -> Option<Box<dyn CornerDetector>> {
    match name {
        "harris" => Some(Box::new(harris::Harris::new(harris::HarrisParams {
            max_corners,
            ..Default::default()
        }))),
        "wang-brady" => Some(Box::new(wang_brady::WangBrady::new(
            wang_brady::WangBradyParams {
                max_corners,
                ..Default::default()
            },
        ))),
        "susan" => Some(Box::new(susan::Susan::new(susan::SusanParams {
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
    sort_best_first(&mut out);
    out
}

/// The window of the gradient-line refinement: radius and Gaussian sigma, pixels. Measured on
/// the synthetic junctions of `tests/corners.rs` (worst error of 154 corners, any detector's
/// start): radius 3 / sigma 1.5 0.61 px, 4 / 2 0.43 px, 5 / 2.5 0.36 px. The larger window
/// takes in more of the neighbouring structure in a real image; 4 / 2 is the one that meets the
/// 0.5 px target.
pub const REFINE_RADIUS: isize = 4;
pub const REFINE_SIGMA: f32 = 2.0;
/// The refinement needs gradient directions that meet: det / trace² of the window's weighted
/// gradient matrix at least this (0.25 for two equal eigenvalues). Two edges meeting at 150°
/// give about 0.06, a straight anti-aliased edge well under 0.01. It is also a test of the
/// corner: Harris on the bench frame (benches/data/left.png) keeps 319 corners at 0.05, 354 at
/// 0.02, 394 at 0.01 (438 when no corner was dropped); on the `matte` sequence of
/// examples/corner_suite.rs 0.05 has the best precision and repeatability of the three.
pub const REFINE_MIN_ISOTROPY: f32 = 0.05;

/// The point nearest, in the least-squares sense, to the lines through each pixel of the window
/// along its edge direction (normal = gradient), weighted by gradient² and a Gaussian: solve
/// (Σ w g gᵀ) x = Σ w g gᵀ p (Förstner 1987). Iterated with the window recentred, up to three
/// times. The gradient is Scharr's operator on `img` itself. `wts` are the window weights
/// ([`refine_weights`]). None when the gradient directions do not meet (det / trace² of the
/// weighted gradient matrix below [`REFINE_MIN_ISOTROPY`]) or the point would move more than
/// 1.5 `radius` from the start (the response of a thin wedge peaks well inside it: Wang–Brady's
/// at σ 1.5 about 5 px inside a 45° wedge).
///
/// Every detector here uses it (through [`refine_corners`]) as the last step of its subpixel
/// position: the response peak of an L-junction lies inside the corner at the scales of each
/// detector (Harris ~1.5 px, measured on rendered boxes), the gradient lines meet at the vertex.
pub fn refine_forstner(
    img: &ImageF32,
    wts: &[f32],
    radius: isize,
    x0: f32,
    y0: f32,
) -> Option<(f32, f32)> {
    let (w, h) = (img.width as isize, img.height as isize);
    let side = (2 * radius + 1) as usize;
    debug_assert_eq!(wts.len(), side * side);
    if side > 16 {
        return None;
    }
    let (mut x, mut y) = (x0, y0);
    for _ in 0..3 {
        let (cx, cy) = (x.round() as isize, y.round() as isize);
        // The window and the Scharr operator's ring round it inside the image.
        if cx - radius < 1 || cy - radius < 1 || cx + radius >= w - 1 || cy + radius >= h - 1 {
            return None;
        }
        let x_first = (cx - radius) as usize;
        // Per-lane sums over the window's columns (16 lanes, the unused ones weighted 0), so
        // the loop is element-wise and vectorises; the lanes are added up at the end.
        const L: usize = 16;
        let mut acc = [[0.0f32; L]; 5];
        let pu: [f32; L] = std::array::from_fn(|i| i as f32);
        for j in 0..side {
            let v = (cy - radius) as usize + j;
            // The window's row and the rows above and below, one pixel wider each side.
            let span = x_first - 1..x_first + side + 1;
            let (mut up, mut row, mut down) = ([0.0f32; L + 2], [0.0f32; L + 2], [0.0f32; L + 2]);
            up[..side + 2].copy_from_slice(&img.row(v - 1)[span.clone()]);
            row[..side + 2].copy_from_slice(&img.row(v)[span.clone()]);
            down[..side + 2].copy_from_slice(&img.row(v + 1)[span]);
            let mut wt = [0.0f32; L];
            wt[..side].copy_from_slice(&wts[j * side..(j + 1) * side]);
            let pv = j as f32;
            for i in 0..L {
                let gx = 3.0 * (up[i + 2] - up[i])
                    + 10.0 * (row[i + 2] - row[i])
                    + 3.0 * (down[i + 2] - down[i]);
                let gy = 3.0 * (down[i] - up[i])
                    + 10.0 * (down[i + 1] - up[i + 1])
                    + 3.0 * (down[i + 2] - up[i + 2]);
                let (xx, yy, xy) = (wt[i] * gx * gx, wt[i] * gy * gy, wt[i] * gx * gy);
                // Positions relative to the window's corner keep the f32 sums small.
                acc[0][i] += xx;
                acc[1][i] += yy;
                acc[2][i] += xy;
                acc[3][i] += xx * pu[i] + xy * pv;
                acc[4][i] += xy * pu[i] + yy * pv;
            }
        }
        let [a, b, c, bx, by] = acc.map(|lanes| lanes.iter().map(|&v| v as f64).sum::<f64>());
        let det = a * b - c * c;
        if det <= REFINE_MIN_ISOTROPY as f64 * (a + b) * (a + b) {
            return None;
        }
        let nx = ((b * bx - c * by) / det) as f32 + x_first as f32;
        let ny = ((a * by - c * bx) / det) as f32 + (cy - radius) as f32;
        if (nx - x0).hypot(ny - y0) > 1.5 * radius as f32 {
            return None;
        }
        let moved = (nx - x).hypot(ny - y);
        (x, y) = (nx, ny);
        if moved < 0.05 || (nx.round() as isize, ny.round() as isize) == (cx, cy) {
            break;
        }
    }
    Some((x, y))
}

/// The Gaussian window weights of [`refine_forstner`], row-major, (2 radius + 1)² of them.
pub fn refine_weights(radius: isize, sigma: f32) -> Vec<f32> {
    let inv2s2 = 1.0 / (2.0 * sigma * sigma);
    let r = radius as f32;
    let side = (2 * radius + 1) as usize;
    (0..side * side)
        .map(|k| {
            let (du, dv) = ((k % side) as f32 - r, (k / side) as f32 - r);
            (-(du * du + dv * dv) * inv2s2).exp()
        })
        .collect()
}

/// The gradient-line refinement of every corner in `cands` ([`refine_forstner`] with the
/// [`REFINE_RADIUS`] window), then duplicates (two maxima of one junction refined onto one
/// point) dropped. A corner whose refinement fails is dropped too: no two gradient directions
/// meet in its window (a point on a straight edge or in a thin wedge's interior), or they meet
/// too far from it. The gradient is Scharr's operator on the image
/// itself, not on a smoothed copy: the line of each pixel must point along its edge, smoothing
/// bends the edges near a junction, and the central difference misjudges the direction of thin
/// wedges (worst error 0.64 px against Scharr's 0.43 px on the synthetic junctions).
pub fn refine_corners(img: &ImageF32, cands: &mut Vec<Corner>) {
    let wts = refine_weights(REFINE_RADIUS, REFINE_SIGMA);
    cands.retain_mut(
        |c| match refine_forstner(img, &wts, REFINE_RADIUS, c.x, c.y) {
            Some((x, y)) => {
                (c.x, c.y) = (x, y);
                true
            }
            None => false,
        },
    );
    suppress_duplicates(cands, 1.0);
}

/// The last steps every detector shares: its candidates (any order) best first, at most
/// `max` of them kept with spatial spread over `buckets`, and the gradient-line refinement if
/// `refine`.
pub fn finish(
    img: &ImageF32,
    mut cands: Vec<Corner>,
    max: usize,
    buckets: (usize, usize),
    refine: bool,
) -> Vec<Corner> {
    sort_best_first(&mut cands);
    let (bx, by) = buckets;
    let mut out = select_spread(&cands, img.width, img.height, max, bx.max(1), by.max(1));
    if refine {
        refine_corners(img, &mut out);
    }
    out
}

/// The 3 x 3 maxima of `score` above `thresh`, `border` pixels off the image's edge, where
/// `keep` (one flag a pixel, if given) is not zero, placed by [`peak_corner`]. A maximum is
/// strict against the neighbours before it and not less than those after, so one pixel wins a
/// plateau, deterministically. Every detector's suppression.
pub fn maxima_3x3(
    score: &ImageF32,
    thresh: f32,
    border: usize,
    keep: Option<&[u8]>,
) -> Vec<Corner> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { maxima_3x3_avx2(score, thresh, border, keep) };
    }
    maxima_3x3_impl(score, thresh, border, keep)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn maxima_3x3_avx2(
    score: &ImageF32,
    thresh: f32,
    border: usize,
    keep: Option<&[u8]>,
) -> Vec<Corner> {
    maxima_3x3_impl(score, thresh, border, keep)
}

#[inline(always)]
fn maxima_3x3_impl(r: &ImageF32, thresh: f32, border: usize, keep: Option<&[u8]>) -> Vec<Corner> {
    let (w, h) = (r.width, r.height);
    let border = border.max(1);
    let mut cands = Vec::new();
    if w <= 2 * border || h <= 2 * border {
        return cands;
    }
    let n = w - 2 * border;
    let mut mask = vec![0u8; n];
    for y in border..h - border {
        let (up, row, down) = (r.row(y - 1), r.row(y), r.row(y + 1));
        // Element-wise over the row, so it vectorises.
        let x0 = border;
        for (i, m) in mask.iter_mut().enumerate() {
            let x = x0 + i;
            let v = row[x];
            let max = (v > thresh)
                & (up[x - 1] < v)
                & (up[x] < v)
                & (up[x + 1] < v)
                & (row[x - 1] < v)
                & (row[x + 1] <= v)
                & (down[x - 1] <= v)
                & (down[x] <= v)
                & (down[x + 1] <= v);
            *m = max as u8;
        }
        if let Some(k) = keep {
            for (m, &f) in mask.iter_mut().zip(&k[y * w + x0..y * w + x0 + n]) {
                *m &= f;
            }
        }
        // The few survivors, eight flags at a time.
        for (c, chunk) in mask.chunks(8).enumerate() {
            if chunk.iter().all(|&m| m == 0) {
                continue;
            }
            for (j, &m) in chunk.iter().enumerate() {
                if m != 0 {
                    cands.push(peak_corner(up, row, down, x0 + 8 * c + j, y));
                }
            }
        }
    }
    cands
}

/// The corner at the maximum `v` of a score image at (x, y), placed by a parabola through it
/// and its neighbours along the row and the column (`up`, `row`, `down`: rows y − 1, y, y + 1).
#[inline]
pub fn peak_corner(up: &[f32], row: &[f32], down: &[f32], x: usize, y: usize) -> Corner {
    let v = row[x];
    Corner {
        x: x as f32 + parabola_peak(row[x - 1], v, row[x + 1]),
        y: y as f32 + parabola_peak(up[x], v, down[x]),
        score: v,
    }
}

/// Offset of the vertex of the parabola through (-1, a), (0, b), (1, c), clamped to half a pixel.
pub fn parabola_peak(a: f32, b: f32, c: f32) -> f32 {
    let d = a - 2.0 * b + c;
    if d.abs() < 1e-12 {
        0.0
    } else {
        (0.5 * (a - c) / d).clamp(-0.5, 0.5)
    }
}

/// Sort best score first; ties by position, so the order is deterministic.
pub fn sort_best_first(cands: &mut [Corner]) {
    cands.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
}

/// Drop every corner within `min_distance` pixels of a better one (`cands` sorted best first):
/// after refinement, two maxima of one junction's response land on the same point.
pub fn suppress_duplicates(cands: &mut Vec<Corner>, min_distance: f32) {
    let d2 = min_distance * min_distance;
    let mut kept: Vec<Corner> = Vec::with_capacity(cands.len());
    for c in cands.iter() {
        if kept
            .iter()
            .all(|k| (k.x - c.x).powi(2) + (k.y - c.y).powi(2) >= d2)
        {
            kept.push(*c);
        }
    }
    *cands = kept;
}
