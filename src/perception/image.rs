//! Gray images and the filters every detector needs: separable Gaussian smoothing and gradients.
//!
//! Images are row-major `f32` with an explicit stride; pixel centres are at integer coordinates.
//! The filters write into caller-owned buffers so a detector reuses them frame after frame, and
//! their inner loops run over contiguous rows so the compiler vectorises them.

use std::fmt;

/// A row-major `f32` gray image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageF32 {
    pub width: usize,
    pub height: usize,
    pub stride: usize,
    pub data: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ImageError {
    Empty,
    SizeMismatch { expected: usize, got: usize },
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
        if width == 0 || height == 0 {
            return Err(ImageError::Empty);
        }
        if px.len() != width * height {
            return Err(ImageError::SizeMismatch {
                expected: width * height,
                got: px.len(),
            });
        }
        Ok(ImageF32 {
            width,
            height,
            stride: width,
            data: px.iter().map(|&v| v as f32).collect(),
        })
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
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.stride..y * self.stride + self.width]
    }

    #[inline]
    pub fn row_mut(&mut self, y: usize) -> &mut [f32] {
        let s = self.stride;
        let w = self.width;
        &mut self.data[y * s..y * s + w]
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.stride + x]
    }
}

/// A normalised 1-D Gaussian, truncated at 3 sigma.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    pub sigma: f32,
    pub radius: usize,
    pub weights: Vec<f32>,
}

impl Gaussian {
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
/// clamped (the edge pixel repeats).
pub fn gaussian_blur(src: &ImageF32, g: &Gaussian, tmp: &mut ImageF32, dst: &mut ImageF32) {
    let (w, h, r) = (src.width, src.height, g.radius);
    tmp.reshape(w, h);
    dst.reshape(w, h);
    // Horizontal: a padded copy of each row makes the inner loop branch-free.
    let mut padded = vec![0.0f32; w + 2 * r];
    for y in 0..h {
        let row = src.row(y);
        padded[r..r + w].copy_from_slice(row);
        let (first, last) = (row[0], row[w - 1]);
        padded[..r].fill(first);
        padded[r + w..].fill(last);
        let out = tmp.row_mut(y);
        out.fill(0.0);
        for (k, &wk) in g.weights.iter().enumerate() {
            for (o, &p) in out.iter_mut().zip(&padded[k..k + w]) {
                *o += wk * p;
            }
        }
    }
    // Vertical: whole rows at a time (contiguous, vectorised).
    for y in 0..h {
        let out_start = y * dst.stride;
        dst.data[out_start..out_start + w].fill(0.0);
        for (k, &wk) in g.weights.iter().enumerate() {
            let yy = (y as isize + k as isize - r as isize).clamp(0, h as isize - 1) as usize;
            let src_row = &tmp.data[yy * tmp.stride..yy * tmp.stride + w];
            for (o, &p) in dst.data[out_start..out_start + w].iter_mut().zip(src_row) {
                *o += wk * p;
            }
        }
    }
}

/// Central-difference gradients (I(x+1) - I(x-1)) / 2; one-sided at the borders.
pub fn gradients(src: &ImageF32, gx: &mut ImageF32, gy: &mut ImageF32) {
    let (w, h) = (src.width, src.height);
    gx.reshape(w, h);
    gy.reshape(w, h);
    for y in 0..h {
        let row = src.row(y);
        let out = gx.row_mut(y);
        if w > 1 {
            out[0] = row[1] - row[0];
            out[w - 1] = row[w - 1] - row[w - 2];
            for x in 1..w - 1 {
                out[x] = 0.5 * (row[x + 1] - row[x - 1]);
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
        for x in 0..w {
            gy.data[y * gy.stride + x] = scale * (src.get(x, yb) - src.get(x, ya));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn bad_sizes_are_errors() {
        assert_eq!(ImageF32::from_u8(0, 5, &[]), Err(ImageError::Empty));
        assert!(matches!(
            ImageF32::from_u8(3, 3, &[0; 8]),
            Err(ImageError::SizeMismatch { .. })
        ));
    }
}
