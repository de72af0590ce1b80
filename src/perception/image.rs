//! Gray images and the filters every detector needs: separable Gaussian smoothing and gradients.
//!
//! Images are row-major `f32` with an explicit stride; pixel centres are at integer coordinates.
//! The filters write into caller-owned buffers so a detector reuses them frame after frame, and
//! their inner loops run over contiguous rows so the compiler vectorises them.

use std::fmt;

/// A row-major `f32` gray image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageF32 {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Floats from the start of one row to the next (at least `width`).
    pub stride: usize,
    /// The pixels, gray levels (0..255 for 8-bit sources), row `y` at `y * stride ..`.
    pub data: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
/// Why pixel data could not be taken into an image.
pub enum ImageError {
    /// Width or height is zero.
    Empty,
    /// The buffer does not hold `width * height` pixels.
    SizeMismatch {
        /// Pixels the size asks for (`width * height`).
        expected: usize,
        /// Pixels the buffer holds.
        got: usize,
    },
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ImageError::Empty => write!(f, "the image is empty (0 pixels wide or high)"),
            ImageError::SizeMismatch { expected, got } => {
                write!(f, "expected {expected} pixels, got {got}")
            }
        }
    }
}

impl std::error::Error for ImageError {}

impl ImageF32 {
    /// A zeroed image of `width` x `height` pixels with `stride == width`.
    pub fn new(width: usize, height: usize) -> ImageF32 {
        ImageF32 {
            width,
            height,
            stride: width,
            data: vec![0.0; width * height],
        }
    }

    /// From 8-bit gray pixels (row-major, no padding), scaled to 0..255.
    pub fn from_u8(width: usize, height: usize, px: &[u8]) -> Result<ImageF32, ImageError> {
        let mut img = ImageF32::new(0, 0);
        img.fill_from_u8(width, height, px)?;
        Ok(img)
    }

    /// Refill from 8-bit gray pixels, reusing this image's buffer.
    pub fn fill_from_u8(
        &mut self,
        width: usize,
        height: usize,
        px: &[u8],
    ) -> Result<(), ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty);
        }
        if px.len() != width * height {
            return Err(ImageError::SizeMismatch {
                expected: width * height,
                got: px.len(),
            });
        }
        self.reshape(width, height);
        for (d, &v) in self.data.iter_mut().zip(px) {
            *d = v as f32;
        }
        Ok(())
    }

    /// Resize (reallocating only when it grows) so a buffer can be reused for another image.
    pub fn reshape(&mut self, width: usize, height: usize) {
        self.width = width;
        self.height = height;
        self.stride = width;
        self.data.resize(width * height, 0.0);
    }

    #[inline]
    /// The `width` pixels of row `y` (y down from the top).
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.stride..y * self.stride + self.width]
    }

    #[inline]
    /// The `width` pixels of row `y`, mutable.
    pub fn row_mut(&mut self, y: usize) -> &mut [f32] {
        let s = self.stride;
        let w = self.width;
        &mut self.data[y * s..y * s + w]
    }

    #[inline]
    /// The pixel at column `x`, row `y`; panics outside the image.
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.stride + x]
    }
}

/// The image rounded to 8 bits (clamped to 0..=255) into `dst`, reusing its buffer.
pub fn to_u8(src: &ImageF32, dst: &mut Vec<u8>) {
    dst.resize(src.width * src.height, 0);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { to_u8_avx2(src, dst) };
    }
    to_u8_impl(src, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn to_u8_avx2(src: &ImageF32, dst: &mut [u8]) {
    to_u8_impl(src, dst)
}

#[inline(always)]
fn to_u8_impl(src: &ImageF32, dst: &mut [u8]) {
    for y in 0..src.height {
        let out = &mut dst[y * src.width..(y + 1) * src.width];
        for (d, &v) in out.iter_mut().zip(src.row(y)) {
            // max/min (not clamp) so that NaN maps to 0; the value is then in 0.5..=255.5.
            #[allow(clippy::manual_clamp)]
            let c = v.max(0.0).min(255.0) + 0.5;
            // SAFETY: c is finite and within i32's range.
            *d = unsafe { c.to_int_unchecked::<i32>() } as u8;
        }
    }
}

/// The largest value of `xs` (f32::MIN if empty), in eight independent lanes so that it
/// vectorises (a single running maximum is a serial dependency chain). The response has no NaN.
#[inline(always)]
pub fn vmax(xs: &[f32]) -> f32 {
    let mut m = [f32::MIN; 8];
    let mut chunks = xs.chunks_exact(8);
    for c in &mut chunks {
        for i in 0..8 {
            m[i] = if c[i] > m[i] { c[i] } else { m[i] };
        }
    }
    let mut best = f32::MIN;
    for &v in m.iter().chain(chunks.remainder()) {
        if v > best {
            best = v;
        }
    }
    best
}

/// A normalised 1-D Gaussian, truncated at 3 sigma.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    /// Standard deviation, pixels.
    pub sigma: f32,
    /// Half width of the kernel, pixels: `ceil(3 sigma)`, at least 1.
    pub radius: usize,
    /// The `2 radius + 1` taps, summing to 1, centre at `weights[radius]`.
    pub weights: Vec<f32>,
}

