//! SUSAN corners (Smith 1992; Smith & Brady 1997): no derivatives. Round each pixel (the
//! nucleus) a circular mask of 37 pixels; each mask pixel is similar to the nucleus by
//! c = exp(−((I − I₀)/t)⁶), read from a lookup table; the USAN ("univalue segment assimilating
//! nucleus") area is n = Σ c. A corner is where n is below the geometric threshold g = n_max/2 —
//! the nucleus sees less than half the mask like itself — with response R = g − n, after two tests
//! against false positives at edges between regions of different brightness (Smith & Brady §5.3):
//! the USAN's centroid must lie far enough from the nucleus, and every mask pixel on the line from
//! the nucleus towards the centroid must belong to the USAN. Then non-maximum suppression over
//! 5 x 5, a quadratic subpixel fit of R, and the gradient-line refinement every detector shares.
//!
//! The work is the USAN area of every pixel: 37 table reads each. It runs on 8-bit intensities
//! (the image rounded) with c stored as 0..255, so a table of |I − I₀| is at most 256 entries and
//! only the first few dozen are not zero; the reads are byte shuffles of 32 pixels at once with
//! AVX2, 64 with AVX-512 (F and BW), one kernel over both widths. Every path adds the same
//! integers, so they agree bit for bit.

use super::{Corner, CornerDetector, finish, peak_corner};
use crate::perception::image::{ImageF32, to_u8};
use crate::perception::simd;

