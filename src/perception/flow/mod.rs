//! Optic flow along edges, the seed's way (§6), all its steps in [`EdgeFlow`]:
//!
//! 1. Canny contours of frame 0, broken at junctions ([`crate::perception::edges`]);
//! 2. corners (any detector) lying on them, their full flow by pyramidal Lucas–Kanade
//!    ([`PyramidLk`]);
//! 3. the normal flow along the contours ([`NormalFlow`]): at each edgel, the component of the
//!    image motion along the gradient from the motion constraint n·μ = −I_t / ‖∇I‖, the only
//!    component an edge alone determines (the aperture problem);
//! 4. the corners' flow propagated along each stretch of contour between them
//!    ([`Propagation`]: Hildreth's scheme, Gong & Brady's second-order one, Gong, Brady &
//!    Wang's wave–diffusion), not across the stems of T-junctions (see `stretches.rs`).
//!
//! The temporal derivative and the gradient are taken consistently: both frames smoothed by the
//! same Gaussian as the edges were found on, I_t the difference of the smoothed frames at the
//! edgel's pixel, the gradient the derivative of that Gaussian (not central differences of the
//! smoothed image, which are 15 % low where an edge's gradient peaks), averaged over the two
//! frames (so the constraint is the first-order one about the midpoint of the motion, accurate
//! to second order in the displacement). It holds for displacements well under the smoothing
//! scale; larger ones are measured from a start (the corners' flow carried along the contour, or
//! coarse to fine on the tracker's pyramids) and corrected there.

mod lk;
mod neighbours;
mod propagate;
mod stretches;

pub use lk::{LkParams, PyramidLk};
/// A radius, pixels, within which tracked corners carry their flow to an edgel no contour links
/// them to.
pub const NEIGHBOUR_RADIUS: f32 = 48.0;
/// The nearest corners' flow gives an edgel its tangential component only where its normal
/// component is within this of the edgel's measured normal flow, pixels.
pub const NEIGHBOUR_AGREEMENT: f32 = 0.3;
pub use propagate::{
    FlowMethod, GongBrady, Hildreth, METHODS, Measured, Propagation, Tangential, WaveDiffusion,
    method_by_name,
};

use super::PerceptionError;
use super::corners::{Corner, CornerDetector};
use super::edges::{Canny, CannyParams, Contour};
use super::image::{Gaussian, GradientBuffers, ImageF32, gaussian_gradient};
use neighbours::CornerGrid;
use stretches::{Stretch, on_contours, stretches};

/// Wall milliseconds of the edge flow's steps for one frame: figures, not results.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlowStepTimes {
    /// Canny edges and contours of frame 0.
    pub edges_ms: f64,
    /// The normal flow along the contours.
    pub normal_ms: f64,
    /// Corners of frame 0 (zero when the caller gives them).
    pub corners_ms: f64,
    /// Lucas–Kanade tracking of the corners.
    pub tracking_ms: f64,
    /// Propagation of the corners' flow along the contours.
    pub propagation_ms: f64,
}

impl FlowStepTimes {
    /// Each step with its name, in the order they run.
    pub fn named(&self) -> [(&'static str, f64); 5] {
        [
            ("edges", self.edges_ms),
            ("normal flow", self.normal_ms),
            ("corners", self.corners_ms),
            ("tracking", self.tracking_ms),
            ("propagation", self.propagation_ms),
        ]
    }

    /// The sum of `self` and `other`, step by step.
    pub fn add(&self, other: &FlowStepTimes) -> FlowStepTimes {
        FlowStepTimes {
            edges_ms: self.edges_ms + other.edges_ms,
            normal_ms: self.normal_ms + other.normal_ms,
            corners_ms: self.corners_ms + other.corners_ms,
            tracking_ms: self.tracking_ms + other.tracking_ms,
            propagation_ms: self.propagation_ms + other.propagation_ms,
        }
    }

    /// Every step's time times `k`.
    pub fn scale(&self, k: f64) -> FlowStepTimes {
        FlowStepTimes {
            edges_ms: self.edges_ms * k,
            normal_ms: self.normal_ms * k,
            corners_ms: self.corners_ms * k,
            tracking_ms: self.tracking_ms * k,
            propagation_ms: self.propagation_ms * k,
        }
    }
}

/// Per edgel of a contour, a flow to start measuring from (None where there is none).
pub type PriorFlow = Vec<Option<(f32, f32)>>;

#[derive(Debug, Clone, PartialEq)]
/// Parameters of the normal-flow measurement along the contours.
pub struct NormalFlowParams {
    /// Edgels whose mean gradient magnitude is below this get no normal flow (NaN), gray
    /// levels per pixel.
    pub min_gradient: f32,
    /// Steps of the constraint at the edge scale, each from where the last put the edgel in
    /// frame 1 (Newton's method along the normal), where the first is beyond `linear_range`.
    pub iterations: usize,
    /// A first step up to this (pixels) is final: within it the single midpoint step is more
    /// accurate than steps from interpolated positions (0.010 px against 0.032 px median on a
    /// translation of 0.5 px).
    pub linear_range: f32,
    /// An edgel whose last step is larger than this (pixels) gets no normal flow.
    pub converged: f32,
    /// For the second-order measurement at a coarser scale: the largest difference, pixels,
    /// between the normal flow there and at the edges' scale.
    pub scale_agreement: f32,
}

impl Default for NormalFlowParams {
    fn default() -> Self {
        NormalFlowParams {
            min_gradient: 4.0,
            iterations: 3,
            linear_range: 0.5,
            converged: 0.1,
            scale_agreement: 0.2,
        }
    }
}

/// The normal flow of the contours of one frame into the next, with its working buffers.
pub struct NormalFlow {
    /// The measurement's settings.
    pub params: NormalFlowParams,
    g: Option<Gaussian>,
    buf: GradientBuffers,
    /// Smoothed image and gradient of frame 0 and frame 1.
    frames: [[ImageF32; 3]; 2],
    /// Set by a caller that knows the next call's frame0 is this call's frame1, at the same
    /// sigma (a sequence): its smoothing is then kept. Cleared by each call.
    pub(super) reuse_first: bool,
}

impl NormalFlow {
    /// A measurement with empty buffers; they grow to the first frame's size.
    pub fn new(params: NormalFlowParams) -> NormalFlow {
        let e = || ImageF32::new(1, 1);
        NormalFlow {
            params,
            g: None,
            buf: GradientBuffers::default(),
            frames: [[e(), e(), e()], [e(), e(), e()]],
            reuse_first: false,
        }
    }

