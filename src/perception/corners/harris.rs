//! Harris corners as the seed states them (§3, after Harris & Stephens 1988): the image
//! gradients' products smoothed by a Gaussian, `<Ix²>`, `<Iy²>`, `<IxIy>`; the response
//! λ1λ2 / (λ1 + λ2) = det / trace (or det - k trace² as an option); a threshold; non-maximum
//! suppression over 3 x 3; subpixel position from a quadratic fit of the response; a cap on the
//! count with spatial spread.

use super::{Corner, CornerDetector, finish, maxima_3x3};
use crate::perception::image::{Gaussian, ImageF32};
use crate::perception::simd::{self, AlignedBuf, Lanes};

#[derive(Debug, Clone, Copy, PartialEq)]
/// The corner strength computed from the smoothed gradient matrix.
pub enum Response {
    /// λ1λ2 / (λ1 + λ2): the harmonic mean form the seed uses.
    Harmonic,
    /// det - k trace² (Harris & Stephens' original).
    DetMinusKTrace {
        /// Harris & Stephens' sensitivity k (dimensionless, typically 0.04 to 0.06).
        k: f32,
    },
}

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the [`Harris`] detector; the defaults are the seed's settings.
pub struct HarrisParams {
    /// Smoothing before differentiation, pixels (0 = none).
    pub sigma_d: f32,
    /// Integration scale of the gradient products, pixels.
    pub sigma_i: f32,
    /// Which corner strength to compute.
    pub response: Response,
    /// Keep responses above this fraction of the frame's largest response...
    pub relative_threshold: f32,
    /// ... and above this absolute value (gray levels² for the harmonic response).
    pub absolute_threshold: f32,
    /// Most corners kept per frame, spread over the buckets.
    pub max_corners: usize,
    /// Buckets across and down for the spread of the kept corners.
    pub buckets: (usize, usize),
    /// Edge test: keep only points where det / trace² of the smoothed gradient matrix is at least
    /// this (0.25 for two equal eigenvalues; 0.05 asks λ2/λ1 ≥ 0.056). The harmonic response on
    /// a straight edge is λ_min, which noise and the stair steps of a rendered edge keep above any
    /// useful threshold; this test is what Harris & Stephens' k does for det − k·tr².
    pub min_isotropy: f32,
    /// Refine the subpixel position (after the quadratic fit) to the point nearest all gradient
    /// lines in the window (Förstner 1987): the response peak of an L-junction lies about 1.5 px
    /// inside the corner at these scales (measured on rendered boxes), the gradient lines meet at
    /// the vertex itself.
    pub refine: bool,
}

impl Default for HarrisParams {
    fn default() -> Self {
        HarrisParams {
            sigma_d: 0.7,
            sigma_i: 1.5,
            response: Response::Harmonic,
            relative_threshold: 0.01,
            absolute_threshold: 1.0,
            max_corners: 500,
            buckets: (8, 6),
            min_isotropy: 0.05,
            refine: true,
        }
    }
}

/// A Harris detector with its working buffers.
pub struct Harris {
    /// The detector's settings.
    pub params: HarrisParams,
    gd: Gaussian,
    gi: Gaussian,
    rows: Rows,
    response: ImageF32,
    /// The largest response of the last image, found while it was computed.
    max_response: f32,
    /// 1 where the pixel passes the edge test.
    edge_ok: Vec<u8>,
}

/// The rolling rows of the streaming response: only the rows the next output row needs are kept,
/// so the whole working set stays in the core's cache.
#[derive(Default)]
struct Rows {
    /// The input row padded by the σ_d radius (edge pixels repeated).
    pad: AlignedBuf,
    /// A ring of 2 r_d + 1 rows blurred along the row.
    t: AlignedBuf,
    /// A ring of three σ_d-smoothed rows.
    s: AlignedBuf,
    /// The three gradient products of two rows, each padded by the σ_i radius.
    prod: AlignedBuf,
    /// A ring of 2 r_i + 1 rows of the products integrated along the row, each `[xx | yy | xy]`.
    h: AlignedBuf,
    /// One row of the three fully integrated products, `[xx | yy | xy]`.
    acc: AlignedBuf,
    /// Where each image row's slot starts in `t`, then in `h`.
    slots: Vec<usize>,
}

impl Harris {
    /// # Panics
    /// If `sigma_d` or `sigma_i` is over 10 px (filters of more than 61 taps).
    pub fn new(params: HarrisParams) -> Harris {
        let (gd, gi) = (
            Gaussian::new(params.sigma_d.max(0.1)),
            Gaussian::new(params.sigma_i.max(0.1)),
        );
        for (name, sigma, g) in [
            ("sigma_d", params.sigma_d, &gd),
            ("sigma_i", params.sigma_i, &gi),
        ] {
            assert!(
                g.radius <= MAX_RADIUS,
                "HarrisParams::{name} = {sigma}: at most 10 px"
            );
        }
        Harris {
            gd,
            gi,
            params,
            rows: Rows::default(),
            response: ImageF32::new(1, 1),
            max_response: f32::MIN,
            edge_ok: Vec::new(),
        }
    }

    /// The response image of the last detection (for display and tests).
    pub fn response(&self) -> &ImageF32 {
        &self.response
    }

    /// The response image and the edge flags, streamed row by row on the CPU's widest lanes.
    fn compute_response(&mut self, img: &ImageF32) {
        self.compute_response_on(img, simd::best_path())
    }

