//! Optic flow along edges (seed §6). So far the normal flow: at each edgel of a contour, the
//! component of the image motion along the gradient from the motion constraint
//! n·μ = −I_t / ‖∇I‖, the only component an edge alone determines (the aperture problem). The
//! full flow at corners and its propagation along the contours between them follow.
//!
//! The temporal derivative and the gradient are taken consistently: both frames smoothed by the
//! same Gaussian as the edges were found on, I_t the difference of the smoothed frames at the
//! edgel's pixel, the gradient the derivative of that Gaussian (not central differences of the
//! smoothed image, which are 15 % low where an edge's gradient peaks), averaged over the two
//! frames (so the constraint is the first-order one about the midpoint of the motion, accurate to
//! second order in the displacement). It holds for displacements well under the smoothing scale; larger motions need
//! the corners' coarse-to-fine tracking.

use super::edges::Contour;
use super::image::{Gaussian, GradientBuffers, ImageF32, gaussian_gradient};

#[derive(Debug, Clone, PartialEq)]
pub struct NormalFlowParams {
    /// Edgels whose mean gradient magnitude is below this get no normal flow (NaN), gray
    /// levels per pixel.
    pub min_gradient: f32,
}

impl Default for NormalFlowParams {
    fn default() -> Self {
        NormalFlowParams { min_gradient: 4.0 }
    }
}

/// The normal flow of the contours of one frame into the next, with its working buffers.
pub struct NormalFlow {
    pub params: NormalFlowParams,
    g: Option<Gaussian>,
    buf: GradientBuffers,
    /// Smoothed image and gradient of frame 0 and frame 1.
    frames: [[ImageF32; 3]; 2],
}

impl NormalFlow {
    pub fn new(params: NormalFlowParams) -> NormalFlow {
        let e = || ImageF32::new(1, 1);
        NormalFlow {
            params,
            g: None,
            buf: GradientBuffers::default(),
            frames: [[e(), e(), e()], [e(), e(), e()]],
        }
    }

    /// For each of `contours` (edges of `frame0`), the normal flow of each edgel into `frame1`:
    /// pixels a frame along the edgel's unit gradient (nx, ny); NaN where the gradient is too
    /// weak or the edgel lies outside the image. Both frames are smoothed at `sigma` (that of
    /// the edge detector) and differentiated by the derivative of that Gaussian.
    pub fn compute(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        sigma: f32,
        contours: &[Contour],
    ) -> Result<Vec<Vec<f32>>, String> {
        if (frame0.width, frame0.height) != (frame1.width, frame1.height) {
            return Err(format!(
                "the frames differ in size: {}x{} and {}x{}",
                frame0.width, frame0.height, frame1.width, frame1.height
            ));
        }
        let sigma = sigma.max(0.3);
        if self.g.as_ref().is_none_or(|g| g.sigma != sigma) {
            self.g = Some(Gaussian::new(sigma));
        }
        let g = self.g.as_ref().expect("set just above");
        for (img, [s, gx, gy]) in [frame0, frame1].into_iter().zip(self.frames.iter_mut()) {
            gaussian_gradient(img, g, &mut self.buf, s, gx, gy);
        }
        let [[s0, g0x, g0y], [s1, g1x, g1y]] = &self.frames;
        let (w, h) = (frame0.width, frame0.height);
        let min2 = self.params.min_gradient * self.params.min_gradient;
        Ok(contours
            .iter()
            .map(|c| {
                c.edgels
                    .iter()
                    .map(|e| {
                        // At the edgel's pixel: the midpoint form below holds to second order
                        // anywhere, not only on the edge's centre line, and needs no
                        // interpolation of a gradient that peaks across the edge.
                        let (x, y) = (e.x.round() as usize, e.y.round() as usize);
                        if x >= w || y >= h {
                            return f32::NAN;
                        }
                        let it = s1.get(x, y) - s0.get(x, y);
                        let ix = 0.5 * (g0x.get(x, y) + g1x.get(x, y));
                        let iy = 0.5 * (g0y.get(x, y) + g1y.get(x, y));
                        let m2 = ix * ix + iy * iy;
                        if m2 < min2 {
                            return f32::NAN;
                        }
                        // μ·∇I = −I_t: along the unit gradient n·μ = −I_t/‖∇I‖, reported along the
                        // edgel's own normal (the same direction up to a small angle).
                        let m = m2.sqrt();
                        let along = (ix * e.nx + iy * e.ny) / m;
                        -it / m * along.signum()
                    })
                    .collect()
            })
            .collect())
    }
}