    /// For each of `contours` (edges of `frame0`), the normal flow of each edgel into `frame1`:
    /// pixels a frame along the edgel's unit gradient (nx, ny); NaN where the gradient is too
    /// weak or the edgel lies outside the image. Both frames are smoothed at `sigma` (that of
    /// the edge detector) and differentiated by the derivative of that Gaussian. Valid for
    /// motions well under `sigma`; [`NormalFlow::compute_coarse_to_fine`] for larger ones.
    pub fn compute(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        sigma: f32,
        contours: &[Contour],
    ) -> Result<Vec<Vec<f32>>, PerceptionError> {
        self.compute_coarse_to_fine(frame0, frame1, sigma, contours, None, None)
    }

    /// The smoothed frame the next call will take as frame 0's without smoothing it again (the
    /// last call's frame 1, where a caller has set `reuse_first`), if it was smoothed by `g`.
    fn kept_first(&self, g: &Gaussian) -> Option<&ImageF32> {
        let kept = self.g.as_ref()?;
        (self.reuse_first && kept.sigma == g.sigma && kept.weights == g.weights)
            .then_some(&self.frames[1][0])
    }

    /// As [`NormalFlow::compute`], first estimating each edgel's normal displacement coarse to
    /// fine on `pyramids` (of frame 0 and frame 1, as [`PyramidLk::pyramids`]: image and
    /// gradients per level, level l at 1/2^l scale): at each level from the top, two steps of
    /// the same constraint along the edgel's normal, frame 1 sampled where the estimate so far
    /// puts the edgel (each step at most a pixel of that level). The last step at `sigma` is
    /// then only a correction, within the constraint's linear range even where the edge moved
    /// several pixels. Without pyramids the estimate starts at zero.
    ///
    /// Where `prior` (per contour, per edgel) has a flow, the estimate starts from it and goes
    /// straight to the last steps, frame 1 sampled at the prior's full displacement and the
    /// steps taken along the normal from there: on a texture the image varies along an edge
    /// too, and sampling where the normal component alone puts the edgel compares it with
    /// another part of the edge (on a photograph zoomed by 5.3 %, the normal flow's median error
    /// was 0.21 px and half the edgels unmeasured even from the exact normal component; 0.024 px
    /// and 17 % from the exact full flow). An edgel whose start settles on no edge is not
    /// measured: coarse to fine along the normal from zero settled on the wrong edge of a
    /// texture for most of those (90th percentile of the error 1.3 px against 0.18 px without
    /// it). On repetitive structure (racking) the pyramid's levels can settle on the
    /// neighbouring edge even without texture, which the prior avoids.
    pub fn compute_coarse_to_fine(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        sigma: f32,
        contours: &[Contour],
        pyramids: Option<[&[[ImageF32; 3]]; 2]>,
        prior: Option<&[PriorFlow]>,
    ) -> Result<Vec<Vec<f32>>, PerceptionError> {
        if (frame0.width, frame0.height) != (frame1.width, frame1.height) {
            return Err(PerceptionError::size_mismatch(
                (frame0.width, frame0.height),
                (frame1.width, frame1.height),
            ));
        }
        let sigma = sigma.max(0.3);
        if self.g.as_ref().is_none_or(|g| g.sigma != sigma) {
            self.g = Some(Gaussian::new(sigma));
            self.reuse_first = false;
        }
        let g = self.g.as_ref().expect("set just above");
        let reuse = std::mem::take(&mut self.reuse_first)
            && (self.frames[1][0].width, self.frames[1][0].height) == (frame1.width, frame1.height);
        if reuse {
            // frame0 is the last call's frame1, at the same sigma: its smoothing is done.
            self.frames.swap(0, 1);
            let [s, gx, gy] = &mut self.frames[1];
            gaussian_gradient(frame1, g, &mut self.buf, s, gx, gy);
        } else {
            for (img, [s, gx, gy]) in [frame0, frame1].into_iter().zip(self.frames.iter_mut()) {
                gaussian_gradient(img, g, &mut self.buf, s, gx, gy);
            }
        }
        let at = Measure {
            frames: &self.frames,
            params: &self.params,
            pyramids,
        };
        Ok(contours
            .iter()
            .enumerate()
            .map(|(ci, c)| {
                c.edgels
                    .iter()
                    .enumerate()
                    .map(|(ei, e)| {
                        let start = prior.and_then(|p| p.get(ci)?.get(ei).copied().flatten());
                        // From the prior where there is one: coarse to fine along the normal
                        // from it would compare the edgel with other parts of a textured edge.
                        at.edgel(e, start)
                    })
                    .collect()
            })
            .collect())
    }
}

/// The normal-flow measurement of one edgel on the frames of a [`NormalFlow`].
struct Measure<'a> {
    frames: &'a [[ImageF32; 3]; 2],
    params: &'a NormalFlowParams,
    pyramids: Option<[&'a [[ImageF32; 3]]; 2]>,
}

impl Measure<'_> {
    /// The normal flow of `e`, from the full displacement `start` (straight to the last steps
    /// at the edges' scale, along the normal from there) or, without one, coarse to fine on the pyramids (from zero
    /// without them); NaN where it cannot be measured.
    fn edgel(&self, e: &super::edges::Edgel, start: Option<(f32, f32)>) -> f32 {
        let [[s0, g0x, g0y], [s1, g1x, g1y]] = self.frames;
        let (w, h) = (s0.width, s0.height);
        let min_g = self.params.min_gradient;
        let min2 = min_g * min_g;
        // At the edgel's pixel: the midpoint form below holds to second order anywhere, not
        // only on the edge's centre line, and needs no interpolation of a gradient that peaks
        // across the edge.
        let (x, y) = (e.x.round(), e.y.round());
        if x < 0.0 || y < 0.0 || x as usize >= w || y as usize >= h {
            return f32::NAN;
        }
        let (nx, ny) = (e.nx, e.ny);
        // Frame 1 is sampled at the start's full displacement p plus d along the normal: on a
        // texture, the image varies along an edge too, and a start that moved the edgel by its
        // normal component alone would compare it with another part of the edge.
        let p = start.unwrap_or((0.0, 0.0));
        let mut d = 0.0f32;
        if let (None, Some([p0, p1])) = (start, self.pyramids) {
            let top = p0.len().min(p1.len());
            for l in (1..top).rev() {
                let sc = 1.0 / (1u32 << l) as f32;
                for _ in 0..2 {
                    let at0 = (x * sc, y * sc);
                    let at1 = ((x + d * nx) * sc, (y + d * ny) * sc);
                    let (Some([a, ax, ay]), Some([b, bx, by])) =
                        (sample3(&p0[l], at0), sample3(&p1[l], at1))
                    else {
                        break;
                    };
                    let gn = 0.5 * ((ax + bx) * nx + (ay + by) * ny);
                    if gn.abs() < min_g {
                        break;
                    }
                    d += (-(b - a) / gn).clamp(-1.0, 1.0) / sc;
                }
            }
        }
        let (x, y) = (x as usize, y as usize);
        // The last steps at `sigma`. A first step within `linear_range` is taken as it is (the
        // midpoint form is accurate to second order in it); a larger one is repeated from where
        // it put the edgel in frame 1, until the correction is small, and an edgel still moving
        // by more than `converged` after `iterations` is not measured (the constraint has
        // settled on no edge, or oscillates between two).
        let mut step = f32::INFINITY;
        for k in 0..self.params.iterations.max(1) {
            let at1 = (x as f32 + p.0 + d * nx, y as f32 + p.1 + d * ny);
            let Some([i1, h1x, h1y]) = bilinear3([s1, g1x, g1y], at1.0, at1.1) else {
                return f32::NAN;
            };
            let it = i1 - s0.get(x, y);
            let ix = 0.5 * (g0x.get(x, y) + h1x);
            let iy = 0.5 * (g0y.get(x, y) + h1y);
            let m2 = ix * ix + iy * iy;
            if m2 < min2 {
                return f32::NAN;
            }
            // μ·∇I = −I_t: along the unit gradient n·μ = −I_t/‖∇I‖, reported along the edgel's
            // own normal (the same direction up to a small angle).
            let m = m2.sqrt();
            let along = (ix * nx + iy * ny) / m;
            step = -it / m * along.signum();
            d += step;
            if step.abs() < 0.01 || (k == 0 && step.abs() <= self.params.linear_range) {
                step = 0.0;
                break;
            }
        }
        if step.abs() > self.params.converged {
            return f32::NAN;
        }
        p.0 * nx + p.1 * ny + d
    }
}

