//! Pyramidal Lucas–Kanade: the full flow at corners (seed §6, the first step).

use crate::perception::PerceptionError;
use crate::perception::image::ImageF32;

/// Parameters of the pyramidal Lucas–Kanade tracker (Bouguet's formulation, as OpenCV's
/// `calcOpticalFlowPyrLK`).
#[derive(Debug, Clone, PartialEq)]
pub struct LkParams {
    /// Half the side of the square window: 10 is OpenCV's 21 x 21.
    pub half_window: usize,
    /// Pyramid levels above the image (3 as OpenCV's maxLevel 3: four images in all).
    pub levels: usize,
    /// Most Gauss–Newton iterations per level.
    pub max_iterations: usize,
    /// Stop iterating when the update is smaller than this, pixels.
    pub epsilon: f32,
    /// The same on the levels above the image, in that level's pixels (their estimate is only
    /// a start for the next level down); None: `epsilon` there too, as OpenCV.
    pub coarse_epsilon: Option<f32>,
    /// A point is lost where the window's gradient matrix has a smallest eigenvalue below this
    /// (per pixel of the window, gray levels² / px²).
    pub min_eigenvalue: f32,
}

impl Default for LkParams {
    fn default() -> Self {
        LkParams {
            half_window: 10,
            levels: 3,
            max_iterations: 30,
            epsilon: 0.01,
            coarse_epsilon: None,
            min_eigenvalue: 1e-2,
        }
    }
}

/// Pyramidal Lucas–Kanade: the full flow at chosen points (the seed's corners), coarse to fine,
/// with its pyramids kept between calls.
pub struct PyramidLk {
    /// The tracker's settings.
    pub params: LkParams,
    /// Per frame, per level: image, x and y gradient (Scharr, divided by 32).
    pyr: [Vec<[ImageF32; 3]>; 2],
    /// Set by a caller that knows the next call's frame0 is this call's frame1 (a sequence):
    /// its pyramid is then kept instead of built again. Cleared by each call.
    pub(super) reuse_first: bool,
    /// Whether each pyramid has its gradients.
    gradients: [bool; 2],
}

impl PyramidLk {
    /// A tracker with empty pyramids; they are built on the first frames.
    pub fn new(params: LkParams) -> PyramidLk {
        PyramidLk {
            params,
            pyr: [Vec::new(), Vec::new()],
            reuse_first: false,
            gradients: [false; 2],
        }
    }

    /// Where each of `points` (pixel centres at integers) of `frame0` moved to in `frame1`;
    /// None where it was lost (a window without two gradient directions, or it left the image).
    pub fn track(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        points: &[(f32, f32)],
    ) -> Result<Vec<Option<(f32, f32)>>, PerceptionError> {
        if (frame0.width, frame0.height) != (frame1.width, frame1.height) {
            return Err(PerceptionError::size_mismatch(
                (frame0.width, frame0.height),
                (frame1.width, frame1.height),
            ));
        }
        let levels = self.params.levels;
        // Tracking takes the gradient from each window itself: the pyramids' gradients are
        // made only when asked for ([`PyramidLk::complete`]).
        if std::mem::take(&mut self.reuse_first) && self.pyr[1].len() == levels + 1 {
            // frame0 is the last call's frame1: its pyramid is built already.
            self.pyr.swap(0, 1);
            self.gradients.swap(0, 1);
        } else {
            build_pyramid(frame0, levels, &mut self.pyr[0], false);
            self.gradients[0] = false;
        }
        build_pyramid(frame1, levels, &mut self.pyr[1], false);
        self.gradients[1] = false;
        Ok(self.track_all(points))
    }

    /// Make the gradients of the last call's pyramids on the levels above the image (for
    /// [`PyramidLk::pyramids`]: the normal flow's coarse-to-fine steps read them; at the image
    /// itself it measures on its own smoothing, and no one reads level 0's).
    pub fn complete(&mut self) {
        for (pyr, done) in self.pyr.iter_mut().zip(self.gradients.iter_mut()) {
            if !*done {
                gradients_of(pyr.get_mut(1..).unwrap_or_default());
                *done = true;
            }
        }
    }

