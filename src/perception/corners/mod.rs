//! Corner detection (seed §3). One interface for every detector, so the CLI, a world or robot
//! file and the closed loop pick one by name.

pub mod eval;
pub mod harris;
pub mod susan;
pub mod synthetic;
pub mod wang_brady;

use super::image::ImageF32;
use super::simd::{self, Lanes};

/// A detected corner: subpixel position (pixel centres at integers) and the detector's score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// Horizontal position, pixels (x right).
    pub x: f32,
    /// Vertical position, pixels (y down).
    pub y: f32,
    /// The detector's response at the corner; larger is stronger (scales differ between detectors).
    pub score: f32,
}

/// A corner detector that keeps its buffers between frames.
pub trait CornerDetector: Send {
    /// The detector's name as used on the command line and in files ("harris", ...).
    fn name(&self) -> &'static str;
    /// Corners of `img`, best score first.
    fn detect(&mut self, img: &ImageF32) -> Vec<Corner>;
}

/// The detectors there are, by name (the names [`DetectorKind`] parses).
pub const DETECTORS: &[&str] = &["harris", "wang-brady", "susan"];

/// Which corner detector: parsed once from a file or the command line (by the names of
/// [`DETECTORS`]), then passed around as this.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DetectorKind {
    /// Harris & Stephens (the seed's §3.1), `harris`.
    Harris,
    /// Wang & Brady's curvature-based detector (§3.2), `wang-brady`.
    WangBrady,
    /// Smith & Brady's SUSAN (§3.3), `susan`.
    Susan,
}

impl DetectorKind {
    /// Every detector, in the order of [`DETECTORS`].
    pub const ALL: [DetectorKind; 3] = [
        DetectorKind::Harris,
        DetectorKind::WangBrady,
        DetectorKind::Susan,
    ];

    /// The name files and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            DetectorKind::Harris => "harris",
            DetectorKind::WangBrady => "wang-brady",
            DetectorKind::Susan => "susan",
        }
    }

    /// The detector with its default parameters and at most `max_corners` corners.
    pub fn build(self, max_corners: usize) -> Box<dyn CornerDetector> {
        match self {
            DetectorKind::Harris => Box::new(harris::Harris::new(harris::HarrisParams {
                max_corners,
                ..Default::default()
            })),
            DetectorKind::WangBrady => {
                Box::new(wang_brady::WangBrady::new(wang_brady::WangBradyParams {
                    max_corners,
                    ..Default::default()
                }))
            }
            DetectorKind::Susan => Box::new(susan::Susan::new(susan::SusanParams {
                max_corners,
                ..Default::default()
            })),
        }
    }
}

impl std::fmt::Display for DetectorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DetectorKind {
    type Err = String;

    fn from_str(s: &str) -> Result<DetectorKind, String> {
        DetectorKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown corner detector `{s}`; use one of: {}",
                    DETECTORS.join(", ")
                )
            })
    }
}

/// A detector by name, with its default parameters.
pub fn by_name(name: &str, max_corners: usize) -> Option<Box<dyn CornerDetector>> {
    name.parse::<DetectorKind>()
        .ok()
        .map(|k| k.build(max_corners))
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
/// See [`REFINE_RADIUS`]: the Gaussian sigma of the refinement window, pixels.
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
    let mut c = [Corner {
        x: x0,
        y: y0,
        score: 0.0,
    }];
    let ok = refine_slice(img, wts, radius, &mut c, simd::best_path());
    ok[0].then_some((c[0].x, c[0].y))
}