/// `img` at (x, y) by bilinear interpolation; None outside the pixel centres.
fn bilinear(img: &ImageF32, x: f32, y: f32) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0) {
        return None;
    }
    let (ix, iy) = (x as usize, y as usize);
    if ix + 1 >= img.width || iy + 1 >= img.height {
        // On the last row or column exactly: no neighbour needed.
        return (ix < img.width && iy < img.height && x == ix as f32 && y == iy as f32)
            .then(|| img.get(ix, iy));
    }
    let (fx, fy) = (x - ix as f32, y - iy as f32);
    let r0 = &img.data[iy * img.stride + ix..][..2];
    let r1 = &img.data[(iy + 1) * img.stride + ix..][..2];
    Some(
        (1.0 - fx) * (1.0 - fy) * r0[0]
            + fx * (1.0 - fy) * r0[1]
            + (1.0 - fx) * fy * r1[0]
            + fx * fy * r1[1],
    )
}

/// Image and both gradients of a pyramid level at (x, y).
fn sample3(level: &[ImageF32; 3], at: (f32, f32)) -> Option<[f32; 3]> {
    bilinear3([&level[0], &level[1], &level[2]], at.0, at.1)
}

/// Three images of one size at (x, y), sharing the interpolation weights.
fn bilinear3(imgs: [&ImageF32; 3], x: f32, y: f32) -> Option<[f32; 3]> {
    let img = imgs[0];
    if !(x >= 0.0 && y >= 0.0) {
        return None;
    }
    let (ix, iy) = (x as usize, y as usize);
    if ix + 1 >= img.width || iy + 1 >= img.height {
        return Some([
            bilinear(imgs[0], x, y)?,
            bilinear(imgs[1], x, y)?,
            bilinear(imgs[2], x, y)?,
        ]);
    }
    let (fx, fy) = (x - ix as f32, y - iy as f32);
    let w = [
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    ];
    // Written out for each image (through `array::map` the closure was not inlined: a tenth
    // of the normal flow's time).
    #[inline(always)]
    fn at(m: &ImageF32, ix: usize, iy: usize, w: &[f32; 4]) -> f32 {
        let r0 = &m.data[iy * m.stride + ix..][..2];
        let r1 = &m.data[(iy + 1) * m.stride + ix..][..2];
        w[0] * r0[0] + w[1] * r0[1] + w[2] * r1[0] + w[3] * r1[1]
    }
    Some([
        at(imgs[0], ix, iy, &w),
        at(imgs[1], ix, iy, &w),
        at(imgs[2], ix, iy, &w),
    ])
}