/// Parameters of the pyramidal Lucas–Kanade tracker (Bouguet's formulation, as OpenCV's
/// `calcOpticalFlowPyrLK`).
#[derive(Debug, Clone, PartialEq)]
pub struct LkParams {
    /// Half the side of the square window: 10 is OpenCV's 21 x 21.
    pub half_window: usize,
    /// Pyramid levels above the image (3 as OpenCV's maxLevel 3: four images in all).
    pub levels: usize,
    pub max_iterations: usize,
    /// Stop iterating when the update is smaller than this, pixels.
    pub epsilon: f32,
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
            min_eigenvalue: 1e-2,
        }
    }
}

/// Pyramidal Lucas–Kanade: the full flow at chosen points (the seed's corners), coarse to fine,
/// with its pyramids kept between calls.
pub struct PyramidLk {
    pub params: LkParams,
    /// Per frame, per level: image, x and y gradient (Scharr, divided by 32).
    pyr: [Vec<[ImageF32; 3]>; 2],
}

impl PyramidLk {
    pub fn new(params: LkParams) -> PyramidLk {
        PyramidLk {
            params,
            pyr: [Vec::new(), Vec::new()],
        }
    }

    /// Where each of `points` (pixel centres at integers) of `frame0` moved to in `frame1`;
    /// None where it was lost (a window without two gradient directions, or it left the image).
    pub fn track(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        points: &[(f32, f32)],
    ) -> Result<Vec<Option<(f32, f32)>>, String> {
        if (frame0.width, frame0.height) != (frame1.width, frame1.height) {
            return Err(format!(
                "the frames differ in size: {}x{} and {}x{}",
                frame0.width, frame0.height, frame1.width, frame1.height
            ));
        }
        let levels = self.params.levels;
        for (img, pyr) in [frame0, frame1].into_iter().zip(self.pyr.iter_mut()) {
            build_pyramid(img, levels, pyr);
        }
        Ok(points.iter().map(|&p| self.track_one(p)).collect())
    }