    /// The pyramids of the last [`PyramidLk::track`]'s two frames: per level image, x and y
    /// gradient (Scharr / 32), level l at 1/2^l of the size (x_l = x / 2^l). The gradients
    /// are there only after [`PyramidLk::complete`], and only above level 0.
    pub fn pyramids(&self) -> [&[[ImageF32; 3]]; 2] {
        [&self.pyr[0], &self.pyr[1]]
    }

    /// Every point, with AVX2 where the CPU has it: the same operations in the same order
    /// (no fused multiply-add), so both paths give the same bits.
    fn track_all(&self, points: &[(f32, f32)]) -> Vec<Option<(f32, f32)>> {
        self.track_all_from(points, None)
    }

    /// Track `points` again on the pyramids of the last [`PyramidLk::track`], each starting
    /// from its own guess of where it went (a position in frame 1, pixels) instead of from
    /// where it was: OpenCV's `OPTFLOW_USE_INITIAL_FLOW`. A guess from the camera's own
    /// motion lets a static point on repetitive structure converge where it truly went, where
    /// the search from zero may settle on the next period. Empty before any `track`; None
    /// where a point is lost; `guesses` must be as long as `points`.
    pub fn track_from(
        &self,
        points: &[(f32, f32)],
        guesses: &[(f32, f32)],
    ) -> Vec<Option<(f32, f32)>> {
        if self.pyr[0].is_empty() || self.pyr[0].len() != self.pyr[1].len() {
            return Vec::new();
        }
        self.track_all_from(points, Some(guesses))
    }