impl Gaussian {
    /// The kernel for `sigma` (pixels).
    pub fn new(sigma: f32) -> Gaussian {
        let radius = ((3.0 * sigma).ceil() as usize).max(1);
        let mut w: Vec<f32> = (0..=2 * radius)
            .map(|i| {
                let x = i as f32 - radius as f32;
                (-x * x / (2.0 * sigma * sigma)).exp()
            })
            .collect();
        let s: f32 = w.iter().sum();
        w.iter_mut().for_each(|v| *v /= s);
        Gaussian {
            sigma,
            radius,
            weights: w,
        }
    }
}

/// Separable Gaussian smoothing of `src` into `dst`, with `tmp` as the intermediate; borders are
/// clamped (the edge pixel repeats). The symmetric kernel is folded (half the multiplies) and both
/// passes run over whole rows, which the compiler vectorises.
pub fn gaussian_blur(src: &ImageF32, g: &Gaussian, tmp: &mut ImageF32, dst: &mut ImageF32) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { blur_avx2(src, g, tmp, dst) };
    }
    blur_impl(src, g, tmp, dst)
}

/// The same loops compiled for AVX2: 8 lanes instead of SSE2's 4. Only elementwise multiplies
/// and adds, no FMA, so the result is bit-identical to the SSE2 build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn blur_avx2(src: &ImageF32, g: &Gaussian, tmp: &mut ImageF32, dst: &mut ImageF32) {
    blur_impl(src, g, tmp, dst)
}

#[inline(always)]
fn blur_impl(src: &ImageF32, g: &Gaussian, tmp: &mut ImageF32, dst: &mut ImageF32) {
    let (w, h, r) = (src.width, src.height, g.radius);
    tmp.reshape(w, h);
    dst.reshape(w, h);
    let wts = &g.weights;
    // Horizontal: a padded copy of each row makes the inner loop branch-free.
    let mut padded = vec![0.0f32; w + 2 * r];
    for y in 0..h {
        let row = src.row(y);
        padded[r..r + w].copy_from_slice(row);
        let (first, last) = (row[0], row[w - 1]);
        padded[..r].fill(first);
        padded[r + w..].fill(last);
        let out = tmp.row_mut(y);
        let w0 = wts[r];
        for (o, &c) in out.iter_mut().zip(row) {
            *o = w0 * c;
        }
        for k in 1..=r {
            let wk = wts[r + k];
            for ((o, &a), &b) in out
                .iter_mut()
                .zip(&padded[r + k..r + k + w])
                .zip(&padded[r - k..r - k + w])
            {
                *o += wk * (a + b);
            }
        }
    }
    // Vertical: whole rows at a time.
    for y in 0..h {
        let out = &mut dst.data[y * dst.stride..y * dst.stride + w];
        let w0 = wts[r];
        for (o, &c) in out.iter_mut().zip(tmp.row(y)) {
            *o = w0 * c;
        }
        for k in 1..=r {
            let wk = wts[r + k];
            let (ya, yb) = (y.saturating_sub(k), (y + k).min(h - 1));
            let (ra, rb) = (
                &tmp.data[ya * tmp.stride..ya * tmp.stride + w],
                &tmp.data[yb * tmp.stride..yb * tmp.stride + w],
            );
            for ((o, &a), &b) in out.iter_mut().zip(ra).zip(rb) {
                *o += wk * (a + b);
            }
        }
    }
}

