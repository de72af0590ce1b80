//! Wang–Brady corners (seed §3, Wang & Brady 1991, 1995): a corner is a point on an edge where
//! the second derivative of intensity along the edge tangent t = n⊥ is large compared with the
//! gradient. Like Canny's non-maximum suppression, the intensity is linearly interpolated at
//! points along t (the seed's fig. 1) and the second derivative taken by a finite difference.
//!
//! **The stencil.** The seed prints D²ₜI = (1/r)(−2I_B − I_b + 6I_C + I_f + 2I_F). Its weights
//! sum to 6, so read literally it responds to brightness itself (6 I_C / r on a flat image) and is
//! no derivative; the zero-sum reading with the signs of the forward points restored,
//! −2I_B − I_b + 6I_C − I_f − 2I_F, is a smoothed second difference over the five points: on a
//! quadratic profile it gives −9 r² I''. We use it normalised, D²ₜI = (2I_B + I_b − 6I_C + I_f +
//! 2I_F) / (9 r²), the second derivative in gray levels per pixel², so that ω is a curvature
//! (1/px): D²ₜI = κ |∇I| where κ is the curvature of the isophote. I_b, I_f are where the tangent
//! line crosses the next row (or column) either side of C, I_B, I_F the row after, so the step
//! along the tangent is r = |∇I| / |I_x| when the tangent is within π/4 of the image columns
//! (the seed's example) and |∇I| / |I_y| otherwise.
//!
//! **The tests.** A pixel is marked where (i) |∇I| is above `gradient_threshold`, (ii)
//! |D²ₜI| > ω |∇I| (the magnitude: a bright corner on dark and a dark one on bright differ only in
//! sign), and (iii) it is a 3 x 3 maximum of |D²ₜI|. The later published measure
//! Γ = (D²ₜI)² − s |∇I|² > threshold (Wang & Brady 1995) is the option `Measure::Gamma`, maxima of
//! Γ kept. The subpixel position is a quadratic fit of the score, then the gradient-line
//! refinement all detectors share ([`super::refine_forstner`]).

use super::{Corner, CornerDetector, finish, maxima_3x3};
use crate::perception::image::{Gaussian, ImageF32, gaussian_blur, gradients};
use crate::perception::simd;