impl NormalFlow {
    /// Gong & Brady's second-order measurement ([`Tangential`]) at each edgel of `contours`,
    /// from the frames of the last [`NormalFlow::compute`] and its `normal` flow. The Hessian
    /// is the central difference of the (frame-averaged) Gaussian-derivative gradients, and
    /// ∇I_t the central difference of the smoothed frames' difference: the same operator on
    /// both sides of tᵀHμ = −∇I_t·t, so the discretisation's attenuation cancels.
    pub fn tangential(
        &self,
        contours: &[Contour],
        normal: &[Vec<f32>],
        prior: Option<&[PriorFlow]>,
    ) -> Vec<Vec<Tangential>> {
        let [[s0, g0x, g0y], [s1, g1x, g1y]] = &self.frames;
        let (w, h) = (s0.width, s0.height);
        let unknown = Tangential {
            value: f32::NAN,
            bend: 0.0,
        };
        contours
            .iter()
            .zip(normal)
            .enumerate()
            .map(|(ci, (c, nf))| {
                c.edgels
                    .iter()
                    .zip(nf)
                    .enumerate()
                    .map(|(ei, (e, &m))| {
                        let (x, y) = (e.x.round() as usize, e.y.round() as usize);
                        if !m.is_finite() || x < 1 || y < 1 || x + 1 >= w || y + 1 >= h {
                            return unknown;
                        }
                        // Frame 1 is sampled displaced by the prior flow p (or the normal flow
                        // alone), and the constraints solved for the rest μ − p.
                        let p = prior
                            .and_then(|p| p.get(ci)?.get(ei).copied().flatten())
                            .unwrap_or((m * e.nx, m * e.ny));
                        let at1 = |x: usize, y: usize, img: &ImageF32| {
                            bilinear(img, x as f32 + p.0, y as f32 + p.1)
                        };
                        let mut px = [[0.0f32; 3]; 5];
                        for (slot, (u, v)) in px.iter_mut().zip([
                            (x, y),
                            (x + 1, y),
                            (x - 1, y),
                            (x, y + 1),
                            (x, y - 1),
                        ]) {
                            let (Some(a), Some(b), Some(i1)) =
                                (at1(u, v, g1x), at1(u, v, g1y), at1(u, v, s1))
                            else {
                                return unknown;
                            };
                            *slot = [
                                0.5 * (g0x.get(u, v) + a),
                                0.5 * (g0y.get(u, v) + b),
                                i1 - s0.get(u, v),
                            ];
                        }
                        let [c0, xp, xm, yp, ym] = px;
                        let hxx = 0.5 * (xp[0] - xm[0]);
                        let hyy = 0.5 * (yp[1] - ym[1]);
                        let hxy = 0.25 * (yp[0] - ym[0] + xp[1] - xm[1]);
                        let itx = 0.5 * (xp[2] - xm[2]);
                        let ity = 0.5 * (yp[2] - ym[2]);
                        // The two constraints at this pixel in its own gradient direction ĝ
                        // (that of the normal flow m): ĝ·μ = m and (Ht̂)·μ = −∇I_t·t̂, t̂ = ĝ
                        // turned a right angle; their determinant is t̂ᵀHt̂. The tangential
                        // component is then taken along the edgel's own tangent.
                        let (ix, iy) = (c0[0], c0[1]);
                        let g = ix.hypot(iy).max(1e-6);
                        let along = (ix * e.nx + iy * e.ny).signum();
                        let (nx, ny) = (along * ix / g, along * iy / g);
                        let (tx, ty) = (-ny, nx);
                        let (htx, hty) = (hxx * tx + hxy * ty, hxy * tx + hyy * ty);
                        let tht = tx * htx + ty * hty;
                        if tht.abs() < 1e-6 {
                            return Tangential {
                                value: f32::NAN,
                                bend: tht,
                            };
                        }
                        let rhs = -(itx * tx + ity * ty);
                        let mr = m - (p.0 * nx + p.1 * ny);
                        // The first-order constraint at this scale must agree with the normal
                        // flow measured at the edges' scale: where it does not, the coarser
                        // kernel sees another motion too (an occluding edge near), and its
                        // second derivatives are no measurement of this edge's.
                        let coarse = -c0[2] / g;
                        if (coarse - mr).abs() > self.params.scale_agreement {
                            return unknown;
                        }
                        // Cramer's rule on [n; Ht] (μ − p) = [m − n·p; rhs].
                        let ux = p.0 + (mr * hty - ny * rhs) / tht;
                        let uy = p.1 + (nx * rhs - mr * htx) / tht;
                        Tangential {
                            value: -e.ny * ux + e.nx * uy,
                            bend: tht,
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// Parameters of the whole edge-based flow ([`EdgeFlow`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FlowParams {
    /// Edge detection (the contours the flow lives on).
    pub canny: CannyParams,
    /// Normal flow along the contours.
    pub normal: NormalFlowParams,
    /// Pyramidal Lucas–Kanade tracking of the corners.
    pub lk: LkParams,
    /// A corner lies on a contour when an edgel of it is this close, pixels.
    pub on_contour: f32,
    /// Arclength from a junction (a contour's end there, or the stem's end at a T) within which
    /// the normal flow is not used by the propagation, pixels.
    pub junction_margin: f32,
}

impl Default for FlowParams {
    fn default() -> Self {
        FlowParams {
            canny: CannyParams::default(),
            normal: NormalFlowParams::default(),
            // 15 x 15 rather than OpenCV's 21 x 21, and iterated to a thousandth of a pixel on
            // the image (to 0.05 px of a coarse level, whose estimate only starts the next): on
            // rendered frames of the robot driving, the corners' median error is 0.129 px
            // against 0.153 px (a window that spans less of the surfaces' perspective warp).
            // OpenCV's 0.01 px took half the steps at the image level (4-5 a corner against 8)
            // and moved no median end-point error by more than 0.002 px on eight drives, but
            // the time to contact's slant, a second-order property of the corners' flow, got
            // worse: `tests/ttc.rs` groups at a true 30-60° within 10° of it, 7 of 11 against
            // 7 of 9.
            lk: LkParams {
                half_window: 7,
                epsilon: 0.001,
                coarse_epsilon: Some(0.05),
                ..LkParams::default()
            },
            on_contour: 2.0,
            junction_margin: 5.0,
        }
    }
}

/// The full flow at a corner lying on a contour: where it is in frame 0 and its displacement
/// into frame 1, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerFlow {
    /// Corner x in frame 0, pixels (x right).
    pub x: f32,
    /// Corner y in frame 0, pixels (y down).
    pub y: f32,
    /// Displacement along x into frame 1, pixels.
    pub u: f32,
    /// Displacement along y into frame 1, pixels.
    pub v: f32,
}

/// Where an edgel's full flow comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlowSource {
    /// Propagated along its contour from a tracked corner at an end of its stretch (the seed's
    /// scheme), or a corner's own tracked flow.
    Contour,
    /// Its measured normal flow, with the tangential component from the nearest tracked
    /// corners' (local affine) flow: no stretch of contour links it to a corner.
    Neighbours,
    /// Its normal flow alone, propagated along a stretch no corner reaches and none near: the
    /// aperture problem unsolved, the tangential component unknown (taken as the smoothest).
    NormalOnly,
    /// No estimate: (u, v) are NaN (no normal flow measured and no corner to carry).
    None,
}

impl FlowSource {
    /// The source's name in the JSON of `agv flow`.
    pub fn name(&self) -> &'static str {
        match self {
            FlowSource::Contour => "contour",
            FlowSource::Neighbours => "neighbours",
            FlowSource::NormalOnly => "normal-only",
            FlowSource::None => "none",
        }
    }
}

/// The flow at an edgel, and the normal flow measured there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgelFlow {
    /// Full flow along x, pixels per frame; NaN where there is no estimate (`source` says).
    pub u: f32,
    /// Full flow along y, pixels per frame; NaN where there is no estimate.
    pub v: f32,
    /// The measured normal component along the edgel's (nx, ny), NaN where it could not be
    /// measured (too weak a gradient, or the constraint settled on no edge).
    pub normal: f32,
    /// Where (u, v) comes from.
    pub source: FlowSource,
}

impl EdgelFlow {
    /// Whether a corner's flow reached it along its contour.
    pub fn anchored(&self) -> bool {
        self.source == FlowSource::Contour
    }

    /// The full flow, if there is an estimate.
    pub fn flow(&self) -> Option<(f32, f32)> {
        (self.source != FlowSource::None).then_some((self.u, self.v))
    }
}

/// The edge-based flow of one frame into the next.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlowField {
    /// The frames' size, pixels: width, height.
    pub size: (usize, usize),
    /// The contours of frame 0.
    pub contours: Vec<Contour>,
    /// Per contour, per edgel.
    pub edgels: Vec<Vec<EdgelFlow>>,
    /// The tracked corners that lie on a contour.
    pub corners: Vec<CornerFlow>,
    /// Corners detected, and those lying on a contour that the tracker lost.
    pub detected: usize,
    /// Corners lying on a contour that the tracker lost.
    pub lost: usize,
    /// The most iterations (sweeps or wave steps) any contour took, and their sum.
    pub max_iterations: usize,
    /// Sum of the iterations over the contours.
    pub total_iterations: usize,
}

/// The seed's edge-based optic flow, all its steps: Canny contours of frame 0; corners (any
/// detector) lying on them, their full flow by pyramidal Lucas–Kanade; the normal flow along
/// the contours (and the second-order measurement for Gong–Brady); the corners' flow
/// propagated along each contour by the chosen scheme. Buffers are kept between calls.
pub struct EdgeFlow {
    /// The flow's settings.
    pub params: FlowParams,
    canny: Canny,
    normal: NormalFlow,
    /// The frames at the second-order scale, for a scheme that wants one.
    second: NormalFlow,
    lk: PyramidLk,
    detector: Box<dyn CornerDetector>,
    method: Box<dyn Propagation>,
    /// Milliseconds of the last call's steps (for the figures `agv flow --repeat` and the run
    /// summary print; not part of the result).
    pub stage_ms: FlowStepTimes,
    /// The last frame pushed and its corners, if given; a spare buffer for the next.
    previous: Option<(ImageF32, Option<Vec<Corner>>)>,
    spare: Option<ImageF32>,
    /// Whether the trackers hold the last pushed frame's smoothing and pyramid.
    sequence: bool,
}

impl EdgeFlow {
    /// A flow pipeline with its corner detector and propagation scheme.
    pub fn new(
        params: FlowParams,
        detector: Box<dyn CornerDetector>,
        method: Box<dyn Propagation>,
    ) -> EdgeFlow {
        EdgeFlow {
            canny: Canny::new(params.canny.clone()),
            normal: NormalFlow::new(params.normal.clone()),
            second: NormalFlow::new(params.normal.clone()),
            lk: PyramidLk::new(params.lk.clone()),
            detector,
            method,
            params,
            stage_ms: FlowStepTimes::default(),
            previous: None,
            spare: None,
            sequence: false,
        }
    }