    fn compute_response_on(&mut self, img: &ImageF32, path: simd::Path) {
        let (w, h) = (img.width, img.height);
        self.response.reshape(w, h);
        self.edge_ok.resize(w * h, 0);
        let blur = self.params.sigma_d > 0.0;
        let k = Kernel {
            // The folded kernels: the centre weight, then one weight a distance.
            wd: self.gd.weights[self.gd.radius..].to_vec(),
            wi: self.gi.weights[self.gi.radius..].to_vec(),
            blur,
            response: self.params.response,
            iso: self.params.min_isotropy,
        };
        let out = Out {
            response: &mut self.response,
            flags: &mut self.edge_ok,
        };
        self.max_response = match path {
            #[cfg(target_arch = "x86_64")]
            simd::Path::Avx512 => {
                // SAFETY: Path::Avx512 is only handed out (best_path, available_paths) on a
                // CPU with AVX-512F.
                unsafe { response_avx512(img, &k, &mut self.rows, out) }
            }
            #[cfg(target_arch = "x86_64")]
            simd::Path::Avx2 => {
                // SAFETY: Path::Avx2 is only handed out (best_path, available_paths) on a
                // CPU with AVX2.
                unsafe { response_avx2(img, &k, &mut self.rows, out) }
            }
            #[cfg(target_arch = "x86_64")]
            simd::Path::Sse2 => response_sized::<simd::Sse2>(img, &k, &mut self.rows, out),
            _ => response_sized::<f32>(img, &k, &mut self.rows, out),
        };
    }
}

/// What the response kernel computes.
struct Kernel {
    /// σ_d's folded weights (centre first) and whether to smooth at all.
    wd: Vec<f32>,
    blur: bool,
    /// σ_i's folded weights.
    wi: Vec<f32>,
    response: Response,
    iso: f32,
}