/// Buffers of [`gaussian_gradient`].
#[derive(Debug, Clone, Default)]
pub struct GradientBuffers {
    smooth_rows: Vec<f32>,
    deriv_rows: Vec<f32>,
    padded: Vec<f32>,
}

/// The image smoothed by `g` and the exact gradient of that smoothing: convolution with the
/// Gaussian's derivative, G'(t) = −t G(t) / σ², normalised so that a unit ramp gives 1. Unlike
/// central differences of the smoothed image, which underestimate the gradient where it peaks
/// (across an edge smoothed at sigma 1, by about 15 %), this is the derivative at the same scale
/// as the smoothing. Borders are clamped.
pub fn gaussian_gradient(
    src: &ImageF32,
    g: &Gaussian,
    buf: &mut GradientBuffers,
    smooth: &mut ImageF32,
    gx: &mut ImageF32,
    gy: &mut ImageF32,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { gaussian_gradient_avx2(src, g, buf, smooth, gx, gy) };
    }
    gaussian_gradient_impl(src, g, buf, smooth, gx, gy)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gaussian_gradient_avx2(
    src: &ImageF32,
    g: &Gaussian,
    buf: &mut GradientBuffers,
    smooth: &mut ImageF32,
    gx: &mut ImageF32,
    gy: &mut ImageF32,
) {
    gaussian_gradient_impl(src, g, buf, smooth, gx, gy)
}

/// The body of [`gaussian_gradient`]: elementwise multiplies and adds only (no fused
/// multiply-add), so the AVX2 copy gives the bits of the plain one.
#[inline(always)]
fn gaussian_gradient_impl(
    src: &ImageF32,
    g: &Gaussian,
    buf: &mut GradientBuffers,
    smooth: &mut ImageF32,
    gx: &mut ImageF32,
    gy: &mut ImageF32,
) {
    let (w, h, r) = (src.width, src.height, g.radius);
    let wts = &g.weights;
    let norm: f32 = (1..=r).map(|k| 2.0 * (k * k) as f32 * wts[r + k]).sum();
    let dw: Vec<f32> = (0..=r).map(|k| k as f32 * wts[r + k] / norm).collect();
    buf.smooth_rows.resize(w * h, 0.0);
    buf.deriv_rows.resize(w * h, 0.0);
    buf.padded.resize(w + 2 * r, 0.0);
    for y in 0..h {
        let row = src.row(y);
        let p = &mut buf.padded;
        p[r..r + w].copy_from_slice(row);
        let (first, last) = (row[0], row[w - 1]);
        p[..r].fill(first);
        p[r + w..].fill(last);
        let (so, do_) = (
            &mut buf.smooth_rows[y * w..(y + 1) * w],
            &mut buf.deriv_rows[y * w..(y + 1) * w],
        );
        for (o, &c) in so.iter_mut().zip(row) {
            *o = wts[r] * c;
        }
        do_.fill(0.0);
        for k in 1..=r {
            let (wk, dk) = (wts[r + k], dw[k]);
            for (((s, d), &a), &b) in so
                .iter_mut()
                .zip(do_.iter_mut())
                .zip(&p[r + k..r + k + w])
                .zip(&p[r - k..r - k + w])
            {
                *s += wk * (a + b);
                *d += dk * (a - b);
            }
        }
    }
    for img in [&mut *smooth, &mut *gx, &mut *gy] {
        img.reshape(w, h);
    }
    for y in 0..h {
        let o = y * w..(y + 1) * w;
        let (sm, dx, dy) = (
            &mut smooth.data[o.clone()],
            &mut gx.data[o.clone()],
            &mut gy.data[o],
        );
        let (s0, d0) = (
            &buf.smooth_rows[y * w..(y + 1) * w],
            &buf.deriv_rows[y * w..(y + 1) * w],
        );
        for i in 0..w {
            sm[i] = wts[r] * s0[i];
            dx[i] = wts[r] * d0[i];
            dy[i] = 0.0;
        }
        for k in 1..=r {
            let (ya, yb) = (y.saturating_sub(k), (y + k).min(h - 1));
            let (sa, sb) = (
                &buf.smooth_rows[ya * w..(ya + 1) * w],
                &buf.smooth_rows[yb * w..(yb + 1) * w],
            );
            let (da, db) = (
                &buf.deriv_rows[ya * w..(ya + 1) * w],
                &buf.deriv_rows[yb * w..(yb + 1) * w],
            );
            let (wk, dk) = (wts[r + k], dw[k]);
            for i in 0..w {
                sm[i] += wk * (sa[i] + sb[i]);
                dx[i] += wk * (da[i] + db[i]);
                dy[i] += dk * (sb[i] - sa[i]);
            }
        }
    }
}