    /// Track points of the last computed flow's frame 0 again into its frame 1, each from a
    /// guess of where it went ([`PyramidLk::track_from`] on the pyramids kept from that flow).
    /// The motion segmentation starts corners at the place the camera's own motion predicts.
    pub fn track_from(
        &self,
        points: &[(f32, f32)],
        guesses: &[(f32, f32)],
    ) -> Vec<Option<(f32, f32)>> {
        self.lk.track_from(points, guesses)
    }

    /// The corner detector's name.
    pub fn detector(&self) -> &str {
        self.detector.name()
    }

    /// The propagation scheme's name.
    pub fn method(&self) -> &str {
        self.method.name()
    }

    /// The flow from `frame0` to `frame1` (same size).
    pub fn compute(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
    ) -> Result<FlowField, PerceptionError> {
        // The trackers now hold these frames, not the sequence's.
        self.sequence = false;
        self.compute_with(frame0, frame1, None)
    }

    /// One frame of a sequence: the flow from the frame pushed last to `frame` (None for the
    /// first), with `corners` of `frame` if the caller has them (the stereo stage's), else the
    /// detector runs on it. The last frame's smoothing and pyramid are kept, so each frame is
    /// smoothed and its pyramid built once.
    pub fn push(
        &mut self,
        frame: &ImageF32,
        corners: Option<Vec<Corner>>,
    ) -> Result<Option<FlowField>, PerceptionError> {
        let out = match self.previous.take() {
            Some((f0, c0)) => {
                if (f0.width, f0.height) != (frame.width, frame.height) {
                    return Err(PerceptionError::SequenceSize {
                        frame: (frame.width, frame.height),
                        sequence: (f0.width, f0.height),
                    });
                }
                self.lk.reuse_first = self.sequence;
                self.normal.reuse_first = self.sequence;
                // The second-order scale's frames too (a scheme that has one computes them every
                // call; otherwise they stay unset and the flag finds nothing to reuse).
                self.second.reuse_first = self.sequence;
                let field = self.compute_with(&f0, frame, c0);
                self.spare = Some(f0);
                Some(field?)
            }
            None => {
                // The first frame: smooth it and build its pyramid as a frame1 would be, so the
                // next push finds them.
                self.lk.track(frame, frame, &[])?;
                self.lk.complete();
                self.normal
                    .compute(frame, frame, self.params.canny.sigma, &[])?;
                None
            }
        };
        let mut keep = self.spare.take().unwrap_or_else(|| ImageF32::new(1, 1));
        keep.clone_from(frame);
        self.previous = Some((keep, corners));
        self.sequence = true;
        Ok(out)
    }