#[derive(Debug, Clone, Copy, PartialEq)]
/// The corner test of the [`WangBrady`] detector on the tangential second derivative D²ₜI.
pub enum Measure {
    /// The seed's test, |D²ₜI| > ω |∇I|; maxima of |D²ₜI|. ω is a curvature in 1/px.
    Seed {
        /// ω, the curvature threshold, 1/px.
        omega: f32,
    },
    /// Γ = (D²ₜI)² − s |∇I|² > `threshold` (gray levels² / px⁴); maxima of Γ.
    Gamma {
        /// s, the weight of the edge penalty |∇I|² (1/px²).
        s: f32,
        /// The threshold on Γ, gray levels² / px⁴.
        threshold: f32,
    },
}

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the [`WangBrady`] detector (Wang & Brady's curvature-based corners).
pub struct WangBradyParams {
    /// Gaussian smoothing before differentiation and interpolation, pixels: the detector's scale.
    /// At 1.0 the stair steps of rendered (not anti-aliased) edges are corners to it: 117
    /// corners a frame at 11% precision on the `matte` sequence of examples/corner_suite.rs,
    /// against 20 at 54% at 1.5.
    pub sigma: f32,
    /// |∇I| of the smoothed image must exceed this, gray levels per pixel.
    pub gradient_threshold: f32,
    /// Which corner test and threshold to apply.
    pub measure: Measure,
    /// Most corners kept per frame, spread over the buckets.
    pub max_corners: usize,
    /// Buckets across and down for the spread of the kept corners.
    pub buckets: (usize, usize),
    /// The gradient-line refinement after the quadratic fit.
    pub refine: bool,
}

impl Default for WangBradyParams {
    fn default() -> Self {
        WangBradyParams {
            sigma: 1.5,
            gradient_threshold: 4.0,
            measure: Measure::Seed { omega: 0.25 },
            max_corners: 500,
            buckets: (8, 6),
            refine: true,
        }
    }
}

impl WangBradyParams {
    /// The defaults with the measure Γ = (D²ₜI)² − s |∇I|² in place of the seed's test: s = ω²
    /// of the default ω and no floor, so the same pixels pass as with the seed's test and Γ
    /// decides the maxima. (A floor of 0.25 gray level² / px⁴ already loses the 135° corners of
    /// contrast 40 in `tests/corners.rs`.)
    pub fn gamma() -> WangBradyParams {
        WangBradyParams {
            measure: Measure::Gamma {
                s: 0.0625,
                threshold: 0.0,
            },
            ..Default::default()
        }
    }
}

/// A Wang–Brady detector with its working buffers.
pub struct WangBrady {
    /// The detector's settings.
    pub params: WangBradyParams,
    g: Gaussian,
    tmp: ImageF32,
    smooth: ImageF32,
    gx: ImageF32,
    gy: ImageF32,
    score: ImageF32,
    /// The lanes the score is computed on (every path gives the same bits).
    pub path: simd::Path,
}

impl WangBrady {
    /// A detector with empty working buffers; they grow to the first image's size.
    pub fn new(params: WangBradyParams) -> WangBrady {
        let e = || ImageF32::new(1, 1);
        WangBrady {
            g: Gaussian::new(params.sigma.max(0.1)),
            params,
            tmp: e(),
            smooth: e(),
            gx: e(),
            gy: e(),
            score: e(),
            path: simd::best_path(),
        }
    }

    /// The score image of the last detection (|D²ₜI| or Γ where the tests pass, else 0).
    pub fn score(&self) -> &ImageF32 {
        &self.score
    }

    fn compute_score(&mut self, img: &ImageF32) {
        if self.params.sigma > 0.0 {
            gaussian_blur(img, &self.g, &mut self.tmp, &mut self.smooth);
        } else {
            self.smooth.clone_from(img);
        }
        gradients(&self.smooth, &mut self.gx, &mut self.gy);
        let (w, h) = (img.width, img.height);
        self.score.reshape(w, h);
        self.score.data.fill(0.0);
        let gt2 = self.params.gradient_threshold * self.params.gradient_threshold;
        let measure = self.params.measure;
        let s = &self.smooth;
        let b = 3; // B and F lie two rows (columns) away and up to two columns (rows) aside.
        if w <= 2 * b || h <= 2 * b {
            return;
        }
        let x1 = w - b;
        // The lanes index the image by i32: only an image that fits takes them.
        let lanes = matches!(self.path, simd::Path::Avx2 | simd::Path::Avx512)
            && s.data.len() < i32::MAX as usize - 16;
        for y in b..h - b {
            let (gxr, gyr) = (self.gx.row(y), self.gy.row(y));
            let out = &mut self.score.data[y * w..(y + 1) * w];
            let mut x = b;
            #[cfg(target_arch = "x86_64")]
            if lanes {
                // SAFETY: the path is only chosen after the CPU was checked for AVX2; the row
                // is inside the 3-pixel border, so every sample is in the image (see the
                // function), and the image's indices fit an i32.
                x = unsafe { score_row_avx2(s, y, gxr, gyr, out, b, x1, gt2, measure) };
            }
            let _ = lanes;
            for x in x..x1 {
                out[x] = score_px(s, x, y, gxr[x], gyr[x], gt2, measure);
            }
        }
    }
}

/// The score of pixel (x, y): |D²ₜI| (or Γ) where both tests pass, else 0.
#[inline(always)]
fn score_px(s: &ImageF32, x: usize, y: usize, ix: f32, iy: f32, gt2: f32, measure: Measure) -> f32 {
    let m2 = ix * ix + iy * iy;
    if m2 <= gt2 {
        return 0.0;
    }
    let d2 = tangential_second_derivative(s, x, y, ix, iy, m2);
    match measure {
        Measure::Seed { omega } => {
            let a = d2.abs();
            if a > omega * m2.sqrt() { a } else { 0.0 }
        }
        Measure::Gamma { s, threshold } => {
            let g = d2 * d2 - s * m2;
            if g > threshold { g } else { 0.0 }
        }
    }
}

/// [`score_px`] eight pixels at a time on AVX2, from `x0` while eight fit before `x1`; returns
/// where the scalar tail starts. The same operations in the same order, the samples fetched by
/// masked gathers (a pixel below the gradient threshold fetches nothing), so the bits are the
/// scalar ones.
///
/// # Safety
/// The CPU has AVX2; `b <= x0`, `x1 <= width - 3` and row `y` is at least 3 rows inside the
/// image, so that every sample (at most 2 steps along the major axis and 3 along the minor)
/// lies in it; `s.data.len()` fits an i32.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn score_row_avx2(
    s: &ImageF32,
    y: usize,
    gxr: &[f32],
    gyr: &[f32],
    out: &mut [f32],
    x0: usize,
    x1: usize,
    gt2: f32,
    measure: Measure,
) -> usize {
    use std::arch::x86_64::*;
    let stride = s.stride as i32;
    let d = s.data.as_ptr();
    let sign = _mm256_set1_ps(-0.0);
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let mut x = x0;
    while x + 8 <= x1 {
        // SAFETY: x + 8 <= x1 <= width, within the rows.
        let (ix, iy) = unsafe {
            (
                _mm256_loadu_ps(gxr.as_ptr().add(x)),
                _mm256_loadu_ps(gyr.as_ptr().add(x)),
            )
        };
        let m2 = _mm256_add_ps(_mm256_mul_ps(ix, ix), _mm256_mul_ps(iy, iy));
        let pass = _mm256_cmp_ps::<_CMP_GT_OQ>(m2, _mm256_set1_ps(gt2));
        if _mm256_movemask_ps(pass) == 0 {
            // The row was cleared before.
            x += 8;
            continue;
        }
        // Within π/4 of the columns (|ix| >= |iy|): rows are the major axis.
        let cols =
            _mm256_cmp_ps::<_CMP_GE_OQ>(_mm256_andnot_ps(sign, ix), _mm256_andnot_ps(sign, iy));
        let num = _mm256_blendv_ps(ix, iy, cols);
        let den = _mm256_blendv_ps(iy, ix, cols);
        let slope = _mm256_div_ps(_mm256_xor_ps(num, sign), den);
        let r2 = _mm256_div_ps(m2, _mm256_mul_ps(den, den));
        let ci = _mm256_castps_si256(cols);
        let major = _mm256_blendv_epi8(_mm256_set1_epi32(1), _mm256_set1_epi32(stride), ci);
        let minor = _mm256_blendv_epi8(_mm256_set1_epi32(stride), _mm256_set1_epi32(1), ci);
        let c = _mm256_add_epi32(_mm256_set1_epi32(y as i32 * stride + x as i32), lane);
        let at = |k: i32| {
            let off = _mm256_mul_ps(_mm256_set1_ps(k as f32), slope);
            let fl = _mm256_sub_epi32(
                _mm256_cvttps_epi32(_mm256_add_ps(off, _mm256_set1_ps(4.0))),
                _mm256_set1_epi32(4),
            );
            let f = _mm256_sub_ps(off, _mm256_cvtepi32_ps(fl));
            let i = _mm256_add_epi32(
                _mm256_add_epi32(c, _mm256_mullo_epi32(_mm256_set1_epi32(k), major)),
                _mm256_mullo_epi32(fl, minor),
            );
            // SAFETY: only the lanes that passed the threshold load, and theirs are in the
            // image (the caller's border).
            let (a, bb) = unsafe {
                (
                    _mm256_mask_i32gather_ps::<4>(_mm256_setzero_ps(), d, i, pass),
                    _mm256_mask_i32gather_ps::<4>(
                        _mm256_setzero_ps(),
                        d,
                        _mm256_add_epi32(i, minor),
                        pass,
                    ),
                )
            };
            _mm256_add_ps(a, _mm256_mul_ps(f, _mm256_sub_ps(bb, a)))
        };
        let (sm2, sm1, sp1, sp2) = (at(-2), at(-1), at(1), at(2));
        // SAFETY: x + 8 <= width in row y.
        let centre = unsafe { _mm256_loadu_ps(d.add(y * s.stride + x)) };
        let two = _mm256_set1_ps(2.0);
        let sum = _mm256_sub_ps(
            _mm256_add_ps(
                _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(two, sm2), sm1), sp1),
                _mm256_mul_ps(two, sp2),
            ),
            _mm256_mul_ps(_mm256_set1_ps(6.0), centre),
        );
        let d2 = _mm256_div_ps(sum, _mm256_mul_ps(_mm256_set1_ps(9.0), r2));
        let v = match measure {
            Measure::Seed { omega } => {
                let a = _mm256_andnot_ps(sign, d2);
                let t = _mm256_mul_ps(_mm256_set1_ps(omega), _mm256_sqrt_ps(m2));
                _mm256_and_ps(a, _mm256_cmp_ps::<_CMP_GT_OQ>(a, t))
            }
            Measure::Gamma { s, threshold } => {
                let g = _mm256_sub_ps(_mm256_mul_ps(d2, d2), _mm256_mul_ps(_mm256_set1_ps(s), m2));
                _mm256_and_ps(g, _mm256_cmp_ps::<_CMP_GT_OQ>(g, _mm256_set1_ps(threshold)))
            }
        };
        // SAFETY: x + 8 <= x1 <= out.len().
        unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(x), _mm256_and_ps(v, pass)) };
        x += 8;
    }
    x
}