/// The 37-pixel mask: for each row offset −3..=3, the column half-width.
const MASK: [(isize, isize); 7] = [(-3, 1), (-2, 2), (-1, 3), (0, 3), (1, 3), (2, 2), (3, 1)];
const MASK_PIXELS: u32 = 37;
/// The mask's second moment along any axis, Σ dx² / 37 (pixels²).
const MASK_MOMENT: f32 = 108.0 / 37.0;

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the [`Susan`] detector (Smith & Brady's SUSAN with the 37-pixel circular mask).
pub struct SusanParams {
    /// Brightness threshold t, gray levels (Smith's default for 8-bit images is 20; at about
    /// t the similarity falls from 1 to 0).
    pub t: f32,
    /// The geometric threshold g as a fraction of n_max (the whole mask): Smith's 1/2.
    pub g_fraction: f32,
    /// The USAN centroid must lie this far from the nucleus, pixels (Smith's 1/√2).
    pub min_centroid_distance: f32,
    /// The USAN's second moment across the direction to its centroid must be below this
    /// fraction of the whole mask's: a half disc (the USAN beside a straight edge) has 1, a wedge
    /// of opening α has 1 − sin α / α (0.36 at 90°, 0.70 at 135°). Our addition to Smith's two
    /// tests: beside an edge of contrast well above t the partly covered pixels are unlike the
    /// nucleus, so its USAN falls below half the mask (measured down to 0.32 n_max beside a
    /// synthetic edge at 0.3 rad, as low as a right-angled corner's). On the `matte` sequence of
    /// examples/corner_suite.rs it lifts precision from 52% to 57% at the same recall, and from
    /// 12% to 28% at twice the robot's noise.
    pub max_spread: f32,
    /// Most corners kept per frame, spread over the buckets.
    pub max_corners: usize,
    /// Buckets across and down for the spread of the kept corners.
    pub buckets: (usize, usize),
    /// The gradient-line refinement after the quadratic fit.
    pub refine: bool,
}

impl Default for SusanParams {
    fn default() -> Self {
        SusanParams {
            t: 20.0,
            g_fraction: 0.5,
            min_centroid_distance: std::f32::consts::FRAC_1_SQRT_2,
            max_spread: 0.9,
            max_corners: 500,
            buckets: (8, 6),
            refine: true,
        }
    }
}

/// The USAN's moments of one nucleus: n = Σ c, Σ c dx, Σ c dy, Σ c dx², Σ c dy², Σ c dx dy over
/// the mask (c in 0..=255). Every one fits an i16 (Σ c dx² ≤ 255 · 108).
const N: usize = 0;
const SX: usize = 1;
const SY: usize = 2;
const SXX: usize = 3;
const SYY: usize = 4;
const SXY: usize = 5;

/// A SUSAN detector with its lookup table and working buffers.
pub struct Susan {
    /// The detector's settings.
    pub params: SusanParams,
    /// c(|I − I₀|) · 255, rounded; zero from `lut_len` on.
    lut: [u8; 256],
    lut_len: usize,
    gray: Vec<u8>,
    /// The six USAN moments per pixel (`N`, `SX`, ...), one plane each.
    moments: [Vec<i16>; 6],
    response: ImageF32,
    /// The pixels the last detection marked (x, y), whose responses are not zero.
    marked: Vec<(usize, usize)>,
    /// One row's flags of the pixels that pass the area and centroid tests.
    flags: Vec<u8>,
    /// The lanes the moments and the tests run on (every path marks the same pixels).
    pub path: simd::Path,
}

impl Susan {
    /// A detector with its brightness lookup table built from `params.t`.
    pub fn new(params: SusanParams) -> Susan {
        let t = params.t.max(1e-3);
        let mut lut = [0u8; 256];
        let mut lut_len = 1;
        for (d, v) in lut.iter_mut().enumerate() {
            *v = (255.0 * (-(d as f32 / t).powi(6)).exp()).round() as u8;
            if *v > 0 {
                lut_len = d + 1;
            }
        }
        Susan {
            params,
            lut,
            lut_len: lut_len.min(255),
            gray: Vec::new(),
            moments: Default::default(),
            response: ImageF32::new(1, 1),
            marked: Vec::new(),
            flags: Vec::new(),
            path: simd::best_path(),
        }
    }

    /// The response R = g − n of the last detection where both tests pass, else 0 (n in units
    /// of mask pixels).
    pub fn response(&self) -> &ImageF32 {
        &self.response
    }

    #[inline]
    fn similarity(&self, p: u8, i0: u8) -> u8 {
        self.lut[(p.abs_diff(i0) as usize).min(self.lut_len)]
    }

    /// The geometric threshold g (· 255).
    fn g(&self) -> u16 {
        (self.params.g_fraction * (MASK_PIXELS * 255) as f32) as u16
    }

    /// The USAN moments of the pixels at least 3 from the border: the area `N` of every one;
    /// the other five at least where the area is below g (the only places the tests read
    /// them; on the AVX2 path, the blocks of 32 nuclei that hold such a pixel, zero elsewhere).
    fn compute_moments(&mut self, w: usize, h: usize) {
        let below = self.g() as i16;
        // Every pixel off the border is written below; the border stays zero.
        for m in &mut self.moments {
            if m.len() != w * h {
                m.clear();
                m.resize(w * h, 0);
            }
        }
        #[cfg(target_arch = "x86_64")]
        {
            // AVX-512 needs its byte instructions (BW) too, and a row of 64 nuclei and the mask.
            let wide = self.path == simd::Path::Avx512
                && w >= 70
                && std::arch::is_x86_feature_detected!("avx512bw");
            let avx2 = w >= 38 && matches!(self.path, simd::Path::Avx2 | simd::Path::Avx512);
            if wide || avx2 {
                // A table of exactly 32 entries takes three slices: the two-slice way reads
                // entry 31 for every d past it, which must be 0.
                let k = self.lut_len.div_ceil(16) + (self.lut_len == 32) as usize;
                // SAFETY: the CPU has AVX-512 F and BW where `wide` (BW checked just above; the
                // path is only chosen after the CPU was checked for F), else AVX2 (the path is
                // only chosen after the CPU was checked for it); every block with its mask lies
                // inside a row (w >= 70 or 38).
                unsafe {
                    match k {
                        0 | 1 => self.moments_rows::<1>(wide, w, h, below),
                        2 => self.moments_rows::<2>(wide, w, h, below),
                        3 => self.moments_rows::<3>(wide, w, h, below),
                        4 => self.moments_rows::<4>(wide, w, h, below),
                        _ => self.moments_rows::<16>(wide, w, h, below),
                    }
                }
                return;
            }
        }
        for y in 3..h - 3 {
            for x in 3..w - 3 {
                let m = self.moments_at(w, x, y);
                for (plane, v) in self.moments.iter_mut().zip(m) {
                    plane[y * w + x] = v as i16;
                }
            }
        }
    }

    /// The moments of the nucleus at (x, y), the scalar way.
    fn moments_at(&self, w: usize, x: usize, y: usize) -> [i32; 6] {
        let g = &self.gray;
        let i0 = g[y * w + x];
        let mut m = [0i32; 6];
        for &(dy, hw) in &MASK {
            let start = (y as isize + dy) as usize * w + x - hw as usize;
            let dy = dy as i32;
            let (mut r, mut sx, mut sxx) = (0i32, 0i32, 0i32);
            for (p, dx) in g[start..start + (2 * hw + 1) as usize]
                .iter()
                .zip(-hw as i32..)
            {
                let c = self.similarity(*p, i0) as i32;
                r += c;
                sx += c * dx;
                sxx += c * dx * dx;
            }
            m[N] += r;
            m[SX] += sx;
            m[SY] += r * dy;
            m[SXX] += sxx;
            m[SYY] += r * dy * dy;
            m[SXY] += sx * dy;
        }
        m
    }

    /// One row of USAN moments, `V::N` nuclei at a time (32 with AVX2, 64 with AVX-512): |I −
    /// I₀| in bytes, capped at the table's length, looked up by `pshufb` in K 16-entry slices of
    /// the table; then widened to i16 and summed per mask row (Σ c, Σ c dx, Σ c dx²), the row
    /// sums weighted by dy and dy². The area first; the other five moments only for a block with
    /// an area below `below` (g), zero for the others (about two blocks in three on the bench
    /// frame). Integer lanes only, so every width adds the same integers.
    ///
    /// # Safety
    /// The CPU has the instructions `V` is made of (the caller compiled for them after checking
    /// the CPU); rows y-3..=y+3 exist and w >= V::N + 6.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn moments_row<V: bytes::Bytes, const K: usize>(
        &mut self,
        w: usize,
        y: usize,
        below: i16,
    ) {
        let mut tables = [V::zero(); K];
        for (k, t) in tables.iter_mut().enumerate() {
            let mut b = [0u8; 16];
            for (i, v) in b.iter_mut().enumerate() {
                *v = self.lut[(16 * k + i).min(255)];
            }
            *t = V::table(&b);
        }
        let g = self.gray.as_ptr();
        let zero = V::zero();
        let (x0, x1) = (3, w - 3);
        // What each block's mask rows keep for the second pass (made once: a block writes
        // every entry it reads).
        let mut keep = [[[zero; 2]; 4]; 7];
        let mut rs = [[zero; 2]; 7];
        let mut x = x0;
        while x < x1 {
            // The last block is moved back to end at x1 (it repeats a few nuclei, same values).
            let xs = if x + V::N > x1 { x1 - V::N } else { x };
            // SAFETY: the load reads the V::N nucleus bytes `y * w + xs .. y * w + xs + V::N` of
            // row y, inside the image since xs + V::N <= x1 = w - 3.
            let i0 = unsafe { V::load(g.add(y * w + xs)) };
            let mut acc = [[zero; 2]; 6];
            for (j, &(dy, hw)) in MASK.iter().enumerate() {
                // SAFETY: the row's block and its mask lie inside the image.
                let p = unsafe { g.add((y as isize + dy) as usize * w + xs) };
                // SAFETY: `p` is the block's first nucleus in row y + dy (|dy| <= 3, so inside
                // the image), and `mask_row` reads `p - hw .. p + V::N + hw` with hw <= 3 <= xs
                // and xs + V::N + 3 <= w, inside that row.
                rs[j] = unsafe {
                    match hw {
                        1 => mask_row::<V, 1, K>(p, i0, &tables, &mut keep[j]),
                        2 => mask_row::<V, 2, K>(p, i0, &tables, &mut keep[j]),
                        _ => mask_row::<V, 3, K>(p, i0, &tables, &mut keep[j]),
                    }
                };
                for i in 0..2 {
                    acc[N][i] = acc[N][i].add16(rs[j][i]);
                }
            }
            // The other five moments only where a nucleus of the block is below g: the tests
            // read them nowhere else.
            if V::any_below(acc[N], below) {
                for (j, &(dy, hw)) in MASK.iter().enumerate() {
                    let [sx, sxx] = match hw {
                        1 => mask_row_x::<V, 1>(&keep[j]),
                        2 => mask_row_x::<V, 2>(&keep[j]),
                        _ => mask_row_x::<V, 3>(&keep[j]),
                    };
                    let r = rs[j];
                    let (fy, fyy) = (V::splat16(dy as i16), V::splat16((dy * dy) as i16));
                    for i in 0..2 {
                        acc[SX][i] = acc[SX][i].add16(sx[i]);
                        acc[SXX][i] = acc[SXX][i].add16(sxx[i]);
                        if dy != 0 {
                            acc[SY][i] = acc[SY][i].add16(r[i].mullo16(fy));
                            acc[SYY][i] = acc[SYY][i].add16(r[i].mullo16(fyy));
                            acc[SXY][i] = acc[SXY][i].add16(sx[i].mullo16(fy));
                        }
                    }
                }
            }
            for (plane, pair) in self.moments.iter_mut().zip(acc) {
                // SAFETY: each plane holds w * h values (resized in `compute_moments`) and
                // y * w + xs + V::N <= y * w + w - 3, so the V::N values written from the
                // offset stay inside the plane.
                unsafe { V::store_widened(pair, plane.as_mut_ptr().add(y * w + xs)) };
            }
            x = xs + V::N;
        }
    }

    /// Every row's moments (rows 3..h-3), on AVX-512 where `wide`, else on AVX2.
    ///
    /// # Safety
    /// The CPU has AVX-512 F and BW where `wide`, AVX2 otherwise; w >= 70 where `wide`, 38
    /// otherwise.
    #[cfg(target_arch = "x86_64")]
    unsafe fn moments_rows<const K: usize>(&mut self, wide: bool, w: usize, h: usize, below: i16) {
        for y in 3..h - 3 {
            // SAFETY: the caller's guarantees; rows y-3..=y+3 exist.
            unsafe {
                if wide {
                    self.moments_row_avx512::<K>(w, y, below)
                } else {
                    self.moments_row_avx2::<K>(w, y, below)
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    /// [`Susan::moments_row`] on AVX2.
    ///
    /// # Safety
    /// The CPU has AVX2; as [`Susan::moments_row`].
    unsafe fn moments_row_avx2<const K: usize>(&mut self, w: usize, y: usize, below: i16) {
        // SAFETY: this function is compiled for AVX2, which its caller checked.
        unsafe { self.moments_row::<bytes::Avx2, K>(w, y, below) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw")]
    /// [`Susan::moments_row`] on AVX-512 (F and BW).
    ///
    /// # Safety
    /// The CPU has AVX-512 F and BW; as [`Susan::moments_row`].
    unsafe fn moments_row_avx512<const K: usize>(&mut self, w: usize, y: usize, below: i16) {
        // SAFETY: this function is compiled for AVX-512 F and BW, which its caller checked.
        unsafe { self.moments_row::<bytes::Avx512, K>(w, y, below) }
    }

    /// The tests against false positives at pixel (x, y), whose USAN area `n` (· 255) is
    /// below g: [`centroid_tests`] on its moments, then [`Susan::contiguous`]. The pixel-by-pixel
    /// reference the tests hold [`Susan::flag_row`] to.
    #[cfg(test)]
    fn passes_tests(&self, w: usize, x: usize, y: usize) -> bool {
        let i = y * w + x;
        let m = |k: usize| self.moments[k][i];
        centroid_tests(
            [m(N), m(SX), m(SY), m(SXX), m(SYY), m(SXY)],
            self.params.min_centroid_distance,
            self.params.max_spread * MASK_MOMENT,
        ) && self.contiguous(w, x, y)
    }

    /// Smith's second test at pixel (x, y): the USAN contiguous from the nucleus to the mask's
    /// edge towards the centroid, one step of the major axis at a time.
    fn contiguous(&self, w: usize, x: usize, y: usize) -> bool {
        let i = y * w + x;
        let m = |k: usize| self.moments[k][i] as f32;
        let n = m(N);
        let (cx, cy) = (m(SX) / n, m(SY) / n);
        let i0 = self.gray[i];
        let major = cx.abs().max(cy.abs());
        let (ux, uy) = (cx / major, cy / major);
        for k in 1..=3 {
            let (u, v) = (
                (k as f32 * ux).round() as isize,
                (k as f32 * uy).round() as isize,
            );
            if u.abs() > MASK[(v + 3) as usize].1 {
                break;
            }
            let p = self.gray[(y as isize + v) as usize * w + (x as isize + u) as usize];
            if self.similarity(p, i0) < 128 {
                return false;
            }
        }
        true
    }

    /// Flags in `out` (1) the pixels of row `y` from column `x0` on (one a flag) whose area is
    /// below `g` and that pass [`centroid_tests`]; on the CPU's widest lanes, the same bits.
    fn flag_row(&self, w: usize, y: usize, x0: usize, g: i16, out: &mut [u8]) {
        let at = y * w + x0;
        let n = out.len();
        let rows: [&[i16]; 6] = std::array::from_fn(|k| &self.moments[k][at..at + n]);
        let (d, s) = (
            self.params.min_centroid_distance,
            self.params.max_spread * MASK_MOMENT,
        );
        match self.path {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a path is only chosen after the CPU was checked for it.
            simd::Path::Avx512 => unsafe { flag_row_avx512(&rows, g, d, s, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            simd::Path::Avx2 => unsafe { flag_row_avx2(&rows, g, d, s, out) },
            _ => flag_row_impl(&rows, g, d, s, out),
        }
    }
}

/// One mask row of similarities for the block at `p` (its first nucleus in that row), its
/// half-width `HW` a constant so the loop over dx unrolls and the products by dx, dx² become
/// constants. Returns the row's Σ c, and keeps for the other moments the similarities widened
/// to i16 at dx = 0 (`keep[0]`) and interleaved in byte pairs at dx = ±d (`keep[d]`).
///
/// # Safety
/// The CPU has `V`'s instructions; `p - HW .. p + V::N + HW` is readable.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn mask_row<V: bytes::Bytes, const HW: isize, const K: usize>(
    p: *const u8,
    i0: V,
    tables: &[V; K],
    keep: &mut [[V; 2]; 4],
) -> [V; 2] {
    // The similarities c of the nuclei to their pixel at dx.
    let sim = |dx: isize| {
        // SAFETY: |dx| <= HW, inside what the caller guarantees readable.
        let d = unsafe { V::load(p.offset(dx)) }.absdiff(i0);
        if K == 2 {
            // Two slices (t = 20 has 28 entries): d capped at 31, whose entry is 0 (the
            // dispatch sends a 32-entry table to K = 3), picks its entry from both slices by
            // its low nibble; bit 4 chooses between them. One operation fewer than the general
            // way.
            let m = d.min_u8(V::splat8(31));
            return V::select_bit4(m, tables[0].shuffle(m), tables[1].shuffle(m));
        }
        // Slice k serves d in 16k..16k+16: d - 16k + 0x70 (saturating) keeps the low nibble
        // there and sets bit 7 (pshufb's zero) everywhere else, also where the subtraction
        // wrapped; every d past the last slice has c = 0.
        let bias = V::splat8(0x70);
        let mut c = tables[0].shuffle(d.adds_u8(bias));
        // A plain index loop: iterator adapters are not inlined into the SIMD copies.
        #[allow(clippy::needless_range_loop)]
        for k in 1..K {
            let j = d.sub8(V::splat8((16 * k) as u8 as i8)).adds_u8(bias);
            c = c.or(tables[k].shuffle(j));
        }
        c
    };
    // dx = 0 adds to Σ c only.
    let c0 = sim(0);
    keep[0] = [c0.unpack_lo8(V::zero()), c0.unpack_hi8(V::zero())];
    let mut r = keep[0];
    // dx = ±d together: their bytes interleaved, so that each moment is one multiply-add of
    // byte pairs (c₋ w₋ + c₊ w₊ in i16); Σ c has the weights (1, 1).
    let mut d = 1;
    while d <= HW {
        let (cm, cp) = (sim(-d), sim(d));
        let pairs = [cm.unpack_lo8(cp), cm.unpack_hi8(cp)];
        for (i, &pr) in pairs.iter().enumerate() {
            r[i] = r[i].add16(pr.maddubs(V::splat16(0x0101)));
        }
        keep[d as usize] = pairs;
        d += 1;
    }
    r
}

/// Σ c dx and Σ c dx² of a mask row from what [`mask_row`] kept: the weights (−d, d) and
/// (d², d²) on the byte pairs.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mask_row_x<V: bytes::Bytes, const HW: isize>(keep: &[[V; 2]; 4]) -> [[V; 2]; 2] {
    let mut out = [[V::zero(); 2]; 2];
    let mut d = 1;
    while d <= HW {
        let wts = [
            V::splat16(((d as i16) << 8) | ((-d) as i16 & 0xff)),
            V::splat16((((d * d) as i16) << 8) | (d * d) as i16),
        ];
        for (i, &pr) in keep[d as usize].iter().enumerate() {
            for (m, &wt) in wts.iter().enumerate() {
                out[m][i] = out[m][i].add16(pr.maddubs(wt));
            }
        }
        d += 1;
    }
    out
}

/// The byte and i16 lanes the USAN moments are made of, at two widths. Every method is
/// `#[inline(always)]` and only ever called inside a function compiled for its instructions
/// (`Susan::moments_row_avx2`, `Susan::moments_row_avx512`), which its caller entered after
/// checking the CPU.
#[cfg(target_arch = "x86_64")]
mod bytes {
    use std::arch::x86_64::*;

    /// `N` bytes (or `N / 2` i16) of lanes. Unpacking, `pshufb` and the multiply-adds work
    /// within 128-bit lanes, as the instructions do.
    pub(super) trait Bytes: Copy {
        const N: usize;
        /// # Safety
        /// `p..p + N` is readable.
        unsafe fn load(p: *const u8) -> Self;
        fn zero() -> Self;
        fn splat8(v: i8) -> Self;
        fn splat16(v: i16) -> Self;
        /// The 16-byte table in every 128-bit lane.
        fn table(b: &[u8; 16]) -> Self;
        /// |self − o| of bytes.
        fn absdiff(self, o: Self) -> Self;
        fn min_u8(self, o: Self) -> Self;
        fn adds_u8(self, o: Self) -> Self;
        fn sub8(self, o: Self) -> Self;
        fn or(self, o: Self) -> Self;
        /// `pshufb`: self's byte at each index's low nibble within its 128-bit lane, 0 where
        /// the index has bit 7 set.
        fn shuffle(self, idx: Self) -> Self;
        /// `hi` where bit 4 of `m`'s byte is set, else `lo`.
        fn select_bit4(m: Self, lo: Self, hi: Self) -> Self;
        fn unpack_lo8(self, o: Self) -> Self;
        fn unpack_hi8(self, o: Self) -> Self;
        /// Unsigned bytes of self times signed bytes of w, pairs added into i16.
        fn maddubs(self, w: Self) -> Self;
        fn add16(self, o: Self) -> Self;
        fn mullo16(self, o: Self) -> Self;
        /// Is any i16 lane of the pair below `g`?
        fn any_below(pair: [Self; 2], g: i16) -> bool;
        /// Store the i16 pair of `unpack_lo8` / `unpack_hi8` results at `out` in nucleus order.
        ///
        /// # Safety
        /// `out..out + N` (i16) is writable.
        unsafe fn store_widened(pair: [Self; 2], out: *mut i16);
    }

    /// 32 bytes: AVX2.
    #[derive(Clone, Copy)]
    pub(super) struct Avx2(__m256i);

    // SAFETY (every unsafe block below): an `Avx2` is only made inside
    // `Susan::moments_row_avx2`, compiled for AVX2 and entered after the CPU was checked for it,
    // into which these `#[inline(always)]` methods are inlined; loads and stores are unaligned
    // and their ranges are the callers' to guarantee.
    impl Bytes for Avx2 {
        const N: usize = 32;
        #[inline(always)]
        unsafe fn load(p: *const u8) -> Avx2 {
            // SAFETY: see the impl; the caller guarantees p..p + 32 readable.
            unsafe { Avx2(_mm256_loadu_si256(p as *const _)) }
        }
        #[inline(always)]
        fn zero() -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_setzero_si256()) }
        }
        #[inline(always)]
        fn splat8(v: i8) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_set1_epi8(v)) }
        }
        #[inline(always)]
        fn splat16(v: i16) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_set1_epi16(v)) }
        }
        #[inline(always)]
        fn table(b: &[u8; 16]) -> Avx2 {
            // SAFETY: see the impl; b is 16 bytes.
            unsafe {
                Avx2(_mm256_broadcastsi128_si256(_mm_loadu_si128(
                    b.as_ptr() as *const _
                )))
            }
        }
        #[inline(always)]
        fn absdiff(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe {
                Avx2(_mm256_or_si256(
                    _mm256_subs_epu8(self.0, o.0),
                    _mm256_subs_epu8(o.0, self.0),
                ))
            }
        }
        #[inline(always)]
        fn min_u8(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_min_epu8(self.0, o.0)) }
        }
        #[inline(always)]
        fn adds_u8(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_adds_epu8(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub8(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_sub_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn or(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_or_si256(self.0, o.0)) }
        }
        #[inline(always)]
        fn shuffle(self, idx: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_shuffle_epi8(self.0, idx.0)) }
        }
        #[inline(always)]
        fn select_bit4(m: Avx2, lo: Avx2, hi: Avx2) -> Avx2 {
            // SAFETY: see the impl. Bit 4 shifted to bit 7 of its byte chooses.
            unsafe { Avx2(_mm256_blendv_epi8(lo.0, hi.0, _mm256_slli_epi16::<3>(m.0))) }
        }
        #[inline(always)]
        fn unpack_lo8(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_unpacklo_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn unpack_hi8(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_unpackhi_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn maddubs(self, w: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_maddubs_epi16(self.0, w.0)) }
        }
        #[inline(always)]
        fn add16(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_add_epi16(self.0, o.0)) }
        }
        #[inline(always)]
        fn mullo16(self, o: Avx2) -> Avx2 {
            // SAFETY: see the impl.
            unsafe { Avx2(_mm256_mullo_epi16(self.0, o.0)) }
        }
        #[inline(always)]
        fn any_below(pair: [Avx2; 2], g: i16) -> bool {
            // SAFETY: see the impl.
            unsafe {
                let gv = _mm256_set1_epi16(g);
                let lt = _mm256_or_si256(
                    _mm256_cmpgt_epi16(gv, pair[0].0),
                    _mm256_cmpgt_epi16(gv, pair[1].0),
                );
                _mm256_testz_si256(lt, lt) == 0
            }
        }
        #[inline(always)]
        unsafe fn store_widened(pair: [Avx2; 2], out: *mut i16) {
            // SAFETY: see the impl; the caller guarantees out..out + 32 writable. The unpacks
            // worked within 128-bit lanes: lane 0 of each holds nuclei 0-7 and 8-15, lane 1
            // 16-23 and 24-31.
            unsafe {
                let (lo, hi) = (pair[0].0, pair[1].0);
                _mm256_storeu_si256(out as *mut _, _mm256_permute2x128_si256(lo, hi, 0x20));
                _mm256_storeu_si256(
                    out.add(16) as *mut _,
                    _mm256_permute2x128_si256(lo, hi, 0x31),
                );
            }
        }
    }

    /// 64 bytes: AVX-512 F and BW.
    #[derive(Clone, Copy)]
    pub(super) struct Avx512(__m512i);

    // SAFETY (every unsafe block below): an `Avx512` is only made inside
    // `Susan::moments_row_avx512`, compiled for AVX-512 F and BW and entered after the CPU was
    // checked for both, into which these `#[inline(always)]` methods are inlined; loads and
    // stores are unaligned and their ranges are the callers' to guarantee.
    impl Bytes for Avx512 {
        const N: usize = 64;
        #[inline(always)]
        unsafe fn load(p: *const u8) -> Avx512 {
            // SAFETY: see the impl; the caller guarantees p..p + 64 readable.
            unsafe { Avx512(_mm512_loadu_si512(p as *const _)) }
        }
        #[inline(always)]
        fn zero() -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_setzero_si512()) }
        }
        #[inline(always)]
        fn splat8(v: i8) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_set1_epi8(v)) }
        }
        #[inline(always)]
        fn splat16(v: i16) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_set1_epi16(v)) }
        }
        #[inline(always)]
        fn table(b: &[u8; 16]) -> Avx512 {
            // SAFETY: see the impl; b is 16 bytes.
            unsafe {
                Avx512(_mm512_broadcast_i32x4(_mm_loadu_si128(
                    b.as_ptr() as *const _
                )))
            }
        }
        #[inline(always)]
        fn absdiff(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe {
                Avx512(_mm512_or_si512(
                    _mm512_subs_epu8(self.0, o.0),
                    _mm512_subs_epu8(o.0, self.0),
                ))
            }
        }
        #[inline(always)]
        fn min_u8(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_min_epu8(self.0, o.0)) }
        }
        #[inline(always)]
        fn adds_u8(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_adds_epu8(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub8(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_sub_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn or(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_or_si512(self.0, o.0)) }
        }
        #[inline(always)]
        fn shuffle(self, idx: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_shuffle_epi8(self.0, idx.0)) }
        }
        #[inline(always)]
        fn select_bit4(m: Avx512, lo: Avx512, hi: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe {
                let k = _mm512_test_epi8_mask(m.0, _mm512_set1_epi8(0x10));
                Avx512(_mm512_mask_blend_epi8(k, lo.0, hi.0))
            }
        }
        #[inline(always)]
        fn unpack_lo8(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_unpacklo_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn unpack_hi8(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_unpackhi_epi8(self.0, o.0)) }
        }
        #[inline(always)]
        fn maddubs(self, w: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_maddubs_epi16(self.0, w.0)) }
        }
        #[inline(always)]
        fn add16(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_add_epi16(self.0, o.0)) }
        }
        #[inline(always)]
        fn mullo16(self, o: Avx512) -> Avx512 {
            // SAFETY: see the impl.
            unsafe { Avx512(_mm512_mullo_epi16(self.0, o.0)) }
        }
        #[inline(always)]
        fn any_below(pair: [Avx512; 2], g: i16) -> bool {
            // SAFETY: see the impl.
            unsafe {
                let gv = _mm512_set1_epi16(g);
                (_mm512_cmpgt_epi16_mask(gv, pair[0].0) | _mm512_cmpgt_epi16_mask(gv, pair[1].0))
                    != 0
            }
        }
        #[inline(always)]
        unsafe fn store_widened(pair: [Avx512; 2], out: *mut i16) {
            // SAFETY: see the impl; the caller guarantees out..out + 64 writable. The unpacks
            // worked within 128-bit lanes: lane k of the low half holds nuclei 16k..16k+8, of
            // the high half 16k+8..16k+16; the 64-bit words of both, interleaved lane by lane.
            unsafe {
                let (lo, hi) = (pair[0].0, pair[1].0);
                let first = _mm512_set_epi64(11, 10, 3, 2, 9, 8, 1, 0);
                let second = _mm512_set_epi64(15, 14, 7, 6, 13, 12, 5, 4);
                _mm512_storeu_si512(out as *mut _, _mm512_permutex2var_epi64(lo, first, hi));
                _mm512_storeu_si512(
                    out.add(32) as *mut _,
                    _mm512_permutex2var_epi64(lo, second, hi),
                );
            }
        }
    }
}