    fn track_all_from(
        &self,
        points: &[(f32, f32)],
        guesses: Option<&[(f32, f32)]>,
    ) -> Vec<Option<(f32, f32)>> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.track_all_avx2(points, guesses) };
        }
        self.track_each(points, guesses)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn track_all_avx2(
        &self,
        points: &[(f32, f32)],
        guesses: Option<&[(f32, f32)]>,
    ) -> Vec<Option<(f32, f32)>> {
        self.track_each(points, guesses)
    }

    #[inline(always)]
    fn track_each(
        &self,
        points: &[(f32, f32)],
        guesses: Option<&[(f32, f32)]>,
    ) -> Vec<Option<(f32, f32)>> {
        let mut out = Vec::with_capacity(points.len());
        for (k, &p) in points.iter().enumerate() {
            // The guess as a displacement (zero: where the point was).
            let g = guesses.map_or((0.0, 0.0), |g| (g[k].0 - p.0, g[k].1 - p.1));
            out.push(self.track_one_from(p, g));
        }
        out
    }

    #[cfg(test)]
    fn track_one(&self, p: (f32, f32)) -> Option<(f32, f32)> {
        self.track_one_from(p, (0.0, 0.0))
    }

    /// One point from a guessed displacement `g` (level-0 pixels), coarse to fine: the guess
    /// enters at the top level, scaled to it, as OpenCV's initial flow does.
    #[inline(always)]
    fn track_one_from(&self, p: (f32, f32), g: (f32, f32)) -> Option<(f32, f32)> {
        let r = self.params.half_window as isize;
        let side = (2 * r + 1) as usize;
        let levels = self.pyr[0].len();
        let top = (1u32 << levels.saturating_sub(1)) as f32;
        let (mut gx, mut gy) = (g.0 / top, g.1 / top);
        let big_side = side + 2;
        let mut big = vec![0.0f32; big_side * big_side];
        let mut patch = vec![0.0f32; side * side];
        let mut pgx = vec![0.0f32; side * side];
        let mut pgy = vec![0.0f32; side * side];
        let mut moved = vec![0.0f32; side * side];
        for l in (0..levels).rev() {
            let scale = (1u32 << l) as f32;
            let i0 = &self.pyr[0][l][0];
            let j = &self.pyr[1][l][0];
            let (px, py) = (p.0 / scale, p.1 / scale);
            // The window of frame 0 round the point, with its gradient, sampled once.
            let (w, h) = (i0.width as f32, i0.height as f32);
            let m = r as f32 + 1.0;
            // Frame 0's window with a pixel more each side, for its gradient.
            let m0 = m + 1.0;
            if px - m0 < 0.0 || py - m0 < 0.0 || px + m0 >= w - 1.0 || py + m0 >= h - 1.0 {
                if l == 0 {
                    return None;
                }
                gx *= 2.0;
                gy *= 2.0;
                continue;
            }
            // Every sample of a window shares one fractional offset: interpolate whole rows. The
            // gradient is Scharr's on the interpolated window (both filters are linear and
            // shift-invariant, so this is the interpolated gradient), which needs no gradient
            // pyramid.
            let (x0, y0) = (px - r as f32 - 1.0, py - r as f32 - 1.0);
            sample_window(i0, x0, y0, big_side, &mut big);
            window_gradient(&big, side, &mut patch, &mut pgx, &mut pgy);
            let (a, b, c) = gradient_sums(&pgx, &pgy);
            let n = (side * side) as f32;
            let det = a * c - b * b;
            let min_eig = 0.5 * (a + c - ((a - c) * (a - c) + 4.0 * b * b).sqrt()) / n;
            if min_eig < self.params.min_eigenvalue || det.abs() < 1e-12 {
                // A coarse level may have smoothed the texture away: keep the guess from above.
                if l == 0 {
                    return None;
                }
                gx *= 2.0;
                gy *= 2.0;
                continue;
            }
            let (mut vx, mut vy) = (0.0f32, 0.0f32);
            for _ in 0..self.params.max_iterations {
                let (qx, qy) = (px + gx + vx, py + gy + vy);
                if qx - m < 0.0 || qy - m < 0.0 || qx + m >= w - 1.0 || qy + m >= h - 1.0 {
                    // Off a coarse level's small image: go on with what this level has found.
                    if l == 0 {
                        return None;
                    }
                    break;
                }
                sample_window(j, qx - r as f32, qy - r as f32, side, &mut moved);
                let (bx, by) = mismatch_sums(&patch, &moved, &pgx, &pgy);
                let ex = (c * bx - b * by) / det;
                let ey = (a * by - b * bx) / det;
                vx += ex;
                vy += ey;
                let eps = if l > 0 {
                    self.params.coarse_epsilon.unwrap_or(self.params.epsilon)
                } else {
                    self.params.epsilon
                };
                if ex * ex + ey * ey < eps * eps {
                    break;
                }
            }
            gx += vx;
            gy += vy;
            if l > 0 {
                gx *= 2.0;
                gy *= 2.0;
            }
        }
        Some((p.0 + gx, p.1 + gy))
    }
}

/// `pyr[l]` = (image, Scharr x, Scharr y) at level l: level 0 the image, each next one the last
/// smoothed by the 5-tap binomial [1 4 6 4 1] / 16 and taken at every other pixel (pixel
/// centres map as x_l = x / 2^l).
fn build_pyramid(img: &ImageF32, levels: usize, pyr: &mut Vec<[ImageF32; 3]>, grads: bool) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { build_pyramid_avx2(img, levels, pyr, grads) };
    }
    build_pyramid_impl(img, levels, pyr, grads)
}

/// The gradients of every level of `pyr` (a pyramid's levels, or some of them).
fn gradients_of(pyr: &mut [[ImageF32; 3]]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { gradients_avx2(pyr) };
    }
    for [img, gx, gy] in pyr.iter_mut() {
        scharr(img, gx, gy);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gradients_avx2(pyr: &mut [[ImageF32; 3]]) {
    for [img, gx, gy] in pyr.iter_mut() {
        scharr(img, gx, gy);
    }
}

/// [`build_pyramid`] compiled for AVX2 (the same operations, so the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn build_pyramid_avx2(
    img: &ImageF32,
    levels: usize,
    pyr: &mut Vec<[ImageF32; 3]>,
    grads: bool,
) {
    build_pyramid_impl(img, levels, pyr, grads)
}