    /// [`EdgeFlow::push`] with the frame's corners to come later ([`EdgeFlow::give_corners`]):
    /// the flow from the last frame to this one needs only the last frame's corners, so this
    /// frame's may be found meanwhile, on another thread. Pushing with no corners, then giving
    /// them before the next push, leaves the same state as pushing with them.
    pub fn push_frame(&mut self, frame: &ImageF32) -> Result<Option<FlowField>, PerceptionError> {
        self.push(frame, None)
    }

    /// The corners of the frame pushed last, for the next push's flow (nothing before a push,
    /// or after a reset).
    pub fn give_corners(&mut self, corners: Vec<Corner>) {
        if let Some((_, c)) = self.previous.as_mut() {
            *c = Some(corners);
        }
    }

    /// Forget the sequence: the next [`EdgeFlow::push`] starts a new one.
    pub fn reset(&mut self) {
        self.previous = None;
        self.sequence = false;
    }

    fn compute_with(
        &mut self,
        frame0: &ImageF32,
        frame1: &ImageF32,
        corners0: Option<Vec<Corner>>,
    ) -> Result<FlowField, PerceptionError> {
        if (frame0.width, frame0.height) != (frame1.width, frame1.height) {
            return Err(PerceptionError::size_mismatch(
                (frame0.width, frame0.height),
                (frame1.width, frame1.height),
            ));
        }
        let mut clock = Clock::start();
        // In a sequence frame 0 was the last call's frame 1, which the normal flow smoothed at
        // the edges' sigma: the same smoothing as the edge detector's, which then need not
        // smooth it again.
        let kept = self
            .canny
            .gaussian()
            .and_then(|g| self.normal.kept_first(g));
        let contours = match kept {
            Some(s) if (s.width, s.height) == (frame0.width, frame0.height) => {
                self.canny.contours_of_smoothed(s)
            }
            _ => self.canny.contours(frame0),
        };
        self.stage_ms.edges_ms = clock.lap();
        let detected = match corners0 {
            Some(c) => c,
            None => self.detector.detect(frame0),
        };
        self.stage_ms.corners_ms = clock.lap();
        let on = on_contours(&contours, &detected, self.params.on_contour);
        // Track the corners that lie on some contour.
        let mut on_some = vec![false; detected.len()];
        for &(k, _) in on.iter().flatten() {
            on_some[k] = true;
        }
        let keep: Vec<usize> = (0..detected.len()).filter(|&k| on_some[k]).collect();
        let pts: Vec<(f32, f32)> = keep
            .iter()
            .map(|&k| (detected[k].x, detected[k].y))
            .collect();
        let tracked = self.lk.track(frame0, frame1, &pts)?;
        // Frame 1's gradients: for the normal flow's coarse-to-fine steps, and the next frame.
        self.lk.complete();
        self.stage_ms.tracking_ms = clock.lap();
        let mut flow_of = vec![None; detected.len()];
        let mut corners = Vec::new();
        for ((&k, p), t) in keep.iter().zip(&pts).zip(&tracked) {
            if let Some(t) = t {
                let f = (t.0 - p.0, t.1 - p.1);
                flow_of[k] = Some(f);
                corners.push(CornerFlow {
                    x: p.0,
                    y: p.1,
                    u: f.0,
                    v: f.1,
                });
            }
        }
        // The stretches of contour between tracked corners, each with the corner flows it may
        // take at its ends (not at the stems of T-junctions).
        let parts = stretches(&contours, &on, &flow_of, self.params.on_contour);
        // The normal flow coarse to fine on the tracker's pyramids, from the corners' flow
        // interpolated along each stretch where there is one.
        let mut prior: Vec<PriorFlow> = contours
            .iter()
            .map(|c| vec![None; c.edgels.len()])
            .collect();
        for p in &parts {
            for (&i, f) in p.idx.iter().zip(p.interpolated()) {
                prior[p.of][i] = f;
            }
        }
        // Where no stretch links an edgel to a corner: the nearest corners' flow (at knots
        // along the contour, interpolated between them where the field is smooth).
        let grid = CornerGrid::new(
            frame0.width,
            frame0.height,
            NEIGHBOUR_RADIUS,
            corners.iter().map(|c| [c.x, c.y, c.u, c.v]).collect(),
        );
        let neighbour: Vec<PriorFlow> = contours
            .iter()
            .zip(&prior)
            .map(|(c, pr)| grid.along(c, |i| pr[i].is_none()))
            .collect();
        let start: Vec<PriorFlow> = prior
            .iter()
            .zip(&neighbour)
            .map(|(a, b)| a.iter().zip(b).map(|(a, b)| a.or(*b)).collect())
            .collect();
        let normal = self.normal.compute_coarse_to_fine(
            frame0,
            frame1,
            self.params.canny.sigma,
            &contours,
            Some(self.lk.pyramids()),
            Some(&start),
        )?;
        let tangential = match self.method.second_order_scale() {
            Some(sigma) => {
                // The frames at the coarser scale; the normal flow and the prior from above.
                self.second.compute(frame0, frame1, sigma, &[])?;
                self.second.tangential(&contours, &normal, Some(&prior))
            }
            None => Vec::new(),
        };
        self.stage_ms.normal_ms = clock.lap();
        let mut field = FlowField {
            size: (frame0.width, frame0.height),
            detected: detected.len(),
            lost: pts.len() - corners.len(),
            corners,
            edgels: contours
                .iter()
                .zip(&normal)
                .map(|(c, n)| {
                    c.edgels
                        .iter()
                        .zip(n)
                        .map(|(_, &normal)| EdgelFlow {
                            u: f32::NAN,
                            v: f32::NAN,
                            normal,
                            source: FlowSource::None,
                        })
                        .collect()
                })
                .collect(),
            ..Default::default()
        };
        let (mut nb, mut tb) = (Vec::new(), Vec::new());
        for p in &parts {
            let Stretch { of, idx, .. } = p;
            nb.clear();
            nb.extend(idx.iter().map(|&i| normal[*of][i]));
            // Near a junction the smoothing sees the other edges too, and the normal flow there
            // is partly theirs (the occluder's, at a T): not used within `junction_margin` of
            // an end at a junction or the stem of a T.
            let al = &p.contour.arclength;
            let len = al.last().copied().unwrap_or(0.0);
            for (j, v) in nb.iter_mut().enumerate() {
                if (p.junction[0] && al[j] < self.params.junction_margin)
                    || (p.junction[1] && len - al[j] < self.params.junction_margin)
                {
                    *v = f32::NAN;
                }
            }
            tb.clear();
            if let Some(t) = tangential.get(*of) {
                tb.extend(idx.iter().map(|&i| t[i]));
            }
            let measured = Measured {
                normal: &nb,
                tangential: &tb,
            };
            let (mu, it) = self.method.propagate(&p.contour, measured, &p.fixed);
            field.max_iterations = field.max_iterations.max(it);
            field.total_iterations += it;
            let source = if !p.fixed.is_empty() {
                FlowSource::Contour
            } else if nb.iter().any(|v| v.is_finite()) {
                FlowSource::NormalOnly
            } else {
                // Nothing measured along it and no corner at its ends: no estimate.
                continue;
            };
            for (&i, &(u, v)) in idx.iter().zip(&mu) {
                let e = &mut field.edgels[*of][i];
                if e.source == FlowSource::Contour || !(u.is_finite() && v.is_finite()) {
                    continue;
                }
                (e.u, e.v, e.source) = (u, v, source);
            }
        }
        // Edgels no corner reached along a contour, with a normal flow and corners near: the
        // normal flow with the tangential component of the corners' flow.
        for ((c, fl), nb) in contours.iter().zip(&mut field.edgels).zip(&neighbour) {
            for ((e, f), p) in c.edgels.iter().zip(fl.iter_mut()).zip(nb) {
                // The corners' flow must agree with the edgel's own normal flow: where it does
                // not, they move with another surface (an occluder beside it), and their
                // tangential component is not this edge's.
                if let (FlowSource::NormalOnly | FlowSource::None, Some((pu, pv))) = (f.source, p)
                    && f.normal.is_finite()
                    && (f.normal - (pu * e.nx + pv * e.ny)).abs() <= NEIGHBOUR_AGREEMENT
                {
                    let off = f.normal - (pu * e.nx + pv * e.ny);
                    (f.u, f.v) = (pu + off * e.nx, pv + off * e.ny);
                    f.source = FlowSource::Neighbours;
                }
            }
        }
        // The corners' own edgels: their tracked flow.
        for (ci, list) in on.iter().enumerate() {
            for &(k, i) in list {
                if let Some((u, v)) = flow_of[k] {
                    let e = &mut field.edgels[ci][i];
                    (e.u, e.v) = (u, v);
                    e.source = FlowSource::Contour;
                }
            }
        }
        self.stage_ms.propagation_ms = clock.lap();
        field.contours = contours;
        Ok(field)
    }
}

/// Lap times in milliseconds.
struct Clock(std::time::Instant);

impl Clock {
    fn start() -> Clock {
        Clock(std::time::Instant::now())
    }