/// [`refine_forstner`] of each corner of `cs` in place, on the lanes of `path` (eight at most:
/// the default window is 9 columns wide, so AVX-512 runs the AVX2 code). Each lane sums one
/// column of the window, the same operations in the same order on every path, so the bits are
/// the same. Whether each refinement succeeded.
fn refine_slice(
    img: &ImageF32,
    wts: &[f32],
    radius: isize,
    cs: &mut [Corner],
    path: simd::Path,
) -> Vec<bool> {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn avx2(img: &ImageF32, wts: &[f32], r: isize, cs: &mut [Corner]) -> Vec<bool> {
        refine_all::<simd::Avx2>(img, wts, r, cs)
    }
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: Path::Avx2 is only handed out (best_path, available_paths) on a CPU with
        // AVX2; an AVX-512 CPU is checked for it here.
        simd::Path::Avx2 | simd::Path::Avx512 if std::arch::is_x86_feature_detected!("avx2") => unsafe {
            avx2(img, wts, radius, cs)
        },
        #[cfg(target_arch = "x86_64")]
        simd::Path::Sse2 | simd::Path::Avx2 | simd::Path::Avx512 => {
            refine_all::<simd::Sse2>(img, wts, radius, cs)
        }
        _ => refine_all::<f32>(img, wts, radius, cs),
    }
}

#[inline(always)]
fn refine_all<V: Lanes>(
    img: &ImageF32,
    wts: &[f32],
    radius: isize,
    cs: &mut [Corner],
) -> Vec<bool> {
    // Plain loops, no iterator adapters or closures: those are functions of their own that
    // are not compiled for the caller's instruction set unless inlined.
    let mut ok = vec![false; cs.len()];
    for i in 0..cs.len() {
        if let Some((x, y)) = refine_one::<V>(img, wts, radius, cs[i].x, cs[i].y) {
            (cs[i].x, cs[i].y) = (x, y);
            ok[i] = true;
        }
    }
    ok
}

/// The widest window [`refine_one`] takes, columns.
const REFINE_MAX_SIDE: usize = 16;

/// Each lane's column index within the window.
static LANE_INDEX: [f32; REFINE_MAX_SIDE] = {
    let mut t = [0.0f32; REFINE_MAX_SIDE];
    let mut i = 0;
    while i < REFINE_MAX_SIDE {
        t[i] = i as f32;
        i += 1;
    }
    t
};

/// One row's contribution to the window sums of the columns `i .. i + N`: Scharr's gradient
/// of each pixel from the rows above, at and below (`up`, `row`, `down` point at the pixel
/// left of the window's first column), weighted by `wt` (the row's weights from column 0), its
/// products added to `acc`: Σ w gx², Σ w gy², Σ w gx gy, and the two right-hand sides with the
/// column index `pu` and the row index `pv`.
///
/// # Safety
/// `up`, `row`, `down` readable at `i .. i + N + 2`; `wt` at `i .. i + N`; `i + N` at most
/// [`REFINE_MAX_SIDE`].
#[inline(always)]
unsafe fn refine_columns<V: Lanes>(
    [up, row, down]: [*const f32; 3],
    wt: *const f32,
    pv: V,
    acc: &mut [[f32; REFINE_MAX_SIDE]; 5],
    i: usize,
) {
    // SAFETY: the caller upholds the contract above: every load is inside `up`, `row`, `down`
    // (i .. i + N + 2) or `wt` (i .. i + N), and `i + N <= REFINE_MAX_SIDE` keeps the lane
    // indices and the sums in bounds.
    unsafe {
        let ld = |p: *const f32, d: usize| V::load(p.add(i + d));
        let (three, ten) = (V::splat(3.0), V::splat(10.0));
        let gx = three
            .mul(ld(up, 2).sub(ld(up, 0)))
            .add(ten.mul(ld(row, 2).sub(ld(row, 0))))
            .add(three.mul(ld(down, 2).sub(ld(down, 0))));
        let gy = three
            .mul(ld(down, 0).sub(ld(up, 0)))
            .add(ten.mul(ld(down, 1).sub(ld(up, 1))))
            .add(three.mul(ld(down, 2).sub(ld(up, 2))));
        let w = V::load(wt.add(i));
        let (xx, yy, xy) = (w.mul(gx).mul(gx), w.mul(gy).mul(gy), w.mul(gx).mul(gy));
        let pu = V::load(LANE_INDEX.as_ptr().add(i));
        // Positions relative to the window's corner keep the f32 sums small.
        let terms = [
            xx,
            yy,
            xy,
            xx.mul(pu).add(xy.mul(pv)),
            xy.mul(pu).add(yy.mul(pv)),
        ];
        for (a, t) in acc.iter_mut().zip(terms) {
            let p = a.as_mut_ptr().add(i);
            V::load(p).add(t).store(p);
        }
    }
}