#[inline(always)]
fn build_pyramid_impl(img: &ImageF32, levels: usize, pyr: &mut Vec<[ImageF32; 3]>, grads: bool) {
    pyr.resize_with(levels + 1, || {
        [
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
        ]
    });
    pyr[0][0].clone_from(img);
    for l in 1..=levels {
        let (prev, rest) = pyr.split_at_mut(l);
        let src = &prev[l - 1][0];
        let (w, h) = (src.width.div_ceil(2).max(1), src.height.div_ceil(2).max(1));
        let dst = &mut rest[0][0];
        dst.reshape(w, h);
        // Separable: [1 4 6 4 1] / 16 along each row at the even columns, then down the
        // columns at the even rows; borders clamped.
        let (sw, sh) = (src.width, src.height);
        let mut rows = vec![0.0f32; w * sh];
        let mut padded = vec![0.0f32; sw + 4];
        for y in 0..sh {
            let row = src.row(y);
            padded[2..2 + sw].copy_from_slice(row);
            padded[..2].fill(row[0]);
            padded[2 + sw..].fill(row[sw - 1]);
            for (x, o) in rows[y * w..(y + 1) * w].iter_mut().enumerate() {
                let c = 2 * x + 2;
                *o = (padded[c - 2]
                    + padded[c + 2]
                    + 4.0 * (padded[c - 1] + padded[c + 1])
                    + 6.0 * padded[c])
                    / 16.0;
            }
        }
        for y in 0..h {
            let at = |k: isize| {
                let v = (2 * y as isize + k).clamp(0, sh as isize - 1) as usize;
                &rows[v * w..(v + 1) * w]
            };
            let (a, b, c, d, e) = (at(-2), at(-1), at(0), at(1), at(2));
            for (x, o) in dst.data[y * w..(y + 1) * w].iter_mut().enumerate() {
                *o = (a[x] + e[x] + 4.0 * (b[x] + d[x]) + 6.0 * c[x]) / 16.0;
            }
        }
    }
    if grads {
        for level in pyr.iter_mut() {
            let [img, gx, gy] = level;
            scharr(img, gx, gy);
        }
    }
}

/// Scharr's gradient / 32 (a unit ramp gives 1), clamped at the borders.
#[inline(always)]
fn scharr(img: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    let (w, h) = (img.width, img.height);
    gx.reshape(w, h);
    gy.reshape(w, h);
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let (r0, r1, r2) = (img.row(ya), img.row(y), img.row(yb));
        let ox = &mut gx.data[y * w..(y + 1) * w];
        let oy = &mut gy.data[y * w..(y + 1) * w];
        // The borders, clamped.
        for x in [0, w - 1] {
            let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
            ox[x] = (3.0 * (r0[xb] - r0[xa]) + 10.0 * (r1[xb] - r1[xa]) + 3.0 * (r2[xb] - r2[xa]))
                / 32.0;
            oy[x] =
                (3.0 * (r2[xa] - r0[xa]) + 10.0 * (r2[x] - r0[x]) + 3.0 * (r2[xb] - r0[xb])) / 32.0;
        }
        if w < 3 {
            continue;
        }
        // The interior as whole-row passes over shifted slices, which vectorise.
        let n = w - 2;
        let (l0, c0, q0) = (&r0[..n], &r0[1..n + 1], &r0[2..n + 2]);
        let (l1, q1) = (&r1[..n], &r1[2..n + 2]);
        let (l2, c2, q2) = (&r2[..n], &r2[1..n + 1], &r2[2..n + 2]);
        let ox = &mut ox[1..n + 1];
        let oy = &mut oy[1..n + 1];
        for i in 0..n {
            ox[i] = (3.0 * (q0[i] - l0[i]) + 10.0 * (q1[i] - l1[i]) + 3.0 * (q2[i] - l2[i]))
                * (1.0 / 32.0);
            oy[i] = (3.0 * (l2[i] - l0[i]) + 10.0 * (c2[i] - c0[i]) + 3.0 * (q2[i] - q0[i]))
                * (1.0 / 32.0);
        }
    }
}