/// D²ₜI at pixel (x, y) of the smoothed image `s` with gradient (ix, iy), |∇I|² = m2 > 0: the
/// five points C ± k r t (k = 1, 2) along the tangent, interpolated linearly between the two
/// pixels of the row (or column) each falls on. Needs 3 pixels of border.
#[inline]
fn tangential_second_derivative(
    s: &ImageF32,
    x: usize,
    y: usize,
    ix: f32,
    iy: f32,
    m2: f32,
) -> f32 {
    // The tangent (−iy, ix). Within π/4 of the columns (|ix| >= |iy|), step one row at a time
    // (the major axis) and −iy/ix columns per row (the minor), the arclength per step
    // |∇I| / |I_x|; else one column at a time and −ix/iy rows per column. Each sample lies
    // between two pixels one step of the minor axis apart.
    let w = s.stride as isize;
    let (major, minor, slope, r2) = if ix.abs() >= iy.abs() {
        (w, 1, -iy / ix, m2 / (ix * ix))
    } else {
        (1, w, -ix / iy, m2 / (iy * iy))
    };
    let d = &s.data;
    let c = (y as isize) * w + x as isize;
    let at = |k: isize| sample(d, c, k, major, minor, slope);
    (2.0 * at(-2) + at(-1) + at(1) + 2.0 * at(2) - 6.0 * d[c as usize]) / (9.0 * r2)
}