/// Smith's first test and our spread test on a nucleus's moments `m` (`N`, `SX`, ...): the
/// USAN's centroid at least `min_distance` from the nucleus, and its second moment across the
/// direction to the centroid at most `max_across` (a half disc, the USAN beside a straight
/// edge, has the whole mask's). Elementwise arithmetic only, so it vectorises with the same bits.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // the early returns' very tests, NaN included
fn centroid_tests(m: [i16; 6], min_distance: f32, max_across: f32) -> bool {
    let f = |k: usize| m[k] as f32;
    let n = f(N);
    let (cx, cy) = (f(SX) / n, f(SY) / n);
    let dist = (cx * cx + cy * cy).sqrt();
    let (vx, vy) = (-cy / dist, cx / dist);
    let across = (vx * vx * f(SXX) + 2.0 * vx * vy * f(SXY) + vy * vy * f(SYY)) / n;
    // As two early returns `dist < min_distance` and `across > max_across` would (NaN passes
    // neither; n >= 255 always, as the nucleus is in its own mask).
    !(dist < min_distance) & !(across > max_across)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn flag_row_avx512(rows: &[&[i16]; 6], g: i16, d: f32, s: f32, out: &mut [u8]) {
    flag_row_impl(rows, g, d, s, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn flag_row_avx2(rows: &[&[i16]; 6], g: i16, d: f32, s: f32, out: &mut [u8]) {
    flag_row_impl(rows, g, d, s, out)
}

#[inline(always)]
fn flag_row_impl(rows: &[&[i16]; 6], g: i16, d: f32, s: f32, out: &mut [u8]) {
    const B: usize = 16;
    let n = out.len();
    let mut x = 0;
    // Most pixels are far above g: a block of B whose smallest area is not below is skipped.
    while x < n {
        let e = (x + B).min(n);
        // Written out: `array::from_fn`'s closure is not inlined into the AVX2 copy.
        let r = [
            &rows[0][x..e],
            &rows[1][x..e],
            &rows[2][x..e],
            &rows[3][x..e],
            &rows[4][x..e],
            &rows[5][x..e],
        ];
        let o = &mut out[x..e];
        if r[N].iter().fold(i16::MAX, |m, &v| m.min(v)) >= g {
            o.fill(0);
        } else if o.len() == B {
            // A whole block: B lanes, unrolled onto the vectors.
            let whole = |k: usize| -> &[i16; B] { r[k].try_into().expect("a block of B") };
            let r = [whole(0), whole(1), whole(2), whole(3), whole(4), whole(5)];
            let o: &mut [u8; B] = o.try_into().expect("B");
            for i in 0..B {
                let m = [r[0][i], r[1][i], r[2][i], r[3][i], r[4][i], r[5][i]];
                o[i] = ((m[N] < g) & centroid_tests(m, d, s)) as u8;
            }
        } else {
            for i in 0..o.len() {
                let m = [r[0][i], r[1][i], r[2][i], r[3][i], r[4][i], r[5][i]];
                o[i] = ((m[N] < g) & centroid_tests(m, d, s)) as u8;
            }
        }
        x = e;
    }
}

impl CornerDetector for Susan {
    fn name(&self) -> &'static str {
        "susan"
    }

    fn detect(&mut self, img: &ImageF32) -> Vec<Corner> {
        let (w, h) = (img.width, img.height);
        if w < 12 || h < 12 {
            return Vec::new();
        }
        to_u8(img, &mut self.gray);
        self.compute_moments(w, h);
        let g = self.g();
        // Only the last detection's marks are cleared, unless the size changed.
        let mut marked = std::mem::take(&mut self.marked);
        if (self.response.width, self.response.height) != (w, h) {
            self.response.reshape(w, h);
            self.response.data.fill(0.0);
        } else {
            for &(x, y) in &marked {
                self.response.data[y * w + x] = 0.0;
            }
        }
        // The pixels that respond, in raster order.
        marked.clear();
        let gi = g as i16;
        let mut flags = std::mem::take(&mut self.flags);
        // Whole words of eight flags; those past the row stay 0.
        flags.clear();
        flags.resize((w - 10).next_multiple_of(8), 0);
        for y in 5..h - 5 {
            self.flag_row(w, y, 5, gi, &mut flags[..w - 10]);
            // Eight flags at a time: most words are all zero.
            for (c, word) in flags.chunks_exact(8).enumerate() {
                let mut bits = u64::from_le_bytes(word.try_into().expect("eight flags"));
                while bits != 0 {
                    let byte = bits.trailing_zeros() / 8;
                    bits &= !(0xff << (8 * byte));
                    let x = 5 + 8 * c + byte as usize;
                    if self.contiguous(w, x, y) {
                        let n = self.moments[N][y * w + x];
                        self.response.data[y * w + x] = (g - n as u16) as f32 / 255.0;
                        marked.push((x, y));
                    }
                }
            }
        }
        self.flags = flags;
        // Maxima over 5 x 5 (strict before, non-strict after: one pixel wins a plateau).
        let r = &self.response;
        let mut cands = Vec::new();
        for &(x, y) in &marked {
            let row = r.row(y);
            {
                let v = row[x];
                let mut is_max = true;
                'n: for dy in -2isize..=2 {
                    let rr = r.row((y as isize + dy) as usize);
                    for dx in -2isize..=2 {
                        let o = rr[(x as isize + dx) as usize];
                        let before = dy < 0 || (dy == 0 && dx < 0);
                        if (dx, dy) != (0, 0) && (o > v || (before && o >= v)) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
                if !is_max {
                    continue;
                }
                cands.push(peak_corner(r.row(y - 1), row, r.row(y + 1), x, y));
            }
        }
        self.marked = marked;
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
    use crate::perception::corners::synthetic;

    #[test]
    fn every_path_marks_the_pixels_the_pixel_by_pixel_tests_mark() {
        let big = crate::perception::image::bench_frame();
        // And an odd size, whose rows end off the vectors' boundaries, cut from the frame.
        let (w, h) = (203, 77);
        let mut odd = ImageF32::new(w, h);
        for y in 0..h {
            odd.row_mut(y)
                .copy_from_slice(&big.row(100 + y)[150..150 + w]);
        }
        for img in [&big, &odd] {
            let (w, h) = (img.width, img.height);
            let mut want = Susan::new(SusanParams::default());
            want.path = simd::Path::Scalar;
            want.detect(img);
            // The pixel-by-pixel scan: every pixel below g, tested one at a time.
            let g = want.g();
            let mut marked = 0;
            for y in 5..h - 5 {
                for x in 5..w - 5 {
                    let n = want.moments[N][y * w + x];
                    let r = if n < g as i16 && want.passes_tests(w, x, y) {
                        marked += 1;
                        (g - n as u16) as f32 / 255.0
                    } else {
                        0.0
                    };
                    assert_eq!(
                        want.response.data[y * w + x].to_bits(),
                        r.to_bits(),
                        "({x}, {y})"
                    );
                }
            }
            assert!(marked > 100, "{marked} pixels pass the tests");
            for path in simd::available_paths() {
                let mut got = Susan::new(SusanParams::default());
                got.path = path;
                // Another picture of the same size first (upside down): its marks must go.
                let mut flipped = img.clone();
                for y in 0..h {
                    flipped.row_mut(y).copy_from_slice(img.row(h - 1 - y));
                }
                assert!(!got.detect(&flipped).is_empty());
                let corners = got.detect(img);
                assert!(got.response.data == want.response.data, "{path:?}, {w}x{h}");
                assert!(!corners.is_empty());
            }
        }
    }

    #[test]
    fn the_table_is_smiths_similarity() {
        let s = Susan::new(SusanParams::default());
        assert_eq!(s.lut[0], 255);
        // exp(-1) at |I - I0| = t.
        assert_eq!(s.lut[20], (255.0 * (-1.0f32).exp()).round() as u8);
        assert!(s.lut.windows(2).all(|w| w[0] >= w[1]));
        assert_eq!(s.lut[s.lut_len], 0);
        assert!(s.lut_len < 32, "t = 20: zero from |d| = {}", s.lut_len);
    }

    /// The AVX2 rows against the scalar sums on a textured image: the same integers.
    #[test]
    fn vector_and_scalar_usan_moments_agree() {
        let img = synthetic::render(97, 41, |x, y| {
            128.0
                + 60.0 * (0.37 * x).sin() * (0.23 * y + 0.1 * x).cos()
                + 30.0 * (1.7 * x * y).sin()
        });
        // Every path this CPU has, up to its best: AVX-512 blocks of 64 nuclei (two across
        // the 91 of a row, the second moved back over the first), AVX2 of 32.
        let paths = [simd::Path::Scalar, simd::Path::Avx2, simd::Path::Avx512]
            .into_iter()
            .filter(|&p| p <= simd::best_path());
        // t = 20 has 28 entries (the two-slice way), t = 23 exactly 32 (three slices).
        for (path, t) in paths.flat_map(|p| [5.0, 20.0, 23.0, 40.0, 60.0, 200.0].map(|t| (p, t))) {
            let mut s = Susan::new(SusanParams {
                t,
                ..Default::default()
            });
            s.path = path;
            if t == 23.0 {
                assert_eq!(s.lut_len, 32);
            }
            s.detect(&img);
            let mut below = 0;
            for y in 3..41 - 3 {
                for x in 3..97 - 3 {
                    let m = s.moments_at(97, x, y);
                    // The area everywhere, the other moments where the area is below g.
                    let planes = if m[N] < s.g() as i32 { 6 } else { 1 };
                    below += (planes == 6) as usize;
                    for (plane, want) in s.moments.iter().zip(m).take(planes) {
                        assert_eq!(
                            plane[y * 97 + x] as i32,
                            want,
                            "{path:?}, t {t} at ({x}, {y})"
                        );
                    }
                }
            }
            // The skipped blocks are tested only where some are not: the low thresholds.
            if t <= 23.0 {
                assert!(below > 20, "t {t}: {below} pixels below g");
            }
        }
    }

    /// A flat region has the whole mask as its USAN; a pixel at the tip of a bright right-angled
    /// wedge on dark about a quarter of it.
    #[test]
    fn usan_areas_of_flat_and_corner() {
        let img = synthetic::l_junction(
            64,
            (32.0, 32.0),
            std::f32::consts::FRAC_PI_2,
            0.785,
            200.0,
            40.0,
        );
        let mut s = Susan::new(SusanParams::default());
        s.detect(&img);
        assert_eq!(s.moments[N][10 * 64 + 50] as i32, 37 * 255);
        let tip = s.moments[N][33 * 64 + 33] as f32 / (37.0 * 255.0);
        assert!((0.2..0.45).contains(&tip), "{tip}");
    }
}