/// The interior `side` x `side` of a window `side + 2` wide (`big`), and its Scharr gradient / 32.
#[inline(always)]
fn window_gradient(big: &[f32], side: usize, patch: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
    let bs = side + 2;
    for j in 0..side {
        let (a, b, c) = (
            &big[j * bs..][..bs],
            &big[(j + 1) * bs..][..bs],
            &big[(j + 2) * bs..][..bs],
        );
        let o = j * side;
        let (op, ox, oy) = (
            &mut patch[o..o + side],
            &mut gx[o..o + side],
            &mut gy[o..o + side],
        );
        for i in 0..side {
            op[i] = b[i + 1];
            ox[i] = (3.0 * (a[i + 2] - a[i]) + 10.0 * (b[i + 2] - b[i]) + 3.0 * (c[i + 2] - c[i]))
                * (1.0 / 32.0);
            oy[i] =
                (3.0 * (c[i] - a[i]) + 10.0 * (c[i + 1] - a[i + 1]) + 3.0 * (c[i + 2] - a[i + 2]))
                    * (1.0 / 32.0);
        }
    }
}

/// Σ gx², Σ gx gy, Σ gy² over a window, in eight lanes (so the loop vectorises; the lanes are
/// summed in a fixed order, so the result is the same on every machine).
#[inline(always)]
fn gradient_sums(gx: &[f32], gy: &[f32]) -> (f32, f32, f32) {
    let mut acc = [[0.0f32; 8]; 3];
    let (cx, cy) = (gx.chunks_exact(8), gy.chunks_exact(8));
    let (rx, ry) = (cx.remainder(), cy.remainder());
    for (u, v) in cx.zip(cy) {
        for k in 0..8 {
            acc[0][k] += u[k] * u[k];
            acc[1][k] += u[k] * v[k];
            acc[2][k] += v[k] * v[k];
        }
    }
    for (k, (&u, &v)) in rx.iter().zip(ry).enumerate() {
        acc[0][k] += u * u;
        acc[1][k] += u * v;
        acc[2][k] += v * v;
    }
    let sum = |a: &[f32; 8]| a.iter().sum::<f32>();
    (sum(&acc[0]), sum(&acc[1]), sum(&acc[2]))
}

/// Σ (I₀ − I₁) gx and Σ (I₀ − I₁) gy over a window, in eight lanes as [`gradient_sums`].
#[inline(always)]
fn mismatch_sums(i0: &[f32], i1: &[f32], gx: &[f32], gy: &[f32]) -> (f32, f32) {
    let mut acc = [[0.0f32; 8]; 2];
    let n = i0.len() / 8 * 8;
    for (((a, b), u), v) in i0[..n]
        .chunks_exact(8)
        .zip(i1[..n].chunks_exact(8))
        .zip(gx[..n].chunks_exact(8))
        .zip(gy[..n].chunks_exact(8))
    {
        for k in 0..8 {
            let d = a[k] - b[k];
            acc[0][k] += d * u[k];
            acc[1][k] += d * v[k];
        }
    }
    for k in n..i0.len() {
        let d = i0[k] - i1[k];
        acc[0][k - n] += d * gx[k];
        acc[1][k - n] += d * gy[k];
    }
    let sum = |a: &[f32; 8]| a.iter().sum::<f32>();
    (sum(&acc[0]), sum(&acc[1]))
}