/// Central-difference gradients (I(x+1) - I(x-1)) / 2; one-sided at the borders.
pub fn gradients(src: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { gradients_avx2(src, gx, gy) };
    }
    gradients_impl(src, gx, gy)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gradients_avx2(src: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    gradients_impl(src, gx, gy)
}

#[inline(always)]
fn gradients_impl(src: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    let (w, h) = (src.width, src.height);
    gx.reshape(w, h);
    gy.reshape(w, h);
    for y in 0..h {
        let row = src.row(y);
        let out = gx.row_mut(y);
        if w > 1 {
            out[0] = row[1] - row[0];
            out[w - 1] = row[w - 1] - row[w - 2];
            for ((o, &a), &b) in out[1..w - 1].iter_mut().zip(&row[2..]).zip(&row[..w - 2]) {
                *o = 0.5 * (a - b);
            }
        } else {
            out[0] = 0.0;
        }
    }
    for y in 0..h {
        let (ya, yb, scale) = if h == 1 {
            (0, 0, 0.0)
        } else if y == 0 {
            (0, 1, 1.0)
        } else if y == h - 1 {
            (h - 2, h - 1, 1.0)
        } else {
            (y - 1, y + 1, 0.5)
        };
        let (ra, rb) = (src.row(ya), src.row(yb));
        let out = &mut gy.data[y * gy.stride..y * gy.stride + w];
        for ((o, &a), &b) in out.iter_mut().zip(rb).zip(ra) {
            *o = scale * (a - b);
        }
    }
}

