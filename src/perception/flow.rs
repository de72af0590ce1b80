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
}