/// The `side` x `side` window of `img` whose first sample is at (x0, y0) (inside, with a pixel
/// to spare right and below), bilinearly interpolated into `out`: the four weights are the same
/// for every sample, so each row is one vectorised pass.
#[inline(always)]
fn sample_window(img: &ImageF32, x0: f32, y0: f32, side: usize, out: &mut [f32]) {
    let (ix, iy) = (x0 as usize, y0 as usize);
    let (fx, fy) = (x0 - ix as f32, y0 - iy as f32);
    let (w00, w01, w10, w11) = (
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    );
    for (j, o) in out.chunks_exact_mut(side).enumerate() {
        let r0 = &img.data[(iy + j) * img.stride + ix..][..side + 1];
        let r1 = &img.data[(iy + j + 1) * img.stride + ix..][..side + 1];
        for (i, v) in o.iter_mut().enumerate() {
            *v = w00 * r0[i] + w01 * r0[i + 1] + w10 * r1[i] + w11 * r1[i + 1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::corners::synthetic;

    /// A textured scene translated by known motions, small and large: every trackable corner
    /// lands within a few hundredths of a pixel of its true position.
    #[test]
    fn lucas_kanade_tracks_a_translation_coarse_to_fine() {
        use crate::perception::corners;
        let scene = |dx: f32, dy: f32| {
            synthetic::render(160, 120, move |x, y| {
                let (x, y) = (x - dx, y - dy);
                let mut v = 120.0;
                // Periods of 5 to 12 px, which trap a single level at a motion of 9 px, over
                // periods of 14 to 90 px, which the pyramid's coarse levels still see.
                for (k, (a, b, c)) in [
                    (0.21f32, 0.13f32, 40.0f32),
                    (0.07, -0.31, 30.0),
                    (0.43, 0.29, 20.0),
                    (0.62, 0.35, 25.0),
                    (0.21, -0.74, 20.0),
                    (0.93, 0.55, 15.0),
                ]
                .iter()
                .enumerate()
                {
                    v += c * ((a * x + b * y) + k as f32).sin();
                }
                let blob = (x - 80.0).hypot(y - 60.0) < 18.0;
                if blob { v + 50.0 } else { v }
            })
        };
        let f0 = scene(0.0, 0.0);
        let pts: Vec<(f32, f32)> = corners::by_name("harris", 200)
            .expect("harris")
            .detect(&f0)
            .iter()
            .filter(|c| c.x > 20.0 && c.y > 20.0 && c.x < 140.0 && c.y < 100.0)
            .map(|c| (c.x, c.y))
            .collect();
        assert!(pts.len() >= 20, "{} corners to track", pts.len());
        // OpenCV's 21 x 21, and the flow's 15 x 15.
        for (half_window, (u, v)) in [10, 7]
            .into_iter()
            .flat_map(|r| [(0.3f32, -0.2f32), (3.7, -2.2), (-7.4, 5.1)].map(|m| (r, m)))
        {
            let mut lk = PyramidLk::new(LkParams {
                half_window,
                ..LkParams::default()
            });
            let f1 = scene(u, v);
            let out = lk.track(&f0, &f1, &pts).expect("same size");
            let mut errs: Vec<f32> = pts
                .iter()
                .zip(&out)
                .filter_map(|(p, q)| q.map(|q| (q.0 - p.0 - u).hypot(q.1 - p.1 - v)))
                .collect();
            errs.sort_by(f32::total_cmp);
            let med = errs[errs.len() / 2];
            println!(
                "window {}, motion ({u}, {v}): {} of {} tracked, end-point error median {med:.4} px, worst {:.4} px",
                2 * half_window + 1,
                errs.len(),
                pts.len(),
                errs.last().expect("errors")
            );
            assert!(errs.len() * 10 >= pts.len() * 9, "lost too many");
            assert!(med < 0.05, "median error {med}");
        }
        // Without the pyramid a motion of 9 px is beyond the window's reach.
        let mut flat = PyramidLk::new(LkParams {
            levels: 0,
            ..Default::default()
        });
        let out = flat.track(&f0, &scene(-7.4, 5.1), &pts).expect("same size");
        let good = pts
            .iter()
            .zip(&out)
            .filter(|(p, q)| q.is_some_and(|q| (q.0 - p.0 + 7.4).hypot(q.1 - p.1 - 5.1) < 0.1))
            .count();
        println!(
            "one level only, motion (-7.4, 5.1): {good} of {} within 0.1 px",
            pts.len()
        );
        assert!(
            good * 2 < pts.len(),
            "{good} of {} without the pyramid",
            pts.len()
        );
    }

    /// On repetitive structure (a grating of period 10 px, as racking is) a motion of 7 px
    /// seen from zero may settle a period off; started from a guess 1.5 px off the truth
    /// (the camera's own motion, say), it converges on the truth. A zero guess is the plain
    /// track, bit for bit.
    #[test]
    fn a_guess_of_the_motion_holds_on_repetitive_structure() {
        let scene = |u: f32| {
            synthetic::render(160, 120, move |x, y| {
                let x = x - u;
                let period = 10.0f32;
                let bar = (std::f32::consts::TAU * x / period).sin();
                120.0 + 60.0 * bar + 20.0 * (0.05 * y).sin() + 10.0 * (0.3 * y + 0.02 * x).sin()
            })
        };
        let (f0, f1) = (scene(0.0), scene(7.0));
        let pts: Vec<(f32, f32)> = (0..5)
            .flat_map(|i| (0..4).map(move |j| (40.0 + 20.0 * i as f32, 30.0 + 20.0 * j as f32)))
            .collect();
        let mut lk = PyramidLk::new(LkParams::default());
        let plain = lk.track(&f0, &f1, &pts).expect("same size");
        let right = |out: &[Option<(f32, f32)>]| {
            pts.iter()
                .zip(out)
                .filter(|(p, q)| q.is_some_and(|q| (q.0 - p.0 - 7.0).abs() < 0.1))
                .count()
        };
        let guesses: Vec<(f32, f32)> = pts.iter().map(|p| (p.0 + 8.5, p.1 + 0.5)).collect();
        let guided = lk.track_from(&pts, &guesses);
        let zero = lk.track_from(&pts, &pts);
        println!(
            "grating moved 7 px: from zero {} of {} right, from the guess {}",
            right(&plain),
            pts.len(),
            right(&guided)
        );
        assert_eq!(right(&guided), pts.len(), "{guided:?}");
        assert!(right(&plain) * 2 < pts.len(), "{plain:?}");
        assert_eq!(
            zero.iter()
                .map(|q| q.map(|q| (q.0.to_bits(), q.1.to_bits())))
                .collect::<Vec<_>>(),
            plain
                .iter()
                .map(|q| q.map(|q| (q.0.to_bits(), q.1.to_bits())))
                .collect::<Vec<_>>()
        );
    }

    /// The AVX2 path (where the CPU has it) and the plain one give the same bits.
    #[test]
    fn both_paths_give_the_same_bits() {
        use crate::perception::corners;
        let scene = |dx: f32| {
            synthetic::render(120, 90, move |x, y| {
                let x = x - dx;
                100.0 + 40.0 * (0.31 * x + 0.17 * y).sin() + 30.0 * (0.11 * x - 0.43 * y).cos()
            })
        };
        let (f0, f1) = (scene(0.0), scene(1.7));
        let pts: Vec<(f32, f32)> = corners::by_name("harris", 100)
            .expect("harris")
            .detect(&f0)
            .iter()
            .map(|c| (c.x, c.y))
            .collect();
        assert!(pts.len() >= 10);
        let bits = |v: &[Option<(f32, f32)>]| -> Vec<Option<(u32, u32)>> {
            v.iter()
                .map(|q| q.map(|q| (q.0.to_bits(), q.1.to_bits())))
                .collect()
        };
        // The flow's 15 x 15 window (its rows end in a part of a vector) as well.
        for half_window in [7, 10] {
            let mut lk = PyramidLk::new(LkParams {
                half_window,
                ..LkParams::default()
            });
            let fast = lk.track(&f0, &f1, &pts).expect("same size");
            let plain: Vec<Option<(f32, f32)>> = pts.iter().map(|&p| lk.track_one(p)).collect();
            assert_eq!(bits(&fast), bits(&plain), "half window {half_window}");
        }
        let mut lk = PyramidLk::new(LkParams::default());
        lk.track(&f0, &f1, &pts).expect("same size");
        // The pyramid too.
        let mut a = Vec::new();
        build_pyramid_impl(&f1, 3, &mut a, true);
        lk.complete();
        for (l, (x, y)) in a.iter().zip(lk.pyramids()[1]).enumerate() {
            // Level 0's gradients are not made (no one reads them).
            for k in 0..if l == 0 { 1 } else { 3 } {
                assert!(
                    x[k].data
                        .iter()
                        .zip(&y[k].data)
                        .all(|(p, q)| p.to_bits() == q.to_bits()),
                    "level {l}, image {k}"
                );
            }
        }
    }
}
