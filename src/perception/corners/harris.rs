//! Harris corners as the seed states them (§3, after Harris & Stephens 1988): the image
//! gradients' products smoothed by a Gaussian, `<Ix²>`, `<Iy²>`, `<IxIy>`; the response
//! λ1λ2 / (λ1 + λ2) = det / trace (or det - k trace² as an option); a threshold; non-maximum
//! suppression over 3 x 3; subpixel position from a quadratic fit of the response; a cap on the
//! count with spatial spread.

use super::{Corner, CornerDetector, finish, maxima_3x3, vmax};
use crate::perception::image::{Gaussian, ImageF32, gaussian_blur, gradients};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Response {
    /// λ1λ2 / (λ1 + λ2): the harmonic mean form the seed uses.
    Harmonic,
    /// det - k trace² (Harris & Stephens' original).
    DetMinusKTrace { k: f32 },
}

#[derive(Debug, Clone, PartialEq)]
pub struct HarrisParams {
    /// Smoothing before differentiation, pixels (0 = none).
    pub sigma_d: f32,
    /// Integration scale of the gradient products, pixels.
    pub sigma_i: f32,
    pub response: Response,
    /// Keep responses above this fraction of the frame's largest response...
    pub relative_threshold: f32,
    /// ... and above this absolute value (gray levels² for the harmonic response).
    pub absolute_threshold: f32,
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
    pub params: HarrisParams,
    gd: Gaussian,
    gi: Gaussian,
    smooth: ImageF32,
    tmp: ImageF32,
    gx: ImageF32,
    gy: ImageF32,
    xx: ImageF32,
    yy: ImageF32,
    xy: ImageF32,
    response: ImageF32,
    /// The largest response of the last image, found while it was computed.
    max_response: f32,
    /// Padded product rows and column accumulators of the integration passes.
    rows: Vec<f32>,
    acc: Vec<f32>,
    /// 1 where the pixel passes the edge test.
    edge_ok: Vec<u8>,
}

impl Harris {
    pub fn new(params: HarrisParams) -> Harris {
        let e = || ImageF32::new(1, 1);
        Harris {
            gd: Gaussian::new(params.sigma_d.max(0.1)),
            gi: Gaussian::new(params.sigma_i.max(0.1)),
            params,
            smooth: e(),
            tmp: e(),
            gx: e(),
            gy: e(),
            xx: e(),
            yy: e(),
            xy: e(),
            response: e(),
            max_response: f32::MIN,
            rows: Vec::new(),
            acc: Vec::new(),
            edge_ok: Vec::new(),
        }
    }

    /// The response image of the last detection (for display and tests).
    pub fn response(&self) -> &ImageF32 {
        &self.response
    }

    /// The response image, in three streaming passes: gradients of the σ_d-smoothed image; the
    /// three products formed on the fly and integrated along rows (the symmetric kernel folded,
    /// half the multiplies); the integration down the columns fused with the response and the
    /// edge test, so the smoothed products are never stored.
    fn compute_response(&mut self, img: &ImageF32) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.compute_response_avx2(img) };
        }
        self.compute_response_impl(img)
    }

    /// The loops compiled for AVX2 (multiplies and adds only, no FMA: bit-identical results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn compute_response_avx2(&mut self, img: &ImageF32) {
        self.compute_response_impl(img)
    }

    #[inline(always)]
    fn compute_response_impl(&mut self, img: &ImageF32) {
        let (w, h) = (img.width, img.height);
        if self.params.sigma_d > 0.0 {
            gaussian_blur(img, &self.gd, &mut self.tmp, &mut self.smooth);
            gradients(&self.smooth, &mut self.gx, &mut self.gy);
        } else {
            gradients(img, &mut self.gx, &mut self.gy);
        }
        let r = self.gi.radius;
        let wts = &self.gi.weights;
        for b in [&mut self.xx, &mut self.yy, &mut self.xy] {
            b.reshape(w, h);
        }
        let pad = w + 2 * r;
        self.rows.resize(3 * pad, 0.0);
        let (pxx, rest) = self.rows.split_at_mut(pad);
        let (pyy, pxy) = rest.split_at_mut(pad);
        for y in 0..h {
            let (gx, gy) = (self.gx.row(y), self.gy.row(y));
            for (((a, b), c), (&p, &q)) in pxx[r..r + w]
                .iter_mut()
                .zip(pyy[r..r + w].iter_mut())
                .zip(pxy[r..r + w].iter_mut())
                .zip(gx.iter().zip(gy))
            {
                *a = p * p;
                *b = q * q;
                *c = p * q;
            }
            for (buf, out) in [
                (&mut *pxx, &mut self.xx),
                (&mut *pyy, &mut self.yy),
                (&mut *pxy, &mut self.xy),
            ] {
                let (first, last) = (buf[r], buf[r + w - 1]);
                buf[..r].fill(first);
                buf[r + w..].fill(last);
                let o = out.row_mut(y);
                let w0 = wts[r];
                for (ov, &c) in o.iter_mut().zip(&buf[r..r + w]) {
                    *ov = w0 * c;
                }
                for k in 1..=r {
                    let wk = wts[r + k];
                    for ((ov, &a), &b) in o
                        .iter_mut()
                        .zip(&buf[r + k..r + k + w])
                        .zip(&buf[r - k..r - k + w])
                    {
                        *ov += wk * (a + b);
                    }
                }
            }
        }
        self.response.reshape(w, h);
        self.edge_ok.resize(w * h, 0);
        self.acc.resize(3 * w, 0.0);
        let (sa, rest) = self.acc.split_at_mut(w);
        let (sb, sc) = rest.split_at_mut(w);
        let resp = self.params.response;
        let iso = self.params.min_isotropy;
        let mut max = f32::MIN;
        for y in 0..h {
            for (acc, src) in [
                (&mut *sa, &self.xx),
                (&mut *sb, &self.yy),
                (&mut *sc, &self.xy),
            ] {
                let w0 = wts[r];
                for (o, &v) in acc.iter_mut().zip(src.row(y)) {
                    *o = w0 * v;
                }
                for k in 1..=r {
                    let wk = wts[r + k];
                    let (ya, yb) = (y.saturating_sub(k), (y + k).min(h - 1));
                    for ((o, &a), &b) in acc.iter_mut().zip(src.row(ya)).zip(src.row(yb)) {
                        *o += wk * (a + b);
                    }
                }
            }
            let out = &mut self.response.data[y * w..(y + 1) * w];
            let flags = &mut self.edge_ok[y * w..(y + 1) * w];
            for ((((o, f), &a), &b), &c) in out
                .iter_mut()
                .zip(flags.iter_mut())
                .zip(&*sa)
                .zip(&*sb)
                .zip(&*sc)
            {
                let det = a * b - c * c;
                let tr = a + b;
                *o = match resp {
                    Response::Harmonic => det / (tr + 1e-6),
                    Response::DetMinusKTrace { k } => det - k * tr * tr,
                };
                // The edge test, applied to the maxima after suppression.
                *f = (det >= iso * tr * tr) as u8;
            }
            max = max.max(vmax(out));
        }
        self.max_response = max;
    }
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