/// I at step k along the tangent from pixel index c: between the two pixels one step of the
/// minor axis apart that the tangent line passes, linearly interpolated.
#[inline(always)]
fn sample(d: &[f32], c: isize, k: isize, major: isize, minor: isize, slope: f32) -> f32 {
    let off = k as f32 * slope;
    // off >= -2, so truncation after adding 4 is the floor.
    let fl = (off + 4.0) as isize - 4;
    let f = off - fl as f32;
    let i = (c + k * major + fl * minor) as usize;
    let (a, b) = (d[i], d[i + minor as usize]);
    a + f * (b - a)
}

impl CornerDetector for WangBrady {
    fn name(&self) -> &'static str {
        "wang-brady"
    }

    fn detect(&mut self, img: &ImageF32) -> Vec<Corner> {
        let (w, h) = (img.width, img.height);
        if w < 8 || h < 8 {
            return Vec::new();
        }
        self.compute_score(img);
        // The score is positive only where both tests pass.
        let cands = maxima_3x3(&self.score, 0.0, 3, None);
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
    use crate::perception::image::bench_frame;

    #[test]
    fn the_score_is_the_same_bits_on_every_path_for_both_measures() {
        let big = bench_frame();
        // And an odd size, whose rows end off the vectors' boundaries, cut from the frame.
        let (w, h) = (203, 77);
        let mut odd = ImageF32::new(w, h);
        for y in 0..h {
            odd.row_mut(y)
                .copy_from_slice(&big.row(100 + y)[150..150 + w]);
        }
        for params in [WangBradyParams::default(), WangBradyParams::gamma()] {
            for img in [&big, &odd] {
                let mut want = WangBrady::new(params.clone());
                want.path = simd::Path::Scalar;
                want.compute_score(img);
                let marked = want.score.data.iter().filter(|v| **v > 0.0).count();
                // The frame's racking and boxes pass both tests in many places.
                assert!(
                    marked > img.width * img.height / 400,
                    "{marked} pixels scored"
                );
                for path in simd::available_paths() {
                    let mut got = WangBrady::new(params.clone());
                    got.path = path;
                    got.compute_score(img);
                    let differ = got
                        .score
                        .data
                        .iter()
                        .zip(&want.score.data)
                        .filter(|(a, b)| a.to_bits() != b.to_bits())
                        .count();
                    assert_eq!(
                        differ, 0,
                        "{path:?}, {:?}, {}x{}: scores differ",
                        params.measure, img.width, img.height
                    );
                }
            }
        }
    }
}