#[inline(always)]
fn refine_one<V: Lanes>(
    img: &ImageF32,
    wts: &[f32],
    radius: isize,
    x0: f32,
    y0: f32,
) -> Option<(f32, f32)> {
    let (w, h) = (img.width as isize, img.height as isize);
    let side = (2 * radius + 1) as usize;
    assert_eq!(wts.len(), side * side);
    if side > REFINE_MAX_SIDE {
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
        // Per-column sums over the window's rows, one lane a column; the columns are added up
        // at the end.
        let mut acc = [[0.0f32; REFINE_MAX_SIDE]; 5];
        for j in 0..side {
            let v = (cy - radius) as usize + j;
            let rows =
                [v - 1, v, v + 1].map(|r| img.row(r)[x_first - 1..x_first + side + 1].as_ptr());
            let wt = wts[j * side..(j + 1) * side].as_ptr();
            // SAFETY: each row slice holds the side + 2 pixels from the one left of the
            // window's first column (inside the image: checked above); the vectors cover
            // columns i .. i + N <= side, reading i .. i + N + 2 <= side + 2 of each row, and
            // side <= REFINE_MAX_SIDE; then one column at a time.
            unsafe {
                let mut i = 0;
                while i + V::N <= side {
                    refine_columns::<V>(rows, wt, V::splat(j as f32), &mut acc, i);
                    i += V::N;
                }
                while i < side {
                    refine_columns::<f32>(rows, wt, j as f32, &mut acc, i);
                    i += 1;
                }
            }
        }
        let mut sums = [0.0f64; 5];
        for (s, lanes) in sums.iter_mut().zip(&acc) {
            for &v in &lanes[..side] {
                *s += v as f64;
            }
        }
        let [a, b, c, bx, by] = sums;
        let det = a * b - c * c;
        if det <= REFINE_MIN_ISOTROPY as f64 * (a + b) * (a + b) {
            return None;
        }
        let nx = ((b * bx - c * by) / det) as f32 + x_first as f32;
        let ny = ((a * by - c * bx) / det) as f32 + (cy - radius) as f32;
        // Squared distances: no square root (and no library call) in the loop.
        let (reach, step) = (1.5 * radius as f32, 0.05f32);
        if (nx - x0).powi(2) + (ny - y0).powi(2) > reach * reach {
            return None;
        }
        let moved2 = (nx - x).powi(2) + (ny - y).powi(2);
        (x, y) = (nx, ny);
        if moved2 < step * step || (nx.round() as isize, ny.round() as isize) == (cx, cy) {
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
    let ok = refine_slice(img, &wts, REFINE_RADIUS, cands, simd::best_path());
    let mut flags = ok.iter();
    cands.retain(|_| *flags.next().expect("one flag a corner"));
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
    maxima_3x3_on(score, thresh, border, keep, simd::best_path())
}

pub(crate) fn maxima_3x3_on(
    score: &ImageF32,
    thresh: f32,
    border: usize,
    keep: Option<&[u8]>,
    path: simd::Path,
) -> Vec<Corner> {
    if let Some(k) = keep {
        assert!(k.len() >= score.width * score.height);
    }
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: Path::Avx512 is only handed out (best_path, available_paths) on a
        // CPU with AVX-512F.
        simd::Path::Avx512 => unsafe { maxima_avx512(score, thresh, border, keep) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: Path::Avx2 is only handed out (best_path, available_paths) on a
        // CPU with AVX2.
        simd::Path::Avx2 => unsafe { maxima_avx2(score, thresh, border, keep) },
        #[cfg(target_arch = "x86_64")]
        simd::Path::Sse2 => maxima_impl::<simd::Sse2>(score, thresh, border, keep),
        _ => maxima_impl::<f32>(score, thresh, border, keep),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn maxima_avx512(s: &ImageF32, t: f32, b: usize, k: Option<&[u8]>) -> Vec<Corner> {
    maxima_impl::<simd::Avx512>(s, t, b, k)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn maxima_avx2(s: &ImageF32, t: f32, b: usize, k: Option<&[u8]>) -> Vec<Corner> {
    maxima_impl::<simd::Avx2>(s, t, b, k)
}

/// `N` pixels of a row at a time: most of a score image lies below the threshold, and a chunk
/// with no pixel above it costs one compare.
#[inline(always)]
fn maxima_impl<V: Lanes>(
    r: &ImageF32,
    thresh: f32,
    border: usize,
    keep: Option<&[u8]>,
) -> Vec<Corner> {
    let (w, h) = (r.width, r.height);
    let border = border.max(1);
    let mut cands = Vec::new();
    if w <= 2 * border || h <= 2 * border {
        return cands;
    }
    let tv = V::splat(thresh);
    /// The bits of the lanes at `x` that are 3 x 3 maxima: strict against the neighbours
    /// before, not less than those after.
    #[inline(always)]
    unsafe fn max_bits<V: Lanes>(
        up: *const f32,
        row: *const f32,
        down: *const f32,
        x: usize,
        tv: V,
    ) -> u32 {
        // SAFETY: `max_bits` is only called from the loop below, where border >= 1 and x + N <= w -
        // border, so the loads `x - 1 .. x + N + 1` stay inside each of the three w-long
        // rows.
        unsafe {
            let v = V::load(row.add(x));
            let mut m = v.gt_bits(tv);
            if m == 0 {
                return 0;
            }
            m &= v.gt_bits(V::load(up.add(x - 1)));
            m &= v.gt_bits(V::load(up.add(x)));
            m &= v.gt_bits(V::load(up.add(x + 1)));
            m &= v.gt_bits(V::load(row.add(x - 1)));
            m &= v.ge_bits(V::load(row.add(x + 1)));
            m &= v.ge_bits(V::load(down.add(x - 1)));
            m &= v.ge_bits(V::load(down.add(x)));
            m & v.ge_bits(V::load(down.add(x + 1)))
        }
    }
    let x1 = w - border;
    for y in border..h - border {
        let (up, row, down) = (r.row(y - 1), r.row(y), r.row(y + 1));
        let (pu, pr, pd) = (up.as_ptr(), row.as_ptr(), down.as_ptr());
        let mut push = |x: usize| {
            if keep.is_none_or(|k| k[y * w + x] != 0) {
                cands.push(peak_corner(up, row, down, x, y));
            }
        };
        // SAFETY: border >= 1 and x + N <= w − border keep x − 1 .. x + N + 1 inside the rows;
        // the tail runs one lane at a time.
        unsafe {
            let mut x = border;
            while x + V::N <= x1 {
                let mut m = max_bits::<V>(pu, pr, pd, x, tv);
                while m != 0 {
                    push(x + m.trailing_zeros() as usize);
                    m &= m - 1;
                }
                x += V::N;
            }
            while x < x1 {
                if max_bits::<f32>(pu, pr, pd, x, thresh) != 0 {
                    push(x);
                }
                x += 1;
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
    // The kept positions as two arrays, tested all at once (an or over every kept point, not
    // a search that stops at the first near one): the loop vectorises.
    let (mut xs, mut ys) = (
        Vec::with_capacity(cands.len()),
        Vec::with_capacity(cands.len()),
    );
    cands.retain(|c| {
        let near = xs
            .iter()
            .zip(&ys)
            .fold(false, |near, (&x, &y): (&f32, &f32)| {
                // Near unless at least `min_distance` away (a NaN position counts as near).
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                let near_this = !((x - c.x).powi(2) + (y - c.y).powi(2) >= d2);
                near | near_this
            });
        if !near {
            xs.push(c.x);
            ys.push(c.y);
        }
        !near
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pixel tested against its eight neighbours, one at a time.
    fn naive_maxima(r: &ImageF32, thresh: f32, border: usize, keep: &[u8]) -> Vec<Corner> {
        let (w, h) = (r.width, r.height);
        let mut out = Vec::new();
        for y in border..h - border {
            for x in border..w - border {
                let v = r.get(x, y);
                let before = [(-1, -1), (0, -1), (1, -1), (-1, 0)];
                let after = [(1, 0), (-1, 1), (0, 1), (1, 1)];
                let at = |(dx, dy): (isize, isize)| {
                    r.get((x as isize + dx) as usize, (y as isize + dy) as usize)
                };
                if v > thresh
                    && before.iter().all(|&d| at(d) < v)
                    && after.iter().all(|&d| at(d) <= v)
                    && keep[y * w + x] != 0
                {
                    out.push(peak_corner(r.row(y - 1), r.row(y), r.row(y + 1), x, y));
                }
            }
        }
        out
    }

    #[test]
    fn refinement_gives_the_same_bits_on_every_path() {
        // Starts on a grid over the bench frame: corners, edges, flat ground, the border.
        let img = crate::perception::image::bench_frame();
        let wts = refine_weights(REFINE_RADIUS, REFINE_SIGMA);
        let starts: Vec<Corner> = (0..img.height)
            .step_by(7)
            .flat_map(|y| {
                (0..img.width).step_by(5).map(move |x| Corner {
                    x: x as f32 + 0.3,
                    y: y as f32 - 0.2,
                    score: 0.0,
                })
            })
            .collect();
        let run = |p: simd::Path| {
            let mut c = starts.clone();
            let ok = refine_slice(&img, &wts, REFINE_RADIUS, &mut c, p);
            (c, ok)
        };
        let (want, want_ok) = run(simd::Path::Scalar);
        let moved = (0..want.len())
            .filter(|&i| want_ok[i] && (want[i].x, want[i].y) != (starts[i].x, starts[i].y))
            .count();
        assert!(moved > 500, "only {moved} refinements moved a point");
        for p in simd::available_paths() {
            let (got, ok) = run(p);
            assert_eq!(ok, want_ok, "{p:?}: which refinements succeed");
            for i in 0..got.len() {
                assert_eq!(
                    (got[i].x.to_bits(), got[i].y.to_bits()),
                    (want[i].x.to_bits(), want[i].y.to_bits()),
                    "{p:?}: corner {i}"
                );
            }
        }
    }

    #[test]
    fn suppression_finds_the_same_maxima_on_every_path() {
        // Quantised noise: many plateaus and ties, and widths that leave a tail on every path.
        for (w, h) in [(83, 41), (640, 48), (5, 5)] {
            let mut img = ImageF32::new(w, h);
            let mut keep = vec![0u8; w * h];
            let mut s = 12345u32;
            for (v, k) in img.data.iter_mut().zip(keep.iter_mut()) {
                s = s.wrapping_mul(1664525).wrapping_add(1013904223);
                *v = ((s >> 24) % 7) as f32;
                *k = !(s >> 8).is_multiple_of(5) as u8;
            }
            let want = naive_maxima(&img, 2.5, 1, &keep);
            let paths = simd::available_paths();
            assert!(
                w < 10 || want.len() > 20,
                "too few maxima to test: {}",
                want.len()
            );
            for &p in &paths {
                let got = maxima_3x3_on(&img, 2.5, 1, Some(&keep), p);
                assert_eq!(got, want, "{p:?} on {w}x{h}");
            }
        }
    }
}