    fn track_one(&self, p: (f32, f32)) -> Option<(f32, f32)> {
        let r = self.params.half_window as isize;
        let side = (2 * r + 1) as usize;
        let levels = self.pyr[0].len();
        let (mut gx, mut gy) = (0.0f32, 0.0f32);
        let mut patch = vec![0.0f32; side * side];
        let mut pgx = vec![0.0f32; side * side];
        let mut pgy = vec![0.0f32; side * side];
        let mut moved = vec![0.0f32; side * side];
        for l in (0..levels).rev() {
            let scale = (1u32 << l) as f32;
            let [i0, ix, iy] = &self.pyr[0][l];
            let j = &self.pyr[1][l][0];
            let (px, py) = (p.0 / scale, p.1 / scale);
            // The window of frame 0 round the point, with its gradient, sampled once.
            let (w, h) = (i0.width as f32, i0.height as f32);
            let m = r as f32 + 1.0;
            if px - m < 0.0 || py - m < 0.0 || px + m >= w - 1.0 || py + m >= h - 1.0 {
                if l == 0 {
                    return None;
                }
                gx *= 2.0;
                gy *= 2.0;
                continue;
            }
            // Every sample of a window shares one fractional offset: interpolate whole rows.
            sample_window(i0, px - r as f32, py - r as f32, side, &mut patch);
            sample_window(ix, px - r as f32, py - r as f32, side, &mut pgx);
            sample_window(iy, px - r as f32, py - r as f32, side, &mut pgy);
            let (mut a, mut b, mut c) = (0.0f32, 0.0f32, 0.0f32);
            for (&u, &v) in pgx.iter().zip(&pgy) {
                a += u * u;
                b += u * v;
                c += v * v;
            }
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
                let (mut bx, mut by) = (0.0f32, 0.0f32);
                for (((&p0, &p1), &u), &v) in patch.iter().zip(&moved).zip(&pgx).zip(&pgy) {
                    let diff = p0 - p1;
                    bx += diff * u;
                    by += diff * v;
                }
                let ex = (c * bx - b * by) / det;
                let ey = (a * by - b * bx) / det;
                vx += ex;
                vy += ey;
                if ex * ex + ey * ey < self.params.epsilon * self.params.epsilon {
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
fn build_pyramid(img: &ImageF32, levels: usize, pyr: &mut Vec<[ImageF32; 3]>) {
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
    for level in pyr.iter_mut() {
        let [img, gx, gy] = level;
        scharr(img, gx, gy);
    }
}

/// Scharr's gradient / 32 (a unit ramp gives 1), clamped at the borders.
fn scharr(img: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    let (w, h) = (img.width, img.height);
    gx.reshape(w, h);
    gy.reshape(w, h);
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let p = |u: usize, v: usize| img.get(u, v);
            gx.data[y * w + x] = (3.0 * (p(xb, ya) - p(xa, ya))
                + 10.0 * (p(xb, y) - p(xa, y))
                + 3.0 * (p(xb, yb) - p(xa, yb)))
                / 32.0;
            gy.data[y * w + x] = (3.0 * (p(xa, yb) - p(xa, ya))
                + 10.0 * (p(x, yb) - p(x, ya))
                + 3.0 * (p(xb, yb) - p(xb, ya)))
                / 32.0;
        }
    }
}

/// The `side` x `side` window of `img` whose first sample is at (x0, y0) (inside, with a pixel
/// to spare right and below), bilinearly interpolated into `out`: the four weights are the same
/// for every sample, so each row is one vectorised pass.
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

/// Full flow along a contour from its normal flow and the full flow known at some of its points
/// (the corners on it): the second step of the seed's edge-based flow. One interface for the
/// schemes (Hildreth's, and the Gong–Brady and wave–diffusion ones to come).
pub trait Propagation {
    /// The flow (u, v) at every edgel of `contour`, given `normal` (the normal flow along each
    /// edgel's unit gradient, NaN where unknown) and `fixed` (edgel index, full flow) pairs.
    /// Returns the flow and the iterations used.
    fn propagate(
        &self,
        contour: &Contour,
        normal: &[f32],
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize);
}

/// Hildreth (1984): the flow μ(s) minimising ∮ (∂μₓ/∂s)² + (∂μᵧ/∂s)² + λ (μ·n − μ⊥)² ds,
/// discretised on the edgels (the arclength between neighbours as ds) and solved by Gauss–Seidel
/// sweeps, each edgel's 2 x 2 system at a time, from the normal flow alone until no edgel moves
/// by more than `tolerance`. The seed's point: the constraint spreads by diffusion, so the sweeps
/// needed grow with the square of the contour's length.
#[derive(Debug, Clone, PartialEq)]
pub struct Hildreth {
    /// Weight of the normal-flow term against smoothness (per px²).
    pub lambda: f32,
    pub tolerance: f32,
    pub max_iterations: usize,
}

impl Default for Hildreth {
    fn default() -> Self {
        Hildreth {
            lambda: 1.0,
            tolerance: 1e-4,
            max_iterations: 1_000_000,
        }
    }
}

impl Propagation for Hildreth {
    fn propagate(
        &self,
        contour: &Contour,
        normal: &[f32],
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize) {
        self.sweep(contour, normal, fixed, |_, moved| moved < self.tolerance)
    }
}

impl Hildreth {
    /// The Gauss–Seidel sweeps until `stop(flow, largest change of the sweep)` says so (or
    /// `max_iterations`): `propagate` stops when nothing moves by `tolerance`; a study of the
    /// convergence can stop on the error against a known flow instead.
    pub fn sweep(
        &self,
        contour: &Contour,
        normal: &[f32],
        fixed: &[(usize, (f32, f32))],
        mut stop: impl FnMut(&[(f32, f32)], f32) -> bool,
    ) -> (Vec<(f32, f32)>, usize) {
        let es = &contour.edgels;
        let n = es.len();
        let mut mu: Vec<(f32, f32)> = es
            .iter()
            .zip(normal)
            .map(|(e, &m)| {
                if m.is_finite() {
                    (m * e.nx, m * e.ny)
                } else {
                    (0.0, 0.0)
                }
            })
            .collect();
        let mut is_fixed = vec![false; n];
        for &(i, f) in fixed {
            if i < n {
                mu[i] = f;
                is_fixed[i] = true;
            }
        }
        if n < 2 {
            return (mu, 0);
        }
        // The spacing to the next edgel (the closing one for a closed contour).
        let gap = |i: usize, j: usize| (es[i].x - es[j].x).hypot(es[i].y - es[j].y).max(1e-3);
        let next = |i: usize| {
            if i + 1 < n {
                Some(i + 1)
            } else if contour.closed {
                Some(0)
            } else {
                None
            }
        };
        let prev = |i: usize| {
            if i > 0 {
                Some(i - 1)
            } else if contour.closed {
                Some(n - 1)
            } else {
                None
            }
        };
        for it in 1..=self.max_iterations {
            let mut moved = 0.0f32;
            for i in 0..n {
                if is_fixed[i] {
                    continue;
                }
                // (Σ 1/ds_j I + λ ds̄ n nᵀ) μ_i = Σ μ_j / ds_j + λ ds̄ m n, over the neighbours j.
                let (mut a, mut rx, mut ry, mut ds) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
                for j in [prev(i), next(i)].into_iter().flatten() {
                    let d = gap(i, j);
                    a += 1.0 / d;
                    rx += mu[j].0 / d;
                    ry += mu[j].1 / d;
                    ds += 0.5 * d;
                }
                let (nx, ny) = (es[i].nx, es[i].ny);
                let m = normal[i];
                let l = if m.is_finite() { self.lambda * ds } else { 0.0 };
                let (bx, by) = (rx + l * m * nx, ry + l * m * ny);
                let (sxx, sxy, syy) = (a + l * nx * nx, l * nx * ny, a + l * ny * ny);
                let det = sxx * syy - sxy * sxy;
                let new = ((syy * bx - sxy * by) / det, (sxx * by - sxy * bx) / det);
                moved = moved.max((new.0 - mu[i].0).hypot(new.1 - mu[i].1));
                mu[i] = new;
            }
            if stop(&mu, moved) {
                return (mu, it);
            }
        }
        (mu, self.max_iterations)
    }
}

/// Gong, Brady & Wang's wave–diffusion (after Scott et al. 1988): each corner's full flow is
/// sent along the contour both ways at one edgel a step, half its strength each way; each step
/// the two travelling fields are smoothed by a small Gaussian ([1 2 1] / 4, the coupled
/// diffusion) and damped by `decay` (the wave does not conserve its value, so nearer corners
/// weigh more); a wave stops at the next corner or the contour's end. Every edgel keeps the
/// strength-weighted sum of what passes it; its flow is then its normal flow plus the tangential
/// component of that weighted corner flow. The steps needed are the arclength between adjacent
/// corners (and the diffusion's tail), not its square as Hildreth's sweeps; each step visits
/// every edgel, so serially the cost is edgels x steps, and on one processor an edgel (the
/// Transputer implementation the seed cites) it is the steps. Edgels that no wave reaches (a
/// contour without corners) keep the normal flow alone.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveDiffusion {
    /// Damping a step: a corner's weight at d edgels is about decay^d.
    pub decay: f32,
}

impl Default for WaveDiffusion {
    fn default() -> Self {
        WaveDiffusion { decay: 0.97 }
    }
}

impl Propagation for WaveDiffusion {
    fn propagate(
        &self,
        contour: &Contour,
        normal: &[f32],
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize) {
        let es = &contour.edgels;
        let n = es.len();
        let mut is_corner = vec![false; n];
        for &(i, _) in fixed {
            if i < n {
                is_corner[i] = true;
            }
        }
        // Per direction (towards higher, towards lower index): the travelling field of
        // (strength, strength · u, strength · v), and what each edgel has received.
        let mut received = vec![[0.0f32; 3]; n];
        let mut steps = 0usize;
        for dir in [1isize, -1] {
            let mut field = vec![[0.0f32; 3]; n];
            for &(i, (u, v)) in fixed {
                if i < n {
                    field[i] = [0.5, 0.5 * u, 0.5 * v];
                }
            }
            let step = |i: usize| -> Option<usize> {
                let j = i as isize + dir;
                if j >= 0 && (j as usize) < n {
                    Some(j as usize)
                } else if contour.closed {
                    Some(if dir > 0 { 0 } else { n - 1 })
                } else {
                    None
                }
            };
            let mut t = 0;
            let mut next = vec![[0.0f32; 3]; n];
            loop {
                // Advect one edgel; absorbed on arriving at a corner or falling off an end.
                next.iter_mut().for_each(|f| *f = [0.0; 3]);
                let mut alive = false;
                for (i, f) in field.iter().enumerate() {
                    if f[0] <= 1e-6 {
                        continue;
                    }
                    if let Some(j) = step(i) {
                        if is_corner[j] {
                            continue;
                        }
                        for k in 0..3 {
                            next[j][k] += f[k] * self.decay;
                        }
                        alive = true;
                    }
                }
                if !alive || t > 4 * n {
                    break;
                }
                // The coupled diffusion: [1 2 1] / 4 along the contour, not across corners.
                for (i, f) in field.iter_mut().enumerate() {
                    let nb = |j: Option<usize>| j.filter(|&j| !is_corner[j]).map(|j| next[j]);
                    let (a, b) = (nb(step_back(i, dir, n, contour.closed)), nb(step(i)));
                    let c = next[i];
                    *f = [0.0; 3];
                    if is_corner[i] {
                        continue;
                    }
                    let mut wsum = 0.5;
                    for k in 0..3 {
                        f[k] = 0.5 * c[k];
                    }
                    for x in [a, b].into_iter().flatten() {
                        wsum += 0.25;
                        for k in 0..3 {
                            f[k] += 0.25 * x[k];
                        }
                    }
                    for v in f.iter_mut() {
                        *v /= wsum;
                    }
                }
                for (r, f) in received.iter_mut().zip(&field) {
                    for k in 0..3 {
                        r[k] += f[k];
                    }
                }
                t += 1;
            }
            steps = steps.max(t);
        }
        let flow = es
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let m = if normal[i].is_finite() {
                    normal[i]
                } else {
                    0.0
                };
                if let Some(&(_, f)) = fixed.iter().find(|(j, _)| *j == i) {
                    return f;
                }
                let (tx, ty) = (-e.ny, e.nx);
                let r = received[i];
                let tau = if r[0] > 1e-9 {
                    (r[1] * tx + r[2] * ty) / r[0]
                } else {
                    0.0
                };
                (m * e.nx + tau * tx, m * e.ny + tau * ty)
            })
            .collect();
        (flow, steps)
    }
}