    fn lap(&mut self) -> f64 {
        let now = std::time::Instant::now();
        let ms = (now - self.0).as_secs_f64() * 1e3;
        self.0 = now;
        ms
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::corners::synthetic;
    use crate::perception::edges::{Canny, CannyParams};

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

    /// A sequence pushed frame by frame (each frame smoothed and its pyramid built once) gives
    /// the same flow, bit for bit, as each pair computed on its own; a pair computed in between
    /// does not disturb it.
    #[test]
    fn a_pushed_sequence_gives_the_flow_of_each_pair() {
        use crate::perception::corners;
        let scene = |t: f32| {
            synthetic::render(128, 96, move |x, y| {
                let (s, c) = (0.3 + 0.02 * t).sin_cos();
                let (px, py) = (x - 60.0 - 0.7 * t, y - 45.0 + 0.4 * t);
                let square = (c * px + s * py).abs() <= 18.0 && (-s * px + c * py).abs() <= 14.0;
                let disc = (x - 100.0).hypot(y - 30.0 - 0.5 * t) <= 9.0;
                if square {
                    170.0
                } else if disc {
                    210.0
                } else {
                    60.0 + 0.2 * x
                }
            })
        };
        let frames: Vec<ImageF32> = (0..4).map(|t| scene(t as f32)).collect();
        // Gong–Brady too: it keeps the frames of its second-order scale as well.
        for method in ["wave", "gong-brady"] {
            let make = || {
                EdgeFlow::new(
                    FlowParams::default(),
                    corners::by_name("harris", 100).expect("harris"),
                    method_by_name(method).expect("a method"),
                )
            };
            let mut alone = make();
            let pairs: Vec<FlowField> = frames
                .windows(2)
                .map(|w| alone.compute(&w[0], &w[1]).expect("same size"))
                .collect();
            for interleave in [false, true] {
                let mut seq = make();
                assert!(seq.push(&frames[0], None).expect("first").is_none());
                for (k, f) in frames.iter().enumerate().skip(1) {
                    let got = seq.push(f, None).expect("same size").expect("a flow");
                    assert_eq!(got, pairs[k - 1], "{method}, pair {k}");
                    assert!(got.corners.len() >= 4 && !got.edgels.is_empty());
                    if interleave {
                        seq.compute(&frames[0], &frames[3]).expect("same size");
                    }
                }
            }
            // Corners given after the push (while the flow ran on another thread) are the
            // corners given with it: the next pair's flow tracks them. Every other detected
            // corner, so that a flow that ignored them (and detected its own) would differ.
            let mut detector = corners::by_name("harris", 100).expect("harris");
            let given: Vec<Vec<Corner>> = frames
                .iter()
                .map(|f| detector.detect(f).into_iter().step_by(2).collect())
                .collect();
            let (mut with, mut after) = (make(), make());
            for (k, f) in frames.iter().enumerate() {
                let a = with.push(f, Some(given[k].clone())).expect("same size");
                let b = after.push_frame(f).expect("same size");
                after.give_corners(given[k].clone());
                assert_eq!(a, b, "{method}, frame {k}");
                if k > 0 {
                    let field = a.expect("a flow");
                    assert!(
                        field.corners.len() <= given[k - 1].len(),
                        "only the given tracked"
                    );
                    assert_ne!(field, pairs[k - 1], "{method}: the given corners are used");
                }
            }
        }
    }
}