/// The bench frame (`benches/data/left.png`, a rendered aisle: racking, floor texture, every
/// gradient direction), for the tests that compare code paths on a real picture.
#[cfg(test)]
pub(crate) fn bench_frame() -> ImageF32 {
    let bench = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/data/left.png");
    let im = image::open(bench).expect("bench image").to_luma8();
    ImageF32::from_u8(im.width() as usize, im.height() as usize, im.as_raw()).expect("image")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_avx2_copies_give_the_bits_of_the_plain_ones() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let big = bench_frame();
            // And an odd size, whose rows end off the vectors' boundaries.
            let mut odd = ImageF32::new(37, 23);
            for (i, v) in odd.data.iter_mut().enumerate() {
                *v = ((i * 7919) % 251) as f32;
            }
            let bits = |a: &ImageF32, b: &ImageF32| {
                a.width == b.width
                    && a.height == b.height
                    && a.data
                        .iter()
                        .zip(&b.data)
                        .all(|(x, y)| x.to_bits() == y.to_bits())
            };
            for img in [&big, &odd] {
                for sigma in [0.7, 1.0, 1.5] {
                    let g = Gaussian::new(sigma);
                    let e = || ImageF32::new(1, 1);
                    let (mut t0, mut d0, mut t1, mut d1) = (e(), e(), e(), e());
                    blur_impl(img, &g, &mut t0, &mut d0);
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe { blur_avx2(img, &g, &mut t1, &mut d1) };
                    assert!(bits(&d0, &d1), "blur, sigma {sigma}");
                    let (mut b0, mut b1) = (GradientBuffers::default(), GradientBuffers::default());
                    let [mut s0, mut x0, mut y0, mut s1, mut x1, mut y1] =
                        [e(), e(), e(), e(), e(), e()];
                    gaussian_gradient_impl(img, &g, &mut b0, &mut s0, &mut x0, &mut y0);
                    // SAFETY: as above.
                    unsafe { gaussian_gradient_avx2(img, &g, &mut b1, &mut s1, &mut x1, &mut y1) };
                    assert!(
                        bits(&s0, &s1) && bits(&x0, &x1) && bits(&y0, &y1),
                        "sigma {sigma}"
                    );
                }
                let e = || ImageF32::new(1, 1);
                let [mut x0, mut y0, mut x1, mut y1] = [e(), e(), e(), e()];
                gradients_impl(img, &mut x0, &mut y0);
                // SAFETY: as above.
                unsafe { gradients_avx2(img, &mut x1, &mut y1) };
                assert!(bits(&x0, &x1) && bits(&y0, &y1), "gradients");
            }
        }
    }

    #[test]
    fn blur_preserves_mean_and_smooths_a_step() {
        let mut img = ImageF32::new(40, 30);
        for y in 0..30 {
            for x in 20..40 {
                img.data[y * 40 + x] = 100.0;
            }
        }
        let (mut tmp, mut out) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
        gaussian_blur(&img, &Gaussian::new(1.5), &mut tmp, &mut out);
        let m0: f32 = img.data.iter().sum();
        let m1: f32 = out.data.iter().sum();
        assert!((m0 - m1).abs() / m0 < 1e-4);
        // Symmetric about the step: half way at the edge between x = 19 and 20.
        let (a, b) = (out.get(19, 15), out.get(20, 15));
        assert!((a + b - 100.0).abs() < 1e-3, "{a} {b}");
        assert!(a > 10.0 && b < 90.0);
    }

    #[test]
    fn gradients_of_a_ramp() {
        let mut img = ImageF32::new(10, 8);
        for y in 0..8 {
            for x in 0..10 {
                img.data[y * 10 + x] = 3.0 * x as f32 - 2.0 * y as f32;
            }
        }
        let (mut gx, mut gy) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
        gradients(&img, &mut gx, &mut gy);
        assert!(gx.data.iter().all(|v| (v - 3.0).abs() < 1e-5));
        assert!(gy.data.iter().all(|v| (v + 2.0).abs() < 1e-5));
    }

    #[test]
    fn gaussian_gradient_of_a_ramp_and_a_sine() {
        let (w, h) = (40, 30);
        let mut ramp = ImageF32::new(w, h);
        for y in 0..h {
            for x in 0..w {
                ramp.data[y * w + x] = 3.0 * x as f32 - 2.0 * y as f32;
            }
        }
        let g = Gaussian::new(1.0);
        let mut buf = GradientBuffers::default();
        let (mut s, mut gx, mut gy) = (
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
            ImageF32::new(1, 1),
        );
        gaussian_gradient(&ramp, &g, &mut buf, &mut s, &mut gx, &mut gy);
        for y in 4..h - 4 {
            for x in 4..w - 4 {
                assert!((gx.get(x, y) - 3.0).abs() < 1e-3 && (gy.get(x, y) + 2.0).abs() < 1e-3);
                assert!((s.get(x, y) - ramp.get(x, y)).abs() < 1e-3);
            }
        }
        // A sine of period 6 px smoothed at sigma 1: amplitude 100 exp(−ω²σ²/2), slope that
        // times ω. The derivative of Gaussian finds the slope within 2 %; central differences of
        // the smoothed image are sin(ω)/ω = 0.83 of it.
        let omega = 2.0 * std::f32::consts::PI / 6.0;
        let mut wave = ImageF32::new(w, h);
        for y in 0..h {
            for x in 0..w {
                wave.data[y * w + x] = 100.0 * (omega * x as f32).sin();
            }
        }
        gaussian_gradient(&wave, &g, &mut buf, &mut s, &mut gx, &mut gy);
        let amp = 100.0 * (-omega * omega / 2.0).exp();
        let (mut cx, mut cy) = (ImageF32::new(1, 1), ImageF32::new(1, 1));
        gradients(&s, &mut cx, &mut cy);
        for x in 8..w - 8 {
            let want = amp * omega * (omega * x as f32).cos();
            assert!(
                (gx.get(x, 15) - want).abs() < 0.02 * amp * omega,
                "x {x}: {} against {want}",
                gx.get(x, 15)
            );
            let cd = cx.get(x, 15);
            assert!(
                (cd - want * omega.sin() / omega).abs() < 0.02 * amp * omega,
                "x {x}: central {cd}"
            );
        }
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert_eq!(ImageF32::from_u8(0, 5, &[]), Err(ImageError::Empty));
        assert!(matches!(
            ImageF32::from_u8(3, 3, &[0; 8]),
            Err(ImageError::SizeMismatch { .. })
        ));
    }
}