/// The edgel one step against `dir` from `i`.
fn step_back(i: usize, dir: isize, n: usize, closed: bool) -> Option<usize> {
    let j = i as isize - dir;
    if j >= 0 && (j as usize) < n {
        Some(j as usize)
    } else if closed {
        Some(if dir > 0 { n - 1 } else { 0 })
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::corners::synthetic;
    use crate::perception::edges::{Canny, CannyParams, Edgel};

    /// A scene translated by (u, v): every edgel's normal flow is n·(u, v).
    #[test]
    fn normal_flow_of_a_translation_is_the_normal_component() {
        let scene = |dx: f32, dy: f32| {
            synthetic::render(96, 96, move |x, y| {
                let (x, y) = (x - dx, y - dy);
                let disc = (x - 34.3).hypot(y - 40.6) <= 14.0;
                // A square rotated by 0.4 rad.
                let (s, c) = 0.4f32.sin_cos();
                let (px, py) = (x - 66.0, y - 58.0);
                let square = (c * px + s * py).abs() <= 11.0 && (-s * px + c * py).abs() <= 11.0;
                if disc {
                    190.0
                } else if square {
                    140.0
                } else {
                    60.0
                }
            })
        };
        for (u, v) in [(0.4f32, -0.3f32), (-0.8, 0.5), (0.1, 0.05)] {
            let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
            let mut canny = Canny::new(CannyParams::default());
            let contours = canny.contours(&f0);
            let flows = NormalFlow::new(NormalFlowParams::default())
                .compute(&f0, &f1, canny.params.sigma, &contours)
                .expect("same size");
            let mut errs = Vec::new();
            for (c, fl) in contours.iter().zip(&flows) {
                for (e, &n) in c.edgels.iter().zip(fl) {
                    if n.is_finite() {
                        errs.push((n - (e.nx * u + e.ny * v)).abs());
                    }
                }
            }
            errs.sort_by(f32::total_cmp);
            let (med, p90) = (errs[errs.len() / 2], errs[errs.len() * 9 / 10]);
            println!(
                "translation ({u}, {v}): {} edgels, normal-flow error median {med:.4} px, 90th percentile {p90:.4} px",
                errs.len()
            );
            assert!(errs.len() > 150, "{} edgels with normal flow", errs.len());
            assert!(
                med < 0.03 * (u.hypot(v) / 0.5).max(1.0),
                "median error {med}"
            );
            assert!(
                p90 < 0.08 * (u.hypot(v) / 0.5).max(1.0),
                "90th percentile {p90}"
            );
        }
    }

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
        let mut lk = PyramidLk::new(LkParams::default());
        for (u, v) in [(0.3f32, -0.2f32), (3.7, -2.2), (-7.4, 5.1)] {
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
                "motion ({u}, {v}): {} of {} tracked, end-point error median {med:.4} px, worst {:.4} px",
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

    /// A contour made directly: `n` edgels on a circle of radius `r`, closed.
    fn circle(n: usize, r: f32) -> Contour {
        let edgels: Vec<Edgel> = (0..n)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / n as f32;
                Edgel {
                    x: 100.0 + r * a.cos(),
                    y: 100.0 + r * a.sin(),
                    nx: a.cos(),
                    ny: a.sin(),
                    strength: 50.0,
                }
            })
            .collect();
        let mut arclength = vec![0.0];
        for w in edgels.windows(2) {
            arclength
                .push(arclength.last().expect("one") + (w[1].x - w[0].x).hypot(w[1].y - w[0].y));
        }
        Contour {
            edgels,
            arclength,
            closed: true,
            ends: [crate::perception::edges::End::Free; 2],
        }
    }

    /// A translating disc: the smoothest flow along its closed contour is the translation
    /// itself, from the normal flow measured on rendered frames.
    #[test]
    fn hildreth_recovers_a_translation_along_a_closed_contour() {
        let (u, v) = (0.4f32, -0.3f32);
        let scene = |dx: f32, dy: f32| {
            synthetic::render(96, 96, move |x, y| {
                if (x - dx - 47.3).hypot(y - dy - 45.8) <= 20.0 {
                    190.0
                } else {
                    60.0
                }
            })
        };
        let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
        let mut canny = Canny::new(CannyParams::default());
        let contours = canny.contours(&f0);
        assert_eq!(contours.len(), 1);
        let normal = NormalFlow::new(NormalFlowParams::default())
            .compute(&f0, &f1, canny.params.sigma, &contours)
            .expect("same size");
        let (mu, iterations) = Hildreth::default().propagate(&contours[0], &normal[0], &[]);
        let mut errs: Vec<f32> = mu.iter().map(|m| (m.0 - u).hypot(m.1 - v)).collect();
        errs.sort_by(f32::total_cmp);
        let med = errs[errs.len() / 2];
        println!(
            "hildreth on a translating disc: {} edgels, {iterations} sweeps, end-point error median {med:.4} px, worst {:.4} px",
            errs.len(),
            errs.last().expect("errors")
        );
        assert!(med < 0.03, "median {med}");
    }

    /// The seed's claim about Hildreth's scheme: the sweeps to converge grow with the square of
    /// the contour's length. Circles of 50 to 800 edgels, the normal flow of a translation.
    #[test]
    fn hildreth_sweeps_grow_with_the_square_of_the_length() {
        let (u, v) = (0.5f32, 0.2f32);
        let mut pts = Vec::new();
        for n in [50usize, 100, 200, 400, 800] {
            let c = circle(n, n as f32 / std::f32::consts::TAU);
            let normal: Vec<f32> = c.edgels.iter().map(|e| e.nx * u + e.ny * v).collect();
            // Sweeps until every edgel is within 0.01 px of the true flow: the update-size test
            // of `propagate` stops long contours early, their slow modes change little a sweep.
            let err = |mu: &[(f32, f32)]| {
                mu.iter()
                    .map(|m| (m.0 - u).hypot(m.1 - v))
                    .fold(0.0f32, f32::max)
            };
            let (mu, it) = Hildreth::default().sweep(&c, &normal, &[], |mu, _| err(mu) < 0.01);
            let worst = err(&mu);
            println!("hildreth, {n} edgels: {it} sweeps, worst error {worst:.4} px");
            pts.push(((n as f64).ln(), (it as f64).ln()));
        }
        // Least-squares slope of log sweeps against log length.
        let k = pts.len() as f64;
        let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (sx / k, sy / k);
        let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
        println!("hildreth: sweeps grow as length^{slope:.2}");
        assert!(slope > 1.7 && slope < 2.3, "exponent {slope:.2}");
    }

    /// Wave–diffusion on a translating square, its four corners tracked by Lucas–Kanade: the
    /// full flow along the contour between them against the translation; and the steps needed
    /// stay within the arclength between corners.
    #[test]
    fn wave_diffusion_propagates_corner_flow_along_the_contour() {
        let (u, v) = (0.6f32, -0.35f32);
        let scene = |dx: f32, dy: f32| {
            synthetic::render(96, 96, move |x, y| {
                let (s, c) = 0.3f32.sin_cos();
                let (px, py) = (x - dx - 48.2, y - dy - 47.6);
                if (c * px + s * py).abs() <= 22.0 && (-s * px + c * py).abs() <= 22.0 {
                    180.0
                } else {
                    60.0
                }
            })
        };
        let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
        let mut canny = Canny::new(CannyParams::default());
        let contours = canny.contours(&f0);
        let longest = contours
            .iter()
            .max_by_key(|c| c.edgels.len())
            .expect("a contour");
        let normal = NormalFlow::new(NormalFlowParams::default())
            .compute(&f0, &f1, canny.params.sigma, std::slice::from_ref(longest))
            .expect("same size");
        let cs: Vec<(f32, f32)> = crate::perception::corners::by_name("harris", 50)
            .expect("harris")
            .detect(&f0)
            .iter()
            .map(|c| (c.x, c.y))
            .collect();
        let tracked = PyramidLk::new(LkParams::default())
            .track(&f0, &f1, &cs)
            .expect("same size");
        // Each tracked corner onto the nearest edgel within 2 px.
        let mut fixed = Vec::new();
        for (c, t) in cs.iter().zip(&tracked) {
            let Some(t) = t else { continue };
            let (k, d) = longest
                .edgels
                .iter()
                .enumerate()
                .map(|(k, e)| (k, (e.x - c.0).hypot(e.y - c.1)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("edgels");
            if d < 2.0 {
                fixed.push((k, (t.0 - c.0, t.1 - c.1)));
            }
        }
        assert!(fixed.len() >= 4, "{} corners on the contour", fixed.len());
        let (flow, steps) = WaveDiffusion::default().propagate(longest, &normal[0], &fixed);
        let mut errs: Vec<f32> = flow.iter().map(|f| (f.0 - u).hypot(f.1 - v)).collect();
        errs.sort_by(f32::total_cmp);
        let med = errs[errs.len() / 2];
        let (hflow, sweeps) = Hildreth::default().propagate(longest, &normal[0], &fixed);
        let mut herrs: Vec<f32> = hflow.iter().map(|f| (f.0 - u).hypot(f.1 - v)).collect();
        herrs.sort_by(f32::total_cmp);
        println!(
            "square: {} edgels, {} corners; wave-diffusion {steps} steps, median error {med:.4} px; hildreth {sweeps} sweeps, median {:.4} px",
            flow.len(),
            fixed.len(),
            herrs[herrs.len() / 2]
        );
        assert!(med < 0.05, "median {med}");
        // Cost: a straight contour with corners every L edgels; the steps grow linearly with L
        // (the seed's claim), against Hildreth's square.
        let mut pts = Vec::new();
        for l in [25usize, 50, 100, 200, 400] {
            let c = {
                let edgels: Vec<Edgel> = (0..4 * l)
                    .map(|i| Edgel {
                        x: i as f32,
                        y: 10.0,
                        nx: 0.0,
                        ny: 1.0,
                        strength: 50.0,
                    })
                    .collect();
                let arclength = (0..4 * l).map(|i| i as f32).collect();
                Contour {
                    edgels,
                    arclength,
                    closed: false,
                    ends: [crate::perception::edges::End::Free; 2],
                }
            };
            let normal: Vec<f32> = vec![v; 4 * l];
            let fixed: Vec<(usize, (f32, f32))> =
                (0..=4).map(|k| ((k * l).min(4 * l - 1), (u, v))).collect();
            let (flow, steps) = WaveDiffusion::default().propagate(&c, &normal, &fixed);
            let worst = flow
                .iter()
                .map(|f| (f.0 - u).hypot(f.1 - v))
                .fold(0.0f32, f32::max);
            println!(
                "wave-diffusion, corners {l} edgels apart: {steps} steps, worst error {worst:.5} px"
            );
            assert!(worst < 1e-3);
            pts.push(((l as f64).ln(), (steps as f64).ln()));
        }
        // At most the arclength between corners and the diffusion's tail (measured 42, 70,
        // 123, 221 steps for 25-200 edgels; 308 at 400, where the damping ends the waves first),
        // where Hildreth's sweeps grow as the square.
        for (l, (_, ls)) in [25usize, 50, 100, 200, 400].iter().zip(&pts) {
            let steps = ls.exp().round() as usize;
            assert!(steps <= l + 25, "{steps} steps for corners {l} apart");
        }
    }
}
