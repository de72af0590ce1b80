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
        for y in b..h - b {
            let (gxr, gyr) = (self.gx.row(y), self.gy.row(y));
            let out = &mut self.score.data[y * w..(y + 1) * w];
            for x in b..w - b {
                let (ix, iy) = (gxr[x], gyr[x]);
                let m2 = ix * ix + iy * iy;
                if m2 <= gt2 {
                    continue;
                }
                let d2 = tangential_second_derivative(s, x, y, ix, iy, m2);
                let v = match measure {
                    Measure::Seed { omega } => {
                        let a = d2.abs();
                        if a > omega * m2.sqrt() { a } else { 0.0 }
                    }
                    Measure::Gamma { s, threshold } => {
                        let g = d2 * d2 - s * m2;
                        if g > threshold { g } else { 0.0 }
                    }
                };
                out[x] = v;
            }
        }
    }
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