struct Out<'a> {
    response: &'a mut ImageF32,
    flags: &'a mut [u8],
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn response_avx512(img: &ImageF32, k: &Kernel, rows: &mut Rows, out: Out) -> f32 {
    response_sized::<simd::Avx512>(img, k, rows, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn response_avx2(img: &ImageF32, k: &Kernel, rows: &mut Rows, out: Out) -> f32 {
    response_sized::<simd::Avx2>(img, k, rows, out)
}

/// The kernel with the default radii (σ_d 0.7 → 3, σ_i 1.5 → 5) fixed at compile time, so that
/// its tap loops unroll and the weights stay in registers; any other radii at run time.
#[inline(always)]
fn response_sized<V: Lanes>(img: &ImageF32, k: &Kernel, rows: &mut Rows, out: Out) -> f32 {
    match (k.wd.len() - 1, k.wi.len() - 1) {
        (3, 5) => response_rows::<V, 3, 5>(img, k, rows, out),
        _ => response_rows::<V, 0, 0>(img, k, rows, out),
    }
}

/// The radius: `R` when it is fixed (not 0), else the run-time `r`.
#[inline(always)]
fn radius<const R: usize>(r: usize) -> usize {
    if R == 0 { r } else { R }
}

/// Output columns a strip: its rolling rows take about 210 bytes a column (the ring of 12
/// integrated rows 144 of them), 45 KiB at 216 columns. Each strip also smooths and
/// differentiates r_i + 1 columns beyond each of its edges, 9 % more work at 128 columns, 6 % at
/// 216. On the AMD EPYC (Zen 3, 32 KiB L1, 512 KiB L2) of 2026-12-23, 640 x 480, the detector
/// took 1.40 ms at 128 columns (5 strips), 1.38 at 160, 1.34 at 216 (3 strips) and 1.35 at 320
/// (best medians of 12 interleaved rounds): the L2 cache keeps up with the ring. Whole 640-pixel
/// rows (a ring of 92 KiB) ran 2.4x slower on an earlier machine.
const STRIP: usize = 216;

/// The response in one streaming pass over the image, in strips of [`STRIP`] columns. Each
/// row of a strip goes through: the σ_d blur along the row, then down the columns of the last
/// 2 r_d + 1 such rows; central-difference gradients and their three products; the σ_i
/// integration along the row, then down the columns of the last 2 r_i + 1 integrated rows,
/// fused with the response, the edge test and the running maximum. A strip computes the
/// smoothing and the products r_i + 1 columns beyond its edges, so that it gives the same bits
/// as whole rows. Borders repeat the edge pixel (rows and columns), as a separable filter of
/// the clamped image does. Every filter is the symmetric kernel folded: w0 c + Σ w_k (a_k +
/// b_k). `RD` and `RI` are the radii if fixed at compile time (0: read from `k`). Returns the
/// largest response.
#[inline(always)]
fn response_rows<V: Lanes, const RD: usize, const RI: usize>(
    img: &ImageF32,
    k: &Kernel,
    rows: &mut Rows,
    mut out: Out,
) -> f32 {
    let (rd, ri) = (k.wd.len() - 1, k.wi.len() - 1);
    assert!((RD == 0 || RD == rd) && (RI == 0 || RI == ri));
    let mut vmax = V::splat(f32::MIN);
    let mut smax = f32::MIN;
    let mut x0 = 0;
    while x0 < img.width {
        let x1 = (x0 + STRIP).min(img.width);
        let (m, sm) = response_strip::<V, RD, RI>(img, k, rows, &mut out, x0..x1);
        vmax = vmax.max(m);
        smax = smax.max(sm);
        x0 = x1;
    }
    vmax.hmax().max(smax)
}

/// The response of the columns `cols` of every row (see [`response_rows`]).
#[inline(always)]
fn response_strip<V: Lanes, const RD: usize, const RI: usize>(
    img: &ImageF32,
    k: &Kernel,
    rows: &mut Rows,
    out: &mut Out,
    cols: std::ops::Range<usize>,
) -> (V, f32) {
    let (w, h) = (img.width, img.height);
    let (x0, x1) = (cols.start, cols.end);
    let n = x1 - x0;
    let (rd, ri) = (radius::<RD>(k.wd.len() - 1), radius::<RI>(k.wi.len() - 1));
    // The ring of integrated rows holds the 2 r_i + 2 rows two output rows need.
    let (nt, nh) = (2 * rd + 1, 2 * ri + 2);
    // The smoothed columns [sa, sb) give the gradients of the product columns [pa, pb).
    let (sa, sb) = (x0.saturating_sub(ri + 1), (x1 + ri + 1).min(w));
    let (pa, pb) = (x0.saturating_sub(ri), (x1 + ri).min(w));
    let ns = sb - sa;
    // Every row starts on a cache line; a padded row's first pixel does too, after `lead`
    // floats of which the last r hold the pixels before it.
    let (ts, hs) = (simd::round_to_line(ns), simd::round_to_line(n));
    let (lead_d, lead_i) = (simd::round_to_line(rd), simd::round_to_line(ri));
    let (wp, wq) = (
        simd::round_to_line(lead_d + ns + rd),
        // A whole line after the row's padding: the windowed integration along the row
        // loads the vector after each it makes.
        simd::round_to_line(lead_i + n + ri.max(simd::LINE)),
    );
    let Rows {
        pad,
        t,
        s,
        prod,
        h: hr,
        acc,
        slots,
    } = rows;
    for (b, len) in [
        (&mut *pad, wp),
        (&mut *t, nt * ts),
        (&mut *s, 3 * ts),
        (&mut *prod, 2 * 3 * wq),
        (&mut *hr, nh * 3 * hs),
        (&mut *acc, 2 * 3 * hs),
    ] {
        b.reserve_floats(len);
    }
    let (pad, t, s) = (pad.as_mut_slice(), t.as_mut_slice(), s.as_mut_slice());
    let (prod, hr, acc) = (prod.as_mut_slice(), hr.as_mut_slice(), acc.as_mut_slice());
    let (td, ti) = (Taps::<V>::new(&k.wd), Taps::<V>::new(&k.wi));
    // Where each image row's slot starts in the two rings.
    slots.clear();
    slots.extend((0..h).map(|i| (i % nt) * ts));
    slots.extend((0..h).map(|i| (i % nh) * 3 * hs));
    let (t_slots, h_slots) = slots.split_at(h);
    let (mut next_t, mut next_s, mut next_p, mut next_h) = (0usize, 0usize, 0usize, 0usize);
    let mut vmax = V::splat(f32::MIN);
    let mut smax = f32::MIN;
    // The product rows of column c at lead_i + c − x0, for c in [x0 − ri, x1 + ri).
    let span = lead_i - ri..lead_i + n + ri;
    let first = ri - (x0 - pa);
    let m = pb - pa;
    // Two output rows at a time (one for the last of an odd count): the integration down the
    // columns loads each of their 2 r_i + 2 rows once for both.
    let mut y = 0;
    while y < h {
        let rows_out = if y + 1 < h { 2 } else { 1 };
        while next_h <= (y + rows_out - 1 + ri).min(h - 1) {
            let j = next_h;
            // The products are made a row ahead of their integration along the row, which
            // reads them at unaligned offsets: a load that straddles stores still in flight
            // waits for them to reach the cache.
            while next_p <= (j + 1).min(h - 1) {
                let jp = next_p;
                while k.blur && next_s <= (jp + 1).min(h - 1) {
                    while next_t <= (next_s + rd).min(h - 1) {
                        // Row next_t blurred along the row into its ring slot: the input
                        // columns [sa − rd, sb + rd), the image's edge pixel beyond it.
                        let src = img.row(next_t);
                        let slot = (next_t % nt) * ts;
                        let dst = &mut t[slot..slot + ns];
                        if sa >= rd && sb + rd <= w {
                            fold_rows::<V, RD, 1>([&src[sa - rd..sb + rd]], rd, [dst], &td);
                        } else {
                            let p = &mut pad[lead_d - rd..lead_d + ns + rd];
                            let (c0, c1) = (sa.saturating_sub(rd), (sb + rd).min(w));
                            let before = rd - (sa - c0);
                            p[before..before + c1 - c0].copy_from_slice(&src[c0..c1]);
                            p[..before].fill(src[0]);
                            p[before + c1 - c0..].fill(src[w - 1]);
                            fold_rows::<V, RD, 1>([&*p], rd, [dst], &td);
                        }
                        next_t += 1;
                    }
                    // Row next_s blurred down the columns.
                    let win = Window::new(t, t_slots, next_s, rd, 0, ns);
                    let slot = (next_s % 3) * ts;
                    fold_column::<V, RD>(&win, 0, &mut s[slot..slot + ns], &td);
                    next_s += 1;
                }
                // Row jp's gradients and products.
                let smooth = |j: usize| -> &[f32] {
                    if k.blur {
                        &s[(j % 3) * ts..(j % 3) * ts + ns]
                    } else {
                        &img.row(j)[sa..sb]
                    }
                };
                let (ya, yb, scale) = if jp == 0 {
                    (0, 1, 1.0)
                } else if jp == h - 1 {
                    (h - 2, h - 1, 1.0)
                } else {
                    (jp - 1, jp + 1, 0.5)
                };
                let slot = &mut prod[(jp % 2) * 3 * wq..(jp % 2 + 1) * 3 * wq];
                let (pxx, rest) = slot.split_at_mut(wq);
                let (pyy, pxy) = rest.split_at_mut(wq);
                let (pxx, pyy, pxy) = (
                    &mut pxx[span.clone()],
                    &mut pyy[span.clone()],
                    &mut pxy[span.clone()],
                );
                products::<V>(
                    [smooth(ya), smooth(jp), smooth(yb)],
                    (pa - sa, pa == 0, pb == w),
                    scale,
                    [
                        &mut pxx[first..first + m],
                        &mut pyy[first..first + m],
                        &mut pxy[first..first + m],
                    ],
                );
                for p in [pxx, pyy, pxy] {
                    // Beyond the image's edge, its edge column's product.
                    let (l, r) = (p[first], p[first + m - 1]);
                    p[..first].fill(l);
                    p[first + m..].fill(r);
                }
                next_p += 1;
            }
            // Row j's products integrated along the row.
            let src = &prod[(j % 2) * 3 * wq..(j % 2 + 1) * 3 * wq];
            let (pxx, rest) = src.split_at(wq);
            let (pyy, pxy) = rest.split_at(wq);
            let slot = (j % nh) * 3 * hs;
            let (hxx, rest) = hr[slot..slot + 3 * hs].split_at_mut(hs);
            let (hyy, hxy) = rest.split_at_mut(hs);
            let (hxx, hyy, hxy) = (&mut hxx[..n], &mut hyy[..n], &mut hxy[..n]);
            fold_rows_padded::<V, RI, 3>([pxx, pyy, pxy], lead_i, ri, [hxx, hyy, hxy], &ti);
            next_h += 1;
        }
        // Rows y (and y + 1): the integration down the columns, the response and the edge
        // test.
        let win = Window::new(hr, h_slots, y, ri, rows_out - 1, 3 * hs);
        let (a0, a1) = acc[..6 * hs].split_at_mut(3 * hs);
        if rows_out == 2 {
            for c in 0..3 {
                let (o, e) = (c * hs, c * hs + n);
                fold_column_pair::<V, RI>(&win, o, [&mut a0[o..e], &mut a1[o..e]], &ti);
            }
        } else {
            for c in 0..3 {
                fold_column::<V, RI>(&win, c * hs, &mut a0[c * hs..c * hs + n], &ti);
            }
        }
        for (i, a) in [&*a0, &*a1].into_iter().enumerate().take(rows_out) {
            let yi = y + i;
            let resp = &mut out.response.data[yi * w + x0..yi * w + x1];
            let flags = &mut out.flags[yi * w + x0..yi * w + x1];
            let (m, sm) = response_row::<V>(a, n, hs, k, resp, flags);
            vmax = vmax.max(m);
            smax = smax.max(sm);
        }
        y += rows_out;
    }
    (vmax, smax)
}

/// `dst[x] = w0 src[r + x] + Σ_k w_k (src[r + x + k] + src[r + x − k])` for each of `C`
/// channels at once: each `src` is its row padded by `r` each side, `wts` the folded weights
/// (centre first).
#[inline(always)]
fn fold_rows<V: Lanes, const R: usize, const C: usize>(
    src: [&[f32]; C],
    r: usize,
    mut dst: [&mut [f32]; C],
    taps: &Taps<V>,
) {
    let r = radius::<R>(r);
    let n = dst[0].len();
    assert!(taps.r == r);
    for c in 0..C {
        assert!(src[c].len() >= n + 2 * r && dst[c].len() == n);
    }
    let p: [*const f32; C] = std::array::from_fn(|c| src[c].as_ptr());
    let o: [*mut f32; C] = std::array::from_fn(|c| dst[c].as_mut_ptr());
    let (wv, w1) = (&taps.v, &taps.s);
    // SAFETY: x + N <= n and k <= r keep every load inside its src (length n + 2r) and every
    // store inside its dst; so does the last, overlapping vector, or else one lane at a time.
    unsafe {
        let mut x = 0;
        while x + V::N <= n {
            for c in 0..C {
                fold_row_at::<V, R>(p[c].add(r + x), o[c].add(x), r, wv);
            }
            x += V::N;
        }
        if x < n && n >= V::N {
            // The last vector overlaps the one before: the same values again.
            let x = n - V::N;
            for c in 0..C {
                fold_row_at::<V, R>(p[c].add(r + x), o[c].add(x), r, wv);
            }
        } else {
            while x < n {
                for c in 0..C {
                    fold_row_at::<f32, R>(p[c].add(r + x), o[c].add(x), r, w1);
                }
                x += 1;
            }
        }
    }
}

/// [`fold_rows`] of rows held in padded slots: pixel 0 of each row lies at `lead` in its
/// `src`, the `r` values each side of the row are its padding, and `src` reaches a whole vector
/// past them. On lanes with a one-instruction [`Lanes::window`] (AVX-512) and a radius fixed
/// at compile time, each vector of the row is loaded once and the taps are shifted out of it
/// and its two neighbours (one load a vector instead of 2 r + 1, most of which straddle two
/// cache lines); the same adds and multiplies in the same order, so the same bits. Elsewhere,
/// [`fold_rows`].
#[inline(always)]
fn fold_rows_padded<V: Lanes, const R: usize, const C: usize>(
    src: [&[f32]; C],
    lead: usize,
    r: usize,
    dst: [&mut [f32]; C],
    taps: &Taps<V>,
) {
    let n = dst[0].len();
    if !(V::FAST_WINDOW && R != 0 && R <= V::N.min(10) && lead >= V::N && n >= V::N) {
        let src = src.map(|s| &s[lead - r..lead + n + r]);
        return fold_rows::<V, R, C>(src, r, dst, taps);
    }
    assert!(taps.r == R && r == R);
    for c in 0..C {
        assert!(src[c].len() >= lead + n + V::N && dst[c].len() == n);
    }
    let wv = &taps.v;
    for c in 0..C {
        let (p, o) = (src[c].as_ptr(), dst[c].as_mut_ptr());
        // SAFETY: the loads read lead − N .. lead + x + 2 N with x + N <= n, inside `src`
        // (lead >= N, length >= lead + n + N: asserted); the stores write x .. x + N <= n of
        // `dst`; the last, overlapping vector reads lead + n − N − R .. lead + n + R, inside
        // `src` (R <= N), and writes n − N .. n.
        unsafe {
            let p = p.add(lead);
            let (mut lo, mut mid) = (V::load(p.sub(V::N)), V::load(p));
            let mut x = 0;
            while x + V::N <= n {
                let hi = V::load(p.add(x + V::N));
                let mut acc = wv[0].mul(mid);
                // The taps spelt out, so that each shift is a constant (a loop over them
                // stays a loop, through a jump table).
                macro_rules! taps {
                    ($($k:literal)*) => {$(
                        if R >= $k {
                            let pair = mid.window(hi, $k).add(lo.window(mid, V::N - $k));
                            acc = acc.add(wv[$k].mul(pair));
                        }
                    )*};
                }
                taps!(1 2 3 4 5 6 7 8 9 10);
                acc.store(o.add(x));
                (lo, mid) = (mid, hi);
                x += V::N;
            }
            if x < n {
                fold_row_at::<V, R>(p.add(n - V::N), o.add(n - V::N), R, wv);
            }
        }
    }
}

/// A filter's folded weights (centre first), one vector each, made once a strip for the tap
/// loops to keep in registers; `s` the same as scalars for the loops' tails.
struct Taps<V> {
    v: [V; MAX_RADIUS + 1],
    s: [f32; MAX_RADIUS + 1],
    r: usize,
}

impl<V: Lanes> Taps<V> {
    #[inline(always)]
    fn new(wts: &[f32]) -> Taps<V> {
        assert!(!wts.is_empty() && wts.len() <= MAX_RADIUS + 1);
        let s = std::array::from_fn(|k| wts.get(k).copied().unwrap_or(0.0));
        Taps {
            v: s.map(V::splat),
            s,
            r: wts.len() - 1,
        }
    }
}

/// # Safety
/// `c − r .. c + r + N` readable, `o .. o + N` writable.
#[inline(always)]
unsafe fn fold_row_at<V: Lanes, const R: usize>(
    c: *const f32,
    o: *mut f32,
    r: usize,
    wv: &[V; MAX_RADIUS + 1],
) {
    let r = radius::<R>(r);
    // SAFETY: the caller upholds this function's contract: `c - r .. c + r + N` is readable and
    // `o .. o + N` writable. The loop reads `c + k` and `c - k` with `k <= r`, N lanes
    // each, and the store writes `o .. o + N`, all inside those ranges.
    unsafe {
        let mut acc = wv[0].mul(V::load(c));
        // An index loop: the iterator adapters (`skip`, `take`) are functions of their own
        // that are not inlined into the AVX code, which ran the whole detector 1.7x slower.
        #[allow(clippy::needless_range_loop)]
        for k in 1..=r {
            let pair = V::load(c.add(k)).add(V::load(c.sub(k)));
            acc = acc.add(wv[k].mul(pair));
        }
        acc.store(o);
    }
}

/// `dst = w0 row(0) + Σ_k w_k (row(−k) + row(k))` over the rows of `win`, from column `off`.
#[inline(always)]
fn fold_column<V: Lanes, const R: usize>(
    win: &Window,
    off: usize,
    dst: &mut [f32],
    taps: &Taps<V>,
) {
    let r = radius::<R>(taps.r);
    let n = dst.len();
    assert!(win.r == r && off + n <= win.len);
    let (wv, w1) = (&taps.v, &taps.s);
    let o = dst.as_mut_ptr();
    // SAFETY: every row of the window has win.len readable floats (Window::new); off + x + N
    // <= off + n <= win.len, then one lane at a time.
    unsafe {
        let mut x = 0;
        while x + V::N <= n {
            fold_column_at::<V, R>(&win.ptrs, r, off + x, wv).store(o.add(x));
            x += V::N;
        }
        if x < n && n >= V::N {
            // The last vector overlaps the one before: the same values again.
            let x = n - V::N;
            fold_column_at::<V, R>(&win.ptrs, r, off + x, wv).store(o.add(x));
        } else {
            while x < n {
                fold_column_at::<f32, R>(&win.ptrs, r, off + x, w1).store(o.add(x));
                x += 1;
            }
        }
    }
}

/// `dst[0] = w0 row(0) + Σ_k w_k (row(−k) + row(k))` and `dst[1]` the same round row 1, over
/// the rows of `win` (which must hold row r + 1), from column `off`: the same bits as two
/// [`fold_column`]s, with each of the 2r + 2 rows loaded once.
#[inline(always)]
fn fold_column_pair<V: Lanes, const R: usize>(
    win: &Window,
    off: usize,
    dst: [&mut [f32]; 2],
    taps: &Taps<V>,
) {
    let r = radius::<R>(taps.r);
    let [d0, d1] = dst;
    let n = d0.len();
    assert!(win.r == r && win.extra >= 1 && d1.len() == n && off + n <= win.len);
    let (wv, w1) = (&taps.v, &taps.s);
    let (o0, o1) = (d0.as_mut_ptr(), d1.as_mut_ptr());
    // SAFETY: every row of the window, row r + 1 included (`extra`), has win.len readable
    // floats (Window::new); off + x + N <= off + n <= win.len, then one lane at a time; the
    // stores stay inside the two n-long outputs.
    unsafe {
        let mut x = 0;
        while x + V::N <= n {
            let (a, b) = fold_column_pair_at::<V, R>(&win.ptrs, r, off + x, wv);
            a.store(o0.add(x));
            b.store(o1.add(x));
            x += V::N;
        }
        if x < n && n >= V::N {
            // The last vector overlaps the one before: the same values again.
            let x = n - V::N;
            let (a, b) = fold_column_pair_at::<V, R>(&win.ptrs, r, off + x, wv);
            a.store(o0.add(x));
            b.store(o1.add(x));
        } else {
            while x < n {
                let (a, b) = fold_column_pair_at::<f32, R>(&win.ptrs, r, off + x, w1);
                a.store(o0.add(x));
                b.store(o1.add(x));
                x += 1;
            }
        }
    }
}

/// # Safety
/// The rows `ptrs[MAX_RADIUS − r ..= MAX_RADIUS + r + 1]` readable at `x .. x + N`.
#[inline(always)]
unsafe fn fold_column_pair_at<V: Lanes, const R: usize>(
    ptrs: &[*const f32; 2 * MAX_RADIUS + 2],
    r: usize,
    x: usize,
    wv: &[V; MAX_RADIUS + 1],
) -> (V, V) {
    let r = radius::<R>(r);
    const M: usize = MAX_RADIUS;
    // SAFETY: the caller upholds this function's contract: rows `ptrs[M - r ..= M + r + 1]`
    // are readable at `x .. x + N`, and these are the only rows loaded.
    unsafe {
        let row = |j: usize| V::load(ptrs[j].add(x));
        let mut a = wv[0].mul(row(M));
        let mut b = wv[0].mul(row(M + 1));
        // An index loop, as in `fold_row_at`: the iterator adapters would not be inlined.
        #[allow(clippy::needless_range_loop)]
        for k in 1..=r {
            a = a.add(wv[k].mul(row(M - k).add(row(M + k))));
            b = b.add(wv[k].mul(row(M + 1 - k).add(row(M + 1 + k))));
        }
        (a, b)
    }
}

/// The 2r + 1 rows of a ring buffer round one row and `extra` rows after them, clamped to the
/// image's rows, as pointers (row c + d at `MAX_RADIUS + d`), each `len` floats long.
struct Window {
    ptrs: [*const f32; 2 * MAX_RADIUS + 2],
    r: usize,
    extra: usize,
    len: usize,
}

impl Window {
    /// The rows `c − r ..= c + r + extra` of `buf` (`extra` 0 or 1), where row i starts at
    /// `slots[i]`, `len` floats long.
    #[inline(always)]
    fn new(buf: &[f32], slots: &[usize], c: usize, r: usize, extra: usize, len: usize) -> Window {
        assert!(r <= MAX_RADIUS && extra <= 1 && !slots.is_empty());
        let last = slots.len() - 1;
        let mut ptrs = [std::ptr::null::<f32>(); 2 * MAX_RADIUS + 2];
        for d in 0..=2 * r + extra {
            let o = slots[(c + d).saturating_sub(r).min(last)];
            assert!(o + len <= buf.len());
            ptrs[MAX_RADIUS - r + d] = buf[o..].as_ptr();
        }
        Window {
            ptrs,
            r,
            extra,
            len,
        }
    }
}

/// # Safety
/// The rows `ptrs[MAX_RADIUS − r ..= MAX_RADIUS + r]` readable at `x .. x + N`.
#[inline(always)]
unsafe fn fold_column_at<V: Lanes, const R: usize>(
    ptrs: &[*const f32; 2 * MAX_RADIUS + 2],
    r: usize,
    x: usize,
    wv: &[V; MAX_RADIUS + 1],
) -> V {
    let r = radius::<R>(r);
    const M: usize = MAX_RADIUS;
    // SAFETY: the caller upholds this function's contract: rows `ptrs[M - r ..= M + r]` are
    // readable at `x .. x + N`. The loads touch only `ptrs[M]` and `ptrs[M - k]`,
    // `ptrs[M + k]` with `k <= r`, each at `x .. x + N`.
    unsafe {
        let mut acc = wv[0].mul(V::load(ptrs[M].add(x)));
        for k in 1..=r {
            let pair = V::load(ptrs[M - k].add(x)).add(V::load(ptrs[M + k].add(x)));
            acc = acc.add(wv[k].mul(pair));
        }
        acc
    }
}

/// The largest filter radius the column passes take (σ up to 10 px).
const MAX_RADIUS: usize = 30;

/// The gradient products of a stretch of one row: `rows` are the smoothed rows above, at and
/// below it (the one-sided difference at the image's top and bottom, where `scale` is 1);
/// `out` Ix², Iy², IxIy of the columns from `first` on in `rows`. Ix is the central difference
/// (I(x+1) − I(x−1)) / 2, one-sided at the image's left and right edge, where the stretch
/// starts (`at_left`) or ends (`at_right`).
#[inline(always)]
fn products<V: Lanes>(
    rows: [&[f32]; 3],
    (first, at_left, at_right): (usize, bool, bool),
    scale: f32,
    out: [&mut [f32]; 3],
) {
    let [up, row, down] = rows;
    let [xx, yy, xy] = out;
    let (m, len) = (xx.len(), row.len());
    assert!(yy.len() == m && xy.len() == m && m >= 1 && first + m <= len && len >= 2);
    assert!(up.len() == len && down.len() == len);
    assert!((first >= 1 || at_left) && (first + m < len || at_right));
    let at = |i: usize, gx: f32| {
        let x = first + i;
        let gy = scale * (down[x] - up[x]);
        (gx * gx, gy * gy, gx * gy)
    };
    let (mut i0, mut i1) = (0, m);
    if at_left {
        (xx[0], yy[0], xy[0]) = at(0, row[first + 1] - row[first]);
        i0 = 1;
    }
    if at_right {
        let (i, x) = (m - 1, first + m - 1);
        (xx[i], yy[i], xy[i]) = at(i, row[x] - row[x - 1]);
        i1 = m - 1;
    }
    let (pu, pr, pd) = (up.as_ptr(), row.as_ptr(), down.as_ptr());
    let (ox, oy, oxy) = (xx.as_mut_ptr(), yy.as_mut_ptr(), xy.as_mut_ptr());
    #[inline(always)]
    unsafe fn at_x<V: Lanes>(p: [*const f32; 3], o: [*mut f32; 3], x: usize, i: usize, scale: f32) {
        // SAFETY: `at_x` is only called from the loop below, whose bounds keep `x - 1` and
        // `x + 1 + N` inside each of the three rows (first + i >= 1 and first + i + N < len
        // between the one-sided ends) and `i .. i + N` inside each of the three outputs,
        // which are all this touches.
        unsafe {
            let gx = V::splat(0.5).mul(V::load(p[1].add(x + 1)).sub(V::load(p[1].add(x - 1))));
            let gy = V::splat(scale).mul(V::load(p[2].add(x)).sub(V::load(p[0].add(x))));
            gx.mul(gx).store(o[0].add(i));
            gy.mul(gy).store(o[1].add(i));
            gx.mul(gy).store(o[2].add(i));
        }
    }
    // SAFETY: between the one-sided ends, first + i − 1 >= 0 and first + i + 1 < len (asserted
    // above), so every load is inside the rows; i + N <= i1 <= m keeps the stores in `out`.
    unsafe {
        let mut i = i0;
        while i + V::N <= i1 {
            at_x::<V>([pu, pr, pd], [ox, oy, oxy], first + i, i, scale);
            i += V::N;
        }
        if i < i1 && i1 - i0 >= V::N {
            // The last vector overlaps the one before: the same values again.
            let i = i1 - V::N;
            at_x::<V>([pu, pr, pd], [ox, oy, oxy], first + i, i, scale);
        } else {
            while i < i1 {
                at_x::<f32>([pu, pr, pd], [ox, oy, oxy], first + i, i, scale);
                i += 1;
            }
        }
    }
}

/// One response row from the fully integrated products `acc` (`[xx | yy | xy]`, each `w` wide
/// in a slot of `ws`): the response and the edge flags. Returns the lanes' and the tail's
/// largest response.
#[inline(always)]
fn response_row<V: Lanes>(
    acc: &[f32],
    w: usize,
    ws: usize,
    k: &Kernel,
    resp: &mut [f32],
    flags: &mut [u8],
) -> (V, f32) {
    assert!(resp.len() == w && flags.len() == w);
    assert!(ws >= w && acc.len() == 3 * ws);
    #[inline(always)]
    unsafe fn at_x<V: Lanes>(
        p: *const f32,
        ws: usize,
        x: usize,
        k: &Kernel,
        o: *mut f32,
        f: *mut u8,
    ) -> V {
        // SAFETY: `at_x` is only called from the loop below with `x + N <= w <= ws`, so the loads
        // at `x`, `x + ws` and `x + 2 ws` stay inside the `3 ws` floats of `acc`, and the
        // response store at `o + x` and the `N` flag bytes at `f + x` inside the `w`-long
        // `resp` and `flags`.
        unsafe {
            let a = V::load(p.add(x));
            let b = V::load(p.add(x + ws));
            let c = V::load(p.add(x + 2 * ws));
            let det = a.mul(b).sub(c.mul(c));
            let tr = a.add(b);
            let v = match k.response {
                Response::Harmonic => det.div(tr.add(V::splat(1e-6))),
                Response::DetMinusKTrace { k } => det.sub(V::splat(k).mul(tr).mul(tr)),
            };
            v.store(o.add(x));
            // The edge test, applied to the maxima after suppression.
            let ok = det.ge_bits(V::splat(k.iso).mul(tr).mul(tr));
            simd::store_flags::<V>(ok, f.add(x));
            v
        }
    }
    let (p, o, f) = (acc.as_ptr(), resp.as_mut_ptr(), flags.as_mut_ptr());
    let mut m = V::splat(f32::MIN);
    let mut tail = f32::MIN;
    // SAFETY: x + N <= w inside each of the three w-wide parts of acc; then one lane.
    unsafe {
        let mut x = 0;
        while x + V::N <= w {
            m = m.max(at_x::<V>(p, ws, x, k, o, f));
            x += V::N;
        }
        if x < w && w >= V::N {
            // The last vector overlaps the one before: the same values again.
            m = m.max(at_x::<V>(p, ws, w - V::N, k, o, f));
        } else {
            while x < w {
                tail = tail.max(at_x::<f32>(p, ws, x, k, o, f));
                x += 1;
            }
        }
    }
    (m, tail)
}

impl CornerDetector for Harris {
    fn name(&self) -> &'static str {
        "harris"
    }

    fn detect(&mut self, img: &ImageF32) -> Vec<Corner> {
        let (w, h) = (img.width, img.height);
        if w < 3 || h < 3 {
            return Vec::new();
        }
        self.compute_response(img);
        let thresh = (self.params.relative_threshold * self.max_response)
            .max(self.params.absolute_threshold);
        // Skip a border where the smoothing saw clamped pixels.
        let border = (self.gi.radius / 2 + 1).max(1).min(w / 2).min(h / 2).max(1);
        let cands = maxima_3x3(&self.response, thresh, border, Some(&self.edge_ok));
        finish(
            img,
            cands,
            self.params.max_corners,
            self.params.buckets,
            self.params.refine,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::image::{gaussian_blur, gradients};

    /// The response and edge flags by whole-image passes, one filter at a time: the σ_d blur,
    /// the gradients, the three products, the σ_i blur of each, the response. What the
    /// streaming kernel must equal, bit for bit.
    fn reference(img: &ImageF32, p: &HarrisParams) -> (Vec<f32>, Vec<u8>) {
        let (w, h) = (img.width, img.height);
        let (mut tmp, mut smooth) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
        let (mut gx, mut gy) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
        if p.sigma_d > 0.0 {
            gaussian_blur(img, &Gaussian::new(p.sigma_d), &mut tmp, &mut smooth);
        } else {
            smooth = img.clone();
        }
        gradients(&smooth, &mut gx, &mut gy);
        let gi = Gaussian::new(p.sigma_i);
        let prod = |f: &dyn Fn(f32, f32) -> f32| {
            let mut o = ImageF32::new(w, h);
            for i in 0..w * h {
                o.data[i] = f(gx.data[i], gy.data[i]);
            }
            let (mut t, mut s) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
            gaussian_blur(&o, &gi, &mut t, &mut s);
            s
        };
        let (xx, yy, xy) = (
            prod(&|a, _| a * a),
            prod(&|_, b| b * b),
            prod(&|a, b| a * b),
        );
        let mut resp = vec![0.0; w * h];
        let mut flags = vec![0; w * h];
        for i in 0..w * h {
            let (a, b, c) = (xx.data[i], yy.data[i], xy.data[i]);
            let det = a * b - c * c;
            let tr = a + b;
            resp[i] = match p.response {
                Response::Harmonic => det / (tr + 1e-6),
                Response::DetMinusKTrace { k } => det - k * tr * tr,
            };
            flags[i] = (det >= p.min_isotropy * tr * tr) as u8;
        }
        (resp, flags)
    }

    #[test]
    fn streaming_response_equals_the_whole_image_passes_on_every_path() {
        let big = crate::perception::image::bench_frame();
        let small = crate::perception::corners::synthetic::checkerboard(
            37,
            23,
            6.0,
            (0.3, 0.1),
            40.0,
            210.0,
        );
        let params = [
            HarrisParams::default(),
            HarrisParams {
                sigma_d: 0.0,
                sigma_i: 2.2,
                response: Response::DetMinusKTrace { k: 0.04 },
                ..Default::default()
            },
        ];
        let paths = simd::available_paths();
        let odd = crate::perception::corners::synthetic::checkerboard(
            131,
            40,
            7.0,
            (0.6, 0.2),
            30.0,
            200.0,
        );
        let tiny: Vec<ImageF32> = [(3, 3), (4, 17), (17, 4), (16, 5), (33, 3)]
            .iter()
            .map(|&(w, h)| {
                crate::perception::corners::synthetic::checkerboard(
                    w,
                    h,
                    2.0,
                    (0.5, 0.5),
                    10.0,
                    250.0,
                )
            })
            .collect();
        for img in [&big, &small, &odd].into_iter().chain(&tiny) {
            for p in &params {
                let (want, want_flags) = reference(img, p);
                let want_max = want.iter().copied().fold(f32::MIN, f32::max);
                for &path in &paths {
                    let mut hd = Harris::new(p.clone());
                    hd.compute_response_on(img, path);
                    let got = &hd.response.data;
                    let diff = (0..want.len())
                        .filter(|&i| got[i].to_bits() != want[i].to_bits())
                        .count();
                    assert_eq!(
                        diff, 0,
                        "{path:?} on {}x{}: {diff} responses differ",
                        img.width, img.height
                    );
                    assert!(hd.edge_ok == want_flags, "{path:?}: edge flags differ");
                    assert_eq!(hd.max_response, want_max, "{path:?}: maximum");
                    // The whole detector on it (the tiny images included) must not fail.
                    let _ = hd.detect(img);
                }
            }
        }
    }

    /// The synthetic checkerboard of dark 40 and light 210 whose X-junctions lie at
    /// ox + i * cell - 0.5 (pixel centres at integers).
    fn checkerboard(w: usize, h: usize, cell: f32, ox: f32, oy: f32) -> ImageF32 {
        crate::perception::corners::synthetic::checkerboard(
            w,
            h,
            cell,
            (ox - 0.5, oy - 0.5),
            40.0,
            210.0,
        )
    }

    #[test]
    fn checkerboard_junctions_within_half_a_pixel() {
        let (ox, oy) = (0.3, -0.2);
        let img = checkerboard(120, 100, 16.0, ox, oy);
        let mut h = Harris::new(HarrisParams::default());
        let found = h.detect(&img);
        let mut matched = 0;
        for i in 1..7 {
            for j in 1..6 {
                let (tx, ty) = (ox + i as f32 * 16.0 - 0.5, oy + j as f32 * 16.0 - 0.5);
                let best = found
                    .iter()
                    .map(|c| (c.x - tx).hypot(c.y - ty))
                    .fold(f32::MAX, f32::min);
                assert!(
                    best < 0.5,
                    "junction ({tx}, {ty}): nearest detection {best:.3} px away"
                );
                matched += 1;
            }
        }
        // Nothing but junctions: every detection is near one.
        for c in &found {
            let near = |v: f32, o: f32| {
                ((v - o + 0.5) / 16.0 - ((v - o + 0.5) / 16.0).round()).abs() * 16.0
            };
            assert!(
                near(c.x, ox) < 1.0 && near(c.y, oy) < 1.0,
                "spurious corner {c:?}"
            );
        }
        assert!(matched == 30);
    }

    #[test]
    fn nothing_on_straight_edges_or_ramps() {
        let (w, h) = (80, 60);
        let mut edge = ImageF32::new(w, h);
        let mut ramp = ImageF32::new(w, h);
        for y in 0..h {
            for x in 0..w {
                // A straight edge at 30 degrees, anti-aliased by a smooth step.
                let d = (x as f32 - 40.0) * 0.5 - (y as f32 - 30.0) * 0.866;
                edge.data[y * w + x] = 50.0 + 150.0 / (1.0 + (-2.0 * d).exp());
                ramp.data[y * w + x] = 20.0 + 2.0 * x as f32 + 1.0 * y as f32;
            }
        }
        let mut hd = Harris::new(HarrisParams::default());
        assert!(
            hd.detect(&edge).is_empty(),
            "corners on a straight edge: {:?}",
            hd.detect(&edge)
        );
        assert!(hd.detect(&ramp).is_empty(), "corners on a ramp");
    }

    #[test]
    fn the_cap_keeps_the_spread() {
        let img = checkerboard(160, 120, 8.0, 0.0, 0.0);
        let mut h = Harris::new(HarrisParams {
            max_corners: 48,
            ..Default::default()
        });
        let found = h.detect(&img);
        assert_eq!(found.len(), 48);
        // Every bucket of the 8 x 6 grid got one.
        let mut seen = [false; 48];
        for c in &found {
            let i = ((c.x as usize * 8) / 160).min(7);
            let j = ((c.y as usize * 6) / 120).min(5);
            seen[j * 8 + i] = true;
        }
        assert!(seen.iter().all(|s| *s));
    }
}
